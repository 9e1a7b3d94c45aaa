"""Motion stereo for the crane: two snapshots, the encoder counts between them, and a calibration.

Public API::

    from sensors.stereo import MotionStereo, StereoCalibration
    sensor = MotionStereo(cal, mode="refined")       # or "paper"
    result = sensor.measure(first_frame, second_frame)

See :mod:`sensors.stereo.contract` for the conventions (pixel centres, frames, rotation).
"""
from sensors.stereo.contract import (BaselineEstimate, MarkerRange, StereoCalibration, StereoResult,
                                     StereoSensor)
from sensors.stereo.dense import DenseMatcherSpec
from sensors.stereo.sensor import MODES, REASONS, MotionStereo

__all__ = ["BaselineEstimate", "DenseMatcherSpec", "MODES", "MarkerRange", "MotionStereo", "REASONS",
           "StereoCalibration", "StereoResult", "StereoSensor"]
