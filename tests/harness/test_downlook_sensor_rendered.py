"""The production 2-axis sensor on rendered down-looking frames.

Paper-lab: tiny frames (160 x 120, 16 spp; the target's radius about 11 px at 2 m), the rig's design
values as the calibration (:func:`harness.experiment.downlook.nominal_calibration`), twelve sways
drawn from a seeded generator within +-10 deg per axis at a 2 m rope, no ambient light in the band.
The conditions the requirements name (slow): rope 2 and 10 m in a hall tall enough, at night, with
2000 lx leaking into the band and in haze, through a cos^4 lens whose flat field the calibration
fits from a flat-field frame. Truth: the rendered pose (:func:`harness.render.downlook.target_truth`).
Run with ``-s`` to see the figures.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from harness.camera.sensor import CameraSensor, LensSpec
from harness.experiment.downlook import (capture_downlook_frames, downlook_camera_sensor_spec, flat_field_frame,
                                         nominal_calibration)
from harness.render.downlook import DownlookRenderer
from scenes import haze
from scenes.rig import reference_pose
from scenes.scenario import load_preset
from sensors.sway import DownlookSwaySensor

#: The required bounds per axis [deg], the dropout share, and the figure to beat 5x (SIMOCRANE CenSOR:
#: ~1 mm per 1 m of distance) [deg].
RMSE_DEG, BIAS_DEG, MAX_DEG, DROPOUT_SHARE, CENSOR_DEG = 0.01, 0.005, 0.03, 0.01, 0.057
HAZE_RMSE_DEG = 0.03
SCENE = ["downlook.enabled=true", "render.resolution_scale=0.25", "render.spp=16", "rope.length_m=2.0",
         "downlook.target.radius_m=0.08", "downlook.target.marker_radius_m=0.02",
         "downlook.target.marker_offset_m=0.15"]
EXPOSURE_S = 2e-5   # the target's plateau at about 40 % of full scale at 2 m
N_SWAYS = 12


@pytest.fixture(scope="module")
def rendered():
    scn = load_preset("paper-lab", overrides=SCENE)
    rng = np.random.default_rng(15)
    ref = reference_pose(scn)
    poses = [ref.moved(sway_x_deg=float(a), sway_y_deg=float(b), rope_length_m=2.0)
             for a, b in rng.uniform(-10.0, 10.0, size=(N_SWAYS, 2))]
    renderer = DownlookRenderer(scn, poses[0])
    images = []
    for i, p in enumerate(poses):
        renderer.set_crane_pose(p)
        images.append(renderer.radiance(spp=16, seed=i))
    return scn, poses, images


def _errors(scn, poses, images, lens: LensSpec, *, flat_field: bool = False, exposure_s: float = EXPOSURE_S):
    """Per-axis RMSE, bias and max error [deg] and the dropout share of a fresh sensor on each frame."""
    cam = CameraSensor(downlook_camera_sensor_spec(scn, exposure_s=exposure_s, lens=lens))
    frames, truth = capture_downlook_frames(scn, poses, images, cam, seed=0)
    sensor_cal = nominal_calibration(scn, black_level_dn=cam.spec.black_level_dn,
                                     flat_field=flat_field_frame(cam, seed=99) if flat_field else None)
    err, reasons = [], []
    for f, t in zip(frames, truth):
        r = DownlookSwaySensor(sensor_cal).measure(f)
        if r:
            err.append((r.sway_x_deg - t["sway_x_deg"], r.sway_y_deg - t["sway_y_deg"]))
        else:
            reasons.append(f"{r.reason}: {r.detail}")
    stats = _stats(np.array(err).reshape(-1, 2), len(reasons) / len(frames))
    print(f"\n{lens}, flat field {flat_field}: {_figures(stats)}, dropouts {len(reasons)}/{len(frames)} {reasons}")
    return stats


def _stats(e: np.ndarray, dropouts: float = 0.0) -> dict:
    """Per-axis RMSE, bias and max [deg] of (n, 2) errors, with the dropout share."""
    return {"rmse_deg": np.sqrt((e ** 2).mean(axis=0)), "bias_deg": e.mean(axis=0), "max_deg": np.abs(e).max(axis=0),
            "dropouts": dropouts}


def _figures(stats: dict) -> str:
    return ", ".join(f"{k} (x, y) = ({stats[k][0]:.4f}, {stats[k][1]:.4f})" for k in ("rmse_deg", "bias_deg", "max_deg"))


def _within_issue_bounds(stats, rmse_deg: float = RMSE_DEG) -> bool:
    return bool(stats["dropouts"] <= DROPOUT_SHARE and np.all(stats["rmse_deg"] <= rmse_deg)
                and np.all(np.abs(stats["bias_deg"]) <= BIAS_DEG) and np.all(stats["max_deg"] <= MAX_DEG))


def test_flat_field_camera_meets_the_issue_bounds(rendered):
    """A lens without cos^4 fall-off: the target's plateau is as uniform as its radiance."""
    assert _within_issue_bounds(_errors(*rendered, LensSpec(f_number=8.0, focal_length_mm=8.0, cos4_falloff=False)))


def test_vignetting_is_what_limits_a_real_lens(rendered):
    """With cos^4 fall-off (a real lens) and no flat field in the calibration the sensor takes the
    disc's plateau as uniform, the fall-off tilts it and the coverage centroid moves toward the
    image centre: several times the error of the same renders through a flat-field lens."""
    flat = _errors(*rendered, LensSpec(f_number=8.0, focal_length_mm=8.0, cos4_falloff=False))
    real = _errors(*rendered, LensSpec(f_number=8.0, focal_length_mm=8.0, cos4_falloff=True))
    assert real["rmse_deg"].max() > 3 * flat["rmse_deg"].max()


def test_a_flat_field_calibration_meets_the_issue_bounds_with_a_real_lens(rendered):
    """The same cos^4 lens with the relative illumination fitted at commissioning from a flat-field
    frame (a uniform radiance through the camera model: no scene, no truth) in the calibration."""
    real = _errors(*rendered, LensSpec(f_number=8.0, focal_length_mm=8.0, cos4_falloff=True), flat_field=True)
    assert _within_issue_bounds(real)


def test_tracking_a_motion_blurred_elliptical_sway():
    """The sensor as a stream (one instance, tracking) on a free elliptical 2-axis sway of the
    pendulum (6 deg in x, about 3 deg in y at 2 m), 8 frames at 20 Hz, 2 ms exposures, each the mean
    of 4 sub-frame renders; flat-field lens; truth at mid-exposure. Bounded by the required figures."""
    from harness.experiment.downlook import render_downlook_sequence
    scn = load_preset("paper-lab", overrides=[
        *SCENE, "sway_sequence.initial_sway_x_deg=6.0", "sway_sequence.initial_rate_y_deg_s=6.6",
        "sway_sequence.timing.frame_rate_hz=20.0", "sway_sequence.timing.n_frames=8",
        "sway_sequence.timing.blur_samples=4", "downlook.illuminator.radiant_intensity_w_sr=0.01"])
    cam = CameraSensor(downlook_camera_sensor_spec(scn, exposure_s=2e-3, lens=LensSpec(
        f_number=8.0, focal_length_mm=8.0, cos4_falloff=False)))
    frames, truth = render_downlook_sequence(scn, cam, seed=1)
    sensor = DownlookSwaySensor(nominal_calibration(scn, black_level_dn=cam.spec.black_level_dn))
    err = []
    for f, t in zip(frames, truth):
        r = sensor.measure(f)
        assert r, f"no measurement: {r.reason}: {r.detail}"
        err.append((r.sway_x_deg - t["sway_x_deg"], r.sway_y_deg - t["sway_y_deg"]))
    e = np.array(err)
    assert np.ptp([t["sway_y_deg"] for t in truth]) > 1.0          # it does sway in both axes
    stats = _stats(e)
    print(f"\nsequence: {_figures(stats)}")
    assert _within_issue_bounds(stats)


#: The conditions' hall: industrial-bay with its runway raised to 12.5 m (hall 14 m) so that a 10 m rope
#: hangs free, one stereo board only (the nearer boards stand on 4 m pedestals under the camera and hide
#: a 10 m rope's target), the target of the small frames above.
TALL = ["crane.runway_height_m=12.5", "hall.size_m=[20.0, 40.0, 14.0]",
        "markers.markers=[{range_m=8.8, image_target_frac=[0.18, 0.22]}]", "downlook.enabled=true",
        "downlook.target.radius_m=0.08", "downlook.target.marker_radius_m=0.02", "downlook.target.marker_offset_m=0.15"]
#: rope length [m] -> render.resolution_scale: the target's image radius 11 px at 2 m (160 x 120), 4.4 px
#: at 10 m (320 x 240, the 640 x 480 camera at half size)
SCALES = {2.0: 0.25, 10.0: 0.5}
#: the light in the camera's band, as render passes (overrides, spp) whose radiances add: the illuminator
#: alone, plus for ambient the hall's lamps at 2000 lx leaking through the filter at daylight's 5e-4 W/lm
#: (scenes.downlook) with the illuminator off. Light adds linearly, so the sum is the lit frame; one pass
#: with both would give the illuminator 1/19 of the emitter samples among the 18 lamps (measured at
#: 64 spp: the plateau quantised in quarters, RMSE 0.014 deg from render noise alone).
AMBIENT_2000LX = ["lighting.target_illuminance_lux=2000", "downlook.ambient_in_band_w_per_lm=5e-4",
                  "downlook.illuminator.enabled=false"]
LIGHTS = {"night": [((), 16)], "ambient_2000lx": [((), 16), (AMBIENT_2000LX, 16)]}
N_POSES = 6
REAL_LENS = LensSpec(f_number=8.0, focal_length_mm=8.0, cos4_falloff=True)


def _exposure_s(length_m: float, scale: float) -> float:
    """What auto-exposure on the target gives: its plateau at ~40 % of full scale (the retroreflected
    radiance falls as 1 / L^2, a pixel's area as scale^-2)."""
    return EXPOSURE_S * (length_m / 2.0) ** 2 * (scale / 0.25) ** 2


def _scenario(length_m: float, extra=()):
    scale = SCALES[length_m]
    return load_preset("industrial-bay", overrides=[*TALL, f"render.resolution_scale={scale}",
                                                    f"rope.length_m={length_m}", *extra])


def _poses(scn, length_m: float, n: int):
    rng = np.random.default_rng(15)
    ref = reference_pose(scn)
    return [ref.moved(sway_x_deg=float(a), sway_y_deg=float(b), rope_length_m=length_m)
            for a, b in rng.uniform(-10.0, 10.0, size=(n, 2))]


def _render(scn, poses, spp: int):
    renderer = DownlookRenderer(scn, poses[0])
    images = []
    for i, p in enumerate(poses):
        renderer.set_crane_pose(p)
        images.append(renderer.radiance(spp=spp, seed=i))
    return images


@lru_cache(maxsize=None)
def _condition(light: str, length_m: float) -> dict:
    scn = _scenario(length_m)
    poses = _poses(scn, length_m, N_POSES)
    images = np.sum([_render(_scenario(length_m, extra), poses, spp) for extra, spp in LIGHTS[light]], axis=0)
    print(f"\n{light}, rope {length_m} m:", end="")
    return _errors(scn, poses, list(images), REAL_LENS, flat_field=True,
                   exposure_s=_exposure_s(length_m, SCALES[length_m]))


@pytest.mark.slow
@pytest.mark.parametrize("length_m", sorted(SCALES))
@pytest.mark.parametrize("light", sorted(LIGHTS))
def test_rendered_conditions_meet_the_issue_bounds(light, length_m):
    """Free 2-axis sway within +-10 deg: RMSE, bias, max and dropouts within the required figures."""
    assert _within_issue_bounds(_condition(light, length_m))


@pytest.mark.slow
@pytest.mark.parametrize("length_m", sorted(SCALES))
@pytest.mark.parametrize("light", sorted(LIGHTS))
def test_five_times_better_than_censor(light, length_m):
    """Every frame's error below a fifth of CenSOR's ~0.057 deg (the stricter reading of "5x better":
    the worst frame, not the RMSE)."""
    assert np.all(_condition(light, length_m)["max_deg"] <= CENSOR_DEG / 5)


def _target_radiance(image: np.ndarray) -> float:
    """The target's plateau in a render: the 99.5th percentile of luminance (the target is ~2 % of the frame)."""
    return float(np.percentile(image @ np.array([0.2126, 0.7152, 0.0722]), 99.5))


@pytest.mark.slow
def test_rendered_haze_meets_its_bound():
    """15 m visibility: first that the frames do carry the haze (the target dimmed by the two-way
    transmittance, plus a little in-scatter), then RMSE <= 0.03 deg per axis and the other bounds.
    At 16 spp each sample returns through the medium or not: the plateau has ~14 % per-pixel noise
    and single samples scattered back (fireflies) above it, which the sensor must stand."""
    length_m, spp = 2.0, 16
    hazy = _scenario(length_m, ["haze.enabled=true", "haze.visibility_m=15.0"])
    clear = _scenario(length_m)
    pose = _poses(clear, length_m, 1)
    ratio = _target_radiance(_render(hazy, pose, spp)[0]) / _target_radiance(_render(clear, pose, spp)[0])
    transmittance = np.exp(-2.0 * haze.sigma_t_per_m(15.0) * length_m)
    print(f"\nhazy / clear target radiance {ratio:.3f} (transmittance {transmittance:.3f})")
    assert ratio < 0.5 * (1.0 + transmittance)
    poses = _poses(hazy, length_m, N_POSES)
    stats = _errors(hazy, poses, _render(hazy, poses, spp), REAL_LENS, flat_field=True,
                    exposure_s=_exposure_s(length_m, SCALES[length_m]) / transmittance)
    assert _within_issue_bounds(stats, HAZE_RMSE_DEG)
