"""Rope sway sensing: the paper's pipeline and a refined one, calibration, a pendulum filter, and the
2-axis down-looking sensor (:mod:`sensors.sway.downlook`).

Public names::

    from sensors.sway import RopeSwaySensor, SwayCalibration, SwayReading, SwaySensor
    sensor = RopeSwaySensor(SwayCalibration(roi_rows=(200, 320), pivot_px=(320.0, -570.8)))
    reading = sensor.measure(frame)        # SwayReading, or a falsy NoMeasurement with .reason

The contract (sign convention, pixel convention, reasons) is in :mod:`sensors.sway.contract`.
"""
from sensors.sway.calibration import (CalibrationResult, SwayCalibration, calibrate_pivot, calibrate_plane,
                                      calibrate_rest, fit_plane_matrix)
from sensors.sway.contract import REASONS, STEPS, ImageLine, Publisher, SwayReading, SwayResult, SwaySensor
from sensors.sway.downlook import (REASONS_2D, STEPS_2D, DownlookCalibration, DownlookParams, DownlookReading,
                                   DownlookSwaySensor, TargetPattern)
from sensors.sway.downlook_calibration import DownlookCalibrationResult, calibrate_downlook, fit_flat_field
from sensors.sway.paper import PaperParams
from sensors.sway.refined import RefinedParams
from sensors.sway.sensor import METHODS, RopeSwaySensor
from sensors.sway.temporal import PendulumKalman, TemporalConfig, frequency_response

__all__ = [
    "CalibrationResult", "DownlookCalibration", "DownlookCalibrationResult", "DownlookParams", "DownlookReading",
    "DownlookSwaySensor", "REASONS_2D", "STEPS_2D", "TargetPattern", "calibrate_downlook",
    "fit_flat_field", "ImageLine", "METHODS", "PaperParams", "PendulumKalman", "Publisher", "REASONS",
    "RefinedParams", "RopeSwaySensor", "STEPS", "SwayCalibration", "SwayReading", "SwayResult", "SwaySensor",
    "TemporalConfig", "calibrate_pivot", "calibrate_plane", "calibrate_rest", "fit_plane_matrix",
    "frequency_response",
]
