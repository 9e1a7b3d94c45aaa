"""Reference anti-sway controllers for the closed loop: input shapers and LQR state feedback.

These are the yardsticks a sway sensor is scored against, not production code; they see what a
crane's PLC sees: its own commands, the drive encoders (position, speed) and the sway sensor's
timestamped readings, never the truth.

Conventions: one axis (the trolley, x); sway θ in the dataset's sense (rope projected on the x-z
plane from the downward vertical, + toward +x), so accelerating toward +x swings the payload to
θ < 0. Linearised plant (rigid rope of length l, ω² = g/l, damping ζ, the drive's speed loop a
first-order lag τ from command u to speed v)::

    x' = v,   v' = (u - v)/τ,   θ'' = -ω² θ - 2ζω θ' - v'/l

* Input shapers (:func:`zv_shaper`, :func:`zvd_shaper`; Singer & Seering 1990): the operator's
  speed command convolved with impulses that cancel the residual vibration at ω (ZV: two
  impulses half a damped period apart; ZVD: three, also zero derivative in ω, so robust to ±10 %
  frequency error). :class:`ShapedCommand` applies one to a command as it streams.
* :class:`LqrAntiSway`: discrete LQR (ZOH at the control period) on (x - target, v, θ, θ'),
  designed by :func:`lqr_gains` from dimensionless weights (lengths in l, times in 1/ω), so the
  same weights serve every crane size (Froude similarity). Far from the target the command
  saturates at full speed; near it the regulator brakes and damps the sway together.
* :class:`SwayEstimator`: a Kalman filter for (θ, θ') driven by the trolley's measured
  acceleration (encoder speed differences). A reading stamped at t_m that arrives later is applied
  at t_m (the filter rolls back to its stored estimate there) and the estimate is propagated
  forward to now with the recorded accelerations: latency is compensated by prediction. Between
  readings, or when a reading is missing, the model predicts ("no measurement" holds no stale value).
"""
from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from scenes.crane_dynamics import DriveSpec
from scenes.pendulum import STANDARD_GRAVITY_M_S2

__all__ = ["InputShaper", "zv_shaper", "zvd_shaper", "ShapedCommand", "LqrWeights", "lqr_gains",
           "sway_model", "SwayEstimator", "HoldLastReading", "LqrAntiSway", "BETWEEN_READINGS"]


@dataclass(frozen=True)
class InputShaper:
    """Impulses ``amplitudes`` (sum 1) at ``delays_s`` [s] (first 0) to convolve a command with."""

    amplitudes: tuple[float, ...]
    delays_s: tuple[float, ...]

    def __post_init__(self) -> None:
        d = self.delays_s
        if (len(self.amplitudes) != len(d) or not d or d[0] != 0.0
                or any(b < a for a, b in itertools.pairwise(d)) or abs(sum(self.amplitudes) - 1.0) > 1e-12):
            raise ValueError(f"InputShaper(amplitudes={self.amplitudes!r}, delays_s={d!r}): expected as many "
                             "amplitudes as delays, amplitudes summing to 1, delays rising from 0")

    @property
    def duration_s(self) -> float:
        """How much the shaper lengthens a move [s]."""
        return self.delays_s[-1]


def _k_and_half_period(natural_frequency_rad_s: float, damping_ratio: float) -> tuple[float, float]:
    if not (natural_frequency_rad_s > 0.0 and math.isfinite(natural_frequency_rad_s)):
        raise ValueError(f"natural_frequency_rad_s = {natural_frequency_rad_s!r}; expected a finite value > 0")
    if not 0.0 <= damping_ratio < 1.0:
        raise ValueError(f"damping_ratio = {damping_ratio!r}; expected 0 <= ζ < 1")
    root = math.sqrt(1.0 - damping_ratio * damping_ratio)
    return math.exp(-damping_ratio * math.pi / root), math.pi / (natural_frequency_rad_s * root)


def zv_shaper(natural_frequency_rad_s: float, damping_ratio: float = 0.0) -> InputShaper:
    """Zero-vibration shaper: [1, K]/(1+K) at [0, T_d/2], K = exp(-ζπ/sqrt(1-ζ²)), T_d the damped period."""
    k, half = _k_and_half_period(natural_frequency_rad_s, damping_ratio)
    return InputShaper((1.0 / (1.0 + k), k / (1.0 + k)), (0.0, half))


def zvd_shaper(natural_frequency_rad_s: float, damping_ratio: float = 0.0) -> InputShaper:
    """Zero-vibration-and-derivative shaper: [1, 2K, K²]/(1+K)² at [0, T_d/2, T_d]."""
    k, half = _k_and_half_period(natural_frequency_rad_s, damping_ratio)
    n = (1.0 + k) ** 2
    return InputShaper((1.0 / n, 2.0 * k / n, k * k / n), (0.0, half, 2.0 * half))


class ShapedCommand:
    """Streams a command through an :class:`InputShaper`: ``u_s(t) = Σ A_i u(t - τ_i)``.

    Call once per control tick with the command then; ``u`` between two calls is the straight
    line between their samples (zero before the first call), so a delay that is not a whole number
    of ticks is honoured exactly for a ramp (e.g. the rate-limited reference of a drive) instead of
    being rounded to a tick. Times must increase.
    """

    def __init__(self, shaper: InputShaper):
        self._shaper = shaper
        self._times: list[float] = []
        self._values: list[float] = []

    def _at(self, t_s: float) -> float:
        i = bisect.bisect_right(self._times, t_s + 1e-12) - 1
        if i < 0:
            return 0.0
        if i == len(self._times) - 1:
            return self._values[i]
        t0, t1 = self._times[i], self._times[i + 1]
        w = (t_s - t0) / (t1 - t0)
        return self._values[i] + w * (self._values[i + 1] - self._values[i])

    def __call__(self, t_s: float, command: float) -> float:
        if self._times and t_s <= self._times[-1]:
            raise ValueError(f"t_s = {t_s!r} s is not later than the last call ({self._times[-1]!r} s)")
        self._times.append(t_s)
        self._values.append(command)
        return sum(a * self._at(t_s - d) for a, d in zip(self._shaper.amplitudes, self._shaper.delays_s, strict=True))


def sway_model(rope_length_m: float, drive: DriveSpec, *, damping_ratio: float = 0.0,
               gravity_m_s2: float = STANDARD_GRAVITY_M_S2, min_lag_s: float = 1e-3):
    """(A, B) of the linear plant on (x, v, θ, θ') [m, m/s, rad, rad/s] with input u [m/s] (module docstring).

    A lag below ``min_lag_s`` is modelled as ``min_lag_s`` (a lag-free drive is the limit τ → 0).
    """
    w2 = gravity_m_s2 / rope_length_m
    tau = max(drive.lag_s, min_lag_s)
    a = np.array([[0.0, 1.0, 0.0, 0.0],
                  [0.0, -1.0 / tau, 0.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0],
                  [0.0, 1.0 / (tau * rope_length_m), -w2, -2.0 * damping_ratio * math.sqrt(w2)]])
    b = np.array([0.0, 1.0 / tau, 0.0, -1.0 / (tau * rope_length_m)])
    return a, b


def _zoh(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of x' = A x + B u with u held over dt_s."""
    n = a.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n], m[:n, n] = a * dt_s, b * dt_s
    e = expm(m)
    return e[:n, :n], e[:n, n]


@dataclass(frozen=True)
class LqrWeights:
    """Dimensionless LQR weights: on x/l, v/(lω), θ [rad], θ'/ω and the command u/(lω).

    One set for every crane: in these units similar cranes are the same problem. The defaults
    were chosen once, on a 16-point grid (position 1/10, sway 20/200, sway_rate 0/20, command
    1/10) scored on the 10 m industrial crane and its Froude-scaled 1 m lab twin together (the two
    score alike): the least settling time with the smallest sway weight, no overshoot of the
    band; heavier position or lighter command weights drive the saturated loop into a limit cycle.
    """

    position: float = 1.0
    speed: float = 0.0
    sway: float = 20.0
    sway_rate: float = 0.0
    command: float = 10.0


def lqr_gains(rope_length_m: float, drive: DriveSpec, control_period_s: float, *,
              weights: LqrWeights = LqrWeights(), damping_ratio: float = 0.0,
              gravity_m_s2: float = STANDARD_GRAVITY_M_S2) -> np.ndarray:
    """Discrete LQR gains K (4,) so that u = -K (x - target, v, θ, θ') [SI units, rad]."""
    w = math.sqrt(gravity_m_s2 / rope_length_m)
    a, b = sway_model(rope_length_m, drive, damping_ratio=damping_ratio, gravity_m_s2=gravity_m_s2)
    ad, bd = _zoh(a, b, control_period_s)
    scale = np.array([1.0 / rope_length_m, 1.0 / (rope_length_m * w), 1.0, 1.0 / w])
    q = np.diag([weights.position, weights.speed, weights.sway, weights.sway_rate]) * np.outer(scale, scale)
    r = np.array([[weights.command / (rope_length_m * w) ** 2]])
    bd2 = bd.reshape(-1, 1)
    p = solve_discrete_are(ad, bd2, q, r)
    return np.linalg.solve(r + bd2.T @ p @ bd2, bd2.T @ p @ ad).ravel()


class SwayEstimator:
    """Kalman filter for the sway (θ, θ') [rad, rad/s] on the control ticks, with delayed readings.

    Call :meth:`advance` once per control tick with the trolley's mean acceleration over the tick
    just ended (encoder speed difference / period), then :meth:`correct` with each reading that
    arrived, stamped with its exposure time. A reading stamped between two past ticks is applied
    there and the estimate re-propagated to the present with the stored accelerations. The gain is
    the steady-state one for readings every ``sensor_period_s``; ``measurement_sigma_deg`` and
    ``disturbance_accel_m_s2`` (an unmeasured acceleration of the suspension, white over a sensor
    period) set it. Readings older than ``history_s`` are refused (:meth:`correct` returns False).
    """

    def __init__(self, rope_length_m: float, control_period_s: float, sensor_period_s: float, *,
                 t0_s: float = 0.0, damping_ratio: float = 0.0, gravity_m_s2: float = STANDARD_GRAVITY_M_S2,
                 measurement_sigma_deg: float = 0.02, disturbance_accel_m_s2: float = 0.05,
                 history_s: float = 2.0):
        if not (control_period_s > 0.0 and sensor_period_s > 0.0):
            raise ValueError(f"control_period_s = {control_period_s!r}, sensor_period_s = {sensor_period_s!r}; "
                             "expected both > 0 s")
        w2 = gravity_m_s2 / rope_length_m
        self._a = np.array([[0.0, 1.0], [-w2, -2.0 * damping_ratio * math.sqrt(w2)]])
        self._b = np.array([0.0, -1.0 / rope_length_m])
        self._period_s = control_period_s
        self._step = self._transition(control_period_s)
        phi_s, gam_s = _zoh(self._a, self._b, sensor_period_s)
        qn = np.outer(gam_s, gam_s) * disturbance_accel_m_s2 ** 2
        rn = np.array([[math.radians(measurement_sigma_deg) ** 2]])
        h = np.array([[1.0, 0.0]])
        p = solve_discrete_are(phi_s.T, h.T, qn, rn)
        self.gain = tuple((p @ h.T / (h @ p @ h.T + rn)).ravel().tolist())
        self._keep = max(2, math.ceil(history_s / control_period_s) + 1)
        self._t = [t0_s]
        self._z = [(0.0, 0.0)]
        self._acc: list[float] = []
        self._cache: dict[float, tuple] = {}

    def _transition(self, dt_s: float) -> tuple:
        """(φ00, φ01, φ10, φ11, γ0, γ1) of the ZOH step over dt_s, as floats."""
        phi, gam = _zoh(self._a, self._b, dt_s)
        return (*phi.ravel().tolist(), *gam.tolist())

    @staticmethod
    def _apply(m: tuple, z: tuple, a: float) -> tuple:
        return (m[0] * z[0] + m[1] * z[1] + m[4] * a, m[2] * z[0] + m[3] * z[1] + m[5] * a)

    @property
    def estimate(self) -> tuple[float, float]:
        """(θ [rad], θ' [rad/s]) at the latest tick."""
        return self._z[-1]

    def advance(self, t_s: float, accel_m_s2: float) -> None:
        """Predict to the next tick ``t_s`` with the mean trolley acceleration over the tick [m/s²]."""
        if abs(t_s - self._t[-1] - self._period_s) > 1e-9 * max(1.0, t_s):
            raise ValueError(f"advance to t_s = {t_s!r} s: expected one control period "
                             f"({self._period_s!r} s) after {self._t[-1]!r} s")
        self._acc.append(accel_m_s2)
        self._z.append(self._apply(self._step, self._z[-1], accel_m_s2))
        self._t.append(t_s)
        if len(self._t) > 2 * self._keep:
            del self._t[:-self._keep], self._z[:-self._keep], self._acc[:-(self._keep - 1)]

    def correct(self, timestamp_s: float, sway_deg: float) -> bool:
        """Apply a reading of θ [deg] exposed at ``timestamp_s``; False when outside the stored history."""
        if not (self._t[0] <= timestamp_s <= self._t[-1] + 1e-9) or not math.isfinite(sway_deg):
            return False
        j = min(bisect.bisect_right(self._t, timestamp_s + 1e-9) - 1, len(self._t) - 1)
        dt = timestamp_s - self._t[j]
        z = self._z[j]
        if dt > 1e-9:
            z = self._apply(self._partial(dt), z, self._acc[j])
        innov = math.radians(sway_deg) - z[0]
        z = (z[0] + self.gain[0] * innov, z[1] + self.gain[1] * innov)
        if dt > 1e-9:
            z = self._apply(self._partial(self._period_s - dt), z, self._acc[j])
            j += 1
        self._z[j] = z
        for i in range(j, len(self._t) - 1):
            self._z[i + 1] = self._apply(self._step, self._z[i], self._acc[i])
        return True

    def _partial(self, dt_s: float) -> tuple:
        key = round(dt_s, 9)
        if key not in self._cache:
            self._cache[key] = self._transition(key)
        return self._cache[key]


class HoldLastReading:
    """The naive alternative to :class:`SwayEstimator`: the last reading held as it is until the next.

    θ is the latest reading (by stamp), θ' the difference of the last two over their stamps; no
    model, so a missing reading leaves an ever older value in force and latency is not predicted
    away. Same interface as :class:`SwayEstimator` (``advance`` records nothing it needs).
    """

    def __init__(self, *args, t0_s: float = 0.0, **kwargs):
        self._last: tuple[float, float] | None = None
        self._rate = 0.0

    @property
    def estimate(self) -> tuple[float, float]:
        return (0.0, 0.0) if self._last is None else (self._last[1], self._rate)

    def advance(self, t_s: float, accel_m_s2: float) -> None:
        pass

    def correct(self, timestamp_s: float, sway_deg: float) -> bool:
        if not math.isfinite(sway_deg) or (self._last is not None and timestamp_s <= self._last[0]):
            return False
        theta = math.radians(sway_deg)
        if self._last is not None:
            self._rate = (theta - self._last[1]) / (timestamp_s - self._last[0])
        self._last = (timestamp_s, theta)
        return True


class LqrAntiSway:
    """Positioning and anti-sway by LQR state feedback on (x - target, v, θ̂, θ̂').

    Each control tick: :meth:`command_m_s` with the encoder position and speed and the readings
    that arrived since the last tick (objects with ``timestamp_s`` [s] and ``sway_x_deg``);
    returns the trolley speed command [m/s], clipped to the drive's full speed. The sway state
    comes from a :class:`SwayEstimator` (``between_readings="predict"``) or, for comparison, from
    :class:`HoldLastReading` (``"hold"``). ``compensate_latency=False`` applies each reading as if
    exposed when it arrived (the behaviour of a controller that ignores the sensor's latency).
    Designed for the rope length it is built with (no gain scheduling while hoisting).
    """

    def __init__(self, target_m: float, rope_length_m: float, drive: DriveSpec, control_period_s: float,
                 sensor_period_s: float, *, weights: LqrWeights = LqrWeights(), damping_ratio: float = 0.0,
                 gravity_m_s2: float = STANDARD_GRAVITY_M_S2, compensate_latency: bool = True,
                 between_readings: str = "predict", **estimator):
        if between_readings not in BETWEEN_READINGS:
            raise ValueError(f"between_readings = {between_readings!r}; expected one of {', '.join(BETWEEN_READINGS)}")
        self._estimator_class = BETWEEN_READINGS[between_readings]
        self.target_m = target_m
        self.gains = tuple(lqr_gains(rope_length_m, drive, control_period_s, weights=weights,
                                     damping_ratio=damping_ratio, gravity_m_s2=gravity_m_s2).tolist())
        self._max_speed = drive.max_speed_m_s
        self._args = (rope_length_m, control_period_s, sensor_period_s)
        self._kw = dict(damping_ratio=damping_ratio, gravity_m_s2=gravity_m_s2, **estimator)
        self._compensate = compensate_latency
        self.estimator: SwayEstimator | HoldLastReading | None = None
        self._last: tuple[float, float] | None = None
        self.refused_readings = 0

    def command_m_s(self, t_s: float, position_m: float, velocity_m_s: float, readings=()) -> float:
        if self.estimator is None:
            # The crane starts at rest with the payload hanging still.
            self.estimator = self._estimator_class(*self._args, t0_s=t_s, **self._kw)
        else:
            t_prev, v_prev = self._last
            self.estimator.advance(t_s, (velocity_m_s - v_prev) / (t_s - t_prev))
        self._last = (t_s, velocity_m_s)
        for r in readings:
            stamp = r.timestamp_s if self._compensate else t_s
            if not self.estimator.correct(stamp, r.sway_x_deg):
                self.refused_readings += 1
        th, om = self.estimator.estimate
        k = self.gains
        u = -(k[0] * (position_m - self.target_m) + k[1] * velocity_m_s + k[2] * th + k[3] * om)
        return min(max(u, -self._max_speed), self._max_speed)


#: How :class:`LqrAntiSway` fills the time between (or instead of) readings.
BETWEEN_READINGS = {"predict": SwayEstimator, "hold": HoldLastReading}
