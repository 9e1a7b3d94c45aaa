"""Seeded trials of the modules under test on any preset: stereo pairs at random trolley start
offsets (marker range errors, z-scores against the stated sigma) and one free sway (sway scores).

Used by the any-crane tests (``tests/sensors/test_anycrane_rendered.py``) and by
``tools/measure_anycrane.py``. At ``render.resolution_scale`` != 1 the exposures shrink by
``scale**2`` (the same lens on bigger pixels collects more light per pixel), so the DN levels stay
those of full resolution.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.experiment.pipeline import Outcome, evaluate_stereo, evaluate_sway
from harness.experiment.spec import Experiment, experiment_from_mapping

#: Trolley start offsets around the reference pose, uniform in +-this [m]: hundreds of encoder
#: counts, so the baseline's quantisation phase is random while the boards stay in both views.
MAX_START_OFFSET_M = 0.04


def trial_overrides(preset: str, *, resolution_scale: float, spp: int, extra=()) -> list[str]:
    """Overrides of one trial: spp, resolution and the exposures that keep full-resolution DN levels."""
    exp = experiment_from_mapping({"preset": preset}, overrides=list(extra))
    s2 = resolution_scale ** 2
    return [f"render.spp={spp}", f"render.resolution_scale={resolution_scale!r}",
            f"stereo_sensor.exposure_s={exp.stereo_sensor.exposure_s * s2!r}",
            f"sway_sensor.exposure_s={exp.sway_sensor.exposure_s * s2!r}"] + list(extra)


def stereo_plan(n_pairs: int, seed: int) -> list[tuple[float, int]]:
    """``(trolley start offset [m], scenario seed)`` of each pair, drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    offsets = rng.uniform(-MAX_START_OFFSET_M, MAX_START_OFFSET_M, n_pairs)
    return [(float(o), seed % 1000 + k) for k, o in enumerate(offsets)]


def stereo_trials(preset: str, *, n_pairs: int, seed: int, resolution_scale: float, spp: int,
                  extra=()) -> list[Outcome]:
    """The stereo module (refined mode) on ``n_pairs`` seeded pairs, all from one loaded hall scene."""
    from harness.render.capture import capture_stereo
    from harness.render.hall import HallRenderer
    from harness.render.renders import stereo_renders
    base = trial_overrides(preset, resolution_scale=resolution_scale, spp=spp, extra=extra)
    out, renderer = [], None
    for off, s in stereo_plan(n_pairs, seed):
        exp = experiment_from_mapping({"preset": preset}, overrides=base + [
            f"stereo.trolley_start_offset_m={off:.6f}", f"seed={s}", "modules.stereo_mode=refined"])
        if renderer is None:
            renderer = HallRenderer(exp.scenario)
        st = capture_stereo(exp.scenario, renderer, exposure_s=exp.stereo_sensor.exposure_s)
        out.append(evaluate_stereo(exp, stereo_renders(exp, renderer, st)))
    return out


@dataclass(frozen=True)
class MarkerSummary:
    """Every marker of a set of stereo outcomes: found/expected, errors [%] and z = error / sigma."""

    found: int
    expected: int
    error_pct: np.ndarray
    z: np.ndarray

    @property
    def max_abs_error_pct(self) -> float:
        return float(np.max(np.abs(self.error_pct))) if self.error_pct.size else float("nan")

    @property
    def inside_2sigma(self) -> float:
        return float(np.mean(np.abs(self.z) <= 2.0)) if self.z.size else float("nan")

    def line(self) -> str:
        return (f"found {self.found}/{self.expected}, max|err| {self.max_abs_error_pct:.3f} %, "
                f"rms {float(np.sqrt(np.mean(self.error_pct ** 2))):.3f} %, inside 2 sigma {self.inside_2sigma:.3f}")


def summarise_markers(outcomes: list[Outcome], n_markers: int) -> MarkerSummary:
    """Errors and z-scores of every found marker; a pair with no measurement counts all as missing."""
    err, z, found = [], [], 0
    for o in outcomes:
        for m in o.details.get("markers", []):
            if "error_pct" in m:
                found += 1
                err.append(m["error_pct"])
                z.append(m["error_m"] / m["uncertainty_m"])
    return MarkerSummary(found, n_markers * len(outcomes), np.array(err), np.array(z))


def free_sway_overrides(*, initial_sway_deg: float, n_frames: int, frame_rate_hz: float,
                        blur_samples: int) -> list[str]:
    """A free sway from ``initial_sway_deg`` (no drives) sampled at ``frame_rate_hz``."""
    return [f"sway_sequence.initial_sway_x_deg={initial_sway_deg!r}", f"sway_sequence.timing.n_frames={n_frames}",
            f"sway_sequence.timing.frame_rate_hz={frame_rate_hz!r}",
            f"sway_sequence.timing.blur_samples={blur_samples}", "modules.sway_mode=refined"]


def sway_trial(preset: str, *, resolution_scale: float, spp: int, extra=()) -> tuple[Experiment, Outcome]:
    """The sway module on the preset's sway sequence (``extra``: e.g. :func:`free_sway_overrides`)."""
    from harness.render.renders import render_experiment
    exp = experiment_from_mapping({"preset": preset},
                                  overrides=trial_overrides(preset, resolution_scale=resolution_scale, spp=spp,
                                                            extra=extra))
    return exp, evaluate_sway(exp, render_experiment(exp))
