"""The experiment file's ``[loop]`` section: one anti-sway move, its controller, its sensor and its spec.

An experiment without a ``[loop]`` section is not a loop experiment (``Experiment.loop is None``);
``craneval loop`` then uses :class:`LoopSection`'s defaults. Validated like the scenario's sections
(:mod:`scenes.spec`: unknown keys, wrong types and out-of-range values are errors naming the key).

The plant is the default industrial crane (:class:`scenes.crane_dynamics.CraneDynamicsSpec`, 10 m
of rope) Froude-scaled to the scenario's ``rope.length_m`` (:func:`crane_for`), with the scenario's
``sway_sequence.damping_ratio``; the acceptance spec is scaled the same way (:func:`sway_spec_for`).
In the hall the move is centred on the scenario's trolley position: loop x = 0 is hall x
``crane.trolley_x_m - distance_m / 2`` (:func:`hall_start_x_m`), so a move fits the hall.

The sensor in the loop (``sensor``):

* ``"rendered"``: the sway camera's view of the current state, rendered (``spp``), through the
  EMVA 1288 camera model, read by the module under test (:mod:`harness.loop.rendered`);
* ``"truth"``: the true angle (the perfect-sensor reference).

Either can be degraded by the sensor-error wrappers of :mod:`harness.loop.run`: ``added_latency_s``
(unknown to the controller when ``latency_known`` is false: the reading is stamped on arrival),
``noise_sigma_deg`` and ``dropout_fraction`` (seeded by the scenario seed).

Latency of the rendered sensor: exposure / 2 (the stamp is the middle of the exposure) plus the
module's ``measure`` wall time, measured per frame (``latency_s = -1``, the default), or a fixed
``latency_s`` (>= 0) in place of both, for runs that must repeat bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from harness.loop.run import LoopSpec
from harness.loop.scores import SwaySpec
from scenes.crane_dynamics import CraneDynamicsSpec
from scenes.spec import param

__all__ = ["LoopSection", "AcceptanceSection", "crane_for", "loop_spec_for", "sway_spec_for", "hall_start_x_m",
           "SENSORS", "MEASURED_LATENCY"]

#: What ``loop.sensor`` may name.
SENSORS = ("rendered", "truth")
#: ``loop.latency_s`` value that means "measure the module's latency per frame".
MEASURED_LATENCY = -1.0


@dataclass(frozen=True, kw_only=True)
class AcceptanceSection:
    """The acceptance spec at its own rope length; Froude-scaled to the scenario's rope."""

    band_m: float = param(0.05, unit="m", gt=0.0, doc="sway band at the hook after the stop")
    within_s: float = param(5.0, unit="s", gt=0.0, doc="time after the halt to be inside the band for good")
    rope_length_m: float = param(10.0, unit="m", gt=0.0, doc="rope length the band and time are stated at")


@dataclass(frozen=True, kw_only=True)
class LoopSection:
    """One move of the closed loop (module docstring)."""

    controller: Literal["none", "zv", "zvd", "lqr"] = param("lqr", doc="reference controller")
    sensor: Literal["rendered", "truth"] = param("rendered", doc="the sway sensor in the loop")
    distance_m: float = param(3.0, unit="m", range=(-100.0, 100.0), doc="trolley travel (signed)")
    start_s: float = param(0.5, unit="s", range=(0.0, 60.0), doc="when the move starts")
    duration_s: float = param(0.0, unit="s", range=(0.0, 600.0), doc="simulated time; 0 = move + 6 periods")
    control_period_s: float = param(0.01, unit="s", gt=0.0, range=(None, 0.1), doc="controller tick")
    sensor_period_s: float = param(0.05, unit="s", gt=0.0, range=(None, 1.0), doc="sway camera frame period")
    step_s: float = param(1e-3, unit="s", gt=0.0, range=(None, 0.02), doc="simulator step")
    between_readings: Literal["predict", "hold"] = param("predict", doc="LQR sway state between readings")
    spp: int = param(1, range=(1, 4096), doc="samples per pixel of the rendered frames (adequacy-checked)")
    latency_s: float = param(MEASURED_LATENCY, unit="s", range=(-1.0, 10.0),
                             doc="rendered sensor latency; -1 = exposure/2 + measured module time")
    added_latency_s: float = param(0.0, unit="s", range=(0.0, 10.0), doc="extra sensor delay")
    latency_known: bool = param(True, doc="the extra delay is stamped (known to the controller)")
    noise_sigma_deg: float = param(0.0, unit="deg", range=(0.0, 10.0), doc="white noise added to readings")
    dropout_fraction: float = param(0.0, unit="1", range=(0.0, 1.0), doc="share of readings dropped")
    acceptance: AcceptanceSection = param(AcceptanceSection(), doc="acceptance spec")

    def __post_init__(self) -> None:
        if self.distance_m == 0.0:
            raise ValueError("distance_m = 0.0; expected a non-zero travel")
        if not (self.latency_s == MEASURED_LATENCY or self.latency_s >= 0.0):
            raise ValueError(f"latency_s = {self.latency_s!r}; expected -1 (measured) or >= 0 s")


def crane_for(rope_length_m: float, damping_ratio: float, step_s: float) -> CraneDynamicsSpec:
    """The default industrial crane Froude-scaled to ``rope_length_m``, with ``damping_ratio``."""
    return CraneDynamicsSpec(damping_ratio=damping_ratio).froude_scaled(rope_length_m, step_s=step_s)


def loop_spec_for(scn, section: LoopSection) -> LoopSpec:
    """The :class:`harness.loop.run.LoopSpec` of a scenario's move."""
    crane = crane_for(scn.rope.length_m, scn.sway_sequence.damping_ratio, section.step_s)
    return LoopSpec(crane=crane, distance_m=section.distance_m, controller=section.controller,
                    start_s=section.start_s, control_period_s=section.control_period_s,
                    sensor_period_s=section.sensor_period_s, duration_s=section.duration_s,
                    between_readings=section.between_readings)


def sway_spec_for(section: LoopSection, rope_length_m: float) -> SwaySpec:
    """The acceptance spec, Froude-scaled to ``rope_length_m``."""
    a = section.acceptance
    return SwaySpec(a.band_m, a.within_s, a.rope_length_m).scaled_to(rope_length_m)


def hall_start_x_m(scn, section: LoopSection) -> float:
    """Hall x of the trolley at loop x = 0: the move centred on ``crane.trolley_x_m``; a move that
    leaves the hall (the trolley frame beyond a wall) is a ValueError naming the travel."""
    x0 = scn.crane.trolley_x_m - section.distance_m / 2.0
    half = scn.crane.trolley_size_m[0] / 2.0
    lo, hi = half, scn.hall.size_m[0] - half
    ends = sorted((x0, x0 + section.distance_m))
    if ends[0] < lo or ends[1] > hi or not math.isfinite(x0):
        raise ValueError(f"loop.distance_m = {section.distance_m!r}: the move from x = {ends[0]:.3g} to "
                         f"{ends[1]:.3g} m leaves the hall (trolley centre within {lo:.3g} ... {hi:.3g} m)")
    return x0
