"""Sweep files: a base experiment, fixed overrides and axes, expanded into validated, content-addressed tasks.

A sweep file (TOML)::

    name = "spp-vs-noise"            # optional; default: the file's stem
    task_timeout_s = 1800.0          # optional; a task still running after it is failed ("timed out")
    base = "paper-lab"               # a preset name, or a path to a scenario/experiment TOML
                                     # (relative to the sweep file)
    [set]                            # fixed overrides for every task (dotted keys)
    "render.spp" = 16

    [sampler]
    kind = "grid"                    # grid | random | lhs (Latin hypercube)
    n = 20                           # points, for random and lhs only
    seed = 0                         # the sampler's seed (random, lhs), recorded in the plan
    seeds_per_point = 3              # each point runs with scenario seeds seed + 0 .. k-1

    [[axes]]
    key = "stereo_sensor.read_noise_e"   # any dotted experiment key; array entries by index:
    values = [2.0, 12.0, 30.0]           # "lamps.0.intensity_cd"
    [[axes]]
    key = "render.spp"
    range = [4, 64]                  # inclusive; grid: `steps` points; random/lhs: sampled
    steps = 3
    log = true                       # geometric spacing / log-uniform draws (lo > 0)
    integer = true                   # round to integers (for integer keys)

Every expanded task is a complete :class:`~harness.experiment.spec.Experiment`, validated before
anything runs; its id is the hash of its resolved specification (the scenario name left out: it
is a label), so the same condition gets the same id in any sweep, and a resumed sweep recognises
what it has already done. Tasks whose resolved specifications are identical (a random sampler
that drew the same value of a discrete axis twice) are run once.

Problems are reported like a scenario's: every one at once, with its key path — sweep-file
structure, then the base with its fixed overrides, then each axis value on its own (so one bad
value is reported once, not once per grid point), then what only a combination breaks.
"""
from __future__ import annotations

import copy
import difflib
import hashlib
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from harness.experiment.spec import Experiment, experiment_from_mapping, render_key
from harness.sweep.samplers import (
    SAMPLERS,
    AxisSpec,
    SamplerSpec,
    from_unit,
    range_values_grid,
)
from scenes.errors import ScenarioError
from scenes.scenario import _read_toml, parse_override, preset_names, resolve_mapping

#: The largest sweep this expands; beyond it a typo in `steps` is likelier than intent.
MAX_TASKS = 100_000

#: A combination problem list longer than this is cut, with the number left out.
MAX_REPORTED_TASK_PROBLEMS = 20

#: A task still running after this long [s] is stopped and recorded as failed ("timed out after N s").
DEFAULT_TASK_TIMEOUT_S = 1800.0

_TOP_KEYS = ("name", "base", "set", "sampler", "axes", "task_timeout_s", "task")

#: What a sweep file's ``task`` may name: the task function each runs (``--task-fn`` overrides it).
#: By name, not by import path, so that a data file never picks code to import.
TASK_FUNCTIONS = {"default": "harness.sweep.executor:default_task", "map": "harness.mapping.sweep:map_task"}

_SAMPLER_KEYS = ("kind", "n", "seed", "seeds_per_point")

_AXIS_KEYS = ("key", "values", "range", "steps", "log", "integer")

_SEED_MAX = 2**31 - 1


@dataclass(frozen=True, kw_only=True)
class SweepSpec:
    """A parsed sweep file (structure checked; the experiments are checked by :func:`expand`)."""

    name: str
    base: str
    set: tuple[tuple[str, Any], ...]
    sampler: SamplerSpec
    axes: tuple[AxisSpec, ...]
    source: str | None = None
    task_timeout_s: float = DEFAULT_TASK_TIMEOUT_S
    task: str = "default"

    def to_dict(self) -> dict:
        return {"name": self.name, "base": self.base, "set": dict(self.set), "task_timeout_s": self.task_timeout_s,
                **({"task": self.task} if self.task != "default" else {}),
                "sampler": {"kind": self.sampler.kind, "n": self.sampler.n, "seed": self.sampler.seed,
                            "seeds_per_point": self.sampler.seeds_per_point},
                "axes": [{k: v for k, v in (("key", a.key), ("values", list(a.values) if a.values else None),
                                            ("range", list(a.range) if a.range else None), ("steps", a.steps),
                                            ("log", a.log), ("integer", a.integer)) if v is not None}
                         for a in self.axes],
                "source": self.source}


@dataclass(frozen=True)
class Task:
    """One run of the engine: a validated experiment, the point and seed it came from, and its id."""

    task_id: str                          # spec_hash[:16]: names the result file
    spec_hash: str                        # sha256 of the resolved specification
    render_key: str                       # content address of its renders (harness.experiment.spec)
    point: int                            # index of the sampled point
    replicate: int                        # 0 .. seeds_per_point - 1
    seed: int                             # the scenario seed it runs with
    params: tuple[tuple[str, Any], ...]   # the axis values of its point, in axis order
    experiment: Experiment

    @property
    def params_dict(self) -> dict[str, Any]:
        return dict(self.params)

    def describe(self) -> str:
        inner = ", ".join(f"{k}={v!r}" for k, v in self.params)
        return f"task {self.task_id} ({inner + ', ' if inner else ''}seed={self.seed})"

    def plan_entry(self) -> dict:
        return {"task_id": self.task_id, "spec_hash": self.spec_hash, "render_key": self.render_key,
                "point": self.point, "replicate": self.replicate, "seed": self.seed,
                "params": {k: v for k, v in self.params}}


@dataclass(frozen=True)
class Sweep:
    """A sweep file expanded: its specification and its validated tasks, in run order."""

    spec: SweepSpec
    tasks: tuple[Task, ...]
    n_points: int
    n_duplicates: int    # expanded tasks dropped because an earlier one had the same specification

    def plan(self) -> dict:
        """What the output directory records: the sweep, its seeds, and every task's id and values."""
        from harness.sweep.results import RESULTS_FORMAT
        return {"format": RESULTS_FORMAT, "sweep": self.spec.to_dict(), "n_points": self.n_points,
                "n_duplicates": self.n_duplicates, "tasks": [t.plan_entry() for t in self.tasks]}


def _unknown_keys(table: dict, known: tuple[str, ...], where: str, problems: list[str]) -> None:
    for k in table:
        if k not in known:
            close = difflib.get_close_matches(k, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            problems.append(f"{where}{k}: unknown key{hint}; known keys: {', '.join(known)}")


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _flatten(table: dict, prefix: str = "") -> list[tuple[str, Any]]:
    """``{"render": {"spp": 4}}`` and ``{"render.spp": 4}`` both become ``[("render.spp", 4)]``."""
    out = []
    for k, v in table.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.extend(_flatten(v, path + "."))
        else:
            out.append((path, v))
    return out


def _check_key(key, where: str, problems: list[str]) -> bool:
    if not isinstance(key, str) or not key or any(not p for p in key.split(".")):
        problems.append(f"{where}: {key!r} is not a dotted key such as 'render.spp'")
        return False
    return True


def _parse_sampler(data, problems: list[str]) -> SamplerSpec | None:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        problems.append(f"sampler: expected a table, got {type(data).__name__}")
        return None
    n0 = len(problems)
    _unknown_keys(data, _SAMPLER_KEYS, "sampler.", problems)
    kind = data.get("kind", "grid")
    if kind not in SAMPLERS:
        problems.append(f"sampler.kind: {kind!r} is not a sampler; expected one of "
                        + ", ".join(repr(k) for k in SAMPLERS))
    n = data.get("n")
    if kind in ("random", "lhs"):
        if n is None:
            problems.append(f"sampler.n: missing; a {kind} sampler needs the number of points")
        elif not _is_int(n) or n < 1:
            problems.append(f"sampler.n: got {n!r}; expected an integer >= 1")
    elif n is not None and kind == "grid":
        problems.append("sampler.n: only for random and lhs samplers (a grid has the product of its axes)")
    seed = data.get("seed", 0)
    if not _is_int(seed) or not 0 <= seed <= _SEED_MAX:
        problems.append(f"sampler.seed: got {seed!r}; expected an integer in 0..{_SEED_MAX}")
    k = data.get("seeds_per_point", 1)
    if not _is_int(k) or not 1 <= k <= 10_000:
        problems.append(f"sampler.seeds_per_point: got {k!r}; expected an integer in 1..10000")
    if len(problems) != n0:
        return None
    return SamplerSpec(kind=kind, n=n, seed=seed, seeds_per_point=k)


def _parse_axis(i: int, data, kind: str | None, problems: list[str]) -> AxisSpec | None:
    where = f"axes[{i}]"
    if not isinstance(data, dict):
        problems.append(f"{where}: expected a table with key and values (or range), got {type(data).__name__}")
        return None
    n0 = len(problems)
    _unknown_keys(data, _AXIS_KEYS, f"{where}.", problems)
    key = data.get("key")
    if key is None:
        problems.append(f"{where}.key: missing; expected a dotted key such as 'render.spp'")
    else:
        _check_key(key, f"{where}.key", problems)
    where = f"{where} ({key})" if isinstance(key, str) else where
    values, rng_ = data.get("values"), data.get("range")
    steps, log, integer = data.get("steps"), data.get("log", False), data.get("integer", False)
    for flag, v in (("log", log), ("integer", integer)):
        if not isinstance(v, bool):
            problems.append(f"{where}.{flag}: got {v!r}; expected true or false")
    if (values is None) == (rng_ is None):
        problems.append(f"{where}: give exactly one of values = [...] or range = [lo, hi]")
    elif values is not None:
        if not isinstance(values, list) or not values:
            problems.append(f"{where}.values: got {values!r}; expected a non-empty list")
        for extra, v in (("steps", steps), ("log", log or None), ("integer", integer or None)):
            if v is not None:
                problems.append(f"{where}.{extra}: only for a range axis")
    else:
        if (not isinstance(rng_, list) or len(rng_) != 2 or not all(_is_number(x) for x in rng_)):
            problems.append(f"{where}.range: got {rng_!r}; expected [lo, hi] (two numbers)")
        else:
            lo, hi = rng_
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
                problems.append(f"{where}.range: got {rng_!r}; expected finite lo < hi")
            elif log is True and lo <= 0:
                problems.append(f"{where}.range: a log axis needs lo > 0, got {lo!r}")
            elif integer is True and math.floor(hi) < math.ceil(lo):
                problems.append(f"{where}.range: no integer lies in {rng_!r}")
        if kind == "grid":
            if steps is None:
                problems.append(f"{where}.steps: missing; a grid over a range needs the number of points")
            elif not _is_int(steps) or steps < 1:
                problems.append(f"{where}.steps: got {steps!r}; expected an integer >= 1")
        elif steps is not None and kind in ("random", "lhs"):
            problems.append(f"{where}.steps: only for a grid; a {kind} sampler draws sampler.n values")
    if len(problems) != n0:
        return None
    return AxisSpec(key=key, values=tuple(values) if values is not None else None,
                    range=(rng_[0], rng_[1]) if rng_ is not None else None,
                    steps=steps, log=log, integer=integer)


def parse_sweep(data: dict, *, source: str | None = None, name: str | None = None,
                overrides: list[str] = ()) -> tuple[SweepSpec | None, list[str]]:
    """The sweep file's structure as a spec, and the problems found (the spec is None if any).

    ``overrides`` (``KEY=VALUE``, the command line's ``-s``) join the file's ``[set]``, after it.
    """
    problems: list[str] = []
    _unknown_keys(data, _TOP_KEYS, "", problems)
    base = data.get("base")
    if base is None:
        problems.append("base: missing; expected a preset name (" + ", ".join(preset_names())
                        + ") or the path of a scenario/experiment TOML")
    elif not isinstance(base, str) or not base:
        problems.append(f"base: got {base!r}; expected a preset name or a path")
    sweep_name = data.get("name", name or "sweep")
    if not isinstance(sweep_name, str) or not sweep_name:
        problems.append(f"name: got {sweep_name!r}; expected a non-empty string")
    timeout_s = data.get("task_timeout_s", DEFAULT_TASK_TIMEOUT_S)
    if not (_is_number(timeout_s) and math.isfinite(timeout_s) and timeout_s > 0):
        problems.append(f"task_timeout_s: got {timeout_s!r}; expected a positive number of seconds "
                        f"(default {DEFAULT_TASK_TIMEOUT_S:g})")
    task = data.get("task", "default")
    if task not in TASK_FUNCTIONS:
        problems.append(f"task: got {task!r}; expected one of {', '.join(map(repr, TASK_FUNCTIONS))}")
    set_table = data.get("set", {})
    fixed: list[tuple[str, Any]] = []
    if not isinstance(set_table, dict):
        problems.append(f"set: expected a table of dotted keys, got {type(set_table).__name__}")
    else:
        fixed = _flatten(set_table)
    for text in overrides:
        try:
            keys, value = parse_override(text)
        except ScenarioError as exc:
            problems.extend(f"-s {p}" for p in exc.problems)
            continue
        fixed.append((".".join(keys), value))
    for k, _ in fixed:
        _check_key(k, f"set.{k}", problems)
    sampler = _parse_sampler(data.get("sampler"), problems)
    raw_sampler = data.get("sampler", {})
    kind = sampler.kind if sampler else (raw_sampler.get("kind", "grid") if isinstance(raw_sampler, dict) else None)
    raw_axes = data.get("axes", [])
    axes: list[AxisSpec | None] = []
    if not isinstance(raw_axes, list):
        problems.append("axes: expected an array of tables ([[axes]] key = ..., values = [...])")
    else:
        axes = [_parse_axis(i, a, kind, problems) for i, a in enumerate(raw_axes)]
    keys = [a.key for a in axes if a is not None]
    for k in sorted({k for k in keys if keys.count(k) > 1}):
        problems.append(f"axes: {k!r} is swept by more than one axis")
    fixed_keys = {k for k, _ in fixed}
    for k in keys:
        if k in fixed_keys:
            problems.append(f"axes: {k!r} is both swept and fixed in [set] (or -s); keep one")
    if sampler and sampler.seeds_per_point > 1 and "seed" in keys:
        problems.append("axes: 'seed' is swept while sampler.seeds_per_point > 1; use one or the other")
    if problems:
        return None, problems
    return SweepSpec(name=sweep_name, base=base, set=tuple(fixed), sampler=sampler, axes=tuple(axes),
                     source=source, task_timeout_s=float(timeout_s), task=task), []


class _KeyPathError(ValueError):
    pass


def set_path(data: dict, key: str, value) -> None:
    """Set a dotted key in a nested mapping in place; a numeric part indexes an array of tables."""
    node: Any = data
    parts = key.split(".")
    for depth, k in enumerate(parts):
        last = depth == len(parts) - 1
        here = ".".join(parts[:depth]) or "the top level"
        if isinstance(node, list):
            if not k.isdigit():
                raise _KeyPathError(f"{key}: {here} is an array; address an entry by its index, e.g. "
                                    f"{'.'.join(parts[:depth] + ['0'] + parts[depth + 1:])}")
            i = int(k)
            if i >= len(node):
                raise _KeyPathError(f"{key}: {here} has {len(node)} entries (indices 0..{len(node) - 1})")
            if last:
                node[i] = copy.deepcopy(value)
            else:
                node = node[i]
            continue
        if not isinstance(node, dict):
            raise _KeyPathError(f"{key}: {here} is a value, not a table")
        if last:
            node[k] = copy.deepcopy(value)
        else:
            if not isinstance(node.get(k), (dict, list)):
                node[k] = {}
            node = node[k]


def spec_hash(exp: Experiment) -> str:
    """sha256 of an experiment's resolved specification (canonical JSON, the scenario name left out)."""
    d = exp.to_dict()
    d.pop("name", None)
    blob = json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    return hashlib.sha256(blob).hexdigest()


def _resolve_base(spec: SweepSpec, base_dir: Path) -> dict:
    if spec.base.endswith(".toml") or "/" in spec.base:
        path = Path(spec.base)
        if not path.is_absolute():
            path = base_dir / path
        try:
            data = _read_toml(path)
        except ScenarioError as exc:
            raise ScenarioError([f"base: {p}" for p in exc.problems]) from None
        return resolve_mapping(data, source=str(path), base_dir=path.resolve().parent)
    if spec.base not in preset_names():
        close = difflib.get_close_matches(spec.base, preset_names(), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ScenarioError(f"base: {spec.base!r} is neither a preset{hint} nor a .toml path; "
                            f"known presets: {', '.join(preset_names())}")
    return resolve_mapping({"preset": spec.base}, source=f"preset {spec.base}")


def _concerns(problem: str, key: str) -> bool:
    """Whether a problem message is the fault of ``key``'s value: about its own path or below it,
    or a parent of it that is unknown (``lighting.lamps[0].cct_k`` in a message is
    ``lighting.lamps.0.cct_k`` as a key). A parent's cross-field check is not: the other axes may
    make it pass."""
    head, _, rest = problem.partition(":")
    path = re.sub(r"\[(\d+)\]", r".\1", head.strip())
    return (path == key or path.startswith(key + ".")
            or (key.startswith(path + ".") and rest.lstrip().startswith("unknown key")))


def _values_to_check(axis: AxisSpec, sampler: SamplerSpec) -> list:
    """The values of an axis that can occur: all of a list or grid, the ends of a sampled range."""
    if axis.values is not None:
        return list(axis.values)
    if sampler.kind == "grid":
        return range_values_grid(axis)
    return from_unit(axis, np.array([0.0, 1.0 - 1e-12]))


def _axis_count(axis: AxisSpec) -> int:
    """Grid points an axis gives, from its specification alone (no value is made): its values, or
    its steps — for an integer range at most the integers it spans (rounding merges the rest)."""
    if axis.values is not None:
        return len(axis.values)
    if axis.integer:
        lo, hi = axis.range
        return min(axis.steps, math.floor(hi) - math.ceil(lo) + 3)  # +2: rounding may reach past either end
    return axis.steps


def task_count_problem(spec: SweepSpec) -> str | None:
    """Why the sweep is too large to expand (more than :data:`MAX_TASKS` tasks), or None.

    Pure arithmetic on the specification, so that ``steps = 1e9`` is refused at once instead of
    after making a billion values."""
    k = spec.sampler.seeds_per_point
    if spec.sampler.kind != "grid":
        n_points, how = spec.sampler.n, f"{spec.sampler.n} points (sampler.n)"
    else:
        counts = [_axis_count(a) for a in spec.axes]
        n_points = math.prod(counts)
        how = " x ".join(f"axes[{i}] ({a.key}): {c} {'values' if a.values is not None else 'steps'}"
                         for i, (a, c) in enumerate(zip(spec.axes, counts))) or "1 point"
        wide = [f"axes[{i}] ({a.key})" for i, a in enumerate(spec.axes) if a.steps is not None and a.steps > MAX_TASKS]
        if wide:
            how += f"; {', '.join(wide)} alone has more steps than a sweep may have tasks"
    if n_points * k <= MAX_TASKS:
        return None
    return (f"the sweep expands to {how} x {k} seeds = {n_points * k} tasks, more than the limit of "
            f"{MAX_TASKS} (harness.sweep.spec.MAX_TASKS); reduce the axes, steps, n or seeds_per_point")


def _build(mapping: dict, assignments: list[tuple[str, Any]]) -> tuple[Experiment | None, list[str]]:
    data = copy.deepcopy(mapping)
    try:
        for k, v in assignments:
            set_path(data, k, v)
    except _KeyPathError as exc:
        return None, [str(exc)]
    try:
        return experiment_from_mapping(data), []
    except ScenarioError as exc:
        return None, exc.problems


def expand(spec: SweepSpec, *, base_dir: str | Path = ".") -> Sweep:
    """Sample the points, attach the seeds, build and validate every task's experiment.

    Raises ScenarioError with every problem found (nothing is run or written by this function).
    A sweep of more than :data:`MAX_TASKS` tasks is refused first, before any value is made.
    """
    too_many = task_count_problem(spec)
    if too_many:  # before any value exists: a typo in `steps` must not fill the memory
        raise ScenarioError([too_many], source=spec.source)
    base = _resolve_base(spec, Path(base_dir))
    fixed = list(spec.set)
    base_exp, base_problems = _build(base, fixed)
    problems = [f"base {spec.base!r} with [set]: {p}" for p in base_problems]
    known = set(base_problems)
    # Each axis value alone, so that one bad value is one message, not one per grid point.
    for i, axis in enumerate(spec.axes):
        for v in _values_to_check(axis, spec.sampler):
            _, ps = _build(base, fixed + [(axis.key, v)])
            # Only what is the value's own fault: a cross-field check may fail against the base
            # and pass in the combinations that the other axes make.
            new = [p for p in ps if p not in known and _concerns(p, axis.key)]
            known.update(new)
            what = "value" if axis.values is not None else "range value"
            problems.extend(f"axes[{i}] ({axis.key}) {what} {v!r}: {p}" for p in new)
    k = spec.sampler.seeds_per_point
    if problems:  # combinations would only repeat these
        raise ScenarioError(problems, source=spec.source)
    points = SAMPLERS[spec.sampler.kind](spec.axes, spec.sampler)
    tasks: list[Task] = []
    seen: set[str] = set()
    n_dup = 0
    combo_problems: list[str] = []
    n_combo = 0
    for p_idx, values in enumerate(points):
        params = tuple((a.key, v) for a, v in zip(spec.axes, values))
        point_mapping = copy.deepcopy(base)
        for key, v in fixed + list(params):
            set_path(point_mapping, key, v)
        base_seed = point_mapping.get("seed", 0)
        for r in range(k):
            exp, ps = _build(point_mapping, [("seed", base_seed + r)] if k > 1 else [])
            if ps:
                n_combo += 1
                if len(combo_problems) < MAX_REPORTED_TASK_PROBLEMS:
                    label = ", ".join(f"{kk}={vv!r}" for kk, vv in params)
                    combo_problems.extend(f"point {p_idx} ({label}{', ' if label else ''}seed="
                                          f"{base_seed + r!r}): {p}" for p in ps)
                continue
            h = spec_hash(exp)
            if h in seen:
                n_dup += 1
                continue
            seen.add(h)
            tasks.append(Task(task_id=h[:16], spec_hash=h, render_key=render_key(exp), point=p_idx,
                              replicate=r, seed=exp.scenario.seed, params=params, experiment=exp))
    if combo_problems:
        if n_combo > MAX_REPORTED_TASK_PROBLEMS:
            combo_problems.append(f"... {n_combo} tasks in all have problems; the first "
                                  f"{MAX_REPORTED_TASK_PROBLEMS} are listed")
        raise ScenarioError(combo_problems, source=spec.source)
    return Sweep(spec=spec, tasks=tuple(tasks), n_points=len(points), n_duplicates=n_dup)


def sweep_from_mapping(data: dict, *, source: str | None = None, base_dir: str | Path = ".",
                       name: str | None = None, overrides: list[str] = ()) -> Sweep:
    """Parse, sample and validate a sweep given as a mapping; ScenarioError lists every problem."""
    if not isinstance(data, dict):
        raise ScenarioError(f"expected a table, got {type(data).__name__}", source=source)
    spec, problems = parse_sweep(data, source=source, name=name, overrides=overrides)
    if problems:
        raise ScenarioError(problems, source=source)
    try:
        return expand(spec, base_dir=base_dir)
    except ScenarioError as exc:
        raise ScenarioError(exc.problems, source=source) from None


def load_sweep(path: str | Path, *, overrides: list[str] = ()) -> Sweep:
    """Read a sweep file, expand it and validate every task. Writes nothing."""
    path = Path(path)
    return sweep_from_mapping(_read_toml(path), source=str(path), base_dir=path.parent, name=path.stem,
                              overrides=overrides)
