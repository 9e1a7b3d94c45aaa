"""A sweep's results as the report reads them: axes, metrics and their tolerances, Student-t intervals
over the tasks at each value, bins for continuous axes, and the earlier runs of the same sweep."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness.metrics import HEADLINE_METRICS

#: An axis with more distinct values than this is cut into quantile bins.
MAX_DISCRETE_VALUES = 8

N_BINS = 6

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
    "sway.rmse_deg": Tolerance(0.1, "the example accuracy limit of an anti-sway loop"),
    "sway.bias_deg": Tolerance(0.05, "half the RMSE limit: a bias the controller cannot average away"),
    "sway.p95_abs_deg": Tolerance(0.2, "twice the RMSE limit for the 5 % worst frames"),
    "sway.max_abs_deg": Tolerance(0.3, "three times the RMSE limit for the worst frame"),
    "sway.dropout_rate": Tolerance(0.05, "one frame in twenty may go unmeasured"),
    "sway.latency_median_ms": Tolerance(62.5, "one frame period of the paper's 16 Hz sway loop"),
    "marker.range_error_mean_pct": Tolerance(0.5, "half the RMS limit: a bias every range carries"),
    "marker.range_abs_error_mean_pct": Tolerance(1.0, "the RMS limit, for the mean absolute error"),
    "marker.rms_rel_error_pct": Tolerance(1.0, "well inside the paper's 4.6 % RMS"),
    "marker.max_abs_rel_error_pct": Tolerance(2.0, "twice the RMS limit for the worst marker"),
    "marker.missing_count": Tolerance(0.0, "every marker found"),
    "marker.coverage_2sigma": Tolerance(0.8, "the stated 2σ must hold for most markers (Gaussian: 0.95)"),
    "depth.abs_rel": Tolerance(0.05, "5 % mean relative depth error over the workspace"),
    "disparity.bad_2px_pct[nonocc]": Tolerance(10.0, "Middlebury bad-2 on the visible pixels"),
    "heightmap.rmse_m": Tolerance(0.05, "one 5 cm height-map cell"),
    # the down-looking sensor's required bounds (SIMOCRANE CenSOR's 1 mm per m = 0.057 deg, 5x better)
    "sway2d.rmse_x_deg": Tolerance(0.01, "a fifth of an industrial sway sensor's 0.057 deg (1 mm per m)"),
    "sway2d.rmse_y_deg": Tolerance(0.01, "a fifth of an industrial sway sensor's 0.057 deg (1 mm per m)"),
    "sway2d.bias_x_deg": Tolerance(0.005, "half the RMSE limit: a bias the controller cannot average away"),
    "sway2d.bias_y_deg": Tolerance(0.005, "half the RMSE limit: a bias the controller cannot average away"),
    "sway2d.dropout_rate": Tolerance(0.01, "one frame in a hundred may go unmeasured"),
}

_UNIT_SUFFIXES = (("_lux", "lx"), ("_mrad", "mrad"), ("_deg_s", "deg/s"), ("_deg", "deg"), ("_pct", "%"),
                  ("_ms", "ms"), ("_um", "µm"), ("_hz", "Hz"), ("_cd", "cd"), ("_lm", "lm"), ("_k", "K"),
                  ("_m", "m"), ("_s", "s"), ("escape", "e⁻"))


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


def axis_unit(key: str) -> str:
    name = key.rsplit(".", 1)[-1]
    for suffix, unit in _UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ""


def is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def value_label(v) -> str:
    if is_number(v):
        return f"{float(v):.4g}"
    if isinstance(v, (list, tuple)) and all(is_number(x) for x in v):
        return "[" + ", ".join(f"{float(x):g}" for x in v) + "]"
    if isinstance(v, dict):  # a whole-table axis value, e.g. haze = {enabled = true, visibility_m = 30}
        return " ".join(f"{k}={value_label(x)}" for k, x in v.items())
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
        return [m for m in HEADLINE_METRICS if m in have]


def metric_order(names: set[str]) -> list[str]:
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
        numeric = bool(vals) and all(is_number(v) for v in vals)
        axes.append(Axis(key=key, log=bool(a.get("log")), numeric=numeric, unit=axis_unit(key)))
    metrics = metric_order({k[len("metric."):] for r in rows for k in r if k.startswith("metric.")})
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
            lab = value_label(v)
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


def commit_of(d: SweepData) -> str:
    for r in d.rows:
        if r.get("git_commit"):
            return r["git_commit"] + ("+" if r.get("git_dirty") else "")
    return "-"
