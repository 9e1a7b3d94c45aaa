"""The sweep engine's costs, measured with synthetic tasks of known cost instead of Mitsuba.

:class:`FakeTask` is a task function (``fn(exp, *, cache)``) that "renders" seeded arrays with a
fixed amount of CPU work (integer arithmetic: no sleeping, so a busy core really is busy and two
workers really compete for two cores) and "scores" them cheaply through fake modules under test
that follow the contract (:class:`FakeStereo`, :class:`FakeSway`). Its outputs depend only on the
experiment: the scenario seed and ``render.spp`` change the renders; ``stereo_sensor.read_noise_e``
and the modules change only the scores. The engine's tests use it too.

Series of :func:`run` (ms, one sample per repetition; ``TASKS`` tasks per sweep, each a fake
render of ``RENDER_UNITS`` work units and a scoring of ``EVALUATE_UNITS``):

* ``engine.render_per_task``        mean time of one fake render (the busy work alone) in a worker
* ``engine.cold.1worker``           wall time of a sweep with an empty render cache, 1 worker
* ``engine.overhead_per_task``      (that wall time - the tasks' own render and scoring time) /
                                    tasks: everything the engine adds — pool start, pickling, the
                                    cache's write and read-back, result records, Parquet
* ``engine.overhead_steady``        the same from the first task's start to the last one's end
                                    (the pool start left out): the cost per task of a long sweep
* ``engine.rescore.1worker``        the same sweep after a change to a module under test (new task
                                    ids, same renders: cache hits only), 1 worker
* ``engine.cold.2workers``          the cold sweep with 2 workers
* ``engine.ceiling.1proc``, ``engine.ceiling.2procs``
                                    the same busy work (``CEILING_TASKS`` renders' worth) in 1 and
                                    2 bare processes, no engine: what the cores give right now. On
                                    a shared machine the 2-worker speed-up is only meaningful next
                                    to this ceiling.

Run ``python -m harness.benchmarks.engine`` for the figures and their ratios.
"""
from __future__ import annotations

import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.experiment.pipeline import Outcome
from harness.seeds import rng

#: Iterations of the busy loop per work unit (about 1 ms of one core of the reference machine).
UNIT_ITERATIONS = 6_000
#: Tasks per benchmark sweep and the fake render's cost in units.
TASKS = 24
CEILING_TASKS = 8
RENDER_UNITS = 1000
EVALUATE_UNITS = 5
FAKE_MODULES = {"modules.stereo": "harness.benchmarks.engine:FakeStereo",
                "modules.sway": "harness.benchmarks.engine:FakeSway"}


def busy(units: int) -> int:
    """A fixed amount of pure-Python integer work (deterministic; returns a checksum)."""
    acc = 1
    for i in range(units * UNIT_ITERATIONS):
        acc = (acc * 1103515245 + i) & 0xFFFFFFFF
    return acc


@dataclass
class FakeRenders:
    """What the fake renderer makes (same fields as ``harness.experiment.pipeline.Renders``)."""

    arrays: dict
    truth: dict


# Fake tasks return the pipeline's own result type, so the engine handles them like real ones.
FakeOutcome = Outcome


class FakeStereo:
    """A contract-following stereo module: 'measures' a gain times the pair's mean."""

    gain = 1.0

    def __init__(self, calibration, mode: str = "refined"):
        self.mode = mode

    def measure(self, first, second):
        return self.gain * float(np.mean(first) - np.mean(second)) + (0.5 if self.mode == "paper" else 0.0)


class FakeStereoV2(FakeStereo):
    """The 'changed' module under test of the re-scoring benchmark."""

    gain = 2.0


class FakeSway:
    """A contract-following sway module: 'measures' the frame's spread."""

    def __init__(self, calibration, mode: str = "refined"):
        self.mode = mode

    def measure(self, frame):
        return float(np.std(frame))


def _lookup(d: dict, key: str):
    node = d
    for part in key.split("."):
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node


def fake_render(exp, *, units: int = 0, image_px: int = 32) -> FakeRenders:
    """Seeded arrays from the render-relevant part of the experiment, after ``units`` of work."""
    scn = exp.scenario
    work = busy(units)
    g = rng(scn.seed, "fake.render")
    radiance = g.random((2, image_px, image_px), dtype=np.float32) * np.float32(scn.render.spp / 16.0)
    return FakeRenders({"radiance": radiance}, {"seed": scn.seed, "spp": scn.render.spp, "work": work,
                                                "mean": float(radiance.mean())})


@dataclass(frozen=True)
class FakeTask:
    """A task function of known cost; see the module docstring.

    ``fail_if = (dotted key, value)``: always raises for experiments with that value.
    ``crash_if = (dotted key, value)``: kills its worker process (``os._exit``), as a segfault would.
    ``flaky_dir``: the first attempt of every task raises, the retry succeeds (a marker file per
    task in that directory remembers the first attempt across processes).
    """

    render_units: int = 0
    evaluate_units: int = 0
    fail_if: tuple | None = None
    crash_if: tuple | None = None
    flaky_dir: str | None = None
    image_px: int = 32

    uses_renderer = False  # no Mitsuba in the workers

    def __call__(self, exp, *, cache):
        from harness.experiment.modules import build_module
        from harness.experiment.spec import render_key
        spec = exp.to_dict()
        if self.fail_if is not None and _lookup(spec, self.fail_if[0]) == self.fail_if[1]:
            raise RuntimeError(f"fake failure for {self.fail_if[0]}={self.fail_if[1]!r}")
        if self.crash_if is not None and _lookup(spec, self.crash_if[0]) == self.crash_if[1]:
            os._exit(70)
        if self.flaky_dir is not None:
            from harness.sweep.spec import spec_hash
            marker = Path(self.flaky_dir) / spec_hash(exp)
            if not marker.exists():
                marker.write_text("first attempt failed\n")
                raise OSError("fake transient failure (first attempt)")
        spent = {"render": 0.0}

        def render():
            t = time.perf_counter()
            r = fake_render(exp, units=self.render_units, image_px=self.image_px)
            spent["render"] = (time.perf_counter() - t) * 1e3
            return r
        t0 = time.perf_counter()
        renders = cache.get_or_render(render_key(exp), render)
        t1 = time.perf_counter()
        busy(self.evaluate_units)
        noise_e = exp.stereo_sensor.read_noise_e
        g = rng(exp.scenario.seed, "fake.sense")
        dn = renders.arrays["radiance"] * 100.0 + g.normal(0.0, noise_e / 10.0, renders.arrays["radiance"].shape)
        stereo = build_module(exp.modules.stereo, None, mode=exp.modules.stereo_mode, role="stereo")
        sway = build_module(exp.modules.sway, None, mode=exp.modules.sway_mode, role="sway")
        metrics = {"fake.stereo": stereo.measure(dn[0], dn[1]), "fake.sway": sway.measure(dn[0]),
                   "fake.mean_dn": float(dn.mean()), "fake.no_measurement": math.nan}
        t2 = time.perf_counter()
        return FakeOutcome(metrics, {"fake.pixels": int(dn[0].size)},
                           {"fake.renders": (t1 - t0) * 1e3, "fake.render_only": spent["render"],
                            "fake.evaluate": (t2 - t1) * 1e3},
                           {"truth_mean": renders.truth["mean"], "pid": os.getpid(),
                            "renderer_threads": os.environ.get("CRANEVAL_THREADS")})


#: Ready-made task functions for the command line's ``--task-fn`` (tests).
fake_task = FakeTask()
slow_fake_task = FakeTask(render_units=150)


def _sweep(n: int, *, stereo: str = "harness.benchmarks.engine:FakeStereo"):
    from harness.sweep.spec import sweep_from_mapping
    return sweep_from_mapping({
        "name": "engine-bench", "base": "paper-lab",
        "set": {**FAKE_MODULES, "modules.stereo": stereo},
        "sampler": {"kind": "grid", "seeds_per_point": n},
        "axes": [],
    })


def _timed_sweep(sweep, out: Path, cache, workers: int, task_fn) -> tuple[float, list]:
    from harness.sweep.executor import LocalExecutor, run_sweep
    from harness.sweep.results import ResultsStore
    t0 = time.perf_counter()
    run_sweep(sweep, out, executor=LocalExecutor(workers), cache=cache, task_fn=task_fn)
    wall = time.perf_counter() - t0
    recs = [ResultsStore(out).read(t.task_id) for t in sweep.tasks]
    return wall * 1e3, recs


def _own_ms(rec: dict) -> float:
    t = rec["timings_ms"]
    return t["fake.render_only"] + t["fake.evaluate"]


def _span_ms(recs: list[dict]) -> float:
    from datetime import datetime
    start = min(datetime.fromisoformat(r["started_at"]) for r in recs)
    end = max(datetime.fromisoformat(r["finished_at"]) for r in recs)
    return (end - start).total_seconds() * 1e3


def _busy_task(units: int) -> int:
    return busy(units)


def _ceiling_ms(procs: int) -> float:
    import multiprocessing
    with multiprocessing.get_context("spawn").Pool(procs) as pool:
        pool.map(_busy_task, [1] * procs)  # started and warm before the clock runs
        t0 = time.perf_counter()
        pool.map(_busy_task, [RENDER_UNITS] * CEILING_TASKS, chunksize=1)
        return (time.perf_counter() - t0) * 1e3


def run(*, repeats: int) -> dict[str, list[float]]:
    from harness.io.cache import RenderCache
    task_fn = FakeTask(render_units=RENDER_UNITS, evaluate_units=EVALUATE_UNITS)
    first, changed = _sweep(TASKS), _sweep(TASKS, stereo="harness.benchmarks.engine:FakeStereoV2")
    out: dict[str, list[float]] = {k: [] for k in (
        "engine.render_per_task", "engine.cold.1worker", "engine.overhead_per_task", "engine.overhead_steady",
        "engine.rescore.1worker", "engine.cold.2workers", "engine.ceiling.1proc", "engine.ceiling.2procs")}
    for _ in range(repeats):
        root = Path(tempfile.mkdtemp(prefix="craneval-engine-bench-"))
        try:
            cache = RenderCache(root / "cache", renders_type=FakeRenders)
            wall, recs = _timed_sweep(first, root / "cold1", cache, 1, task_fn)
            own = sum(_own_ms(r) for r in recs)
            out["engine.cold.1worker"].append(wall)
            out["engine.render_per_task"].append(float(np.mean([r["timings_ms"]["fake.render_only"] for r in recs])))
            out["engine.overhead_per_task"].append((wall - own) / len(recs))
            out["engine.overhead_steady"].append((_span_ms(recs) - own) / len(recs))
            wall, _ = _timed_sweep(changed, root / "rescore1", cache, 1, task_fn)
            out["engine.rescore.1worker"].append(wall)
            cache2 = RenderCache(root / "cache2", renders_type=FakeRenders)
            wall, _ = _timed_sweep(first, root / "cold2", cache2, 2, task_fn)
            out["engine.cold.2workers"].append(wall)
            out["engine.ceiling.1proc"].append(_ceiling_ms(1))
            out["engine.ceiling.2procs"].append(_ceiling_ms(2))
        finally:
            shutil.rmtree(root, ignore_errors=True)
    return out


def main(repeats: int = 3) -> None:
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    series = run(repeats=repeats)
    load_after = os.getloadavg()
    med = {k: float(np.median(v)) for k, v in series.items()}
    for k, v in series.items():
        print(f"{k:28s} median {med[k]:9.1f} ms   samples {', '.join(f'{x:.1f}' for x in v)}")
    print(f"overhead per task / render time:  {100 * med['engine.overhead_per_task'] / med['engine.render_per_task']:.2f} % "
          f"(steady: {100 * med['engine.overhead_steady'] / med['engine.render_per_task']:.2f} %)")
    print(f"first run / re-score:             {med['engine.cold.1worker'] / med['engine.rescore.1worker']:.1f} x")
    print(f"speed-up of 2 workers over 1:     {med['engine.cold.1worker'] / med['engine.cold.2workers']:.2f} x "
          f"(bare processes right now: {med['engine.ceiling.1proc'] / med['engine.ceiling.2procs']:.2f} x)")
    print(f"machine: {os.cpu_count()} cores; load average (1 min) {load_before[0]:.2f} before, "
          f"{load_after[0]:.2f} after {time.perf_counter() - t0:.0f} s (other processes compete for the cores)")


if __name__ == "__main__":
    import sys
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
