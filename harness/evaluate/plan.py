"""How big one ``craneval evaluate`` run is, and the experiments it expands to for any scenario.

Unlike ``craneval paper`` nothing here knows the paper's hall: the scenario file gives the scene,
the cameras, the markers (any number) and the modules under test; the plan only says how many
stereo pairs (trolley offsets x seeds) and sway frames to render, and at what quality.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.errors import UsageError
from harness.experiment.exposure import exposure_compensated


@dataclass(frozen=True, kw_only=True)
class EvaluatePlan:
    """The size of one evaluation.

    ========================  ======  ==========================================================
    field                     unit    meaning
    ========================  ======  ==========================================================
    name                      -       plan name (recorded in summary.json)
    stereo_pairs              1       stereo pairs; pair k has seed ``scenario.seed + k`` and a
                                      trolley start offset spread evenly over ±span
    trolley_offset_span_m     m       that span, added to ``stereo.trolley_start_offset_m``
    stereo_spp                1       ``render.spp`` of the stereo renders
    sway_frames               1       frames of the sway sequence
    sway_frame_rate_hz        Hz      their frame rate
    sway_spp                  1       ``render.spp`` of the sway frames
    sway_resolution_scale     1       ``render.resolution_scale`` of the sway frames
    free_sway_deg             deg     start angle of a free sway, used only when the scenario's
                                      ``sway_sequence`` has no motion (no start angle, rate or move)
    free_sway_y_deg           deg     the same free sway's start angle in y where the scenario's
                                      down-looking rig is on (``downlook.enabled``): a 2-axis sway,
                                      so that the side camera's cross-axis error shows
    ========================  ======  ==========================================================

    The user's ``-s`` overrides come after the plan's, so ``-s render.spp=4`` or
    ``-s render.resolution_scale=0.25`` shrink a run further.
    """

    name: str
    stereo_pairs: int
    trolley_offset_span_m: float = 0.05
    stereo_spp: int
    sway_frames: int
    sway_frame_rate_hz: float = 10.0
    sway_spp: int
    sway_resolution_scale: float = 1.0
    free_sway_deg: float = 5.0
    free_sway_y_deg: float = 3.0

    def __post_init__(self):
        problems = [f"{k} = {getattr(self, k)} must be >= 1" for k in
                    ("stereo_pairs", "stereo_spp", "sway_frames", "sway_spp") if getattr(self, k) < 1]
        if not 0.0 <= self.trolley_offset_span_m <= 0.5:
            problems.append(f"trolley_offset_span_m = {self.trolley_offset_span_m} must lie in [0, 0.5] m")
        if problems:
            raise UsageError("EvaluatePlan: " + "; ".join(problems))

    def trolley_offsets_m(self) -> list[float]:
        n, s = self.stereo_pairs, self.trolley_offset_span_m
        return [0.0] if n == 1 else [float(x) for x in np.linspace(-s, s, n)]


# Frame rates stay >= 10 Hz: the sway lag metric needs two frame periods in its 0.25 s window.
# The sway frames keep >= 32 spp (render noise: harness.paper.plan's note); the stereo pairs stay
# at the scenario's resolution (marker ranging needs the pixels). --quick renders the pairs at 4 spp
# (measured, refined modules, 3 pairs: paper-lab marker RMS 0.092 % at 4 spp vs 0.056 % at 16,
# industrial-bay 0.026 % vs 0.019 %, every estimate inside its ±2σ at both; the 1920x1200
# industrial-bay run took 133 s instead of 283 s on the loaded 2-core machine).
PLANS: dict[str, EvaluatePlan] = {
    "default": EvaluatePlan(name="default", stereo_pairs=10, stereo_spp=64, sway_frames=30, sway_spp=36),
    "quick": EvaluatePlan(name="quick", stereo_pairs=3, stereo_spp=4, sway_frames=12, sway_spp=36,
                          sway_resolution_scale=0.5),
}


def plan_named(name: str) -> EvaluatePlan:
    try:
        return PLANS[name]
    except KeyError:
        raise UsageError(f"unknown evaluate plan {name!r}; known: {', '.join(PLANS)}") from None


def _has_motion(seq) -> bool:
    return bool(seq.initial_sway_x_deg or seq.initial_sway_y_deg or seq.initial_rate_x_deg_s
                or seq.initial_rate_y_deg_s or seq.trolley_moves or seq.bridge_moves or seq.hoist_moves)


def plan_experiments(plan: EvaluatePlan, data: dict, source: str, overrides: list[str]):
    """Every experiment of the plan from the scenario mapping ``data``, validated before anything
    renders (one error lists every problem). Returns (stereo experiments, sway experiment, the
    overrides each got: the plan's, then the user's)."""
    from harness.experiment.spec import experiment_from_mapping
    from scenes.errors import ScenarioError
    try:
        base = experiment_from_mapping(data, source=source, overrides=overrides)
    except ScenarioError as exc:
        raise ScenarioError(exc.problems, source=source) from None
    start = base.scenario.stereo.trolley_start_offset_m
    used, stereo = {}, []
    for k, off in enumerate(plan.trolley_offsets_m()):
        used[k] = [f"seed={base.scenario.seed + k}", f"stereo.trolley_start_offset_m={start + off!r}",
                   f"render.spp={plan.stereo_spp}"] + overrides
    sway_plan = [f"sway_sequence.timing.n_frames={plan.sway_frames}",
                 f"sway_sequence.timing.frame_rate_hz={plan.sway_frame_rate_hz!r}", f"render.spp={plan.sway_spp}"]
    if not _has_motion(base.scenario.sway_sequence):
        sway_plan.append(f"sway_sequence.initial_sway_x_deg={plan.free_sway_deg!r}")
        if base.scenario.downlook.enabled:
            sway_plan.append(f"sway_sequence.initial_sway_y_deg={plan.free_sway_y_deg!r}")
    # last: the plan's sway scale multiplies the scale the user's overrides left
    scale = base.scenario.render.resolution_scale * plan.sway_resolution_scale
    used["sway"] = sway_plan + overrides + [f"render.resolution_scale={scale!r}"]
    problems = []
    for key, ov in used.items():
        try:
            exp = exposure_compensated(experiment_from_mapping(data, source=source, overrides=ov))
        except ScenarioError as exc:
            problems += [p for p in exc.problems if p not in problems]
            continue
        if key == "sway":
            sway = exp
        else:
            stereo.append(exp)
    if problems:
        raise ScenarioError(problems, source=source)
    return stereo, sway, used
