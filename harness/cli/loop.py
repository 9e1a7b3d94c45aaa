"""``craneval loop SCENARIO.toml --out DIR``: one anti-sway move with the sensor in the loop, scored.

Runs the ``[loop]`` section's move (defaults when there is none: :class:`harness.loop.spec.LoopSection`)
with its sensor (rendered frames read by the module under test, or the truth), beside the two
references (perfect sensor; shaper only), and writes :mod:`harness.loop.report`'s files into DIR,
atomically. Without ``--quick`` it also checks the render adequacy of the loop's ``spp`` at the
start pose and runs the sensitivity study (:mod:`harness.loop.sensitivity`, ~1-2 min). Exit 0
whether the move passes or not (the verdict is in summary.json); 2 on bad input.
"""
from __future__ import annotations

import sys
import time

from harness.cli.checks import add_output_options, fresh_output_dir
from harness.errors import UsageError


def _adequacy(exp, section, renderer) -> dict:
    from harness.experiment.spec import camera_sensor_spec
    from harness.loop.rendered import HallSwayFrames
    from harness.render.adequacy import ASSESSMENT_SEEDS, assess
    from scenes.crane_dynamics import initial_crane_state
    from harness.loop.spec import loop_spec_for
    frames = HallSwayFrames(exp, section, renderer)
    state = initial_crane_state(loop_spec_for(exp.scenario, section).crane)
    a, b = (frames.radiance(state, 0.0, s) for s in ASSESSMENT_SEEDS)
    out = assess(a, b, camera_sensor_spec(exp, "sway"), spp=section.spp)
    return {"spp": out.spp, "render_to_camera_noise": out.ratio, "adequate": out.adequate,
            "recommended_spp": out.recommended_spp}


def _sensitivity(exp, section) -> dict:
    from harness.loop.sensitivity import SEEDS, sensitivity
    from harness.loop.spec import loop_spec_for, sway_spec_for
    spec = loop_spec_for(exp.scenario, section)
    tol = sensitivity(spec, sway_spec_for(section, exp.scenario.rope.length_m))
    return {"seeds": list(SEEDS), "sensor": "truth + one error at a time",
            **{k: {"largest_passing": v.largest_passing, "at_least": v.at_least, "first_failing": v.first_failing,
                   "runs": v.runs} for k, v in tol.items()}}


def cmd_loop(args) -> int:
    from harness.experiment.spec import load_experiment
    from harness.io.atomic import atomic_directory
    from harness.loop.move import reference_moves, run_move, section_of
    from harness.loop.report import summary, write_outputs
    from harness.loop.spec import hall_start_x_m
    exp = load_experiment(args.scenario, overrides=args.set)
    section = section_of(exp)
    try:
        hall_start_x_m(exp.scenario, section)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    out = fresh_output_dir(args.out, force=args.force)
    extra: dict = {"quick": bool(args.quick)}
    renderer = None
    t0 = time.perf_counter()
    if section.sensor == "rendered":
        from harness.render import backend
        from harness.render.hall import HallRenderer
        backend.mitsuba(threads=args.threads)
        renderer = HallRenderer(exp.scenario)
        extra["renderer_setup_s"] = time.perf_counter() - t0
        if not args.quick:
            extra["adequacy"] = _adequacy(exp, section, renderer)
    print(f"craneval loop: {exp.scenario.name}: {section.controller} with the {section.sensor} sensor",
          file=sys.stderr)
    runs = {"sensor": run_move(exp, renderer=renderer), **reference_moves(exp)}
    if not args.quick:
        print("craneval loop: sensitivity study", file=sys.stderr)
        extra["sensitivity"] = _sensitivity(exp, section)
    extra["total_wall_s"] = time.perf_counter() - t0
    data = summary(exp, section, runs, **extra)
    with atomic_directory(out, overwrite=args.force) as tmp:
        write_outputs(tmp, data, runs)
    s = runs["sensor"].scores
    print(f"{'PASS' if s.passed else 'FAIL'}: residual {s.residual_sway_mm:.3g} mm (band ±{1e3 * s.spec.band_m:.3g} "
          f"mm), settle {s.settle_time_s:.3g} s (spec {s.spec.within_s:.3g} s); {out / 'index.html'}")
    return 0


def add_parser(sub) -> None:
    """Register ``loop`` on the ``craneval`` subparsers."""
    p = sub.add_parser("loop", help="one closed-loop anti-sway move with the sway sensor in the loop")
    p.add_argument("scenario", help="scenario/experiment TOML (its [loop] section sets the move)")
    add_output_options(p, quick_help="skip the adequacy check and the sensitivity study",
                       set_help="override a scenario key, e.g. -s loop.distance_m=2 (repeatable)")
    p.set_defaults(func=cmd_loop)
