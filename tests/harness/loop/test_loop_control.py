"""Reference controllers (harness/loop/control.py): shapers, the delayed-reading estimator, LQR."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.loop.control import (HoldLastReading, InputShaper, LqrWeights, ShapedCommand, SwayEstimator, _zoh, lqr_gains,
                                  sway_model, zv_shaper, zvd_shaper)
from scenes.crane_dynamics import DriveSpec

G = 9.80665
#: Required: the shaped move's residual sway ≤ 1 % of the unshaped one at the design frequency.
SHAPER_RESIDUAL_MAX = 0.01
#: Singer & Seering: at +10 % frequency error ZV leaves cos(0.55π) = 15.6 %, ZVD cos² = 2.4 %.
ZV_OFF_DESIGN_MIN, ZVD_OFF_DESIGN_MAX = 0.12, 0.04
#: A delayed reading applied at its stamp gives the same present estimate as one applied on time.
REPLAY_TOL_RAD = 1e-12


def _residual_amplitude(u_of_t, rope_length_m, plant_length_m, lag_s=0.2, period_s=0.01, duration_s=40.0):
    """Sway amplitude sqrt(θ² + (θ'/ω)²) [rad] of the linear rigid-rope pendulum at the end of the run."""
    drive = DriveSpec(max_speed_m_s=2.0, max_accel_m_s2=1e9, lag_s=lag_s)  # linear: no limits bind
    a, b = sway_model(plant_length_m, drive, gravity_m_s2=G)
    ad, bd = _zoh(a, b, period_s)
    x = np.zeros(4)
    for k in range(round(duration_s / period_s)):
        x = ad @ x + bd * u_of_t(k * period_s)
    omega = math.sqrt(G / plant_length_m)
    return math.hypot(x[2], x[3] / omega)


def _step_move(t):
    """The operator's unshaped move: 1 m/s from 0.5 s to 10.5 s."""
    return 1.0 if 0.5 <= t < 10.5 - 1e-9 else 0.0


def _shaped(design, rope_length_m):
    sc = ShapedCommand(design(math.sqrt(G / rope_length_m)))
    return lambda t: sc(t, _step_move(t))


@pytest.mark.parametrize("design", [zv_shaper, zvd_shaper])
@pytest.mark.parametrize("rope_length_m", [1.0, 10.0])
def test_shaper_cancels_the_residual_sway_at_the_design_frequency(design, rope_length_m):
    unshaped = _residual_amplitude(_step_move, rope_length_m, rope_length_m)
    shaped = _residual_amplitude(_shaped(design, rope_length_m), rope_length_m, rope_length_m)
    assert unshaped > math.radians(1.0)  # the unshaped stop really leaves a swing
    assert shaped / unshaped <= SHAPER_RESIDUAL_MAX


def test_zvd_is_robust_to_a_ten_percent_frequency_error_and_zv_is_not():
    """Plant 1 m, shapers designed for a frequency 10 % high (rope 1/1.21 m)."""
    design_length = 1.0 / 1.1**2
    unshaped = _residual_amplitude(_step_move, 1.0, 1.0)
    zv = _residual_amplitude(_shaped(zv_shaper, design_length), design_length, 1.0) / unshaped
    zvd = _residual_amplitude(_shaped(zvd_shaper, design_length), design_length, 1.0) / unshaped
    assert zv > ZV_OFF_DESIGN_MIN and zvd < ZVD_OFF_DESIGN_MAX


def test_shaper_impulses_follow_the_damped_formulas():
    omega, zeta = 2.0, 0.1
    k = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    half = math.pi / (omega * math.sqrt(1 - zeta**2))
    zv, zvd = zv_shaper(omega, zeta), zvd_shaper(omega, zeta)
    assert zv.amplitudes == pytest.approx((1 / (1 + k), k / (1 + k))) and zv.delays_s == pytest.approx((0, half))
    assert sum(zvd.amplitudes) == pytest.approx(1.0) and zvd.duration_s == pytest.approx(2 * half)
    assert zvd.amplitudes[1] == pytest.approx(2 * k / (1 + k) ** 2)
    with pytest.raises(ValueError, match="damping_ratio"):
        zv_shaper(1.0, 1.0)
    with pytest.raises(ValueError, match="natural_frequency_rad_s"):
        zvd_shaper(0.0)
    with pytest.raises(ValueError, match="summing to 1"):
        InputShaper((0.5, 0.6), (0.0, 1.0))
    sc = ShapedCommand(zv)
    sc(1.0, 0.5)
    with pytest.raises(ValueError, match="not later"):
        sc(1.0, 0.5)


def _truth_swing(length_m=1.0, n=400, period_s=0.01):
    """θ(t_k) of a free linear pendulum at 2° (the estimator's own model, so it can be exact)."""
    omega = math.sqrt(G / length_m)
    t = np.arange(n + 1) * period_s
    return t, math.radians(2.0) * np.cos(omega * t)


def test_a_delayed_reading_gives_the_same_present_estimate_as_one_on_time():
    """Latency compensation: readings stamped at t_m and delivered 0.2 s later are replayed at t_m,
    so once all have arrived the present estimate equals that of a filter that had them on time."""
    t, theta = _truth_swing()
    accel = 0.3 * np.sin(2.0 * t)  # a trolley acceleration history the replay must reuse
    on_time = SwayEstimator(1.0, 0.01, 0.05, gravity_m_s2=G)
    late = SwayEstimator(1.0, 0.01, 0.05, gravity_m_s2=G)
    unaware = SwayEstimator(1.0, 0.01, 0.05, gravity_m_s2=G)
    pending = []
    for k in range(1, t.size):
        for est in (on_time, late, unaware):
            est.advance(t[k], accel[k - 1])
        if k % 5 == 0 and t[k] < t[-1] - 0.5:
            on_time.correct(t[k], math.degrees(theta[k]))
            pending.append((t[k] + 0.2, t[k], math.degrees(theta[k])))
        while pending and pending[0][0] <= t[k] + 1e-9:
            _, stamp, value = pending.pop(0)
            assert late.correct(stamp, value)
            assert unaware.correct(t[k], value)  # applied as if exposed on arrival
    assert not pending
    assert np.max(np.abs(np.array(on_time.estimate) - np.array(late.estimate))) < REPLAY_TOL_RAD
    # ...whereas ignoring the latency leaves a visible error.
    assert abs(unaware.estimate[0] - on_time.estimate[0]) > math.radians(0.05)


def test_estimator_tracks_a_free_swing_from_a_wrong_start():
    t, theta = _truth_swing(n=300)
    est = SwayEstimator(1.0, 0.01, 0.05, gravity_m_s2=G)
    err = []
    for k in range(1, t.size):
        est.advance(t[k], 0.0)
        if k % 5 == 0:
            est.correct(t[k], math.degrees(theta[k]))
        err.append(abs(est.estimate[0] - theta[k]))
    assert err[0] > math.radians(1.0)
    assert max(err[-50:]) < math.radians(1e-3)


def test_estimator_refuses_readings_outside_its_history_and_odd_steps():
    est = SwayEstimator(1.0, 0.01, 0.05, history_s=0.1)
    for k in range(1, 40):
        est.advance(k * 0.01, 0.0)
    assert not est.correct(0.05, 1.0)       # older than the stored 0.1 s
    assert not est.correct(1.0, 1.0)        # in the future
    assert est.correct(0.36, 1.0)
    with pytest.raises(ValueError, match="one control period"):
        est.advance(0.5, 0.0)


def test_hold_last_reading_uses_the_last_two_readings():
    h = HoldLastReading()
    assert h.estimate == (0.0, 0.0)
    assert h.correct(0.1, 1.0) and h.correct(0.2, 2.0)
    assert h.estimate == pytest.approx((math.radians(2.0), math.radians(10.0)))
    assert not h.correct(0.15, 5.0)  # out of order: refused, estimate kept
    assert h.estimate[0] == pytest.approx(math.radians(2.0))


def test_lqr_gains_are_froude_similar():
    """Dimensionless weights: K in units of l and ω is the same for a 10 m crane and its 1 m twin
    (control period scaled too), so one tuning serves both."""
    big = lqr_gains(10.0, DriveSpec(2.0, 0.5, 0.2), 0.01, gravity_m_s2=G)
    s = math.sqrt(0.1)
    small = lqr_gains(1.0, DriveSpec(2.0 * s, 0.5, 0.2 * s), 0.01 * s, gravity_m_s2=G)
    # u/(lω) = -(k_x l/(lω)) x/l - ...: the speed gain is dimensionless, the angle gain scales with lω.
    w_big, w_small = math.sqrt(G / 10.0), math.sqrt(G / 1.0)
    assert small[1] == pytest.approx(big[1], rel=1e-9)
    assert small[2] / (1.0 * w_small) == pytest.approx(big[2] / (10.0 * w_big), rel=1e-9)
    assert small[0] / w_small == pytest.approx(big[0] / w_big, rel=1e-9)
    assert LqrWeights().command > 0


def test_readings_stamped_between_ticks_are_applied_at_their_stamp():
    """Off-tick stamps (4 ms before a tick, 60 ms late): the estimator propagates to the stamp, so
    exact readings of its own model keep the error at rounding; values 4 ms off (what applying them
    at the tick would amount to) leave an error a hundred times larger."""
    omega = math.sqrt(G / 1.0)

    def truth(tt):
        return math.radians(2.0) * math.cos(omega * tt)

    errs = {}
    for shift_s in (0.0, 0.004):
        est = SwayEstimator(1.0, 0.01, 0.05, gravity_m_s2=G)
        err = []
        for k in range(1, 601):
            tk = k * 0.01
            est.advance(tk, 0.0)
            if k % 5 == 0 and k >= 10:
                stamp = tk - 0.06 - 0.004  # exposed between two ticks, arriving now
                value = truth(stamp + shift_s)
                assert est.correct(stamp, math.degrees(value))
            err.append(abs(est.estimate[0] - truth(tk)))
        errs[shift_s] = max(err[-100:])
    assert errs[0.0] < math.radians(1e-6)
    assert errs[0.004] > 100 * errs[0.0]
