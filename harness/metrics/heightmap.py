"""Workspace height-map scores against the truth height map (the stereo sensor's mapping output).

Over cells where both maps are defined: ``RMSE = sqrt(mean((h - h_gt)²))`` [m] and the largest
``|h - h_gt|`` [m]; ``coverage = N_both / N_truth`` [1] says how much of the known floor plan the
map covers. NaN or inf = undefined cell in either map. The maps must share one grid (same shape,
same cell origin and size); resampling is the caller's, so that no interpolation hides here.

Degenerate input: empty or mismatched arrays, or a truth map with no defined cell, raise
:class:`~harness.metrics._validate.MetricInputError` naming the argument. With no cell defined in
both, RMSE and max are NaN ("nothing to score") and coverage is 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.metrics._validate import MetricInputError, float_array, same_shape, share

__all__ = ["HeightMapErrors", "heightmap_errors"]


@dataclass(frozen=True)
class HeightMapErrors:
    """RMSE [m] and max abs error [m] over cells defined in both maps; coverage [1] of the truth."""

    rmse_m: float
    max_abs_error_m: float
    coverage: float
    n_truth: int
    n_scored: int

    def as_metrics(self) -> dict[str, float]:
        return {"heightmap.rmse_m": self.rmse_m, "heightmap.max_abs_error_m": self.max_abs_error_m,
                "heightmap.coverage": self.coverage}


def heightmap_errors(height_true_m, height_est_m) -> HeightMapErrors:
    """Score an estimated height map [m] against the truth on the same grid (NaN = undefined)."""
    gt = float_array("height_true_m", height_true_m)
    est = float_array("height_est_m", height_est_m)
    same_shape("height_true_m", gt, "height_est_m", est)
    known = np.isfinite(gt)
    if not known.any():
        raise MetricInputError("height_true_m has no defined cell: nothing to evaluate")
    both = known & np.isfinite(est)
    n_truth, k = int(known.sum()), int(both.sum())
    if not k:
        nan = float("nan")
        return HeightMapErrors(nan, nan, 0.0, n_truth, 0)
    e = est[both] - gt[both]
    return HeightMapErrors(rmse_m=float(np.sqrt(np.mean(e * e))), max_abs_error_m=float(np.abs(e).max()),
                           coverage=share(k, n_truth), n_truth=n_truth, n_scored=k)
