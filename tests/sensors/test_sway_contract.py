"""The sway sensor's contract: the typed interface, input errors, calibration validation, reason codes."""
from __future__ import annotations

import numpy as np
import pytest
from rope_synth import PAPER_LAB_PIVOT_PX, RopeScene, at, render

from sensors.common import Frame, NoMeasurement, SensorInputError
from sensors.sway import (
    METHODS,
    REASONS,
    STEPS,
    RopeSwaySensor,
    SwayCalibration,
    SwayReading,
    SwaySensor,
)

CAL = SwayCalibration(roi_rows=(200, 320), pivot_px=PAPER_LAB_PIVOT_PX)


def test_rope_sway_sensor_implements_the_protocol_in_both_modes():
    """``SwaySensor`` is runtime-checkable; the shipped sensor satisfies it for every registered mode."""
    for mode in METHODS:
        assert isinstance(RopeSwaySensor(CAL, mode=mode), SwaySensor)


def test_a_users_own_sensor_can_implement_the_protocol():
    """The protocol is structural: any object with ``mode`` and ``measure`` qualifies."""
    class Constant:
        mode = "constant"

        def measure(self, frame):
            return NoMeasurement("rope_not_found")

    assert isinstance(Constant(), SwaySensor)


def test_unknown_mode_lists_the_known_ones():
    with pytest.raises(SensorInputError, match="known: refined, paper"):
        RopeSwaySensor(CAL, mode="fast")


@pytest.mark.parametrize("bad", [np.zeros((480, 640)), "frame", None])
def test_measure_rejects_what_no_camera_delivers(bad):
    """Only a :class:`Frame` is accepted; an array or anything else is a caller error, not a scene condition."""
    with pytest.raises(SensorInputError, match="takes a sensors.common.Frame"):
        RopeSwaySensor(CAL).measure(bad)


def test_frame_validation_is_the_frames_own():
    """Float or empty images never reach the sensor: :class:`Frame` refuses them (sensors/common.py)."""
    with pytest.raises(SensorInputError):
        Frame(np.zeros((480, 640), np.float32), timestamp_s=0.0)
    with pytest.raises(SensorInputError):
        Frame(np.zeros((480, 640, 4), np.uint8), timestamp_s=0.0)


def test_roi_that_does_not_fit_the_frame_is_an_input_error():
    frame = Frame(np.full((240, 320), 128, np.uint8), timestamp_s=0.0)
    with pytest.raises(SensorInputError, match="do not fit a 320x240 frame"):
        RopeSwaySensor(CAL).measure(frame)


@pytest.mark.parametrize("kw, message", [
    (dict(roi_rows=(200, 204)), "at least 8 rows"),
    (dict(pivot_px=(320.0, 250.0)), "must lie above the ROI"),
    (dict(polarity="grey"), "use 'dark'"),
    (dict(rope_width_px=(12.0, 6.0)), "min < max"),
    (dict(plane_matrix=((1.0, 0.0), (0.0, -1.0))), "maps a hanging rope upward"),
    (dict(plane_matrix=((1.0, 2.0), (0.5, 1.0))), "invertible"),
    (dict(roll_deg=60.0), r"beyond \+-45"),
    (dict(pivot_sigma_px=-1.0), "pivot_sigma_px"),
])
def test_calibration_names_the_bad_field_and_the_fix(kw, message):
    args = dict(roi_rows=(200, 320), pivot_px=PAPER_LAB_PIVOT_PX) | kw
    with pytest.raises(SensorInputError, match=message):
        SwayCalibration(**args)


def test_calibration_lists_every_problem_at_once():
    with pytest.raises(SensorInputError) as err:
        SwayCalibration(roi_rows=(200, 320), pivot_px=(320.0, 300.0), polarity="grey", roll_deg=90.0)
    text = str(err.value)
    assert "pivot_px" in text and "polarity" in text and "roll_deg" in text


def test_reading_fields_units_and_steps():
    """A reading is truthy, carries its timings per step (names from STEPS) and the fitted line."""
    r = RopeSwaySensor(CAL).measure(render(at(RopeScene(), 5.0)))
    assert isinstance(r, SwayReading) and r
    assert set(r.timings_ms) - {"total"} <= set(STEPS)
    assert {"roi", "threshold", "edges", "geometry", "total"} <= set(r.timings_ms)
    assert all(v >= 0 for v in r.timings_ms.values())
    assert 0.0 <= r.confidence <= 1.0 and r.sigma_deg > 0
    assert r.rate_deg_s is None and r.filtered_deg is None          # no temporal filter configured
    assert r.line.dv > 0 and abs(np.hypot(r.line.du, r.line.dv) - 1) < 1e-12
    assert r.rows_total == 120 and 0 < r.rows_used <= 120


def test_every_no_measurement_reason_is_a_documented_code():
    """The codes a harness counts are the keys of REASONS; each has a one-line meaning."""
    assert all(isinstance(k, str) and v for k, v in REASONS.items())
    for scene in (RopeScene(illuminance=0.0), RopeScene(illuminance=80.0), RopeScene(rope=None)):
        r = RopeSwaySensor(CAL).measure(render(scene))
        assert not r and r.reason in REASONS and r.detail


@pytest.mark.parametrize("mode", list(METHODS))
@pytest.mark.parametrize("dtype, bad_dn, bit_depth", [(np.int16, -5, 8), (np.int64, 2 ** 40, 8),
                                                      (np.uint16, 1024, 10)])
def test_dn_outside_the_bit_depth_is_an_input_error(mode, dtype, bad_dn, bit_depth):
    """A DN outside [0, 2**bit_depth - 1] inside the ROI is no camera's: SensorInputError naming it
    (before the fix the sway sensor turned it into an angle or a frame check silently)."""
    img = render(at(RopeScene(), 3.0)).image.astype(dtype) * (1 << (bit_depth - 8))
    img[250, 300] = bad_dn
    with pytest.raises(SensorInputError, match=rf"{bad_dn}.*0\.\.{(1 << bit_depth) - 1}"):
        RopeSwaySensor(CAL, mode=mode).measure(Frame(img, 0.0, bit_depth))


@pytest.mark.parametrize("bit_depth, black_level_dn", [(8, 4.0), (12, 64.0)])
def test_a_black_frame_at_the_cameras_black_level_is_frame_black(bit_depth, black_level_dn):
    """No light: every pixel sits at the black level plus read noise (rope_synth's EMVA model).

    With the camera's black level in the calibration the frame is ``frame_black``; with 0 (what the
    harness used to hand the sensor) the pedestal reads as light and the same frame
    was ``rope_not_found``."""
    frame = render(RopeScene(illuminance=0.0, bit_depth=bit_depth, black_level_dn=black_level_dn))
    cal = SwayCalibration(roi_rows=(200, 320), pivot_px=PAPER_LAB_PIVOT_PX, black_level_dn=black_level_dn)
    r = RopeSwaySensor(cal).measure(frame)
    assert not r and r.reason == "frame_black", r
    unaware = RopeSwaySensor(SwayCalibration(roi_rows=(200, 320), pivot_px=PAPER_LAB_PIVOT_PX)).measure(frame)
    assert not unaware and unaware.reason == "rope_not_found"
