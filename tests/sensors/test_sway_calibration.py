"""Calibration: the image-line -> sway chain, and the helpers that find roll, zero, plane mapping and pivot."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from rope_synth import PAPER_LAB_PIVOT_PX, Rope, RopeScene, render

from sensors.common import SensorInputError
from sensors.sway import (
    RopeSwaySensor,
    SwayCalibration,
    calibrate_pivot,
    calibrate_plane,
    calibrate_rest,
    fit_plane_matrix,
)

P = PAPER_LAB_PIVOT_PX
CAL = SwayCalibration(roi_rows=(200, 320), pivot_px=P)
#: a calibrated sensor must still meet refined mode's required max error
MAX_DEG = 0.06
F_PX = 1081.081                   # the paper-lab sway camera's focal length


def frame_at_image_angle(image_deg: float, seed: int = 0, pivot=P):
    return render(RopeScene(rope=Rope(image_deg, pivot_px=pivot), seed=seed))


def perspective_matrix(yaw_deg: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Direction map of a sway plane turned by ``yaw_deg`` about the vertical (derivation below).

    Camera along +y, plane through the pivot at yaw psi: a rope direction (sin t cos psi, sin t sin psi,
    -cos t) has its vanishing point at f (d_x, -d_z) / d_y; the image line from the pivot (u', v'
    relative to the principal point) points along (f cos psi - u' sin psi, 0; -v' sin psi, f) (sin t, cos t).
    """
    psi = math.radians(yaw_deg)
    u_rel, v_rel = P[0] - 320.0, P[1] - 240.0
    return ((F_PX * math.cos(psi) - u_rel * math.sin(psi), 0.0), (-v_rel * math.sin(psi), F_PX))


@pytest.mark.parametrize("kw", [dict(), dict(roll_deg=2.5), dict(zero_deg=-0.7),
                                dict(roll_deg=-1.0, plane_matrix=perspective_matrix(25.0), zero_deg=0.2)])
def test_the_chain_inverts_exactly(kw):
    cal = replace(CAL, **kw)
    for sway in np.linspace(-15, 15, 13):
        assert abs(cal.sway_from_direction_deg(*cal.direction_from_sway(sway)) - sway) < 1e-9


def test_sign_convention():
    """Rope's lower part to image right (du > 0 going down) is positive sway; roll shifts the zero."""
    assert CAL.sway_from_direction_deg(0.1, 1.0) > 0
    assert replace(CAL, roll_deg=3.0).sway_from_direction_deg(math.sin(math.radians(3.0)), math.cos(math.radians(3.0))) == pytest.approx(0.0, abs=1e-12)


def test_roll_from_frames_of_the_rope_at_rest():
    """A camera rolled so that a plumb line appears at +1.3 deg; the rest frames give the roll back."""
    roll = 1.3
    res = calibrate_rest(RopeSwaySensor(CAL), [frame_at_image_angle(roll, seed=s) for s in range(4)])
    assert res.frames_used == 4 and abs(res.calibration.roll_deg - roll) < MAX_DEG / 3
    # rope at sway +6 deg appears at roll + 6 in the image (the plane is parallel: a pure rotation)
    r = RopeSwaySensor(res.calibration).measure(frame_at_image_angle(roll + 6.0, seed=9))
    assert r and abs(r.sway_deg - 6.0) < MAX_DEG


def test_zero_from_rest_keeps_the_roll():
    cal = replace(CAL, roll_deg=1.0)
    res = calibrate_rest(RopeSwaySensor(cal), [frame_at_image_angle(1.4, seed=s) for s in range(3)], solve="zero")
    assert res.calibration.roll_deg == 1.0 and abs(res.calibration.zero_deg - 0.4) < MAX_DEG / 3


def test_fit_plane_matrix_recovers_the_perspective_map():
    """Exact image angles of a plane turned 25 deg: the fitted map equals the true one up to scale."""
    true = np.array(perspective_matrix(25.0))
    sway = np.array([-12.0, -5.0, 0.0, 4.0, 11.0])
    img = [math.degrees(math.atan2(*(true @ [math.sin(math.radians(t)), math.cos(math.radians(t))]))) for t in sway]
    fit = np.array(fit_plane_matrix(img, sway))
    assert np.allclose(fit / np.linalg.norm(fit), true / np.linalg.norm(true), atol=1e-9)


def test_plane_mapping_from_a_few_known_poses():
    """Five frames at known sway through a 25-deg-turned plane; afterwards other angles read true."""
    m = np.array(perspective_matrix(25.0))

    def image_angle(sway):
        t = math.radians(sway)
        return math.degrees(math.atan2(*(m @ [math.sin(t), math.cos(t)])))

    poses = [-12.0, -6.0, 0.0, 5.0, 12.0]
    res = calibrate_plane(RopeSwaySensor(CAL), [frame_at_image_angle(image_angle(t), seed=i) for i, t in enumerate(poses)], poses)
    assert res.frames_used == 5 and res.residual_deg < MAX_DEG / 2
    sensor = RopeSwaySensor(res.calibration)
    for i, sway in enumerate((-9.0, 2.5, 8.0)):
        r = sensor.measure(frame_at_image_angle(image_angle(sway), seed=20 + i))
        assert r and abs(r.sway_deg - sway) < MAX_DEG
    # uncalibrated, the sensor reads the image angle, which the turned plane foreshortens by 0.4 deg here
    r0 = RopeSwaySensor(CAL).measure(frame_at_image_angle(image_angle(-9.0), seed=20))
    assert abs(r0.sway_deg - image_angle(-9.0)) < MAX_DEG and abs(image_angle(-9.0) + 9.0) > 0.3


def test_pivot_from_a_swinging_rope():
    """Start 12 px off; lines at several angles intersect at the true pivot (0.3 px in u, a few px in v)."""
    guess = replace(CAL, pivot_px=(P[0] + 12.0, P[1] + 30.0))
    frames = [frame_at_image_angle(a, seed=i) for i, a in enumerate((-12.0, -6.0, 0.5, 7.0, 13.0))]
    res = calibrate_pivot(RopeSwaySensor(guess), frames)
    u, v = res.calibration.pivot_px
    assert abs(u - P[0]) < 0.3 and abs(v - P[1]) < 5.0
    assert res.residual_deg < MAX_DEG / 2


def test_helpers_refuse_too_little_evidence():
    with pytest.raises(SensorInputError, match="need 3"):
        calibrate_rest(RopeSwaySensor(CAL), [render(RopeScene(rope=None))] * 3)
    with pytest.raises(SensorInputError, match="swing the rope"):
        calibrate_pivot(RopeSwaySensor(CAL), [frame_at_image_angle(1.0, seed=s) for s in range(3)])
    with pytest.raises(SensorInputError, match="at least three"):
        fit_plane_matrix([1.0, 2.0], [1.0, 2.0])
