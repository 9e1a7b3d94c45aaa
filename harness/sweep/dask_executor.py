"""Running a sweep on a ``dask.distributed`` cluster (``craneval sweep --scheduler ADDRESS``).

The same task function as the local pool (:func:`harness.sweep.executor.run_task`); see
:class:`DaskExecutor` for what happens when workers never come, the scheduler goes, or a task
passes its timeout.
"""
from __future__ import annotations

import collections
import math
import os
import time
from typing import Callable, Iterable, Iterator

from harness.errors import InfrastructureError, UsageError
from harness.io.cache import RenderCache
from harness.sweep.executor import (
    _TIMEOUT_POLL_S,
    MAX_CRASHES,
    _crashed,
    _error_text,
    _timed_out,
    available_cores,
    run_task,
)
from harness.sweep.results import TaskResult
from harness.sweep.spec import Task


_CONFIGURED: dict = {}
#: The Dask event topic on which a worker announces that a task started (for the task timeout).
_START_TOPIC = "craneval-task-start"
#: How long [s] a Dask sweep waits for its first worker by default (``--worker-wait-s``).
DEFAULT_WORKER_WAIT_S = 60.0
#: How often [s] a Dask sweep with nothing finishing checks that it still has workers.
_WORKER_CHECK_S = 5.0


def _dask_task(task: Task, *, cache: RenderCache, task_fn: Callable, processes_by_host: dict[str, int],
               start_renderer: bool):
    """run_task on a Dask worker, after giving its process its share of the host's cores (once;
    in the task rather than a worker plugin so that workers joining later get it too)."""
    from distributed import get_worker
    worker = get_worker()
    if "threads" not in _CONFIGURED:
        procs = processes_by_host.get(worker.address.split("://")[-1].rsplit(":", 1)[0], 1)
        threads = max(1, available_cores() // max(1, procs * worker.state.nthreads))
        os.environ["CRANEVAL_THREADS"] = str(threads)
        if start_renderer:
            from harness.render import backend
            backend.mitsuba(threads=threads)
        _CONFIGURED["threads"] = threads
    worker.log_event(_START_TOPIC, [task.task_id, worker.address])
    return run_task(task, cache=cache, task_fn=task_fn)


async def _exit_worker() -> None:
    """Run on a Dask worker whose task thread is stuck: end the process (the nanny replaces it).
    A coroutine, because Dask runs only those without waiting for an answer."""
    os._exit(1)


def _connection_lost(client, exc: BaseException | None = None) -> bool:
    """Whether the client lost its scheduler (as opposed to a task or worker failing)."""
    if client.status not in ("running", "newly-created"):
        return True
    text = f"{type(exc).__name__}: {exc}" if exc is not None else ""
    return "scheduler-connection-lost" in text or "CommClosedError" in text


class DaskExecutor:
    """Tasks on a ``dask.distributed`` cluster: ``DaskExecutor("tcp://scheduler:8786")``, or an
    existing ``Client``. The render cache directory must be one every worker can reach (a shared
    file system), or each machine keeps its own.

    Infrastructure is not a task's fault: no worker joining within ``worker_wait_s`` and a
    scheduler lost mid-sweep raise :class:`harness.errors.InfrastructureError` (exit 3) and record
    nothing for the unfinished tasks, so that ``--resume`` runs them. A task past its timeout is
    recorded as failed and its future cancelled; Dask cannot stop a running thread, so the worker
    process is ended and its nanny starts a fresh one (the tasks it held are rescheduled by Dask);
    a worker started without a nanny is gone then.
    """

    kind = "dask"

    def __init__(self, address: str | None = None, *, client=None, connect_timeout_s: float = 30.0,
                 worker_wait_s: float = DEFAULT_WORKER_WAIT_S):
        if address is None and client is None:
            raise UsageError("the Dask executor needs a scheduler address")
        if not (math.isfinite(worker_wait_s) and worker_wait_s > 0):
            raise UsageError(f"--worker-wait-s must be a positive number of seconds, got {worker_wait_s}")
        self.address = address or client.scheduler.address
        self._client = client
        self._own_client = client is None
        self.connect_timeout_s = connect_timeout_s
        self.worker_wait_s = worker_wait_s

    def start(self) -> None:
        """Connect and wait for a worker (before the sweep writes anything: an unreachable
        scheduler is a usage error, one without workers an infrastructure error)."""
        if self._client is None:
            from distributed import Client
            try:
                self._client = Client(self.address, timeout=f"{self.connect_timeout_s}s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise UsageError(f"--scheduler {self.address}: cannot reach the Dask scheduler "
                                 f"({type(exc).__name__}: {exc})") from None
            except MemoryError:  # another TCP service: its first bytes read as a frame length of exabytes
                raise UsageError(f"--scheduler {self.address}: not a Dask scheduler (the service there does not "
                                 f"speak Dask's protocol); give the scheduler's address, e.g. "
                                 f"tcp://scheduler:8786") from None
        try:
            self._client.wait_for_workers(1, timeout=self.worker_wait_s)
        except TimeoutError:
            self.close()
            raise InfrastructureError(
                f"--scheduler {self.address}: no Dask worker joined within {self.worker_wait_s:g} s; start "
                f"workers (`dask worker {self.address}`) or wait longer (--worker-wait-s)") from None

    def close(self) -> None:
        if self._client is not None and self._own_client:
            self._client.close()
            self._client = None

    def run(self, tasks: Iterable[Task], *, cache: RenderCache, task_fn: Callable,
            start_renderer: bool | None = None, timeout_s: float | None = None) -> Iterator[TaskResult]:
        from distributed import as_completed
        self.start()
        client = self._client
        try:
            info = client.scheduler_info(n_workers=-1)
        except TypeError:  # distributed before 2025 lists every worker without being asked
            info = client.scheduler_info()
        workers = info["workers"].values()
        by_host = dict(collections.Counter(w["host"] for w in workers))
        if start_renderer is None:
            start_renderer = bool(getattr(task_fn, "uses_renderer", False))
        started: dict[str, float] = {}
        client.subscribe_topic(_START_TOPIC,
                               lambda event: started.setdefault(event[1][0], (time.monotonic(), event[1][1])))
        futures = {}
        for t in tasks:
            fut = client.submit(_dask_task, t, cache=cache, task_fn=task_fn, processes_by_host=by_host,
                                start_renderer=start_renderer, key=f"craneval-task-{t.task_id}", pure=False)
            futures[fut.key] = (fut, t)
        try:
            yield from self._collect(client, as_completed([f for f, _ in futures.values()]), futures, started,
                                     timeout_s)
        finally:
            try:
                client.unsubscribe_topic(_START_TOPIC)
            except Exception:  # the client may be gone with its scheduler
                pass

    def _collect(self, client, ac, futures: dict, started: dict, timeout_s: float | None) -> Iterator[TaskResult]:
        lost = InfrastructureError(f"--scheduler {self.address}: lost the Dask scheduler mid-sweep; the "
                                   f"unfinished tasks have no record: run again with --resume")
        last_worker = last_check = time.monotonic()
        while futures:
            batch = ac.next_batch(block=False)
            if not batch:
                if _connection_lost(client):
                    raise lost
                yield from self._expire(futures, started, timeout_s)
                time.sleep(_TIMEOUT_POLL_S)
                now = time.monotonic()
                if now - last_check > _WORKER_CHECK_S:
                    last_check = now
                    if client.nthreads():
                        last_worker = now
                    elif now - last_worker > self.worker_wait_s:
                        raise InfrastructureError(
                            f"--scheduler {self.address}: every Dask worker left and none joined within "
                            f"{self.worker_wait_s:g} s; the unfinished tasks have no record: run again with --resume")
                continue
            for fut in batch:
                if fut.key not in futures:  # cancelled after its timeout: already recorded
                    continue
                t = futures.pop(fut.key)[1]
                try:
                    result = fut.result()
                except Exception as exc:  # the worker died more often than Dask's allowed-failures
                    if _connection_lost(client, exc):
                        raise lost from None
                    result = _crashed(t, _error_text(exc), MAX_CRASHES)
                fut.release()
                yield result

    def _expire(self, futures: dict, started: dict, timeout_s: float | None) -> Iterator[TaskResult]:
        """Record the tasks past their timeout as failed, cancel them and restart their workers
        (a cancelled task's thread runs on and would hold the worker's slot for ever)."""
        if timeout_s is None:
            return
        now = time.monotonic()
        stuck = set()
        for key, (fut, t) in list(futures.items()):
            t0, where = started.get(t.task_id, (None, None))
            if t0 is not None and now - t0 > timeout_s:
                del futures[key]
                fut.cancel()
                stuck.add(where)
                yield _timed_out(t, timeout_s, worker=where)
        if stuck:  # ends the worker process from its event loop; its nanny starts a fresh one
            self._client.run(_exit_worker, workers=sorted(stuck), wait=False)


__all__ = ["DaskExecutor", "DEFAULT_WORKER_WAIT_S"]
