"""The spherical payload pendulum as a stepper: one fixed step of the rope under a moving trolley.

:mod:`scenes.pendulum` integrates the rope along crane moves known in advance; a closed loop
(:mod:`scenes.crane_dynamics`) knows the suspension's acceleration only one step ahead. Both use
the one step defined here, so the equations of motion live in one place.

Frame and definitions (as :mod:`scenes.pendulum` and the dataset truth; world axes, metres, z up):
suspension point ``s(t) = (x, y, 0)``, rope vector ``r = payload - s``, ``|r| = l(t)``, ``r_z < 0``;
``sway_x_deg = atan2(r_x, -r_z)`` (rope projected on the x-z plane, from the downward vertical,
+ toward +x), ``sway_y_deg = atan2(r_y, -r_z)`` likewise in the y-z plane.

Equations of motion (per unit payload mass). The payload is a point mass at ``p = s + r`` on a
massless rigid rope whose length ``l(t)`` the hoist prescribes. Lagrangian with the constraint
``g_c = ½(r·r - l²) = 0`` and multiplier λ::

    L = ½|ṡ + ṙ|² - g r_z + λ g_c

Euler-Lagrange in the three Cartesian components of r (ṡ, l are prescribed functions of time)::

    r̈ = -g ẑ - a_s + λ r + f_d,      a_s = s̈ = (a_trolley, a_bridge, 0)

with the paper's viscous torque ``-c θ'`` about the suspension point as a force across the rope,
``f_d = -(c/(m l²)) v_t``, ``v_t = ṙ - (ṙ·n) n``, ``n = r/|r|`` (it leaves the hoisting speed
alone). Differentiating the constraint twice, ``r·r̈ + |ṙ|² = l l̈ + l̇²``, gives the multiplier::

    λ = (l̇² + l l̈ - |ṙ|² - r·f) / |r|²,      f = -g ẑ - a_s + f_d

(the rope tension is ``-λ l`` per unit mass). Consequences the tests check: with ``a_s = 0`` and
``c = 0`` the energy ``½|ṙ|² + g r_z`` is constant at fixed length, and the angular momentum about
the vertical ``(r × ṙ)_z`` is constant even while hoisting (tension and gravity exert no torque
about the vertical through s); the conical orbit at angle α turns at ω² = g / (l cos α); in the
plane the equation is the paper's ``l θ'' + 2 l' θ' + a cos θ + g sin θ = -(c/(m l)) θ'``.

Integration: classic RK4 over one step of length h in which the suspension acceleration and the
hoist acceleration are constant (a drive's zero-order hold); the rope length within the step is the
exact quadratic ``l(τ) = l_a + l̇_a τ + ½ l̈ τ²``. After the step the state is projected back onto the
constraint (r scaled to l, radial speed set to l̇). Pure Python floats: for a 3-vector several times
faster than numpy.

Hook rotation about the rope (yaw ψ) is a separate, decoupled state: a damped torsional oscillator
``ψ'' + 2 ζ_ψ ω_ψ ψ' + ω_ψ² ψ = 0`` (rope twist and reeving restore it; its coupling to the sway of
a point mass is nil, and the period is held fixed while hoisting), stepped by the same RK4.
"""
from __future__ import annotations

import math

__all__ = ["rope_acceleration", "rope_rk4_step", "hook_yaw_rk4_step", "damping_per_mass",
           "rope_state_from_angles", "sway_angles_deg", "sway_rates_deg_s"]


def damping_per_mass(damping_ratio: float, length_m: float, gravity_m_s2: float) -> float:
    """c/m [m²/s] of the torque damper that gives ``damping_ratio`` at rope length ``length_m``.

    Linearised, θ'' + (c/(m l²)) θ' + (g/l) θ = 0, so c/m = 2 ζ ω l² with ω = sqrt(g/l); while
    hoisting the effective ζ then scales as (l0/l)^(3/2).
    """
    return 2.0 * damping_ratio * math.sqrt(gravity_m_s2 / length_m) * length_m * length_m


def rope_acceleration(rx, ry, rz, vx, vy, vz, ax, ay, length_m, length_rate_m_s, length_accel_m_s2,
                      c_per_m, gravity_m_s2):
    """r̈ [m/s²] of the constrained rope (module docstring) as a 3-tuple of floats.

    ``ax, ay``: suspension acceleration [m/s²]; ``length_*``: l, l̇, l̈ at this instant;
    ``c_per_m``: :func:`damping_per_mass` [m²/s].
    """
    rr = rx * rx + ry * ry + rz * rz
    vr = (vx * rx + vy * ry + vz * rz) / rr
    k_d = c_per_m / (length_m * length_m)
    # Free acceleration: gravity, the suspension's inertial force, damping across the rope.
    fx = -ax - k_d * (vx - vr * rx)
    fy = -ay - k_d * (vy - vr * ry)
    fz = -gravity_m_s2 - k_d * (vz - vr * rz)
    lam = (length_rate_m_s * length_rate_m_s + length_m * length_accel_m_s2 - (vx * vx + vy * vy + vz * vz)
           - (rx * fx + ry * fy + rz * fz)) / rr
    return fx + lam * rx, fy + lam * ry, fz + lam * rz


def rope_rk4_step(state, h, ax, ay, la, lva, lacc, tau, c_per_m, gravity_m_s2):
    """Advance the rope ``state = (rx, ry, rz, vx, vy, vz)`` [m, m/s] from τ to τ + h [s].

    Within the step the suspension accelerates at (ax, ay) [m/s²] and the rope length is
    ``l(τ) = la + lva τ + ½ lacc τ²`` (τ measured from wherever the caller's quadratic starts;
    pass ``tau=0`` with the length and rate at the step's start). Returns the projected new state.
    """
    rx, ry, rz, vx, vy, vz = state
    g = gravity_m_s2

    def accel(t, rx, ry, rz, vx, vy, vz):
        ld = lva + lacc * t
        l = la + lva * t + 0.5 * lacc * t * t
        return rope_acceleration(rx, ry, rz, vx, vy, vz, ax, ay, l, ld, lacc, c_per_m, g)

    a1x, a1y, a1z = accel(tau, rx, ry, rz, vx, vy, vz)
    hh = 0.5 * h
    r2x, r2y, r2z = rx + hh * vx, ry + hh * vy, rz + hh * vz
    v2x, v2y, v2z = vx + hh * a1x, vy + hh * a1y, vz + hh * a1z
    a2x, a2y, a2z = accel(tau + hh, r2x, r2y, r2z, v2x, v2y, v2z)
    r3x, r3y, r3z = rx + hh * v2x, ry + hh * v2y, rz + hh * v2z
    v3x, v3y, v3z = vx + hh * a2x, vy + hh * a2y, vz + hh * a2z
    a3x, a3y, a3z = accel(tau + hh, r3x, r3y, r3z, v3x, v3y, v3z)
    r4x, r4y, r4z = rx + h * v3x, ry + h * v3y, rz + h * v3z
    v4x, v4y, v4z = vx + h * a3x, vy + h * a3y, vz + h * a3z
    a4x, a4y, a4z = accel(tau + h, r4x, r4y, r4z, v4x, v4y, v4z)
    h6 = h / 6.0
    rx += h6 * (vx + 2.0 * v2x + 2.0 * v3x + v4x)
    ry += h6 * (vy + 2.0 * v2y + 2.0 * v3y + v4y)
    rz += h6 * (vz + 2.0 * v2z + 2.0 * v3z + v4z)
    vx += h6 * (a1x + 2.0 * a2x + 2.0 * a3x + a4x)
    vy += h6 * (a1y + 2.0 * a2y + 2.0 * a3y + a4y)
    vz += h6 * (a1z + 2.0 * a2z + 2.0 * a3z + a4z)
    # Project back onto the constraint manifold: |r| = l, radial speed = l'.
    t_end = tau + h
    l = la + lva * t_end + 0.5 * lacc * t_end * t_end
    ld = lva + lacc * t_end
    norm = math.sqrt(rx * rx + ry * ry + rz * rz)
    nx, ny, nz = rx / norm, ry / norm, rz / norm
    vrad = vx * nx + vy * ny + vz * nz - ld
    return l * nx, l * ny, l * nz, vx - vrad * nx, vy - vrad * ny, vz - vrad * nz


def hook_yaw_rk4_step(yaw_rad, yaw_rate_rad_s, h, omega_rad_s, damping_ratio):
    """Advance the hook's rotation about the rope (ψ [rad], ψ' [rad/s]) by h [s] (RK4)."""
    w2, c = omega_rad_s * omega_rad_s, 2.0 * damping_ratio * omega_rad_s

    def acc(p, w):
        return -w2 * p - c * w

    k1p, k1w = yaw_rate_rad_s, acc(yaw_rad, yaw_rate_rad_s)
    k2p, k2w = yaw_rate_rad_s + 0.5 * h * k1w, acc(yaw_rad + 0.5 * h * k1p, yaw_rate_rad_s + 0.5 * h * k1w)
    k3p, k3w = yaw_rate_rad_s + 0.5 * h * k2w, acc(yaw_rad + 0.5 * h * k2p, yaw_rate_rad_s + 0.5 * h * k2w)
    k4p, k4w = yaw_rate_rad_s + h * k3w, acc(yaw_rad + h * k3p, yaw_rate_rad_s + h * k3w)
    return (yaw_rad + h / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p),
            yaw_rate_rad_s + h / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w))


def rope_state_from_angles(length_m, sway_x_deg, sway_y_deg, rate_x_deg_s=0.0, rate_y_deg_s=0.0):
    """Rope state ``(rx, ry, rz, vx, vy, vz)`` [m, m/s] with these projected angles and rates.

    The length is held (radial speed 0); :func:`sway_angles_deg` of the result returns the angles.
    """
    tx = math.tan(math.radians(sway_x_deg))
    ty = math.tan(math.radians(sway_y_deg))
    # r ∝ (tan φx, tan φy, -1): both projections then have exactly the requested angles.
    q = math.sqrt(1.0 + tx * tx + ty * ty)
    # Differentiate r = l (tx, ty, -1)/q with dt_i = sec²φ_i dφ_i at constant length.
    dtx = math.radians(rate_x_deg_s) * (1.0 + tx * tx)
    dty = math.radians(rate_y_deg_s) * (1.0 + ty * ty)
    dq = (tx * dtx + ty * dty) / q
    l0 = length_m
    return (l0 * tx / q, l0 * ty / q, -l0 / q,
            l0 * (dtx * q - tx * dq) / (q * q), l0 * (dty * q - ty * dq) / (q * q), l0 * dq / (q * q))


def sway_angles_deg(rx, ry, rz):
    """The projected sway angles (sway_x_deg, sway_y_deg) of rope vector r (floats)."""
    return math.degrees(math.atan2(rx, -rz)), math.degrees(math.atan2(ry, -rz))


def sway_rates_deg_s(rx, ry, rz, vx, vy, vz):
    """d/dt of :func:`sway_angles_deg` [deg/s]: d atan2(r_x, -r_z)/dt = (r_x v_z - r_z v_x)/(r_x² + r_z²)."""
    return (math.degrees((rx * vz - rz * vx) / (rx * rx + rz * rz)),
            math.degrees((ry * vz - rz * vy) / (ry * ry + rz * rz)))
