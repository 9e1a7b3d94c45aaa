"""Two-axis sway scores: the down-looking sensor's θx, θy and rope length against the truth.

Definitions (per axis, the sway family's, :func:`harness.metrics.sway.sway_errors`):

* over frames with a measurement: RMSE, mean (bias) and max ``|err|`` of ``err = measured - true``
  [deg], for θx (rope projected on the x-z plane, + toward +x) and θy (on y-z, + toward +y);
* the radial error ``hypot(err_x, err_y)``: its RMS and max [deg] (how far the measured rope
  direction is off, whatever the axis);
* dropout rate: share of frames with no measurement [1] (NaN in either axis, or confidence 0: a
  2-axis reading is one measurement, both angles or neither);
* rope length (pivot to the target's centre): RMS and mean of ``measured - true`` [m] over
  measured frames;
* latency: median and 99th percentile of the per-frame ``measure`` time [ms]
  (:func:`harness.metrics.sway.latency_stats`).

Degenerate input raises :class:`~harness.metrics._validate.MetricInputError` naming the argument;
with no frame measured the error statistics are NaN and the dropout rate is 1.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.metrics._validate import MetricInputError, float_array, same_shape
from harness.metrics.sway import LatencyStats, SwayErrors, latency_stats, sway_errors

__all__ = ["Sway2dScores", "score_sway2d"]


@dataclass(frozen=True)
class Sway2dScores:
    """Per-axis errors (:class:`SwayErrors`), radial and rope-length errors, latency (None: not given)."""

    x: SwayErrors
    y: SwayErrors
    radial_rmse_deg: float
    radial_max_deg: float
    rope_length_rmse_m: float
    rope_length_bias_m: float
    latency: LatencyStats | None

    def as_metrics(self) -> dict[str, float]:
        nan = float("nan")
        out = {}
        for axis, e in (("x", self.x), ("y", self.y)):
            out.update({f"sway2d.rmse_{axis}_deg": e.rmse_deg, f"sway2d.bias_{axis}_deg": e.bias_deg,
                        f"sway2d.max_abs_{axis}_deg": e.max_abs_deg})
        out.update({"sway2d.radial_rmse_deg": self.radial_rmse_deg, "sway2d.radial_max_deg": self.radial_max_deg,
                    "sway2d.dropout_rate": self.x.dropout_rate,
                    "sway2d.rope_length_rmse_m": self.rope_length_rmse_m,
                    "sway2d.rope_length_bias_m": self.rope_length_bias_m,
                    "sway2d.latency_median_ms": self.latency.median_ms if self.latency else nan,
                    "sway2d.latency_p99_ms": self.latency.p99_ms if self.latency else nan})
        return out


def _one_measurement(est_x: np.ndarray, est_y: np.ndarray, confidence) -> np.ndarray:
    """Frames where the reading counts: both angles finite and (if given) confidence above 0."""
    ok = np.isfinite(est_x) & np.isfinite(est_y)
    if np.any(np.isfinite(est_x) != np.isfinite(est_y)):
        raise MetricInputError("sway_x_est_deg and sway_y_est_deg must be NaN in the same frames "
                               "(a 2-axis reading is one measurement)")
    if confidence is not None:
        conf = float_array("confidence", confidence, ndim=1)
        same_shape("sway_x_est_deg", est_x, "confidence", conf)
        if not np.all(np.isfinite(conf[ok])) or np.any((conf[ok] < 0) | (conf[ok] > 1)):
            raise MetricInputError("confidence must lie in [0, 1] for every frame with a reading")
        ok &= np.nan_to_num(conf, nan=0.0) > 0
    return ok


def score_sway2d(sway_x_true_deg, sway_y_true_deg, sway_x_est_deg, sway_y_est_deg, *, rope_length_true_m,
                 rope_length_est_m, confidence=None, latency_ms=None) -> Sway2dScores:
    """Every 2-axis figure of one run. Each argument has shape (N,), one value per frame; an
    estimate NaN = no measurement; ``confidence`` (optional, [0, 1], NaN without a reading): 0 = no
    measurement; ``latency_ms`` optional per-frame ``measure`` times [ms] (NaN skipped)."""
    tx, ty = (float_array(n, v, ndim=1) for n, v in (("sway_x_true_deg", sway_x_true_deg),
                                                      ("sway_y_true_deg", sway_y_true_deg)))
    ex, ey = (float_array(n, v, ndim=1) for n, v in (("sway_x_est_deg", sway_x_est_deg),
                                                      ("sway_y_est_deg", sway_y_est_deg)))
    lt = float_array("rope_length_true_m", rope_length_true_m, ndim=1)
    le = float_array("rope_length_est_m", rope_length_est_m, ndim=1)
    for name, arr in (("sway_y_true_deg", ty), ("sway_x_est_deg", ex), ("sway_y_est_deg", ey),
                      ("rope_length_true_m", lt), ("rope_length_est_m", le)):
        same_shape("sway_x_true_deg", tx, name, arr)
    if not np.all(np.isfinite(lt)):
        raise MetricInputError("rope_length_true_m must be finite in every frame (the truth is always known)")
    ok = _one_measurement(ex, ey, confidence)
    nan = float("nan")
    ex, ey = np.where(ok, ex, nan), np.where(ok, ey, nan)
    x, y = sway_errors(tx, ex), sway_errors(ty, ey)
    if ok.any():
        radial = np.hypot(ex[ok] - tx[ok], ey[ok] - ty[ok])
        dl = le[ok] - lt[ok]
        if not np.all(np.isfinite(dl)):
            raise MetricInputError("rope_length_est_m is not finite in a frame whose angles were measured")
        rad_rmse, rad_max = float(np.sqrt(np.mean(radial ** 2))), float(radial.max())
        len_rmse, len_bias = float(np.sqrt(np.mean(dl ** 2))), float(dl.mean())
    else:
        rad_rmse = rad_max = len_rmse = len_bias = nan
    latency = latency_stats(latency_ms) if latency_ms is not None else None
    return Sway2dScores(x, y, rad_rmse, rad_max, len_rmse, len_bias, latency)
