"""The pendulum Kalman filter: no added delay at the pendulum frequency, a rate better than differencing.

Truth is the free damped pendulum of shared/notes/paper.md §3 (small angles, L = 1 m, ζ = 0.005):
θ(t) = A exp(-ζωt) cos(ω_d t), sampled at 100 Hz with Gaussian measurement noise.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from rope_synth import PAPER_LAB_PIVOT_PX, Rope, RopeScene, render

from sensors.sway import (
    RopeSwaySensor,
    SwayCalibration,
    TemporalConfig,
    frequency_response,
)
from sensors.sway.temporal import PendulumKalman

CFG = TemporalConfig(rope_length_m=1.0, damping_ratio=0.005)
DT_S = 0.01
#: the filter may add at most this delay on a free swing (its stated figure is ~0.01 ms)
MAX_DELAY_S = 1e-3
AMPLITUDE_DEG = 8.0


def free_swing(t):
    w = CFG.omega_rad_s
    z = CFG.damping_ratio
    wd = w * math.sqrt(1 - z * z)
    e = np.exp(-z * w * t)
    theta = AMPLITUDE_DEG * e * np.cos(wd * t)
    rate = AMPLITUDE_DEG * e * (-z * w * np.cos(wd * t) - wd * np.sin(wd * t))
    return theta, rate


def run_filter(sigma_deg, seconds=20.0, seed=0):
    t = np.arange(0, seconds, DT_S)
    theta, rate = free_swing(t)
    z = theta + np.random.default_rng(seed).normal(0, sigma_deg, t.size)
    kf = PendulumKalman(CFG)
    est = np.array([[e.angle_deg, e.rate_deg_s] for e in (kf.update(ti, zi, sigma_deg) for ti, zi in zip(t, z))])
    keep = t > 3.0        # after the start-up transient
    return t[keep], theta[keep], rate[keep], z[keep], est[keep]


def fitted_delay_s(t, est):
    """The shift τ that best aligns the estimate with the truth, θ(t - τ), by least squares (sub-sample)."""
    taus = np.linspace(-0.01, 0.01, 201)          # 0.1 ms steps
    cost = [np.mean((est - free_swing(t - tau)[0]) ** 2) for tau in taus]
    return float(taus[int(np.argmin(cost))])


def test_frequency_response_has_no_lag_at_the_pendulum_frequency():
    """Internal-model principle: the model's own oscillation passes with unit gain and zero phase."""
    f0 = CFG.omega_rad_s / (2 * math.pi)
    gain, phase_deg, delay_s = frequency_response(CFG, DT_S, 0.01, f0)
    assert abs(gain - 1) < 1e-3 and abs(delay_s) < MAX_DELAY_S / 10
    # off the pendulum frequency the filter does lag, and says by how much
    _, phase5, delay5 = frequency_response(CFG, DT_S, 0.05, 5.0)
    assert phase5 < 0 and delay5 > 1e-3


@pytest.mark.parametrize("sigma_deg", [0.01, 0.05])
def test_free_swing_is_tracked_without_delay_and_with_less_noise(sigma_deg):
    t, theta, rate, z, est = run_filter(sigma_deg)
    assert abs(fitted_delay_s(t, est[:, 0])) <= MAX_DELAY_S
    assert np.sqrt(np.mean((est[:, 0] - theta) ** 2)) < np.sqrt(np.mean((z - theta) ** 2))


def test_rate_beats_a_finite_difference():
    """Differencing two frames: noise sqrt(2) sigma / dt and half a frame of lag; the filter does better."""
    t, theta, rate, z, est = run_filter(0.02)
    fd = np.diff(z) / DT_S
    rms_fd = np.sqrt(np.mean((fd - rate[1:]) ** 2))
    rms_kf = np.sqrt(np.mean((est[:, 1] - rate) ** 2))
    assert rms_kf < rms_fd / 5


def test_a_long_gap_restarts_the_filter():
    kf = PendulumKalman(CFG)
    kf.update(0.0, 1.0, 0.01)
    kf.update(0.01, 1.0, 0.01)
    est = kf.update(5.0, -3.0, 0.01)        # longer than reset_after_s
    assert est.restarted and est.angle_deg == -3.0 and est.rate_deg_s == 0.0


def test_a_jump_beyond_the_gate_restarts_the_filter():
    kf = PendulumKalman(CFG)
    for i in range(50):
        kf.update(i * DT_S, 0.0, 0.01)
    assert kf.update(0.5, 6.0, 0.01).restarted


def test_the_sensor_reports_rate_and_filtered_angle_when_configured():
    """Frames of a rope swinging at a known rate: the sensor's rate follows the truth; without the filter it is None."""
    cal = SwayCalibration(roi_rows=(200, 320), pivot_px=PAPER_LAB_PIVOT_PX)
    sensor = RopeSwaySensor(cal, temporal=CFG)
    t = np.arange(0, 0.25, DT_S) + 1.0
    theta, rate = free_swing(t)
    r = None
    for i, (ti, th) in enumerate(zip(t, theta)):
        frame = render(RopeScene(rope=Rope(float(th)), seed=i), timestamp_s=float(ti))
        r = sensor.measure(frame)
        assert r and r.filtered_deg is not None and "temporal" in r.timings_ms
    # 25 frames in, the rate has converged from the unknown start (rate amplitude 8 deg x 3.13 rad/s)
    assert abs(r.rate_deg_s - rate[-1]) < 0.05 * abs(rate).max()
    assert RopeSwaySensor(cal).measure(frame).rate_deg_s is None
