"""The payload pendulum (scenes/pendulum.py) against the laws it must obey."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import ellipk

from scenes.motion import TrapezoidalMoveSpec, axis_motion
from scenes.pendulum import PendulumSpec, natural_period_s, simulate_pendulum

#: Required: the small-amplitude period equals 2π sqrt(l/g) within 0.1 %.
PERIOD_REL_TOL = 1e-3
#: The exact large-amplitude period (complete elliptic integral) is matched far more tightly.
ELLIPTIC_PERIOD_REL_TOL = 1e-5
#: Required: energy within 1e-6 (relative to the swing energy, potential zero at the lowest point).
ENERGY_REL_TOL = 1e-6
#: Amplitude decay against exp(-ζωt) (linear theory; 1° amplitude keeps nonlinearity ~1e-5).
DECAY_REL_TOL = 2e-3
#: At 0.5° the x and y motions differ from two independent planar pendulums by the spherical
#: precession (3/8)ω·a·b·t ≈ 1e-3 rad over 10 periods; 5e-3 of the amplitude leaves margin.
SMALL_ANGLE_COUPLING_TOL = 5e-3
#: At 20° the coupling must be visible (precession ≈ 1 rad over 10 periods).
LARGE_ANGLE_COUPLING_MIN = 5e-2
#: The 3-D Cartesian model against the paper's planar equation, solved by DOP853 [deg].
PLANAR_MATCH_TOL_DEG = 1e-6
#: The quasi-static lag angle under constant acceleration [deg].
QUASISTATIC_TOL_DEG = 1e-4


def _crossing_times(t, y):
    """Upward zero crossings of y(t), linearly interpolated (exact to 3rd order at a crossing)."""
    i = np.nonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))[0]
    return t[i] - y[i] * (t[i + 1] - t[i]) / (y[i + 1] - y[i])


def _peaks(t, y):
    """Local maxima of y(t), refined by a parabola through three samples."""
    i = np.nonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:]))[0] + 1
    y0, y1, y2 = y[i - 1], y[i], y[i + 1]
    dt = t[1] - t[0]
    off = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return t[i] + off * dt, y1 - 0.25 * (y0 - y2) * off


@pytest.mark.parametrize("length_m", [0.25, 1.0, 3.0])
def test_small_amplitude_period_is_2pi_sqrt_l_over_g(length_m):
    """T = 2π sqrt(l/g) (linear pendulum); at 0.5° the amplitude correction θ²/16 is 5e-6."""
    spec = PendulumSpec(length_m=length_m, damping_ratio=0.0, initial_sway_x_deg=0.5)
    t_n = natural_period_s(length_m, spec.gravity_m_s2)
    t = np.linspace(0.0, 10.5 * t_n, 4001)
    tr = simulate_pendulum(spec, t)
    # Start at the extreme: the first upward crossing is at 3T/4; ten more follow.
    c = _crossing_times(t, tr.sway_x_deg)
    period = (c[-1] - c[0]) / (c.size - 1)
    assert c.size >= 10
    assert abs(period / t_n - 1.0) < PERIOD_REL_TOL


def test_large_amplitude_period_matches_the_elliptic_integral():
    """Nonlinear period T = 4 sqrt(l/g) K(sin²(θ0/2)) (complete elliptic integral of the 1st kind)."""
    theta0_deg = 40.0
    spec = PendulumSpec(length_m=1.0, damping_ratio=0.0, initial_sway_x_deg=theta0_deg)
    exact = 4.0 * math.sqrt(1.0 / spec.gravity_m_s2) * ellipk(math.sin(math.radians(theta0_deg) / 2) ** 2)
    t = np.linspace(0.0, 10.5 * exact, 8001)
    c = _crossing_times(t, simulate_pendulum(spec, t).sway_x_deg)
    period = (c[-1] - c[0]) / (c.size - 1)
    assert abs(period / exact - 1.0) < ELLIPTIC_PERIOD_REL_TOL
    # ...and it is clearly longer than the linear period (3.1 % at 40°): the model is nonlinear.
    assert period / natural_period_s(1.0, spec.gravity_m_s2) > 1.02


def test_energy_is_conserved_without_damping_or_drive_over_ten_periods():
    """A 3-D (elliptic) swing at 30°/20° keeps ½v² + g(z + l) within 1e-6 over 10 periods."""
    spec = PendulumSpec(length_m=1.0, damping_ratio=0.0, initial_sway_x_deg=30.0,
                        initial_sway_y_deg=20.0, initial_rate_y_deg_s=40.0)
    t = np.linspace(0.0, 10 * natural_period_s(1.0, spec.gravity_m_s2), 1001)
    tr = simulate_pendulum(spec, t)
    e = tr.energy_j_per_kg + spec.gravity_m_s2 * spec.length_m
    assert np.max(np.abs(e - e[0])) / e[0] < ENERGY_REL_TOL
    np.testing.assert_allclose(tr.length_m, 1.0, rtol=1e-12)
    assert np.ptp(tr.sway_y_deg) > 10.0  # the swing really is three-dimensional


def test_damping_ratio_decays_the_amplitude_as_exp_minus_zeta_omega_t():
    """θ'' + 2ζωθ' + ω²θ = 0: successive peaks shrink by exp(-ζω Δt) (linear damped oscillator)."""
    zeta, length_m = 0.01, 1.0
    spec = PendulumSpec(length_m=length_m, damping_ratio=zeta, initial_sway_x_deg=1.0)
    omega = math.sqrt(spec.gravity_m_s2 / length_m)
    t = np.linspace(0.0, 20 * natural_period_s(length_m), 20001)
    tp, yp = _peaks(t, simulate_pendulum(spec, t).sway_x_deg)
    predicted = yp[0] * np.exp(-zeta * omega * (tp - tp[0]))
    assert yp.size >= 15
    assert np.max(np.abs(yp / predicted - 1.0)) < DECAY_REL_TOL
    assert yp[-1] < 0.35  # the amplitude really decayed (exp(-0.01·ω·19T) ≈ 0.30)


def _coupling(amp_x_deg, rate_y_deg_s):
    """Largest deviation of the 3-D swing from two independent planar swings, over 10 periods."""
    t = np.linspace(0.0, 10 * natural_period_s(1.0), 2001)
    both = simulate_pendulum(PendulumSpec(damping_ratio=0.0, initial_sway_x_deg=amp_x_deg,
                                          initial_rate_y_deg_s=rate_y_deg_s), t)
    only_x = simulate_pendulum(PendulumSpec(damping_ratio=0.0, initial_sway_x_deg=amp_x_deg), t)
    only_y = simulate_pendulum(PendulumSpec(damping_ratio=0.0, initial_rate_y_deg_s=rate_y_deg_s), t)
    assert np.all(only_x.sway_y_deg == 0.0) and np.all(only_y.sway_x_deg == 0.0)
    dx = np.max(np.abs(both.sway_x_deg - only_x.sway_x_deg)) / np.ptp(only_x.sway_x_deg) * 2
    dy = np.max(np.abs(both.sway_y_deg - only_y.sway_y_deg)) / np.ptp(only_y.sway_y_deg) * 2
    return max(dx, dy)


def test_two_axis_coupling_vanishes_at_small_angles_and_appears_at_large_ones():
    """Spherical pendulum: an elliptic swing precesses at (3/8)ω·a·b, so x/y decouple as a·b → 0."""
    omega_rad_s = math.sqrt(9.80665 / 1.0)  # a rate of b·ω deg/s swings to about b degrees
    small = _coupling(0.5, 0.3 * omega_rad_s)  # 0.5° × 0.3° ellipse
    large = _coupling(20.0, 15.0 * omega_rad_s)  # 20° × ~15° ellipse
    assert small < SMALL_ANGLE_COUPLING_TOL
    assert large > LARGE_ANGLE_COUPLING_MIN


def test_planar_motion_with_drive_hoist_and_damping_matches_the_paper_equation():
    """Paper §3: l θ'' + 2 l' θ' + a cos θ + g sin θ = -(c/(m l)) θ', solved independently by DOP853."""
    g = 9.80665
    trolley = (TrapezoidalMoveSpec(distance_m=1.2, max_speed_m_s=0.6, max_accel_m_s2=0.8, start_s=0.3),
               TrapezoidalMoveSpec(distance_m=-0.4, max_speed_m_s=0.5, max_accel_m_s2=1.0, start_s=3.1))
    hoist = (TrapezoidalMoveSpec(distance_m=0.6, max_speed_m_s=0.3, max_accel_m_s2=0.5, start_s=1.0),)
    spec = PendulumSpec(length_m=0.8, damping_ratio=0.02, initial_sway_x_deg=5.0,
                        initial_rate_x_deg_s=-8.0, trolley_moves=trolley, hoist_moves=hoist)
    t = np.linspace(0.0, 6.0, 601)
    tr = simulate_pendulum(spec, t)
    c_per_m = 2 * 0.02 * math.sqrt(g / 0.8) * 0.8**2

    def profile(moves, tt, start=0.0):
        """Position, velocity, acceleration of superposed trapezoids, written out independently."""
        x, v, a = start, 0.0, 0.0
        for m in moves:
            d, vm, am = abs(m.distance_m), m.max_speed_m_s, m.max_accel_m_s2
            ta = vm / am if d >= vm * vm / am else math.sqrt(d / am)
            vp, tc = am * ta, max(d / (am * ta) - ta, 0.0)
            tau, sg = tt - m.start_s, math.copysign(1.0, m.distance_m)
            if tau <= 0.0:
                continue
            if tau < ta:
                x, v, a = x + sg * am * tau**2 / 2, v + sg * am * tau, a + sg * am
            elif tau < ta + tc:
                x, v = x + sg * (vp * ta / 2 + vp * (tau - ta)), v + sg * vp
            elif tau < 2 * ta + tc:
                rest = 2 * ta + tc - tau
                x, v, a = x + sg * (d - am * rest**2 / 2), v + sg * am * rest, a - sg * am
            else:
                x += sg * d
        return x, v, a

    def rhs(tt, y):
        th, om = y
        a = profile(trolley, tt)[2]
        ln, ld, _ = profile(hoist, tt, 0.8)
        return [om, (-2 * ld * om - a * math.cos(th) - g * math.sin(th) - c_per_m / ln * om) / ln]

    ref = solve_ivp(rhs, (0.0, 6.0), [math.radians(5.0), math.radians(-8.0)], method="DOP853",
                    t_eval=t, rtol=1e-12, atol=1e-12, max_step=0.01)
    assert np.max(np.abs(tr.sway_x_deg - np.degrees(ref.y[0]))) < PLANAR_MATCH_TOL_DEG
    assert np.max(np.abs(tr.sway_x_rate_deg_s - np.degrees(ref.y[1]))) < 100 * PLANAR_MATCH_TOL_DEG
    assert np.all(tr.sway_y_deg == 0.0)
    np.testing.assert_allclose(tr.length_m, axis_motion(hoist, t, start_m=0.8).position_m, atol=1e-12)
    np.testing.assert_allclose(tr.trolley_x_m, axis_motion(trolley, t).position_m, atol=1e-15)


def test_constant_acceleration_tilts_the_rope_back_by_atan_a_over_g():
    """In the accelerating frame the rope settles at θ = -atan(a/g) (payload lags: sign check)."""
    # Long moves: the trolley accelerates for 10 s, the bridge for 16.7 s; sampled at 9 s.
    move = TrapezoidalMoveSpec(distance_m=100.0, max_speed_m_s=5.0, max_accel_m_s2=0.5)
    bridge = TrapezoidalMoveSpec(distance_m=100.0, max_speed_m_s=5.0, max_accel_m_s2=0.3)
    spec = PendulumSpec(length_m=1.0, damping_ratio=0.5, trolley_moves=(move,), bridge_moves=(bridge,))
    tr = simulate_pendulum(spec, [9.0])
    g = spec.gravity_m_s2
    # Both axes accelerate: the rope direction is (-a_x, -a_y, -g) normalised.
    assert tr.sway_x_deg[0] == pytest.approx(-math.degrees(math.atan(0.5 / g)), abs=QUASISTATIC_TOL_DEG)
    assert tr.sway_y_deg[0] == pytest.approx(-math.degrees(math.atan(0.3 / g)), abs=QUASISTATIC_TOL_DEG)
    assert tr.trolley_velocity_m_s[0] == pytest.approx(4.5)


def test_initial_pose_and_output_shapes():
    """The projected angles at t = 0 are exactly the requested ones; times may come in any order."""
    spec = PendulumSpec(length_m=2.0, initial_sway_x_deg=12.0, initial_sway_y_deg=-7.0,
                        initial_rate_x_deg_s=3.0, initial_rate_y_deg_s=-4.0, trolley_start_m=1.5)
    t = np.array([[0.7, 0.0], [0.3, 0.7]])
    tr = simulate_pendulum(spec, t)
    assert tr.sway_x_deg.shape == (2, 2) and tr.rope_vector_m.shape == (2, 2, 3)
    assert tr.sway_x_deg[0, 1] == pytest.approx(12.0, abs=1e-12)
    assert tr.sway_y_deg[0, 1] == pytest.approx(-7.0, abs=1e-12)
    assert tr.sway_x_rate_deg_s[0, 1] == pytest.approx(3.0, abs=1e-9)
    assert tr.sway_y_rate_deg_s[0, 1] == pytest.approx(-4.0, abs=1e-9)
    assert tr.sway_x_deg[0, 0] == tr.sway_x_deg[1, 1]
    assert tr.payload_position_m[0, 1, 0] == pytest.approx(1.5 + tr.rope_vector_m[0, 1, 0])
    single = simulate_pendulum(spec, [0.3])
    assert single.sway_x_deg[0] == pytest.approx(tr.sway_x_deg[1, 0], abs=1e-12)


def test_invalid_specs_and_times_fail_with_named_fields():
    with pytest.raises(ValueError, match="hoist_moves"):
        PendulumSpec(length_m=0.5, hoist_moves=(TrapezoidalMoveSpec(distance_m=-0.49),))
    with pytest.raises(ValueError, match="time_s"):
        simulate_pendulum(PendulumSpec(), [-0.1, 1.0])
    with pytest.raises(ValueError, match="time_s"):
        simulate_pendulum(PendulumSpec(), [])
