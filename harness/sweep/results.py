"""The results store of a sweep: one record per task, written atomically as it completes, compiled
into one Parquet table with provenance; CSV export and the summary that ``craneval results`` prints.

Layout of a sweep's output directory::

    DIR/plan.json            the expanded sweep: its file, sampler seed and every task's id and values
    DIR/tasks/<task_id>.json one record per finished task (ok or failed), written with one rename
    DIR/results.parquet      every record as one row, in plan order (rebuilt from tasks/ at the end)

The per-task files are the durable store: a sweep killed at any moment leaves only whole records,
and a resumed sweep runs exactly the tasks without one. ``results.parquet`` is derived from them
and can always be rebuilt (:meth:`ResultsStore.compile`).

Row columns: ``task_id, spec_hash, render_key, sweep, point, replicate, seed``, the swept values
as ``param.<key>``, ``status`` (``ok`` / ``failed``), ``attempts, error``, the scores as
``metric.<name>`` (float; NaN = the module gave no measurement; null = the task failed),
``count.<name>``, ``time_ms.<name>``, ``wall_ms``, cache counters (``cache_hits, cache_misses,
renders, cache_corrupt``), and provenance: ``executor, worker, backend, craneval_version,
mitsuba_version, drjit_version, opencv_version, numpy_version, python_version, git_commit,
git_dirty, started_at, finished_at``.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from harness.errors import DatasetError, UsageError
from harness.io.atomic import _json_default, atomic_directory, atomic_path

#: Format of plan.json, the task records and the Parquet table (in its schema metadata).
#: 2: plan.json records the code that made the results (``code``: render-code digest, metric
#: versions); format 1 directories are read through :func:`upgrade_plan`.
RESULTS_FORMAT = 2
PLAN_FILE = "plan.json"
TASKS_DIR = "tasks"
PARQUET_FILE = "results.parquet"
STATUSES = ("ok", "failed")
_RECORD_SUFFIX = ".json"


@dataclass
class TaskResult:
    """What running one task gave: scores or the error, its cost, and where and with what it ran."""

    task_id: str
    status: str                                   # "ok" | "failed"
    attempts: int
    metrics: dict[str, float] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    timings_ms: dict[str, float] = field(default_factory=dict)
    error: str | None = None
    wall_ms: float = 0.0
    cache_hits: int = 0
    cache_misses: int = 0
    renders: int = 0
    cache_corrupt: int = 0
    worker: str = ""
    backend: str = "none"
    versions: dict[str, str] = field(default_factory=dict)
    started_at: str = ""
    finished_at: str = ""
    details: dict = field(default_factory=dict)   # kept in the task file, not in the table

    @property
    def ok(self) -> bool:
        return self.status == "ok"


# ---------------------------------------------------------------------------------------------
# Provenance

def code_identity() -> dict[str, object]:
    """What results record about the code that made them: the render-code digest and the metric
    definitions' versions (runs that differ in either are not one series)."""
    from harness.metrics import metric_versions
    from harness.provenance import render_code_digest
    return {"render_code": render_code_digest(), "metric_versions": dict(metric_versions())}


def upgrade_plan(plan: dict) -> dict:
    """A plan of an older format read as this one. Format 1 (before code identities) gets
    ``code = {"render_code": "", "metric_versions": {}}``: the code that made it is unrecorded, so
    the trend starts a new series after it and a resume refuses to add to it."""
    if isinstance(plan, dict) and plan.get("format") == 1:
        plan = {**plan, "format": 2, "code": {"render_code": "", "metric_versions": {}}, "upgraded_from": 1}
    return plan


# ---------------------------------------------------------------------------------------------
# The store

class ResultsStore:
    """A sweep's output directory: its plan, its per-task records, its compiled table."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.plan_path = self.root / PLAN_FILE
        self.tasks_dir = self.root / TASKS_DIR
        self.parquet_path = self.root / PARQUET_FILE
        self._plan: dict | None = None

    # -- creating and opening -------------------------------------------------------------------
    @classmethod
    def create(cls, root: str | Path, plan: dict) -> "ResultsStore":
        """Make the directory with its plan; it appears complete or not at all."""
        root = Path(root)
        if root.exists():
            raise UsageError(f"{root} already exists; pass --resume to continue that sweep, or choose "
                             f"a new --out")
        with atomic_directory(root) as tmp:
            (tmp / TASKS_DIR).mkdir()
            (tmp / PLAN_FILE).write_text(json.dumps(plan, indent=1, default=_json_default) + "\n")
        return cls(root)

    @classmethod
    def open(cls, root: str | Path) -> "ResultsStore":
        store = cls(root)
        if not store.root.is_dir():
            raise UsageError(f"{store.root}: no such directory")
        if not store.plan_path.is_file():
            raise DatasetError(f"{store.root} is not a sweep's output directory (no {PLAN_FILE})")
        fmt = store.plan.get("format")
        if fmt != RESULTS_FORMAT:
            raise DatasetError(f"{store.plan_path}: format {fmt!r}; this craneval reads formats 1 to {RESULTS_FORMAT}")
        store.tasks_dir.mkdir(exist_ok=True)
        return store

    @property
    def plan(self) -> dict:
        if self._plan is None:
            try:
                self._plan = upgrade_plan(json.loads(self.plan_path.read_text()))
            except (OSError, ValueError) as exc:
                raise DatasetError(f"{self.plan_path}: cannot read the plan ({exc})") from None
        return self._plan

    @property
    def task_ids(self) -> list[str]:
        return [t["task_id"] for t in self.plan["tasks"]]

    # -- records --------------------------------------------------------------------------------
    def record_path(self, task_id: str) -> Path:
        return self.tasks_dir / f"{task_id}{_RECORD_SUFFIX}"

    def write(self, result: TaskResult, *, provenance: dict) -> None:
        """Store one task's record (atomically: a reader sees the whole record or none)."""
        record = {"format": RESULTS_FORMAT, **dataclasses.asdict(result), "provenance": provenance}
        try:
            text = json.dumps(record, default=_json_default, allow_nan=True)
        except (TypeError, ValueError) as exc:
            # A module's free-form details must not cost the task its scores.
            record["details"] = {"unrecorded": f"details are not JSON-serialisable ({exc})"}
            text = json.dumps(record, default=_json_default, allow_nan=True)
        with atomic_path(self.record_path(result.task_id), suffix=".tmp") as tmp:
            tmp.write_text(text)

    def read(self, task_id: str) -> dict | None:
        try:
            return json.loads(self.record_path(task_id).read_text())
        except FileNotFoundError:
            return None
        except ValueError as exc:  # only a hand-edited file: writes are atomic
            raise DatasetError(f"{self.record_path(task_id)}: not a task record ({exc})") from None

    def completed(self) -> dict[str, str]:
        """task id -> status of every task of the plan that has a record."""
        planned = set(self.task_ids)
        out = {}
        for p in self.tasks_dir.glob(f"*{_RECORD_SUFFIX}"):
            tid = p.name[: -len(_RECORD_SUFFIX)]
            if tid in planned:
                rec = self.read(tid)
                if rec is not None:
                    out[tid] = rec.get("status", "failed")
        return out

    def remove_stale_temporaries(self) -> int:
        """Delete what writers killed mid-write left (``.<id>.json.*.tmp``); returns how many."""
        n = 0
        for p in self.tasks_dir.glob(".*.tmp"):
            p.unlink(missing_ok=True)
            n += 1
        return n

    # -- the table ------------------------------------------------------------------------------
    def rows(self) -> list[dict]:
        """One flat row per recorded task, in plan order."""
        rows = []
        sweep = self.plan.get("sweep", {}).get("name", "")
        for entry in self.plan["tasks"]:
            rec = self.read(entry["task_id"])
            if rec is not None:
                rows.append(flat_row(entry, rec, sweep=sweep))
        return rows

    def table(self):
        """The results as a pyarrow Table (from the records, which are always current)."""
        return rows_to_table(self.rows(), sweep=self.plan.get("sweep", {}).get("name", ""),
                             n_planned=len(self.plan["tasks"]))

    def compile(self):
        """Write ``results.parquet`` from the records (atomically) and return the table."""
        import pyarrow.parquet as pq
        table = self.table()
        with atomic_path(self.parquet_path, suffix=".tmp") as tmp:
            pq.write_table(table, tmp)
        return table

    def to_csv(self, path: str | Path) -> int:
        """Export the table as CSV (atomically); returns the number of rows."""
        import pyarrow.csv as pcsv
        table = self.table()
        with atomic_path(Path(path), suffix=".tmp") as tmp:
            pcsv.write_csv(_csv_safe(table), tmp)
        return table.num_rows


def flat_row(entry: dict, rec: dict, *, sweep: str = "") -> dict:
    """A task's plan entry and record as one flat row (see the module docstring for the columns)."""
    prov = rec.get("provenance", {})
    versions = rec.get("versions", {})
    row = {"task_id": entry["task_id"], "spec_hash": entry["spec_hash"], "render_key": entry["render_key"],
           "sweep": sweep, "point": entry["point"], "replicate": entry["replicate"], "seed": entry["seed"]}
    row.update({f"param.{k}": v for k, v in entry.get("params", {}).items()})
    row.update(status=rec["status"], attempts=rec["attempts"], error=rec.get("error"))
    row.update({f"metric.{k}": (float(v) if v is not None else math.nan) for k, v in rec.get("metrics", {}).items()})
    row.update({f"count.{k}": int(v) for k, v in rec.get("counts", {}).items()})
    row.update({f"time_ms.{k}": float(v) for k, v in rec.get("timings_ms", {}).items()})
    row.update(wall_ms=rec.get("wall_ms"), cache_hits=rec.get("cache_hits", 0),
               cache_misses=rec.get("cache_misses", 0), renders=rec.get("renders", 0),
               cache_corrupt=rec.get("cache_corrupt", 0), executor=prov.get("executor", ""),
               worker=rec.get("worker", ""), backend=rec.get("backend", ""))
    for name in ("craneval", "mitsuba", "drjit", "opencv", "numpy", "python"):
        row[f"{name}_version"] = versions.get(name, "")
    row.update(git_commit=prov.get("git_commit", ""), git_dirty=prov.get("git_dirty"),
               started_at=rec.get("started_at", ""), finished_at=rec.get("finished_at", ""))
    return row


def _column(name: str, values: list):
    import pyarrow as pa
    if name.startswith(("metric.", "time_ms.")) or name == "wall_ms":
        return pa.array([None if v is None else float(v) for v in values], type=pa.float64())
    if name.startswith("count."):
        return pa.array(values, type=pa.int64())
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types (a param of strings and numbers)
        return pa.array([None if v is None else json.dumps(v, default=_json_default) for v in values],
                        type=pa.string())


def rows_to_table(rows: list[dict], *, sweep: str = "", n_planned: int | None = None):
    """Rows (dicts, missing keys allowed) as a typed pyarrow Table with the results' metadata."""
    import pyarrow as pa
    names: list[str] = []
    for r in rows:
        for k in r:
            if k not in names:
                names.append(k)
    first_seen = {n: i for i, n in enumerate(names)}
    lead = ("task_id", "spec_hash", "render_key", "sweep", "point", "replicate", "seed")
    status = ("status", "attempts", "error")

    def rank(n: str):  # identity, params (axis order), status, scores (sorted), provenance
        if n in lead:
            return (0, lead.index(n), "")
        if n.startswith("param."):
            return (1, first_seen[n], "")
        if n in status:
            return (2, status.index(n), "")
        for i, prefix in enumerate(("metric.", "count.", "time_ms.")):
            if n.startswith(prefix):
                return (3 + i, 0, n)
        return (6, first_seen[n], "")
    names.sort(key=rank)
    cols = {n: _column(n, [r.get(n) for r in rows]) for n in names}
    table = pa.table(cols) if cols else pa.table({"task_id": pa.array([], pa.string())})
    meta = {"craneval.results_format": str(RESULTS_FORMAT), "craneval.sweep": sweep}
    if n_planned is not None:
        meta["craneval.n_planned"] = str(n_planned)
    return table.replace_schema_metadata(meta)


def _csv_safe(table):
    """CSV has no nested types: list columns become JSON text."""
    import pyarrow as pa
    cols = []
    for name, col in zip(table.column_names, table.columns):
        if pa.types.is_list(col.type) or pa.types.is_struct(col.type):
            col = pa.array([None if v is None else json.dumps(v) for v in col.to_pylist()], type=pa.string())
        cols.append(col)
    return pa.table(dict(zip(table.column_names, cols)))


def read_table(root: str | Path):
    """A sweep's results table: from its records (a partial sweep too)."""
    return ResultsStore.open(root).table()


# ---------------------------------------------------------------------------------------------
# Summary

def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        return f"{x:.4g}"
    return str(x)


def summary(root: str | Path, *, by: str | None = None, max_failures: int = 10) -> str:
    """The table ``craneval results DIR`` prints: status counts, provenance, per-metric statistics
    over the finished tasks (NaN = no measurement, counted apart), and the first failures."""
    import numpy as np
    store = ResultsStore.open(root)
    rows = store.rows()
    plan = store.plan
    n_plan = len(plan["tasks"])
    n_ok = sum(r["status"] == "ok" for r in rows)
    n_failed = sum(r["status"] == "failed" for r in rows)
    lines = [f"sweep {plan.get('sweep', {}).get('name', '?')!r}  ({store.root})",
             f"tasks {n_plan}: {n_ok} ok, {n_failed} failed, {n_plan - len(rows)} not run"
             + (f"  ({plan.get('n_duplicates')} duplicate points run once)" if plan.get("n_duplicates") else "")]
    if rows:
        renders = sum(r.get("renders") or 0 for r in rows)
        hits = sum(r.get("cache_hits") or 0 for r in rows)
        wall = sum(r.get("wall_ms") or 0.0 for r in rows) / 1e3
        lines.append(f"renders {renders}, cache hits {hits}, task time {wall:.1f} s")
        first = rows[0]
        git = first.get("git_commit") or "-"
        if first.get("git_dirty"):
            git += " (uncommitted changes)"
        kinds = sorted({r.get("executor", "") for r in rows} - {""})
        backends = sorted({r.get("backend", "") for r in rows} - {""})
        lines.append(f"craneval {first.get('craneval_version') or '-'}, mitsuba {first.get('mitsuba_version') or '-'}, "
                     f"drjit {first.get('drjit_version') or '-'}, opencv {first.get('opencv_version') or '-'}; "
                     f"git {git}; backend {', '.join(backends) or '-'}; executor {', '.join(kinds) or '-'}")
    metric_names = sorted({k for r in rows for k in r if k.startswith("metric.")})
    ok_rows = [r for r in rows if r["status"] == "ok"]
    if by is not None:
        col = f"param.{by}" if not by.startswith("param.") and by not in ("seed", "point") else by
        if rows and col not in rows[0]:
            known = sorted(k.removeprefix("param.") for k in rows[0] if k.startswith("param."))
            raise UsageError(f"--by {by!r}: not a swept key of this sweep; swept: {', '.join(known) or 'none'}")
        groups: dict[str, list[dict]] = {}
        for r in ok_rows:
            groups.setdefault(json.dumps(r.get(col), default=_json_default), []).append(r)
    else:
        col, groups = None, {"": ok_rows}
    if metric_names:
        head = f"{'metric':40s} {(by or '')[:16]:>16s} {'n':>5s} {'nan':>5s} {'mean':>10s} {'median':>10s} " \
               f"{'min':>10s} {'max':>10s}"
        lines += ["", head, "-" * len(head)]
        for m in metric_names:
            for g, members in groups.items():
                vals = np.array([r.get(m) if r.get(m) is not None else np.nan for r in members], float)
                fin = vals[np.isfinite(vals)]
                stats = ([float(fin.mean()), float(np.median(fin)), float(fin.min()), float(fin.max())]
                         if fin.size else [None] * 4)
                lines.append(f"{m.removeprefix('metric.'):40s} {g[:16]:>16s} {len(vals):5d} "
                             f"{int(np.isnan(vals).sum()):5d} " + " ".join(f"{_fmt(s):>10s}" for s in stats))
    failures = [r for r in rows if r["status"] == "failed"]
    if failures:
        lines += ["", f"failed tasks ({len(failures)}):"]
        for r in failures[:max_failures]:
            params = ", ".join(f"{k.removeprefix('param.')}={r[k]!r}" for k in r if k.startswith("param."))
            lines.append(f"  {r['task_id']} ({params + ', ' if params else ''}seed={r['seed']}), "
                         f"{r['attempts']} attempts: {r.get('error') or '?'}")
        if len(failures) > max_failures:
            lines.append(f"  ... and {len(failures) - max_failures} more (craneval results DIR --csv FILE)")
    return "\n".join(lines)


__all__ = ["TaskResult", "ResultsStore", "RESULTS_FORMAT", "code_identity", "upgrade_plan",
           "flat_row", "rows_to_table", "read_table", "summary"]
