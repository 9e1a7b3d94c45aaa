"""The closed loop as a sweep task: ``craneval sweep SWEEP.toml --task-fn harness.loop.task:loop_task``.

Each task is one experiment's ``[loop]`` move (:func:`harness.loop.move.run_move`: by default the
rendered sway camera read by the module under test), scored with the ``loop.*`` registry metrics;
so a sweep that randomises ``loop.distance_m``, ``rope.length_m``, the payload and the lighting
reports per move whether it met the spec, and the mean of ``loop.passed`` over the tasks is the
share of moves that meet it (``scenes/sweeps/loop.toml``).

The render cache is not used: every frame depends on where the closed loop has taken the crane,
so no two tasks share a render. The hall renderer is built per task (its scene depends on the
task's lighting and rope).
"""
from __future__ import annotations

import math

from harness.metrics.loop import loop_metrics

__all__ = ["loop_task"]


def loop_task(exp, *, cache=None):
    """Run and score one experiment's move (module docstring); ``cache`` is accepted and unused."""
    from harness.experiment.pipeline import Outcome
    from harness.loop.move import run_move
    run = run_move(exp)
    recs = run.records
    reasons: dict[str, int] = {}
    for r in recs:
        if r.reason:
            reasons[r.reason] = reasons.get(r.reason, 0) + 1
    counts = {"loop.frames": len(recs) or int(run.result.frames),
              **{f"loop.no_measurement.{k}": v for k, v in reasons.items()}}
    n = max(1, len(recs))
    timings = {"loop.total": 1e3 * run.wall_s, "loop.cpu": 1e3 * run.cpu_s, "loop.overhead": 1e3 * run.overhead_s,
               "loop.frame_per_frame": 1e3 * run.frame_s / n, "loop.measure_per_frame": 1e3 * run.measure_s / n}
    details = {"halt_s": run.scores.halt_s, "peak_sway_mm": run.scores.peak_sway_mm,
               "band_mm": 1e3 * run.scores.spec.band_m, "within_s": run.scores.spec.within_s,
               "reading_error_deg": [r.reading_deg - r.sway_true_deg if math.isfinite(r.reading_deg) else None
                                     for r in recs]}
    return Outcome(loop_metrics(run.scores).as_metrics(), counts, timings, details)


loop_task.uses_renderer = True
