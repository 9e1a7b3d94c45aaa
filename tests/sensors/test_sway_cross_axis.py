"""The side camera's sway sensor under a two-axis sway: the cross-axis effect.

The paper-lab side camera looks along +y at the rope from ``D = 0.8`` m, its centre ``h = 0.6`` m
below the pivot. A rope leaving the pivot along ``(tan tx, tan ty, -1)`` is a straight image line
through the pivot's image whose angle is ``tan(phi) = tan(tx) / (1 + (h / D) tan(ty))`` (derivation:
project ``pivot + s d``; the line's slope does not depend on ``s``). A side sensor calibrated on
single-axis sway reads ``phi`` as the x sway, so a y sway corrupts the axis it measures. Checked
here: the formula against the scene's own projection, and the production sensor on exact drawn
ropes at those image angles. Run with ``-s`` for the table.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from rope_synth import PAPER_LAB_PIVOT_PX, Rope, RopeScene, render

from scenes.camera import project
from scenes.rig import camera_pose, camera_spec, reference_pose, rope_direction, rope_pivot
from sensors.sway import RopeSwaySensor, SwayCalibration

#: The side sensor's own error on drawn ropes at single-axis sway (test_sway_synth's scale) [deg].
SENSOR_TOL_DEG = 0.02
SWAY_X_DEG = 5.0
SWAY_Y_DEG = (-10.0, -5.0, 0.0, 5.0, 10.0)


def _k(scn) -> float:
    off = scn.sway_camera.offset_m
    return -off[2] / -off[1]      # h / D


def predicted_reading_deg(sway_x_deg: float, sway_y_deg: float, k: float) -> float:
    """What an exact single-axis side sensor reports: the image angle phi."""
    return math.degrees(math.atan(math.tan(math.radians(sway_x_deg)) / (1 + k * math.tan(math.radians(sway_y_deg)))))


@pytest.mark.parametrize("sx, sy", [(5.0, 10.0), (-8.0, 4.0), (3.0, -10.0), (10.0, 0.0)])
def test_cross_axis_formula_is_the_side_cameras_projection(paper_lab, sx, sy):
    spec, pose = camera_spec(paper_lab, "sway_camera"), reference_pose(paper_lab)
    cam = camera_pose(paper_lab, "sway_camera", pose)
    p = rope_pivot(paper_lab, pose)
    a, b = project(spec, cam, np.array([p, p + rope_direction(sx, sy)]))
    image_deg = math.degrees(math.atan2(*(b - a)))
    assert _k(paper_lab) == pytest.approx(0.75)
    assert image_deg == pytest.approx(predicted_reading_deg(sx, sy, _k(paper_lab)), abs=1e-9)


def test_side_sensor_error_under_two_axis_sway(paper_lab):
    """The production side sensor on exact ropes drawn at the image angle of (5 deg, ty): its error
    against tx is the cross-axis effect (up to its own small error), e.g. -0.30 deg at ty = 5 deg."""
    k = _k(paper_lab)
    sensor = RopeSwaySensor(SwayCalibration(roi_rows=(200, 320), pivot_px=PAPER_LAB_PIVOT_PX))
    rows = []
    for sy in SWAY_Y_DEG:
        phi = predicted_reading_deg(SWAY_X_DEG, sy, k)
        r = sensor.measure(render(RopeScene(rope=Rope(phi), seed=7)))
        assert r, f"no reading at ty = {sy}: {r.reason}"
        rows.append((sy, phi - SWAY_X_DEG, r.sway_deg - SWAY_X_DEG))
    print("\nty [deg]  predicted error [deg]  measured error [deg]  (tx = 5 deg, paper-lab side camera)")
    for sy, pred, meas in rows:
        print(f"{sy:8.1f}  {pred:22.4f}  {meas:20.4f}")
        assert meas == pytest.approx(pred, abs=SENSOR_TOL_DEG)
    assert rows[-1][2] < -0.5          # at ty = 10 deg the side sensor is off by more than half a degree
