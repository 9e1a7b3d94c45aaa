"""Refined motion stereo on rendered pairs: the paper-lab markers ranged from two snapshots sensed by
the camera model.

Each pair is the paper-lab scenario (no haze) at a random trolley start position, which changes the
encoder quantisation of the 30 mm baseline, rendered at full resolution (640 x 480) at
:data:`SPP` samples per pixel and sensed by the scenario's EMVA camera (8 bit; the boards' white
squares saturate at this exposure, which is what the column fit in ``sensors/stereo/markers.py`` is
for). The rotated set adds a random rotation of up to :data:`MAX_ROTATION_MRAD` per axis between
the shots. Both modes are scored on the same renders, so paper mode shows where the paper's error
came from. The targets are the refined-mode requirements; the truths are the harness's
(``harness/render/truth.py``), never seen by the module.

All pairs share one loaded hall scene (``HallRenderer``): the start offset, the rotation and the
seed only move the camera and reseed the noise, and moving a camera by parameter updates is what
the renderer is built for (no rebuild, no recompile; ``shared/notes/mitsuba.md``).
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.experiment.pipeline import evaluate_stereo
from harness.experiment.spec import experiment_from_mapping
from harness.render.capture import capture_stereo
from harness.render.hall import HallRenderer
from harness.render.renders import stereo_renders

pytestmark = pytest.mark.slow

#: Required: every marker's range error without rotation [%] (the paper: up to 7.2 %).
MAX_ERR_PCT = 0.5
#: Required: RMS range error over all markers and start positions without rotation [%].
MAX_RMS_PCT = 0.3
#: Required: share of the true ranges inside +-2 sigma of the stated uncertainty.
MIN_COVERAGE_2SIGMA = 0.95
#: Required: every marker's range error with up to 2 mrad of rotation between the shots [%].
MAX_ERR_ROTATED_PCT = 1.0
#: Required: at least this many random trolley start positions.
N_POSITIONS = 10
#: Rotated pairs (each at its own start position and rotation).
N_ROTATED = 6
#: Largest rotation per axis between the shots [mrad], drawn uniformly in +-this.
MAX_ROTATION_MRAD = 2.0
#: Start offsets of the trolley around the reference pose, uniform in +-this [m] (about 250 counts,
#: so the baseline's quantisation phase is random; the boards stay well inside both views).
MAX_START_OFFSET_M = 0.04
#: Samples per pixel: 16 is what the module needs (its sigmas include the Monte-Carlo noise; the
#: marker errors at 64 and 256 spp are the same within 0.05 %) and keeps a pair at about 6 s.
SPP = 16
#: The estimated rotation, every axis [mrad]. The module reports the rotation of the contract
#: (``X_cam2 = R (X_cam1 - t)``, ``sensors/stereo/contract.py``); the scored details give the truth
#: in that convention too (``harness/pipeline.py`` negates the second camera's own turn).
ROT_TOL_MRAD = 0.15
#: Paper mode (whole pixels, no rectification) on the same renders: "several percent".
PAPER_MIN_WORST_PCT = 2.0
PAPER_MIN_RMS_PCT = 1.0
#: Required: an order of magnitude better than the paper, refined RMS / paper RMS at most this.
MAX_RMS_RATIO_TO_PAPER = 0.1
#: The seed of the start positions, rotations and per-pair scenario seeds.
SEED = 20240404


def _plan():
    rng = np.random.default_rng(SEED)
    offsets = rng.uniform(-MAX_START_OFFSET_M, MAX_START_OFFSET_M, N_POSITIONS + N_ROTATED)
    rotations = rng.uniform(-MAX_ROTATION_MRAD, MAX_ROTATION_MRAD, (N_ROTATED, 3))
    plan = []
    for k, off in enumerate(offsets):
        rot = rotations[k - N_POSITIONS] if k >= N_POSITIONS else np.zeros(3)
        plan.append((float(off), [float(v) for v in rot], SEED % 1000 + k))
    return plan


def _experiment(offset_m: float, rotation_mrad: list[float], seed: int, mode: str = "refined"):
    return experiment_from_mapping({"preset": "paper-lab"}, overrides=[
        f"stereo.trolley_start_offset_m={offset_m:.6f}",
        "stereo.rotation_mrad=[" + ",".join(f"{v:.6f}" for v in rotation_mrad) + "]",
        f"seed={seed}", f"render.spp={SPP}", f"modules.stereo_mode={mode}"])


@pytest.fixture(scope="module")
def scored():
    """Per pair: (refined outcome, paper outcome, rotated?). Rendered once, scored twice."""
    out = []
    renderer = None
    for k, (off, rot, seed) in enumerate(_plan()):
        exp = _experiment(off, rot, seed)
        if renderer is None:
            renderer = HallRenderer(exp.scenario)
        st = capture_stereo(exp.scenario, renderer, exposure_s=exp.stereo_sensor.exposure_s)
        renders = stereo_renders(exp, renderer, st)
        paper = dataclasses.replace(exp, modules=dataclasses.replace(exp.modules, stereo_mode="paper"))
        out.append((evaluate_stereo(exp, renders), evaluate_stereo(paper, renders), k >= N_POSITIONS))
    return out


def _errors(outcomes):
    """Relative range errors [%] and z-scores (error / stated sigma) of every marker, and the count found."""
    err, z, found, total = [], [], 0, 0
    for o in outcomes:
        for m in o.details["markers"]:
            total += 1
            if "error_pct" in m:
                found += 1
                err.append(m["error_pct"])
                z.append(m["error_m"] / m["uncertainty_m"])
    return np.array(err), np.array(z), found, total


def _report(label, err, z):
    print(f"{label}: n={err.size} max|err|={np.max(np.abs(err)):.3f}% rms={np.sqrt(np.mean(err ** 2)):.3f}% "
          f"inside 2 sigma={np.mean(np.abs(z) <= 2):.3f} rms z={np.sqrt(np.mean(z ** 2)):.2f}")


def test_every_marker_is_found_in_every_pair(scored):
    for refined, paper, _ in scored:
        for o in (refined, paper):
            assert len(o.details["markers"]) == 6 and all("error_pct" in m for m in o.details["markers"]), \
                o.details["markers"]


def test_refined_mode_without_rotation_meets_the_range_bounds(scored):
    plain = [r for r, _, rotated in scored if not rotated]
    assert len(plain) >= N_POSITIONS
    err, z, found, total = _errors(plain)
    _report("refined, no rotation", err, z)
    for r in plain:
        print("  errors [%]", np.round([m["error_pct"] for m in r.details["markers"]], 3),
              "baseline", r.details["baseline"])
    assert found == total
    assert np.max(np.abs(err)) <= MAX_ERR_PCT
    assert np.sqrt(np.mean(err ** 2)) <= MAX_RMS_PCT
    assert np.mean(np.abs(z) <= 2.0) >= MIN_COVERAGE_2SIGMA


def test_refined_mode_with_rotation_meets_the_range_bounds(scored):
    rotated = [r for r, _, rot in scored if rot]
    err, z, found, total = _errors(rotated)
    _report("refined, rotated", err, z)
    for r in rotated:
        print("  errors [%]", np.round([m["error_pct"] for m in r.details["markers"]], 3),
              "rotation", np.round(np.asarray(r.details["rotation_rad"]) * 1e3, 3),
              "true", np.round(np.asarray(r.details["true_rotation_rad"]) * 1e3, 3))
    assert found == total
    assert np.max(np.abs(err)) <= MAX_ERR_ROTATED_PCT
    assert np.mean(np.abs(z) <= 2.0) >= MIN_COVERAGE_2SIGMA
    for r in rotated:
        est, true = np.asarray(r.details["rotation_rad"]), np.asarray(r.details["true_rotation_rad"])
        assert np.max(np.abs(est - true)) * 1e3 <= ROT_TOL_MRAD, (est, true)


def test_paper_mode_lands_in_the_papers_regime(scored):
    """Whole pixels and no rectification: several percent, as in the paper's Tab. 2; refined mode is
    at least an order of magnitude better on the same renders."""
    for rotated in (False, True):
        paper_err, *_ = _errors([p for _, p, rot in scored if rot == rotated])
        refined_err, *_ = _errors([r for r, _, rot in scored if rot == rotated])
        rms_paper, rms_refined = np.sqrt(np.mean(paper_err ** 2)), np.sqrt(np.mean(refined_err ** 2))
        print(f"paper mode, {'rotated' if rotated else 'no rotation'}: max|err|={np.max(np.abs(paper_err)):.2f}% "
              f"rms={rms_paper:.2f}%; refined rms={rms_refined:.3f}%")
        assert np.max(np.abs(paper_err)) >= PAPER_MIN_WORST_PCT
        assert rms_paper >= PAPER_MIN_RMS_PCT
        assert rms_refined <= MAX_RMS_RATIO_TO_PAPER * rms_paper
