"""Fusion of many pairs into one height / obstacle map, on exact synthetic depth."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from sensors.stereo.map_output import export_map_ply, obstacle_map, save_height_png
from sensors.stereo.mapping import FusionConfig, MapFusion, MapGrid
from tests.sensors.map_synth import CAMERA_Z_M, calibration, depth_over_boxes, result, with_outliers

#: A box (x0, y0, x1, y1, top) and a low slab on the floor [m].
BOXES = [(1.0, 1.0, 1.4, 1.3, 0.25), (2.2, 0.6, 2.5, 0.9, 0.06)]
#: Camera stops (centre x, y) of a 3 x 2 raster with overlap.
STOPS = [(x, y) for y in (0.8, 1.5) for x in (1.0, 1.8, 2.6)]
#: Exact depth: fused heights agree with the planes to the height quantum and the median's choice.
EXACT_TOL_M = 1e-3


def _grid():
    return MapGrid.covering((0.0, 3.5), (0.0, 2.5), 0.05)


def _fuse(cal, *, outliers=0.0, extra=(), offsets_px=(0.0,) * len(STOPS), roll_px=0.0, config=None):
    fusion = MapFusion(_grid(), cal, config)
    for k, (x, y) in enumerate(STOPS):
        c = (x, y, CAMERA_Z_M)
        d = depth_over_boxes(cal, c, BOXES)
        if outliers:
            d = with_outliers(d, outliers, seed=k)
        fusion.add_pair(result(d, c, cal=cal, offset_px=offsets_px[k], roll_px=roll_px * (-1) ** k))
    for c_true, c_told, scale in extra:
        fusion.add_pair(result(depth_over_boxes(cal, c_true, BOXES) * scale, c_told, cal=cal))
    return fusion


def _interior(grid, box, margin_cells=1):
    xs, ys = grid.centres_m()
    x0, y0, x1, y1 = box[:4]
    m = margin_cells * grid.cell_m
    return ((xs[None, :] > x0 + m) & (xs[None, :] < x1 - m) & (ys[:, None] > y0 + m) & (ys[:, None] < y1 - m))


def _floor_cells(grid, margin_cells=2):
    free = np.ones((grid.ny, grid.nx), bool)
    for b in BOXES:
        free &= ~_interior(grid, (b[0] - 2 * margin_cells * grid.cell_m, b[1] - 2 * margin_cells * grid.cell_m,
                                  b[2] + 2 * margin_cells * grid.cell_m, b[3] + 2 * margin_cells * grid.cell_m), 0)
    return free


@pytest.mark.parametrize("outliers", [0.0, 0.05])
def test_fused_heights_are_the_planes_even_with_outlier_disparities(outliers):
    cal = calibration(scale=0.5)
    f = _fuse(cal, outliers=outliers)
    h, g = f.height_m, f.grid
    assert all(r.accepted for r in f.reports), f.reports
    floor = _floor_cells(g) & f.valid
    assert floor.sum() > 1000
    assert np.nanmax(np.abs(h[floor])) < EXACT_TOL_M
    for b in BOXES:
        top = _interior(g, b)
        assert top.sum() >= 8 and f.valid[top].all()
        assert np.max(np.abs(h[top] - b[4])) < EXACT_TOL_M
    # unknown stays unknown: the grid's far corner is outside every view
    assert not f.valid[-1, -1] and np.isnan(h[-1, -1])


def test_floor_datum_removes_a_residual_rotation_offset():
    # up to 1 px of disparity offset per pair (a few mrad of unobserved rotation about the camera y
    # axis, and a roll's 2 px per unit of normalised y): up to 0.2 m of height error without the datum
    offsets = (0.8, -0.5, 0.3, -1.0, 0.6, 0.2)
    cal = calibration(scale=0.5)
    f = _fuse(cal, offsets_px=offsets, roll_px=2.0)
    off = _fuse(cal, offsets_px=offsets, roll_px=2.0, config=FusionConfig(floor_datum=False, k_sigma=1e3))
    floor = _floor_cells(f.grid) & f.valid
    top = _interior(f.grid, BOXES[0])
    assert np.nanmax(np.abs(off.height_m[floor])) > 0.05  # the test has something to remove
    assert np.nanmax(np.abs(f.height_m[floor])) < EXACT_TOL_M
    assert np.max(np.abs(f.height_m[top] - BOXES[0][4])) < 2 * EXACT_TOL_M


def test_sigma_and_counts():
    f = _fuse(calibration(scale=0.5))
    s, n = f.sigma_m, f.n_obs
    assert n.max() >= 2 and (n[f.valid] >= 1).all()
    assert np.all(np.isfinite(s[f.valid])) and np.all(np.isnan(s[~f.valid]))
    # exact data on the floor datum: no spread, each pair at the sigma floor; two pairs average it
    twice = n == 2
    floor = FusionConfig().sigma_floor_m
    assert np.allclose(s[twice & _floor_cells(f.grid)], floor / np.sqrt(2), rtol=0.05)
    # without the datum, the sensor's own 2 mm per pair stands
    s_own = _fuse(calibration(scale=0.5), config=FusionConfig(floor_datum=False)).sigma_m
    assert np.allclose(s_own[twice & _floor_cells(f.grid)], 0.002 / np.sqrt(2), rtol=0.05)


def test_a_cell_beside_a_step_states_the_step_in_its_sigma():
    """The truth of an edge cell is its centre's height, on one side of the edge or the other: the
    sigma holds relief_share of the local relief (fused range over the cell and its neighbours),
    and a flat cell keeps its own sigma."""
    f = _fuse(calibration(scale=0.5))
    g, top = f.grid, BOXES[0][4]
    box = _interior(g, BOXES[0], margin_cells=0)
    rim = (cv2.dilate(box.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & f.valid
           & (f.height_m < 0.5 * top))  # floor cells with a box cell next to them
    assert rim.sum() >= 10
    share = FusionConfig().relief_share
    assert np.all(f.sigma_m[rim] >= 0.9 * share * top), f.sigma_m[rim]
    assert np.allclose(f.sigma_m[(f.n_obs == 2) & _floor_cells(g)], FusionConfig().sigma_floor_m / np.sqrt(2), rtol=0.05)
    flat = _fuse(calibration(scale=0.5), config=FusionConfig(relief_share=0.0)).sigma_m
    assert np.nanmax(flat[rim]) < 0.1 * share * top  # the test has something to add


def test_two_pairs_that_disagree_widen_the_sigma():
    """Two pair medians 0.1 m apart: the map's sigma holds their scatter (not only their own sigmas)."""
    cal = calibration(scale=0.5)
    fusion = MapFusion(_grid(), cal, FusionConfig(floor_datum=False, k_sigma=1e3))
    c = (1.8, 1.1, CAMERA_Z_M)
    for z in (0.0, 0.1):  # a flat floor, then the same floor read 0.1 m higher
        fusion.add_pair(result(depth_over_boxes(cal, c, []) - np.float32(z), c, cal=cal))
    both = fusion.n_obs == 2
    assert both.sum() > 100
    assert np.all(fusion.sigma_m[both] >= 0.05), np.nanmin(fusion.sigma_m[both])


def test_the_most_overhead_pair_gives_the_height():
    """A cell two pairs see: the one looking more steeply down gives its height (an oblique view sees
    side faces, and a surface it matches wrongly lands displaced by the error times its slant)."""
    cal = calibration(scale=0.5)
    fusion = MapFusion(_grid(), cal, FusionConfig(floor_datum=False, k_sigma=1e3, relief_share=0.0))
    over, oblique = (1.2, 1.15, CAMERA_Z_M), (1.8, 1.15, CAMERA_Z_M)
    fusion.add_pair(result(depth_over_boxes(cal, over, BOXES), over, cal=cal))
    d = depth_over_boxes(cal, oblique, BOXES)
    d = np.where(d < CAMERA_Z_M - 0.1, d + np.float32(0.05), d)  # the oblique pair reads the box 5 cm low
    fusion.add_pair(result(d, oblique, cal=cal))
    top = _interior(fusion.grid, BOXES[0]) & (fusion.n_obs == 2)
    assert top.sum() >= 8
    assert np.max(np.abs(fusion.height_m[top] - BOXES[0][4])) < EXACT_TOL_M, fusion.height_m[top]


def test_a_slipped_pair_is_rejected_with_its_reason():
    cal = calibration(scale=0.5)
    # the counts say the camera stood 0.15 m (3 cells) west of where it rendered from
    slip = ((1.4, 1.1, CAMERA_Z_M), (1.25, 1.1, CAMERA_Z_M), 1.0)
    f = _fuse(cal, extra=[slip])
    rep = f.reports[-1]
    assert not rep.accepted and rep.reason == "pose_inconsistent", rep
    assert rep.best_shift_cells == (3, 0)
    # and the map is untouched by it: the big box's edges still sit where they are
    assert np.max(np.abs(f.height_m[_interior(f.grid, BOXES[0])] - BOXES[0][4])) < EXACT_TOL_M
    # the same pair with the right counts is accepted (the test can fail both ways)
    ok = _fuse(cal, extra=[((1.4, 1.1, CAMERA_Z_M), (1.4, 1.1, CAMERA_Z_M), 1.0)]).reports[-1]
    assert ok.accepted and ok.reason is None, ok
    assert ok.datum_reason is None and abs(ok.datum_offset_px) < 1e-3 and ok.floor_share > 0.5


def test_a_slip_that_few_cells_show_is_caught():
    """A 3-cell slip where the shifted pair disagrees in 0.7 % of the overlap (one slab's edges in
    view, the rest bare floor): ranked by every cell's fit, the slip's shift still fits clearly best."""
    cal = calibration(scale=0.5)
    rep = _fuse(cal, extra=[((2.6, 1.5, CAMERA_Z_M), (2.45, 1.5, CAMERA_Z_M), 1.0)]).reports[-1]
    assert rep.disagreement < 0.01, rep  # the case: few cells show it
    assert not rep.accepted and rep.reason == "pose_inconsistent", rep
    assert rep.best_shift_cells == (3, 0), rep


def test_a_pair_with_a_wrong_baseline_scale_is_rejected():
    # 2 % too long a baseline: every depth 2 % long, the floor 57 mm low (no floor datum: as where
    # no floor is in view, the overlap check is the only guard)
    f = _fuse(calibration(scale=0.5), extra=[((1.4, 1.1, CAMERA_Z_M), (1.4, 1.1, CAMERA_Z_M), 1.02)],
              config=FusionConfig(floor_datum=False))
    rep = f.reports[-1]
    assert not rep.accepted and rep.reason == "height_inconsistent", rep
    assert rep.offset_m == pytest.approx(-0.02 * CAMERA_Z_M, abs=0.01)



def test_first_pair_is_unchecked_and_says_so():
    f = _fuse(calibration(scale=0.5))
    assert f.reports[0].reason == "no_overlap" and f.reports[0].accepted


def test_obstacles_have_their_footprint_and_height():
    f = _fuse(calibration(scale=0.5))
    labels, obs = obstacle_map(f.height_m, f.grid, threshold_m=0.03)
    assert len(obs) == 2
    obs = sorted(obs, key=lambda o: -o.height_m)
    for o, b in zip(obs, BOXES):
        assert o.height_m == pytest.approx(b[4], abs=EXACT_TOL_M)
        assert o.bbox_m == pytest.approx(b[:4], abs=f.grid.cell_m + 1e-9)
        assert o.area_m2 == pytest.approx((b[2] - b[0]) * (b[3] - b[1]), rel=0.25)
    assert labels.max() == 2


def _blips_and_boxes():
    """A 5 cm grid with two 0.25 m boxes 20 cm wide (4 x 4 cells), the second with its edge row and
    column read as floor (the matcher's edge loss: 3 x 3 left), and floor blips of 1, 2 and 3 cells
    and a 2 x 2 one (what single pairs leave on a bare floor)."""
    grid = MapGrid(0.0, 0.0, 0.05, 30, 30)
    h = np.zeros((30, 30), np.float32)
    h[5:9, 5:9] = 0.25
    h[20:24, 20:24] = 0.25
    h[20, 20:24] = h[20:24, 20] = 0.0
    h[2, 20] = 0.2
    h[12, 12:14] = 0.15
    h[15, 25] = h[16, 25] = h[16, 26] = 0.22
    h[25:27, 5:7] = 0.24
    h[28, :] = np.nan
    return grid, h


def test_footprint_rule_keeps_obstacles_of_the_least_width_and_drops_floor_blips():
    grid, h = _blips_and_boxes()
    _, every = obstacle_map(h, grid, threshold_m=0.1)
    assert len(every) == 6  # the threshold alone: both boxes and every blip
    labels, obs = obstacle_map(h, grid, threshold_m=0.1, min_width_m=0.2)  # b = 4 - 1 = 3 cells
    assert sorted(o.n_cells for o in obs) == [9, 16]
    boxes = sorted(o.bbox_m for o in obs)
    assert boxes[0] == pytest.approx((0.25, 0.25, 0.45, 0.45)) and boxes[1] == pytest.approx((1.05, 1.05, 1.2, 1.2))
    assert labels.max() == 2 and (labels > 0).sum() == 25
    # 10 cm least width on 5 cm cells: b = 1, the threshold rule unchanged
    assert len(obstacle_map(h, grid, threshold_m=0.1, min_width_m=0.1)[1]) == 6
    # 15 cm: b = 2, the 2 x 2 blip stays (a blip that large is as wide as the least obstacle's core)
    assert len(obstacle_map(h, grid, threshold_m=0.1, min_width_m=0.15)[1]) == 3


def test_footprint_rule_rejects_a_width_that_is_no_width():
    grid, h = _blips_and_boxes()
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="min_width_m"):
            obstacle_map(h, grid, threshold_m=0.1, min_width_m=bad)


def test_png_round_trip_and_ply(tmp_path):
    f = _fuse(calibration(scale=0.5))
    side = save_height_png(tmp_path / "h.png", f.height_m, f.grid)
    img = cv2.imread(str(tmp_path / "h.png"), cv2.IMREAD_UNCHANGED)[::-1]
    assert img.dtype == np.uint16
    back = np.where(img == 0, np.nan, side["offset_m"] + side["scale_m"] * img.astype(float))
    assert np.array_equal(np.isnan(back), ~f.valid)
    assert np.nanmax(np.abs(back - f.height_m)) <= side["scale_m"] / 2 + 1e-7
    assert json.loads((tmp_path / "h.png.json").read_text())["grid"]["nx"] == f.grid.nx
    assert export_map_ply(tmp_path / "h.ply", f.height_m, f.grid) == int(f.valid.sum())


def test_bad_config_and_grid_name_the_value():
    with pytest.raises(ValueError, match="cell_m"):
        MapGrid(0.0, 0.0, -0.05, 10, 10)
    with pytest.raises(ValueError, match="k_sigma"):
        FusionConfig(k_sigma=0)
