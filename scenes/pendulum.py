"""Ground-truth rope sway: the nonlinear payload pendulum under a moving trolley and bridge.

The payload is a point mass on a massless rigid rope whose length may change (hoisting). The
suspension point moves in the horizontal plane with the trolley (x) and the bridge (y), driven by
:mod:`scenes.motion` profiles. The rope swings in 3-D (a spherical pendulum), so the two axes
couple at large angles and decouple at small ones.

Frame and definitions (world axes, metres, z up):

* suspension point ``s(t) = (trolley_x_m, bridge_y_m, 0)``; rope vector ``r = payload - s`` with
  ``|r| = length_m`` and ``r_z < 0`` (hanging);
* ``sway_x_deg = atan2(r_x, -r_z)``: the angle of the rope projected on the x-z plane, measured
  from the downward vertical, positive when the payload is displaced toward +x (trolley axis);
* ``sway_y_deg = atan2(r_y, -r_z)``: the same in the y-z plane (bridge axis);
* ``sway_deg = acos(-r_z / |r|)``: the full angle from the vertical.

Equation of motion (the 3-D form of the paper's eq., ``shared/notes/paper.md`` §3). With
``a_s = (a_trolley, a_bridge, 0)`` the suspension acceleration, ``v = dr/dt`` and
``v_t = v - (v·n) n`` its part across the rope (``n = r/|r|``)::

    d²r/dt² = -g ẑ - a_s - (c/(m l²)) v_t + λ r,      λ from  d²(r·r)/dt² = d²(l²)/dt²

i.e. ``r·r̈ = l'² + l l'' - |v|²``; the rope tension is ``-m λ l``. In the plane (``r = l (sin θ,
0, -cos θ)``) this reduces exactly to the paper's ``l θ'' + 2 l' θ' + a cos θ + g sin θ =
-(c/(m l)) θ'``, and for small angles to ``θ'' + 2ζω θ' + ω² θ = -a/l``, ω = sqrt(g/l).
Cartesian coordinates have no singular pose; the constraint is restored after every step by
projection (r scaled to length l, radial velocity set to l').

Integration: classic RK4 (the one step of :func:`scenes.spherical.rope_rk4_step`, which derives
these equations) with a fixed step no longer than ``max_step_s``, on a grid that contains
every requested time and every breakpoint of the motion profiles exactly (the drive acceleration
is piecewise constant, so each sub-interval is smooth and RK4 keeps its 4th order). Pure Python
floats in the inner loop: for a 3-vector that is several times faster than numpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from scenes.constants import STANDARD_GRAVITY_M_S2
from scenes.motion import TrapezoidalMoveSpec, axis_motion, move_breakpoints_s
from scenes.spherical import damping_per_mass, rope_rk4_step, rope_state_from_angles

__all__ = ["PendulumSpec", "RopeTrajectory", "simulate_pendulum", "natural_period_s",
           "STANDARD_GRAVITY_M_S2"]

#: Standard gravity [m/s²] (CGPM 1901); local g in a hall differs by up to 0.3 %.

#: Shortest rope the simulation accepts [m]: below it the pendulum frequency makes the fixed step
#: meaningless and the payload would hit the trolley.
MIN_LENGTH_M = 0.05


@dataclass(frozen=True)
class PendulumSpec:
    """The payload pendulum: rope, damping, initial sway and the crane moves that drive it.

    ======================  =======  ==========================================================
    field                   unit     meaning
    ======================  =======  ==========================================================
    length_m                m        rope length at t = 0 (suspension point to payload centre)
    gravity_m_s2            m/s²     gravitational acceleration
    damping_ratio           1        ζ at the initial length (a rope: 1e-4 ... 1e-2)
    initial_sway_x_deg      deg      projected sway angle about the trolley axis at t = 0
    initial_sway_y_deg      deg      projected sway angle about the bridge axis at t = 0
    initial_rate_x_deg_s    deg/s    d(sway_x)/dt at t = 0
    initial_rate_y_deg_s    deg/s    d(sway_y)/dt at t = 0
    trolley_start_m         m        trolley position at t = 0
    bridge_start_m          m        bridge position at t = 0
    trolley_moves           -        trapezoidal moves of the trolley (x), superposed
    bridge_moves            -        trapezoidal moves of the bridge (y), superposed
    hoist_moves             -        rope length changes (+ lengthens, i.e. lowers the payload)
    max_step_s              s        longest RK4 step
    ======================  =======  ==========================================================

    Damping is the paper's: a torque ``-c θ'`` about the suspension point, so ``c/m = 2 ζ ω0 l0²``
    with ω0 = sqrt(g/l0); while hoisting, the effective ζ changes as (l0/l)^(3/2).
    The crane starts at rest; the sway angles are set with the rope length ``length_m``.
    """

    length_m: float = field(default=1.0, metadata={
        "unit": "m", "range": (MIN_LENGTH_M, 100.0), "doc": "rope length at t = 0"})
    gravity_m_s2: float = field(default=STANDARD_GRAVITY_M_S2, metadata={
        "unit": "m/s^2", "range": (9.7, 9.9), "doc": "gravitational acceleration"})
    damping_ratio: float = field(default=0.002, metadata={
        "range": (0.0, 1.0), "doc": "damping ratio ζ at the initial length"})
    initial_sway_x_deg: float = field(default=0.0, metadata={
        "unit": "deg", "range": (-80.0, 80.0), "doc": "sway about the trolley axis at t = 0"})
    initial_sway_y_deg: float = field(default=0.0, metadata={
        "unit": "deg", "range": (-80.0, 80.0), "doc": "sway about the bridge axis at t = 0"})
    initial_rate_x_deg_s: float = field(default=0.0, metadata={
        "unit": "deg/s", "range": (-1000.0, 1000.0), "doc": "sway_x rate at t = 0"})
    initial_rate_y_deg_s: float = field(default=0.0, metadata={
        "unit": "deg/s", "range": (-1000.0, 1000.0), "doc": "sway_y rate at t = 0"})
    trolley_start_m: float = field(default=0.0, metadata={"unit": "m", "doc": "trolley position at t = 0"})
    bridge_start_m: float = field(default=0.0, metadata={"unit": "m", "doc": "bridge position at t = 0"})
    trolley_moves: tuple[TrapezoidalMoveSpec, ...] = field(default=(), metadata={
        "doc": "trapezoidal moves of the trolley along x"})
    bridge_moves: tuple[TrapezoidalMoveSpec, ...] = field(default=(), metadata={
        "doc": "trapezoidal moves of the bridge along y"})
    hoist_moves: tuple[TrapezoidalMoveSpec, ...] = field(default=(), metadata={
        "doc": "rope length changes; + lengthens the rope (lowers the payload)"})
    max_step_s: float = field(default=2e-3, metadata={
        "unit": "s", "gt": 0.0, "range": (None, 0.05), "doc": "longest integration step"})

    def __post_init__(self) -> None:
        shortest = self.length_m + sum(min(m.distance_m, 0.0) for m in self.hoist_moves)
        if shortest < MIN_LENGTH_M:
            raise ValueError(
                f"length_m ({self.length_m:g} m) plus the shortening hoist_moves "
                f"({shortest - self.length_m:g} m) can leave the rope at {shortest:g} m, "
                f"shorter than {MIN_LENGTH_M} m; lengthen length_m or shorten the hoist moves")


def natural_period_s(length_m: float, gravity_m_s2: float = STANDARD_GRAVITY_M_S2) -> float:
    """Small-amplitude pendulum period 2π sqrt(l/g) [s]."""
    return 2.0 * math.pi * math.sqrt(length_m / gravity_m_s2)


@dataclass(frozen=True, eq=False)
class RopeTrajectory:
    """The rope pose at the requested times (arrays of shape (N,), vectors (N, 3)).

    =========================  ======  ========================================================
    attribute                  unit    meaning
    =========================  ======  ========================================================
    time_s                     s       the requested times, in the order asked
    sway_x_deg, sway_y_deg     deg     projected sway angles (see module docstring)
    sway_x_rate_deg_s, _y_     deg/s   their time derivatives
    sway_deg                   deg     full angle of the rope from the vertical
    length_m                   m       rope length
    length_rate_m_s            m/s     d(length)/dt (+ = lowering)
    trolley_x_m, bridge_y_m    m       suspension point position
    trolley_velocity_m_s, ...  m/s     suspension point velocity (bridge_velocity_m_s)
    trolley_accel_m_s2, ...    m/s²    suspension point acceleration (bridge_accel_m_s2)
    rope_vector_m              m       r = payload - suspension point (N, 3)
    rope_velocity_m_s          m/s     dr/dt (N, 3), relative to the suspension point
    payload_position_m         m       s + r in world coordinates (N, 3)
    energy_j_per_kg            J/kg    ½|dr/dt|² + g r_z: constant for a free, undamped,
                                       fixed-length pendulum (a check of the integrator)
    =========================  ======  ========================================================
    """

    time_s: np.ndarray
    sway_x_deg: np.ndarray
    sway_y_deg: np.ndarray
    sway_x_rate_deg_s: np.ndarray
    sway_y_rate_deg_s: np.ndarray
    sway_deg: np.ndarray
    length_m: np.ndarray
    length_rate_m_s: np.ndarray
    trolley_x_m: np.ndarray
    trolley_velocity_m_s: np.ndarray
    trolley_accel_m_s2: np.ndarray
    bridge_y_m: np.ndarray
    bridge_velocity_m_s: np.ndarray
    bridge_accel_m_s2: np.ndarray
    rope_vector_m: np.ndarray
    rope_velocity_m_s: np.ndarray
    payload_position_m: np.ndarray
    energy_j_per_kg: np.ndarray

    def __len__(self) -> int:
        return int(self.time_s.size)


def _initial_state(spec: PendulumSpec) -> tuple[list[float], list[float]]:
    """Rope vector and velocity at t = 0 from the projected angles and their rates."""
    rope = rope_state_from_angles(spec.length_m, spec.initial_sway_x_deg, spec.initial_sway_y_deg,
                                  spec.initial_rate_x_deg_s, spec.initial_rate_y_deg_s)
    return list(rope[:3]), list(rope[3:])


def simulate_pendulum(spec: PendulumSpec, time_s) -> RopeTrajectory:
    """Integrate the rope from t = 0 and return its pose at each of ``time_s`` [s] (≥ 0, any order).

    Cost grows with the last requested time (``t_max / max_step_s`` RK4 steps, about 25 µs each)
    plus one step per distinct requested time.
    """
    t_req = np.asarray(time_s, dtype=float)
    shape = t_req.shape
    t_flat = t_req.ravel()
    if t_flat.size == 0:
        raise ValueError("time_s is empty; ask for at least one time")
    if not np.all(np.isfinite(t_flat)) or np.any(t_flat < 0.0):
        raise ValueError("time_s must be finite and >= 0 (the simulation starts at t = 0)")
    t_out, inverse = np.unique(t_flat, return_inverse=True)

    g = spec.gravity_m_s2
    l0 = spec.length_m
    # c/m of the paper's torque damper, fixed by ζ at the initial length.
    c_per_m = damping_per_mass(spec.damping_ratio, l0, g)

    breaks = {0.0}
    for m in (*spec.trolley_moves, *spec.bridge_moves, *spec.hoist_moves):
        breaks.update(b for b in move_breakpoints_s(m) if b <= t_out[-1])
    nodes = np.unique(np.concatenate([np.fromiter(breaks, float), t_out]))

    # Drive and hoist on the node grid: values at the nodes, and the constant acceleration of each
    # interval (taken at its midpoint, away from the phase boundaries).
    mids = 0.5 * (nodes[1:] + nodes[:-1])
    ax_mid = axis_motion(spec.trolley_moves, mids).accel_m_s2
    ay_mid = axis_motion(spec.bridge_moves, mids).accel_m_s2
    hoist_nodes = axis_motion(spec.hoist_moves, nodes, start_m=l0)
    hl_mid = axis_motion(spec.hoist_moves, mids).accel_m_s2

    r, v = _initial_state(spec)
    rx, ry, rz = r
    vx, vy, vz = v
    out_index = {float(t): i for i, t in enumerate(t_out)}
    states = np.empty((t_out.size, 6))
    if 0.0 in out_index:
        states[out_index[0.0]] = (rx, ry, rz, vx, vy, vz)

    h_max = spec.max_step_s
    for k in range(nodes.size - 1):
        t_a, t_b = float(nodes[k]), float(nodes[k + 1])
        span = t_b - t_a
        n_steps = max(1, math.ceil(span / h_max - 1e-9))
        h = span / n_steps
        ax, ay, lacc = float(ax_mid[k]), float(ay_mid[k]), float(hl_mid[k])
        la, lva = float(hoist_nodes.position_m[k]), float(hoist_nodes.velocity_m_s[k])

        state = (rx, ry, rz, vx, vy, vz)
        tau = 0.0
        for _ in range(n_steps):
            state = rope_rk4_step(state, h, ax, ay, la, lva, lacc, tau, c_per_m, g)
            tau += h
        rx, ry, rz, vx, vy, vz = state
        i = out_index.get(t_b)
        if i is not None:
            states[i] = (rx, ry, rz, vx, vy, vz)

    states = states[inverse].reshape(*shape, 6) if shape else states[inverse].reshape(6)
    return _trajectory(spec, t_req, states)


def _trajectory(spec: PendulumSpec, t: np.ndarray, states: np.ndarray) -> RopeTrajectory:
    r = states[..., :3]
    v = states[..., 3:]
    rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    length = np.sqrt(rx**2 + ry**2 + rz**2)
    # d/dt atan2(r_x, -r_z) = (r_x v_z - r_z v_x) / (r_x² + r_z²)
    rate_x = (rx * vz - rz * vx) / (rx**2 + rz**2)
    rate_y = (ry * vz - rz * vy) / (ry**2 + rz**2)
    trolley = axis_motion(spec.trolley_moves, t, start_m=spec.trolley_start_m)
    bridge = axis_motion(spec.bridge_moves, t, start_m=spec.bridge_start_m)
    hoist = axis_motion(spec.hoist_moves, t, start_m=spec.length_m)
    susp = np.stack([trolley.position_m, bridge.position_m, np.zeros_like(t)], axis=-1)
    return RopeTrajectory(
        time_s=t,
        sway_x_deg=np.degrees(np.arctan2(rx, -rz)),
        sway_y_deg=np.degrees(np.arctan2(ry, -rz)),
        sway_x_rate_deg_s=np.degrees(rate_x),
        sway_y_rate_deg_s=np.degrees(rate_y),
        sway_deg=np.degrees(np.arccos(np.clip(-rz / length, -1.0, 1.0))),
        length_m=length,
        length_rate_m_s=hoist.velocity_m_s,
        trolley_x_m=trolley.position_m,
        trolley_velocity_m_s=trolley.velocity_m_s,
        trolley_accel_m_s2=trolley.accel_m_s2,
        bridge_y_m=bridge.position_m,
        bridge_velocity_m_s=bridge.velocity_m_s,
        bridge_accel_m_s2=bridge.accel_m_s2,
        rope_vector_m=r,
        rope_velocity_m_s=v,
        payload_position_m=susp + r,
        energy_j_per_kg=0.5 * (vx**2 + vy**2 + vz**2) + spec.gravity_m_s2 * rz,
    )
