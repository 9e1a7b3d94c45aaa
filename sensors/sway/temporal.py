"""Angle and angular rate from the frame-by-frame angles: a Kalman filter matched to the pendulum.

Model (shared/notes/paper.md §3, small angles, constant rope length): ``θ'' + 2ζω θ' + ω² θ = w``
with ``ω = sqrt(g / L)``; ``w`` is what the model does not know (trolley acceleration ``-a/L``,
rope elasticity, the second axis) and is treated as white angular acceleration of standard
deviation ``process_accel_deg_s2`` over each frame interval. The state is ``(θ, θ')`` in deg and
deg/s; frames may arrive at any interval (the transition matrix is exact for each ``dt``).

Added delay. Because the free pendulum motion is a solution of the filter's own model, the
steady-state estimate of a free sway has no lag at the pendulum frequency (internal-model
principle). :func:`frequency_response` computes gain and delay at any frequency; at L = 1 m
(f0 = 0.50 Hz), default tuning, 100 Hz frames:

    ==================  ==========  ==========  ==========
    measurement sigma   at f0       at 2 f0     at 5 Hz
    ==================  ==========  ==========  ==========
    0.005 deg           0.00 ms     0.06 ms     1.6 ms
    0.01 deg            0.01 ms     0.18 ms     4.6 ms
    0.05 deg            0.04 ms     2.3 ms      23 ms
    ==================  ==========  ==========  ==========

A 10 % error in the rope length moves the filter off f0 and costs about 0.01 ms there.
tests/sensors/test_sway_temporal.py fits the delay on a simulated noisy free swing (<= 1 ms, in
practice zero within its 0.1 ms grid). Motion the model does not expect (a sudden trolley jerk,
higher rope modes) shows the lag of the right-hand columns; the rate comes with the same, zero,
lag at the pendulum frequency, which a finite difference of two frames cannot offer (half a
frame of lag and the noise of two frames divided by dt).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sensors.common import STANDARD_GRAVITY_M_S2 as G_M_S2


@dataclass(frozen=True)
class TemporalConfig:
    """How the temporal filter is tuned; switch it on by passing one to the sensor.

    ====================  =======  ==============================================================
    field                 unit     meaning
    ====================  =======  ==============================================================
    rope_length_m         m        pendulum length, pivot to the payload's centre of mass
    damping_ratio         -        ζ of the sway (ropes: 1e-4..1e-2)
    process_accel_deg_s2  deg/s²   standard deviation of the unmodelled angular acceleration
    meas_floor_deg        deg      smallest measurement standard error the filter will believe
    reset_after_s         s        a longer gap between measurements restarts the filter
    gate                  -        an innovation beyond this many standard deviations restarts it
    ====================  =======  ==============================================================
    """

    rope_length_m: float
    damping_ratio: float = 0.005
    process_accel_deg_s2: float = 30.0
    meas_floor_deg: float = 0.005
    reset_after_s: float = 0.5
    gate: float = 6.0

    def __post_init__(self) -> None:
        from sensors.common import SensorInputError
        bad = [f"{k}={getattr(self, k)!r}" for k in ("rope_length_m", "process_accel_deg_s2", "meas_floor_deg",
                                                     "reset_after_s", "gate")
               if not (math.isfinite(getattr(self, k)) and getattr(self, k) > 0)]
        if not (0 <= self.damping_ratio < 1):
            bad.append(f"damping_ratio={self.damping_ratio!r} (need 0 <= ζ < 1)")
        if bad:
            raise SensorInputError("TemporalConfig: need positive finite values: " + ", ".join(bad))

    @property
    def omega_rad_s(self) -> float:
        return math.sqrt(G_M_S2 / self.rope_length_m)


def transition(cfg: TemporalConfig, dt_s: float) -> np.ndarray:
    """Exact state transition of the damped oscillator over ``dt_s``."""
    w, z = cfg.omega_rad_s, cfg.damping_ratio
    s = z * w
    wd = w * math.sqrt(1 - z * z)
    e = math.exp(-s * dt_s)
    c, sn = math.cos(wd * dt_s), math.sin(wd * dt_s)
    return e * np.array([[c + s / wd * sn, sn / wd], [-(w * w / wd) * sn, c - s / wd * sn]])


def process_noise(cfg: TemporalConfig, dt_s: float) -> np.ndarray:
    """Discrete white-acceleration process noise over ``dt_s``."""
    q = cfg.process_accel_deg_s2 ** 2
    return q * np.array([[dt_s ** 4 / 4, dt_s ** 3 / 2], [dt_s ** 3 / 2, dt_s ** 2]])


@dataclass
class TemporalEstimate:
    """The filter's state after one measurement: angle [deg], rate [deg/s] and their standard errors."""

    angle_deg: float
    rate_deg_s: float
    sigma_angle_deg: float
    sigma_rate_deg_s: float
    restarted: bool


class PendulumKalman:
    """Kalman filter on the damped pendulum (module docstring); one instance per sensor."""

    def __init__(self, cfg: TemporalConfig) -> None:
        self.cfg = cfg
        self.x: np.ndarray | None = None
        self.P = np.zeros((2, 2))
        self.t_s: float | None = None
        self._cache: tuple[float, np.ndarray, np.ndarray] | None = None

    def _start(self, t_s: float, z: float, r: float) -> TemporalEstimate:
        # the rate is unknown: up to a 15 deg amplitude swing at the pendulum frequency
        s_rate = self.cfg.omega_rad_s * 15.0
        self.x = np.array([z, 0.0])
        self.P = np.diag([r, s_rate * s_rate])
        self.t_s = t_s
        return TemporalEstimate(z, 0.0, math.sqrt(r), s_rate, True)

    def _model(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        key = round(dt, 7)  # frames at a fixed rate reuse one transition
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, transition(self.cfg, dt), process_noise(self.cfg, dt))
        return self._cache[1], self._cache[2]

    def predict(self, t_s: float) -> tuple[float, float] | None:
        """Angle and rate extrapolated to ``t_s`` without a measurement (e.g. to the controller's clock)."""
        if self.x is None or self.t_s is None:
            return None
        f = transition(self.cfg, t_s - self.t_s)
        x = f @ self.x
        return float(x[0]), float(x[1])

    def update(self, t_s: float, z_deg: float, sigma_deg: float, *, accel_m_s2: float | None = None) -> TemporalEstimate:
        """Take the measurement ``z_deg`` (standard error ``sigma_deg``) of the frame at ``t_s``.

        ``accel_m_s2`` is the trolley acceleration when the caller knows it (the drive's setpoint):
        it enters as the known input ``-a/L``.
        """
        r = max(sigma_deg, self.cfg.meas_floor_deg) ** 2
        if self.x is None or self.t_s is None:
            return self._start(t_s, z_deg, r)
        dt = t_s - self.t_s
        if not (0 < dt <= self.cfg.reset_after_s):
            return self._start(t_s, z_deg, r)
        f, q = self._model(dt)
        x = f @ self.x
        if accel_m_s2 is not None:
            u = -math.degrees(accel_m_s2 / self.cfg.rope_length_m)
            x = x + np.array([0.5 * dt * dt, dt]) * u
        p = f @ self.P @ f.T + q
        nu = z_deg - x[0]
        s = p[0, 0] + r
        if nu * nu > self.cfg.gate ** 2 * s:
            return self._start(t_s, z_deg, r)
        k = p[:, 0] / s
        x = x + k * nu
        ikh = np.eye(2) - np.outer(k, [1.0, 0.0])
        p = ikh @ p @ ikh.T + r * np.outer(k, k)   # Joseph form: stays symmetric positive
        self.x, self.P, self.t_s = x, p, t_s
        return TemporalEstimate(float(x[0]), float(x[1]), math.sqrt(p[0, 0]), math.sqrt(p[1, 1]), False)


def steady_state_gain(cfg: TemporalConfig, dt_s: float, sigma_deg: float) -> np.ndarray:
    """The Kalman gain the filter settles to at a fixed frame interval and measurement error."""
    f, q = transition(cfg, dt_s), process_noise(cfg, dt_s)
    r = max(sigma_deg, cfg.meas_floor_deg) ** 2
    p = np.diag([r, (cfg.omega_rad_s * 15.0) ** 2])
    k = np.zeros(2)
    for _ in range(20000):
        pp = f @ p @ f.T + q
        k_new = pp[:, 0] / (pp[0, 0] + r)
        p = (np.eye(2) - np.outer(k_new, [1.0, 0.0])) @ pp
        if np.allclose(k_new, k, rtol=1e-12, atol=1e-15):
            break
        k = k_new
    return k_new


def frequency_response(cfg: TemporalConfig, dt_s: float, sigma_deg: float, freq_hz: float) -> tuple[float, float, float]:
    """Steady-state response of the filtered angle to the measured angle at ``freq_hz``.

    Returns ``(gain, phase_deg, delay_s)``; a negative phase is a lag, ``delay_s = -phase/(360 f)``.
    The filter is ``x+ = (I - K H) F x+_prev + K z``; its transfer function is evaluated on the unit
    circle at ``z = exp(i 2 pi f dt)``.
    """
    f = transition(cfg, dt_s)
    k = steady_state_gain(cfg, dt_s, sigma_deg)
    h = np.array([[1.0, 0.0]])
    a = (np.eye(2) - np.outer(k, [1.0, 0.0])) @ f
    zz = np.exp(2j * math.pi * freq_hz * dt_s)
    tf = (h @ np.linalg.solve(zz * np.eye(2) - a, zz * k))[0]
    phase = math.degrees(math.atan2(tf.imag, tf.real))
    return abs(tf), phase, -phase / (360.0 * freq_hz)
