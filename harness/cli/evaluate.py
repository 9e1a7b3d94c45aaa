"""``craneval evaluate``: argparse and printing over :func:`harness.evaluate.run.run_evaluate`."""
from __future__ import annotations

from harness.cli.checks import add_output_options, command_line, fresh_output_dir
from harness.evaluate.plan import plan_named
from harness.evaluate.run import run_evaluate


def cmd_evaluate(args) -> int:
    from harness.errors import UsageError
    fresh_output_dir(args.out, force=args.force)
    if not args.scenario.is_file():
        raise UsageError(f"SCENARIO {args.scenario}: no such file; give an experiment TOML file "
                         f"(e.g. scenes/presets/paper-lab.toml)")
    plan = plan_named("quick" if args.quick else "default")
    s = run_evaluate(args.scenario, args.out, plan=plan, overrides=args.set, force=args.force,
                     threads=args.threads, command=command_line("evaluate", args.scenario, args=args))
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
    add_output_options(p, quick_help="the small plan (3 pairs at 4 spp, 12 half-resolution sway frames)",
                       set_help="override a scenario key in every experiment, after the plan's own (repeatable)")
    p.set_defaults(func=cmd_evaluate)
