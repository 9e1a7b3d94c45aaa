"""The crane as a plant for a controller: speed-commanded drives that carry the swinging payload.

A controller gives three speed commands per step (trolley along x, bridge along y, hoist: +
lengthens the rope); :func:`step_crane` advances the crane by one fixed step ``step_s``. The rope
is :mod:`scenes.spherical`'s spherical pendulum, hung from the moving suspension point.

Drive model (each axis alike; v the axis speed, u the command, h = ``step_s``)::

    u_c = clip(u, -v_max, +v_max)                        speed limit
    a   = clip((u_c - v) / max(τ, h), -a_max, +a_max)    first-order lag τ, acceleration limit
    v  += a h,    x += v h + ½ a h²                      a held constant over the step

i.e. a speed loop that follows its reference with time constant τ (a first-order lag, sampled at
the simulator step) and never exceeds the drive's acceleration; with τ ≤ h it reaches a reachable
command within one step. The acceleration is a zero-order hold over each step, so the suspension
point's motion is exactly piecewise quadratic and the rope's RK4 step sees a smooth right-hand
side. Because u_c is within ±v_max and h ≤ τ the speed never overshoots the limit.

Truth per step (:class:`CraneState`): sway angles as in the dataset truth (``sway_x_deg``: rope
projected on the x-z plane from the downward vertical, + toward +x; ``sway_y_deg`` likewise),
their rates, rope length, the hook position (suspension point + rope vector; the suspension
point is at height 0) and the hook's rotation about the rope.

Deterministic: plain float arithmetic in a fixed order, no random draws; the same commands give
bit-identical states.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from scenes.pendulum import MIN_LENGTH_M, STANDARD_GRAVITY_M_S2
from scenes.spherical import (damping_per_mass, hook_yaw_rk4_step, rope_rk4_step, rope_state_from_angles,
                              sway_angles_deg, sway_rates_deg_s)

__all__ = ["DriveSpec", "CraneDynamicsSpec", "CraneState", "CraneTrajectory", "drive_accel",
           "initial_crane_state", "step_crane", "simulate_commands"]


@dataclass(frozen=True)
class DriveSpec:
    """One speed-controlled drive (trolley, bridge or hoist).

    ===============  ======  ==============================================================
    field            unit    meaning
    ===============  ======  ==============================================================
    max_speed_m_s    m/s     speed limit (full speed)
    max_accel_m_s2   m/s²    acceleration and braking limit
    lag_s            s       time constant of the speed loop's first-order lag (≥ 0)
    ===============  ======  ==============================================================
    """

    max_speed_m_s: float = field(default=1.0, metadata={"unit": "m/s", "gt": 0.0})
    max_accel_m_s2: float = field(default=0.5, metadata={"unit": "m/s^2", "gt": 0.0})
    lag_s: float = field(default=0.1, metadata={"unit": "s", "range": (0.0, 10.0)})

    def __post_init__(self) -> None:
        for name in ("max_speed_m_s", "max_accel_m_s2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"DriveSpec.{name} = {value!r}; expected a finite value > 0")
        if not (math.isfinite(self.lag_s) and self.lag_s >= 0.0):
            raise ValueError(f"DriveSpec.lag_s = {self.lag_s!r}; expected a finite value >= 0")


@dataclass(frozen=True)
class CraneDynamicsSpec:
    """The crane as a plant: three drives, the rope and the simulator step.

    ======================  =======  ========================================================
    field                   unit     meaning
    ======================  =======  ========================================================
    trolley, bridge, hoist  -        :class:`DriveSpec` of each axis (hoist: rope length)
    rope_length_m           m        rope length at the start (the hoist moves it)
    damping_ratio           1        sway damping ζ at ``rope_length_m`` (torque damper)
    gravity_m_s2            m/s²     gravitational acceleration
    hook_yaw_period_s       s        period of the hook's rotation about the rope
    hook_yaw_damping_ratio  1        its damping ratio
    step_s                  s        fixed simulator step (≤ every drive's lag, or lag 0)
    ======================  =======  ========================================================

    Defaults: an industrial overhead crane at 10 m of rope (full speed 2 m/s, 0.5 m/s², lag 0.2 s;
    assumed typical values, not a vendor's). :meth:`froude_scaled` gives a geometrically similar
    crane (e.g. the lab crane) with the same dynamics in scaled time.
    """

    trolley: DriveSpec = DriveSpec(2.0, 0.5, 0.2)
    bridge: DriveSpec = DriveSpec(1.5, 0.4, 0.2)
    hoist: DriveSpec = DriveSpec(1.0, 0.5, 0.2)
    rope_length_m: float = field(default=10.0, metadata={"unit": "m", "range": (MIN_LENGTH_M, 100.0)})
    damping_ratio: float = field(default=0.002, metadata={"range": (0.0, 1.0)})
    gravity_m_s2: float = field(default=STANDARD_GRAVITY_M_S2, metadata={"unit": "m/s^2"})
    hook_yaw_period_s: float = field(default=8.0, metadata={"unit": "s", "gt": 0.0})
    hook_yaw_damping_ratio: float = field(default=0.05, metadata={"range": (0.0, 1.0)})
    step_s: float = field(default=2e-3, metadata={"unit": "s", "gt": 0.0, "range": (None, 0.02)})

    def __post_init__(self) -> None:
        if not (MIN_LENGTH_M <= self.rope_length_m <= 100.0):
            raise ValueError(f"rope_length_m = {self.rope_length_m!r}; expected {MIN_LENGTH_M} ... 100 m")
        if not (0.0 < self.step_s <= 0.02):
            raise ValueError(f"step_s = {self.step_s!r}; expected 0 < step_s <= 0.02 s")
        for axis in ("trolley", "bridge", "hoist"):
            lag = getattr(self, axis).lag_s
            if 0.0 < lag < self.step_s:
                raise ValueError(f"{axis}.lag_s = {lag!r} s is shorter than step_s = {self.step_s!r} s; "
                                 "the sampled lag would overshoot: use lag_s = 0 or >= step_s")
        if not (0.0 <= self.damping_ratio < 1.0 and 0.0 <= self.hook_yaw_damping_ratio < 1.0):
            raise ValueError(f"damping_ratio = {self.damping_ratio!r}, hook_yaw_damping_ratio = "
                             f"{self.hook_yaw_damping_ratio!r}; expected values in [0, 1)")
        if not self.hook_yaw_period_s > 0.0:
            raise ValueError(f"hook_yaw_period_s = {self.hook_yaw_period_s!r}; expected > 0 s")

    def froude_scaled(self, rope_length_m: float, *, step_s: float | None = None) -> CraneDynamicsSpec:
        """The similar crane at ``rope_length_m``: lengths × k, times and speeds × sqrt(k), accelerations kept.

        k = rope_length_m / self.rope_length_m. The simulator step is scaled too (so that steps
        correspond one to one) unless ``step_s`` is given. Equal Froude number v²/(g l) keeps the pendulum's
        response in units of its own period the same (the sway angle history maps 1:1, hook
        excursions scale by k), so specifications scale the same way (:mod:`harness.loop.scores`).
        """
        k = rope_length_m / self.rope_length_m
        s = math.sqrt(k)

        def drive(d: DriveSpec) -> DriveSpec:
            return DriveSpec(d.max_speed_m_s * s, d.max_accel_m_s2, d.lag_s * s)

        return replace(self, trolley=drive(self.trolley), bridge=drive(self.bridge), hoist=drive(self.hoist),
                       rope_length_m=rope_length_m, hook_yaw_period_s=self.hook_yaw_period_s * s,
                       step_s=self.step_s * s if step_s is None else step_s)


@dataclass(frozen=True)
class CraneState:
    """The crane at one instant (SI units; ``rope`` = (rx, ry, rz, vx, vy, vz) relative to the trolley).

    The ``*_accel_m_s2`` fields are the drives' accelerations over the step that led here.
    """

    time_s: float
    trolley_x_m: float
    trolley_velocity_m_s: float
    bridge_y_m: float
    bridge_velocity_m_s: float
    rope_length_m: float
    rope_length_rate_m_s: float
    rope: tuple
    hook_yaw_rad: float = 0.0
    hook_yaw_rate_rad_s: float = 0.0
    trolley_accel_m_s2: float = 0.0
    bridge_accel_m_s2: float = 0.0
    hoist_accel_m_s2: float = 0.0

    @property
    def sway_x_deg(self) -> float:
        return sway_angles_deg(*self.rope[:3])[0]

    @property
    def sway_y_deg(self) -> float:
        return sway_angles_deg(*self.rope[:3])[1]

    @property
    def sway_x_rate_deg_s(self) -> float:
        return sway_rates_deg_s(*self.rope)[0]

    @property
    def sway_y_rate_deg_s(self) -> float:
        return sway_rates_deg_s(*self.rope)[1]

    @property
    def hook_position_m(self) -> tuple[float, float, float]:
        """Hook (payload) position in the world: suspension point (x, y, 0) + rope vector."""
        rx, ry, rz = self.rope[:3]
        return self.trolley_x_m + rx, self.bridge_y_m + ry, rz

    @property
    def sway_m(self) -> float:
        """Horizontal distance of the hook from below the suspension point [m]."""
        return math.hypot(self.rope[0], self.rope[1])


def initial_crane_state(spec: CraneDynamicsSpec, *, trolley_x_m: float = 0.0, bridge_y_m: float = 0.0,
                        sway_x_deg: float = 0.0, sway_y_deg: float = 0.0, sway_x_rate_deg_s: float = 0.0,
                        sway_y_rate_deg_s: float = 0.0, hook_yaw_rad: float = 0.0) -> CraneState:
    """The crane at rest at t = 0 (drives stopped), the rope at ``spec.rope_length_m`` and the given sway."""
    rope = rope_state_from_angles(spec.rope_length_m, sway_x_deg, sway_y_deg, sway_x_rate_deg_s, sway_y_rate_deg_s)
    return CraneState(0.0, trolley_x_m, 0.0, bridge_y_m, 0.0, spec.rope_length_m, 0.0, rope, hook_yaw_rad)


def drive_accel(drive: DriveSpec, velocity_m_s: float, command_m_s: float, step_s: float) -> float:
    """The drive's acceleration [m/s²] over the next step (module docstring's drive model)."""
    if not math.isfinite(command_m_s):
        raise ValueError(f"speed command {command_m_s!r} m/s is not finite")
    u = min(max(command_m_s, -drive.max_speed_m_s), drive.max_speed_m_s)
    a = (u - velocity_m_s) / max(drive.lag_s, step_s)
    return min(max(a, -drive.max_accel_m_s2), drive.max_accel_m_s2)


def step_crane(spec: CraneDynamicsSpec, state: CraneState, trolley_cmd_m_s: float, bridge_cmd_m_s: float = 0.0,
               hoist_cmd_m_s: float = 0.0) -> CraneState:
    """Advance ``state`` by ``spec.step_s`` under the three speed commands [m/s] (hoist: + lowers)."""
    h = spec.step_s
    ax = drive_accel(spec.trolley, state.trolley_velocity_m_s, trolley_cmd_m_s, h)
    ay = drive_accel(spec.bridge, state.bridge_velocity_m_s, bridge_cmd_m_s, h)
    al = drive_accel(spec.hoist, state.rope_length_rate_m_s, hoist_cmd_m_s, h)
    l0, ld0 = state.rope_length_m, state.rope_length_rate_m_s
    length = l0 + ld0 * h + 0.5 * al * h * h
    if length < MIN_LENGTH_M:
        raise ValueError(f"the hoist command {hoist_cmd_m_s!r} m/s takes the rope to {length:.4g} m at "
                         f"t = {state.time_s + h:.4g} s, shorter than {MIN_LENGTH_M} m")
    c_per_m = damping_per_mass(spec.damping_ratio, spec.rope_length_m, spec.gravity_m_s2)
    rope = rope_rk4_step(state.rope, h, ax, ay, l0, ld0, al, 0.0, c_per_m, spec.gravity_m_s2)
    yaw, yaw_rate = hook_yaw_rk4_step(state.hook_yaw_rad, state.hook_yaw_rate_rad_s, h,
                                      2.0 * math.pi / spec.hook_yaw_period_s, spec.hook_yaw_damping_ratio)
    vx, vy = state.trolley_velocity_m_s, state.bridge_velocity_m_s
    return CraneState(
        time_s=state.time_s + h,
        trolley_x_m=state.trolley_x_m + vx * h + 0.5 * ax * h * h, trolley_velocity_m_s=vx + ax * h,
        bridge_y_m=state.bridge_y_m + vy * h + 0.5 * ay * h * h, bridge_velocity_m_s=vy + ay * h,
        rope_length_m=length, rope_length_rate_m_s=ld0 + al * h, rope=rope,
        hook_yaw_rad=yaw, hook_yaw_rate_rad_s=yaw_rate,
        trolley_accel_m_s2=ax, bridge_accel_m_s2=ay, hoist_accel_m_s2=al)


@dataclass(frozen=True, eq=False)
class CraneTrajectory:
    """States at successive steps as arrays (N,): the fields of :class:`CraneState`, ``rope`` (N, 6),
    ``hook_position_m`` (N, 3) in the world (suspension point at height 0)."""

    time_s: np.ndarray
    trolley_x_m: np.ndarray
    trolley_velocity_m_s: np.ndarray
    bridge_y_m: np.ndarray
    bridge_velocity_m_s: np.ndarray
    rope_length_m: np.ndarray
    rope: np.ndarray
    hook_yaw_rad: np.ndarray
    sway_x_deg: np.ndarray
    sway_y_deg: np.ndarray
    sway_m: np.ndarray
    hook_position_m: np.ndarray

    @classmethod
    def from_states(cls, states) -> CraneTrajectory:
        rope = np.array([s.rope for s in states])
        rx, ry, rz = rope[:, 0], rope[:, 1], rope[:, 2]

        def col(name):
            return np.array([getattr(s, name) for s in states])

        x, y = col("trolley_x_m"), col("bridge_y_m")
        return cls(time_s=col("time_s"), trolley_x_m=x,
                   trolley_velocity_m_s=col("trolley_velocity_m_s"), bridge_y_m=y,
                   bridge_velocity_m_s=col("bridge_velocity_m_s"), rope_length_m=col("rope_length_m"),
                   rope=rope, hook_yaw_rad=col("hook_yaw_rad"),
                   sway_x_deg=np.degrees(np.arctan2(rx, -rz)), sway_y_deg=np.degrees(np.arctan2(ry, -rz)),
                   sway_m=np.hypot(rx, ry), hook_position_m=np.stack([x + rx, y + ry, rz], axis=-1))


def simulate_commands(spec: CraneDynamicsSpec, state: CraneState, commands_m_s) -> CraneTrajectory:
    """Open loop: apply each row (trolley, bridge, hoist) [m/s] of ``commands_m_s`` (N, 3) for one step.

    Returns N + 1 states, the given one first.
    """
    cmd = np.asarray(commands_m_s, dtype=float)
    if cmd.ndim != 2 or cmd.shape[1] != 3:
        raise ValueError(f"commands_m_s has shape {cmd.shape}; expected (N, 3): trolley, bridge, hoist [m/s]")
    states = [state]
    for ux, uy, uh in cmd.tolist():
        states.append(step_crane(spec, states[-1], ux, uy, uh))
    return CraneTrajectory.from_states(states)
