"""A dust plume rendered as a Mitsuba grid volume: unscattered light = exp(-τ) of the grid's truth.

An emitting panel (L = 1) seen through the background haze and a plume rising across the view,
with ``volpath`` and with HazePath at max_depth 1 (unscattered light only, its transmittance
delta-tracked through the grid): each block of pixels reads exp(-τ) with τ from :func:`scenes.plume.optical_depth`
along the pixels' rays, the same truth the dataset's per-ray visibility comes from.
"""
from __future__ import annotations

import numpy as np
import pytest

from harness.render import adapter, integrators
from scenes import haze as H
from scenes import plume as P
from tests.harness.test_haze_render import _orthographic, _panel

HALF_VIEW_M = 1.5
DISTANCE_M = 6.0
BLOCK = 8


@pytest.mark.parametrize("renderer", ["volpath", "HazePath"])
def test_unscattered_light_through_a_plume_is_its_optical_depth(renderer):
    spec = H.HazeSpec(enabled=True, visibility_m=30.0)
    plume = P.PlumeSpec(source_m=(0.3, 3.0, -1.6), rate_m=1.5, spread_m=0.3, spread_growth=0.2, scale_height_m=2.0)
    grid = P.haze_grid(spec, (plume,), (-2.0, -0.5, -2.0), (2.0, 6.5, 2.0), (40, 70, 40))
    cam = _orthographic((0, 0, 0), (0, 1, 0), (0, 0, 1), HALF_VIEW_M)
    cam["medium"] = H.medium_ref()
    d = {"type": "scene", "integrator": {"type": "volpath", "max_depth": 1}, "camera": cam,
         H.MEDIUM_ID: P.medium_dict(spec, grid),
         "panel": _panel((0, DISTANCE_M, 0), (0, -1, 0), 2.0, 2.0, emitter={"type": "area", "radiance": 1.0})}
    scene = adapter.load_scene(d)
    ours = integrators.for_scene(scene, d["integrator"])  # HazePath: delta-tracked free flight
    assert ours is not None and ours.to_string().startswith("HazePath")
    img = adapter.render(scene, spp=1024, seed=5, integrator=ours if renderer == "HazePath" else None)[..., 1]
    n = img.shape[0]
    # pixel centres: this camera's local +x is world -x and image left (mitsuba.md), so columns run
    # along world +x; rows go down from +z
    u = (np.arange(n) + 0.5) / n * 2 * HALF_VIEW_M - HALF_VIEW_M
    X, Z = np.meshgrid(u, -u, indexing="xy")
    o = np.stack([X.ravel(), np.zeros(X.size), Z.ravel()], axis=1)
    e = o + np.array([0.0, DISTANCE_M, 0.0])
    expected = np.exp(-P.optical_depth(grid, o, e, step_m=0.02)).reshape(n, n)
    blocks = lambda a: a.reshape(n // BLOCK, BLOCK, n // BLOCK, BLOCK).mean(axis=(1, 3))  # noqa: E731
    np.testing.assert_allclose(blocks(img), blocks(expected), rtol=0.02)
    assert abs(img.mean() / expected.mean() - 1.0) < 0.005
    assert blocks(expected).max() / blocks(expected).min() > 1.2  # the plume shows: not a uniform haze
