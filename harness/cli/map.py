"""``craneval map SCENARIO.toml --out DIR [--quick]``: a mapping run (:mod:`harness.mapping.run`)."""
from __future__ import annotations

import sys
import time

from harness.cli.checks import add_output_options, fresh_output_dir


def cmd_map(args) -> int:
    from harness.mapping.run import (
        load_map_scenario,
        plan_from_mapping,
        run_map,
        stereo_footprint_m,
        with_quick,
    )
    exp, section = load_map_scenario(args.scenario, overrides=args.set)  # validated before anything runs
    if args.quick:
        exp = with_quick(exp)
    plan = plan_from_mapping(section, exp)
    out = fresh_output_dir(args.out, force=args.force)
    from harness.mapping.output import write_output
    from harness.render import backend
    backend.mitsuba(threads=args.threads)
    t0 = time.perf_counter()
    run = run_map(exp, plan, progress=lambda k, n: print(f"map: stop {k}/{n}", file=sys.stderr))
    s = write_output(out, run, scenario=str(args.scenario), quick=args.quick, footprint=stereo_footprint_m(exp),
                     overwrite=args.force)
    m = s["metrics"]
    print(f"craneval map: wrote {out} in {time.perf_counter() - t0:.1f} s: {len(plan.stops)} stops, "
          f"height RMSE {m['map.height_rmse_m[all]']:.4f} m, coverage {m['map.coverage']:.3f}, "
          f"{len(s['obstacles'])} obstacles")
    return 0


def add_parser(sub) -> None:
    """Register ``map`` on the ``craneval`` subparsers."""
    p = sub.add_parser("map", help="map the hall floor from a raster of stereo pairs and score it")
    p.add_argument("scenario", help="scenario TOML with a [map] section (scan plan)")
    add_output_options(p, quick_help="half resolution, 4 spp")
    p.set_defaults(func=cmd_map)
