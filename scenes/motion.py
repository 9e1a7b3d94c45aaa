"""Crane motion profiles (trapezoidal moves of trolley, bridge and hoist) and camera frame timing.

Two independent pieces that a rope sequence needs:

* :class:`TrapezoidalMoveSpec` and :func:`axis_motion`: the position, velocity and acceleration
  of one crane axis driven by point-to-point moves with bounded speed and acceleration (the
  profile a crane drive's positioning controller produces). Moves on one axis superpose.
* :class:`FrameTimingSpec` and :func:`frame_schedule`: when each camera frame is exposed, its
  timestamp (the middle of the exposure, as :class:`sensors.common.Frame` defines it) and the
  sub-frame times at which a renderer samples the scene to synthesise motion blur (Mitsuba 3.9
  has no animated transforms, so blur is the average of sub-frame renders).

Pure numpy; nothing here imports Mitsuba.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "TrapezoidalMoveSpec", "MoveTimes", "move_times", "move_breakpoints_s", "axis_motion", "AxisMotion",
    "FrameTimingSpec", "FrameTime", "FrameSchedule", "frame_schedule",
]


@dataclass(frozen=True)
class TrapezoidalMoveSpec:
    """One point-to-point move of a crane axis with bounded speed and acceleration.

    The axis accelerates at ``max_accel_m_s2``, cruises at ``max_speed_m_s`` and brakes at
    ``max_accel_m_s2`` (a trapezoidal speed profile). A move too short to reach the top speed
    becomes triangular with peak speed ``sqrt(|distance_m| * max_accel_m_s2)``.

    ==================  ======  ==============================================================
    field               unit    meaning
    ==================  ======  ==============================================================
    distance_m          m       signed travel; for the hoist, positive lengthens the rope
    max_speed_m_s       m/s     cruise speed (> 0)
    max_accel_m_s2      m/s²    acceleration and braking (> 0)
    start_s             s       time the move begins (≥ 0)
    ==================  ======  ==============================================================
    """

    distance_m: float = field(default=0.0, metadata={
        "unit": "m", "range": (-100.0, 100.0), "doc": "signed travel (hoist: + lengthens the rope)"})
    max_speed_m_s: float = field(default=0.5, metadata={
        "unit": "m/s", "gt": 0.0, "range": (None, 10.0), "doc": "cruise speed"})
    max_accel_m_s2: float = field(default=0.5, metadata={
        "unit": "m/s^2", "gt": 0.0, "range": (None, 20.0), "doc": "acceleration and braking"})
    start_s: float = field(default=0.0, metadata={
        "unit": "s", "range": (0.0, None), "doc": "time the move begins"})


@dataclass(frozen=True)
class MoveTimes:
    """Phase durations of one trapezoidal move (all in seconds) and its peak speed [m/s]."""

    accel_s: float
    cruise_s: float
    peak_speed_m_s: float

    @property
    def duration_s(self) -> float:
        return 2.0 * self.accel_s + self.cruise_s


def move_times(move: TrapezoidalMoveSpec) -> MoveTimes:
    """Phase durations of ``move``: trapezoidal when it can reach ``max_speed_m_s``, else triangular."""
    d = abs(move.distance_m)
    v, a = move.max_speed_m_s, move.max_accel_m_s2
    if d == 0.0:
        return MoveTimes(0.0, 0.0, 0.0)
    if d >= v * v / a:
        return MoveTimes(v / a, (d - v * v / a) / v, v)
    accel_s = math.sqrt(d / a)
    return MoveTimes(accel_s, 0.0, a * accel_s)


def move_breakpoints_s(move: TrapezoidalMoveSpec) -> tuple[float, ...]:
    """Times where the move's acceleration jumps; an integrator should not step across them."""
    mt = move_times(move)
    if mt.peak_speed_m_s == 0.0:
        return ()
    t0 = move.start_s
    return (t0, t0 + mt.accel_s, t0 + mt.accel_s + mt.cruise_s, t0 + mt.duration_s)


@dataclass(frozen=True, eq=False)
class AxisMotion:
    """Position [m], velocity [m/s] and acceleration [m/s²] of one axis at the requested times."""

    time_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    accel_m_s2: np.ndarray


def _one_move(move: TrapezoidalMoveSpec, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mt = move_times(move)
    zero = np.zeros_like(t)
    if mt.peak_speed_m_s == 0.0:
        return zero, zero.copy(), zero.copy()
    sign = math.copysign(1.0, move.distance_m)
    a, ta, tc, vp = move.max_accel_m_s2, mt.accel_s, mt.cruise_s, mt.peak_speed_m_s
    d_total = abs(move.distance_m)
    tau = t - move.start_s
    t1, t2, t3 = ta, ta + tc, 2.0 * ta + tc
    x1 = 0.5 * a * ta * ta  # travel at the end of the acceleration phase
    x2 = x1 + vp * tc
    # Each phase in closed form; np.select picks the phase per time sample.
    conds = [tau <= 0.0, tau < t1, tau < t2, tau < t3]
    td = tau - t2
    pos = np.select(conds, [zero, 0.5 * a * tau**2, x1 + vp * (tau - t1), x2 + vp * td - 0.5 * a * td**2],
                    default=d_total)
    vel = np.select(conds, [zero, a * tau, np.full_like(t, vp), vp - a * td], default=0.0)
    acc = np.select(conds, [zero, np.full_like(t, a), zero, np.full_like(t, -a)], default=0.0)
    return sign * pos, sign * vel, sign * acc


def axis_motion(moves: tuple[TrapezoidalMoveSpec, ...], time_s, *, start_m: float = 0.0) -> AxisMotion:
    """Motion of one axis that starts at rest at ``start_m`` [m] and executes ``moves`` (superposed).

    ``time_s`` may be any array of times [s]. At a phase boundary the acceleration takes the value
    of the phase that begins there (position and velocity are continuous).
    """
    t = np.asarray(time_s, dtype=float)
    pos = np.full_like(t, float(start_m))
    vel = np.zeros_like(t)
    acc = np.zeros_like(t)
    for m in moves:
        p, v, a = _one_move(m, t)
        pos += p
        vel += v
        acc += a
    return AxisMotion(t, pos, vel, acc)


@dataclass(frozen=True)
class FrameTimingSpec:
    """When the camera takes its frames: a fixed frame rate, sub-frame samples for motion blur.

    The exposure time is the camera's (:class:`harness.camera.sensor.CameraSensorSpec`
    ``exposure_s``), passed to :func:`frame_schedule`, so that it is stated in one place only.

    ==================  ======  ==============================================================
    field               unit    meaning
    ==================  ======  ==============================================================
    frame_rate_hz       Hz      frames per second (the paper's sway loop runs at about 16 Hz)
    n_frames            1       number of frames
    start_s             s       start of the first exposure on the crane's clock
    blur_samples        1       sub-frame render times per exposure (1 = no motion blur)
    ==================  ======  ==============================================================
    """

    frame_rate_hz: float = field(default=16.0, metadata={
        "unit": "Hz", "gt": 0.0, "range": (None, 1000.0), "doc": "frames per second"})
    n_frames: int = field(default=100, metadata={"range": (1, 100_000), "doc": "number of frames"})
    start_s: float = field(default=0.0, metadata={
        "unit": "s", "range": (0.0, None), "doc": "start of the first exposure"})
    blur_samples: int = field(default=1, metadata={
        "range": (1, 256), "doc": "sub-frame renders averaged per exposure (1 = no motion blur)"})

    @property
    def frame_period_s(self) -> float:
        return 1.0 / self.frame_rate_hz


@dataclass(frozen=True)
class FrameTime:
    """One frame's timing [s]: exposure window, timestamp (its middle) and sub-frame sample times."""

    index: int
    timestamp_s: float
    start_s: float
    end_s: float
    subframe_times_s: tuple[float, ...]

    @property
    def exposure_s(self) -> float:
        return self.end_s - self.start_s


@dataclass(frozen=True, eq=False)
class FrameSchedule:
    """The timing of a whole sequence as arrays (vectorised), indexable frame by frame.

    =================  ===========  ==========================================================
    attribute          shape        meaning
    =================  ===========  ==========================================================
    index              (N,)         frame number 0..N-1
    timestamp_s        (N,)         middle of each exposure [s]
    start_s, end_s     (N,)         exposure window [s]
    subframe_times_s   (N, S)       render times for motion blur, S = blur_samples [s]
    =================  ===========  ==========================================================

    ``schedule[i]`` gives a :class:`FrameTime`; ``subframe_times_s.ravel()`` is what a rope
    simulation needs in one call (reshape its output to (N, S)).
    """

    index: np.ndarray
    timestamp_s: np.ndarray
    start_s: np.ndarray
    end_s: np.ndarray
    subframe_times_s: np.ndarray

    def __len__(self) -> int:
        return int(self.index.size)

    def __getitem__(self, i: int) -> FrameTime:
        return FrameTime(int(self.index[i]), float(self.timestamp_s[i]), float(self.start_s[i]),
                         float(self.end_s[i]), tuple(float(x) for x in self.subframe_times_s[i]))

    def __iter__(self):
        return (self[i] for i in range(len(self)))


def frame_schedule(timing: FrameTimingSpec, *, exposure_s) -> FrameSchedule:
    """Exposure windows, timestamps and sub-frame times for ``timing`` at the camera's exposure.

    ==========  ======  ==================================================================
    argument    unit    meaning
    ==========  ======  ==================================================================
    timing              the frame rate, count, start and blur sampling
    exposure_s  s       exposure time; a scalar, or one per frame (auto-exposure)
    ==========  ======  ==================================================================

    Frame k's exposure starts at ``start_s + k / frame_rate_hz`` (the trigger) and lasts
    ``exposure_s``. Sub-frame times are the midpoints of S equal slices of the window
    (``start + (j + 1/2) / S * exposure``): the midpoint rule, which integrates a linear motion
    exactly and for S = 1 samples the timestamp itself.
    """
    n = timing.n_frames
    exp = np.broadcast_to(np.asarray(exposure_s, dtype=float), (n,)).copy()
    period = timing.frame_period_s
    if np.any(~np.isfinite(exp)) or np.any(exp <= 0.0):
        raise ValueError(f"exposure_s must be positive and finite, got {exposure_s!r}")
    if np.any(exp > period * (1.0 + 1e-12)):
        raise ValueError(
            f"exposure_s ({exp.max():g} s) is longer than the frame period 1/frame_rate_hz "
            f"({period:g} s); lower exposure_s or frame_rate_hz")
    idx = np.arange(n)
    start = timing.start_s + idx * period
    end = start + exp
    frac = (np.arange(timing.blur_samples) + 0.5) / timing.blur_samples
    sub = start[:, None] + frac[None, :] * exp[:, None]
    return FrameSchedule(idx, start + 0.5 * exp, start, end, sub)
