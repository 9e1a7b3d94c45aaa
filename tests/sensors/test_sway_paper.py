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
