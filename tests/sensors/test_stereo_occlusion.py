"""The occluded band beside a disparity step (sensors.stereo.occlusion).

Expected values from the geometry of a left-reference matcher with the baseline along +x: a step
up by ``s`` px at column ``u`` hides ``s`` columns of the background left of it from the second
view; the matcher fills them with the raised value, so the band is ``[u, u + s + margin)`` of the
map (module docstring).
"""
from __future__ import annotations

import numpy as np

from sensors.stereo.occlusion import MAX_REACH_PX, STEP_MIN_PX, WINDOW_MARGIN_PX, occluded_band


def _row(values):
    return np.asarray(values, np.float32)[None, :]


def test_a_rising_step_marks_its_width_and_the_margin():
    d = np.full((1, 60), 56.0, np.float32)
    d[0, 20:] = 61.0  # a 5 px step up at column 20
    band = np.flatnonzero(occluded_band(d)[0])
    assert band.tolist() == list(range(20, 20 + 5 + WINDOW_MARGIN_PX))


def test_holes_in_the_occluded_strip_do_not_stop_the_band():
    d = np.full((1, 60), 56.0, np.float32)
    d[0, 17:20] = np.nan
    d[0, 20:] = 61.0
    assert np.flatnonzero(occluded_band(d)[0]).tolist() == list(range(20, 20 + 5 + WINDOW_MARGIN_PX - 3))


def test_a_falling_step_a_slope_and_noise_mark_nothing():
    rng = np.random.default_rng(3)
    d = np.full((4, 200), 56.0, np.float32)
    d[0, 100:] = 51.0                                  # falling step: nothing hidden from the second view
    d[1] = 56.0 + 0.05 * np.arange(200)               # a slope of 0.05 px per pixel (a tilted surface)
    d[2] = 56.0 + rng.normal(0.0, 0.15, 200)          # the matcher's noise on a floor
    assert not occluded_band(d).any()


def test_the_band_is_its_definition_on_a_map_of_steps_and_holes():
    """Brute force over every left neighbour within reach, on random steps, noise and holes."""
    rng = np.random.default_rng(11)
    d = (56.0 + rng.normal(0.0, 0.3, (30, 150)) + 4.0 * ((rng.random((30, 150)) < 0.03).cumsum(axis=1) % 5))
    d = d.astype(np.float32)
    d[rng.random(d.shape) < 0.1] = np.nan
    want = np.zeros(d.shape, bool)
    for v in range(d.shape[0]):
        for u in range(d.shape[1]):
            for k in range(1, min(MAX_REACH_PX, u) + 1):
                step = d[v, u] - d[v, u - k]
                want[v, u] |= bool(step > STEP_MIN_PX and step >= k - WINDOW_MARGIN_PX)
    assert want.any() and not want.all()
    np.testing.assert_array_equal(occluded_band(d), want)
