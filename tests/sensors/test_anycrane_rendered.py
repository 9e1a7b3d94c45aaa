"""The production modules (refined mode) on halls nobody tuned them for: the any-crane bounds.

``industrial-bay`` and ``coil-store`` (20 x 40 m bay, 1920 x 1200 stereo camera 8.5 m up, 0.15 m
squares at 4.5-8.8 m) and a nine-board layout of ``paper-lab``; the sensors get everything from
their calibration (``harness/experiment/calibration.py``). The trials are
``harness/experiment/trials.py``: seeded trolley start offsets, and one free sway.

Resolution: the bay's stereo pairs render at half resolution (960 x 600, with the exposure scaled
by 1/4 so that the DN levels are full resolution's; the geometry scales: 9-17 px squares instead
of 18-35 px), which is what this 2-core machine affords for 10 pairs per preset (~20 s a pair);
the sway camera (640 x 480) and paper-lab render at full resolution.
"""
from __future__ import annotations

import numpy as np
import pytest

from harness.experiment.spec import experiment_from_mapping
from harness.experiment.trials import free_sway_overrides, stereo_trials, summarise_markers, sway_trial

pytestmark = pytest.mark.slow

#: The any-crane bounds: every marker's range error [%], the share of true ranges
#: inside +-2 sigma, the pairs, and the sway RMSE over a free sway [deg].
MAX_ERR_PCT = 0.3
MIN_COVERAGE_2SIGMA = 0.95
N_PAIRS = 10
MAX_SWAY_RMSE_DEG = 0.02
#: paper-lab's own bound on every marker (tests/sensors/test_stereo_rendered.py), for nine boards.
PAPER_LAB_MAX_ERR_PCT = 0.5
SEED = 20240404
SPP = 16
BAY_SCALE = 0.5

#: Nine boards on a 3 x 3 grid of the paper-lab view, 2.45 m (top left) to 1.45 m (bottom right).
NINE_BOARDS = "markers.markers=[" + ", ".join(
    f"{{ range_m = {r}, image_target_px = [{u}, {v}] }}"
    for r, (v, u) in zip((2.45, 2.3, 2.15, 2.0, 1.85, 1.75, 1.65, 1.55, 1.45),
                         [(v, u) for v in (95.0, 235.0, 375.0) for u in (105.0, 320.0, 535.0)])) + "]"


def _n_markers(preset, extra=()):
    return len(experiment_from_mapping({"preset": preset}, overrides=list(extra)).scenario.markers.markers)


def _check_markers(outcomes, n_markers, max_err_pct):
    s = summarise_markers(outcomes, n_markers)
    print(s.line())
    for o in outcomes:
        print("  errors [%]", [round(m.get("error_pct", np.nan), 3) for m in o.details.get("markers", [])])
    assert len(outcomes) >= N_PAIRS
    assert s.found == s.expected, [o.details.get("stereo.reason") for o in outcomes]
    assert s.max_abs_error_pct <= max_err_pct
    assert s.inside_2sigma >= MIN_COVERAGE_2SIGMA
    return s


@pytest.mark.parametrize("preset", ["industrial-bay", "coil-store"])
def test_bay_markers_meet_the_any_crane_bounds(preset):
    outs = stereo_trials(preset, n_pairs=N_PAIRS, seed=SEED, resolution_scale=BAY_SCALE, spp=SPP)
    _check_markers(outs, _n_markers(preset), MAX_ERR_PCT)
    if preset == "coil-store":  # the goods give the height map relief; its bound is the mapping requirement's
        for o in outs:
            assert np.isfinite(o.metrics["heightmap.rmse_m"]) and o.metrics["heightmap.coverage"] > 0


def test_nine_boards_on_paper_lab_are_all_found_and_ranged():
    """A board whose lower margin touches the staff (bottom middle) once got a column fit 0.35 px
    off (1.6 % range error at 3.4 sigma); the corners' disparity now vetoes such a fit."""
    outs = stereo_trials("paper-lab", n_pairs=N_PAIRS, seed=SEED, resolution_scale=1.0, spp=SPP,
                         extra=[NINE_BOARDS])
    _check_markers(outs, 9, PAPER_LAB_MAX_ERR_PCT)


def test_bay_free_sway_meets_the_rmse_bound():
    """A free sway from 10 deg on the bay's 4 m rope (period 4.0 s), 12 frames at 3 Hz with motion
    blur: the pivot lies 1441 px above the ROI middle, where the free line's tilt error (0.045 deg
    rms) once made the pivot gate reject a correct pivot (RMSE 0.034 deg)."""
    _, out = sway_trial("industrial-bay", resolution_scale=1.0, spp=SPP,
                        extra=free_sway_overrides(initial_sway_deg=10.0, n_frames=12, frame_rate_hz=3.0,
                                                  blur_samples=2))
    m = out.metrics
    print({k: round(v, 5) for k, v in m.items()})
    truth = np.asarray(out.details["sway_true_deg"])
    assert truth.max() > 9.9 and truth.min() < -9.5  # a whole swing, both turning points
    assert m["sway.dropout_rate"] == 0.0
    assert m["sway.rmse_deg"] <= MAX_SWAY_RMSE_DEG
