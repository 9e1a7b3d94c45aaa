"""Trapezoidal motion profiles and camera frame timing (scenes/motion.py)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from scenes.motion import (
    FrameTimingSpec,
    TrapezoidalMoveSpec,
    axis_motion,
    frame_schedule,
    move_breakpoints_s,
    move_times,
)

#: Closed-form profiles are exact up to float round-off.
EXACT_TOL = 1e-12
#: Finite differences on a 10 µs grid agree with the analytic derivative to about h·a.
FD_TOL = 1e-4


def _dense(move, pad_s=1.0, n=200_001):
    t = np.linspace(0.0, move.start_s + move_times(move).duration_s + pad_s, n)
    return axis_motion((move,), t)


def test_trapezoidal_move_reaches_distance_with_its_speed_and_acceleration_limits():
    """A 2 m move at 0.5 m/s, 0.25 m/s²: accel 2 s, cruise 2 s, total d/v + v/a = 6 s (kinematics)."""
    move = TrapezoidalMoveSpec(distance_m=2.0, max_speed_m_s=0.5, max_accel_m_s2=0.25, start_s=1.0)
    mt = move_times(move)
    assert mt.accel_s == pytest.approx(2.0, abs=EXACT_TOL)
    assert mt.cruise_s == pytest.approx(2.0, abs=EXACT_TOL)
    assert mt.duration_s == pytest.approx(2.0 / 0.5 + 0.5 / 0.25, abs=EXACT_TOL)
    m = _dense(move)
    assert m.position_m[-1] == pytest.approx(2.0, abs=EXACT_TOL)
    assert np.max(np.abs(m.velocity_m_s)) == pytest.approx(0.5, abs=EXACT_TOL)
    assert np.max(np.abs(m.accel_m_s2)) == pytest.approx(0.25, abs=EXACT_TOL)
    assert m.velocity_m_s[-1] == 0.0 and m.accel_m_s2[-1] == 0.0
    # At rest before the start.
    before = m.time_s <= 1.0
    assert np.all(m.position_m[before] == 0.0) and np.all(m.velocity_m_s[before] == 0.0)
    assert move_breakpoints_s(move) == pytest.approx((1.0, 3.0, 5.0, 7.0), abs=EXACT_TOL)


def test_short_move_is_triangular_with_peak_speed_sqrt_d_a():
    """0.1 m at a = 0.4 m/s² cannot reach 1 m/s: peak sqrt(d a) = 0.2 m/s, duration 2 sqrt(d/a) = 1 s."""
    move = TrapezoidalMoveSpec(distance_m=-0.1, max_speed_m_s=1.0, max_accel_m_s2=0.4)
    mt = move_times(move)
    assert mt.cruise_s == 0.0
    assert mt.peak_speed_m_s == pytest.approx(math.sqrt(0.1 * 0.4), abs=EXACT_TOL)
    assert mt.duration_s == pytest.approx(2.0 * math.sqrt(0.1 / 0.4), abs=EXACT_TOL)
    m = _dense(move)
    assert m.position_m[-1] == pytest.approx(-0.1, abs=EXACT_TOL)
    assert np.min(m.velocity_m_s) == pytest.approx(-0.2, abs=1e-5)  # sampled peak on a 6 µs grid
    assert np.max(m.velocity_m_s) == 0.0


def test_velocity_and_acceleration_are_the_derivatives_of_position():
    """Central differences of the closed-form position reproduce the closed-form velocity."""
    move = TrapezoidalMoveSpec(distance_m=1.5, max_speed_m_s=0.4, max_accel_m_s2=0.3, start_s=0.5)
    m = _dense(move)
    dt = m.time_s[1] - m.time_s[0]
    v_fd = np.gradient(m.position_m, dt)
    assert np.max(np.abs(v_fd - m.velocity_m_s)) < FD_TOL
    a_fd = np.gradient(m.velocity_m_s, dt)
    # Away from the acceleration jumps (where a finite difference averages two phases).
    far = np.ones_like(m.time_s, dtype=bool)
    for b in move_breakpoints_s(move):
        far &= np.abs(m.time_s - b) > 3 * dt
    assert np.max(np.abs(a_fd - m.accel_m_s2)[far]) < FD_TOL


def test_moves_on_one_axis_superpose_and_zero_distance_is_no_move():
    a = TrapezoidalMoveSpec(distance_m=1.0, max_speed_m_s=0.5, max_accel_m_s2=0.5)
    b = TrapezoidalMoveSpec(distance_m=-0.3, max_speed_m_s=0.2, max_accel_m_s2=0.5, start_s=1.0)
    z = TrapezoidalMoveSpec(distance_m=0.0)
    t = np.linspace(0, 10, 101)
    both = axis_motion((a, b, z), t, start_m=2.0)
    sa, sb = axis_motion((a,), t), axis_motion((b,), t)
    np.testing.assert_allclose(both.position_m, 2.0 + sa.position_m + sb.position_m, atol=EXACT_TOL)
    np.testing.assert_allclose(both.velocity_m_s, sa.velocity_m_s + sb.velocity_m_s, atol=EXACT_TOL)
    assert both.position_m[-1] == pytest.approx(2.7, abs=EXACT_TOL)
    assert move_breakpoints_s(z) == ()


def test_frame_schedule_timestamps_are_mid_exposure_and_subframes_fill_the_window():
    """16 Hz, 4 ms: frame k spans [k/16, k/16 + 4 ms]; midpoint-rule sub-frames inside it."""
    timing = FrameTimingSpec(frame_rate_hz=16.0, n_frames=5, start_s=0.25, blur_samples=4)
    s = frame_schedule(timing, exposure_s=0.004)
    assert len(s) == 5
    np.testing.assert_allclose(s.start_s, 0.25 + np.arange(5) / 16.0, atol=EXACT_TOL)
    np.testing.assert_allclose(s.end_s - s.start_s, 0.004, atol=EXACT_TOL)
    np.testing.assert_allclose(s.timestamp_s, s.start_s + 0.002, atol=EXACT_TOL)
    assert s.subframe_times_s.shape == (5, 4)
    np.testing.assert_allclose(s.subframe_times_s[0] - s.start_s[0], [0.0005, 0.0015, 0.0025, 0.0035],
                               atol=EXACT_TOL)
    # The sub-frame samples average to the timestamp: blur is centred on the frame time.
    np.testing.assert_allclose(s.subframe_times_s.mean(axis=1), s.timestamp_s, atol=EXACT_TOL)
    f = s[3]
    assert f.index == 3 and f.exposure_s == pytest.approx(0.004)
    assert f.start_s < f.subframe_times_s[0] < f.subframe_times_s[-1] < f.end_s
    assert [fr.index for fr in s] == [0, 1, 2, 3, 4]


def test_frame_schedule_single_sample_is_the_timestamp_and_exposure_may_vary_per_frame():
    timing = FrameTimingSpec(frame_rate_hz=10.0, n_frames=3)
    s = frame_schedule(timing, exposure_s=[0.001, 0.01, 0.05])
    np.testing.assert_allclose(s.subframe_times_s[:, 0], s.timestamp_s, atol=EXACT_TOL)
    np.testing.assert_allclose(s.timestamp_s, [0.0005, 0.105, 0.225], atol=EXACT_TOL)


@pytest.mark.parametrize("exposure_s", [0.2, 0.0, -1.0, float("nan")])
def test_frame_schedule_rejects_impossible_exposures(exposure_s):
    with pytest.raises(ValueError, match="exposure_s"):
        frame_schedule(FrameTimingSpec(frame_rate_hz=10.0, n_frames=2), exposure_s=exposure_s)
