"""Paper mode: the published pipeline as it was (fixed threshold, whole-pixel edge, one edge), for comparison.

Expected values: the paper's method measures the left rope edge to the whole pixel, so on clean
frames its angle is good to a tenth of a degree or so (a 1-px step over a 120-row ROI is 0.5 deg,
averaged over rows); its fixed threshold sees nothing at a tenth of the light (the paper: "does
not work in darkness"); its first bright-to-dark transition is fooled by clutter. Those failures
are what the harness counts, so they are asserted here as behaviour, not hidden.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from rope_synth import PAPER_LAB_PIVOT_PX, Rope, RopeScene, at, render

from sensors.common import Frame
from sensors.sway import PaperParams, RopeSwaySensor, SwayCalibration

CAL = SwayCalibration(roi_rows=(200, 320), pivot_px=PAPER_LAB_PIVOT_PX)
#: whole-pixel edges over 120 rows: RMS of a few hundredths, single frames up to ~0.4 deg
PAPER_RMS_DEG, PAPER_MAX_DEG = 0.15, 0.5
ANGLES = np.linspace(-14.5, 14.5, 15)


def test_paper_mode_measures_clean_frames_to_a_tenth_of_a_degree():
    sensor = RopeSwaySensor(CAL, mode="paper")
    e = []
    for i, deg in enumerate(ANGLES):
        r = sensor.measure(render(replace(at(RopeScene(), float(deg)), seed=i)))
        assert r, r
        e.append(r.sway_deg - deg)
    e = np.array(e)
    assert np.sqrt(np.mean(e ** 2)) <= PAPER_RMS_DEG and np.abs(e).max() <= PAPER_MAX_DEG


def test_paper_mode_is_blind_at_a_tenth_of_the_light():
    """The fixed threshold (40 % of full scale) lies above a dim wall: no transition, no edge."""
    r = RopeSwaySensor(CAL, mode="paper").measure(render(at(RopeScene(illuminance=0.1), 3.0)))
    assert not r and r.reason == "rope_not_found"


@pytest.mark.parametrize("scene", [
    replace(at(RopeScene(), 2.0), column=(150.0, 162.0, 0.2)),                          # a dark pipe left of the rope
    replace(at(RopeScene(), 3.0), second_rope=Rope(1.0, pivot_px=(200.0, PAPER_LAB_PIVOT_PX[1]))),
], ids=["dark pipe", "second rope"])
def test_paper_mode_takes_the_first_dark_thing_from_the_left(scene):
    """Where refined mode keeps the angle (test_sway_refined.py), the paper's edge finder follows the clutter."""
    paper = RopeSwaySensor(CAL, mode="paper").measure(render(scene))
    refined = RopeSwaySensor(CAL).measure(render(scene))
    true = scene.rope.sway_deg
    assert refined and abs(refined.sway_deg - true) < 0.05
    assert not paper or abs(paper.sway_deg - true) > 0.5


def test_paper_threshold_is_its_one_knob():
    """Lowering the fixed threshold to suit a dim scene makes paper mode see the rope again."""
    scene = at(RopeScene(illuminance=0.1), 3.0)
    r = RopeSwaySensor(CAL, mode="paper", paper=PaperParams(threshold=0.04)).measure(render(scene))
    assert r and abs(r.sway_deg - 3.0) < PAPER_MAX_DEG


def test_paper_steps_are_timed_like_tab_3():
    r = RopeSwaySensor(CAL, mode="paper").measure(render(at(RopeScene(), 3.0)))
    assert {"roi", "threshold", "edges", "geometry", "total"} <= set(r.timings_ms)


def _noise_frame() -> Frame:
    return Frame(np.random.default_rng(11).integers(0, 256, (480, 640)).astype(np.uint8), 0.0)


@pytest.mark.parametrize("frame, reason", [
    # uniform noise: the first transition of every row sits in the first few columns, a "line" at
    # u ~ 2 px (before the fix: -0.18 deg with confidence)
    (lambda: _noise_frame(), "rope_not_found"),
    # a nearly horizontal dark band (what a transposed frame shows): 31 px wide along a row
    (lambda: render(RopeScene(rope=Rope(70.0, pivot_px=(0.0, 150.0)))), "rope_not_found"),
    # a second rope through the pivot: its left edge line was reported as the sway (-3.0 deg)
    (lambda: render(replace(at(RopeScene(), 3.0), second_rope=Rope(-3.0))), "two_candidate_lines"),
    # the wall dimmer than the fixed threshold (40 % of full scale) in part of the ROI: the first
    # transition is wherever texture crosses it (before the fix 9.8 deg for a 3 deg rope, residual 72 px)
    (lambda: render(replace(at(RopeScene(), 3.0), wall_level=0.38)), "rope_not_found"),
    (lambda: render(replace(at(RopeScene(), 3.0), wall_level=0.45)), "rope_not_found"),
], ids=["noise", "horizontal band", "second rope via pivot", "wall 38 %", "wall 45 %"])
def test_paper_mode_says_no_measurement_where_its_steps_find_no_rope(frame, reason):
    """The published steps unchanged (fixed threshold, first transition, LS line); what they find is
    checked: the dark run after the edge must be rope-wide (calibration ``rope_width_px``), the edge
    points must lie on a line, the line must pass the pivot, and one rope-wide run per row."""
    r = RopeSwaySensor(CAL, mode="paper").measure(frame())
    assert not r, r
    assert r.reason == reason and r.detail


def test_paper_mode_dust_on_the_wall_is_no_measurement_not_a_wild_angle():
    """Dust specks left of the rope take the first transition in their rows (residuals of 60-110 px
    before the fix, angles tens of degrees off): no line, no angle."""
    r = RopeSwaySensor(CAL, mode="paper").measure(render(replace(at(RopeScene(), 2.0), dust_specks=40)))
    assert not r or abs(r.sway_deg - 2.0) < PAPER_MAX_DEG


def _runs_by_loop(row: np.ndarray) -> list[tuple[int, int]]:
    """Dark runs of one binary row as (start, stop), the slow obvious way."""
    runs, c = [], 0
    while c < row.size:
        if row[c]:
            c += 1
            continue
        s = c
        while c < row.size and not row[c]:
            c += 1
        runs.append((s, c))
    return runs


def test_run_widths_agree_with_a_plain_loop():
    """The vectorised run analysis against a loop, on 300 seeded random binary images of 2-30 columns:
    the edge run starts where find_edges puts the edge, widths and rope-wide counts match."""
    from sensors.sway.paper import find_edges, run_widths
    rng = np.random.default_rng(17)
    for _ in range(300):
        b = rng.random((7, int(rng.integers(2, 31)))) < rng.random()
        first_w, n_wide = run_widths(b, (2, 4))
        col, found = find_edges(b)
        for r in range(b.shape[0]):
            edged = [(s, e) for s, e in _runs_by_loop(b[r]) if s >= 1]
            assert found[r] == bool(edged)
            if edged:
                assert col[r] == edged[0][0] and first_w[r] == edged[0][1] - edged[0][0]
            else:
                assert np.isnan(first_w[r])
            assert n_wide[r] == sum(2 <= e - s <= 4 for s, e in edged)
