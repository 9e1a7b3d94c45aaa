"""The mapping task of a sweep (sweep files with ``task = "map"``, e.g. ``scenes/sweeps/nightly-map.toml``).

Each task maps the same small window of its scenario's floor (:data:`PROBE_PLAN`: 2 x 2 stops of
the raster over x 1.5-4.5 m, y 2.0-4.5 m, where the paper-lab goods stand) under the task's
lighting and haze, and reports the ``map.*`` metrics (:mod:`harness.metrics.mapping`), so that a
sweep shows how the map degrades in the dark and in dust. The stops are rendered one by one (the
render cache holds whole experiments' renders, not a scan's, so it is not used).
"""
from __future__ import annotations

import time

from harness.experiment.pipeline import Outcome
from harness.experiment.spec import Experiment
from harness.mapping.run import plan_from_mapping, run_map

#: The scan plan of every mapping task (the ``[map]`` keys of :mod:`harness.mapping.run`).
PROBE_PLAN = {"cell_m": 0.05, "x_range_m": [1.5, 4.5], "y_range_m": [2.0, 4.5], "overlap": 0.02,
              "obstacle_threshold_m": 0.03}


def map_task(exp: Experiment, *, cache=None) -> Outcome:
    """Map :data:`PROBE_PLAN`'s window of ``exp``'s floor and score it (module docstring)."""
    t0 = time.perf_counter()
    run = run_map(exp, plan_from_mapping(PROBE_PLAN, exp))
    rejected = [r for r in run.fusion.reports if not r.accepted]
    counts = {"map.stops": len(run.plan.stops), "map.pairs_rejected": len(rejected),
              "map.no_measurement": len(run.no_measurement), **{f"map.{k}": v for k, v in run.scores.counts.items()}}
    timings = {"map.render": run.render_s * 1e3, "map.sense": sum(run.sense_ms), "map.fuse": sum(run.fuse_ms),
               "map.total": (time.perf_counter() - t0) * 1e3}
    details = {"rejected": {str(r.pair_id): r.reason for r in rejected},
               "no_measurement": {str(k): v for k, v in run.no_measurement.items()}}
    return Outcome(run.scores.as_metrics(), counts, timings, details)


map_task.uses_renderer = True
