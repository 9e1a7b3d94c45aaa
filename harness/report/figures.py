"""The sweep page's figures: every metric against every axis, pair heat maps and the trend over runs."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from harness.report.envelope import nice
from harness.report.html import pyplot
from harness.report.sweep_data import (
    MAX_DISCRETE_VALUES,
    TOLERANCES,
    Axis,
    Bin,
    SweepData,
    bins_of,
    commit_of,
    metric_info,
    t_interval,
    value,
)


def metric_label(metric: str) -> str:
    unit, _ = metric_info(metric)
    return f"{metric} [{unit}]" if unit else metric


def _log_axis(axis: Axis, x: np.ndarray) -> bool:
    """A log scale for log-sampled axes and for positive values spanning a factor of 10 or more."""
    x = x[np.isfinite(x)]
    return bool(x.size and np.all(x > 0) and (axis.log or x.max() / x.min() >= 10))


def _axis_panel(ax, data: SweepData, axis: Axis, bins: list[Bin], metric: str, *, scatter: bool):
    stats = [t_interval([value(r, metric) for r in b.rows]) for b in bins]
    means = np.array([s.mean for s in stats])
    lo = np.array([s.lo for s in stats])
    hi = np.array([s.hi for s in stats])
    if axis.numeric:
        x = np.array([b.x for b in bins])
    else:
        x = np.arange(len(bins), dtype=float)
        ax.set_xticks(x, [_tick(b.label) for b in bins], rotation=20 if len(bins) > 3 else 0, fontsize=7)
    if scatter:
        for xi, b in zip(x, bins):
            ys = np.array([value(r, metric) for r in b.rows])
            ys = ys[np.isfinite(ys)]
            ax.plot(np.full(ys.size, xi), ys, ".", color="#9aa5b1", ms=3, alpha=0.6, zorder=1)
    band = np.isfinite(lo) & np.isfinite(hi)
    if axis.numeric and band.sum() >= 2:
        ax.fill_between(x[band], lo[band], hi[band], color="#1f6fb2", alpha=0.2, lw=0, zorder=2,
                        label="95 % interval of the mean")
    elif band.any():
        ax.errorbar(x[band], means[band], yerr=[means[band] - lo[band], hi[band] - means[band]], fmt="none",
                    ecolor="#1f6fb2", alpha=0.6, capsize=3, zorder=2)
    fin = np.isfinite(means)
    ax.plot(x[fin], means[fin], "o-" if axis.numeric else "o", color="#1f6fb2", ms=4, lw=1.5, zorder=3,
            label="mean")
    if metric in TOLERANCES:
        _tolerance_line(ax, metric, np.concatenate([means, lo, hi]))
    nan = sum(s.n_nan for s in stats)
    if nan:
        ax.text(0.99, 0.02, f"{nan} tasks without a value", transform=ax.transAxes, ha="right", va="bottom",
                fontsize=6.5, color="#a04000")
    if axis.numeric and _log_axis(axis, x):
        from matplotlib.ticker import (
            LogLocator,
            NullFormatter,
            NullLocator,
            ScalarFormatter,
        )
        ax.set_xscale("log")
        if len(bins) <= MAX_DISCRETE_VALUES and all(b.lo == b.hi for b in bins):
            ax.set_xticks(x, [f"{v:g}" for v in x])
            ax.xaxis.set_minor_locator(NullLocator())
        else:
            ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_major_formatter(ScalarFormatter())
            ax.xaxis.set_minor_formatter(NullFormatter())
    ax.grid(alpha=0.3)


def _tolerance_line(ax, metric: str, ys: np.ndarray) -> None:
    """The tolerance as a dashed line, or a note when it lies far off the data's scale."""
    _, better = metric_info(metric)
    tol = TOLERANCES[metric].value
    ys = ys[np.isfinite(ys)]
    if ys.size:
        lo, hi = float(ys.min()), float(ys.max())
        span = max(hi - lo, 0.1 * max(abs(lo), abs(hi)), 1e-12)
        near = (hi - lo < 1e-12 or lo - 3 * span <= tol <= hi + 3 * span  # constant data: the axis follows
                or (hi > 0 and 0 <= tol <= 4 * hi))
        if not (near or (better == "zero" and lo - 3 * span <= -tol)):
            ax.text(0.02, 0.96, f"tolerance {tol:g} off the scale", transform=ax.transAxes, ha="left",
                    va="top", fontsize=6.5, color="#c0392b")
            return
    ax.axhline(tol, color="#c0392b", ls="--", lw=1, zorder=2, label="tolerance")
    if better == "zero":
        ax.axhline(-tol, color="#c0392b", ls="--", lw=1, zorder=2)


def plot_axis(data: SweepData, axis: Axis, metrics: list[str], path: Path, *, ncols: int, scatter: bool,
              size=(3.6, 2.5), dpi=90) -> None:
    plt = pyplot()
    from matplotlib.ticker import MaxNLocator
    bins = bins_of(data, axis)
    n = len(metrics)
    nrows = max(1, math.ceil(n / ncols))
    w, h = size[0] * ncols, size[1] * nrows + 0.5
    # fixed margins in inches: the constrained layout costs seconds per figure of 80 panels
    fig, axes = plt.subplots(nrows, ncols, figsize=(w, h), squeeze=False,
                             gridspec_kw=dict(left=0.55 / w, right=1 - 0.15 / w, bottom=0.45 / h, top=1 - 0.55 / h,
                                              wspace=0.32, hspace=0.5))
    for i, ax in enumerate(axes.flat):
        if i >= n:
            ax.axis("off")
            continue
        m = metrics[i]
        _axis_panel(ax, data, axis, bins, m, scatter=scatter)
        ax.set_title(metric_label(m), fontsize=8.5 if scatter else 7.5)
        ax.tick_params(labelsize=7 if scatter else 6)
        ax.yaxis.set_major_locator(MaxNLocator(5 if scatter else 4))
        if i // ncols == nrows - 1 or i + ncols >= n:
            ax.set_xlabel(axis.label, fontsize=8)
    legend = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(lab, h)
    if legend:
        fig.legend(list(legend.values()), list(legend), loc="upper right", ncol=3, fontsize=7.5,
                   frameon=False, bbox_to_anchor=(1 - 0.15 / w, 1.0))
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def _cell_stat(rows: list[dict], metric: str) -> float:
    vals = np.array([value(r, metric) for r in rows])
    if not vals.size or not np.isfinite(vals).any():
        return math.nan
    _, better = metric_info(metric)
    return float(np.nanmean(np.abs(vals) if better == "zero" else vals))


def _heat_grid(data: SweepData, bins_i: list[Bin], bins_j: list[Bin], metric: str):
    """Mean of ``metric`` (|mean| for signed errors) per (j, i) cell, and the tasks per cell."""
    g = np.full((len(bins_j), len(bins_i)), np.nan)
    cnt = np.zeros(g.shape, dtype=int)
    for a, bi in enumerate(bins_i):
        si = {id(r) for r in bi.rows}
        for b, bj in enumerate(bins_j):
            rows = [r for r in bj.rows if id(r) in si]
            cnt[b, a] = len(rows)
            g[b, a] = _cell_stat(rows, metric)
    return g, cnt


def _heat_norm(metric: str, values):
    """Colour map and norm: green within, red beyond the tolerance, which is always the scale's middle.

    With the tolerance inside the data's range each side spans its data; outside it, the scale
    extends symmetrically about the tolerance, so that cells all on one side keep that side's colour
    (a plain min-max scale would paint the best of all-failing cells green).
    """
    from matplotlib.colors import Normalize, TwoSlopeNorm
    plt = pyplot()
    _, better = metric_info(metric)
    tol = TOLERANCES[metric].value if metric in TOLERANCES else None
    vals = [v for v in values if math.isfinite(v)]
    vmin, vmax = (min(vals), max(vals)) if vals else (0.0, 1.0)
    cmap = plt.get_cmap("RdYlGn" if better == "higher" else "RdYlGn_r" if tol is not None else "viridis")
    cmap = cmap.with_extremes(bad="#d0d0d0")
    if tol is None:
        return cmap, Normalize(vmin, vmax if vmax > vmin else vmin + 1e-12)
    if vmin < tol < vmax:
        return cmap, TwoSlopeNorm(vcenter=tol, vmin=vmin, vmax=vmax)
    half = max(abs(vmin - tol), abs(vmax - tol)) or max(abs(tol), 1.0) * 1e-6
    return cmap, TwoSlopeNorm(vcenter=tol, vmin=tol - half, vmax=tol + half)


def _tick(label: str) -> str:
    """A tick label of at most two short lines."""
    parts = label.split(" ")
    return "\n".join(parts[:2])[:28] if len(label) > 12 else label


def _short(b: Bin) -> str:
    """A compact tick for a heat map: a sampled bin by its median, a table value by its last key."""
    if b.x is not None and b.lo != b.hi:
        return nice(b.x)
    if b.x is None and "=" in b.label:
        return b.label.split(" ")[-1]
    return b.label


def _heat_panel(ax, g, cnt, bins_i, bins_j, axis_i: Axis, axis_j: Axis, cmap, norm, *, xlabels: bool = True,
                ylabels: bool = True, annotate_max: int = 36):
    im = ax.imshow(np.ma.masked_invalid(g), origin="lower", aspect="auto", cmap=cmap, norm=norm)
    ax.set_xticks(range(len(bins_i)), [_short(b) for b in bins_i] if xlabels else [], fontsize=6.5,
                  rotation=45 if len(bins_i) > 3 else 0, ha="right" if len(bins_i) > 3 else "center")
    ax.set_yticks(range(len(bins_j)), [_short(b) for b in bins_j] if ylabels else [], fontsize=6.5)
    if g.size <= annotate_max:
        for (yy, xx), v in np.ndenumerate(g):
            if cnt[yy, xx]:
                ax.text(xx, yy, "–" if not math.isfinite(v) else f"{v:.2g}", ha="center", va="center", fontsize=7.5,
                        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.6))
    if xlabels:
        ax.set_xlabel(axis_i.label, fontsize=7)
    if ylabels:
        ax.set_ylabel(axis_j.label, fontsize=7)
    return im


def plot_pair_heatmaps(data: SweepData, i: int, j: int, metrics: list[str], path: Path, *, ncols: int = 4) -> None:
    """One pair of axes, one panel per metric, each coloured around its own tolerance."""
    plt = pyplot()
    ai, aj = data.axes[i], data.axes[j]
    bi, bj = bins_of(data, ai), bins_of(data, aj)
    n = len(metrics)
    nrows = max(1, math.ceil(n / ncols))
    fig, axs = plt.subplots(nrows, ncols, figsize=(3.3 * ncols, 2.7 * nrows), squeeze=False, layout="constrained")
    for k, ax in enumerate(axs.flat):
        if k >= n:
            ax.axis("off")
            continue
        m = metrics[k]
        g, cnt = _heat_grid(data, bi, bj, m)
        cmap, norm = _heat_norm(m, g.ravel())
        im = _heat_panel(ax, g, cnt, bi, bj, ai, aj, cmap, norm)
        cb = fig.colorbar(im, ax=ax, shrink=0.85)
        cb.ax.tick_params(labelsize=6)
        tol = f" (tol. {TOLERANCES[m].value:g})" if m in TOLERANCES else ""
        ax.set_title(metric_label(m) + tol, fontsize=8)
    fig.savefig(path, dpi=85)
    plt.close(fig)


def plot_heatmaps(data: SweepData, metric: str, path: Path) -> None:
    """Every pair of axes for one metric (the lower triangle), one colour scale around its tolerance."""
    plt = pyplot()
    axes_ = data.axes
    k = len(axes_)
    bins = [bins_of(data, a) for a in axes_]
    grids = {(i, j): _heat_grid(data, bins[i], bins[j], metric) for i in range(k) for j in range(i + 1, k)}
    cmap, norm = _heat_norm(metric, [v for g, _ in grids.values() for v in g.ravel()])
    n = k - 1
    fig, axs = plt.subplots(n, n, figsize=(1.9 * n + 1.6, 1.7 * n + 1.0), squeeze=False, layout="constrained")
    im = None
    for r in range(n):
        for c in range(n):
            i, j = c, r + 1
            if i >= j:
                axs[r][c].axis("off")
                continue
            g, cnt = grids[i, j]
            # a pair plot: x labels on the bottom row, y labels in the first column
            im = _heat_panel(axs[r][c], g, cnt, bins[i], bins[j], axes_[i], axes_[j], cmap, norm,
                             xlabels=r == n - 1, ylabels=c == 0, annotate_max=16)
    if im is not None:
        _, better = metric_info(metric)
        cb = fig.colorbar(im, ax=axs, shrink=0.5, location="right")
        tol = f", tolerance {TOLERANCES[metric].value:g}" if metric in TOLERANCES else ""
        cb.set_label(("|mean|" if better == "zero" else "mean") + tol, fontsize=8)
        cb.ax.tick_params(labelsize=7)
    fig.suptitle(f"{metric_label(metric)}: mean per cell (grey: no value)", fontsize=10)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def code_series(runs: list[SweepData]) -> list[int]:
    """Series number per run: a new series starts where the code that made the results differs
    (render-code digest or metric versions; an unrecorded code is a series of its own)."""
    out, prev = [], None
    for d in runs:
        code = d.plan.get("code", {})
        key = (code.get("render_code") or f"unrecorded:{d.root}", json.dumps(code.get("metric_versions", {}),
                                                                               sort_keys=True))
        out.append(out[-1] + (key != prev) if out else 0)
        prev = key
    return out


def plot_trend(runs: list[SweepData], metrics: list[str], path: Path) -> None:
    """Median and quartiles per run; runs of other code are separate series (no line joins them,
    a dotted line marks each break)."""
    plt = pyplot()
    series = np.array(code_series(runs))
    breaks = np.flatnonzero(np.diff(series)) + 0.5
    ncols = 3
    nrows = max(1, math.ceil(len(metrics) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 2.5 * nrows), squeeze=False, layout="constrained")
    labels = [f"{d.plan.get('created_at', '')[:10]}\n{commit_of(d)[:7]}" for d in runs]
    x = np.arange(len(runs))
    for i, ax in enumerate(axes.flat):
        if i >= len(metrics):
            ax.axis("off")
            continue
        m = metrics[i]
        med, q1, q3 = [], [], []
        for d in runs:
            v = np.array([value(r, m) for r in d.rows])
            v = v[np.isfinite(v)]
            med.append(np.median(v) if v.size else np.nan)
            q1.append(np.percentile(v, 25) if v.size else np.nan)
            q3.append(np.percentile(v, 75) if v.size else np.nan)
        med, q1, q3 = np.array(med), np.array(q1), np.array(q3)
        for k in np.unique(series):
            s = series == k
            ax.fill_between(x[s], q1[s], q3[s], color="#1f6fb2", alpha=0.2, lw=0,
                            label="quartiles over tasks" if k == 0 else None)
            ax.plot(x[s], med[s], "o-", color="#1f6fb2", ms=4, label="median" if k == 0 else None)
        for b in breaks:
            ax.axvline(b, color="#7f8c8d", ls=":", lw=1, label="code changed" if b == breaks[0] else None)
        if m in TOLERANCES:
            ax.axhline(TOLERANCES[m].value, color="#c0392b", ls="--", lw=1, label="tolerance")
        ax.set_xticks(x, labels, fontsize=6)
        ax.set_title(metric_label(m), fontsize=8.5)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    h, lab = axes.flat[0].get_legend_handles_labels()
    if h:
        fig.legend(h, lab, loc="outside upper right", ncol=3, fontsize=7.5, frameon=False)
    fig.savefig(path, dpi=85)
    plt.close(fig)
