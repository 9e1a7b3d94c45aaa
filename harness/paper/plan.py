"""What the paper job renders and measures: the paper's published numbers (Tab. 2, Tab. 3, Fig. 4's
slope), the plans (default and quick) and the experiments a plan expands to."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.errors import UsageError

MODES = ("paper", "refined")

#: The two rails of Tab. 2: name -> camera rotation of the second shot [mrad] (camera frame x, y, z).
#: The yaw (about the image's y axis) shifts every disparity by about fx * 1 mrad = 1.08 px.
RAILS = {"level": (0.0, 0.0, 0.0), "rotated": (0.0, 1.0, 0.0)}

RAIL_TEXT = {"level": "level rail", "rotated": "1 mrad yaw between the shots"}


@dataclass(frozen=True)
class PaperMarker:
    """One row of the paper's Tab. 2 [m]: real range, estimate and its stated ± (half a pixel)."""

    id: int
    range_real_m: float
    range_est_m: float
    uncertainty_m: float

PAPER_TAB2 = (PaperMarker(1, 2.456, 2.489, 0.096), PaperMarker(2, 2.209, 2.157, 0.072),
              PaperMarker(3, 1.953, 1.903, 0.056), PaperMarker(4, 1.713, 1.618, 0.041),
              PaperMarker(5, 1.453, 1.348, 0.028), PaperMarker(6, 1.267, 1.198, 0.022))

#: Tab. 2's RMS relative error over its six markers [%] (shared/notes/paper.md).
PAPER_TAB2_RMS_REL_PCT = 4.6

#: The paper's ``K = B f / phi`` [px m]: ``r_est^2 / (+-) = 64.5`` at half a pixel (shared/notes/paper.md §1).
PAPER_K_PX_M = 32.35

#: The paper's Tab. 3 [ms] over 500 loops: step -> (label, mean, sigma, min, max), and the series of
#: ours that times the same step (``None``: not comparable, the simulated camera has no acquisition
#: time). Step 6 is the hand-over to the controller: ours is half the datagram round trip.
PAPER_TAB3 = {
    "acquire": ("1 image acquiring", 5.38, 1.89, 4.00, 12.0),
    "roi": ("2 ROI creating", 2.96, 0.2, 2.65, 3.45),
    "threshold": ("3 threshold (binarisation)", 2.08, 0.52, 1.00, 3.00),
    "edges": ("4 edge finding", 10.35, 0.99, 9.36, 13.6),
    "geometry": ("5 geometry measure", 10.64, 0.92, 9.68, 13.0),
    "handover": ("6 variable sharing", 31.33, 1.78, 27.34, 36.3),
}

PAPER_TAB3_TOTAL_MS = {"mean": 62.74, "min": 54.03, "max": 82.35}


@dataclass(frozen=True, kw_only=True)
class PaperPlan:
    """How big one replication is: what it renders, how often, at what quality.

    ========================  ======  ==========================================================
    field                     unit    meaning
    ========================  ======  ==========================================================
    name                      -       plan name (recorded in summary.json)
    seed                      1       base seed: stereo pair k uses seed + k, the sway run seed
    stereo_pairs              1       pairs per rail (level, yaw 1 mrad), each its own seed
    trolley_offset_span_m     m       trolley start offsets spread evenly over ±span (all six
                                      markers stay in view up to ±0.08 m)
    stereo_spp                1       samples per pixel of the stereo renders
    stereo_resolution_scale   1       render.resolution_scale of the stereo renders
    sway_frames               1       frames of the free-sway run
    sway_frame_rate_hz        Hz      their frame rate
    sway_initial_deg          deg     free-sway start angle (released at rest)
    sway_spp                  1       samples per pixel of the sway frames
    sway_resolution_scale     1       render.resolution_scale of the sway frames
    timing_frames             1       frames per mode of the sway timing series (Tab. 3: 500)
    ========================  ======  ==========================================================
    """

    name: str
    seed: int = 0
    stereo_pairs: int
    trolley_offset_span_m: float = 0.08
    stereo_spp: int
    stereo_resolution_scale: float = 1.0
    sway_frames: int
    sway_frame_rate_hz: float
    sway_initial_deg: float = 10.0
    sway_spp: int
    sway_resolution_scale: float = 1.0
    timing_frames: int = 500

    def __post_init__(self):
        problems = [f"{k} = {getattr(self, k)} must be >= 1" for k in
                    ("stereo_pairs", "sway_frames", "stereo_spp", "sway_spp", "timing_frames") if getattr(self, k) < 1]
        if not 0.0 <= self.trolley_offset_span_m <= 0.5:
            problems.append(f"trolley_offset_span_m = {self.trolley_offset_span_m} must lie in [0, 0.5] m")
        if problems:
            raise UsageError("PaperPlan: " + "; ".join(problems))

    def trolley_offsets_m(self) -> list[float]:
        n, s = self.stereo_pairs, self.trolley_offset_span_m
        return [0.0] if n == 1 else [float(x) for x in np.linspace(-s, s, n)]

    def stereo_overrides(self, rail: str, k: int) -> list[str]:
        rx, ry, rz = RAILS[rail]
        return [f"seed={self.seed + k}", f"stereo.trolley_start_offset_m={self.trolley_offsets_m()[k]!r}",
                f"stereo.rotation_mrad=[{rx!r}, {ry!r}, {rz!r}]", f"render.spp={self.stereo_spp}",
                f"render.resolution_scale={self.stereo_resolution_scale!r}"]

    def sway_overrides(self) -> list[str]:
        return [f"seed={self.seed}", f"sway_sequence.initial_sway_x_deg={self.sway_initial_deg!r}",
                f"sway_sequence.timing.n_frames={self.sway_frames}",
                f"sway_sequence.timing.frame_rate_hz={self.sway_frame_rate_hz!r}",
                f"render.spp={self.sway_spp}", f"render.resolution_scale={self.sway_resolution_scale!r}"]

# Sizes measured on the 2-core machine while other people's tests ran (one full-resolution pair at
# 16 spp: 3-10 s; a sway frame at 32 spp: 3-10 s). The sway frames need >= 32 spp: at 16 spp the
# renderer's own noise spikes cross the paper mode's fixed threshold and it reads 70 deg off
# (spp are squares: the stratified sampler takes the next square anyway).
# Frame rates stay >= 10 Hz: the sway lag metric of evaluate_sway needs two frame periods within
# its 0.25 s search window. The sensor measures each frame on its own, so the rate only sets how
# densely the trace is sampled (the paper's loop ran at 16 Hz).
# The default plan renders the stereo pairs at the preset's 64 spp, where render noise stays under a
# third of the camera's (`craneval adequacy`: 0.30); --quick keeps 16 spp (about 0.6) for speed.
# The stereo pairs stay at full resolution even in --quick: at half resolution the refined
# module's marker ranges fall apart (errors of 1-100 %), which would say nothing about the paper.
PLANS: dict[str, PaperPlan] = {
    "default": PaperPlan(name="default", stereo_pairs=10, stereo_spp=64, sway_frames=30, sway_frame_rate_hz=10.0,
                         sway_spp=36),
    "quick": PaperPlan(name="quick", stereo_pairs=3, stereo_spp=16, sway_frames=16, sway_frame_rate_hz=10.0,
                       sway_spp=36, sway_resolution_scale=0.5),
}


def plan_named(name: str) -> PaperPlan:
    try:
        return PLANS[name]
    except KeyError:
        raise UsageError(f"unknown paper plan {name!r}; known: {', '.join(PLANS)}") from None


def plan_experiments(plan: PaperPlan, overrides: list[str]):
    """Every experiment of the plan, validated before anything renders (one error lists all).

    Returns the stereo experiments by ``(rail, pair)``, the sway experiment, and the overrides
    each got (the plan's, then the user's). Each experiment's exposure is then compensated for its
    render scale (:func:`harness.experiment.exposure.exposure_compensated`), a user's exposure too."""
    from harness.experiment.exposure import exposure_compensated
    from harness.experiment.spec import experiment_from_mapping
    from scenes.errors import ScenarioError
    from scenes.scenario import parse_override
    # The rails are the experiment (Tab. 2's level and yawed rail): a user rotation would replace
    # both while summary.json still labels them, so it is refused (rotation_sigma_mrad adds to them).
    for text in overrides:
        if parse_override(text)[0][:2] == ["stereo", "rotation_mrad"]:
            raise UsageError(f"override {text!r}: the paper job sets stereo.rotation_mrad itself, per rail "
                             f"({', '.join(f'{k} {list(v)} mrad' for k, v in RAILS.items())}); "
                             "use stereo.rotation_sigma_mrad for extra random rotation")
    stereo, used, problems = {}, {}, []
    for rail in RAILS:
        for k in range(plan.stereo_pairs):
            used[rail, k] = plan.stereo_overrides(rail, k) + overrides
            try:
                stereo[rail, k] = exposure_compensated(
                    experiment_from_mapping({"preset": "paper-lab"}, overrides=used[rail, k]))
            except ScenarioError as exc:
                problems += [p for p in exc.problems if p not in problems]
    used["sway"] = plan.sway_overrides() + overrides
    try:
        sway = exposure_compensated(experiment_from_mapping({"preset": "paper-lab"}, overrides=used["sway"]))
    except ScenarioError as exc:
        problems += [p for p in exc.problems if p not in problems]
    if problems:
        raise ScenarioError(problems, source="craneval paper")
    n = len(stereo["level", 0].scenario.markers.markers)
    if n != len(PAPER_TAB2):
        raise UsageError(f"the paper comparison needs the paper's {len(PAPER_TAB2)} markers; the scenario has {n}")
    return stereo, sway, used
