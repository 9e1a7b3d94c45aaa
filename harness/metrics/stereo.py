"""Per-marker range errors of the motion-stereo sensor, and how often its stated uncertainty holds.

Definitions (``shared/notes/metrics.md``, the paper's Tab. 2 and the usual practice of depth
benchmarks): a marker's range error is ``r_est - r_true`` [m] and ``100 (r_est - r_true) / r_true``
[%]; the RMS relative error is the root mean square of the per-marker relative errors (the paper's
"4.6 %"); coverage is the share of measured markers whose truth lies inside ``r_est ± k σ`` of the
stated 1σ, for k = 1 and 2 (a calibrated Gaussian uncertainty covers about 68 % and 95 %).

A marker with no measurement (``range_est_m`` NaN) is *missing*: it is counted in
``missing_count`` and left out of every other aggregate. A measured marker whose σ is NaN or
infinite has no stated band, so it counts as *not covered*.

Degenerate input: empty or mismatched arrays, negative σ or truths that are not positive finite
ranges raise :class:`~harness.metrics._validate.MetricInputError` naming the argument. When no
marker is measured the aggregates are NaN (meaning "nothing measured") and ``missing_count`` says
how many.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.metrics._validate import MetricInputError, float_array, same_shape

__all__ = ["MarkerErrors", "marker_range_errors"]


@dataclass(frozen=True, eq=False)
class MarkerErrors:
    """Range errors per marker (arrays of shape (N,), NaN where missing) and their aggregates.

    =======================  =====  ======================================================
    attribute                unit   meaning
    =======================  =====  ======================================================
    marker_ids               -      names of the markers, in input order
    range_true_m             m      true ranges
    range_est_m              m      estimates (NaN = no measurement)
    sigma_m                  m      stated 1σ (NaN where not stated)
    error_m                  m      ``est - true``
    error_pct                %      ``100 (est - true) / true``
    inside_1sigma            -      truth inside ``est ± σ`` (False where missing)
    inside_2sigma            -      truth inside ``est ± 2σ``
    mean_error_m             m      mean signed error over measured markers (bias)
    mean_abs_error_m         m      mean absolute error
    mean_error_pct           %      mean signed relative error
    mean_abs_error_pct       %      mean absolute relative error
    rms_rel_error_pct        %      RMS of the relative errors
    max_abs_rel_error_pct    %      largest absolute relative error
    coverage_1sigma          1      share of measured markers inside ±1σ
    coverage_2sigma          1      share of measured markers inside ±2σ
    missing_count            1      markers with no measurement
    =======================  =====  ======================================================
    """

    marker_ids: tuple[str, ...]
    range_true_m: np.ndarray
    range_est_m: np.ndarray
    sigma_m: np.ndarray
    error_m: np.ndarray
    error_pct: np.ndarray
    inside_1sigma: np.ndarray
    inside_2sigma: np.ndarray
    mean_error_m: float
    mean_abs_error_m: float
    mean_error_pct: float
    mean_abs_error_pct: float
    rms_rel_error_pct: float
    max_abs_rel_error_pct: float
    coverage_1sigma: float
    coverage_2sigma: float
    missing_count: int

    def as_metrics(self) -> dict[str, float]:
        """Registry names -> values: the aggregates, then per marker as ``name[marker_id]``."""
        out = {
            "marker.range_error_mean_m": self.mean_error_m,
            "marker.range_abs_error_mean_m": self.mean_abs_error_m,
            "marker.range_error_mean_pct": self.mean_error_pct,
            "marker.range_abs_error_mean_pct": self.mean_abs_error_pct,
            "marker.rms_rel_error_pct": self.rms_rel_error_pct,
            "marker.max_abs_rel_error_pct": self.max_abs_rel_error_pct,
            "marker.coverage_1sigma": self.coverage_1sigma,
            "marker.coverage_2sigma": self.coverage_2sigma,
            "marker.missing_count": float(self.missing_count),
        }
        for i, mid in enumerate(self.marker_ids):
            out[f"marker.range_error_m[{mid}]"] = float(self.error_m[i])
            out[f"marker.range_abs_error_m[{mid}]"] = float(abs(self.error_m[i]))
            out[f"marker.range_error_pct[{mid}]"] = float(self.error_pct[i])
            out[f"marker.range_abs_error_pct[{mid}]"] = float(abs(self.error_pct[i]))
        return out


def marker_range_errors(range_true_m, range_est_m, *, sigma_m=None, marker_ids=None) -> MarkerErrors:
    """Score marker ranges against the truth: signed and absolute errors, RMS, coverage, missing.

    ==============  =====  ===========================================================
    argument        unit   meaning
    ==============  =====  ===========================================================
    range_true_m    m      true ranges, shape (N,), positive and finite
    range_est_m     m      estimated ranges, shape (N,), NaN = no measurement
    sigma_m         m      stated 1σ per marker, shape (N,), >= 0; None = not stated
    marker_ids      -      N names (default "1", "2", ...), used in per-marker metric names
    ==============  =====  ===========================================================
    """
    true = float_array("range_true_m", range_true_m, ndim=1)
    est = float_array("range_est_m", range_est_m, ndim=1)
    same_shape("range_true_m", true, "range_est_m", est)
    if not np.all(np.isfinite(true) & (true > 0)):
        raise MetricInputError(f"range_true_m must hold positive finite ranges in m, got {true.tolist()}")
    if np.any(np.isinf(est)):
        raise MetricInputError("range_est_m holds an infinite range; mark a missing marker with NaN")
    if sigma_m is None:
        sigma = np.full_like(true, np.nan)
    else:
        sigma = float_array("sigma_m", sigma_m, ndim=1)
        same_shape("range_true_m", true, "sigma_m", sigma)
        if np.any(sigma < 0):
            raise MetricInputError(f"sigma_m must be >= 0 (a 1σ in m), got {sigma.tolist()}")
    n = true.size
    if marker_ids is None:
        ids = tuple(str(i + 1) for i in range(n))
    else:
        ids = tuple(str(m) for m in marker_ids)
        if len(ids) != n or len(set(ids)) != n:
            raise MetricInputError(f"marker_ids must be {n} distinct names, got {list(ids)}")

    measured = np.isfinite(est)
    err = est - true
    err_pct = 100.0 * err / true
    abs_err = np.abs(err)
    # NaN σ compares False, so a marker without a stated band is never "inside" it
    with np.errstate(invalid="ignore"):
        in1 = measured & (abs_err <= sigma)
        in2 = measured & (abs_err <= 2.0 * sigma)
    k = int(measured.sum())
    if k:
        e, p = err[measured], err_pct[measured]
        aggregates = dict(
            mean_error_m=float(e.mean()), mean_abs_error_m=float(np.abs(e).mean()),
            mean_error_pct=float(p.mean()), mean_abs_error_pct=float(np.abs(p).mean()),
            rms_rel_error_pct=float(np.sqrt(np.mean(p * p))), max_abs_rel_error_pct=float(np.abs(p).max()),
            coverage_1sigma=float(in1.sum() / k) if sigma_m is not None else float("nan"),
            coverage_2sigma=float(in2.sum() / k) if sigma_m is not None else float("nan"))
    else:
        aggregates = dict.fromkeys(
            ("mean_error_m", "mean_abs_error_m", "mean_error_pct", "mean_abs_error_pct",
             "rms_rel_error_pct", "max_abs_rel_error_pct", "coverage_1sigma", "coverage_2sigma"),
            float("nan"))
    return MarkerErrors(marker_ids=ids, range_true_m=true, range_est_m=est, sigma_m=sigma,
                        error_m=err, error_pct=err_pct, inside_1sigma=in1, inside_2sigma=in2,
                        missing_count=n - k, **aggregates)
