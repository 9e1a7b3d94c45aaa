"""The closed-loop benchmark with the sensor in the loop: a 20 s move, sway camera at 20 Hz, 401 frames
rendered (paper-lab, lab crane, LQR, the refined module, its measured latency).

Reports the wall and CPU time of the move (CPU: the whole process, the renderer's threads
included), the per-frame split (render, camera model, module) and the loop's own overhead (wall
minus the frames and the module: dynamics, controller, estimator, hand-over), and, as an
in-process reference for a machine whose speed drifts, the median of ``--refs`` single renders of
the same view at the same spp before and after the move: per-frame render time / reference near 1
says the loop adds nothing to rendering.

    .venv/bin/python tools/bench_loop_rendered.py [--spp 1] [--refs 5] [--threads N]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.experiment.spec import experiment_from_mapping  # noqa: E402
from harness.loop.move import run_move  # noqa: E402
from harness.loop.rendered import rendered_sensor  # noqa: E402

#: Required: 400 rendered frames in at most 3 minutes; the loop's overhead at most 5 %.
BUDGET_S = 180.0
OVERHEAD_MAX = 0.05


def _ref_renders(renderer, spp: int, n: int, seed0: int) -> list[float]:
    out = []
    for i in range(n):
        t0 = time.perf_counter()
        renderer.radiance("sway_camera", spp=spp, seed=seed0 + i)
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=1)
    ap.add_argument("--refs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args()
    from harness.render import backend
    from harness.render.hall import HallRenderer
    backend.mitsuba(threads=args.threads)
    exp = experiment_from_mapping({"preset": "paper-lab", "loop": {"distance_m": 3.0, "duration_s": 20.0,
                                                                   "spp": args.spp}})
    t0 = time.perf_counter()
    renderer = HallRenderer(exp.scenario)
    setup_s = time.perf_counter() - t0
    refs = _ref_renders(renderer, args.spp, args.refs, 1000)
    sensor = rendered_sensor(exp, exp.loop, renderer=renderer)
    run = run_move(exp, module_sensor=sensor)
    refs += _ref_renders(renderer, args.spp, args.refs, 2000)
    n = len(run.records)
    render_ms = statistics.median(sensor.frames.render_s) * 1e3
    camera_ms = statistics.median(sensor.frames.sense_s) * 1e3
    measure_ms = statistics.median(r.measure_s for r in run.records) * 1e3
    ref_ms = statistics.median(refs) * 1e3
    print(f"20 s move, {n} frames at 20 Hz, spp {args.spp}, {backend.info().thread_count} render threads; "
          f"renderer setup {setup_s:.1f} s (not in the move)")
    print(f"  move: wall {run.wall_s:.1f} s, CPU {run.cpu_s:.1f} s (budget {BUDGET_S:g} s wall: "
          f"{'met' if run.wall_s <= BUDGET_S else 'NOT met'})")
    print(f"  per frame (medians): render {render_ms:.0f} ms, camera model {camera_ms:.0f} ms, module "
          f"{measure_ms:.1f} ms; reference single render {ref_ms:.0f} ms -> render / reference "
          f"{render_ms / ref_ms:.2f}")
    print(f"  sums: frames {run.frame_s:.1f} s, module {run.measure_s:.1f} s, loop overhead {run.overhead_s:.2f} s "
          f"= {run.overhead_s / run.wall_s:.2%} of the wall (bound {OVERHEAD_MAX:.0%})")
    print(f"  scores: passed={run.scores.passed} residual {run.scores.residual_sway_mm:.3g} mm, "
          f"settle {run.scores.settle_time_s:.3g} s")


if __name__ == "__main__":
    main()
