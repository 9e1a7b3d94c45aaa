"""The closed anti-sway loop without rendering: one point-to-point move of the trolley.

``run_loop(spec, sensor)`` moves the crane from its start by ``spec.distance_m`` at full speed
under one of the reference controllers (:data:`CONTROLLERS`) and returns the trajectory. The sway
sensor is a plain callable ``sensor(state, t_s) -> SwayReading | None``, called at every sensor
frame with the true :class:`scenes.crane_dynamics.CraneState`, so a rendered sensor (render the
sway camera's view of ``state``, run the module under test) plugs in where :func:`truth_sensor`
stands now. ``None`` is "no measurement". The sensor wrappers here (:func:`with_noise`, :func:`with_dropouts`)
hold a seeded generator: build a fresh one per run to repeat a run bit for bit.

Timing, per control tick t_k = k · control_period_s (the drives are stepped at
``crane.step_s`` in between, the command held):

1. every ``sensor_period_s`` the sensor sees the state at t_k; its reading, stamped with its
   exposure time, reaches the controller ``latency_s`` later (queued until the first tick at or
   after ``timestamp_s + latency_s``);
2. the controller gets the encoder position and speed at t_k and the readings that have arrived;
3. its speed command drives the trolley until t_(k+1).

Controllers: ``none`` (the operator's command: full speed for distance / full speed, then
zero), ``zv``/``zvd`` (that command through an input shaper designed for the rope's pendulum
frequency; the sensor is not used) and ``lqr`` (:class:`harness.loop.control.LqrAntiSway`
positioning to the target with the sensor's readings).
"""
from __future__ import annotations

import heapq
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from harness.loop.control import LqrAntiSway, LqrWeights, ShapedCommand, zv_shaper, zvd_shaper
from scenes.crane_dynamics import CraneDynamicsSpec, CraneState, initial_crane_state, step_crane

__all__ = ["SwayReading", "Sensor", "truth_sensor", "with_latency", "with_dropouts", "with_noise", "LoopSpec",
           "LoopResult", "run_loop", "CONTROLLERS"]


@dataclass(frozen=True)
class SwayReading:
    """One sway reading: exposed at ``timestamp_s`` [s], reaching the controller ``latency_s`` later."""

    timestamp_s: float
    sway_x_deg: float
    latency_s: float = 0.0


Sensor = Callable[[CraneState, float], SwayReading | None]


def truth_sensor(latency_s: float = 0.0) -> Sensor:
    """The perfect sensor: the true sway_x_deg, stamped at its exposure, ``latency_s`` late."""
    def sense(state: CraneState, t_s: float) -> SwayReading:
        return SwayReading(t_s, state.sway_x_deg, latency_s)
    return sense


def with_latency(sensor: Sensor, added_latency_s: float, *, stamped_at: str = "exposure") -> Sensor:
    """``sensor`` with ``added_latency_s`` more delay; ``stamped_at="arrival"`` also moves the stamp to the
    arrival (the controller then cannot tell the reading is old: unmodelled latency)."""
    if stamped_at not in ("exposure", "arrival"):
        raise ValueError(f"stamped_at = {stamped_at!r}; expected 'exposure' or 'arrival'")
    if not added_latency_s >= 0.0:
        raise ValueError(f"added_latency_s = {added_latency_s!r}; expected >= 0 s")

    def sense(state, t_s):
        r = sensor(state, t_s)
        if r is None:
            return None
        latency = r.latency_s + added_latency_s
        if stamped_at == "arrival":
            return SwayReading(r.timestamp_s + latency, r.sway_x_deg, 0.0)
        return SwayReading(r.timestamp_s, r.sway_x_deg, latency)
    return sense


def with_dropouts(sensor: Sensor, drop_fraction: float, seed: int) -> Sensor:
    """``sensor`` that returns "no measurement" for a random ``drop_fraction`` of frames (seeded)."""
    if not 0.0 <= drop_fraction <= 1.0:
        raise ValueError(f"drop_fraction = {drop_fraction!r}; expected 0 ... 1")
    rng = np.random.default_rng(seed)

    def sense(state, t_s):
        drop = rng.random() < drop_fraction
        r = sensor(state, t_s)
        return None if drop else r
    return sense


def with_noise(sensor: Sensor, sigma_deg: float, seed: int) -> Sensor:
    """``sensor`` with white Gaussian noise of ``sigma_deg`` added to each reading (seeded)."""
    if not sigma_deg >= 0.0:
        raise ValueError(f"sigma_deg = {sigma_deg!r}; expected >= 0")
    rng = np.random.default_rng(seed)

    def sense(state, t_s):
        noise = float(rng.normal(0.0, sigma_deg))
        r = sensor(state, t_s)
        return None if r is None else SwayReading(r.timestamp_s, r.sway_x_deg + noise, r.latency_s)
    return sense


#: The reference controllers run_loop knows.
CONTROLLERS = ("none", "zv", "zvd", "lqr")


@dataclass(frozen=True)
class LoopSpec:
    """One move of the closed loop.

    ==================  ====  ================================================================
    field               unit  meaning
    ==================  ====  ================================================================
    crane               -     the plant (:class:`scenes.crane_dynamics.CraneDynamicsSpec`)
    distance_m          m     trolley travel from A (x = 0) to B (signed)
    controller          -     one of :data:`CONTROLLERS`
    start_s             s     when the move begins
    control_period_s    s     controller tick (a multiple of ``crane.step_s``)
    sensor_period_s     s     sway sensor frame period (a multiple of ``control_period_s``)
    duration_s          s     simulated time; 0 = the nominal move + 6 pendulum periods
    weights             -     LQR weights (``lqr`` only)
    compensate_latency  -     the LQR's estimator applies readings at their stamps
    between_readings    -     the LQR's sway state: "predict" (Kalman) or "hold" (last reading)
    ==================  ====  ================================================================
    """

    crane: CraneDynamicsSpec = CraneDynamicsSpec()
    distance_m: float = 30.0
    controller: str = "lqr"
    start_s: float = 0.5
    control_period_s: float = 0.01
    sensor_period_s: float = 0.05
    duration_s: float = 0.0
    weights: LqrWeights = field(default_factory=LqrWeights)
    compensate_latency: bool = True
    between_readings: str = "predict"

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller = {self.controller!r}; expected one of {', '.join(CONTROLLERS)}")
        for name, period, base in (("control_period_s", self.control_period_s, self.crane.step_s),
                                   ("sensor_period_s", self.sensor_period_s, self.control_period_s)):
            ratio = period / base
            if not (ratio >= 1.0 and abs(ratio - round(ratio)) < 1e-9):
                raise ValueError(f"{name} = {period!r} s; expected a whole multiple of {base!r} s")
        if self.distance_m == 0.0 or not math.isfinite(self.distance_m):
            raise ValueError(f"distance_m = {self.distance_m!r}; expected a finite, non-zero travel")

    @property
    def pendulum_period_s(self) -> float:
        return 2.0 * math.pi * math.sqrt(self.crane.rope_length_m / self.crane.gravity_m_s2)

    @property
    def nominal_duration_s(self) -> float:
        """The simulated time when ``duration_s`` is 0: the full-speed move and 6 pendulum periods."""
        drive = self.crane.trolley
        move = abs(self.distance_m) / drive.max_speed_m_s + drive.max_speed_m_s / drive.max_accel_m_s2
        return self.start_s + move + 6.0 * self.pendulum_period_s


@dataclass(frozen=True, eq=False)
class LoopResult:
    """The trajectory at the control ticks (arrays (N,)) and the readings the controller received.

    ``hook_offset_x_m`` = rope_x (hook relative to the suspension point, + toward +x); ``sway_m``
    its horizontal magnitude; ``estimate_sway_x_deg`` the LQR's estimate (NaN for the others).
    """

    spec: LoopSpec
    time_s: np.ndarray
    trolley_x_m: np.ndarray
    trolley_velocity_m_s: np.ndarray
    command_m_s: np.ndarray
    sway_x_deg: np.ndarray
    hook_offset_x_m: np.ndarray
    sway_m: np.ndarray
    hook_x_m: np.ndarray
    estimate_sway_x_deg: np.ndarray
    reading_timestamp_s: np.ndarray
    reading_arrival_s: np.ndarray
    reading_sway_x_deg: np.ndarray
    frames: int

    @property
    def target_m(self) -> float:
        return self.spec.distance_m


def _open_loop(spec: LoopSpec) -> Callable[[float], float]:
    """The operator's command: full speed toward B for distance / full speed, then zero, through the
    drive's ramp generator (speed reference rate-limited to the drive's acceleration at each tick).

    The ramp keeps a shaped reference within the drive's acceleration limit, so the drive stays
    linear and the shaper's cancellation holds (a shaped step would otherwise saturate the drive
    into ramps of unequal length).
    """
    v = math.copysign(spec.crane.trolley.max_speed_m_s, spec.distance_m)
    end = spec.start_s + abs(spec.distance_m) / abs(v)
    rate = spec.crane.trolley.max_accel_m_s2 * spec.control_period_s
    ref = [0.0]

    def command(t):
        target = v if spec.start_s <= t < end - 1e-9 else 0.0
        ref[0] += min(max(target - ref[0], -rate), rate)
        return ref[0]
    return command


def _controller(spec: LoopSpec):
    """A function (t, x, v, readings) -> speed command for the spec's controller, and the LQR (or None)."""
    crane = spec.crane
    if spec.controller == "lqr":
        lqr = LqrAntiSway(spec.distance_m, crane.rope_length_m, crane.trolley, spec.control_period_s,
                          spec.sensor_period_s, weights=spec.weights, damping_ratio=crane.damping_ratio,
                          gravity_m_s2=crane.gravity_m_s2, compensate_latency=spec.compensate_latency,
                          between_readings=spec.between_readings)
        return lqr.command_m_s, lqr
    operator = _open_loop(spec)
    if spec.controller == "none":
        return (lambda t, x, v, readings: operator(t)), None
    omega = math.sqrt(crane.gravity_m_s2 / crane.rope_length_m)
    design = zv_shaper if spec.controller == "zv" else zvd_shaper
    shaped = ShapedCommand(design(omega, crane.damping_ratio))
    return (lambda t, x, v, readings: shaped(t, operator(t))), None


def run_loop(spec: LoopSpec, sensor: Sensor | None = None) -> LoopResult:
    """Simulate the move (module docstring); ``sensor`` defaults to :func:`truth_sensor` (zero latency)."""
    sensor = truth_sensor() if sensor is None else sensor
    crane = spec.crane
    sub = round(spec.control_period_s / crane.step_s)
    per_frame = round(spec.sensor_period_s / spec.control_period_s)
    n_ticks = math.ceil((spec.duration_s or spec.nominal_duration_s) / spec.control_period_s) + 1
    control, lqr = _controller(spec)
    state = initial_crane_state(crane)
    queue: list = []  # (arrival_s, sequence, reading)
    rows, received = [], []
    for k in range(n_ticks):
        t = k * spec.control_period_s
        if k % per_frame == 0:
            reading = sensor(state, t)
            if reading is not None:
                heapq.heappush(queue, (reading.timestamp_s + reading.latency_s, k, reading))
        arrived = []
        while queue and queue[0][0] <= t + 1e-9:
            arrival, _, reading = heapq.heappop(queue)
            arrived.append(reading)
            received.append((reading.timestamp_s, arrival, reading.sway_x_deg))
        u = control(t, state.trolley_x_m, state.trolley_velocity_m_s, arrived)
        est = math.degrees(lqr.estimator.estimate[0]) if lqr is not None else math.nan
        rows.append((t, state.trolley_x_m, state.trolley_velocity_m_s, u, state.sway_x_deg, state.rope[0],
                     state.sway_m, state.hook_position_m[0], est))
        for _ in range(sub):
            state = step_crane(crane, state, u)
    a = np.array(rows)
    rec = np.array(received).reshape(-1, 3)
    return LoopResult(spec, *a.T, reading_timestamp_s=rec[:, 0], reading_arrival_s=rec[:, 1],
                      reading_sway_x_deg=rec[:, 2], frames=math.ceil(n_ticks / per_frame))
