"""Issue 13's bound on paper-lab with objects (300 lx, clear air, refined mode, full resolution).

Bounds: height RMSE <= 10 mm, p95 <= 20 mm, coverage >= 98 % of the floor the scan sees,
obstacles >= 5 cm tall and >= 10 cm wide found with recall and precision >= 99 %, 2-sigma
coverage in [0.9, 0.99]. Nine stops over 3.2 m x 2.8 m at 16 spp: about 1.5 minutes here.
"""
from __future__ import annotations

import pytest

from harness.mapping.run import load_map_scenario, plan_from_mapping, run_map

SCENARIO = "scenes/mapping/paper-lab-objects.toml"


@pytest.fixture(scope="module")
def scores():
    exp, section = load_map_scenario(SCENARIO)
    run = run_map(exp, plan_from_mapping(section, exp))
    assert not run.no_measurement, run.no_measurement
    return run.scores


@pytest.mark.slow
def test_height_errors(scores):
    assert scores.rmse_m["all"] <= 0.010
    assert scores.p95_m["all"] <= 0.020


@pytest.mark.slow
def test_coverage_of_the_seen_floor(scores):
    assert scores.coverage >= 0.98


@pytest.mark.slow
def test_obstacles_found(scores):
    assert scores.counts["true_obstacles"] >= 4
    assert scores.recall["ge5cm_ge10cm"] >= 0.99
    assert scores.precision["ge5cm_ge10cm"] >= 0.99
    assert scores.free_space_false_alarm <= 0.001


@pytest.mark.slow
def test_sigma_is_calibrated(scores):
    assert 0.9 <= scores.coverage_2sigma <= 0.99
