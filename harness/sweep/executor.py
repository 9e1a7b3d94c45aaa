"""Running a sweep: one task function, two executors, per-task atomic results, resume after a kill.

* :func:`run_task` runs one task with a task function (default: render through the cache, then
  sense and score), retries it once when it raises, and returns a :class:`TaskResult` — a task
  that fails twice is a failed result with its error, never an exception that stops the sweep.
* :class:`LocalExecutor`: a process pool sized to the machine; each worker's renderer threads are
  set so that workers x threads = cores (the worker initialiser calls
  ``harness.render.backend.mitsuba(threads=n)``).
* :class:`harness.sweep.dask_executor.DaskExecutor`: the same task function on a
  ``dask.distributed`` cluster (``--scheduler ADDRESS``); each worker process gives itself its
  share of its host's cores the same way before its first task.
* :func:`run_sweep`: validates modules and connects the executor before anything is written, then
  writes each result the moment it arrives (:class:`harness.sweep.results.ResultsStore`). A sweep killed
  with SIGKILL and run again with ``resume=True`` runs exactly the tasks without a record: nothing
  finished is lost, nothing is run twice.

Results are the same whatever the executor, worker count or completion order: every random draw
of a task comes from its scenario seed, and rows are kept in plan order.
"""
from __future__ import annotations

import collections
import fcntl
import importlib
import multiprocessing
import os
import pickle
import queue as queue_module
import signal
import threading
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator, Protocol

from harness.errors import RenderError, UsageError
from harness.experiment.spec import Experiment, render_key
from harness.io.cache import RenderCache
from harness.provenance import git_commit, now_iso, software_versions, worker_name
from harness.sweep.results import ResultsStore, TaskResult, code_identity
from harness.sweep.spec import Sweep, Task

#: Attempts per task: the first and one retry.
MAX_ATTEMPTS = 2
#: A worker process that dies (segfault, OOM kill) takes its in-flight tasks with it; each may be
#: re-run this often in a fresh pool before it is recorded as failed.
MAX_CRASHES = 2
#: Tasks queued per local worker: enough that no worker waits for the parent between tasks.
QUEUE_PER_WORKER = 2
#: How often [s] an orphaned local worker checks whether its parent is still alive.
_PARENT_POLL_S = 0.5
#: How often [s] the parent looks for tasks past their timeout (when one is set).
_TIMEOUT_POLL_S = 0.5


class TaskFunction(Protocol):
    """What an executor schedules: ``fn(experiment, *, cache) -> outcome`` with ``metrics``
    (dict of floats, NaN = no measurement), ``counts`` and ``timings_ms``; optionally ``details``.

    ``uses_renderer = True`` (an attribute) makes workers start Mitsuba with their thread share
    before the first task.
    """

    def __call__(self, exp: Experiment, *, cache: RenderCache): ...


def default_task(exp: Experiment, *, cache: RenderCache):
    """Render through the cache (each render key once), then sense, run the modules, score."""
    from harness.experiment.pipeline import evaluate
    from harness.render.renders import render_experiment, rendered_by
    t0 = time.perf_counter()
    renders = cache.get_or_render(render_key(exp), lambda: render_experiment(exp))
    t1 = time.perf_counter()
    outcome = evaluate(exp, renders)
    outcome.backend = rendered_by(renders) or "unrecorded"
    t2 = time.perf_counter()
    outcome.timings_ms = {**outcome.timings_ms, "engine.renders": (t1 - t0) * 1e3,
                          "engine.evaluate": (t2 - t1) * 1e3}
    return outcome


default_task.uses_renderer = True


def callable_path(fn) -> str:
    """``module:qualname`` of a task function (recorded in the plan; resume checks it)."""
    mod = getattr(fn, "__module__", None) or type(fn).__module__
    name = getattr(fn, "__qualname__", None)
    if name is None:  # an instance: find the module attribute that is this object
        module = importlib.import_module(mod)
        name = next((k for k, v in vars(module).items() if v is fn), type(fn).__qualname__)
    return f"{mod}:{name}"


def load_task_function(path: str) -> Callable:
    """The task function at ``module:name`` (the command line's ``--task-fn``)."""
    mod, sep, name = path.partition(":")
    if not sep or not mod or not name:
        raise UsageError(f"--task-fn {path!r}: expected module:function")
    try:
        obj = importlib.import_module(mod)
        for part in name.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise UsageError(f"--task-fn {path!r}: cannot load it ({exc})") from None
    if not callable(obj):
        raise UsageError(f"--task-fn {path!r} is not callable")
    return obj


def _error_text(exc: BaseException) -> str:
    """``Type: message (at file:line in function)`` — one line that says where it broke."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno} in {tb[-1].name})" if tb else ""
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[0] if msg else ''}{where}"


def _backend_variant() -> str:
    from harness.render import backend
    return backend._STATE.get("variant", "none")


def run_task(task: Task, *, cache: RenderCache, task_fn: Callable = default_task) -> TaskResult:
    """Run one task (retried once if it raises) and report scores or the error, with its cost."""
    started = now_iso()
    t0 = time.perf_counter()
    before = cache.stats.copy()
    error, outcome, attempts, tb = None, None, 0, None
    rendered_with = None
    for attempts in range(1, MAX_ATTEMPTS + 1):
        try:
            outcome = task_fn(task.experiment, cache=cache)
            metrics = {str(k): float(v) for k, v in outcome.metrics.items()}
            counts = {str(k): int(v) for k, v in getattr(outcome, "counts", {}).items()}
            timings = {str(k): float(v) for k, v in getattr(outcome, "timings_ms", {}).items()}
            details = getattr(outcome, "details", {}) or {}
            rendered_with = getattr(outcome, "backend", None)
            error = None
            break
        except Exception as exc:  # the task's failure is data; KeyboardInterrupt still stops
            error = _error_text(exc)
            tb = traceback.format_exc(limit=-8)
    delta = cache.stats - before
    common = dict(task_id=task.task_id, attempts=attempts, wall_ms=(time.perf_counter() - t0) * 1e3,
                  cache_hits=delta.hits, cache_misses=delta.misses, renders=delta.renders,
                  cache_corrupt=delta.corrupt, worker=worker_name(), backend=rendered_with or _backend_variant(),
                  versions=software_versions(), started_at=started, finished_at=now_iso())
    if error is not None:
        return TaskResult(status="failed", error=error, details={"traceback": tb}, **common)
    return TaskResult(status="ok", metrics=metrics, counts=counts, timings_ms=timings, details=details,
                      **common)


def _timed_out(task: Task, timeout_s: float, worker: str = "") -> TaskResult:
    return TaskResult(task_id=task.task_id, status="failed", attempts=1, error=f"timed out after {timeout_s:g} s",
                      wall_ms=timeout_s * 1e3, started_at=now_iso(), finished_at=now_iso(), worker=worker,
                      versions=software_versions())


def _crashed(task: Task, why: str, crashes: int) -> TaskResult:
    return TaskResult(task_id=task.task_id, status="failed", attempts=crashes,
                      error=f"worker process died: {why}", started_at=now_iso(), finished_at=now_iso(),
                      worker="", versions=software_versions())


def available_cores() -> int:
    """Cores this process may use (the affinity mask: what a container or taskset allows)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def schedule_order(tasks: Iterable[Task]) -> list[Task]:
    """Run order: the first task of every render key before the second of any, so that parallel
    workers render different scenes instead of waiting on one another's render of the same one."""
    rank: collections.Counter = collections.Counter()
    keyed = []
    for i, t in enumerate(tasks):
        keyed.append((rank[t.render_key], i, t))
        rank[t.render_key] += 1
    return [t for _, _, t in sorted(keyed, key=lambda e: (e[0], e[1]))]


# ---------------------------------------------------------------------------------------------
# Local process pool

def _watch_parent(ppid: int) -> None:
    # A worker whose sweep was SIGKILLed would otherwise wait for work forever.
    while True:
        time.sleep(_PARENT_POLL_S)
        if os.getppid() != ppid:
            os._exit(1)


#: In a local worker: the queue on which it announces (task id, pid, monotonic start) of each task.
_STARTS: dict = {}


def _pool_task(task: Task, *, cache: RenderCache, task_fn: Callable) -> TaskResult:
    """run_task in a local worker, after telling the parent that it started (for the timeout)."""
    queue = _STARTS.get("queue")
    if queue is not None:
        queue.put((task.task_id, os.getpid(), time.monotonic()))
    return run_task(task, cache=cache, task_fn=task_fn)


def _init_worker(threads: int, uses_renderer: bool, ppid: int, ready, starts=None) -> None:
    """Worker initialiser: thread share of every pool a task may use, renderer started early;
    counts itself in the shared ``ready`` counter when done, so that a pool that breaks is known
    to have broken in a task (not in start-up)."""
    _STARTS["queue"] = starts
    os.environ["CRANEVAL_THREADS"] = str(threads)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)
    threading.Thread(target=_watch_parent, args=(ppid,), daemon=True, name="craneval-parent-watch").start()
    if uses_renderer:
        from harness.render import backend
        backend.mitsuba(threads=threads)
        try:
            import cv2
            cv2.setNumThreads(threads)
        except ImportError:  # pragma: no cover - OpenCV is a dependency
            pass
    with ready.get_lock():
        ready.value += 1


class LocalExecutor:
    """A process pool on this machine: ``workers`` processes (default: one per core), each with
    ``cores // workers`` renderer threads."""

    kind = "local"

    def __init__(self, workers: int | None = None, *, cores: int | None = None, start_method: str = "spawn"):
        self.cores = cores or available_cores()
        if workers is not None and workers < 1:
            raise UsageError(f"--workers must be at least 1, got {workers}")
        self.workers = workers or self.cores
        self.threads_per_worker = max(1, self.cores // self.workers)
        # spawn: a fresh interpreter per worker, safe whatever threads or libraries the parent holds.
        self.start_method = start_method
        self.address = f"local:{self.workers}x{self.threads_per_worker}"

    def start(self) -> None:
        """Nothing to connect to; the pool starts with the first task."""

    def close(self) -> None:
        pass

    def _pool(self, uses_renderer: bool, ready, starts) -> ProcessPoolExecutor:
        ctx = multiprocessing.get_context(self.start_method)
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx, initializer=_init_worker,
                                   initargs=(self.threads_per_worker, uses_renderer, os.getpid(), ready, starts))

    def run(self, tasks: Iterable[Task], *, cache: RenderCache, task_fn: Callable,
            start_renderer: bool | None = None, timeout_s: float | None = None) -> Iterator[TaskResult]:
        """Results in completion order. ``start_renderer`` (default: the task function's
        ``uses_renderer``) starts Mitsuba in each worker's initialiser.

        A worker that dies takes the pool with it; which of the tasks in flight killed it is
        unknown, so each of them counts one crash and is re-run alone in a fresh pool: the one
        that crashes alone too is recorded as failed, the others finish normally.

        ``timeout_s``: a task still running that long after it started in its worker is recorded
        as failed ("timed out after N s") and its worker is killed; that breaks the pool, so the
        other tasks in flight are re-run in a fresh one (not counted as crashes).
        """
        if start_renderer is None:
            start_renderer = bool(getattr(task_fn, "uses_renderer", False))
        ready = multiprocessing.get_context(self.start_method).Value("i", 0)
        yield from self._run(collections.deque(tasks), cache, task_fn, ready, start_renderer, timeout_s)

    def _overdue(self, inflight: dict, starts, started: dict, timeout_s: float | None) -> tuple[dict, float | None]:
        """Drain the workers' start notices; kill the worker of each task past ``timeout_s``.
        Returns the killed tasks (task id -> Task) and how long to wait for the next deadline."""
        while True:
            try:
                tid, pid, t0 = starts.get_nowait()
            except queue_module.Empty:
                break
            started[tid] = (pid, t0)
        if timeout_s is None:
            return {}, None
        now = time.monotonic()
        killed, next_s = {}, _TIMEOUT_POLL_S
        for t in inflight.values():
            if t.task_id not in started:
                continue
            pid, t0 = started[t.task_id]
            left = t0 + timeout_s - now
            if left <= 0:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:  # it ended just now: the pool reports how
                    pass
                killed[t.task_id] = t
            else:
                next_s = min(next_s, left)
        return killed, next_s

    def _run(self, queue: collections.deque, cache: RenderCache, task_fn: Callable,
             ready, uses_renderer: bool, timeout_s: float | None) -> Iterator[TaskResult]:
        suspects: collections.deque = collections.deque()
        crashes: collections.Counter = collections.Counter()
        window = self.workers * QUEUE_PER_WORKER
        ctx = multiprocessing.get_context(self.start_method)
        while queue or suspects:
            starts = ctx.Queue()
            pool = self._pool(uses_renderer, ready, starts)
            inflight: dict = {}
            started: dict = {}
            timed_out: dict = {}
            broken = None
            poll_s = _TIMEOUT_POLL_S if timeout_s is not None else None
            try:
                while (queue or suspects or inflight) and broken is None:
                    if suspects:
                        if not inflight:
                            t = suspects.popleft()
                            inflight[pool.submit(_pool_task, t, cache=cache, task_fn=task_fn)] = t
                    elif not timed_out:  # a killed worker breaks the pool: submit nothing more to it
                        while queue and len(inflight) < window:
                            t = queue.popleft()
                            inflight[pool.submit(_pool_task, t, cache=cache, task_fn=task_fn)] = t
                    done, _ = wait(inflight, timeout=poll_s, return_when=FIRST_COMPLETED)
                    killed, poll_s = self._overdue(inflight, starts, started, timeout_s)
                    timed_out.update(killed)
                    for fut in done:
                        try:
                            result = fut.result()
                        except BrokenProcessPool as exc:
                            broken = exc
                            continue
                        except Exception as exc:  # the result could not come back (unpicklable)
                            result = _crashed(inflight[fut], "", 1)
                            result.error = f"the task's result could not be returned: {_error_text(exc)}"
                        del inflight[fut]
                        yield result
                if broken is not None and timed_out:
                    # We broke the pool: the overdue tasks failed, the others go again, untouched.
                    for fut, t in inflight.items():
                        if t.task_id in timed_out:
                            yield _timed_out(t, timeout_s)
                        else:
                            queue.appendleft(t)
                elif broken is not None:
                    if ready.value == 0:
                        # No worker ever got through start-up: no task is to blame, and every
                        # task would "fail" the same way. Stop the sweep instead.
                        raise RenderError(
                            f"the local worker processes die while starting ({broken}); see their "
                            f"error above. A script that calls run_sweep must guard it with "
                            f"`if __name__ == '__main__':` (workers are spawned); `craneval doctor` "
                            f"checks the renderer")
                    for fut, t in inflight.items():
                        crashes[t.task_id] += 1
                        if crashes[t.task_id] >= MAX_CRASHES:
                            yield _crashed(t, str(broken) or "BrokenProcessPool", crashes[t.task_id])
                        else:
                            suspects.append(t)
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
                starts.close()


class InlineExecutor:
    """Tasks one after another in the calling process: for debuggers, profilers and small tests.
    No crash isolation, and the renderer keeps the process's thread setting. No task timeout
    either: a task in the calling process cannot be stopped from outside, so ``timeout_s`` is
    ignored (use :class:`LocalExecutor` for untrusted or possibly hanging modules)."""

    kind = "inline"
    address = "this process"

    def start(self) -> None:
        pass

    def close(self) -> None:
        pass

    def run(self, tasks: Iterable[Task], *, cache: RenderCache, task_fn: Callable,
            start_renderer: bool | None = None, timeout_s: float | None = None) -> Iterator[TaskResult]:
        for t in tasks:
            yield run_task(t, cache=cache, task_fn=task_fn)


# ---------------------------------------------------------------------------------------------
# A whole sweep

@dataclass
class SweepReport:
    """What a sweep run did: counts, renders, wall time, where the results are."""

    out_dir: Path
    n_tasks: int
    n_already_done: int
    n_run: int
    n_ok: int
    n_failed: int
    renders: int
    cache_hits: int
    cache_corrupt: int
    wall_s: float
    executor: str

    def line(self) -> str:
        resumed = f", {self.n_already_done} done before" if self.n_already_done else ""
        return (f"{self.n_tasks} tasks{resumed}: ran {self.n_run} ({self.n_ok} ok, {self.n_failed} failed) "
                f"in {self.wall_s:.1f} s on {self.executor}; renders {self.renders}, cache hits {self.cache_hits}"
                + (f", corrupt cache entries re-rendered {self.cache_corrupt}" if self.cache_corrupt else ""))


def _check_resume(store: ResultsStore, plan: dict) -> None:
    old = store.plan
    old_ids, new_ids = [t["task_id"] for t in old["tasks"]], [t["task_id"] for t in plan["tasks"]]
    if old_ids != new_ids:
        differ = len(set(old_ids) ^ set(new_ids))
        raise UsageError(f"{store.root} holds a different sweep ({differ} task ids differ: the sweep file, "
                         f"its base or -s/--module changed); resume it with the same inputs or use a new --out")
    if old.get("code", {}).get("render_code") != plan["code"]["render_code"]:
        raise UsageError(f"{store.root} was rendered by other render code "
                         f"({old.get('code', {}).get('render_code') or 'unrecorded'}, this code: "
                         f"{plan['code']['render_code']}); its results and new ones would not be one series: "
                         f"use a new --out")
    if old.get("task_fn") != plan.get("task_fn"):
        raise UsageError(f"{store.root} was run with task function {old.get('task_fn')!r}, not "
                         f"{plan.get('task_fn')!r}; use a new --out")


def _lock_run(out_dir: Path):
    """Hold ``DIR/.lock`` for the run: two runs of one directory would run its tasks twice."""
    f = open(out_dir / ".lock", "a+b")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise UsageError(f"{out_dir} is being run by another craneval process; wait for it or stop it") from None
    return f


def run_sweep(sweep: Sweep, out_dir: str | Path, *, executor, cache: RenderCache,
              task_fn: Callable = default_task, resume: bool = False, retry_failed: bool = False,
              check_modules: bool = True, task_timeout_s: float | None = None,
              progress: Callable[[TaskResult | None, int, int], None] | None = None) -> SweepReport:
    """Run every task of ``sweep`` that has no record in ``out_dir`` yet; write each result at once.

    Before anything is written: the modules under test are loaded and checked, the task function
    is checked to be picklable (it travels to the workers), and the executor connects.
    ``progress(result, done, total)`` is called once with ``result=None`` at the start, then
    after each task. ``task_timeout_s`` (default: the sweep file's ``task_timeout_s``): a task
    running longer is recorded as failed, "timed out after N s" (not by :class:`InlineExecutor`).
    """
    from harness.experiment import modules
    out_dir = Path(out_dir)
    if check_modules:
        modules.check_modules(t.experiment.modules for t in sweep.tasks)
    try:
        pickle.dumps(task_fn)
    except Exception as exc:
        raise UsageError(f"the task function {task_fn!r} cannot be sent to workers ({exc}); "
                         f"define it at module level") from None
    plan = {**sweep.plan(), "task_fn": callable_path(task_fn), "created_at": now_iso(), "code": code_identity()}
    if out_dir.exists() and not resume:
        raise UsageError(f"{out_dir} already exists; pass --resume to continue that sweep, or choose a new --out")
    executor.start()
    lock = None
    try:
        if out_dir.exists():
            store = ResultsStore.open(out_dir)
            _check_resume(store, plan)
            lock = _lock_run(out_dir)
            store.remove_stale_temporaries()
        else:
            store = ResultsStore.create(out_dir, plan)
            lock = _lock_run(out_dir)
        done = store.completed()
        keep = {tid for tid, status in done.items() if status == "ok" or not retry_failed}
        todo = [t for t in sweep.tasks if t.task_id not in keep]
        commit, dirty = git_commit()
        provenance = {"executor": executor.kind, "executor_address": executor.address, "git_commit": commit,
                      "git_dirty": dirty, "sweep": sweep.spec.name}
        total = len(sweep.tasks)
        n_done = len(keep)
        if progress:
            progress(None, n_done, total)
        n_ok = n_failed = renders = hits = corrupt = 0
        t0 = time.perf_counter()
        try:
            # Re-scoring a sweep whose renders are all cached needs no renderer in the workers.
            start_renderer = bool(getattr(task_fn, "uses_renderer", False)) and \
                not all(cache.contains(t.render_key) for t in todo)
            timeout_s = task_timeout_s if task_timeout_s is not None else sweep.spec.task_timeout_s
            for result in executor.run(schedule_order(todo), cache=cache, task_fn=task_fn,
                                       start_renderer=start_renderer, timeout_s=timeout_s):
                store.write(result, provenance=provenance)
                n_done += 1
                n_ok += result.ok
                n_failed += not result.ok
                renders += result.renders
                hits += result.cache_hits
                corrupt += result.cache_corrupt
                if progress:
                    progress(result, n_done, total)
        finally:
            store.compile()  # also after an interrupt: the table then shows what was finished
        return SweepReport(out_dir=out_dir, n_tasks=total, n_already_done=len(keep), n_run=n_ok + n_failed,
                           n_ok=n_ok, n_failed=n_failed, renders=renders, cache_hits=hits, cache_corrupt=corrupt,
                           wall_s=time.perf_counter() - t0, executor=f"{executor.kind} {executor.address}")
    finally:
        if lock is not None:
            lock.close()  # releases the flock; a SIGKILLed run's lock goes with its process
        executor.close()


__all__ = ["run_task", "default_task", "LocalExecutor", "InlineExecutor", "run_sweep", "SweepReport",
           "schedule_order", "available_cores", "load_task_function", "callable_path", "TaskFunction",
           "MAX_ATTEMPTS"]
