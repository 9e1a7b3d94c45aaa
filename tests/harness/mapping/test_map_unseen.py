"""Cells the cameras cannot see stay unknown in the fused map and are not counted as covered: the
floor hidden behind the 1.1 m crate of the paper-lab scenario, mapped from the two stops that see
the crate (half resolution, 4 spp)."""
from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from harness.mapping.run import (
    load_map_scenario,
    plan_from_mapping,
    run_map,
    with_quick,
)

SCENARIO = "scenes/mapping/paper-lab-objects.toml"
#: Known gap of the stereo sensor (measured on this branch): the goods are untextured, and the
#: matcher reads some of their pixels at the floor's disparity (pair 0's columns 306-319 over 0.22 m
#: and 0.38 m goods, 1.5 to 5 px low), so their points land beyond the goods, in cells no camera sees.
GUESSES = pytest.mark.xfail(strict=True, reason="2 of 180 hidden cells get a height (0.066 and -0.090 m: untextured "
                                                "goods' pixels matched at the floor's disparity); "
                                                "unseen_known_share 0.0016 vs 0")


@pytest.fixture(scope="module")
def run():
    exp, section = load_map_scenario(SCENARIO)
    exp = with_quick(exp)
    plan = plan_from_mapping(section, exp)
    crate = next(b for b in exp.scenario.objects.boxes if b.name == "tall_crate")
    cx, cy = crate.position_m[:2]
    near = [s for s in plan.stops if abs(s[0] - cx) < 0.5 and abs(s[1] + exp.scenario.stereo_camera.offset_m[1] - cy) < 1.2]
    assert len(near) == 2, near
    return run_map(exp, replace(plan, stops=tuple(near))), (cx, cy)


def _hidden_near(run, centre, margin_cells: int):
    """Cells within 0.8 m of the crate that no pair sees, ``margin_cells`` from any seen cell."""
    r, (cx, cy) = run, centre
    xs, ys = r.plan.grid.centres_m()
    X, Y = np.meshgrid(xs, ys)
    k = 2 * margin_cells + 1
    near_seen = cv2.dilate(r.seen.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
    return (np.abs(X - cx) < 0.8) & (np.abs(Y - cy) < 0.8) & np.isfinite(r.truth.height_m) & ~near_seen


@pytest.mark.slow
@GUESSES
def test_the_floor_hidden_behind_the_crate_stays_unknown(run):
    r, centre = run
    hidden = _hidden_near(r, centre, margin_cells=1)
    assert hidden.sum() >= 20, hidden.sum()  # a real shadow (0.05 m^2 at least)
    known = np.isfinite(r.fusion.height_m[hidden])
    assert not known.any(), (int(known.sum()), int(hidden.sum()), r.fusion.height_m[hidden][known])
    assert (r.fusion.n_obs[hidden] == 0).all()


@pytest.mark.slow
def test_unseen_cells_are_not_counted_as_covered(run):
    r, centre = run
    assert r.scores.counts["n_truth"] == int((r.seen & np.isfinite(r.truth.height_m)).sum())
    assert not r.seen[_hidden_near(r, centre, margin_cells=0)].any()


@pytest.mark.slow
@GUESSES
def test_the_map_knows_nothing_where_no_camera_looked(run):
    r, _ = run
    assert r.scores.unseen_known_share == 0.0, r.scores.unseen_known_share
