"""The ``craneval sweep`` and ``craneval results`` subcommands (registered by :mod:`harness.cli.main`).

Everything a user can get wrong — the sweep file, its base, every expanded task, the modules under
test, the scheduler address, the output directory — is checked before the output directory is
created, so a failed start leaves nothing behind (exit 2, one message listing every problem).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from harness.cli.checks import positive_finite_float


def _progress(total_hint: str):
    """``run_sweep``'s progress callback and its closer: a bar on a terminal, plain lines elsewhere."""
    from harness.progress import Progress
    state: dict = {}

    def update(result, done: int, total: int):
        if result is None:
            state["bar"] = Progress(total, f"craneval {total_hint}", initial=done)
            state["failed"] = state["renders"] = 0
            return
        state["failed"] += not result.ok
        state["renders"] += result.renders
        state["bar"].update(1, failed=state["failed"], renders=state["renders"])

    def close():
        if "bar" in state:
            state["bar"].close()
    return update, close


def check_tasks_trusted(tasks) -> None:
    """Refuse (exit 2) a sweep whose tasks name modules the trust policy does not allow."""
    from harness.experiment.modules import module_paths
    from harness.experiment.trust import check_all_trusted
    check_all_trusted((f"{t.describe()}: modules.{role}", path) for t in tasks
                      for role, path in module_paths(t.experiment.modules).items())


def cmd_sweep(args) -> int:
    from harness.cli.checks import writable_output_dir
    from harness.errors import UsageError
    from harness.experiment.modules import parse_module_option
    from harness.io.cache import DEFAULT_MAX_BYTES, RenderCache, default_cache_dir
    from harness.sweep.dask_executor import DaskExecutor
    from harness.sweep.executor import (
        LocalExecutor,
        load_task_function,
        run_sweep,
    )
    from harness.sweep.spec import TASK_FUNCTIONS, load_sweep
    overrides = list(args.set) + [parse_module_option(m) for m in args.module]
    sweep = load_sweep(args.sweep, overrides=overrides)  # every task validated; nothing written yet
    check_tasks_trusted(sweep.tasks)  # before any module is imported, --dry-run too
    from harness.render.memory import check_renderable
    check_renderable((t.experiment.scenario for t in sweep.tasks), memory=not args.scheduler)  # Dask: theirs
    task_fn = load_task_function(args.task_fn or TASK_FUNCTIONS[sweep.spec.task])
    timeout_s = args.task_timeout_s
    if timeout_s is not None and not (math.isfinite(timeout_s) and timeout_s > 0):
        raise UsageError(f"--task-timeout-s must be a positive number of seconds, got {timeout_s}")
    max_bytes = int(args.cache_size_gib * 2**30) if args.cache_size_gib is not None else DEFAULT_MAX_BYTES
    cache = RenderCache(writable_output_dir(args.cache or default_cache_dir(), "--cache"), max_bytes=max_bytes)
    if not args.dry_run:
        writable_output_dir(args.out)
    executor = (DaskExecutor(args.scheduler, worker_wait_s=args.worker_wait_s) if args.scheduler
                else LocalExecutor(args.workers))
    if args.dry_run:
        from harness.experiment.modules import check_modules
        check_modules(t.experiment.modules for t in sweep.tasks)
        keys = len({t.render_key for t in sweep.tasks})
        print(f"craneval sweep: {sweep.spec.name!r}: {sweep.n_points} points, {len(sweep.tasks)} tasks, "
              f"{keys} distinct renders; valid (dry run: nothing run or written)")
        for t in sweep.tasks[: args.dry_run_list]:
            print(f"  {t.describe()}")
        return 0
    update, close = _progress(f"sweep {sweep.spec.name}")
    try:
        report = run_sweep(sweep, Path(args.out), executor=executor, cache=cache, task_fn=task_fn,
                           resume=args.resume, retry_failed=args.retry_failed, task_timeout_s=timeout_s,
                           progress=update)
    finally:
        close()
    print(f"craneval sweep: {report.line()}; results in {report.out_dir}")
    from harness.report.sweep_page import report_after_sweep  # DIR/index.html, the sweep report
    report_after_sweep(report.out_dir, cache=cache)
    return _verdict(report.out_dir)


#: ``craneval sweep``'s exit codes besides 0 (every task ok) and 2 (usage error, nothing written):
#: 1 = some tasks failed (recorded), 3 = infrastructure lost (:class:`harness.errors.InfrastructureError`).
EXIT_TASKS_FAILED = 1


def _verdict(out_dir: Path) -> int:
    """0 when every task of the sweep in ``out_dir`` has an ok record, else 1 with a line saying why
    (failed tasks kept from an earlier run count too: the sweep as a whole has not succeeded)."""
    from harness.sweep.results import ResultsStore
    store = ResultsStore.open(out_dir)
    failed = sum(status != "ok" for status in store.completed().values())
    if not failed:
        return 0
    print(f"craneval sweep: {failed} of {len(store.task_ids)} tasks failed (see {Path(out_dir) / 'index.html'}#failed; "
          f"--resume --retry-failed runs them again); exit {EXIT_TASKS_FAILED}", file=sys.stderr)
    return EXIT_TASKS_FAILED


def cmd_results(args) -> int:
    from harness.cli.checks import writable_output_file
    from harness.sweep.results import ResultsStore, summary
    if args.csv:
        writable_output_file(args.csv, "--csv")
    print(summary(args.dir, by=args.by))
    if args.csv:
        n = ResultsStore.open(args.dir).to_csv(args.csv)
        print(f"craneval results: wrote {n} rows to {args.csv}")
    return 0


def add_parsers(sub) -> None:
    """Register ``sweep`` and ``results`` on the ``craneval`` subparsers."""
    from harness.experiment.trust import add_allow_option
    s = sub.add_parser("sweep", help="run a sweep file: expand, validate, render (cached), score, store")
    s.add_argument("sweep", help="sweep TOML file (base, [set], [sampler], [[axes]])")
    s.add_argument("--out", required=True, help="output directory (plan.json, tasks/, results.parquet)")
    where = s.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="local worker processes (default: one per core; renderer threads = cores / workers)")
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="run on a Dask cluster, e.g. tcp://scheduler:8786")
    s.add_argument("--worker-wait-s", type=float, default=60.0, metavar="S",
                   help="with --scheduler: how long to wait for a first worker before giving up with exit 3 "
                        "(default: %(default)s)")
    s.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out: run only the tasks without a result")
    s.add_argument("--retry-failed", action="store_true", help="with --resume: run failed tasks again too")
    s.add_argument("-s", "--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override an experiment key in every task, e.g. -s render.spp=16 (repeatable)")
    s.add_argument("--module", action="append", default=[], metavar="ROLE=PKG.MOD:FACTORY",
                   help="module under test, e.g. --module sway=mycompany.sway:Sensor (repeatable)")
    add_allow_option(s)
    s.add_argument("--cache", default=None, metavar="DIR",
                   help="render cache directory (default: $CRANEVAL_CACHE or ~/.cache/craneval/renders)")
    s.add_argument("--cache-size-gib", type=positive_finite_float, default=None,
                   help="render cache size limit (default 20)")
    s.add_argument("--task-fn", default=None, metavar="MODULE:NAME",
                   help="task function fn(experiment, *, cache) (default: the sweep file's task, else render, sense, score; "
                        "harness.benchmarks.engine:fake_task exercises the engine without Mitsuba)")
    s.add_argument("--task-timeout-s", type=float, default=None, metavar="S",
                   help="a task still running after S seconds is recorded as failed and its worker replaced "
                        "(default: the sweep file's task_timeout_s, else 1800; not with the inline executor)")
    s.add_argument("--dry-run", action="store_true", help="validate and list the tasks; run and write nothing")
    s.add_argument("--dry-run-list", type=int, default=20, help=argparse.SUPPRESS)
    s.set_defaults(func=cmd_sweep)

    r = sub.add_parser("results", help="summary table of a sweep's results; CSV export")
    r.add_argument("dir", help="a sweep's output directory")
    r.add_argument("--csv", default=None, metavar="FILE", help="also write every row to FILE as CSV")
    r.add_argument("--by", default=None, metavar="KEY", help="statistics per value of a swept key")
    r.set_defaults(func=cmd_results)

