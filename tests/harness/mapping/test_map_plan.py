"""The whole-floor scan plan, the cells it sees (occlusion included), the scenario's obstacle set,
and that a map is never credited for cells no camera saw. No renders: ray casts only."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from harness.errors import HarnessError
from harness.mapping.run import (
    crane_reach_m,
    load_map_scenario,
    plan_from_mapping,
    reachable_floor_m,
    scan_truth,
    stereo_footprint_m,
    stop_poses,
)
from harness.metrics.mapping import SIZE_CLASSES, score_map
from scenes.scenario import scenario_from_mapping

SCENARIO = "scenes/mapping/paper-lab-objects.toml"
#: The budget of pairs for the whole paper-lab floor.
MAX_PAIRS = 40


@pytest.fixture(scope="module")
def scan():
    exp, section = load_map_scenario(SCENARIO)
    plan = plan_from_mapping(section, exp)
    truth, seen = scan_truth(exp, plan)
    return exp, plan, truth, seen


def _cells(plan):
    xs, ys = plan.grid.centres_m()
    return np.meshgrid(xs, ys)


def test_the_whole_reachable_floor_takes_at_most_40_pairs_all_in_reach(scan):
    exp, plan, _, _ = scan
    assert len(plan.stops) <= MAX_PAIRS
    (x0, x1), (y0, y1) = crane_reach_m(exp)
    xs, ys = np.array(plan.stops).T
    assert xs.min() >= x0 - 1e-9 and xs.max() <= x1 + 1e-9 and ys.min() >= y0 - 1e-9 and ys.max() <= y1 + 1e-9
    # the second shot too: one baseline further along the trolley travel, still between the runways
    c = exp.scenario.crane
    assert xs.max() + exp.scenario.stereo.baseline_m <= (exp.scenario.hall.size_m[0] - c.runway_inset_m
                                                        - c.runway_beam_m[0] / 2 - c.trolley_size_m[0] / 2) + 1e-9


def test_the_stereo_footprints_cover_the_reachable_floor(scan):
    """Geometry alone: every cell of the reachable floor lies in both shots' footprints of a stop."""
    exp, plan, _, _ = scan
    (fx0, fx1), (fy0, fy1) = stereo_footprint_m(exp)
    X, Y = _cells(plan)
    (rx0, rx1), (ry0, ry1) = reachable_floor_m(exp)
    floor = (X >= rx0) & (X <= rx1) & (Y >= ry0) & (Y <= ry1)
    covered = np.zeros(X.shape, bool)
    for x, y in plan.stops:
        covered |= (X >= x + fx0) & (X <= x + fx1) & (Y >= y + fy0) & (Y <= y + fy1)
    assert floor.mean() > 0.9 and covered[floor].all()
    assert ry0 > 0.5  # the bridge cannot bring the camera over the strip along the y = 0 wall


def test_an_empty_floor_is_seen_whole_where_the_crane_reaches():
    exp, section = load_map_scenario(SCENARIO)
    empty = replace(exp, scenario=scenario_from_mapping({"preset": "paper-lab", "stereo": {"baseline_m": 0.15}}))
    plan = plan_from_mapping(section, empty)
    truth, seen = scan_truth(empty, plan)
    X, Y = _cells(plan)
    (rx0, rx1), (ry0, ry1) = reachable_floor_m(empty)
    floor = (X >= rx0) & (X <= rx1) & (Y >= ry0) & (Y <= ry1) & (truth.shape_name == "floor")
    assert seen[floor].mean() >= 0.995  # what is missing: floor hidden behind the marker boards


def test_the_floor_behind_the_tall_crate_is_not_seen(scan):
    """The shadow rays: a floor cell near the 1.1 m crate inside both images of a pair but hidden
    from a camera by the crate (checked here by an independent slab test) is not seen."""
    exp, plan, truth, seen = scan
    crate = next(b for b in exp.scenario.objects.boxes if b.name == "tall_crate")
    lo = np.array(crate.position_m) - np.array([crate.size_m[0] / 2, crate.size_m[1] / 2, 0.0])
    hi = lo + np.array(crate.size_m)
    X, Y = _cells(plan)
    near = (np.abs(X - crate.position_m[0]) < 0.8) & (np.abs(Y - crate.position_m[1]) < 0.8) & (truth.height_m == 0)
    P = np.stack([X[near], Y[near], np.zeros(near.sum())], axis=1)
    hidden_from_all = np.ones(len(P), bool)
    for k, s in enumerate(plan.stops):
        for pose in stop_poses(exp, s, k)[1]:
            hidden_from_all &= _segment_hits_box(P, np.asarray(pose.centre_m), lo, hi) | ~_in_view(exp, pose, P)
    assert hidden_from_all.sum() >= 20  # a real shadow: 20 cells = 0.05 m^2
    assert not seen[near][hidden_from_all].any()
    assert seen[near][~hidden_from_all].mean() > 0.9


def _in_view(exp, pose, P):
    from scenes.camera import project
    from scenes.rig import camera_spec
    spec = camera_spec(exp.scenario, "stereo_camera")
    uv = project(spec, pose, P)
    return (uv[:, 0] >= 0) & (uv[:, 0] < spec.width_px) & (uv[:, 1] >= 0) & (uv[:, 1] < spec.height_px)


def _segment_hits_box(P, C, lo, hi):
    """Slab test: does the segment from each point P (n, 3) to C cross the box [lo, hi]?"""
    d = C - P
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - P) / d, (hi - P) / d
    tmin = np.nanmax(np.minimum(t0, t1), axis=1)
    tmax = np.nanmin(np.maximum(t0, t1), axis=1)
    return (tmax >= np.maximum(tmin, 1e-6)) & (tmin <= 1.0)


def test_the_scenario_has_over_a_hundred_obstacles_of_every_size_class(scan):
    """Enough true obstacles that 99 % recall or precision allows one miss and two fail."""
    _, plan, truth, seen = scan
    labels, names = truth.obstacle_labels(plan.obstacle_threshold_m)
    perfect = score_map(truth.height_m, truth.height_m, np.full(truth.height_m.shape, 0.01), seen=seen,
                        step_cells=truth.step_cells(0.01), cell_m=plan.grid.cell_m,
                        threshold_m=plan.obstacle_threshold_m, true_labels=labels)
    assert perfect.counts["true_obstacles"] >= 100
    assert perfect.recall == {c: 1.0 for c in SIZE_CLASSES} and perfect.precision == {c: 1.0 for c in SIZE_CLASSES}
    tops = [float(np.nanmax(truth.height_m[labels == k + 1])) for k, n in enumerate(names) if not n.startswith("other_")]
    assert min(tops) < 0.08 and max(tops) > 0.7
    assert sum(t >= SIZE_CLASSES["ge20cm"][0] for t in tops) >= 20
    assert sum(t < SIZE_CLASSES["ge20cm"][0] for t in tops) >= 50


def test_a_map_that_guesses_unseen_cells_is_not_credited(scan):
    """Unknown stays unknown: filling the unseen floor raises ``unseen_known_share`` and leaves
    coverage where it was; a map that knows exactly the seen cells scores 0."""
    _, plan, truth, seen = scan
    honest = np.where(seen, truth.height_m, np.nan)
    sig = np.full(honest.shape, 0.01)
    kw = {"seen": seen, "step_cells": truth.step_cells(0.01), "cell_m": plan.grid.cell_m,
          "threshold_m": plan.obstacle_threshold_m}
    a = score_map(truth.height_m, honest, sig, **kw)
    guessed = np.where(np.isfinite(truth.height_m), np.nan_to_num(honest, nan=0.0), np.nan)  # unseen -> floor
    b = score_map(truth.height_m, guessed, sig, **kw)
    assert a.unseen_known_share == 0.0 and a.coverage == 1.0
    assert b.unseen_known_share > 0.02 and b.coverage == a.coverage


def test_a_crane_that_reaches_nothing_is_refused():
    exp, section = load_map_scenario(SCENARIO)
    wide = replace(exp, scenario=replace(exp.scenario, stereo=replace(exp.scenario.stereo, baseline_m=5.0)))
    with pytest.raises(HarnessError, match="reaches no stop"):
        plan_from_mapping(section, wide)


def test_seen_agrees_with_the_renderers_own_truth_pass(scan):
    """Independent of the shadow rays: the cells where the rendered truth of both shots of a stop
    (the exact per-pixel surface points of the whole hall) lands are the cells ``seen`` marks for
    that stop, but for cells next to a step (a wall's points land beside its top)."""
    import cv2

    from harness.mapping.truth import floor_scene, seen_cells
    from harness.render.hall import HallRenderer
    from scenes.hall import moving_transforms
    from scenes.rig import camera_spec
    exp, plan, truth, _ = scan
    crate = next(b for b in exp.scenario.objects.boxes if b.name == "tall_crate")
    k, stop = min(enumerate(plan.stops), key=lambda s: abs(s[1][0] - crate.position_m[0])
                  + abs(s[1][1] + exp.scenario.stereo_camera.offset_m[1] - crate.position_m[1]))
    crane, cams = stop_poses(exp, stop, k)
    renderer = HallRenderer(exp.scenario)
    g = plan.grid
    hit = []
    for cp, pose in zip(crane, cams):
        renderer.set_shape_transforms({n: M for n, M in moving_transforms(exp.scenario, cp).items()
                                       if n.startswith(("girder_", "trolley"))})
        renderer.set_camera_pose("stereo_camera", pose)
        pos, _ = renderer.truth("stereo_camera")
        ix = np.floor((pos[..., 0] - g.x0_m) / g.cell_m).astype(int).ravel()
        iy = np.floor((pos[..., 1] - g.y0_m) / g.cell_m).astype(int).ravel()
        ok = (ix >= 0) & (ix < g.nx) & (iy >= 0) & (iy < g.ny)
        m = np.zeros((g.ny, g.nx), bool)
        m[iy[ok], ix[ok]] = True
        hit.append(m)
    rendered = hit[0] & hit[1]
    seen = seen_cells(floor_scene(exp.scenario), truth, camera_spec(exp.scenario, "stereo_camera"), [tuple(cams)])
    edge = cv2.dilate((truth.step_cells(0.01) | (truth.height_m > plan.obstacle_threshold_m)).astype(np.uint8),
                      np.ones((3, 3), np.uint8)).astype(bool)
    border = cv2.dilate(seen.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~cv2.erode(
        seen.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)  # the footprint's own edge cells
    assert seen.sum() > 500
    disagree = (seen ^ rendered) & ~edge & ~border
    iy, ix = np.nonzero(disagree)
    X, Y = _cells(plan)
    P = np.stack([X.ravel(), Y.ravel(), np.nan_to_num(truth.height_m).ravel()], axis=1)
    in_both = (_in_view(exp, cams[0], P) & _in_view(exp, cams[1], P)).reshape(X.shape)
    assert (in_both & ~rendered & ~edge & ~border).sum() >= 20  # the crate's shadow is in this stop's view
    assert disagree.sum() == 0, [(round(g.x0_m + (i + .5) * g.cell_m, 3), round(g.y0_m + (j + .5) * g.cell_m, 3),
                                  bool(seen[j, i]), str(truth.shape_name[j, i]), float(truth.height_m[j, i]))
                                 for j, i in zip(iy, ix)]


def test_a_scan_with_the_bridge_as_stereo_axis_is_refused():
    exp, section = load_map_scenario(SCENARIO)
    bridge = replace(exp, scenario=replace(exp.scenario, stereo=replace(exp.scenario.stereo, axis="bridge")))
    with pytest.raises(HarnessError, match="stereo.axis = 'bridge'"):
        plan_from_mapping(section, bridge)


def test_the_least_obstacle_width_comes_from_the_plan_and_must_be_a_width():
    exp, section = load_map_scenario(SCENARIO)
    assert plan_from_mapping(section, exp).obstacle_min_width_m == pytest.approx(0.1)  # the default
    assert plan_from_mapping({**section, "obstacle_min_width_m": 0.2}, exp).obstacle_min_width_m == 0.2
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(HarnessError, match="obstacle_min_width_m"):
            plan_from_mapping({**section, "obstacle_min_width_m": bad}, exp)
