"""One experiment's anti-sway move, run with its sensor and beside the two references.

:func:`run_move` runs the ``[loop]`` section's move with the sensor it names (the rendered module
under test, or the truth), degraded by the section's sensor-error wrappers, and scores it.
:func:`reference_moves` runs what it is judged beside: ``perfect`` (LQR on the true angle, zero
latency) and ``shaper`` (the operator's command through a ZVD shaper; no feedback, no sensor).

Timing: ``wall_s`` / ``cpu_s`` of the whole run; with a rendered sensor, ``frame_s`` (render +
camera model) and ``measure_s`` (the module) summed over frames, so ``overhead_s`` = wall minus
both is the loop's own cost (dynamics, controller, estimator, hand-over queue).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

from harness.loop.run import LoopResult, Sensor, run_loop, truth_sensor, with_dropouts, with_latency, with_noise
from harness.loop.scores import LoopScores, score_loop
from harness.loop.spec import LoopSection, loop_spec_for, sway_spec_for

__all__ = ["MoveRun", "section_of", "degrade", "run_move", "reference_moves"]


@dataclass(frozen=True, eq=False)
class MoveRun:
    """A scored move: the trajectory, its scores, the per-frame records of a module sensor, costs [s]."""

    name: str
    result: LoopResult
    scores: LoopScores
    records: list = field(default_factory=list)
    wall_s: float = 0.0
    cpu_s: float = 0.0
    frame_s: float = 0.0
    measure_s: float = 0.0

    @property
    def overhead_s(self) -> float:
        return self.wall_s - self.frame_s - self.measure_s


def section_of(exp) -> LoopSection:
    """The experiment's ``[loop]`` section, or the defaults when it has none."""
    return exp.loop if exp.loop is not None else LoopSection()


def degrade(sensor: Sensor, section: LoopSection, seed: int) -> Sensor:
    """``sensor`` with the section's added latency, noise and dropouts (seeded from ``seed``)."""
    from harness.seeds import render_seed
    if section.added_latency_s > 0.0:
        sensor = with_latency(sensor, section.added_latency_s,
                              stamped_at="exposure" if section.latency_known else "arrival")
    if section.noise_sigma_deg > 0.0:
        sensor = with_noise(sensor, section.noise_sigma_deg, render_seed(seed, "loop.sensor_noise"))
    if section.dropout_fraction > 0.0:
        sensor = with_dropouts(sensor, section.dropout_fraction, render_seed(seed, "loop.dropouts"))
    return sensor


def _timed(name: str, spec, sensor, acceptance, module_sensor=None) -> MoveRun:
    w0, c0 = time.perf_counter(), time.process_time()
    result = run_loop(spec, sensor)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    records = list(module_sensor.records) if module_sensor is not None else []
    return MoveRun(name, result, score_loop(result, acceptance), records, wall, cpu,
                   sum(r.frame_s for r in records), sum(r.measure_s for r in records))


def run_move(exp, *, sensor: str | None = None, renderer=None, module_sensor=None) -> MoveRun:
    """The experiment's move with its sensor (``sensor`` overrides ``loop.sensor``).

    ``module_sensor`` (a :class:`harness.loop.rendered.ModuleSensor`) replaces the rendered one,
    e.g. the module on synthetic frames; ``renderer`` re-uses a loaded hall renderer.
    """
    section = section_of(exp)
    kind = sensor or section.sensor
    spec = loop_spec_for(exp.scenario, section)
    acceptance = sway_spec_for(section, exp.scenario.rope.length_m)
    if module_sensor is None and kind == "rendered":
        from harness.loop.rendered import rendered_sensor
        module_sensor = rendered_sensor(exp, section, renderer=renderer)
    base = module_sensor if module_sensor is not None else truth_sensor()
    name = "sensor" if module_sensor is not None else kind
    return _timed(name, spec, degrade(base, section, exp.scenario.seed), acceptance, module_sensor)


def reference_moves(exp) -> dict[str, MoveRun]:
    """``perfect`` (LQR, true angle, no latency) and ``shaper`` (ZVD, no feedback) for the same move."""
    section = section_of(exp)
    acceptance = sway_spec_for(section, exp.scenario.rope.length_m)
    spec = loop_spec_for(exp.scenario, section)
    return {"perfect": _timed("perfect", replace(spec, controller="lqr"), truth_sensor(), acceptance),
            "shaper": _timed("shaper", replace(spec, controller="zvd"), truth_sensor(), acceptance)}
