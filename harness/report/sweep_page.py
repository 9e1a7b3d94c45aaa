"""The sweep report: ``DIR/index.html`` and its PNGs (``DIR/report/``), from a sweep's results.

Written at the end of ``craneval sweep`` and rewritten by ``craneval report DIR``. The page is
self-contained (inline CSS, no script, no network) and holds:

* **each metric against each swept axis**, the mean with its **95 % confidence band**: Student's t
  interval of the mean, ``mean ± t(0.975, n-1) s / √n``, over the tasks at that axis value — the
  seeds and, where other axes vary too, their values (the axis's main effect). Axes with more than
  :data:`MAX_DISCRETE_VALUES` distinct values (random or Latin-hypercube samplers) are cut into
  :data:`N_BINS` quantile bins. A task without a value (no measurement) is left out of the mean and
  counted under the plot;
* **heat maps for pairs of axes**, one figure per headline metric, coloured around its tolerance;
* the **operating envelope in words**, per headline metric: the largest box of swept values —
  one cut per axis, found greedily — in which every condition (a point of the sweep, over its
  seeds) measured in every task and has the upper end of its 95 % interval within the tolerance.
  The cuts are where the metric crosses its tolerance;
* a **failure gallery** of the worst tasks: the stereo view and the sway frame re-sensed from the
  render cache (decided so: a sweep stores no images, and the cache holds the exact radiance), the
  module's estimate drawn over the truth, the sway series, and a one-line command that reproduces
  the task (a one-task sweep file written beside the page);
* a **trend** over earlier runs of the same sweep in the same results directory (sibling output
  directories of ``DIR`` whose plan names the same sweep and was created earlier), when there are
  any;
* the tasks that failed, with their errors.

Tolerances for the report are defined in one place, :data:`TOLERANCES` (operating limits, looser
than the gate's regression thresholds in the metric registry); the headline metrics are its keys.
"""
from __future__ import annotations

import html
import itertools
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Where the PNGs and the reproduction files go, beside DIR/index.html.
ASSET_DIR = "report"
PAGE = "index.html"
#: An axis with more distinct values than this is cut into quantile bins.
MAX_DISCRETE_VALUES = 8
N_BINS = 6
#: Up to this many pairs of axes get one heat-map figure each (a panel per metric); more get one
#: figure per metric (a panel per pair).
MAX_PAIR_FIGURES = 3
#: Tasks in the failure gallery.
GALLERY_SIZE = 6
#: Earlier runs shown in the trend, newest last.
MAX_TREND_RUNS = 30
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Tolerance:
    """An operating limit for the report: ``value`` in the metric's unit, and why this number."""

    value: float
    why: str


#: Operating tolerances of the headline metrics (the direction comes from the metric registry:
#: lower -> value <= tol, higher -> value >= tol, zero -> |value| <= tol). Change them here.
TOLERANCES: dict[str, Tolerance] = {
    "sway.rmse_deg": Tolerance(0.1, "issue 7's example limit for the anti-sway loop"),
    "sway.bias_deg": Tolerance(0.05, "half the RMSE limit: a bias the controller cannot average away"),
    "sway.p95_abs_deg": Tolerance(0.2, "twice the RMSE limit for the 5 % worst frames"),
    "sway.dropout_rate": Tolerance(0.05, "one frame in twenty may go unmeasured"),
    "sway.latency_median_ms": Tolerance(62.5, "one frame period of the paper's 16 Hz sway loop"),
    "marker.rms_rel_error_pct": Tolerance(1.0, "well inside the paper's 4.6 % RMS"),
    "marker.max_abs_rel_error_pct": Tolerance(2.0, "twice the RMS limit for the worst marker"),
    "marker.missing_count": Tolerance(0.0, "every marker found"),
    "marker.coverage_2sigma": Tolerance(0.8, "the stated 2σ must hold for most markers (Gaussian: 0.95)"),
    "depth.abs_rel": Tolerance(0.05, "5 % mean relative depth error over the workspace"),
    "disparity.bad_2px_pct[nonocc]": Tolerance(10.0, "Middlebury bad-2 on the visible pixels"),
    "heightmap.rmse_m": Tolerance(0.05, "one 5 cm height-map cell"),
}

_UNIT_SUFFIXES = (("_lux", "lx"), ("_mrad", "mrad"), ("_deg_s", "deg/s"), ("_deg", "deg"), ("_pct", "%"),
                  ("_ms", "ms"), ("_um", "µm"), ("_hz", "Hz"), ("_cd", "cd"), ("_lm", "lm"), ("_k", "K"),
                  ("_m", "m"), ("_s", "s"), ("_e", "e⁻"))


# ---------------------------------------------------------------------------------------------
# Reading the results


@dataclass
class Axis:
    """One swept key: its values per row, and how they are grouped."""

    key: str
    log: bool
    numeric: bool
    unit: str

    @property
    def name(self) -> str:
        """The key's last part in words, without its unit suffix: ``target illuminance``."""
        name = self.key.rsplit(".", 1)[-1]
        for suffix, unit in _UNIT_SUFFIXES:
            if name.endswith(suffix) and unit == self.unit:
                name = name[: -len(suffix)]
                break
        return name.replace("_", " ")

    @property
    def label(self) -> str:
        return self.name + (f" [{self.unit}]" if self.unit else "")


def _axis_unit(key: str) -> str:
    name = key.rsplit(".", 1)[-1]
    for suffix, unit in _UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ""


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _value_label(v) -> str:
    if _is_number(v):
        return f"{float(v):.4g}"
    if isinstance(v, (list, tuple)) and all(_is_number(x) for x in v):
        return "[" + ", ".join(f"{float(x):g}" for x in v) + "]"
    if isinstance(v, dict):  # a whole-table axis value, e.g. haze = {enabled = true, visibility_m = 30}
        return " ".join(f"{k}={_value_label(x)}" for k, x in v.items())
    if isinstance(v, bool):
        return "true" if v else "false"
    return json.dumps(v) if not isinstance(v, str) else v


@dataclass
class SweepData:
    """A sweep's output directory, read: plan, rows (every recorded task), axes and metric names."""

    root: Path
    plan: dict
    rows: list[dict]
    axes: list[Axis]
    metrics: list[str]

    @property
    def name(self) -> str:
        return self.plan.get("sweep", {}).get("name", "sweep")

    @property
    def ok_rows(self) -> list[dict]:
        return [r for r in self.rows if r.get("status") == "ok"]

    @property
    def headline(self) -> list[str]:
        have = set(self.metrics)
        return [m for m in TOLERANCES if m in have]


def _metric_order(names: set[str]) -> list[str]:
    from harness.metrics import METRICS, split_metric_name
    reg = list(METRICS)

    def rank(n):
        base, q = split_metric_name(n)
        return (reg.index(base) if base in reg else len(reg), base, q or "")
    return sorted(names, key=rank)


def read_sweep(root: str | Path) -> SweepData:
    from harness.sweep.results import ResultsStore
    store = ResultsStore.open(root)
    plan = store.plan
    rows = store.rows()
    axes = []
    for a in plan.get("sweep", {}).get("axes", []):
        key = a["key"]
        vals = [r.get(f"param.{key}") for r in rows]
        numeric = bool(vals) and all(_is_number(v) for v in vals)
        axes.append(Axis(key=key, log=bool(a.get("log")), numeric=numeric, unit=_axis_unit(key)))
    metrics = _metric_order({k[len("metric."):] for r in rows for k in r if k.startswith("metric.")})
    return SweepData(Path(root), plan, rows, axes, metrics)


def metric_info(name: str) -> tuple[str, str]:
    """(unit, better) from the registry; ("", "") for a metric it does not know (fake tasks)."""
    from harness.metrics import UnknownMetricError, get_metric
    try:
        m = get_metric(name)
    except UnknownMetricError:
        return "", ""
    return ("" if m.unit == "1" else m.unit), m.better


def value(row: dict, metric: str) -> float:
    v = row.get(f"metric.{metric}") if row.get("status") == "ok" else None
    return math.nan if v is None else float(v)


def within(metric: str, x: float) -> bool:
    """Whether ``x`` meets the metric's tolerance (False for NaN)."""
    tol = TOLERANCES[metric].value
    _, better = metric_info(metric)
    if not math.isfinite(x):
        return False
    if better == "higher":
        return x >= tol
    if better == "zero":
        return abs(x) <= tol
    return x <= tol


def tolerance_text(metric: str) -> str:
    unit, better = metric_info(metric)
    tol = TOLERANCES[metric].value
    op = "≥" if better == "higher" else "≤"
    who = f"|{metric}|" if better == "zero" else metric
    unit = "" if unit == "count" else unit
    return f"{who} {op} {tol:g}{' ' + unit if unit else ''}"


# ---------------------------------------------------------------------------------------------
# Statistics


@dataclass
class Stat:
    """Mean and 95 % t interval of the finite values in a group; ``n_nan``: tasks without a value."""

    n: int
    n_nan: int
    mean: float
    lo: float
    hi: float


def t_interval(values) -> Stat:
    from scipy.stats import t
    v = np.asarray(values, float)
    fin = v[np.isfinite(v)]
    n, n_nan = int(fin.size), int(v.size - fin.size)
    if n == 0:
        return Stat(0, n_nan, math.nan, math.nan, math.nan)
    m = float(fin.mean())
    if n == 1:
        return Stat(1, n_nan, m, math.nan, math.nan)
    half = float(t.ppf(0.5 + CONFIDENCE / 2, n - 1) * fin.std(ddof=1) / math.sqrt(n))
    return Stat(n, n_nan, m, m - half, m + half)


@dataclass
class Bin:
    """A group of rows along one axis: one value, or a quantile bin of a sampled axis."""

    label: str
    x: float | None            # position (numeric axes); None for categorical
    lo: object
    hi: object
    rows: list[dict] = field(default_factory=list)


def bins_of(data: SweepData, axis: Axis) -> list[Bin]:
    rows = data.rows
    vals = [r.get(f"param.{axis.key}") for r in rows]
    if not axis.numeric:
        out: dict[str, Bin] = {}
        for r, v in zip(rows, vals):
            lab = _value_label(v)
            out.setdefault(lab, Bin(lab, None, v, v)).rows.append(r)
        return list(out.values())
    x = np.array([float(v) for v in vals])
    distinct = np.unique(x)
    if distinct.size <= MAX_DISCRETE_VALUES:
        return [Bin(f"{d:.4g}", float(d), float(d), float(d), [r for r, xv in zip(rows, x) if xv == d])
                for d in distinct]
    edges = np.unique(np.quantile(x, np.linspace(0, 1, N_BINS + 1)))
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, edges.size - 2)
    out_b = []
    for b in range(edges.size - 1):
        members = [r for r, i in zip(rows, idx) if i == b]
        if members:
            xs = x[idx == b]
            out_b.append(Bin(f"{edges[b]:.3g}–{edges[b + 1]:.3g}", float(np.median(xs)), float(edges[b]),
                             float(edges[b + 1]), members))
    return out_b


@dataclass
class Point:
    """One condition of the sweep (its swept values) with all its tasks (the seeds)."""

    params: dict
    rows: list[dict]


def points_of(data: SweepData) -> list[Point]:
    out: dict[str, Point] = {}
    for r in data.rows:
        params = {a.key: r.get(f"param.{a.key}") for a in data.axes}
        k = json.dumps(params, sort_keys=True, default=str)
        out.setdefault(k, Point(params, [])).rows.append(r)
    return list(out.values())


def point_inside(point: Point, metric: str) -> bool:
    """Every task measured, and the far end of the 95 % interval of the mean within the tolerance."""
    vals = [value(r, metric) for r in point.rows]
    if not vals or not all(math.isfinite(v) for v in vals):
        return False
    _, better = metric_info(metric)
    s = t_interval([abs(v) for v in vals] if better == "zero" else vals)
    far = s.mean if s.n == 1 else (s.lo if better == "higher" else s.hi)
    return within(metric, far)


# ---------------------------------------------------------------------------------------------
# The operating envelope


@dataclass
class Envelope:
    metric: str
    text: str                  # the sentence
    inside: int                # conditions in the box that meet the tolerance
    in_box: int                # conditions in the box
    total: int                 # conditions in the sweep
    box: dict                  # axis key -> (lo, hi) or allowed categories


#: Keeping a condition that misses the tolerance in the envelope costs as much as dropping this
#: many that meet it: a box edge moves past a slice of the sweep when that slice mostly misses.
MISS_COST = 3.0


def _fmt_num(v) -> str:
    return _nice(float(v)) if _is_number(v) else _value_label(v)


def _nice(v: float) -> str:
    """Three significant digits without an exponent for hall-sized numbers (4010, 0.000315)."""
    return f"{v:.0f}" if 1000 <= abs(v) < 1e6 else f"{v:.3g}"


def _point_bins(data: SweepData, points: list[Point]) -> list[tuple[list, list[int]]]:
    """Per axis: its bins (values, or quantile bins of a sampled axis) and each point's bin index."""
    out = []
    for a in data.axes:
        bins = bins_of(data, a)
        idx = []
        for p in points:
            v = p.params[a.key]
            if not a.numeric:
                idx.append(next(i for i, b in enumerate(bins) if b.label == _value_label(v)))
                continue
            x = float(v)
            hit = [i for i, b in enumerate(bins) if b.lo <= x <= b.hi]
            idx.append(hit[-1])  # a value on a quantile edge belongs to the bin it starts (as in bins_of)
        out.append((bins, idx))
    return out


def envelope(data: SweepData, metric: str) -> Envelope:
    """The operating envelope of one metric: a box of swept values, one range (or set of
    categories) per axis, whose conditions meet the tolerance.

    Local search over slices of the sweep (an axis value, or a quantile bin of a sampled axis):
    starting from the whole sweep, set the one axis (to any range of its slices, or any set of its
    categories) that most increases ``kept conditions that meet it - MISS_COST x kept conditions
    that miss it`` (ties: the larger box); stop when no axis change does; "nowhere" when the best box
    scores 0 or less. On a grid this removes exactly the values where the metric fails; on a sampled design
    single stray conditions stay in the box and are counted in the sentence, instead of each
    cutting an axis of its own.
    """
    points = points_of(data)
    ok = np.array([point_inside(p, metric) for p in points], bool)
    per_axis = _point_bins(data, points)
    # the box: numeric axes as [first, last] bin index, categorical ones as a set of bin indices
    box: list = [(0, len(bins) - 1) if a.numeric else set(range(len(bins)))
                 for a, (bins, _) in zip(data.axes, per_axis)]
    idx = [np.array(ix, int) for _, ix in per_axis]

    def members(bx) -> np.ndarray:
        m = np.ones(len(points), bool)
        for a, lim, ix in zip(data.axes, bx, idx):
            m &= (ix >= lim[0]) & (ix <= lim[1]) if a.numeric else np.isin(ix, sorted(lim))
        return m

    def score(m) -> float:
        return float(ok[m].sum() - MISS_COST * (~ok[m]).sum())

    # every range of slices of each numeric axis, every non-empty set of each categorical one's values
    options = []
    for a, (bins, _) in zip(data.axes, per_axis):
        nb = len(bins)
        if a.numeric:
            options.append([(lo, hi) for lo in range(nb) for hi in range(lo, nb)])
        else:
            options.append([set(sub) for r in range(1, nb + 1) for sub in itertools.combinations(range(nb), r)])
    current = members(box)
    best = (score(current), int(current.sum()))
    while True:  # local search: set one axis to its best range given the others, while that helps
        top = None
        for k, opts in enumerate(options):
            for lim in opts:
                if lim == box[k]:
                    continue
                trial = list(box)
                trial[k] = lim
                m = members(trial)
                key = (score(m), int(m.sum()))  # ties: the larger box
                if key > best and (top is None or key > top[0]):
                    top = (key, k, lim)
        if top is None:
            break
        best, box[top[1]] = top[0], top[2]
        current = members(box)
    best = best[0]
    if best <= 0:  # no box holds more that meet it than the misses cost: "nowhere"
        current = np.zeros(len(points), bool)
    tol = tolerance_text(metric)
    n_box, n_ok_box = int(current.sum()), int(ok[current].sum())
    if n_box == 0 or n_ok_box == 0:
        best_i = _best_point(points, metric)
        where = ""
        if best_i is not None and data.axes:
            where = "; best condition: " + ", ".join(
                f"{k.rsplit('.', 1)[-1]} {_fmt_num(v)}" if isinstance(v, dict) else f"{k.rsplit('.', 1)[-1]}={_fmt_num(v)}"
                for k, v in points[best_i].params.items())
        text = f"{tol} nowhere in the sweep ({int(ok.sum())} of {len(points)} conditions meet it{where})"
        return Envelope(metric, text, 0, 0, len(points), {})
    clauses, out_box = [], {}
    for a, lim, (bins, _) in zip(data.axes, box, per_axis):
        if a.numeric:
            lo_b, hi_b = bins[lim[0]], bins[lim[1]]
            out_box[a.key] = (lo_b.lo, hi_b.hi)
            u = f" {a.unit}" if a.unit else ""
            cut_lo, cut_hi = lim[0] > 0, lim[1] < len(bins) - 1
            if cut_lo and cut_hi and lo_b is hi_b and lo_b.lo == lo_b.hi:
                clauses.append(f"{a.name} = {_nice(lo_b.lo)}{u}")
            elif cut_lo and cut_hi:
                clauses.append(f"{a.name} from {_nice(lo_b.lo)} to {_nice(hi_b.hi)}{u}")
            elif cut_lo:
                clauses.append(f"{a.name} ≥ {_nice(lo_b.lo)}{u}")
            elif cut_hi:
                clauses.append(f"{a.name} ≤ {_nice(hi_b.hi)}{u}")
        else:
            labs = [bins[i].label for i in sorted(lim)]
            out_box[a.key] = labs
            if len(lim) < len(bins):
                if len(labs) == 1:
                    clauses.append(f"{a.name} {labs[0]}" if "=" in labs[0] else f"{a.name} = {labs[0]}")
                else:
                    clauses.append(f"{a.name} in {{{'; '.join(labs)}}}")
    misses = n_box - n_ok_box
    if clauses:
        text = f"{tol} for " + " and ".join(clauses)
    else:
        text = f"{tol} everywhere in the sweep"
    if misses:
        text += f" (except {misses} of the {n_box} conditions there)"
    return Envelope(metric, text, n_ok_box, n_box, len(points), out_box)


def _best_point(points: list[Point], metric: str):
    _, better = metric_info(metric)
    best, best_v = None, math.inf
    for i, p in enumerate(points):
        vals = np.array([value(r, metric) for r in p.rows])
        if not vals.size or not np.isfinite(vals).any():
            continue
        v = float(np.nanmean(np.abs(vals) if better == "zero" else vals))
        v = -v if better == "higher" else v
        if v < best_v:
            best, best_v = i, v
    return best


# ---------------------------------------------------------------------------------------------
# Figures


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "-", text).strip("-").lower()


def _metric_label(metric: str) -> str:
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
        from matplotlib.ticker import LogLocator, NullFormatter, NullLocator, ScalarFormatter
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
    plt = _pyplot()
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
        ax.set_title(_metric_label(m), fontsize=8.5 if scatter else 7.5)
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
    """Colour map and norm: green within, red beyond the tolerance (diverging at it when inside the range)."""
    from matplotlib.colors import Normalize, TwoSlopeNorm
    plt = _pyplot()
    _, better = metric_info(metric)
    tol = TOLERANCES[metric].value if metric in TOLERANCES else None
    vals = [v for v in values if math.isfinite(v)]
    vmin, vmax = (min(vals), max(vals)) if vals else (0.0, 1.0)
    cmap = plt.get_cmap("RdYlGn" if better == "higher" else "RdYlGn_r" if tol is not None else "viridis")
    cmap = cmap.with_extremes(bad="#d0d0d0")
    if tol is not None and vmin < tol < vmax:
        return cmap, TwoSlopeNorm(vcenter=tol, vmin=vmin, vmax=vmax)
    lo, hi = (min(vmin, tol), max(vmax, tol)) if tol is not None else (vmin, vmax)
    return cmap, Normalize(lo, hi if hi > lo else lo + 1e-12)


def _tick(label: str) -> str:
    """A tick label of at most two short lines."""
    parts = label.split(" ")
    return "\n".join(parts[:2])[:28] if len(label) > 12 else label


def _short(b: Bin) -> str:
    """A compact tick for a heat map: a sampled bin by its median, a table value by its last key."""
    if b.x is not None and b.lo != b.hi:
        return _nice(b.x)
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
    plt = _pyplot()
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
        ax.set_title(_metric_label(m) + tol, fontsize=8)
    fig.savefig(path, dpi=85)
    plt.close(fig)


def plot_heatmaps(data: SweepData, metric: str, path: Path) -> None:
    """Every pair of axes for one metric (the lower triangle), one colour scale around its tolerance."""
    plt = _pyplot()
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
    fig.suptitle(f"{_metric_label(metric)}: mean per cell (grey: no value)", fontsize=10)
    fig.savefig(path, dpi=80)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# Failure gallery


@dataclass
class Case:
    row: dict
    bad: list[tuple[str, float]]     # (metric, value) out of tolerance, worst first
    score: float


def worst_cases(data: SweepData, n: int = GALLERY_SIZE) -> list[Case]:
    """The worst task of each of the worst conditions: ranked by how many headline metrics miss their
    tolerance, then by how far."""
    cases = []
    for r in data.rows:
        if r.get("status") != "ok":
            continue
        bad, worst = [], 0.0
        for m in data.headline:
            v = value(r, m)
            if within(m, v):
                continue
            tol = TOLERANCES[m].value
            _, better = metric_info(m)
            if not math.isfinite(v):
                ratio = math.inf
            elif better == "higher":
                ratio = (tol - v) / max(abs(tol), 1e-12) + 1
            else:
                ratio = (abs(v) if better == "zero" else v) / max(abs(tol), 1e-12)
            bad.append((m, v, ratio))
            worst = max(worst, min(ratio, 1e6))
        if bad:
            bad.sort(key=lambda e: -min(e[2], 1e6))
            cases.append(Case(r, [(m, v) for m, v, _ in bad], len(bad) + worst / (1 + worst)))
    cases.sort(key=lambda c: -c.score)
    # one task per condition: its seeds usually fail alike, and the gallery should show how they differ
    seen, out = set(), []
    for c in cases:
        key = json.dumps({k: v for k, v in c.row.items() if k.startswith("param.")}, sort_keys=True, default=str)
        if key not in seen:
            seen.add(key)
            out.append(c)
    return out[:n]


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return "nan" if math.isnan(f) else ("inf" if f > 0 else "-inf") if math.isinf(f) else repr(f)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def case_sweep_text(plan: dict, row: dict) -> str:
    """A one-task sweep file: the sweep's base and fixed keys, the task's swept values and seed."""
    sw = plan.get("sweep", {})
    base = sw.get("base", "")
    source = sw.get("source")
    if (base.endswith(".toml") or "/" in base) and source and not Path(base).is_absolute():
        base = str((Path(source).parent / base).resolve())
    fixed = dict(sw.get("set", {}))
    fixed.update({a["key"]: row.get(f"param.{a['key']}") for a in sw.get("axes", [])})
    fixed["seed"] = int(row["seed"])
    lines = [f"# Reproduces task {row['task_id']} of the sweep {sw.get('name', '?')!r}: its base, fixed keys,",
             "# swept values and seed. Run it with craneval sweep THIS_FILE --out DIR.",
             f"name = {json.dumps('case-' + row['task_id'])}", f"base = {json.dumps(base)}", "", "[set]"]
    lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in fixed.items()]
    return "\n".join(lines) + "\n"


def _experiment_of(plan: dict, row: dict):
    """The task's Experiment, rebuilt from its one-task sweep (None if that no longer resolves)."""
    import tomllib

    from harness.sweep.spec import sweep_from_mapping
    try:
        sweep = sweep_from_mapping(tomllib.loads(case_sweep_text(plan, row)))
    except Exception:  # a moved base file, a changed preset: the gallery then shows the series only
        return None
    t = sweep.tasks[0]
    return t.experiment if t.task_id == row["task_id"] else None


def _resense(exp, renders):
    """Re-run the task's modules on its cached renders: the stereo result and the sway readings."""
    from harness.experiment.calibration import stereo_calibration, sway_calibration
    from harness.experiment.modules import build_module
    from harness.experiment.pipeline import stereo_frames, sway_frames
    out = {}
    try:
        f1, f2 = stereo_frames(exp, renders)
        st = build_module(exp.modules.stereo, stereo_calibration(exp.scenario), mode=exp.modules.stereo_mode,
                          role="stereo")
        out["stereo_image"] = f1.image
        out["stereo"] = st.measure(f1, f2)
    except Exception as exc:  # the gallery must not fail the report
        out["stereo_error"] = f"{type(exc).__name__}: {exc}"
    try:
        frames = sway_frames(exp, renders)
        sw = build_module(exp.modules.sway, sway_calibration(exp.scenario), mode=exp.modules.sway_mode, role="sway")
        out["sway_frames"] = [f.image for f in frames]
        out["sway"] = [sw.measure(f) for f in frames]
    except Exception as exc:
        out["sway_error"] = f"{type(exc).__name__}: {exc}"
    return out


def _say(ax, text: str) -> None:
    """A panel that has no image: the reason, centred."""
    ax.text(0.5, 0.5, text, ha="center", va="center", wrap=True, fontsize=8, transform=ax.transAxes)


def _no_ticks(ax) -> None:
    ax.set_xticks([])
    ax.set_yticks([])


def _worst_frame(details: dict) -> int:
    est = np.asarray([math.nan if v is None else v for v in details.get("sway_est_deg", [])], float)
    true = np.asarray(details.get("sway_true_deg", []), float)
    if not est.size:
        return 0
    if np.isnan(est).any():
        return int(np.flatnonzero(np.isnan(est))[0])
    return int(np.argmax(np.abs(est - true)))


def plot_case(data: SweepData, case: Case, path: Path, *, cache) -> str:
    """The case's figure; returns a note on what it could show."""
    from harness.sweep.results import ResultsStore
    plt = _pyplot()
    row = case.row
    rec = ResultsStore(data.root).read(row["task_id"]) or {}
    details = rec.get("details", {}) or {}
    sway_d = details.get("sway", {}) or {}
    stereo_d = details.get("stereo", {}) or {}
    note = ""
    sensed = {}
    renders = None
    if cache is not None and row.get("render_key"):
        try:
            renders = cache.get(row["render_key"])
        except Exception:
            renders = None
    exp = _experiment_of(data.plan, row) if renders is not None else None
    if renders is None:
        note = "render not in the cache: images left out (the command below renders it again)"
    elif exp is None:
        note = "the sweep no longer resolves to this task: images left out"
    else:
        sensed = _resense(exp, renders)
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.6), layout="constrained",
                            gridspec_kw={"width_ratios": [1.25, 1.0, 1.35]})
    # stereo view with true (green) and estimated (red) marker centres
    ax = axs[0]
    if "stereo_image" in sensed:
        ax.imshow(sensed["stereo_image"], cmap="gray", interpolation="nearest")
        truth = renders.truth["stereo"]["markers"]
        for m in truth:
            c = m["centre_px"]
            ax.plot(c[0] - 0.5, c[1] - 0.5, "+", color="#2ecc71", ms=9, mew=1.5)
        res = sensed.get("stereo")
        if res:
            for e in res.markers:
                ax.plot(e.centre_px[0] - 0.5, e.centre_px[1] - 0.5, "x", color="#e74c3c", ms=7, mew=1.5)
        for m in stereo_d.get("markers", []):
            t = next((x for x in truth if x.get("id") == m.get("id")), None)
            if t is None:
                continue
            missing = "error_pct" not in m
            if missing:
                ax.plot(t["centre_px"][0] - 0.5, t["centre_px"][1] - 0.5, "o", ms=22, mfc="none", mec="#e74c3c",
                        mew=2)
            ax.annotate("missing" if missing else f"{m['error_pct']:+.2f} %", (t["centre_px"][0], t["centre_px"][1]),
                        xytext=(8, -14), textcoords="offset points", color="white", fontsize=7,
                        bbox=dict(boxstyle="round,pad=0.2", fc="#c0392b" if missing else "#1d2733", ec="none",
                                  alpha=0.8))
        ax.set_title("stereo view 1: + true marker centre, × estimate, range error", fontsize=8)
        if not res:
            ax.set_title(f"stereo view 1: no measurement ({getattr(res, 'reason', '?')})", fontsize=8)
    else:
        _say(ax, sensed.get("stereo_error", note or "no image"))
    _no_ticks(ax)
    # worst sway frame: true rope line (green) and the module's fitted line (red)
    ax = axs[1]
    k = _worst_frame(sway_d)
    if "sway_frames" in sensed and k < len(sensed["sway_frames"]):
        img = sensed["sway_frames"][k]
        ax.imshow(img, cmap="gray", interpolation="nearest")
        t = renders.truth["sway"]
        p0, p1 = np.asarray(t["pivot_px"][k]), np.asarray(t["end_px"][k])
        ax.plot([p0[0] - 0.5, p1[0] - 0.5], [p0[1] - 0.5, p1[1] - 0.5], "-", color="#2ecc71", lw=1.2,
                label="truth")
        r = sensed["sway"][k]
        h = img.shape[0]
        if r and getattr(r, "line", None) is not None:
            ln = r.line
            vs = np.array([0.0, float(h)])
            ax.plot([ln.u_at(v) - 0.5 for v in vs], vs - 0.5, "--", color="#e74c3c", lw=1.2, label="estimate")
            err = r.sway_deg - t["sway_x_deg"][k]
            ax.set_title(f"sway frame {k}: error {err:+.3f}°", fontsize=8)
        else:
            ax.set_title(f"sway frame {k}: no measurement ({getattr(r, 'reason', '?')})", fontsize=8)
        ax.set_xlim(0, img.shape[1])
        ax.set_ylim(h, 0)
        ax.legend(loc="lower right", fontsize=6.5)
    else:
        _say(ax, sensed.get("sway_error", note or "no image"))
    _no_ticks(ax)
    # the sway series over time
    ax = axs[2]
    ts = np.asarray(sway_d.get("timestamp_s", []), float)
    if ts.size:
        est = np.asarray([math.nan if v is None else v for v in sway_d.get("sway_est_deg", [])], float)
        true = np.asarray(sway_d.get("sway_true_deg", []), float)
        ax.plot(ts, true, "-", color="#2ecc71", lw=1.5, label="true")
        ax.plot(ts, est, "o", color="#e74c3c", ms=3, label="measured")
        drop = np.isnan(est)
        if drop.any():
            ax.plot(ts[drop], true[drop], "x", color="#7f8c8d", ms=5, label="no measurement")
        ax.axvline(ts[min(k, ts.size - 1)], color="#999", lw=0.8, ls=":")
        ax.set_xlabel("time [s]", fontsize=8)
        ax.set_ylabel("sway angle [deg]", fontsize=8)
        ax.legend(fontsize=6.5, loc="best")
        ax.grid(alpha=0.3)
        ax.set_title("sway: measured over true", fontsize=8)
    else:
        ax.axis("off")
    ax.tick_params(labelsize=7)
    fig.savefig(path, dpi=85)
    plt.close(fig)
    return note


# ---------------------------------------------------------------------------------------------
# Trend over earlier runs


def earlier_runs(data: SweepData) -> list[SweepData]:
    """Sibling output directories of the same sweep created before this one, oldest first."""
    here = data.root.resolve()
    mine = data.plan.get("created_at", "")
    out = []
    for p in sorted(here.parent.iterdir()) if here.parent.is_dir() else []:
        if p.resolve() == here or not (p / "plan.json").is_file():
            continue
        try:
            plan = json.loads((p / "plan.json").read_text())
        except (OSError, ValueError):
            continue
        if plan.get("sweep", {}).get("name") != data.name or not plan.get("created_at", "") < mine:
            continue
        try:
            out.append(read_sweep(p))
        except Exception:  # a broken sibling must not break this report
            continue
    out.sort(key=lambda d: d.plan.get("created_at", ""))
    return out[-MAX_TREND_RUNS:]


def plot_trend(runs: list[SweepData], metrics: list[str], path: Path) -> None:
    plt = _pyplot()
    ncols = 3
    nrows = max(1, math.ceil(len(metrics) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 2.5 * nrows), squeeze=False, layout="constrained")
    labels = [f"{d.plan.get('created_at', '')[:10]}\n{_commit_of(d)[:7]}" for d in runs]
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
        ax.fill_between(x, q1, q3, color="#1f6fb2", alpha=0.2, lw=0, label="quartiles over tasks")
        ax.plot(x, med, "o-", color="#1f6fb2", ms=4, label="median")
        if m in TOLERANCES:
            ax.axhline(TOLERANCES[m].value, color="#c0392b", ls="--", lw=1, label="tolerance")
        ax.set_xticks(x, labels, fontsize=6)
        ax.set_title(_metric_label(m), fontsize=8.5)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    h, lab = axes.flat[0].get_legend_handles_labels()
    if h:
        fig.legend(h, lab, loc="outside upper right", ncol=3, fontsize=7.5, frameon=False)
    fig.savefig(path, dpi=85)
    plt.close(fig)


def _commit_of(d: SweepData) -> str:
    for r in d.rows:
        if r.get("git_commit"):
            return r["git_commit"] + ("+" if r.get("git_dirty") else "")
    return "-"


# ---------------------------------------------------------------------------------------------
# The page

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#1d2733;background:#f6f7f9}
main{max-width:1180px;margin:0 auto;padding:24px 28px 60px;background:#fff;min-height:100vh}
h1{font-size:1.55em;margin:0 0 .2em}h2{font-size:1.2em;margin:2em 0 .6em;border-bottom:2px solid #e3e7ec;
padding-bottom:.25em}h3{font-size:1em;margin:1.4em 0 .4em}
p,li{line-height:1.45}.meta{color:#5a6673;font-size:.9em}
table{border-collapse:collapse;margin:.6em 0;font-size:.88em;width:100%}
th,td{border-bottom:1px solid #e3e7ec;padding:5px 8px;text-align:left;vertical-align:top}
th{background:#f0f3f6;font-weight:600}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.ok{color:#1e8449}.bad{color:#b03a2e}.warn{color:#a04000}
img{max-width:100%;height:auto;border:1px solid #e3e7ec;border-radius:4px;display:block;margin:.5em 0}
code{background:#f0f3f6;padding:1px 4px;border-radius:3px;font-size:.9em;word-break:break-all}
pre{background:#f0f3f6;padding:8px 10px;border-radius:4px;overflow-x:auto;font-size:.85em;white-space:pre-wrap;
word-break:break-all}
details{margin:.5em 0}summary{cursor:pointer;color:#1f6fb2}
nav a{margin-right:14px;color:#1f6fb2;text-decoration:none}nav{margin:.8em 0 0;font-size:.92em}
.case{border:1px solid #e3e7ec;border-radius:6px;padding:10px 14px;margin:14px 0}
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _num(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _img(src: str, alt: str, width: int | None = None) -> str:
    w = f' width="{width}"' if width else ""
    return f'<img src="{_e(src)}" alt="{_e(alt)}" loading="lazy"{w}>'


def _summary_table(data: SweepData) -> str:
    rows = [["metric", "tolerance", "tasks with a value", "median", "min", "max", "within tolerance"]]
    for m in data.headline:
        v = np.array([value(r, m) for r in data.rows])
        fin = v[np.isfinite(v)]
        n_in = sum(within(m, x) for x in v)
        rows.append([m, _e(tolerance_text(m).split(" ", 1)[1]), f"{fin.size} of {v.size}",
                     _num(float(np.median(fin))) if fin.size else "–", _num(float(fin.min())) if fin.size else "–",
                     _num(float(fin.max())) if fin.size else "–", f"{n_in} of {v.size}"])
    head = "".join(f"<th>{c}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(f'<td{" class=num" if 1 < i < 6 else ""}>{c if i else _e(c)}</td>'
                                    for i, c in enumerate(r)) + "</tr>" for r in rows[1:])
    return f"<table><tr>{head}</tr>{body}</table>"


def _cmd_path(p: Path) -> str:
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p.resolve())


def write_report(root: str | Path, *, cache=None) -> Path:
    """Write ``root/index.html`` and ``root/report/`` (atomically); returns the page's path."""
    from harness.io.atomic import atomic_directory, atomic_path
    data = read_sweep(root)
    root = data.root
    with atomic_directory(root / ASSET_DIR, overwrite=True) as assets:
        body = _build(data, assets, cache=cache)
    with atomic_path(root / PAGE) as tmp:
        tmp.write_text(body, encoding="utf-8")
    return root / PAGE


def _build(data: SweepData, assets: Path, *, cache) -> str:
    plan = data.plan
    sw = plan.get("sweep", {})
    n_plan = len(plan.get("tasks", []))
    ok = data.ok_rows
    failed = [r for r in data.rows if r.get("status") != "ok"]
    a = f"{ASSET_DIR}/"
    parts: list[str] = []
    commit = _commit_of(data)
    first = data.rows[0] if data.rows else {}
    versions = ", ".join(f"{k} {first.get(k + '_version')}" for k in ("craneval", "mitsuba", "drjit", "opencv", "numpy")
                         if first.get(k + "_version"))
    sampler = sw.get("sampler", {})
    parts.append(f"<h1>Sweep report: {_e(data.name)}</h1>")
    parts.append(
        f'<p class="meta">{_e(str(data.root))} · {n_plan} tasks planned, {len(ok)} ok, {len(failed)} failed, '
        f'{n_plan - len(data.rows)} not run · {sampler.get("kind", "grid")} sampler, '
        f'{sampler.get("seeds_per_point", 1)} seed(s) per point · created {_e(plan.get("created_at", "?"))} · '
        f'git {_e(commit)} · {_e(versions or "-")}</p>')
    nav = ["envelope", "axes", "heat maps" if len(data.axes) >= 2 else None, "gallery", "trend", "failed" if failed else None,
           "setup"]
    parts.append("<nav>" + "".join(f'<a href="#{_slug(n)}">{n}</a>' for n in nav if n) + "</nav>")

    # envelope
    parts.append('<h2 id="envelope">Operating envelope</h2>')
    head = data.headline
    if not head:
        parts.append("<p>None of the report's headline metrics is in these results (see "
                     "<code>harness.report.sweep_page.TOLERANCES</code>).</p>")
    else:
        envs = [envelope(data, m) for m in head]
        parts.append(
            "<p>Per headline metric, a box of swept values — one range per axis — whose conditions meet the "
            "tolerance: every task of the condition measured, and the upper end of the 95 % interval of its mean "
            "over the seeds is within the tolerance. The box's edges are where the metric crosses its tolerance "
            "(found by a local search over the axes' values or quantile bins; a condition that misses it inside the box "
            f"counts as much as {MISS_COST:g} that meet it outside, and the sentence says how many).</p><ul>")
        for env in envs:
            cls = "ok" if "everywhere" in env.text else ("bad" if "nowhere" in env.text else "")
            held = (f' <span class="meta">(the box holds {env.in_box} of the {env.total} conditions)</span>'
                    if env.in_box else "")
            parts.append(f'<li class="{cls}">{_e(env.text)}{held}</li>')
        parts.append("</ul>")
        parts.append(_summary_table(data))
        parts.append("<details><summary>Where the tolerances come from</summary><table><tr><th>metric</th>"
                     "<th>tolerance</th><th>why</th></tr>" + "".join(
                         f"<tr><td>{_e(m)}</td><td>{_e(tolerance_text(m))}</td><td>{_e(TOLERANCES[m].why)}</td></tr>"
                         for m in head) + "</table></details>")

    # axes
    parts.append('<h2 id="axes">Metrics against each swept axis</h2>')
    if not data.axes:
        parts.append("<p>This sweep has no axes (one condition).</p>")
    else:
        parts.append("<p>Mean over the tasks at each value (dots: single tasks) with the 95 % Student-t interval "
                     "of the mean, mean ± t(0.975, n−1)·s/√n, over the seeds — and over the other axes' values where "
                     "they vary too. Dashed red: the tolerance. Tasks without a value (no measurement) are counted "
                     "in the corner, not averaged.</p>")
        others = [m for m in data.metrics if m not in head]
        for i, axis in enumerate(data.axes):
            parts.append(f"<h3>{_e(axis.key)}</h3>")
            if head:
                name = f"axis-{i}-{_slug(axis.key)}.png"
                plot_axis(data, axis, head, assets / name, ncols=3, scatter=True)
                parts.append(_img(a + name, f"headline metrics against {axis.key}"))
            if others:
                name = f"axis-{i}-{_slug(axis.key)}-all.png"
                plot_axis(data, axis, others, assets / name, ncols=5, scatter=False, size=(2.6, 1.9), dpi=75)
                parts.append(f"<details><summary>every other metric against {_e(axis.key)} ({len(others)})</summary>"
                             + _img(a + name, f"every other metric against {axis.key}") + "</details>")

    # heat maps
    if len(data.axes) >= 2:
        parts.append('<h2 id="heat-maps">Heat maps for pairs of axes</h2>')
        parts.append("<p>Mean per cell over its tasks (|mean| for signed errors), coloured green within and red "
                     "beyond the tolerance; grey: no value.</p>")
        shown = head or data.metrics[:8]
        pairs = [(i, j) for i in range(len(data.axes)) for j in range(i + 1, len(data.axes))]
        if len(pairs) <= MAX_PAIR_FIGURES:  # few pairs: one figure per pair, a panel per metric
            for i, j in pairs:
                name = f"heat-{i}-{j}.png"
                plot_pair_heatmaps(data, i, j, shown, assets / name)
                parts.append(f"<h3>{_e(data.axes[j].key)} against {_e(data.axes[i].key)}</h3>"
                             + _img(a + name, f"heat maps over {data.axes[i].key} and {data.axes[j].key}"))
        else:  # many pairs: one figure per metric, a panel per pair
            for m in shown:
                name = f"heat-{_slug(m)}.png"
                plot_heatmaps(data, m, assets / name)
                parts.append(f"<h3>{_e(m)}</h3>" + _img(a + name, f"heat maps of {m}"))

    # gallery
    parts.append('<h2 id="gallery">Failure gallery</h2>')
    cases = worst_cases(data)
    if not cases:
        parts.append("<p>No task misses a tolerance.</p>" if head else "<p>No headline metrics to judge.</p>")
    else:
        parts.append(f"<p>The {len(cases)} worst conditions, each by its worst seed (most headline metrics beyond "
                     "tolerance, then by how far), re-sensed from the render cache. Each reproduces with its one-task "
                     "sweep file.</p>")
    for k, case in enumerate(cases):
        r = case.row
        params = ", ".join(f"{key.removeprefix('param.')}={_value_label(v)}" for key, v in r.items()
                           if key.startswith("param."))
        case_file = assets / f"case-{r['task_id']}.toml"
        case_file.write_text(case_sweep_text(plan, r))
        img = f"case-{r['task_id']}.png"
        try:
            note = plot_case(data, case, assets / img, cache=cache)
        except Exception as exc:  # one bad case must not cost the page
            note = f"figure failed: {type(exc).__name__}: {exc}"
            img = None
        final_case = data.root / ASSET_DIR / case_file.name
        cmd = f"craneval sweep {_cmd_path(final_case)} --out out/case-{r['task_id']}"
        bad = "; ".join(f"{m} = {_num(v) if math.isfinite(v) else 'no measurement'} "
                        f"(tolerance {tolerance_text(m).split(' ', 1)[1]})" for m, v in case.bad[:5])
        parts.append(f'<div class="case"><h3>{k + 1}. task {_e(r["task_id"])} · {_e(params or "nominal")}, '
                     f'seed {_e(r["seed"])}</h3><p class="bad">{_e(bad)}'
                     f'{" and " + str(len(case.bad) - 5) + " more" if len(case.bad) > 5 else ""}</p>'
                     + (_img(a + img, f"task {r['task_id']}: images and sway series") if img else "")
                     + (f'<p class="warn">{_e(note)}</p>' if note else "")
                     + f"<p>Reproduce: <code>{_e(cmd)}</code></p></div>")

    # trend
    parts.append('<h2 id="trend">Trend over earlier runs</h2>')
    runs = earlier_runs(data)
    if not runs:
        parts.append(f"<p>No earlier run of the sweep {_e(data.name)!s} beside this one in "
                     f"{_e(str(data.root.resolve().parent))}.</p>")
    else:
        series = runs + [data]
        metrics = head or data.metrics[:6]
        plot_trend(series, metrics, assets / "trend.png")
        parts.append(f"<p>{len(runs)} earlier run(s) of {_e(data.name)} in {_e(str(data.root.resolve().parent))}, "
                     "this one last: median and quartiles over each run's tasks.</p>" + _img(a + "trend.png", "trend"))
        parts.append("<table><tr><th>run</th><th>created</th><th>git</th><th>tasks ok / planned</th></tr>" + "".join(
            f"<tr><td>{_e(d.root.name)}</td><td>{_e(d.plan.get('created_at', ''))}</td><td>{_e(_commit_of(d))}</td>"
            f"<td class=num>{len(d.ok_rows)} / {len(d.plan.get('tasks', []))}</td></tr>" for d in series) + "</table>")

    # failures
    if failed:
        parts.append('<h2 id="failed">Failed tasks</h2><table><tr><th>task</th><th>values</th><th>seed</th>'
                     "<th>attempts</th><th>error</th></tr>")
        for r in failed[:50]:
            params = ", ".join(f"{key.removeprefix('param.')}={_value_label(v)}" for key, v in r.items()
                               if key.startswith("param."))
            parts.append(f"<tr><td>{_e(r['task_id'])}</td><td>{_e(params)}</td><td>{_e(r['seed'])}</td>"
                         f"<td class=num>{_e(r.get('attempts'))}</td><td>{_e(r.get('error') or '?')}</td></tr>")
        parts.append("</table>" + (f"<p>… and {len(failed) - 50} more.</p>" if len(failed) > 50 else ""))

    # set-up
    parts.append('<h2 id="setup">Set-up</h2>')
    parts.append(f"<p>Base <code>{_e(sw.get('base', '?'))}</code>, sweep file "
                 f"<code>{_e(sw.get('source') or '-')}</code>.</p>")
    fixed = sw.get("set", {})
    if fixed:
        parts.append("<table><tr><th>fixed key</th><th>value</th></tr>" + "".join(
            f"<tr><td>{_e(k)}</td><td>{_e(_value_label(v))}</td></tr>" for k, v in fixed.items()) + "</table>")
    if sw.get("axes"):
        parts.append("<table><tr><th>swept key</th><th>values</th></tr>" + "".join(
            f"<tr><td>{_e(ax['key'])}</td><td>{_e(_value_label(ax.get('values') or ax.get('range')))}"
            f"{' (log)' if ax.get('log') else ''}</td></tr>" for ax in sw["axes"]) + "</table>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{_e(data.name)} — "
            f"craneval sweep report</title><style>{_CSS}</style></head><body><main>\n" + "\n".join(parts)
            + "\n</main></body></html>\n")


def report_after_sweep(out_dir: str | Path, *, cache=None) -> None:
    """The sweep command's hook: write the report; a failure is a warning, never the sweep's exit code."""
    try:
        path = write_report(out_dir, cache=cache)
    except Exception as exc:  # the sweep's results are complete and safe; the page is a convenience
        print(f"craneval sweep: warning: report not written ({type(exc).__name__}: {exc}); "
              f"run craneval report {out_dir}", file=sys.stderr)
        return
    print(f"craneval sweep: report in {path}")


__all__ = ["TOLERANCES", "Tolerance", "read_sweep", "write_report", "report_after_sweep", "envelope", "t_interval",
           "worst_cases", "case_sweep_text", "earlier_runs", "SweepData", "Axis"]
