"""Dust plumes on a grid: the extinction a plume carries, the grid's sampling, the ray visibility truth."""
from __future__ import annotations

import math

import numpy as np
import pytest

from scenes import haze as H
from scenes import plume as P

PLUME = P.PlumeSpec(source_m=(1.0, 2.0, 0.5), rate_m=0.8, spread_m=0.4, spread_growth=0.25, scale_height_m=2.0)


@pytest.mark.parametrize("rise_m", [0.0, 1.0, 3.0])
def test_carried_extinction_falls_with_the_scale_height(rise_m):
    """∫ σt dA over a horizontal plane = rate_m exp(-h / scale_height_m), whatever the spread there."""
    x = np.linspace(-6, 8, 701)
    X, Y = np.meshgrid(x, x + 1.0, indexing="ij")
    pts = np.stack([X, Y, np.full_like(X, PLUME.source_m[2] + rise_m)], axis=-1)
    flux = P.plume_sigma_t_per_m(PLUME, pts).sum() * (x[1] - x[0]) ** 2
    assert flux == pytest.approx(PLUME.rate_m * math.exp(-rise_m / PLUME.scale_height_m), rel=1e-3)


def test_no_dust_below_the_source_and_the_peak_above_it():
    below = P.plume_sigma_t_per_m(PLUME, np.array([[1.0, 2.0, 0.49]]))
    at = P.plume_sigma_t_per_m(PLUME, np.array([[1.0, 2.0, 0.5], [1.5, 2.0, 0.5]]))
    assert below[0] == 0.0
    assert at[0] == pytest.approx(PLUME.rate_m / (2 * math.pi * PLUME.spread_m ** 2))
    assert at[1] == pytest.approx(at[0] * math.exp(-0.5 ** 2 / (2 * PLUME.spread_m ** 2)))


def test_grid_samples_its_cell_centres_and_a_uniform_haze_gives_its_visibility():
    spec = H.HazeSpec(enabled=True, visibility_m=25.0)
    g = P.haze_grid(spec, (PLUME,), (-2, -1, -1), (4, 5, 4), (10, 12, 12))
    centre = g.lo_m + (np.array([3, 4, 5]) + 0.5) / np.array([12, 12, 10]) * (g.hi_m - g.lo_m)
    assert g.sample(centre[None])[0] == pytest.approx(float(g.sigma_t_per_m[5, 4, 3]), rel=1e-6)
    clear = P.haze_grid(spec, (), (-2, -1, -1), (4, 5, 4), (4, 4, 4))
    o, e = np.array([[-1.0, 0.0, 0.0], [0.0, -0.5, -0.5]]), np.array([[3.0, 4.0, 1.0], [0.0, 4.5, 3.0]])
    tau = P.optical_depth(clear, o, e)
    length = np.linalg.norm(e - o, axis=1)
    np.testing.assert_allclose(tau, spec.sigma_t_per_m * length, rtol=1e-5)
    np.testing.assert_allclose(P.ray_visibility_m(tau, length), 25.0, rtol=1e-5)
    # through the plume the same ray sees less far
    tau_p = P.optical_depth(g, np.array([[1.0, 2.0, 0.6]]), np.array([[1.0, 2.0, 3.5]]))
    assert P.ray_visibility_m(tau_p, np.array([2.9]))[0] < 0.5 * 25.0


def test_bad_plume_names_the_field():
    with pytest.raises(ValueError, match="spread_m"):
        P.PlumeSpec(source_m=(0, 0, 0), rate_m=1.0, spread_m=0.0)
    with pytest.raises(ValueError, match="source_m"):
        P.PlumeSpec(source_m=(0, 0), rate_m=1.0)
