"""Exact truth maps by ray casting down: the floor, a box of known pose, a lying cylinder's profile,
all given as the scenario's ``[objects]``; the true obstacles are those objects, by name."""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.mapping.truth import truth_map
from scenes.scenario import load_preset, scenario_from_mapping
from sensors.stereo.mapping import MapGrid

#: The truth is a float32 ray cast: heights exact to float32 rounding at a few metres.
RAY_TOL_M = 1e-5
OBJECTS = {
    "boxes": [{"name": "box", "position_m": [1.0, 1.01, 0.0], "size_m": [0.4, 0.3, 0.25]},  # no cell centre on an edge
              {"name": "yawed", "position_m": [2.0, 1.0, 0.0], "size_m": [0.4, 0.2, 0.1], "yaw_deg": 30.0}],
    "cylinders": [{"name": "tube", "position_m": [1.0, 2.0, 0.0], "radius_m": 0.1, "length_m": 0.6, "axis": "x"}],
}


@pytest.fixture(scope="module")
def truth():
    scn = scenario_from_mapping({"preset": "paper-lab", "objects": OBJECTS})
    grid = MapGrid.covering((0.5, 2.5), (0.5, 2.5), 0.02)
    return truth_map(scn, grid, supersample=2)


def _centres(grid):
    xs, ys = grid.centres_m()
    return np.meshgrid(xs, ys)


def test_box_gives_its_height_and_footprint(truth):
    X, Y = _centres(truth.grid)
    inside = (np.abs(X - 1.0) < 0.2) & (np.abs(Y - 1.01) < 0.15)
    assert inside.sum() == 20 * 15
    assert np.allclose(truth.height_m[inside], 0.25, atol=RAY_TOL_M)
    assert set(truth.shape_name[inside]) == {"obj_box"}
    ring = ~inside & (np.abs(X - 1.0) < 0.3) & (np.abs(Y - 1.01) < 0.25)
    assert np.allclose(truth.height_m[ring], 0.0, atol=RAY_TOL_M)


def test_yawed_box_footprint_is_rotated(truth):
    X, Y = _centres(truth.grid)
    a = math.radians(30.0)
    u = (X - 2.0) * math.cos(a) + (Y - 1.0) * math.sin(a)
    v = -(X - 2.0) * math.sin(a) + (Y - 1.0) * math.cos(a)
    inside = (np.abs(u) < 0.2 - 0.015) & (np.abs(v) < 0.1 - 0.015)
    outside = (np.abs(u) > 0.2 + 0.015) | (np.abs(v) > 0.1 + 0.015)
    near = (np.abs(X - 2.0) < 0.4) & (np.abs(Y - 1.0) < 0.4)
    assert np.allclose(truth.height_m[inside], 0.1, atol=RAY_TOL_M)
    assert np.allclose(truth.height_m[outside & near], 0.0, atol=RAY_TOL_M)


def test_lying_cylinder_gives_its_profile(truth):
    X, Y = _centres(truth.grid)
    over = (np.abs(X - 1.0) < 0.28) & (np.abs(Y - 2.0) < 0.1)
    dy = Y[over] - 2.0
    expected = 0.1 + np.sqrt(0.1 ** 2 - dy ** 2)
    assert np.abs(truth.height_m[over] - expected).max() < 1e-4  # Mitsuba's cylinder intersection in float32
    assert expected.min() < 0.15  # the profile really varies across the cells tested


def test_floor_is_zero_and_step_cells_marked(truth):
    X, Y = _centres(truth.grid)
    far = (np.abs(X - 1.0) > 0.4) & (np.abs(X - 2.0) > 0.4) & (np.abs(Y - 2.0) > 0.3) & (Y > 1.5)
    far &= truth.shape_name == "floor"
    assert far.sum() > 300
    assert np.all(truth.height_m[far] == pytest.approx(0.0, abs=RAY_TOL_M))
    steps = truth.step_cells(0.01)
    # the axis-aligned box's edges lie on cell boundaries: no cell straddles them
    assert not steps[(np.abs(X - 1.0) < 0.3) & (np.abs(Y - 1.01) < 0.25)].any()
    # the yawed box's edges cross cells: those (and only cells near an edge) are step cells
    a = math.radians(30.0)
    u = (X - 2.0) * math.cos(a) + (Y - 1.0) * math.sin(a)
    v = -(X - 2.0) * math.sin(a) + (Y - 1.0) * math.cos(a)
    edge_dist = np.maximum(np.abs(u) - 0.2, np.abs(v) - 0.1)  # signed distance to the rectangle (outside > 0)
    near_edge = np.abs(edge_dist) < 0.02 * 0.75  # half a cell diagonal
    yawed = (np.abs(X - 2.0) < 0.4) & (np.abs(Y - 1.0) < 0.4)
    # 2 x 2 sub-rays catch a crossing edge in at least half the cells it crosses (one per cell length)
    assert steps[yawed].sum() >= 0.5 * 2 * (0.4 + 0.2) / 0.02
    assert not steps[yawed & ~near_edge].any()


def test_the_crane_rig_and_ceiling_do_not_hide_the_floor():
    # under a bridge girder (y = 5 - 0.25) and a runway beam (x = 0.3): floor, not steel at 2.75 m
    scn = load_preset("paper-lab")
    grid = MapGrid(0.2, 4.7, 0.02, 10, 5)
    t = truth_map(scn, grid)
    assert np.allclose(t.height_m, 0.0, atol=RAY_TOL_M)
    assert set(t.shape_name.ravel()) == {"floor"}


def test_true_obstacles_are_the_scenario_objects_by_name(truth):
    labels, names = truth.obstacle_labels(0.03)
    objects = [n for n in names if not n.startswith("other_")]
    assert objects == ["box", "tube", "yawed"]
    X, Y = _centres(truth.grid)
    box = labels == names.index("box") + 1
    assert box.sum() == 20 * 15 and np.all((np.abs(X[box] - 1.0) < 0.2) & (np.abs(Y[box] - 1.01) < 0.15))
    # the tube's cap discs are its parts: one label; only its cells above the threshold
    tube = labels == names.index("tube") + 1
    assert set(truth.shape_name[tube]) <= {"obj_tube", "obj_tube__cap0", "obj_tube__cap1"}
    assert np.all(truth.height_m[tube] > 0.03)
    assert np.all(labels[truth.height_m <= 0.03] == 0)
