"""The paper job's statistics: Tab. 2's rows per marker, the per-mode stereo summary, the fitted
uncertainty model of Fig. 4/5 and the free-sway statistics of Fig. 7."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.paper.plan import PAPER_TAB2


def sway_statistics(true_deg, est_deg) -> dict:
    """Error statistics of one sway trace [deg], always finite (the metrics of shared/notes/metrics.md).

    Over the frames with a measurement (``est_deg`` finite). When no frame has one, the errors are
    those of a constant 0° reading (``-true_deg``): a sensor that never answers scores as badly as
    having no sensor, never as a perfect 0. ``statistics_over`` says which applies.
    """
    t, e = np.asarray(true_deg, float), np.asarray(est_deg, float)
    ok = np.isfinite(e)
    if ok.any():
        err, over = e[ok] - t[ok], "frames with a measurement"
    else:
        err, over = -t, "no frame measured: errors of a constant 0 deg reading"
    a = np.abs(err)
    return {"rmse_deg": float(np.sqrt(np.mean(err ** 2))), "bias_deg": float(np.mean(err)),
            "max_abs_deg": float(a.max()), "p95_abs_deg": float(np.percentile(a, 95)),
            "dropout_rate": float(1.0 - ok.mean()), "frames": int(t.size), "frames_measured": int(ok.sum()),
            "statistics_over": over}


@dataclass
class PairResult:
    """One rendered stereo pair and what each mode made of it."""

    rail: str
    index: int
    seed: int
    trolley_start_offset_m: float
    rotation_rad: list
    true_range_m: dict          # marker id -> range from the first view's camera centre [m]
    est: dict                   # mode -> {marker id: (range_est_m, uncertainty_m)}
    reason: dict                # mode -> NoMeasurement reason of the whole pair, or None
    total_ms: dict              # mode -> wall time of measure() [ms]


def marker_rows(pairs: list[PairResult], mode: str) -> list[dict]:
    """Tab. 2 for one mode over several pairs: per marker mean and spread of the estimates.

    ``range_true_m`` is the mean true range over the pairs (the trolley offset moves it by a few
    mm); ``error_*`` are the per-pair errors' mean and standard deviation (ddof 1; 0 for one
    pair). ``uncertainty_m`` is the mean of the module's stated uncertainty (paper mode: eq. (2) at
    ±0.5 px; refined: one standard deviation). A marker found in no pair reads 0 m with an
    uncertainty as large as its range (error -100 %), so that every value stays finite.
    """
    paper = {m.id: m for m in PAPER_TAB2}
    rows = []
    for mid in sorted(pairs[0].true_range_m):
        true = np.array([p.true_range_m[mid] for p in pairs])
        hits = [(p.est[mode][mid], p.true_range_m[mid]) for p in pairs if mid in p.est[mode]]
        if hits:
            est = np.array([h[0][0] for h in hits])
            sig = np.array([h[0][1] for h in hits])
            err = est - np.array([h[1] for h in hits])
            rel = 100 * err / np.array([h[1] for h in hits])
            inside = float(np.mean(np.abs(err) <= sig))
        else:
            est, sig = np.array([0.0]), np.array([true.mean()])
            err, rel, inside = -true, np.full(true.shape, -100.0), 0.0
        sd = (lambda a: float(np.std(a, ddof=1)) if a.size > 1 else 0.0)
        pm = paper[mid]
        rows.append({
            "id": int(mid), "range_true_m": float(true.mean()),
            "range_real_paper_m": pm.range_real_m, "range_paper_m": pm.range_est_m,
            "range_paper_uncertainty_m": pm.uncertainty_m,
            "error_paper_pct": 100 * (pm.range_est_m - pm.range_real_m) / pm.range_real_m,
            "range_est_m": float(est.mean()), "range_est_sd_m": sd(est), "uncertainty_m": float(sig.mean()),
            "error_m": float(err.mean()), "error_sd_m": sd(err), "error_pct": float(rel.mean()),
            "error_sd_pct": sd(rel), "inside_uncertainty_share": inside,
            "pairs": len(pairs), "pairs_found": len(hits),
        })
    return rows


def stereo_mode_summary(pairs: list[PairResult], mode: str) -> dict:
    """Tab. 2 of one mode on one rail: the marker rows and the errors pooled over markers and pairs."""
    rows = marker_rows(pairs, mode)
    per_pair, pooled = [], []
    for p in pairs:
        rel = [100 * (p.est[mode][m][0] - t) / t for m, t in p.true_range_m.items() if m in p.est[mode]]
        if not rel:  # the same convention as marker_rows: nothing found reads 0 m (-100 %)
            rel = [-100.0] * len(p.true_range_m)
        pooled += rel
        per_pair.append(float(np.sqrt(np.mean(np.square(rel)))))
    failures: dict[str, int] = {}
    for p in pairs:
        if p.reason[mode]:
            failures[p.reason[mode]] = failures.get(p.reason[mode], 0) + 1
    pooled = np.asarray(pooled)
    return {"markers": rows, "rms_rel_pct": float(np.sqrt(np.mean(pooled ** 2))),
            "rms_rel_pct_sd_over_pairs": float(np.std(per_pair, ddof=1)) if len(per_pair) > 1 else 0.0,
            "mean_rel_pct": float(pooled.mean()), "max_abs_rel_pct": float(np.abs(pooled).max()),
            "inside_uncertainty_share": float(np.mean([r["inside_uncertainty_share"] for r in rows])),
            "pairs": len(pairs), "pairs_failed": sum(failures.values()), "failures": failures,
            "markers_missing": int(sum(r["pairs"] - r["pairs_found"] for r in rows))}


def fit_uncertainty_model(range_m, sigma_m, k_px_m: float) -> dict:
    """A smooth band through the refined mode's stated uncertainties: ``σ² = (a r)² + (σ_d r² / K)²``.

    ``a`` is the relative baseline uncertainty (range scales with the baseline), ``σ_d`` the
    disparity uncertainty [px] (eq. (2) scaled), ``K = B fx`` [px m]; non-negative least squares
    on ``σ²``, which is linear in ``a²`` and ``σ_d²``.
    """
    from scipy.optimize import nnls
    r, s = np.asarray(range_m, float), np.asarray(sigma_m, float)
    coef, _ = nnls(np.column_stack([r ** 2, r ** 4 / k_px_m ** 2]), s ** 2)
    return {"baseline_rel": float(math.sqrt(coef[0])), "disparity_sigma_px": float(math.sqrt(coef[1])),
            "k_px_m": float(k_px_m)}
