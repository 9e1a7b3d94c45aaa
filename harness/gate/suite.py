"""The gate suite: the real modules on ``scenes/sweeps/gate.toml``, grouped per condition for the gate.

``craneval gate --baseline reports/baseline.json`` runs the fixed suite ``scenes/sweeps/gate.toml``
(or reads a finished sweep with ``--from-results DIR``), groups the tasks per *condition* — a task's
specification without its seed — and compares each of :data:`GATE_METRICS` per condition with the
baseline through :func:`harness.gate.comparison.compare` (significance after Holm over the suite **and** a
change beyond the metric's threshold). Exit 1 on a worse or newly failing comparison, 2 on a usage
error or when not every comparison was made (:attr:`GateResult.exit_code`), 0 otherwise. ``--update-baseline`` runs the suite's conditions with
:data:`BASELINE_SEED_OFFSET`-based seeds instead (at least :data:`BASELINE_MIN_SEEDS`, and as many as
exact Mann–Whitney needs to reach Holm's α/m) and writes the baseline atomically.

What the gate compares (one place):

* :data:`GATE_METRICS`: a dozen headline metrics, not all fifty: every metric is a comparison and
  Holm's α/m shrinks with each.
* Conditions are named by their swept values (``lighting.flicker.modulation_depth=0.5, ...``) and
  identified by a hash of the resolved specification without seed and modules, plus the scene-code
  and renderer versions: a condition whose scene changed is *not comparable*, never silently
  compared.
* No measurement, per condition: the tasks that gave nothing at all (the task failed, the stereo
  module returned NoMeasurement, or every sway frame dropped out) out of its tasks. Per-frame
  dropouts and missing markers are metrics of their own (``sway.dropout_rate``,
  ``marker.missing_count``).
* :data:`RELATIVE_TOLERANCES`: wall-clock metrics (the sway latency) depend on the machine and its
  load: a run on a busy machine is "slower" with unchanged code (measured here: 0.56 ms baseline
  median on a quiet machine, 1.03 ms while a sweep ran beside the gate). So they are compared only
  with ``--timing``, only against a baseline made on the same host (``created_by`` holds
  ``user@host``), and with a threshold relative to the baseline's median instead of the registry's
  absolute one (5 ms suits full-size frames; the suite's small frames take under 1 ms). Use it on a
  quiet machine, or compare timings within one run as ``tests/harness/test_gate_power.py`` does.
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import importlib.metadata as md
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

import scenes
from harness import provenance
from harness.metrics import HEADLINE_METRICS

#: The fixed gate suite.
SUITE = Path(scenes.__file__).resolve().parent / "sweeps" / "gate.toml"
#: Baseline runs use seeds from here on, so that a gate run's seeds (the suite's, from 0) are fresh.
BASELINE_SEED_OFFSET = 1000
#: Fewest seeds per condition in a baseline (more when exact Mann-Whitney needs them).
BASELINE_MIN_SEEDS = 10
#: What the gate compares per condition: the headline metrics of both modules (the registry's list).
GATE_METRICS: tuple[str, ...] = HEADLINE_METRICS
#: Wall-clock metrics: name -> threshold as a share of the baseline's median (smallest over the
#: conditions). Compared only against a baseline from the same host.
RELATIVE_TOLERANCES: dict[str, float] = {"sway.latency_median_ms": 0.25}


# ---------------------------------------------------------------------------------------------
# Conditions and samples


@dataclass(frozen=True)
class GateRecord:
    """One task as the gate sees it: its condition, seed, scores, and whether it ran at all."""

    condition_id: str
    condition_hash: str
    seed: int
    ok: bool
    metrics: Mapping[str, float] = field(default_factory=dict)
    counts: Mapping[str, int] = field(default_factory=dict)


def _value_text(v) -> str:
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e15:
        return repr(v)
    return json.dumps(v) if isinstance(v, (list, dict, bool, str)) or v is None else repr(v)


def condition_id(params: Iterable[tuple[str, object]]) -> str:
    """A condition's name: its swept values, ``key=value`` joined by ", "; "nominal" without axes."""
    parts = [f"{k}={_value_text(v)}" for k, v in params if k != "seed"]
    return ", ".join(parts) or "nominal"


def condition_hash(exp, render_code: str | None = None) -> str:
    """sha256 of what a condition is: the resolved specification without name, seed and modules,
    with the render-code digest (``render_code``: the one that rendered the run, default this code's)
    and the renderer's versions (as the render cache keys them)."""
    from harness.provenance import render_code_digest
    d = exp.to_dict()
    for k in ("name", "seed", "modules"):
        d.pop(k, None)
    payload = {"spec": d, "render_code": render_code or render_code_digest(), "mitsuba": md.version("mitsuba"),
               "drjit": md.version("drjit")}
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    return hashlib.sha256(blob).hexdigest()


def module_identities(tasks) -> dict[str, str]:
    """role -> ``path[mode]`` of the modules under test, the same in every task (else a usage error),
    and ``"sway2d"`` -> the 2-axis sensor's."""
    from harness.errors import UsageError
    seen = {(t.experiment.modules.stereo, t.experiment.modules.stereo_mode,
             t.experiment.modules.sway, t.experiment.modules.sway_mode) for t in tasks}
    if len(seen) != 1:
        raise UsageError(f"the suite's tasks run {len(seen)} different module set-ups; the gate compares one")
    stereo, stereo_mode, sway, sway_mode = seen.pop()
    from harness.experiment.sway2d import SENSOR
    # the 2-axis sensor is the harness's own (not a module under test): its identity still keys its metrics
    return {"stereo": f"{stereo}[{stereo_mode}]", "sway": f"{sway}[{sway_mode}]", "sway2d": f"{SENSOR}[nominal]"}


def no_output(rec: GateRecord) -> bool:
    """The task gave nothing: it failed, the stereo module gave no measurement, or every sway frame dropped."""
    return (not rec.ok or rec.counts.get("stereo.no_measurement", 0) > 0
            or rec.metrics.get("sway.dropout_rate", 0.0) >= 1.0)


def samples_from_records(records: Iterable[GateRecord], *, modules: Mapping[str, str],
                         metrics: Iterable[str] = GATE_METRICS, commit: str = "", created_by: str | None = None,
                         render_code: str | None = None):
    """The gate's view of a run: per condition, per metric, one value per seed (seed order)."""
    from harness.errors import UsageError
    from harness.gate.comparison import NoMeasurementCount, Provenance, RunSamples
    metrics = tuple(metrics)
    by_cond: dict[str, list[GateRecord]] = {}
    hashes: dict[str, str] = {}
    for r in records:
        by_cond.setdefault(r.condition_id, []).append(r)
        if hashes.setdefault(r.condition_id, r.condition_hash) != r.condition_hash:
            raise UsageError(f"condition {r.condition_id!r} names two different specifications")
    samples, no_meas = {}, {}
    for cond, recs in by_cond.items():
        recs = sorted(recs, key=lambda r: r.seed)
        samples[cond] = {m: [float(r.metrics.get(m, math.nan)) if r.ok else math.nan for r in recs]
                         for m in metrics}
        no_meas[cond] = NoMeasurementCount(sum(no_output(r) for r in recs), len(recs))
    seeds = tuple(sorted({r.seed for recs in by_cond.values() for r in recs}))
    from harness.provenance import render_code_digest, user_at_host
    prov = Provenance.now(modules=dict(modules), scenarios=hashes, seeds=seeds, commit=commit,
                          created_by=created_by if created_by is not None else user_at_host(),
                          render_code=render_code or render_code_digest())
    return RunSamples(samples=samples, no_measurement=no_meas, provenance=prov)


def records_from_results(tasks, rows: list[dict], *, render_code: str | None = None) -> list[GateRecord]:
    """Gate records of a sweep's tasks from its result rows (tasks without a row are left out);
    ``render_code``: the digest of the code that rendered them (default: this code's)."""
    by_id = {r["task_id"]: r for r in rows}
    out = []
    for t in tasks:
        row = by_id.get(t.task_id)
        if row is None:
            continue
        metrics = {k[len("metric."):]: (math.nan if v is None else float(v)) for k, v in row.items()
                   if k.startswith("metric.")}
        counts = {k[len("count."):]: int(v) for k, v in row.items() if k.startswith("count.") and v is not None}
        out.append(GateRecord(condition_id(t.params), condition_hash(t.experiment, render_code), t.seed,
                              row.get("status") == "ok", metrics, counts))
    return out


def _baseline_host(baseline) -> str:
    who_ = baseline.provenance.created_by
    return who_.rsplit("@", 1)[1] if "@" in who_ else ""


def _without(run, names: set[str]):
    return dataclasses.replace(run, samples={c: {m: v for m, v in ms.items() if m not in names}
                                             for c, ms in run.samples.items()})


def gate_config_and_runs(baseline, candidate, *, timing: bool = True, host: str | None = None):
    """The GateConfig for this pair of runs, the runs as compared, and notes on what was left out.

    Wall-clock metrics (:data:`RELATIVE_TOLERANCES`) are compared only when ``timing`` is on and
    the baseline comes from ``host`` (default: this one); their threshold is the relative
    tolerance times the smallest baseline median over the conditions.
    """
    from harness.gate.comparison import GateConfig
    host = host if host is not None else provenance.host_name()
    notes: list[str] = []
    timed = set(RELATIVE_TOLERANCES)
    b_host = _baseline_host(baseline)
    if not timing:
        notes.append(f"wall-clock metrics left out: {', '.join(sorted(timed))} (--timing compares them against a "
                     f"baseline from this host; the machine's load then shows in them)")
    elif b_host != host:
        notes.append(f"wall-clock metrics left out: the baseline was timed on {b_host or 'an unnamed host'}, "
                     f"this run on {host}: {', '.join(sorted(timed))}")
        timing = False
    thresholds: dict[str, float] = {}
    if timing:
        for name, share in RELATIVE_TOLERANCES.items():
            meds = []
            for metrics in baseline.samples.values():
                vals = sorted(v for v in metrics.get(name, ()) if v is not None and math.isfinite(v))
                if vals:
                    n = len(vals)
                    meds.append(0.5 * (vals[(n - 1) // 2] + vals[n // 2]))
            if meds:
                thresholds[name] = share * min(meds)
                notes.append(f"{name}: threshold {thresholds[name]:.3g} = {share:.0%} of the smallest baseline "
                             f"median (same host {host}; wall clock, so the machine's load shows in it)")
    else:
        baseline, candidate = _without(baseline, timed), _without(candidate, timed)
    return GateConfig(thresholds=thresholds), baseline, candidate, notes


def judge(baseline, candidate, *, timing: bool = True, host: str | None = None):
    """compare() with the gate's configuration; the notes on what was left out join the result's."""
    from harness.gate.comparison import compare
    config, b, c, notes = gate_config_and_runs(baseline, candidate, timing=timing, host=host)
    result = compare(b, c, config=config)
    return dataclasses.replace(result, notes=tuple(notes) + result.notes)


# ---------------------------------------------------------------------------------------------
# Running the suite


def baseline_seed_count(n_fresh: int, n_conditions: int, n_metrics: int = len(GATE_METRICS)) -> int:
    """Seeds per condition for a baseline: enough for exact Mann-Whitney at Holm's α/m, at least the minimum."""
    from harness.gate.comparison import min_baseline_seeds
    return max(BASELINE_MIN_SEEDS, min_baseline_seeds(n_fresh, n_conditions * n_metrics))


def load_suite(path: str | Path, *, baseline: bool = False):
    """The suite as a Sweep; with ``baseline`` its conditions with the baseline's seeds instead."""
    from harness.sweep.spec import load_sweep, sweep_from_mapping
    from scenes.scenario import _read_toml
    path = Path(path)
    sweep = load_sweep(path)
    if not baseline:
        return sweep
    data = copy.deepcopy(_read_toml(path))
    n_fresh = sweep.spec.sampler.seeds_per_point
    set_table = data.setdefault("set", {})
    set_table.pop("seed", None)
    set_table["seed"] = BASELINE_SEED_OFFSET
    sampler = data.setdefault("sampler", {})
    sampler["seeds_per_point"] = baseline_seed_count(n_fresh, sweep.n_points)
    return sweep_from_mapping(data, source=str(path), base_dir=path.parent, name=path.stem)


def sweep_of_results(out_dir: str | Path):
    """A finished sweep's tasks, rebuilt from its plan and checked against the ids it recorded."""
    from harness.errors import UsageError
    from harness.sweep.results import ResultsStore
    from harness.sweep.spec import sweep_from_mapping
    from scenes.errors import ScenarioError
    store = ResultsStore.open(out_dir)
    spec = dict(store.plan["sweep"])
    source = spec.pop("source", None)
    spec["sampler"] = {k: v for k, v in spec.get("sampler", {}).items() if v is not None}
    base_dir = Path(source).parent if source else Path(".")
    try:
        sweep = sweep_from_mapping(spec, source=source, base_dir=base_dir)
    except ScenarioError as exc:
        raise UsageError(f"{out_dir}: its sweep no longer expands ({exc}); the gate cannot tell which "
                         f"conditions it measured") from None
    if [t.task_id for t in sweep.tasks] != store.task_ids:
        raise UsageError(f"{out_dir}: its sweep ({source or spec.get('base')}) now resolves to other specifications "
                         f"than the ones it ran (the base or preset changed since); run it again")
    return sweep, store.rows()


def run_suite(sweep, out_dir: Path, *, cache, workers: int | None = None, quiet: bool = False,
              task_fn=None) -> list[dict]:
    """Run every task of ``sweep`` into ``out_dir`` (resuming what is there) and return its rows."""
    from harness.cli.sweep import _progress
    from harness.sweep.executor import LocalExecutor, default_task, run_sweep
    from harness.sweep.results import ResultsStore
    update, close = _progress(f"gate {sweep.spec.name}") if not quiet else (None, lambda: None)
    try:
        run_sweep(sweep, out_dir, executor=LocalExecutor(workers), cache=cache, task_fn=task_fn or default_task,
                  resume=out_dir.exists(), progress=update)
    finally:
        close()
    return ResultsStore(out_dir).rows()


__all__ = ["SUITE", "GATE_METRICS", "RELATIVE_TOLERANCES", "BASELINE_SEED_OFFSET", "BASELINE_MIN_SEEDS",
           "GateRecord", "condition_id", "condition_hash", "module_identities", "no_output", "samples_from_records",
           "records_from_results", "gate_config_and_runs", "judge", "baseline_seed_count", "load_suite",
           "sweep_of_results", "run_suite"]
