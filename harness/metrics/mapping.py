"""Workspace-map scores (family ``map``): a fused height / obstacle map against the exact truth map.

All on one grid (same shape; resampling is the caller's). ``seen`` is the floor the scan looked at
(cells some pair sees with both shots): coverage and free-space false alarms count there. The true
obstacles are ``true_labels`` (an int image, 0 = none: one label per object, the caller's) or, if
not given, the connected groups of truth cells above the threshold.

=====================  =========================================================================
quantity               definition
=====================  =========================================================================
height error           ``h - h_gt`` over cells known in both maps and seen; ``[all]`` every such
                       cell, ``[smooth]`` without step cells (a truth edge crosses the cell)
rmse, p95, max         RMS, 95th percentile and largest ``|h - h_gt|`` [m]
coverage               cells known in the map / cells of known truth in ``seen`` [1]
unseen_known_share     share of the map's known cells farther than one cell from any seen cell
                       (a map that guesses where no camera looked: should be 0) [1]
outlier_share          share of scored cells with ``|h - h_gt| > 3 sigma`` [1]
coverage_2sigma        share of scored cells with ``|h - h_gt| <= 2 sigma`` [1] (Gaussian: 0.95)
obstacle recall        true obstacles (truth components above the threshold, at least half seen)
                       that an estimated obstacle touches (8-neighbourhood), per size class [1]
obstacle precision     estimated obstacles (groups of ``occupied`` cells: the map's own obstacle
                       decision, by default its cells above the threshold) that touch a true one,
                       per size class of the true one
                       (an estimate touching none counts against every class) [1]
free_space_false_alarm share of truly free seen cells (below the threshold, more than one cell
                       from any true obstacle) that the map marks occupied [1]
time_per_pair_ms       median fusion time per pair [ms]
=====================  =========================================================================

Degenerate input: a truth map with no known cell in ``seen`` raises MetricInputError; with no
cell scored the errors are NaN and coverage is 0; a class with no true obstacle has recall NaN.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from harness.metrics._validate import MetricInputError, float_array, same_shape

__all__ = ["SIZE_CLASSES", "MapScores", "score_map"]

#: Obstacle size classes: name -> (least height [m], least width [m]) of the true obstacle.
SIZE_CLASSES = {"ge5cm_ge10cm": (0.05, 0.10), "ge20cm": (0.20, 0.20)}


@dataclass(frozen=True)
class MapScores:
    rmse_m: dict[str, float]
    p95_m: dict[str, float]
    max_abs_m: dict[str, float]
    coverage: float
    unseen_known_share: float
    outlier_share: float
    coverage_2sigma: float
    recall: dict[str, float]
    precision: dict[str, float]
    free_space_false_alarm: float
    time_per_pair_ms: float
    counts: dict[str, int] = field(default_factory=dict)

    def as_metrics(self) -> dict[str, float]:
        out = {}
        for q in self.rmse_m:
            out[f"map.height_rmse_m[{q}]"] = self.rmse_m[q]
            out[f"map.height_p95_m[{q}]"] = self.p95_m[q]
            out[f"map.height_max_abs_m[{q}]"] = self.max_abs_m[q]
        out.update({"map.coverage": self.coverage, "map.unseen_known_share": self.unseen_known_share,
                    "map.outlier_share": self.outlier_share,
                    "map.coverage_2sigma": self.coverage_2sigma,
                    "map.free_space_false_alarm": self.free_space_false_alarm,
                    "map.time_per_pair_ms": self.time_per_pair_ms})
        for c in self.recall:
            out[f"map.obstacle_recall[{c}]"] = self.recall[c]
            out[f"map.obstacle_precision[{c}]"] = self.precision[c]
        return out


def _errors(e: np.ndarray) -> tuple[float, float, float]:
    if not len(e):
        return float("nan"), float("nan"), float("nan")
    a = np.abs(e)
    return float(np.sqrt(np.mean(e * e))), float(np.percentile(a, 95)), float(a.max())


def _components(mask: np.ndarray) -> tuple[int, np.ndarray]:
    n, lab = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    return n, lab


def _obstacle_scores(truth, est_occ, seen, cell_m, threshold_m, true_labels=None):
    """Recall and precision per size class (module docstring)."""
    true_occ = np.nan_to_num(truth, nan=-np.inf) > threshold_m
    if true_labels is None:
        n_t, lab_t = _components(true_occ)
    else:
        lab_t = np.where(true_occ, true_labels, 0).astype(np.int32)
        n_t = int(lab_t.max()) + 1
    n_e, lab_e = _components(est_occ)
    kernel = np.ones((3, 3), np.uint8)
    est_grown = cv2.dilate(est_occ.astype(np.uint8), kernel).astype(bool)
    true_grown_lab = cv2.dilate(lab_t.astype(np.float32), kernel).astype(np.int64)  # touching: any label nearby
    classes = {c: {"tp": 0, "n": 0} for c in SIZE_CLASSES}
    sizes = {}
    for k in range(1, n_t):
        m = lab_t == k
        if not m.any() or seen[m].mean() < 0.5:
            continue
        ys, xs = np.nonzero(m)
        width = min(np.ptp(xs) + 1, np.ptp(ys) + 1) * cell_m
        height = float(np.nanmax(truth[m]))
        sizes[k] = (height, width)
        found = bool(est_grown[m].any())
        for c, (h_min, w_min) in SIZE_CLASSES.items():
            if height >= h_min and width >= w_min:
                classes[c]["n"] += 1
                classes[c]["tp"] += found
    recall = {c: (v["tp"] / v["n"] if v["n"] else float("nan")) for c, v in classes.items()}
    prec_hits = {c: 0 for c in SIZE_CLASSES}
    prec_n = {c: 0 for c in SIZE_CLASSES}
    for k in range(1, n_e):
        m = lab_e == k
        touched = set(np.unique(true_grown_lab[m])) - {0}
        touched_sizes = [sizes[t] for t in touched if t in sizes]
        for c, (h_min, w_min) in SIZE_CLASSES.items():
            if not touched:
                prec_n[c] += 1  # a false obstacle counts against every class
            elif any(h >= h_min and w >= w_min for h, w in touched_sizes):
                prec_n[c] += 1
                prec_hits[c] += 1
    precision = {c: (prec_hits[c] / prec_n[c] if prec_n[c] else float("nan")) for c in SIZE_CLASSES}
    free = seen & ~cv2.dilate(true_occ.astype(np.uint8), kernel).astype(bool) & np.isfinite(truth)
    fa = float(est_occ[free].mean()) if free.any() else float("nan")
    return recall, precision, fa, {"true_obstacles": len(sizes), "estimated_obstacles": n_e - 1}


def _unseen_known_share(est: np.ndarray, seen: np.ndarray) -> float:
    known = np.isfinite(est)
    if not known.any():
        return float("nan")
    near = cv2.dilate(seen.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    return float(np.mean(~near[known]))


def score_map(height_true_m, height_est_m, sigma_m, *, seen, step_cells, cell_m: float, threshold_m: float,
              time_per_pair_ms: float = float("nan"), true_labels=None, occupied=None) -> MapScores:
    """Score a fused map (module docstring). ``seen`` and ``step_cells`` are boolean (ny, nx),
    ``true_labels`` an optional int (ny, nx) obstacle label image, ``occupied`` the map's own
    boolean (ny, nx) obstacle cells (None: every estimated cell above ``threshold_m``)."""
    gt = float_array("height_true_m", height_true_m)
    est = float_array("height_est_m", height_est_m)
    sig = float_array("sigma_m", sigma_m)
    same_shape("height_true_m", gt, "height_est_m", est)
    same_shape("height_true_m", gt, "sigma_m", sig)
    seen = np.asarray(seen, bool)
    steps = np.asarray(step_cells, bool)
    same_shape("height_true_m", gt, "seen", seen)
    if true_labels is not None:
        true_labels = np.asarray(true_labels)
        same_shape("height_true_m", gt, "true_labels", true_labels)
    known = np.isfinite(gt) & seen
    if not known.any():
        raise MetricInputError("height_true_m has no defined cell inside seen: nothing to evaluate")
    both = known & np.isfinite(est)
    rmse, p95, mx = {}, {}, {}
    for q, m in (("all", both), ("smooth", both & ~steps)):
        rmse[q], p95[q], mx[q] = _errors((est - gt)[m])
    e = np.abs(est - gt)[both]
    s = sig[both]
    n = int(both.sum())
    outl = float(np.mean(e > 3 * s)) if n else float("nan")
    cov2 = float(np.mean(e <= 2 * s)) if n else float("nan")
    if occupied is None:
        est_occ = np.nan_to_num(est, nan=-np.inf) > threshold_m
    else:
        est_occ = np.asarray(occupied, bool)
        same_shape("height_true_m", gt, "occupied", est_occ)
    recall, precision, fa, counts = _obstacle_scores(gt, est_occ, seen, cell_m, threshold_m, true_labels)
    return MapScores(rmse, p95, mx, n / int(known.sum()), _unseen_known_share(est, seen), outl, cov2, recall,
                     precision, fa, float(time_per_pair_ms),
                     {"n_truth": int(known.sum()), "n_scored": n, **counts})
