"""Production sensors for an overhead travelling crane.

This package is what would run on the crane. It sees only what a real crane gives it: images as
the camera delivers them (integer DN arrays), timestamps, encoder counts, and its own calibration.
It imports nothing from ``scenes`` or ``harness`` and never sees ground truth.
"""
from sensors.common import EncoderCounts, Frame, NoMeasurement, SensorInputError

__all__ = ["EncoderCounts", "Frame", "NoMeasurement", "SensorInputError"]
