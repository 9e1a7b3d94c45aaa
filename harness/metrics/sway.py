"""Sway-angle time-series scores: error statistics, dropouts, latency, lag and the phase it costs.

Definitions (``shared/notes/metrics.md``, the paper's section on loop speed):

* over frames with a measurement: RMSE, mean (bias), max ``|err|`` and the 95th percentile of
  ``|err|`` (numpy's linear percentile), ``err = measured - true`` [deg];
* dropout rate: share of frames with no measurement (NaN) [1]; a reading whose ``confidence`` is 0
  (the sensor's own "do not use this") is no measurement either: it counts as a dropout, enters no
  error statistic and no lag, and ``SwayErrors.n_zero_confidence`` says how many there were;
* latency from exposure to output [ms]: median and 99th percentile of the given per-frame
  latencies (NaN = no output for that frame, skipped);
* lag of the measured series behind the truth [ms] by normalised cross-correlation, with
  sub-sample resolution from a parabola through the correlation peak and its two neighbours;
  positive = the measurement lags (``measured(t) ≈ true(t - lag)``);
* phase lag at the pendulum frequency: ``360° · f_n · delay`` (``f_n = sqrt(g / L) / 2π``).

Degenerate input: empty or mismatched arrays and non-finite truth raise
:class:`~harness.metrics._validate.MetricInputError` naming the argument; with no frame measured
the error statistics are NaN ("nothing measured") and the dropout rate is 1. A lag that cannot be
found is a falsy :class:`NoLag` with its reason (in :meth:`SwayScores.as_metrics` it becomes NaN).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.metrics._validate import MetricInputError, float_array, same_shape
from scenes.constants import STANDARD_GRAVITY_M_S2

__all__ = ["DEFAULT_MAX_LAG_S", "UNIFORM_SAMPLING_RTOL", "MIN_OVERLAP_FRAMES", "MIN_PEAK_CORRELATION",
           "STANDARD_GRAVITY_M_S2", "SwayErrors", "LatencyStats", "Lag", "NoLag", "SwayScores",
           "sway_errors", "latency_stats", "lag_by_xcorr", "phase_lag_deg", "pendulum_frequency_hz",
           "score_sway"]

#: Default lag search half-width [s]. It must stay below half the sway period, or the correlation
#: of a periodic sway peaks again one period away (a 0.06 m rope already swings with T ≈ 0.5 s).
DEFAULT_MAX_LAG_S = 0.25
#: Timestamps count as uniform when every step is within this share of the median step.
UNIFORM_SAMPLING_RTOL = 0.01
#: Fewest frame pairs a correlation at one lag may rest on.
MIN_OVERLAP_FRAMES = 8
#: A correlation peak below this is no evidence of a lag (the series do not look alike).
MIN_PEAK_CORRELATION = 0.5
#: g [m/s²] for the pendulum frequency (standard gravity).


@dataclass(frozen=True)
class SwayErrors:
    """Angle error statistics [deg] over measured frames, and the dropout rate [1].

    ``n_zero_confidence`` of the ``n_frames - n_measured`` dropouts were readings with confidence 0.
    """

    rmse_deg: float
    bias_deg: float
    max_abs_deg: float
    p95_abs_deg: float
    dropout_rate: float
    n_frames: int
    n_measured: int
    n_zero_confidence: int = 0


@dataclass(frozen=True)
class LatencyStats:
    """Exposure-to-output latency [ms]: median and 99th percentile over frames with an output."""

    median_ms: float
    p99_ms: float
    n: int


@dataclass(frozen=True)
class Lag:
    """The measured series' delay behind the truth, found by cross-correlation (truthy)."""

    lag_s: float
    lag_samples: float
    peak_correlation: float
    sample_period_s: float

    @property
    def lag_ms(self) -> float:
        return 1e3 * self.lag_s

    def __bool__(self) -> bool:
        return True


@dataclass(frozen=True)
class NoLag:
    """No lag estimate: ``reason`` is a stable code, ``detail`` one sentence with the numbers."""

    reason: str
    detail: str = ""

    def __bool__(self) -> bool:
        return False


@dataclass(frozen=True)
class SwayScores:
    """Everything scored on one sway run; ``latency`` is None when no latencies were given."""

    errors: SwayErrors
    latency: LatencyStats | None
    lag: Lag | NoLag
    phase_lag_deg: float

    def as_metrics(self) -> dict[str, float]:
        nan = float("nan")
        e = self.errors
        return {"sway.rmse_deg": e.rmse_deg, "sway.bias_deg": e.bias_deg, "sway.max_abs_deg": e.max_abs_deg,
                "sway.p95_abs_deg": e.p95_abs_deg, "sway.dropout_rate": e.dropout_rate,
                "sway.latency_median_ms": self.latency.median_ms if self.latency else nan,
                "sway.latency_p99_ms": self.latency.p99_ms if self.latency else nan,
                "sway.lag_ms": self.lag.lag_ms if self.lag else nan,
                "sway.phase_lag_deg": self.phase_lag_deg}


def _series(sway_true_deg, sway_est_deg):
    true = float_array("sway_true_deg", sway_true_deg, ndim=1)
    est = float_array("sway_est_deg", sway_est_deg, ndim=1)
    same_shape("sway_true_deg", true, "sway_est_deg", est)
    if not np.all(np.isfinite(true)):
        raise MetricInputError("sway_true_deg must be finite in every frame (the truth is always known)")
    if np.any(np.isinf(est)):
        raise MetricInputError("sway_est_deg holds an infinite angle; mark a frame without measurement with NaN")
    return true, est


def _without_zero_confidence(est: np.ndarray, confidence) -> tuple[np.ndarray, int]:
    """``est`` with NaN where the reading's confidence is 0, and how many such readings there were.

    ``confidence``: shape (N,) in [0, 1], one per frame, NaN where there is no reading; None = all
    readings count.
    """
    if confidence is None:
        return est, 0
    conf = float_array("confidence", confidence, ndim=1)
    same_shape("sway_est_deg", est, "confidence", conf)
    read = np.isfinite(est)
    if not np.all(np.isfinite(conf[read])):
        raise MetricInputError("confidence is NaN for a frame with a reading; give every reading its confidence")
    if np.any((conf[read] < 0) | (conf[read] > 1)):
        raise MetricInputError(f"confidence must lie in [0, 1], got values from {np.nanmin(conf):g} to {np.nanmax(conf):g}")
    zero = read & (conf == 0)
    return np.where(zero, np.nan, est), int(zero.sum())


def sway_errors(sway_true_deg, sway_est_deg, *, confidence=None) -> SwayErrors:
    """Error statistics of a measured sway series against the truth, frame by frame [deg].

    Both arrays have shape (N,), one value per frame; ``sway_est_deg`` NaN = no measurement;
    ``confidence`` (optional, (N,) in [0, 1], NaN without a reading): confidence 0 = no measurement.
    """
    true, est = _series(sway_true_deg, sway_est_deg)
    est, n_zero = _without_zero_confidence(est, confidence)
    measured = np.isfinite(est)
    n, k = true.size, int(measured.sum())
    if not k:
        nan = float("nan")
        return SwayErrors(nan, nan, nan, nan, 1.0, n, 0, n_zero)
    err = est[measured] - true[measured]
    a = np.abs(err)
    return SwayErrors(rmse_deg=float(np.sqrt(np.mean(err * err))), bias_deg=float(err.mean()),
                      max_abs_deg=float(a.max()), p95_abs_deg=float(np.percentile(a, 95)),
                      dropout_rate=(n - k) / n, n_frames=n, n_measured=k, n_zero_confidence=n_zero)


def latency_stats(latency_ms) -> LatencyStats:
    """Median and 99th percentile of per-frame latencies [ms] from exposure to output (NaN skipped)."""
    lat = float_array("latency_ms", latency_ms, ndim=1)
    if np.any(lat < 0) or np.any(np.isinf(lat)):
        raise MetricInputError("latency_ms must be >= 0 and finite (NaN for a frame without output)")
    ok = lat[np.isfinite(lat)]
    if not ok.size:
        return LatencyStats(float("nan"), float("nan"), 0)
    return LatencyStats(float(np.median(ok)), float(np.percentile(ok, 99)), int(ok.size))


def _uniform_period(time_s: np.ndarray) -> float:
    if time_s.size < 3:
        raise MetricInputError(f"time_s needs at least 3 frames for a lag, got {time_s.size}")
    steps = np.diff(time_s)
    if not np.all(np.isfinite(time_s)) or np.any(steps <= 0):
        raise MetricInputError("time_s must be finite and strictly increasing")
    dt = float(np.median(steps))
    worst = float(np.max(np.abs(steps - dt)))
    if worst > UNIFORM_SAMPLING_RTOL * dt:
        raise MetricInputError(
            f"time_s is not uniformly sampled: a step differs from the median {dt * 1e3:.3f} ms by "
            f"{worst * 1e3:.3f} ms (> {UNIFORM_SAMPLING_RTOL:.0%}); resample the series first")
    return dt


def _correlation_at(x: np.ndarray, y: np.ndarray, k: int) -> tuple[float, int]:
    """Pearson correlation of ``x[i]`` with ``y[i + k]`` over pairs where both are finite."""
    if k >= 0:
        a, b = x[: x.size - k], y[k:]
    else:
        a, b = x[-k:], y[: y.size + k]
    ok = np.isfinite(a) & np.isfinite(b)
    n = int(ok.sum())
    if n < MIN_OVERLAP_FRAMES:
        return float("nan"), n
    a, b = a[ok] - a[ok].mean(), b[ok] - b[ok].mean()
    den = math.sqrt(float(a @ a) * float(b @ b))
    return (float(a @ b) / den if den > 0 else float("nan")), n


def lag_by_xcorr(time_s, sway_true_deg, sway_est_deg, *, max_lag_s: float = DEFAULT_MAX_LAG_S) -> Lag | NoLag:
    """How far the measured sway lags the truth [s], by cross-correlation with a parabolic peak.

    ==============  ====  ===============================================================
    argument        unit  meaning
    ==============  ====  ===============================================================
    time_s          s     frame timestamps, shape (N,), uniformly sampled (1 % tolerance)
    sway_true_deg   deg   the true angle at each timestamp
    sway_est_deg    deg   the measured angle, NaN = no measurement (left out of the sums)
    max_lag_s       s     search lags in ``[-max_lag_s, max_lag_s]``; keep it below half
                          the sway period
    ==============  ====  ===============================================================

    At each whole-frame lag ``k`` the Pearson correlation of ``true[i]`` with ``measured[i + k]``
    is taken over the frames where both exist (so dropouts and the shrinking overlap do not bias
    the peak); the peak and its two neighbours give the sub-frame offset
    ``δ = (r₋ - r₊) / (2 (r₋ - 2 r₀ + r₊))``. Resolution is a small fraction of a frame for a
    smooth sway (a pendulum sampled many times per period).
    """
    t = float_array("time_s", time_s, ndim=1)
    true, est = _series(sway_true_deg, sway_est_deg)
    same_shape("time_s", t, "sway_true_deg", true)
    dt = _uniform_period(t)
    if not (np.isfinite(max_lag_s) and max_lag_s >= 2 * dt):
        raise MetricInputError(f"max_lag_s must be at least two frame periods ({2 * dt:.4g} s), got {max_lag_s!r}")
    kmax = min(int(math.floor(max_lag_s / dt + 1e-9)), true.size - MIN_OVERLAP_FRAMES)
    if kmax < 2:
        return NoLag("too_short", f"{true.size} frames leave no room to search lags of ±2 frames "
                                  f"with {MIN_OVERLAP_FRAMES} frames of overlap")
    lags = np.arange(-kmax, kmax + 1)
    r = np.array([_correlation_at(true, est, int(k))[0] for k in lags])
    if not np.any(np.isfinite(r)):
        return NoLag("no_overlap", "no lag has enough frames measured on both series or any variation")
    i = int(np.nanargmax(r))
    r0 = float(r[i])
    if r0 < MIN_PEAK_CORRELATION:
        return NoLag("weak_correlation", f"peak correlation {r0:.2f} < {MIN_PEAK_CORRELATION}")
    if i == 0 or i == lags.size - 1:
        return NoLag("peak_at_edge", f"the correlation peaks at the search edge ({lags[i] * dt * 1e3:.1f} ms); "
                                     "widen max_lag_s")
    rm, rp = float(r[i - 1]), float(r[i + 1])
    curvature = rm - 2.0 * r0 + rp
    if not (np.isfinite(rm) and np.isfinite(rp) and curvature < 0):
        return NoLag("flat_peak", "the correlation peak has no usable neighbours for the parabola")
    delta = 0.5 * (rm - rp) / curvature
    k = float(lags[i]) + delta
    return Lag(lag_s=k * dt, lag_samples=k, peak_correlation=r0, sample_period_s=dt)


def pendulum_frequency_hz(rope_length_m: float, *, g_m_s2: float = STANDARD_GRAVITY_M_S2) -> float:
    """Small-angle natural frequency ``f_n = sqrt(g / L) / 2π`` [Hz] of a rope of length L [m]."""
    if not (np.isfinite(rope_length_m) and rope_length_m > 0):
        raise MetricInputError(f"rope_length_m must be a positive length in m, got {rope_length_m!r}")
    return math.sqrt(g_m_s2 / rope_length_m) / (2.0 * math.pi)


def phase_lag_deg(delay_s: float, *, frequency_hz: float) -> float:
    """Phase lag [deg] that a pure delay [s] costs at ``frequency_hz``: ``360 · f · delay``."""
    if not (np.isfinite(frequency_hz) and frequency_hz > 0):
        raise MetricInputError(f"frequency_hz must be a positive frequency in Hz, got {frequency_hz!r}")
    return 360.0 * frequency_hz * float(delay_s)


def score_sway(time_s, sway_true_deg, sway_est_deg, *, latency_ms=None, frequency_hz: float | None = None,
               max_lag_s: float = DEFAULT_MAX_LAG_S, confidence=None) -> SwayScores:
    """Every sway figure for one run; the phase lag needs ``frequency_hz`` (else NaN).

    ``latency_ms``: optional per-frame latencies, shape (N,) or any length (one per output).
    The phase lag is that of the cross-correlation lag (the delay the controller sees).
    ``confidence``: optional per-frame reading confidences (:func:`sway_errors`); a reading with
    confidence 0 is a dropout for every figure here, the lag included.
    """
    if frequency_hz is not None and not (np.isfinite(frequency_hz) and frequency_hz > 0):
        raise MetricInputError(f"frequency_hz must be a positive frequency in Hz, got {frequency_hz!r}")
    errors = sway_errors(sway_true_deg, sway_est_deg, confidence=confidence)
    if confidence is not None:
        sway_est_deg = _without_zero_confidence(_series(sway_true_deg, sway_est_deg)[1], confidence)[0]
    n_frames = np.asarray(time_s).size
    if n_frames < 3:
        # A run of one or two frames still has errors and latency; it just has no lag to find.
        lag = NoLag("too_few_frames", f"a lag needs at least 3 frames, the run has {n_frames}")
    else:
        # The lag search needs two frame periods inside its window: a slow camera (say 5 Hz with
        # the default 0.25 s window) gets a wider window rather than an exception.
        period = float(np.median(np.diff(np.sort(np.asarray(time_s, float).ravel()))))
        window = max(max_lag_s, 2.0 * period * 1.001) if np.isfinite(period) and period > 0 else max_lag_s
        lag = lag_by_xcorr(time_s, sway_true_deg, sway_est_deg, max_lag_s=window)
    latency = latency_stats(latency_ms) if latency_ms is not None else None
    phase = phase_lag_deg(lag.lag_s, frequency_hz=frequency_hz) if (lag and frequency_hz is not None) else float("nan")
    return SwayScores(errors=errors, latency=latency, lag=lag, phase_lag_deg=phase)
