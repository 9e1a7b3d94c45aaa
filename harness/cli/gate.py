"""``craneval gate`` and ``craneval report``: argparse and printing over :mod:`harness.gate`.

Exit codes of ``craneval gate``: :data:`harness.cli.help.EXIT_CODES` (its ``--help`` lists them).
"""
from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
import tempfile
from pathlib import Path

from harness.gate.suite import (
    BASELINE_SEED_OFFSET,
    GATE_METRICS,
    RELATIVE_TOLERANCES,
    SUITE,
    judge,
    load_suite,
    module_identities,
    records_from_results,
    run_suite,
    samples_from_records,
    sweep_of_results,
)
from harness.errors import HarnessError
from harness.provenance import commit_text, software_versions


#: The ``craneval gate --help`` epilog (also the README's table).



def _software() -> str:
    return ", ".join(f"{k} {v}" for k, v in software_versions().items() if v)


def _check_inputs_and_outputs(args, baseline_path: Path):
    """Before any work: the plan is trusted, every output is writable; returns the cache directory
    (None with --from-results, which renders nothing)."""
    from harness.cli.checks import writable_output_dir, writable_output_file
    from harness.io.cache import default_cache_dir
    if args.from_results:
        check_plan_trusted(args.from_results)  # before anything reads or imports what it names
    for opt, p in (("--junit", args.junit), ("--markdown", args.markdown)):
        if p:
            writable_output_file(p, opt)
    if args.update_baseline:
        writable_output_file(baseline_path, "--baseline")
    if args.out:
        writable_output_dir(args.out)
    if not args.from_results:
        return writable_output_dir(args.cache or default_cache_dir(), "--cache")
    return None


def cmd_gate(args) -> int:
    from harness.errors import UsageError
    from harness.gate.baseline import read_baseline, write_baseline
    from harness.gate.outputs import render_markdown, write_junit, write_markdown
    from harness.io.cache import RenderCache
    baseline_path = Path(args.baseline)
    cache_dir = _check_inputs_and_outputs(args, baseline_path)
    if not args.update_baseline:
        baseline = read_baseline(baseline_path)  # a bad baseline fails before anything runs
    tmp = None
    render_code = None  # this code's
    if args.from_results:
        sweep, rows = sweep_of_results(args.from_results)
        from harness.sweep.results import ResultsStore
        render_code = ResultsStore(args.from_results).plan.get("code", {}).get("render_code") or "unrecorded"
        where = f"the sweep in {args.from_results}"
    else:
        sweep = load_suite(args.suite, baseline=args.update_baseline)  # validated before anything runs
        from harness.cli.sweep import check_tasks_trusted
        check_tasks_trusted(sweep.tasks)
        from harness.experiment.modules import check_modules
        check_modules(t.experiment.modules for t in sweep.tasks)
        from harness.render.memory import check_renderable
        check_renderable(t.experiment.scenario for t in sweep.tasks)
        if args.out:
            out = Path(args.out)
        else:
            tmp = Path(tempfile.mkdtemp(prefix="craneval-gate-"))
            out = tmp / "suite"
        cache = RenderCache(cache_dir)
        try:
            task_fn = None
            if args.task_fn:
                from harness.sweep.executor import load_task_function
                task_fn = load_task_function(args.task_fn)
            rows = run_suite(sweep, out, cache=cache, workers=args.workers, task_fn=task_fn)
            if args.out:
                from harness.report.sweep_page import report_after_sweep
                report_after_sweep(out, cache=cache)
        finally:
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)
        where = f"the suite {args.suite}" + (f" (results in {args.out})" if args.out else "")
    records = records_from_results(sweep.tasks, rows, render_code=render_code)
    if not records:
        raise UsageError(f"{where}: no task has a result")
    run = samples_from_records(records, modules=module_identities(sweep.tasks), commit=commit_text(),
                               render_code=render_code)
    failed = sum(not r.ok for r in records)
    if args.update_baseline:
        if failed:
            print(f"craneval gate: warning: {failed} of {len(records)} tasks failed; their seeds are empty "
                  f"in the baseline", file=sys.stderr)
        prov = dataclasses.replace(run.provenance, modules={**run.provenance.modules, "software": _software()})
        write_baseline(baseline_path, dataclasses.replace(run, provenance=prov))
        print(f"craneval gate: wrote {baseline_path}: {len(run.samples)} conditions x {len(GATE_METRICS)} "
              f"metrics, seeds {prov.seeds[0]}..{prov.seeds[-1]} ({len(prov.seeds)}), commit {prov.commit or '-'}")
        return 0
    result = judge(baseline, run, timing=args.timing)
    if args.markdown:
        write_markdown(args.markdown, result)
    if args.junit:
        write_junit(args.junit, result)
    print(render_markdown(result, all_rows=False), end="")
    counts = ", ".join(f"{n} {s}" for s, n in result.counts.items() if n)
    print(f"craneval gate: {result.verdict} ({result.compared_text}: {counts}; {len(records)} tasks of {where}, "
          f"{failed} failed)")
    if result.exit_code == 2:
        print(f"craneval gate: error: {result.compared_text} comparisons; a gate that did not compare its whole "
              f"suite does not pass (regenerate the baseline with --update-baseline, or gate the suite it was "
              f"made from)", file=sys.stderr)
    return result.exit_code


#: The experiment keys whose values are import paths of modules under test.
_MODULE_KEYS = ("modules.stereo", "modules.sway")


def check_plan_trusted(out_dir) -> None:
    """Refuse (exit 2) a results directory whose ``plan.json`` names modules the trust policy does
    not allow, before anything re-senses with them (the report's gallery would import them)."""
    from harness.experiment.modules import module_paths
    from harness.experiment.trust import check_all_trusted
    from harness.sweep.results import ResultsStore
    plan = ResultsStore.open(out_dir).plan
    sw = plan.get("sweep", {}) or {}
    named = [(f"sweep.set.{k}", v) for k, v in (sw.get("set", {}) or {}).items() if k in _MODULE_KEYS]
    named += [(f"axis {a['key']}", v) for a in sw.get("axes", []) or []
              if isinstance(a, dict) and a.get("key") in _MODULE_KEYS for v in a.get("values") or []]
    named += [(f"task {t.get('task_id')} {k}", v) for t in plan.get("tasks", []) or []
              for k, v in (t.get("params", {}) or {}).items() if k in _MODULE_KEYS]
    try:  # the base's own modules too (a base file may name them)
        sweep, _ = sweep_of_results(out_dir)
        named += [(f"task {t.task_id} modules.{role}", path) for t in sweep.tasks
                  for role, path in module_paths(t.experiment.modules).items()]
    except HarnessError:  # a plan that no longer expands: the gallery then re-senses nothing
        pass
    check_all_trusted((f"{out_dir}/plan.json: {where}", v) for where, v in named if isinstance(v, str))


def cmd_report(args) -> int:
    from harness.io.cache import RenderCache, default_cache_dir
    from harness.report.sweep_page import write_report
    check_plan_trusted(args.dir)
    path = write_report(args.dir, cache=RenderCache(args.cache or default_cache_dir()), progress="craneval report")
    print(f"craneval report: wrote {path}")
    return 0


def add_parsers(sub) -> None:
    """Register ``gate`` and ``report`` on the ``craneval`` subparsers."""
    from harness.experiment.trust import add_allow_option
    g = sub.add_parser("gate", help="regression gate: the fixed suite (or a finished sweep) against a baseline")
    g.add_argument("--baseline", required=True, metavar="FILE", help="baseline JSON, e.g. reports/baseline.json")
    g.add_argument("--junit", default=None, metavar="FILE", help="also write JUnit XML (one test case per comparison)")
    g.add_argument("--markdown", default=None, metavar="FILE", help="also write the full Markdown summary")
    g.add_argument("--from-results", default=None, metavar="DIR",
                   help="judge a finished sweep's results instead of running the suite")
    g.add_argument("--update-baseline", action="store_true",
                   help=f"run the suite's conditions with baseline seeds (from {BASELINE_SEED_OFFSET}) and write "
                        f"--baseline; with --from-results, write that sweep's results as the baseline")
    g.add_argument("--suite", default=str(SUITE), metavar="SWEEP.toml", help="the gate suite (default: %(default)s)")
    g.add_argument("--out", default=None, metavar="DIR",
                   help="keep the suite's results (and its sweep report) in DIR; reruns resume it")
    g.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per core)")
    g.add_argument("--cache", default=None, metavar="DIR",
                   help="render cache directory (default: $CRANEVAL_CACHE or ~/.cache/craneval/renders)")
    g.add_argument("--timing", action="store_true",
                   help="also compare wall-clock metrics (" + ", ".join(RELATIVE_TOLERANCES) + ") with a baseline "
                        "from this host; only meaningful on a quiet machine")
    add_allow_option(g)
    g.add_argument("--task-fn", default=None, metavar="MODULE:NAME", help=argparse.SUPPRESS)  # tests
    g.set_defaults(func=cmd_gate)

    r = sub.add_parser("report", help="(re)write a sweep's report: DIR/index.html with its plots")
    r.add_argument("dir", help="a sweep's output directory")
    r.add_argument("--cache", default=None, metavar="DIR",
                   help="render cache to re-sense the failure gallery from (default: as craneval sweep)")
    add_allow_option(r)
    r.set_defaults(func=cmd_report)


