"""The constants' two homes (``scenes.constants`` for the scene and harness, ``sensors.common`` for
production code, which imports nothing of ours) hold the same values."""
from __future__ import annotations

import scenes.constants as scene_constants
import sensors.common as sensor_constants


def test_the_scene_and_the_sensors_agree_on_every_constant():
    shared = [n for n in scene_constants.__all__ if hasattr(sensor_constants, n)]
    assert shared == ["REC709_LUMINANCE_WEIGHTS", "STANDARD_GRAVITY_M_S2"]
    for name in shared:
        assert getattr(sensor_constants, name) == getattr(scene_constants, name), name


def test_the_luminance_weights_sum_to_one():
    assert abs(sum(scene_constants.REC709_LUMINANCE_WEIGHTS) - 1.0) < 1e-12
