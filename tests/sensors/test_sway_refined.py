"""Refined mode on rope frames drawn in code (tests/sensors/rope_synth.py): the right angle, or no
measurement with the right reason, never a crash and never a confident wrong number.

The accuracy targets are those required on rendered frames of the paper-lab scenario:
RMS <= 0.02 deg, |bias| <= 0.01 deg, max <= 0.06 deg over sway within +-15 deg at the default
light; at a tenth of the illuminance with the same exposure RMS <= 0.05 deg and no dropouts. The
drawn frames carry what makes those hard: a textured, vignetted wall, lens blur, shot and read
noise, 8-bit quantisation. The truth is the angle the rope was drawn at.
"""
from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest
from rope_synth import PAPER_LAB_PIVOT_PX, Rope, RopeScene, at, render

from sensors.common import Frame
from sensors.sway import REASONS, RopeSwaySensor, SwayCalibration

RMS_DEG, BIAS_DEG, MAX_DEG = 0.02, 0.01, 0.06      # required, default light
DIM_RMS_DEG = 0.05                                  # required at a tenth of the light, no dropouts
#: "confidently wrong": off by more than this ...
WRONG_DEG = 0.1
#: ... while claiming at least this confidence
CONFIDENT = 0.5

P = PAPER_LAB_PIVOT_PX
CAL = SwayCalibration(roi_rows=(200, 320), pivot_px=P)
#: 31 angles over +-15 deg at random sub-degree offsets, so sub-pixel phases vary; seeded
ANGLES = tuple(np.round(np.concatenate([[-15.0, 0.0, 15.0], np.random.default_rng(5).uniform(-15, 15, 28)]), 4))


@lru_cache(maxsize=None)
def frame(scene: RopeScene) -> Frame:
    return render(scene)


def sweep(scene: RopeScene, cal: SwayCalibration = CAL, mode: str = "refined"):
    sensor = RopeSwaySensor(cal, mode=mode)
    errors, dropouts = [], []
    for i, deg in enumerate(ANGLES):
        r = sensor.measure(frame(replace(at(scene, float(deg)), seed=i)))
        if r:
            errors.append(r.sway_deg - deg)
        else:
            dropouts.append((deg, r.reason))
    return np.array(errors), dropouts


def stats(e: np.ndarray) -> tuple[float, float, float]:
    return float(np.sqrt(np.mean(e ** 2))), float(e.mean()), float(np.abs(e).max())


@pytest.mark.parametrize("pivot_sigma_px", [0.1, None], ids=["pivot-prior", "free-line"])
def test_default_light_meets_the_rendered_frame_targets(pivot_sigma_px):
    """Both with the pivot as a prior (default) and with a free line, which must stand on its own."""
    e, drop = sweep(RopeScene(), replace(CAL, pivot_sigma_px=pivot_sigma_px))
    rms, bias, mx = stats(e)
    assert not drop
    assert rms <= RMS_DEG and abs(bias) <= BIAS_DEG and mx <= MAX_DEG, (rms, bias, mx)


@pytest.mark.parametrize("pivot_sigma_px", [0.1, None], ids=["pivot-prior", "free-line"])
def test_a_tenth_of_the_light_meets_the_dim_target_without_dropouts(pivot_sigma_px):
    e, drop = sweep(RopeScene(illuminance=0.1), replace(CAL, pivot_sigma_px=pivot_sigma_px))
    rms, bias, mx = stats(e)
    assert not drop, drop
    assert rms <= DIM_RMS_DEG, (rms, bias, mx)


@pytest.mark.parametrize("scene", [
    RopeScene(psf_sigma_px=0.0),                                   # area coverage only, sharpest edges
    RopeScene(psf_sigma_px=0.0, pixel_filter="gaussian"),          # Mitsuba's default film filter
    RopeScene(psf_sigma_px=1.2, wall_texture=0.08),                 # soft lens, busier wall
], ids=["box-sharp", "gaussian-filter", "soft-textured"])
def test_targets_hold_for_other_optics(scene):
    """Pixel locking (edge position pulled toward pixel centres) depends on the blur; none of these may break the targets."""
    e, drop = sweep(scene)
    rms, bias, mx = stats(e)
    assert not drop and rms <= RMS_DEG and abs(bias) <= BIAS_DEG and mx <= MAX_DEG, (rms, bias, mx)


def test_small_angles_are_not_pulled_to_zero():
    """Near 0 deg the rope's sub-pixel phase barely changes along the ROI, the worst case for pixel locking."""
    sensor = RopeSwaySensor(replace(CAL, pivot_sigma_px=None))
    for i, deg in enumerate((-0.6, -0.25, 0.1, 0.35, 0.8)):
        r = sensor.measure(frame(replace(at(RopeScene(wall_texture=0.0, vignetting=0.0), deg), seed=i)))
        assert r and abs(r.sway_deg - deg) <= MAX_DEG / 2


# --- clutter, light, formats ---------------------------------------------------------------------

CLUTTER = {
    "dust": replace(at(RopeScene(), 4.0), dust_specks=40, dust_near_rope=10),
    "glare on the rope": replace(at(RopeScene(), 4.0), glare=(380.0, 260.0, 12.0, 1.5)),
    "column beside": replace(at(RopeScene(), 2.0), column=(370.0, 450.0, 0.6)),
    "column behind": replace(at(RopeScene(), 5.0), column=(360.0, 1000.0, 0.6)),
    "dark pipe off the pivot": replace(at(RopeScene(), 2.0), column=(150.0, 162.0, 0.2)),
    "second rope off the pivot": replace(at(RopeScene(), 3.0), second_rope=Rope(1.0, pivot_px=(200.0, P[1]))),
    "wall saturated": replace(at(RopeScene(), -6.0), illuminance=1.8),
    "specular stripe": at(RopeScene(), 6.0, highlight=0.25),
}


@pytest.mark.parametrize("name", CLUTTER)
def test_clutter_is_rejected_and_the_angle_kept(name):
    scene = CLUTTER[name]
    r = RopeSwaySensor(CAL).measure(frame(scene))
    assert r, (r.reason, r.detail)
    assert abs(r.sway_deg - scene.rope.sway_deg) <= MAX_DEG / 2


@pytest.mark.parametrize("scene, reason", [
    (RopeScene(illuminance=0.0), "frame_black"),
    (RopeScene(illuminance=0.01), "frame_black"),
    (RopeScene(illuminance=60.0), "frame_saturated"),
    (RopeScene(rope=None), "rope_not_found"),
    (RopeScene(rope=None, column=(300.0, 400.0, 0.4)), "rope_not_found"),
    (at(RopeScene(), 3.0, end_v_px=240.0), "rope_not_found"),                 # the hook hangs in the ROI
    (replace(at(RopeScene(), 3.0), second_rope=Rope(-4.0)), "two_candidate_lines"),
], ids=["black", "1 % light", "saturated", "missing", "missing, column", "rope ends", "two ropes"])
def test_no_measurement_with_the_right_reason(scene, reason):
    r = RopeSwaySensor(CAL).measure(frame(scene))
    assert not r and r.reason == reason, r


def test_rope_leaving_the_side_of_the_roi():
    """A rope crossing the ROI's right side (drawn from a pivot further right) is flagged, not measured."""
    pivot = (455.0, P[1])
    scene = RopeScene(rope=Rope(12.0, pivot_px=pivot))
    r = RopeSwaySensor(replace(CAL, pivot_px=pivot)).measure(frame(scene))
    assert not r and r.reason == "rope_leaves_roi"


def test_a_miscalibrated_pivot_is_refused_not_followed():
    """A pivot 40 px off: the only rope-like line misses it, so no number rather than a wrong one."""
    r = RopeSwaySensor(replace(CAL, pivot_px=(P[0] + 40.0, P[1]))).measure(frame(at(RopeScene(), 2.0)))
    assert not r and r.reason == "rope_off_pivot"


def test_a_slightly_wrong_pivot_is_outvoted_by_the_data_and_flagged():
    """A pivot 3 px off (within tolerance) fails the consistency gate; the free line gives the angle,
    and since the frame cannot tell which of the two is wrong, the confidence says so."""
    r = RopeSwaySensor(replace(CAL, pivot_px=(P[0] + 3.0, P[1]))).measure(frame(at(RopeScene(), 2.0)))
    assert r and not r.pivot_used and abs(r.sway_deg - 2.0) <= MAX_DEG and r.confidence < CONFIDENT


@pytest.mark.parametrize("scene", [
    replace(at(RopeScene(), -7.0), bit_depth=10, black_level_dn=64.0),
    replace(at(RopeScene(), -7.0), bit_depth=12),
    replace(at(RopeScene(), 9.0), bit_depth=16, illuminance=0.1),
    replace(at(RopeScene(), 9.0), colour=True),
], ids=["10-bit, black level", "12-bit", "16-bit dim", "RGB"])
def test_any_bit_depth_and_colour(scene):
    cal = replace(CAL, black_level_dn=scene.black_level_dn)
    r = RopeSwaySensor(cal).measure(frame(scene))
    assert r and abs(r.sway_deg - scene.rope.sway_deg) <= MAX_DEG / 2


def test_bright_rope_on_a_dark_background():
    """polarity='bright' reads an inverted scene (a lit rope in front of a dark opening)."""
    f = frame(at(RopeScene(), 4.5))
    inverted = Frame((255 - f.image).astype(np.uint8), timestamp_s=0.0)
    r = RopeSwaySensor(replace(CAL, polarity="bright")).measure(inverted)
    assert r and abs(r.sway_deg - 4.5) <= MAX_DEG / 2


def test_any_frame_size_and_roi_columns():
    """A 1280x960 camera (pivot and rope scaled by 2), ROI limited to columns 400..900."""
    pivot = (640.0, 2 * P[1])
    scene = RopeScene(rope=Rope(6.0, pivot_px=pivot, width_px=21.6), width_px=1280, height_px=960)
    cal = SwayCalibration(roi_rows=(420, 620), roi_cols=(400, 900), pivot_px=pivot, rope_width_px=(12.0, 40.0))
    r = RopeSwaySensor(cal).measure(frame(scene))
    assert r and abs(r.sway_deg - 6.0) <= MAX_DEG / 2 and r.rows_total == 200


@pytest.mark.parametrize("offset", [-0.3, 0.15, 0.4])
@pytest.mark.parametrize("deg", [-0.41, 0.3, 5.0])
def test_specular_stripe_along_the_rope(deg, offset):
    """A bright stripe (a quarter of full scale) off the rope's axis: the hardest clean case.

    It shifts the edges it sits next to; near the vertical that shift barely varies along the rope.
    The worst of these 9 was 0.012 deg when written (refined.py: "Known limit").
    """
    scene = RopeScene(rope=Rope(deg, highlight=0.25, highlight_offset=offset), wall_texture=0.01, seed=3)
    r = RopeSwaySensor(CAL).measure(frame(scene))
    assert r and abs(r.sway_deg - deg) <= MAX_DEG


def test_never_a_confident_wrong_number():
    """Random mixes of light (x0.05..x2), texture, blur, dust, glare, columns, second ropes, specular stripes.

    Every frame must give either a documented NoMeasurement or an angle within WRONG_DEG, unless
    the reading admits it (confidence below CONFIDENT).
    """
    rng = np.random.default_rng(42)
    sensor = RopeSwaySensor(CAL)
    measured = 0
    for k in range(40):
        deg = float(rng.uniform(-15, 15))
        kw = dict(seed=k, wall_seed=int(rng.integers(0, 5)),
                  illuminance=float(np.exp(rng.uniform(math.log(0.05), math.log(2.0)))),
                  wall_texture=float(rng.uniform(0.0, 0.10)), psf_sigma_px=float(rng.uniform(0, 1.0)),
                  dust_specks=int(rng.integers(0, 40)), dust_near_rope=int(rng.integers(0, 8)))
        if rng.random() < 0.3:
            kw["glare"] = (float(rng.uniform(0, 640)), float(rng.uniform(200, 320)),
                           float(rng.uniform(5, 30)), float(rng.uniform(0.2, 2.0)))
        if rng.random() < 0.3:
            ul = float(rng.uniform(0, 600))
            kw["column"] = (ul, ul + float(rng.uniform(5, 200)), float(rng.uniform(0.2, 1.6)))
        if rng.random() < 0.3:
            kw["second_rope"] = Rope(float(rng.uniform(-15, 15)), width_px=float(rng.uniform(6, 16)),
                                     pivot_px=(float(rng.uniform(0, 640)), P[1] + float(rng.uniform(-100, 100))))
        hl = float(rng.uniform(0, 0.3)) if rng.random() < 0.3 else 0.0
        rope = Rope(deg, highlight=hl, highlight_offset=float(rng.uniform(-0.5, 0.5)))
        r = sensor.measure(render(replace(RopeScene(rope=rope), **kw)))
        if not r:
            assert r.reason in REASONS
            continue
        measured += 1
        assert abs(r.sway_deg - deg) <= WRONG_DEG or r.confidence < CONFIDENT, (k, deg, r.sway_deg, r.confidence)
    assert measured >= 30     # and it is not silent: most of these frames are measurable
