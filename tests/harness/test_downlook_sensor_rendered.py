"""The production 2-axis sensor on rendered down-looking frames of the paper-lab hall.

Tiny frames (160 x 120, 16 spp; the target's radius about 11 px at 2 m), the rig's design values as
the calibration (:func:`harness.experiment.downlook.nominal_calibration`), twelve sways drawn from a
seeded generator within +-10 deg per axis at a 2 m rope, no ambient light in the band. Truth: the
rendered pose (:func:`harness.render.downlook.target_truth`). Run with ``-s`` to see the figures.
"""
from __future__ import annotations

import numpy as np
import pytest

from harness.camera.sensor import CameraSensor, LensSpec
from harness.experiment.downlook import (capture_downlook_frames, downlook_camera_sensor_spec, flat_field_frame,
                                         nominal_calibration)
from harness.render.downlook import DownlookRenderer
from scenes.rig import reference_pose
from scenes.scenario import load_preset
from sensors.sway import DownlookSwaySensor

#: The required bounds per axis [deg].
RMSE_DEG, BIAS_DEG, MAX_DEG = 0.01, 0.005, 0.03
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


def _errors(scn, poses, images, lens: LensSpec, *, flat_field: bool = False):
    cam = CameraSensor(downlook_camera_sensor_spec(scn, exposure_s=EXPOSURE_S, lens=lens))
    frames, truth = capture_downlook_frames(scn, poses, images, cam, seed=0)
    sensor_cal = nominal_calibration(scn, black_level_dn=cam.spec.black_level_dn,
                                     flat_field=flat_field_frame(cam, seed=99) if flat_field else None)
    err = []
    for f, t in zip(frames, truth):
        r = DownlookSwaySensor(sensor_cal).measure(f)
        assert r, f"no measurement: {r.reason}: {r.detail}"
        err.append((r.sway_x_deg - t["sway_x_deg"], r.sway_y_deg - t["sway_y_deg"]))
    e = np.array(err)
    stats = {"rmse_deg": np.sqrt((e ** 2).mean(axis=0)), "bias_deg": e.mean(axis=0), "max_deg": np.abs(e).max(axis=0)}
    print(f"\n{lens}, flat field {flat_field}: " + ", ".join(f"{k} (x, y) = ({v[0]:.4f}, {v[1]:.4f})" for k, v in stats.items()))
    return stats


def _within_issue_bounds(stats) -> bool:
    return bool(np.all(stats["rmse_deg"] <= RMSE_DEG) and np.all(np.abs(stats["bias_deg"]) <= BIAS_DEG)
                and np.all(stats["max_deg"] <= MAX_DEG))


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
    stats = {"rmse_deg": np.sqrt((e ** 2).mean(axis=0)), "bias_deg": e.mean(axis=0), "max_deg": np.abs(e).max(axis=0)}
    print("\nsequence: " + ", ".join(f"{k} (x, y) = ({v[0]:.4f}, {v[1]:.4f})" for k, v in stats.items()))
    assert _within_issue_bounds(stats)
