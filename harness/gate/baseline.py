"""The gate baseline's file format (``reports/baseline.json``): writing, reading and validating it."""
from __future__ import annotations

import json
import math
from pathlib import Path

from harness.errors import HarnessError
from harness.gate.comparison import (
    NoMeasurementCount,
    Provenance,
    RunSamples,
    as_floats,
    check_run,
)
from harness.io.atomic import write_json

#: Version of the baseline file layout this module reads and writes.
FORMAT_VERSION = 1

BASELINE_KIND = "craneval-gate-baseline"


class BaselineError(HarnessError):
    """A baseline file that cannot be read: missing, corrupt, an unknown format version, bad content."""


def baseline_to_dict(run: RunSamples) -> dict:
    """The baseline file's JSON object for ``run`` (NaN written as ``null``)."""
    pv = run.provenance
    conditions = {}
    for cond, metrics in run.samples.items():
        entry: dict = {"metrics": {name: [None if not math.isfinite(v) else v for v in as_floats(vals).tolist()]
                                   for name, vals in metrics.items()}}
        nm = run.no_measurement.get(cond)
        if nm is not None:
            entry["no_measurement"] = {"count": int(nm.count), "total": int(nm.total)}
        conditions[cond] = entry
    return {"format_version": FORMAT_VERSION, "kind": BASELINE_KIND,
            "provenance": {"created_by": pv.created_by, "created_at": pv.created_at, "commit": pv.commit,
                           "render_code": pv.render_code,
                           "seeds": [int(s) for s in pv.seeds], "metric_versions": dict(pv.metric_versions),
                           "modules": dict(pv.modules), "scenarios": dict(pv.scenarios)},
            "conditions": conditions}


def write_baseline(path: str | Path, run: RunSamples) -> None:
    """Write ``run`` as a baseline file, atomically (a killed writer never leaves half a file)."""
    check_run(run, "baseline")
    write_json(path, baseline_to_dict(run))


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def baseline_from_dict(data, *, source: str = "baseline") -> RunSamples:
    """Check a parsed baseline object and turn it into :class:`RunSamples`; every problem listed at once."""
    if not isinstance(data, dict):
        raise BaselineError(f"{source}: not a craneval baseline (top level is {type(data).__name__}, not an object)")
    version = data.get("format_version")
    if data.get("kind") != BASELINE_KIND:
        raise BaselineError(f"{source}: not a craneval baseline (kind {data.get('kind')!r}, "
                            f"expected {BASELINE_KIND!r})")
    if version != FORMAT_VERSION:
        raise BaselineError(f"{source}: baseline format_version {version!r} is not supported; this craneval "
                            f"reads version {FORMAT_VERSION} (regenerate it with --update-baseline)")
    problems: list[str] = []
    known = {"format_version", "kind", "provenance", "conditions"}
    problems += [f"unknown key {k!r} (known: {', '.join(sorted(known))})" for k in data if k not in known]
    pv = data.get("provenance")
    provenance = Provenance()
    if not isinstance(pv, dict):
        problems.append("provenance: missing or not an object")
    else:
        pknown = {"created_by", "created_at", "commit", "render_code", "seeds", "metric_versions", "modules", "scenarios"}
        problems += [f"provenance.{k}: unknown key (known: {', '.join(sorted(pknown))})" for k in pv if k not in pknown]
        for k in ("created_by", "created_at", "commit", "render_code"):
            if not isinstance(pv.get(k, ""), str):
                problems.append(f"provenance.{k}: must be a string")
        seeds = pv.get("seeds", [])
        if not (isinstance(seeds, list) and all(_is_int(s) for s in seeds)):
            problems.append("provenance.seeds: must be a list of integers")
            seeds = []
        mv = pv.get("metric_versions", {})
        if not (isinstance(mv, dict) and all(_is_int(v) for v in mv.values())):
            problems.append("provenance.metric_versions: must map metric names to integer versions")
            mv = {}
        maps = {}
        for k in ("modules", "scenarios"):
            v = pv.get(k, {})
            if not (isinstance(v, dict) and all(isinstance(x, str) for x in v.values())):
                problems.append(f"provenance.{k}: must map names to strings")
                v = {}
            maps[k] = v
        provenance = Provenance(metric_versions=mv, modules=maps["modules"], scenarios=maps["scenarios"],
                                seeds=tuple(seeds), created_by=str(pv.get("created_by", "")),
                                created_at=str(pv.get("created_at", "")), commit=str(pv.get("commit", "")),
                                render_code=str(pv.get("render_code", "")))
    conds = data.get("conditions")
    samples: dict = {}
    no_meas: dict = {}
    if not isinstance(conds, dict):
        problems.append("conditions: missing or not an object")
        conds = {}
    for cond, entry in conds.items():
        where = f"conditions.{cond}"
        if not isinstance(entry, dict):
            problems.append(f"{where}: not an object")
            continue
        problems += [f"{where}.{k}: unknown key (known: metrics, no_measurement)" for k in entry
                     if k not in ("metrics", "no_measurement")]
        metrics = entry.get("metrics", {})
        if not isinstance(metrics, dict):
            problems.append(f"{where}.metrics: not an object")
            metrics = {}
        samples[cond] = {}
        for name, vals in metrics.items():
            if not (isinstance(vals, list) and all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))
                                                   for v in vals)):
                problems.append(f"{where}.metrics.{name}: must be a list of numbers (null = no value)")
                continue
            samples[cond][name] = [math.nan if v is None else float(v) for v in vals]
        nm = entry.get("no_measurement")
        if nm is not None:
            if not (isinstance(nm, dict) and set(nm) == {"count", "total"} and _is_int(nm["count"])
                    and _is_int(nm["total"]) and 0 <= nm["count"] <= nm["total"]):
                problems.append(f"{where}.no_measurement: must be {{\"count\": c, \"total\": t}} with 0 <= c <= t")
            else:
                no_meas[cond] = NoMeasurementCount(nm["count"], nm["total"])
    if problems:
        head = f"{source}: " + (problems[0] if len(problems) == 1 else f"{len(problems)} problems:\n  ")
        raise BaselineError(head if len(problems) == 1 else head + "\n  ".join(problems))
    return RunSamples(samples=samples, no_measurement=no_meas, provenance=provenance)


def read_baseline(path: str | Path) -> RunSamples:
    """Read and check a baseline file; a missing, corrupt or unknown-version file is a :class:`BaselineError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise BaselineError(f"{path}: no baseline there; create one with --update-baseline") from None
    except (OSError, UnicodeDecodeError) as e:
        raise BaselineError(f"{path}: cannot read the baseline ({e})") from None
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as e:
        raise BaselineError(f"{path}: corrupt baseline, not valid JSON (line {e.lineno}, column {e.colno}: "
                            f"{e.msg})") from None
    except ValueError as e:
        raise BaselineError(f"{path}: corrupt baseline ({e})") from None
    return baseline_from_dict(data, source=str(path))


def _reject_constant(name: str):
    raise ValueError(f"{name} is not valid JSON; a seed without a value is written null")
