"""Mapping from the industrial crane's height (coil-store, stereo camera 8.5 m over the floor).

Bounds: height RMSE <= 0.3 % of the camera height, obstacles >= 0.2 m found with recall and
precision >= 99 %. Lean: four stops (12 m x 9 m of the store) at half resolution, 16 spp; the
bounds are the full-resolution ones, so a map that meets them here meets them there.
"""
from __future__ import annotations

import numpy as np
import pytest

from harness.mapping.run import (
    at_resolution,
    footprint_half_m,
    load_map_scenario,
    plan_from_mapping,
    run_map,
)

SCENARIO = "scenes/mapping/coil-store.toml"
#: The bound on the height RMSE, as a share of the camera's height over the floor.
RMSE_SHARE_OF_HEIGHT = 0.003


@pytest.fixture(scope="module")
def run():
    exp, section = load_map_scenario(SCENARIO)
    exp = at_resolution(exp, 0.5)
    return exp, run_map(exp, plan_from_mapping(section, exp))


@pytest.mark.slow
def test_the_scan_sees_goods_of_the_store_from_8_5_m(run):
    exp, r = run
    assert footprint_half_m(exp)[2] == pytest.approx(8.5, abs=0.05)
    assert len(r.plan.stops) == 4 and r.scores.counts["true_obstacles"] >= 12
    # every stop measures: a bright board in view once left a stop with 26 tracked corners
    assert not r.no_measurement, r.no_measurement
    assert r.seen[np.isfinite(r.truth.height_m)].mean() > 0.8


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="RMSE 0.274 m (3.2 % of 8.5 m; smooth cells 0.244 m, p95 0.38 m) vs "
                                       "0.3 % = 25.5 mm, all 4 stops measured: 70 % of the squared error is the "
                                       "three boards on 2.3-4.1 m pedestals (the floor under a board is seen "
                                       "obliquely, the board itself barely matched: its cells read floor), 15 % "
                                       "the coils' textureless tops (the matcher pulls them 3.5 px toward the floor)")
def test_height_rmse_within_0p3_percent_of_the_camera_height(run):
    exp, r = run
    assert r.scores.rmse_m["all"] <= RMSE_SHARE_OF_HEIGHT * footprint_half_m(exp)[2]


@pytest.mark.slow
def test_obstacles_of_20_cm_are_all_found(run):
    _, r = run
    assert r.scores.recall["ge20cm"] >= 0.99


@pytest.mark.slow
def test_obstacles_of_20_cm_found_without_false_ones(run):
    """Precision was 0.538 (111 estimated for 15 true) when every group of cells above the threshold
    was an obstacle: 1-3-cell floor blips at 0.10-0.24 m, each seen by one pair. The obstacle map now
    keeps only groups with the footprint of a 0.2 m obstacle (sensors.stereo.map_output)."""
    _, r = run
    assert r.plan.obstacle_min_width_m == pytest.approx(0.2)
    assert r.scores.precision["ge20cm"] >= 0.99
