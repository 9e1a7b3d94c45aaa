"""The hazy hall's integrator (HazePath) renders what Mitsuba's ``volpath`` renders, with less noise.

Unbiasedness as for DiffusePath (tests/harness/test_integrators.py): block z-tests of the two
estimators of the same path-length-limited transport, the noise measured from two seeds each, at
several visibilities and depths (the hall: its image mean against volpath's, the noise from the
spread across seeds, see test_hazy_hall_mean_matches_volpath); then analytic checks (Beer-Lambert,
an absorbing layer) that need no reference renderer at all. Koschmieder's check (test_haze_render)
needs a haze layer under a null-BSDF boundary, which HazePath does not cover: it stays with volpath
(tested below). Without the boundary it does not hold in Mitsuba: the sun sits at a distance that
grows with a point's distance from the scene's centre (2 |p - c|, measured), so an endless haze is
not uniformly lit.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.render import backend, integrators, volumetric
from harness.render.adapter import load_scene, render
from harness.render.hall import HallRenderer
from scenes import haze as H
from scenes.scenario import load_preset
from tests.harness.test_haze_render import _orthographic, _panel, koschmieder_contrast
from tests.harness.test_integrators import MAX_BLOCK_Z, _block_z, _pair, _small_open_scene

#: The required tolerance for the absorption-only golden scene.
GOLDEN_TOL = 0.005


def _hazy_open_scene(visibility_m: float, max_depth: int) -> dict:
    """The small open scene of every lamp kind, without its sky (see volumetric.qualifies), in haze."""
    d = _small_open_scene(2)
    del d["sky"]
    return H.add_haze(d, H.HazeSpec(enabled=True, visibility_m=visibility_m), max_depth=max_depth)


@pytest.mark.parametrize("visibility_m,max_depth", [(5.0, 2), (20.0, 2), (60.0, 2), (20.0, 3), (5.0, 8), (20.0, 8)])
def test_agrees_with_volpath(visibility_m, max_depth):
    d = _hazy_open_scene(visibility_m, max_depth)
    scene = load_scene(d)
    ours = integrators.for_scene(scene, d["integrator"])
    assert ours is not None and ours.to_string().startswith("HazePath"), volumetric.qualifies(scene, d["integrator"])
    a = _pair(scene, ours, spp=256)
    b = _pair(scene, None, spp=256)
    z = _block_z(a, b)
    assert np.abs(z).max() < MAX_BLOCK_Z, f"max |z| {np.abs(z).max():.2f} at V={visibility_m} m, depth {max_depth}"
    assert np.median(np.abs(a[0] - a[1])) < np.median(np.abs(b[0] - b[1]))
    if max_depth == 3:  # the comparison has power: one scattering order less is seen
        shallower = _pair(scene, volumetric.for_scene(scene, {"type": "volpath", "max_depth": 2}), spp=256)
        assert np.abs(_block_z(shallower, b)).max() > 3 * MAX_BLOCK_Z


def _plume_open_scene(max_depth: int, rate_m: float = 1.0) -> dict:
    """The small open scene in a 20 m haze with a dust plume rising from the floor beside the box
    (peak σt 1.9/m at the source, ten times the background), on a grid over most of the scene."""
    d = _small_open_scene(2)
    del d["sky"]
    plume = H.PlumeSpec(source_m=(0.2, 0.3, 0.0), rate_m=rate_m, spread_m=0.3, spread_growth=0.3, scale_height_m=1.5)
    spec = H.HazeSpec(enabled=True, visibility_m=20.0, plumes=(plume,))
    return H.add_haze(d, spec, max_depth=max_depth, bounds_m=((-1.6, -3.2, -0.1), (1.6, 1.6, 3.2)))


@pytest.mark.parametrize("max_depth", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_plume_agrees_with_volpath(max_depth):
    """Ratio-tracked transmittance and delta-tracked free flight through a grid medium; the grid
    ends inside the scene (the camera's rays leave it), where the haze must end too."""
    d = _plume_open_scene(max_depth)
    scene = load_scene(d)
    ours = integrators.for_scene(scene, d["integrator"])
    assert ours is not None and ours.to_string().startswith("HazePath"), volumetric.qualifies(scene, d["integrator"])
    a = _pair(scene, ours, spp=256)
    b = _pair(scene, None, spp=256)
    z = _block_z(a, b)
    assert np.abs(z).max() < MAX_BLOCK_Z, f"max |z| {np.abs(z).max():.2f} at depth {max_depth}"
    assert np.median(np.abs(a[0] - a[1])) < np.median(np.abs(b[0] - b[1]))
    # The comparison has power: the plume itself is seen at this noise (measured: max |z| 11.8 at depth 3).
    without = load_scene(_plume_open_scene(max_depth, rate_m=0.0))
    assert np.abs(_block_z(_pair(without, integrators.for_scene(without, d["integrator"]), spp=256), b)).max() \
        > 2 * MAX_BLOCK_Z


@pytest.fixture(scope="module")
def hazy_hall():
    return HallRenderer(load_preset("paper-lab", overrides=[
        "render.resolution_scale=0.125", "haze.enabled=true", "haze.visibility_m=20.0"]))


#: The hall's bias check: |z| bound on the image mean, and the largest standard error of the
#: HazePath / volpath ratio it may have (a 1 % bias then shows as z >= 4).
HALL_MAX_Z = 4.0
HALL_MAX_RATIO_SE = 0.0025


def _seed_means(scene, integrator, *, spp: int, seeds: range) -> np.ndarray:
    """The image mean (pixels and channels) of one render per seed."""
    return np.array([render(scene, spp=spp, seed=s, integrator=integrator).mean(dtype=np.float64) for s in seeds])


@pytest.mark.slow
def test_hazy_hall_mean_matches_volpath():
    """HazePath's hall image mean against volpath's, the noise from the spread across seeds.

    Not a block z-test of two renders each: volpath's next-event estimate from a free-flight point
    near a point or spot lamp goes as 1/r^2, so its samples have a tail of index 3/2 (Hill
    estimate 1.4-1.7 on its pixels; HazePath's 1.9-2.6) and no finite variance. A block's mean and
    its within-render variance estimate then rise together (correlation 0.8-0.9 over seed pairs):
    at 40x30, depth 3, 1024 spp, 16 pairs, that test's block z had mean +0.62 and 4.7 % of the
    blocks above 3 (Gaussian: 0.13 %) where the image means agree within 0.16 % ± 0.12 % (64
    volpath seeds, 32 HazePath's, 1024 spp each); at depth 8 within 0.09 % ± 0.19 %, with block z
    mean +0.72, 6.8 % above 3 and a largest 5.15 (the bound was 4.5). Here the statistic is the image mean, whose
    per-seed spread is measured. At these counts, drawn as subsets of those 96 renders: ratio SE
    0.19 % (above the cap in 0 of 4000 draws), |z| > 4 in 0.3 % of draws (0.1 % with the 0.16 %
    offset taken out), and a +1 % / -1 % bias is caught in 98 % / 80 % (z 6.5 / -4.6 on average;
    volpath's heavy tail keeps its means low, so the test is weaker against a low HazePath).
    Depth 3: the scattering orders beyond the first through the loop, at less than a third of
    depth 8's cost per seed for volpath's noise (at depth 8 its per-seed spread is 1.5 % at 1024
    spp against 0.93 % at depth 3)."""
    r = HallRenderer(load_preset("paper-lab", overrides=[
        "render.resolution_scale=0.0625", "haze.enabled=true", "haze.visibility_m=20.0"]))
    ours = volumetric.for_scene(r.scene, {"type": "volpath", "max_depth": 3})
    ref = backend.mitsuba().load_dict({"type": "volpath", "max_depth": 3})
    a = _seed_means(r.scene, ours, spp=1024, seeds=range(100, 104))
    b = _seed_means(r.scene, ref, spp=1024, seeds=range(200, 228))
    var_a, var_b = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    ratio = a.mean() / b.mean()
    ratio_se = ratio * math.sqrt(var_a / a.mean() ** 2 + var_b / b.mean() ** 2)
    assert ratio_se < HALL_MAX_RATIO_SE, f"the check lost its power: ratio SE {ratio_se:.4f}"
    z = (a.mean() - b.mean()) / math.sqrt(var_a + var_b)
    assert abs(z) < HALL_MAX_Z, f"HazePath / volpath = {ratio:.4f} ± {ratio_se:.4f} (z {z:.2f})"


def test_hazy_hall_has_less_noise_than_volpath(hazy_hall):
    """The noise of the hall at max_depth 8 (its bias, at max_depth 3: test_hazy_hall_mean_matches_volpath)."""
    r = hazy_hall
    assert r.integrator is not None and r.integrator.to_string().startswith("HazePath"), r.integrator_name
    ours = _pair(r.scene, r.integrator, spp=64)
    ref = _pair(r.scene, None, spp=64)
    # Measured 0.49 (0.56 with Russian roulette from vertex 4): the multiply scattered light
    # (max_depth 8) keeps half of volpath's noise; at max_depth 2 the noise falls tenfold
    # (test_single_scattering_hall_noise_is_a_tenth_of_volpath's).
    assert np.median(np.abs(ours[0] - ours[1])) < 0.85 * np.median(np.abs(ref[0] - ref[1]))
    # No fireflies: the mean per-pixel variance, which the few brightest samples dominate. Measured
    # 118 against volpath's 1405 (this render; earlier 63 against 701); 3139 with lamps picked by
    # their light at the segment's closest point.
    assert np.mean(np.square(ours[0] - ours[1])) < 0.3 * np.mean(np.square(ref[0] - ref[1]))


def test_single_scattering_hall_noise_is_a_tenth_of_volpath(hazy_hall):
    """Single scattering (max_depth 2), where the equiangular lamp sampling does its work."""
    mi = backend.mitsuba()
    r = hazy_hall
    ours = _pair(r.scene, volumetric.for_scene(r.scene, {"type": "volpath", "max_depth": 2}), spp=64)
    ref = _pair(r.scene, mi.load_dict({"type": "volpath", "max_depth": 2}), spp=64)
    assert np.abs(_block_z(ours, ref)).max() < MAX_BLOCK_Z
    assert np.median(np.abs(ours[0] - ours[1])) < 0.15 * np.median(np.abs(ref[0] - ref[1]))


def _panel_scene(distance_m: float, spec: H.HazeSpec, max_depth: int) -> dict:
    scene = {"type": "scene", "integrator": {"type": "path"},
             "camera": _orthographic((0, 0, 0), (0, 1, 0), (0, 0, 1), 0.1),
             "panel": _panel((0, distance_m, 0), (0, -1, 0), 0.5, 0.5, emitter={"type": "area", "radiance": 1.0})}
    return H.add_haze(scene, spec, max_depth=max_depth)


@pytest.mark.parametrize("convention, distance_m", [("wmo-5%", 10.0), ("koschmieder-2%", 10.0), ("wmo-5%", 20.0)])
def test_unscattered_transmittance_is_beer_lambert(convention, distance_m):
    """test_haze_render's Beer-Lambert check, rendered by HazePath (max_depth 1: unscattered light)."""
    spec = H.HazeSpec(enabled=True, visibility_m=30.0, albedo=0.9, g=0.7, convention=convention)
    d = _panel_scene(distance_m, spec, 1)
    scene = load_scene(d)
    ours = integrators.for_scene(scene, d["integrator"])
    assert ours is not None
    measured = float(render(scene, spp=64, seed=7, integrator=ours)[..., 1].mean())
    assert measured == pytest.approx(math.exp(-spec.sigma_t_per_m * distance_m), rel=0.01)


@pytest.mark.parametrize("optical_depth", [0.5, 2.0])
def test_absorbing_layer_is_golden(optical_depth):
    """Absorption only (albedo 0) at full depth 8: the panel seen through a layer of optical depth
    τ reads exp(-τ) within 0.5 %; every scattering term must vanish, not only the first."""
    spec = H.HazeSpec(enabled=True, visibility_m=30.0, albedo=0.0)
    distance_m = optical_depth / spec.sigma_t_per_m
    d = _panel_scene(distance_m, spec, 8)
    scene = load_scene(d)
    img = render(scene, spp=16, seed=3, integrator=integrators.for_scene(scene, d["integrator"]))
    assert float(img[..., 1].mean()) == pytest.approx(math.exp(-optical_depth), rel=GOLDEN_TOL)


def test_scenes_it_does_not_cover_keep_volpath():
    with_sky = H.add_haze(_small_open_scene(2), H.HazeSpec(enabled=True, visibility_m=20.0), max_depth=3)
    assert "sky" in volumetric.qualifies(load_scene(with_sky), with_sky["integrator"])
    d = _hazy_open_scene(20.0, 3)
    assert "max_depth" in volumetric.qualifies(load_scene(d), {"type": "volpath", "max_depth": volumetric.MAX_DEPTH + 1})
    assert "plain volpath" in volumetric.qualifies(load_scene(d), {"type": "volpath", "max_depth": 3, "hide_emitters": True})
    bounded = dict(d, boundary={"type": "rectangle", "bsdf": {"type": "diffuse"}, "interior": H.medium_ref()})
    assert "bounds a medium" in volumetric.qualifies(load_scene(bounded), d["integrator"])
    clear = _small_open_scene(2)
    assert "not in a medium" in volumetric.qualifies(load_scene(clear), {"type": "volpath", "max_depth": 2})
    assert integrators.for_scene(load_scene(clear), clear["integrator"]).to_string().startswith("DiffusePath")



def test_koschmieder_scene_keeps_volpath(monkeypatch):
    """test_haze_render's Koschmieder scene (built by its own builder) is left to volpath."""
    import tests.harness.test_haze_render as T
    seen = []
    monkeypatch.setattr(T.render, "load_scene", lambda d: seen.append(d) or load_scene(d))
    koschmieder_contrast(5.0, max_depth=2, spp=1, seed=0)
    reason = volumetric.qualifies(load_scene(seen[0]), seen[0]["integrator"])
    assert reason is not None and "BSDF" in reason


@pytest.mark.slow
@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "measured 2470x the clear view's time at equal noise (160x120, 20 m, max_depth 8, load ~6; 2900x with "
    "Russian roulette from vertex 4 in the same run; volpath 24800x) vs the bound 2x: the multiply "
    "scattered light"))
def test_hazy_view_costs_at_most_twice_the_clear_one_at_equal_noise():
    """The speed bound, priced as ``craneval bench render`` does (80x60 here, the same lens)."""
    from harness.benchmarks.render import _at_bound_ms, _experiment
    from harness.experiment.spec import camera_sensor_spec
    cost = {}
    for name, haze, spp in (("clear", False, 64), ("haze", True, 16)):
        exp = _experiment(0.125, haze)
        r = HallRenderer(exp.scenario)
        assert r.integrator is not None
        render(r.scene, spp=1, seed=0, integrator=r.integrator)  # kernel compilation
        cost[name] = _at_bound_ms(r, r.integrator, camera_sensor_spec(exp, "stereo"), spp)[0]
    assert cost["haze"] <= 2.0 * cost["clear"], f"{cost['haze'] / cost['clear']:.0f}x"
