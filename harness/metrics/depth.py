"""Dense depth scores in the usual monocular/stereo depth-benchmark definitions (Eigen et al. 2014).

Over pixels where the truth is known and the estimate exists (``shared/notes/metrics.md``):

* ``AbsRel = mean(|Z - Z_gt| / Z_gt)`` [1];
* ``RMSE = sqrt(mean((Z - Z_gt)²))`` [m];
* ``δ1`` = share of pixels with ``max(Z / Z_gt, Z_gt / Z) < 1.25`` [1];
* ``coverage = N_scored / N_truth`` [1]: how much of the known truth the estimate covers.

Truth: NaN, inf or ``<= 0`` = unknown (a depth is a positive distance). Estimate: NaN or inf =
hole. An estimate ``<= 0`` is a real (wrong) output, scored: its ratio is infinite, so it is never
within δ1.

Degenerate input: empty or mismatched arrays, or no known truth at all, raise
:class:`~harness.metrics._validate.MetricInputError` naming the argument. With no estimate on the
known truth, AbsRel, RMSE and δ1 are NaN ("nothing to score") and coverage is 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.metrics._validate import MetricInputError, float_array, same_shape, share

__all__ = ["DELTA1_RATIO", "DepthErrors", "depth_errors"]

#: The δ1 accuracy threshold on ``max(Z / Z_gt, Z_gt / Z)``.
DELTA1_RATIO = 1.25


@dataclass(frozen=True)
class DepthErrors:
    """AbsRel [1], RMSE [m], δ1 [1] over scored pixels; coverage [1] of the known truth."""

    abs_rel: float
    rmse_m: float
    delta1: float
    coverage: float
    n_truth: int
    n_scored: int

    def as_metrics(self) -> dict[str, float]:
        return {"depth.abs_rel": self.abs_rel, "depth.rmse_m": self.rmse_m,
                "depth.delta1": self.delta1, "depth.coverage": self.coverage}


def depth_errors(depth_true_m, depth_est_m) -> DepthErrors:
    """Score a depth map [m] against the true depth [m] (same shape, any number of dimensions)."""
    gt = float_array("depth_true_m", depth_true_m)
    est = float_array("depth_est_m", depth_est_m)
    same_shape("depth_true_m", gt, "depth_est_m", est)
    with np.errstate(invalid="ignore"):
        known = np.isfinite(gt) & (gt > 0)
    if not known.any():
        raise MetricInputError("depth_true_m has no positive finite depth: nothing to evaluate")
    scored = known & np.isfinite(est)
    n_truth, k = int(known.sum()), int(scored.sum())
    if not k:
        nan = float("nan")
        return DepthErrors(nan, nan, nan, 0.0, n_truth, 0)
    z, zg = est[scored], gt[scored]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(z > 0, np.maximum(z / zg, zg / z), np.inf)
    return DepthErrors(abs_rel=float(np.mean(np.abs(z - zg) / zg)),
                       rmse_m=float(np.sqrt(np.mean((z - zg) ** 2))),
                       delta1=float(np.mean(ratio < DELTA1_RATIO)),
                       coverage=share(k, n_truth), n_truth=n_truth, n_scored=k)
