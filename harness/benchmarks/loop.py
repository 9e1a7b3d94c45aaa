"""``craneval bench loop``: the rendered sway sensor in the closed loop, per frame.

One move of the lab crane (paper-lab, LQR, refined module, 20 Hz) simulated for ``repeats``
sensor frames (default 40: a 2 s start of the move; ``tools/bench_loop_rendered.py`` runs the
required full 20 s / 401 frames). Series [ms], one sample per frame: ``loop.frame.render``
(Mitsuba, 1 spp), ``loop.frame.camera`` (EMVA 1288 model to DN), ``loop.frame.module`` (the
module's ``measure``); ``loop.overhead_per_frame`` (one sample: the move's wall time minus the
frames and the module, per frame: dynamics, controller, estimator, hand-over). The renderer is
built and warmed up before the move.
"""
from __future__ import annotations

import time

from harness.experiment.spec import experiment_from_mapping
from harness.loop.rendered import rendered_sensor
from harness.loop.run import run_loop
from harness.loop.spec import loop_spec_for

SENSOR_PERIOD_S = 0.05


def run(*, repeats: int) -> dict[str, list[float]]:
    from harness.render.hall import HallRenderer
    n = max(2, repeats)
    exp = experiment_from_mapping({"preset": "paper-lab", "loop": {"distance_m": 3.0,
                                                                   "duration_s": (n - 1) * SENSOR_PERIOD_S}})
    renderer = HallRenderer(exp.scenario)
    renderer.radiance("sway_camera", spp=exp.loop.spp, seed=0)  # warm-up: kernel compilation
    sensor = rendered_sensor(exp, exp.loop, renderer=renderer)
    t0 = time.perf_counter()
    run_loop(loop_spec_for(exp.scenario, exp.loop), sensor)
    wall = time.perf_counter() - t0
    frames, module = sum(r.frame_s for r in sensor.records), sum(r.measure_s for r in sensor.records)
    k = len(sensor.records)
    return {"loop.frame.render": [1e3 * s for s in sensor.frames.render_s],
            "loop.frame.camera": [1e3 * s for s in sensor.frames.sense_s],
            "loop.frame.module": [1e3 * r.measure_s for r in sensor.records],
            "loop.overhead_per_frame": [1e3 * (wall - frames - module) / k]}
