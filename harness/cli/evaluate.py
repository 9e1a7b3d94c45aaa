"""``craneval evaluate``: argparse and printing over :func:`harness.evaluate.run.run_evaluate`."""
from __future__ import annotations

from harness.evaluate.plan import plan_named
from harness.evaluate.run import run_evaluate


def cmd_evaluate(args) -> int:
    from harness.cli.checks import writable_output_dir
    from harness.errors import UsageError
    writable_output_dir(args.out, replaced=True)
    if not args.scenario.is_file():
        raise UsageError(f"SCENARIO {args.scenario}: no such file; give an experiment TOML file "
                         f"(e.g. scenes/presets/paper-lab.toml)")
    plan = plan_named("quick" if args.quick else "default")
    command = " ".join(["craneval evaluate", str(args.scenario), "--out", str(args.out)]
                       + (["--quick"] if args.quick else []) + (["--force"] if args.force else [])
                       + [f"-s {o}" for o in args.set])
    s = run_evaluate(args.scenario, args.out, plan=plan, overrides=args.set, force=args.force,
                     threads=args.threads, command=command)
    m, sw = s["stereo"]["markers"], s["sway"]["metrics"]
    print(f"craneval evaluate: wrote {args.out} in {s['provenance']['wall_s']:.0f} s ({plan.name} plan)")
    print(f"  markers: {m['measured']} of {m['markers']} x {m['pairs']} found, range RMS "
          f"{_fmt(m.get('range_error_rms_pct'))} %, max {_fmt(m.get('range_error_abs_max_pct'))} %, "
          f"inside ±2σ {_fmt(m.get('inside_2sigma_share'))}")
    print(f"  sway: RMSE {_fmt(sw.get('sway.rmse_deg'))} deg, dropouts {s['sway']['dropouts']} of {s['sway']['frames']}")
    return 0


def _fmt(v) -> str:
    return "–" if v is None else f"{v:.3g}"


def add_parser(sub) -> None:
    """Register ``craneval evaluate`` on the command line's subparsers."""
    from pathlib import Path
    p = sub.add_parser("evaluate", help="score the modules under test on any scenario (HTML + summary.json)")
    p.add_argument("scenario", type=Path, metavar="SCENARIO", help="experiment TOML file (a preset or your own)")
    p.add_argument("--out", required=True, help="output directory (appears only when complete)")
    p.add_argument("--quick", action="store_true", help="the small plan (3 pairs at 4 spp, 12 half-resolution sway frames)")
    p.add_argument("--force", action="store_true", help="replace an existing output directory")
    p.add_argument("-s", "--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key in every experiment, after the plan's own (repeatable)")
    p.add_argument("--threads", type=int, default=None, help="renderer threads (default: all cores)")
    p.set_defaults(func=cmd_evaluate)
