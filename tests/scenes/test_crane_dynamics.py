"""The crane plant (scenes/crane_dynamics.py): drive limits and lag, Froude similarity, determinism."""
from __future__ import annotations

import math

import numpy as np
import pytest

from scenes.crane_dynamics import (CraneDynamicsSpec, DriveSpec, drive_accel, initial_crane_state,
                                   simulate_commands, step_crane)


def _commands(n, trolley=0.0, bridge=0.0, hoist=0.0):
    cmd = np.zeros((n, 3))
    cmd[:, 0], cmd[:, 1], cmd[:, 2] = trolley, bridge, hoist
    return cmd


def test_drive_obeys_speed_and_acceleration_limits():
    """A command of 10× full speed: the speed ramps at exactly a_max and stops at v_max, never beyond."""
    spec = CraneDynamicsSpec()
    tr = simulate_commands(spec, initial_crane_state(spec), _commands(8000, trolley=20.0, bridge=-15.0))
    v, h = tr.trolley_velocity_m_s, spec.step_s
    a = np.diff(v) / h
    assert np.max(v) == pytest.approx(spec.trolley.max_speed_m_s, abs=1e-12)
    assert np.max(np.abs(a)) <= spec.trolley.max_accel_m_s2 * (1 + 1e-12)
    # Accel-limited up to v_max - a_max τ = 1.9 m/s (at 3.8 s), then the lag's exponential tail.
    assert v[int(3.6 / h)] == pytest.approx(0.5 * 3.6, rel=1e-9)
    assert np.min(tr.bridge_velocity_m_s) == pytest.approx(-spec.bridge.max_speed_m_s, abs=1e-12)
    # Positions integrate the speed exactly (piecewise-constant acceleration).
    np.testing.assert_allclose(tr.trolley_x_m[1:], np.cumsum(0.5 * (v[1:] + v[:-1]) * h), rtol=0, atol=1e-10)


def test_drive_follows_a_small_step_with_its_first_order_lag():
    """Unsaturated: v_k = u (1 - (1 - h/τ)^k) exactly, within 1e-3 of u(1 - e^(-t/τ)) at h = τ/100."""
    drive = DriveSpec(max_speed_m_s=2.0, max_accel_m_s2=0.5, lag_s=0.2)
    spec = CraneDynamicsSpec(trolley=drive)
    u = 0.05  # (u - 0)/τ = 0.25 m/s² < a_max: the lag alone shapes the response
    tr = simulate_commands(spec, initial_crane_state(spec), _commands(500, trolley=u))
    k = np.arange(501)
    np.testing.assert_allclose(tr.trolley_velocity_m_s, u * (1 - (1 - spec.step_s / 0.2) ** k), rtol=1e-12, atol=1e-15)
    i = int(0.2 / spec.step_s)
    assert abs(tr.trolley_velocity_m_s[i] / (u * (1 - math.exp(-1.0))) - 1.0) < 1e-2
    assert drive_accel(drive, 0.0, u, spec.step_s) == pytest.approx(u / 0.2)


def test_same_commands_give_bit_identical_trajectories():
    """Determinism: seeded random commands (held 0.5 s each), simulated twice, give equal bits everywhere."""
    spec = CraneDynamicsSpec(rope_length_m=4.0)
    rng = np.random.default_rng(1234)
    cmd = np.repeat(rng.uniform(-2.5, 2.5, size=(12, 3)) * np.array([1.0, 1.0, 0.3]), 250, axis=0)
    start = initial_crane_state(spec, sway_x_deg=2.0, sway_y_deg=-1.0, hook_yaw_rad=0.2)
    a, b = simulate_commands(spec, start, cmd), simulate_commands(spec, start, cmd)
    for name in ("time_s", "trolley_x_m", "bridge_y_m", "rope_length_m", "rope", "hook_yaw_rad", "sway_x_deg"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.ptp(a.sway_x_deg) > 1.0 and np.ptp(a.rope_length_m) > 0.1  # the run did something
    # Truth per step: hook = suspension point + rope vector, at the rope's length.
    np.testing.assert_allclose(a.hook_position_m[:, 0] - a.trolley_x_m, a.rope[:, 0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(a.hook_position_m - np.stack(
        [a.trolley_x_m, a.bridge_y_m, 0 * a.time_s], axis=-1), axis=1), a.rope_length_m, rtol=1e-12)


def test_froude_scaled_crane_sways_alike_in_scaled_time():
    """A 1 m crane scaled from the 10 m one, given the time-scaled command, has the same sway angles."""
    big = CraneDynamicsSpec(rope_length_m=10.0)
    lab = big.froude_scaled(1.0)
    s = math.sqrt(0.1)
    assert lab.step_s == pytest.approx(big.step_s * s) and lab.trolley.lag_s == pytest.approx(0.2 * s)
    n = 6000
    cmd = np.zeros((n, 3))
    cmd[: n // 3, 0] = big.trolley.max_speed_m_s
    a = simulate_commands(big, initial_crane_state(big), cmd)
    b = simulate_commands(lab, initial_crane_state(lab), cmd * s)
    np.testing.assert_allclose(b.time_s, a.time_s * s, rtol=1e-12)
    assert np.max(np.abs(a.sway_x_deg - b.sway_x_deg)) < 1e-9
    np.testing.assert_allclose(b.sway_m, a.sway_m * 0.1, atol=1e-12)
    assert np.max(np.abs(a.sway_x_deg)) > 1.0


def test_invalid_specs_and_commands_fail_with_the_value_named():
    with pytest.raises(ValueError, match="lag_s"):
        CraneDynamicsSpec(trolley=DriveSpec(lag_s=1e-3), step_s=2e-3)
    with pytest.raises(ValueError, match="max_speed_m_s"):
        DriveSpec(max_speed_m_s=0.0)
    with pytest.raises(ValueError, match="rope_length_m"):
        CraneDynamicsSpec(rope_length_m=0.01)
    spec = CraneDynamicsSpec(rope_length_m=0.3)
    with pytest.raises(ValueError, match="shorter than"):
        simulate_commands(spec, initial_crane_state(spec), _commands(2000, hoist=-1.0))
    with pytest.raises(ValueError, match="not finite"):
        step_crane(spec, initial_crane_state(spec), float("nan"))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        simulate_commands(spec, initial_crane_state(spec), np.zeros((5, 2)))
