"""The 2-axis down-looking sway sensor on frames drawn exactly (tests/sensors/downlook_synth.py).

Targets (the requirements, "what must be shown", for drawn frames here; rendered ones come with the NIR
renderer): rope 2-10 m, free 2-axis sway up to +-10 deg: RMSE <= 0.01 deg per axis, |bias| <= 0.005
deg, max <= 0.03 deg, dropouts <= 1 %, at night (illuminator only) and under a bright textured
ambient background. The camera is an installed one: lens distortion, lens blur, a tilt of a few
tenths of a degree and the pivot a few cm off the optical centre, all calibrated from rest frames
(:func:`calibrate_downlook`) before the sway frames are measured. The truth is the pose drawn; the
sensor sees only the frames, their timestamps, its calibration and (where said) the hoist count.
Poses: a closed-form elliptical path (``elliptical_pose``), one period per rope length.
Run with ``-s`` to see the figures per axis and rope length.
"""
from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import cv2
import numpy as np
import pytest

from downlook_synth import DownlookScene, HookPose, elliptical_pose, expose, mean_signal_dn, render
from sensors.common import EncoderCounts, Frame, SensorInputError
from sensors.sway.downlook import REASONS_2D, DownlookCalibration, DownlookSwaySensor
from sensors.sway.downlook_calibration import _rotvec_matrix, calibrate_downlook
from sensors.sway.downlook_geometry import axis_from_section, section_of_cone

RMSE_DEG, BIAS_DEG, MAX_DEG, DROPOUT_SHARE = 0.01, 0.005, 0.03, 0.01     # the requirements
LENGTHS_M = (2.0, 4.0, 6.0, 10.0)
AMP_DEG = (10.0, 7.0)          # the ellipse's semi-axes in theta_x, theta_y
N_FRAMES = 100
#: the reported sigma must describe the noise: error standard deviation / mean sigma within these bounds
SIGMA_RATIO = (0.5, 2.0)
#: rope length from the disc's apparent size [relative RMS] and the hook rotation [deg RMS]
LENGTH_REL, ROTATION_DEG = 0.01, 0.5

DIST = (-0.15, 0.05, 0.001, -0.0005, 0.01)          # k1, k2, p1, p2, k3
TILT = _rotvec_matrix(math.radians(0.4), math.radians(-0.3)) @ np.diag([1.0, -1.0, -1.0])
INSTALLED = DownlookScene(dist=DIST, cam_to_trolley=tuple(map(tuple, TILT)), pivot_m=(0.03, -0.02, 0.0),
                          psf_sigma_px=0.7, target_dn=200.0, background_dn=3.0, read_noise_dn=2.0)
NOMINAL = DownlookCalibration(fx=INSTALLED.fx, fy=INSTALLED.fy, cx=INSTALLED.cx, cy=INSTALLED.cy,
                              width_px=INSTALLED.width_px, height_px=INSTALLED.height_px,
                              k1=DIST[0], k2=DIST[1], p1=DIST[2], p2=DIST[3], k3=DIST[4],
                              black_level_dn=INSTALLED.black_dn)


def _ambient(seed: int) -> np.ndarray:
    """A bright, textured, sloping floor [DN above black]: 60-140 DN (daylight through the NIR filter)."""
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.standard_normal((INSTALLED.height_px, INSTALLED.width_px)), (0, 0), 6.0)
    tex /= tex.std()
    u = np.arange(INSTALLED.width_px)[None, :] / INSTALLED.width_px
    return 90.0 + 30.0 * u + 8.0 * tex


SCENES = {"night": INSTALLED, "dark": replace(INSTALLED, background_dn=0.0),
          "ambient": replace(INSTALLED, background_dn=_ambient(7), target_dn=225.0)}


@lru_cache(maxsize=None)
def calibrated() -> DownlookCalibration:
    rest = [(render(INSTALLED, HookPose(0.0, 0.0, length), seed=500 + i), length)
            for i, length in enumerate((2.0, 4.0, 7.0, 10.0) * 2)]
    return calibrate_downlook(rest, NOMINAL).calibration


@lru_cache(maxsize=None)
def sequence(light: str, length_m: float, n: int = N_FRAMES) -> tuple[tuple[Frame, HookPose], ...]:
    """One sway period of frames, timestamps at the frame middle; seeded per light and length."""
    period = 2 * math.pi * math.sqrt(length_m / 9.80665)
    out = []
    for k in range(n):
        t = k * period / n
        pose = elliptical_pose(t, length_m, *AMP_DEG, phase_rad=0.4, spin_deg_s=4.0)
        seed = 10_000 * int(length_m) + k + {"night": 0, "dark": 1000, "ambient": 2000}[light]
        out.append((render(SCENES[light], pose, seed=seed, timestamp_s=t), pose))
    return tuple(out)


def _errors(cal: DownlookCalibration, frames) -> dict:
    sensor = DownlookSwaySensor(cal)
    rows, drop = [], 0
    for frame, pose in frames:
        r = sensor.measure(frame)
        if not r:
            drop += 1
            continue
        rows.append((r.sway_x_deg - pose.sway_x_deg, r.sway_y_deg - pose.sway_y_deg, r.sigma_x_deg, r.sigma_y_deg,
                     r.rope_length_m / pose.rope_length_m - 1.0,
                     (r.hook_rotation_deg - pose.hook_rotation_deg + 180.0) % 360.0 - 180.0))
    a = np.asarray(rows)
    return {"rmse": np.sqrt((a[:, :2] ** 2).mean(axis=0)), "bias": a[:, :2].mean(axis=0),
            "max": np.abs(a[:, :2]).max(axis=0), "sigma": a[:, 2:4].mean(axis=0),
            "length_rel": float(np.sqrt((a[:, 4] ** 2).mean())), "rotation": float(np.sqrt((a[:, 5] ** 2).mean())),
            "dropouts": drop / len(frames)}


def _check(e: dict, label: str) -> None:
    print(f"\n{label}: RMSE x/y {e['rmse'][0]:.4f}/{e['rmse'][1]:.4f} deg, bias {e['bias'][0]:+.4f}/"
          f"{e['bias'][1]:+.4f}, max {e['max'][0]:.4f}/{e['max'][1]:.4f}, sigma {e['sigma'][0]:.4f}/"
          f"{e['sigma'][1]:.4f}, length {100 * e['length_rel']:.3f} %, rotation {e['rotation']:.3f} deg, "
          f"dropouts {100 * e['dropouts']:.1f} %")
    assert e["dropouts"] <= DROPOUT_SHARE
    assert (e["rmse"] <= RMSE_DEG).all() and (np.abs(e["bias"]) <= BIAS_DEG).all() and (e["max"] <= MAX_DEG).all()
    ratio = np.sqrt(e["rmse"] ** 2 - e["bias"] ** 2) / e["sigma"]      # sigma is the noise, not the bias
    assert ((ratio >= SIGMA_RATIO[0]) & (ratio <= SIGMA_RATIO[1])).all(), ratio
    assert e["length_rel"] <= LENGTH_REL and e["rotation"] <= ROTATION_DEG


@pytest.mark.parametrize("length_m", LENGTHS_M)
def test_two_axis_sway_at_night(length_m):
    _check(_errors(calibrated(), sequence("night", length_m)), f"night, rope {length_m} m")


@pytest.mark.parametrize("light", ["dark", "ambient"])
@pytest.mark.parametrize("length_m", [2.0, 10.0])
def test_two_axis_sway_in_the_dark_and_in_bright_ambient_light(light, length_m):
    _check(_errors(calibrated(), sequence(light, length_m, 60)), f"{light}, rope {length_m} m")


def test_uncalibrated_mounting_fails_the_targets():
    """The calibration is what makes the figures: the nominal mounting misses the bias target by far."""
    e = _errors(NOMINAL, sequence("night", 4.0)[:20])
    assert (np.abs(e["bias"]) > 20 * BIAS_DEG).all()


def test_calibration_recovers_the_mounting():
    cal = calibrated()
    rot_err = np.asarray(cal.cam_to_trolley) @ TILT.T
    assert math.degrees(math.acos(min(1.0, (np.trace(rot_err) - 1) / 2))) < 0.001
    assert np.abs(np.asarray(cal.pivot_m) - INSTALLED.pivot_m).max() < 0.5e-3
    assert cal.pattern.radius_m == pytest.approx(INSTALLED.pattern.radius_m, rel=1e-3)


def test_true_mounting_leaves_no_bias():
    """With the mounting exactly known, what is left is the sensor's own bias: the disc hangs along
    the rope, 1 deg oblique to the line of sight at 2 m with the pivot 3.6 cm off the optical centre
    (modelled as a disc facing the camera, the bias was -0.0036/+0.0024 deg here)."""
    true = replace(calibrated(), cam_to_trolley=tuple(map(tuple, TILT)), pivot_m=INSTALLED.pivot_m)
    e = _errors(true, sequence("night", 2.0))
    assert (np.abs(e["bias"]) <= 0.2 * BIAS_DEG).all()


def test_motion_blur_at_the_fastest_sway():
    """Rope 2 m, 5 ms exposure (the target moves up to ~1.4 px in it): the mid-exposure pose is measured."""
    sensor, rows = DownlookSwaySensor(calibrated()), []
    for k in range(30):
        t = k * 0.05
        subs = [elliptical_pose(t + dt, 2.0, *AMP_DEG) for dt in np.linspace(-0.0025, 0.0025, 5)]
        r = sensor.measure(render(INSTALLED, subs, seed=900 + k, timestamp_s=t))
        mid = elliptical_pose(t, 2.0, *AMP_DEG)
        rows.append((r.sway_x_deg - mid.sway_x_deg, r.sway_y_deg - mid.sway_y_deg))
    a = np.asarray(rows)
    assert np.sqrt((a ** 2).mean(axis=0)).max() <= RMSE_DEG and np.abs(a).max() <= MAX_DEG


def test_hoist_encoder_gives_the_length():
    cal = replace(calibrated(), hoist_m_per_count=0.001, hoist_zero_m=0.5)
    sensor = DownlookSwaySensor(cal)
    for frame, pose in sequence("night", 6.0)[:10]:
        counts = EncoderCounts(0, 0, int(round((pose.rope_length_m - 0.5) / 0.001)))
        r = sensor.measure(Frame(frame.image, frame.timestamp_s, counts=counts))
        assert r.length_source == "encoder" and r.rope_length_m == pytest.approx(6.0, abs=1e-9)
        assert abs(r.sway_x_deg - pose.sway_x_deg) <= MAX_DEG and abs(r.sway_y_deg - pose.sway_y_deg) <= MAX_DEG


def test_rates_follow_the_motion_and_the_window_agrees_with_the_full_search():
    frames = sequence("night", 4.0)
    sensor = DownlookSwaySensor(calibrated())
    prev = None
    for k, (frame, pose) in enumerate(frames[:15]):
        r = sensor.measure(frame)
        assert r.search == ("full" if k == 0 else "window")
        if prev is not None:
            dt = frame.timestamp_s - prev[0].timestamp_s
            true_rate = (pose.sway_x_deg - prev[1].sway_x_deg) / dt
            assert r.rate_x_deg_s == pytest.approx(true_rate, abs=3 * math.sqrt(2) * r.sigma_x_deg / dt + 1e-3)
        else:
            assert r.rate_x_deg_s is None
        fresh = DownlookSwaySensor(calibrated()).measure(frame)
        assert abs(fresh.sway_x_deg - r.sway_x_deg) < 2 * r.sigma_x_deg + 1e-4
        prev = (frame, pose)


def test_cone_section_inverts_exactly():
    for theta, alpha in [(0.0, 0.05), (0.2, 0.06), (0.3, 0.0125), (0.25, 0.003)]:
        off, _a, minor = section_of_cone(theta, alpha)
        for kw in ({"minor2": minor ** 2}, {"sin2_alpha": math.sin(alpha) ** 2}):
            xa, ya, s2 = axis_from_section(off * 0.6, off * 0.8, **kw)
            assert math.hypot(xa, ya) == pytest.approx(math.tan(theta), abs=1e-12)
            assert s2 == pytest.approx(math.sin(alpha) ** 2, rel=1e-9)


# -- no measurement, each reason from a frame made for it ----------------------------------------

def _frame_of(signal_dn: np.ndarray, seed: int = 1, bit_depth: int = 8) -> Frame:
    scene = replace(INSTALLED, bit_depth=bit_depth)
    return Frame(expose(scene, signal_dn, np.random.default_rng(seed)), timestamp_s=1.0, bit_depth=bit_depth)


def _reasons():
    shape = (INSTALLED.height_px, INSTALLED.width_px)
    good = HookPose(3.0, -2.0, 5.0)
    sig = mean_signal_dn(INSTALLED, [good])
    cut = sig.copy()
    v, u = np.mgrid[0:shape[0], 0:shape[1]]
    centre = np.argwhere(sig > 100).mean(axis=0)
    cut[(u - centre[1]) > 3] = INSTALLED.background_dn       # a beam hides the disc's right part
    return {
        "frame_black": _frame_of(np.zeros(shape)),
        "target_lost": _frame_of(_ambient(3)),
        "two_targets": render(INSTALLED, good, seed=2, others=(HookPose(-6.0, 5.0, 6.0),)),
        "saturated": render(replace(INSTALLED, target_dn=400.0), good, seed=3),
        "occluded": render(INSTALLED, HookPose(24.0, 0.0, 2.0), seed=4),
        "occluded_by_beam": _frame_of(cut, seed=5),
    }


@pytest.mark.parametrize("case", ["frame_black", "target_lost", "two_targets", "saturated", "occluded",
                                  "occluded_by_beam"])
@pytest.mark.parametrize("tracking", [False, True], ids=["fresh", "tracking"])
def test_no_measurement_reasons(case, tracking):
    reason = case.split("_by_")[0]
    assert reason in REASONS_2D
    sensor = DownlookSwaySensor(calibrated())
    if tracking:   # a good frame first, so the bad one is met by the search window
        assert sensor.measure(render(INSTALLED, HookPose(3.0, -2.0, 5.0), seed=9, timestamp_s=0.98))
    r = sensor.measure(_reasons()[case])
    assert not r and r.reason == reason, r
    # and the sensor recovers on the next good frame
    assert sensor.measure(render(INSTALLED, HookPose(3.0, -2.0, 5.0), seed=10, timestamp_s=1.02))


def test_bad_input_raises():
    sensor = DownlookSwaySensor(calibrated())
    img = render(INSTALLED, HookPose(0.0, 0.0, 4.0), seed=0).image
    with pytest.raises(SensorInputError, match="monochrome"):
        sensor.measure(Frame(np.dstack([img] * 3), 0.0))
    with pytest.raises(SensorInputError, match="calibration is for 640x480"):
        sensor.measure(Frame(img[:-2], 0.0))
    with pytest.raises(SensorInputError, match="12-bit frame needs"):
        sensor.measure(Frame(img, 0.0, bit_depth=12))
    with pytest.raises(SensorInputError, match="unsigned"):
        sensor.measure(Frame(img.astype(np.int16), 0.0))
    with pytest.raises(SensorInputError, match="exceed the 10-bit range"):
        sensor.measure(Frame(img.astype(np.uint16) * 8, 0.0, bit_depth=10))
    with pytest.raises(SensorInputError, match="integer DN"):
        sensor.measure(Frame(img.astype(np.float32), 0.0))
    with pytest.raises(SensorInputError, match="takes a sensors.common.Frame"):
        sensor.measure(img)


# -- a noisy plateau: a dim target through few render samples, speckle, a hot pixel ------------------

#: per-pixel relative noise on the target's signal (independent pixels): what a 15 m haze leaves on the
#: rendered target at 16 spp (each sample returns through the medium or not: 14 % measured)
SPECKLE = 0.15
#: the installed camera with the target at 120 DN: the speckle's tail stays below full scale
SPECKLED = replace(INSTALLED, target_dn=120.0)


def _speckled(pose: HookPose, seed: int, *, hot: bool) -> Frame:
    """:data:`SPECKLED`'s frame of ``pose`` with the target's signal speckled by :data:`SPECKLE`, and
    with ``hot`` one pixel on the disc at full scale (a hot pixel or a glint, above the plateau)."""
    from downlook_synth import coverage
    rng = np.random.default_rng(seed)
    sc = SPECKLED
    cov = coverage(sc, pose)
    if sc.psf_sigma_px > 0:
        cov = cv2.GaussianBlur(cov, (0, 0), sc.psf_sigma_px, borderType=cv2.BORDER_REFLECT)
    target = sc.target_dn * (1.0 + SPECKLE * rng.standard_normal(cov.shape))
    img = expose(sc, sc.background_dn * (1.0 - cov) + target * cov, rng)
    if hot:     # the fully covered pixel nearest the target's centroid: on the disc, not the marker
        full = np.argwhere(cov > 0.99)
        v, u = full[np.argmin(((full - full.mean(axis=0)) ** 2).sum(axis=1))]
        img[v, u] = (1 << sc.bit_depth) - 1
    return Frame(img, timestamp_s=0.0, bit_depth=sc.bit_depth)


@pytest.mark.parametrize("length_m", (4.0, 10.0))
def test_a_speckled_target_with_a_hot_pixel_is_measured(length_m):
    """15 % per-pixel noise on the plateau (few pixels are then clearly partial on the edge: the ring is
    classified on 3x3 means) and a pixel at full scale on the disc (half its level would cut the
    plateau: the disc is segmented again at half the min_area_px-th brightest pixel), 20 fresh
    frames on the sway ellipse: no dropouts and the required figures."""
    cal, n = calibrated(), 20
    period = 2 * math.pi * math.sqrt(length_m / 9.80665)
    poses = [elliptical_pose(k * period / n, length_m, *AMP_DEG, phase_rad=0.4) for k in range(n)]
    err, reasons = [], []
    for k, pose in enumerate(poses):
        r = DownlookSwaySensor(cal).measure(_speckled(pose, 70_000 + k, hot=k % 2 == 0))
        if r:
            err.append((r.sway_x_deg - pose.sway_x_deg, r.sway_y_deg - pose.sway_y_deg))
        else:
            reasons.append(f"{r.reason}: {r.detail}")
    assert not reasons, reasons
    e = np.array(err)
    rmse, bias, worst = np.sqrt((e ** 2).mean(axis=0)), e.mean(axis=0), np.abs(e).max(axis=0)
    print(f"\nspeckled, {length_m} m: RMSE {rmse.round(4)}, bias {bias.round(4)}, max {worst.round(4)} deg")
    assert (rmse <= RMSE_DEG).all() and (np.abs(bias) <= BIAS_DEG).all() and (worst <= MAX_DEG).all()
