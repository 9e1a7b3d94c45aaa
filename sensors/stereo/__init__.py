"""Motion stereo for the crane: two snapshots, the encoder counts between them, and a calibration.

Public API::

    from sensors.stereo import MotionStereo, StereoCalibration
    sensor = MotionStereo(cal, mode="refined")       # or "paper"
    result = sensor.measure(first_frame, second_frame)

See :mod:`sensors.stereo.contract` for the conventions (pixel centres, frames, rotation) and
:mod:`sensors.stereo.sensor` for the refined pipeline. In short: the baseline comes from the counts
fused with references of known size seen at different depths (the levelling staff's graduation and
the boards' squares, and the floor at the calibrated camera height: :mod:`sensors.stereo.floor`),
which also fixes the offset the rotation fit leaves (on a bare floor only the floor can); pixels a
raised surface hides from the second shot are holes (:mod:`sensors.stereo.occlusion`); the boards' disparities
come from a model fit of their columns that copes with saturated white squares. Dense profiles
(:data:`sensors.stereo.dense.PROFILES`): the sensor runs "fast" (real time, paper-lab pairs);
"accurate" is the one for real images under camera noise and unequal gains (``craneval bench
stereo-real``); "two_costs" (the default) is the one the Middlebury Motorcycle test holds to its
bounds (bad-2 <= 4 %, totbad-2 <= 12 %, A50 <= 0.15 px, density >= 90 %).
"""
from sensors.stereo.contract import (BaselineEstimate, MarkerRange, StereoCalibration, StereoResult,
                                     StereoSensor)
from sensors.stereo.dense import DenseMatcherSpec
from sensors.stereo.sensor import MODES, REASONS, MotionStereo

__all__ = ["BaselineEstimate", "DenseMatcherSpec", "MODES", "MarkerRange", "MotionStereo", "REASONS",
           "StereoCalibration", "StereoResult", "StereoSensor"]
