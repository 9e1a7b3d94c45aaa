"""The spherical pendulum's fixed step (scenes/spherical.py) against the laws it must obey."""
from __future__ import annotations

import math

import numpy as np
import pytest

from scenes.crane_dynamics import CraneDynamicsSpec, DriveSpec, initial_crane_state, step_crane
from scenes.motion import TrapezoidalMoveSpec
from scenes.pendulum import PendulumSpec, natural_period_s, simulate_pendulum
from scenes.spherical import hook_yaw_rk4_step, rope_rk4_step, rope_state_from_angles, sway_angles_deg

G = 9.80665
#: Required: small-amplitude period within 0.1 % of 2π sqrt(l/g).
PERIOD_REL_TOL = 1e-3
#: Required: energy drift without damping ≤ 1e-6 (relative to the swing energy) over 10 periods.
ENERGY_REL_TOL = 1e-6
#: The stepper driven like simulate_pendulum's trapezoids must agree with it to rounding [deg].
SAME_AS_PENDULUM_TOL_DEG = 1e-9
#: Conical orbit: cone angle held and revolution period 2π sqrt(l cos α / g), RK4 at 2 ms.
CONE_ANGLE_TOL_DEG = 1e-7
CONE_PERIOD_REL_TOL = 1e-6
#: Angular momentum about the vertical while hoisting (relative; RK4 truncation only).
ANGULAR_MOMENTUM_REL_TOL = 1e-8
#: The hook's torsional oscillator period (RK4 at 2 ms against 2π/ω).
YAW_PERIOD_REL_TOL = 1e-5


def _free_swing(state, length_m, n_steps, h=2e-3):
    """Free rope at fixed length, no damping: the states after each step (n_steps + 1, 6)."""
    out = [state]
    for _ in range(n_steps):
        out.append(rope_rk4_step(out[-1], h, 0.0, 0.0, length_m, 0.0, 0.0, 0.0, 0.0, G))
    return np.array(out)


def _crossing_times(t, y):
    """Upward zero crossings of y(t), linearly interpolated."""
    i = np.nonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))[0]
    return t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])


@pytest.mark.parametrize("length_m", [1.0, 10.0])
def test_small_amplitude_period_is_2pi_sqrt_l_over_g(length_m):
    """Linear pendulum T = 2π sqrt(l/g); at 0.5° the amplitude correction θ²/16 is 5e-6."""
    t_n = natural_period_s(length_m, G)
    n = int(10.5 * t_n / 2e-3)
    s = _free_swing(rope_state_from_angles(length_m, 0.5, 0.0), length_m, n)
    t = np.arange(n + 1) * 2e-3
    c = _crossing_times(t, np.degrees(np.arctan2(s[:, 0], -s[:, 2])))
    period = (c[-1] - c[0]) / (c.size - 1)
    assert c.size >= 10
    assert abs(period / t_n - 1.0) < PERIOD_REL_TOL


def test_energy_drift_without_damping_is_below_1e_6_over_ten_periods():
    """A 3-D swing at 30°/20° keeps ½|v|² + g(r_z + l) (swing energy) within 1e-6 relative."""
    s = _free_swing(rope_state_from_angles(1.0, 30.0, 20.0, 0.0, 40.0), 1.0, int(10 * natural_period_s(1.0, G) / 2e-3))
    e = 0.5 * np.sum(s[:, 3:] ** 2, axis=1) + G * (s[:, 2] + 1.0)
    assert np.max(np.abs(e - e[0])) / e[0] < ENERGY_REL_TOL
    assert np.ptp(np.degrees(np.arctan2(s[:, 1], -s[:, 2]))) > 10.0  # really three-dimensional


def test_planar_crane_steps_equal_the_existing_pendulum_with_hoisting():
    """Lag-free drives given a constant full-speed command move in exact trapezoids, so step_crane must
    reproduce simulate_pendulum (itself checked against the paper's planar equation) for the same moves."""
    drive = DriveSpec(max_speed_m_s=0.5, max_accel_m_s2=0.8, lag_s=0.0)  # ramps of 0.625 s = 625 steps
    hoist = DriveSpec(max_speed_m_s=0.25, max_accel_m_s2=0.5, lag_s=0.0)
    spec = CraneDynamicsSpec(trolley=drive, bridge=drive, hoist=hoist, rope_length_m=0.8, damping_ratio=0.02,
                             step_s=1e-3)
    state = initial_crane_state(spec, sway_x_deg=5.0, sway_x_rate_deg_s=-8.0)
    states = [state]
    for k in range(4000):
        t = k * spec.step_s
        # Full speed until 1.5 s (brake at 0.8 m/s² from then), hoisting down at full speed 1.0-2.0 s.
        states.append(step_crane(spec, states[-1], 0.5 if t < 1.5 else 0.0, 0.0,
                                 0.25 if 1.0 <= t < 2.0 else 0.0))
    trolley = (TrapezoidalMoveSpec(distance_m=0.5 * 1.5, max_speed_m_s=0.5, max_accel_m_s2=0.8),)
    hoist_moves = (TrapezoidalMoveSpec(distance_m=0.25, max_speed_m_s=0.25, max_accel_m_s2=0.5, start_s=1.0),)
    ref = simulate_pendulum(PendulumSpec(length_m=0.8, damping_ratio=0.02, initial_sway_x_deg=5.0,
                                         initial_rate_x_deg_s=-8.0, trolley_moves=trolley,
                                         hoist_moves=hoist_moves, max_step_s=1e-3),
                            [s.time_s for s in states[::100]])
    got = np.array([s.sway_x_deg for s in states[::100]])
    assert np.max(np.abs(got - ref.sway_x_deg)) < SAME_AS_PENDULUM_TOL_DEG
    np.testing.assert_allclose([s.trolley_x_m for s in states[::100]], ref.trolley_x_m, atol=1e-12)
    np.testing.assert_allclose([s.rope_length_m for s in states[::100]], ref.length_m, atol=1e-12)
    assert all(s.sway_y_deg == 0.0 for s in states)
    assert np.ptp(got) > 5.0 and ref.length_m[-1] == pytest.approx(1.05)


def test_conical_orbit_turns_at_omega_squared_g_over_l_cos_alpha():
    """Circular orbit at cone angle α: Ω² = g / (l cos α); the cone angle stays constant."""
    length_m, alpha = 2.0, math.radians(25.0)
    omega = math.sqrt(G / (length_m * math.cos(alpha)))
    radius = length_m * math.sin(alpha)
    state = (radius, 0.0, -length_m * math.cos(alpha), 0.0, omega * radius, 0.0)
    period = 2.0 * math.pi / omega
    n = int(5.2 * period / 2e-3)
    s = _free_swing(state, length_m, n)
    cone = np.degrees(np.arccos(-s[:, 2] / length_m))
    assert np.max(np.abs(cone - math.degrees(alpha))) < CONE_ANGLE_TOL_DEG
    # Revolutions: upward crossings of r_y through 0 where r_x > 0 (azimuth passing 0).
    t = np.arange(n + 1) * 2e-3
    c = _crossing_times(t, s[:, 1])
    c = c[np.interp(c, t, s[:, 0]) > 0.0]
    measured = (c[-1] - c[0]) / (c.size - 1)
    assert c.size >= 5
    assert abs(measured / period - 1.0) < CONE_PERIOD_REL_TOL
    # Not the planar period: the test tells the cone from a flat swing (sqrt(cos 25°) = 0.952).
    assert abs(measured / natural_period_s(length_m, G) - 1.0) > 0.04


def test_hoisting_conserves_angular_momentum_about_the_vertical():
    """Tension and gravity exert no torque about the vertical: (r × ṙ)_z is constant while the rope
    goes 3 m → 0.8 m → 3.8 m, although the swing's angular rate changes many times over."""
    spec = CraneDynamicsSpec(rope_length_m=3.0, damping_ratio=0.0, step_s=2e-3,
                             hoist=DriveSpec(max_speed_m_s=1.0, max_accel_m_s2=1.0, lag_s=0.1))
    state = initial_crane_state(spec, sway_x_deg=8.0, sway_y_deg=-3.0, sway_y_rate_deg_s=12.0)
    lz, rate, length = [], [], []
    for k in range(6000):
        t = k * spec.step_s
        cmd = -1.0 if t < 2.2 else (1.0 if 4.0 <= t < 7.0 else 0.0)
        state = step_crane(spec, state, 0.0, 0.0, cmd)
        rx, ry, _, vx, vy, _ = state.rope
        lz.append(rx * vy - ry * vx)
        rate.append(lz[-1] / (rx * rx + ry * ry))
        length.append(state.rope_length_m)
    lz = np.array(lz)
    assert min(length) < 0.81 and max(length) > 3.79
    assert np.max(np.abs(lz - lz[0])) / abs(lz[0]) < ANGULAR_MOMENTUM_REL_TOL
    assert np.max(np.abs(rate)) / np.min(np.abs(rate)) > 3.0


def test_hook_yaw_is_a_damped_torsional_oscillator():
    """ψ'' + 2ζωψ' + ω²ψ = 0: crossings every π/ω_d, peaks shrink by exp(-ζω t)."""
    omega, zeta, h = 2.0 * math.pi / 8.0, 0.05, 2e-3
    p, w = 0.3, 0.0
    ps = [p]
    for _ in range(int(40.0 / h)):
        p, w = hook_yaw_rk4_step(p, w, h, omega, zeta)
        ps.append(p)
    t = np.arange(len(ps)) * h
    ps = np.array(ps)
    c = _crossing_times(t, ps)
    omega_d = omega * math.sqrt(1.0 - zeta**2)
    assert abs((c[-1] - c[0]) / (c.size - 1) / (2.0 * math.pi / omega_d) - 1.0) < YAW_PERIOD_REL_TOL
    # After 40 s the envelope is 0.3·exp(-ζω·40) = 0.062 (times ≤ 1/sqrt(1-ζ²)).
    assert np.max(np.abs(ps[t > 39.0])) < 0.3 * math.exp(-zeta * omega * 39.0) / math.sqrt(1 - zeta**2) + 1e-9


def test_initial_pose_has_the_requested_projected_angles():
    s = rope_state_from_angles(2.0, 12.0, -7.0, 3.0, -4.0)
    assert sway_angles_deg(*s[:3]) == pytest.approx((12.0, -7.0), abs=1e-12)
    assert math.sqrt(s[0] ** 2 + s[1] ** 2 + s[2] ** 2) == pytest.approx(2.0, rel=1e-15)
