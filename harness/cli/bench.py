"""``craneval bench``: medians and spreads of the hot paths (:mod:`harness.benchmarks`)."""
from __future__ import annotations

import sys


def cmd_bench(args) -> int:
    from harness.benchmarks.runner import format_table, run_benchmarks, to_json
    stats = run_benchmarks(args.names or None, repeats=args.repeats,
                           progress=(lambda m: print(m, file=sys.stderr)))
    print(to_json(stats) if args.json else format_table(stats))
    return 0


def add_parser(sub) -> None:
    """Register ``bench`` on the ``craneval`` subparsers."""
    b = sub.add_parser("bench", help="benchmarks: medians and spreads of the hot paths")
    b.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    b.add_argument("--repeats", type=int, default=None)
    b.add_argument("--json", action="store_true", help="machine-readable output")
    b.set_defaults(func=cmd_bench)
