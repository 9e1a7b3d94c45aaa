"""The hall's integrator renders what Mitsuba's ``path`` renders, only faster and with less noise.

Expected values come from Mitsuba's own ``path`` integrator at the same ``max_depth``: both are
unbiased estimators of the same path-length-limited light transport, so their block means must
agree within their Monte-Carlo noise (the statistical comparison of Mitsuba's render tests:
a z-test per block, with the noise measured from two seeds).
"""
from __future__ import annotations

import numpy as np
import pytest

from harness.render import backend, integrators
from harness.render.adapter import load_scene, render
from harness.render.hall import HallRenderer
from scenes.scenario import load_preset

#: Largest |z| allowed over all blocks and channels (about 100-150 tests: a 4.5-sigma bound fails
#: by chance with probability ~1e-3 when the two estimators agree).
MAX_BLOCK_Z = 4.5

BLOCK_PX = 8


def _blocks(img: np.ndarray) -> np.ndarray:
    h, w = (s - s % BLOCK_PX for s in img.shape[:2])
    b = img[:h, :w].reshape(h // BLOCK_PX, BLOCK_PX, w // BLOCK_PX, BLOCK_PX, -1)
    return b.mean(axis=(1, 3))


def _block_z(ours: tuple[np.ndarray, np.ndarray], ref: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """z of (ours - ref) per block: noise of a block mean from two same-spp renders of each."""
    def mean_and_var(a, b):
        # (a - b)^2 / 2 estimates one render's per-pixel variance; a block mean of the average of
        # the two renders has that variance / (2 * pixels per block).
        var_px = (a - b) ** 2 / 2.0
        return _blocks((a + b) / 2.0), _blocks(var_px) / (2.0 * BLOCK_PX ** 2)
    m1, v1 = mean_and_var(*ours)
    m2, v2 = mean_and_var(*ref)
    return (m1 - m2) / np.sqrt(v1 + v2 + 1e-30)


def _pair(scene, integrator, *, spp, sensor=0):
    return tuple(render(scene, spp=spp, seed=s, sensor=sensor, integrator=integrator) for s in (1, 2))


def _small_open_scene(max_depth: int) -> dict:
    """Every emitter kind the hall can have: a spot, a point lamp, an area panel, sun and sky."""
    def T(m):
        return backend.mitsuba().ScalarTransform4f(m)
    mi = backend.mitsuba()
    grey = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.5, 0.45, 0.4]}}
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": max_depth},
        "sensor": {"type": "perspective", "fov": 50.0,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, -3, 1.4], target=[0, 0, 0.9], up=[0, 0, 1]),
                   "film": {"type": "hdrfilm", "width": 48, "height": 32, "rfilter": {"type": "box"},
                            "pixel_format": "rgb"},
                   "sampler": {"type": "multijitter", "sample_count": 16}},
        "floor": {"type": "rectangle", "to_world": T(mi.ScalarTransform4f().scale(3.0)), "bsdf": grey},
        "wall": {"type": "rectangle", "bsdf": grey,
                 "to_world": T(mi.ScalarTransform4f().translate([0, 1.5, 0.6]).rotate([1, 0, 0], 90).scale([3.0, 0.6, 1.0]))},
        "box": {"type": "cube", "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.2, 0.6, 0.3]}},
                "to_world": T(mi.ScalarTransform4f().translate([0.3, 0.2, 0.4]).scale(0.4))},
        "panel": {"type": "rectangle", "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0] * 3}},
                  "to_world": T(mi.ScalarTransform4f().translate([-0.6, 0.0, 1.75]).rotate([1, 0, 0], 180).scale(0.3)),
                  "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [8.0, 7.0, 6.0]}}},
        "bulb": {"type": "point", "position": [1.0, -0.5, 1.5], "intensity": {"type": "rgb", "value": [3.0, 3.0, 3.0]}},
        "spot": {"type": "spot", "cutoff_angle": 40.0, "beam_width": 30.0,
                 "to_world": mi.ScalarTransform4f().look_at(origin=[0, -1, 3], target=[0, 0.5, 0], up=[0, 1, 0]),
                 "intensity": {"type": "rgb", "value": [6.0, 5.0, 4.0]}},
        "sun": {"type": "directional", "direction": [0.4, 0.5, -0.75], "irradiance": {"type": "rgb", "value": [1.5] * 3}},
        "sky": {"type": "constant", "radiance": {"type": "rgb", "value": [0.1, 0.15, 0.2]}},
    }


@pytest.mark.parametrize("max_depth", [1, 2, 3])
def test_agrees_with_mitsuba_path_for_every_emitter_kind(max_depth):
    mi = backend.mitsuba()
    d = _small_open_scene(max_depth)
    scene = load_scene(d)
    ours = integrators.for_scene(scene, d["integrator"])
    assert ours is not None, integrators.qualifies(scene, d["integrator"])
    a = _pair(scene, ours, spp=1024)
    b = _pair(scene, mi.load_dict(d["integrator"]), spp=1024)
    z = _block_z(a, b)
    assert np.abs(z).max() < MAX_BLOCK_Z, f"max |z| {np.abs(z).max():.2f} at depth {max_depth}"
    # The comparison has power: one bounce more or less is seen at this noise.
    if max_depth > 1:
        shallower = _pair(scene, integrators.for_scene(scene, {"type": "path", "max_depth": max_depth - 1}), spp=1024)
        assert np.abs(_block_z(shallower, b)).max() > 3 * MAX_BLOCK_Z


@pytest.fixture(scope="module")
def small_hall():
    return HallRenderer(load_preset("paper-lab", overrides=["render.resolution_scale=0.125", "render.max_depth=3"]))


@pytest.mark.parametrize("which,sensor", [("stereo_camera", 0), ("sway_camera", 1)])
def test_hall_matches_mitsuba_path_with_less_noise(small_hall, which, sensor):
    mi = backend.mitsuba()
    r = small_hall
    assert r.integrator is not None, "the paper-lab hall should qualify for the diffuse integrator"
    ours = _pair(r.scene, r.integrator, spp=256, sensor=sensor)
    ref = _pair(r.scene, mi.load_dict({"type": "path", "max_depth": 3}), spp=256, sensor=sensor)
    z = _block_z(ours, ref)
    assert np.abs(z).max() < MAX_BLOCK_Z
    noise_ours = np.median(np.abs(ours[0] - ours[1]))
    noise_ref = np.median(np.abs(ref[0] - ref[1]))
    assert noise_ours < 0.8 * noise_ref, (noise_ours, noise_ref)


def test_non_qualifying_scenes_fall_back():
    d = _small_open_scene(3)
    scene = load_scene(d)
    assert "max_depth" in integrators.qualifies(scene, {"type": "path", "max_depth": integrators.MAX_DEPTH + 1})
    assert "plain path" in integrators.qualifies(scene, {"type": "path", "max_depth": 3, "hide_emitters": True})
    assert "plain path" in integrators.qualifies(scene, {"type": "volpath", "max_depth": 3})
    d["box"]["bsdf"] = {"type": "roughplastic"}
    glossy = load_scene(d)
    assert "non-diffuse" in integrators.qualifies(glossy, d["integrator"])
    assert integrators.for_scene(glossy, d["integrator"]) is None
