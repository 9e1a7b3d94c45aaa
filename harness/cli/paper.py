"""``craneval paper``: argparse and printing over :func:`harness.paper.run.run_paper`."""
from __future__ import annotations

from harness.cli.checks import add_output_options, command_line, fresh_output_dir
from harness.paper.plan import MODES, PAPER_TAB2_RMS_REL_PCT, plan_named
from harness.paper.run import run_paper


def cmd_paper(args) -> int:
    fresh_output_dir(args.out, force=args.force)
    plan = plan_named("quick" if args.quick else "default")
    s = run_paper(args.out, plan=plan, overrides=args.set, force=args.force, threads=args.threads,
                  command=command_line("paper", args=args))
    st, sw, tm = s["stereo"], s["sway"], s["timing"]
    print(f"craneval paper: wrote {args.out} in {s['provenance']['wall_s']:.0f} s ({plan.name} plan)")
    for mode in MODES:
        print(f"  {mode:8s} stereo RMS {st[mode]['rms_rel_pct']:.2f} % level, "
              f"{st[mode]['rotated']['rms_rel_pct']:.2f} % with 1 mrad yaw (paper {PAPER_TAB2_RMS_REL_PCT} %); "
              f"sway RMSE {sw[mode]['rmse_deg']:.3f} deg, dropouts {sw[mode]['dropout_rate']:.0%}; "
              f"{tm[mode]['sway_ms_per_frame_median']:.2f} ms/frame")
    return 0


def add_parser(sub) -> None:
    """Register ``craneval paper`` on the command line's subparsers."""
    p = sub.add_parser("paper", help="reproduce the paper's experiments beside its numbers (HTML + summary.json)",
                       description="Reproduce Tab. 2, Fig. 4/5, Fig. 7 and Tab. 3 of the paper in the synthetic "
                                   "hall; writes DIR/index.html, DIR/summary.json and the rendered inputs.")
    add_output_options(p, quick_help="the small plan (about 2 minutes instead of 10)",
                       set_help="override a scenario key in every experiment, after the plan's own (repeatable)")
    p.set_defaults(func=cmd_paper)
