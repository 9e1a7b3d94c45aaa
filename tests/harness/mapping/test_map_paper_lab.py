"""The mapping bound on paper-lab with objects (300 lx, clear air, refined mode, full resolution).

Bounds: height RMSE <= 10 mm, p95 <= 20 mm, coverage >= 98 % of the floor the scan sees,
obstacles >= 5 cm tall and >= 10 cm wide found with recall and precision >= 99 %, 2-sigma
coverage in [0.9, 0.99]. Nine stops over 3.2 m x 2.8 m at 16 spp, and a tenth that repeats the
centre stop with its trolley encoder 478 counts (0.15 m) off: the overlap check must reject it, and
the bounds hold with it in the scan. The "300 lx" is the true one (the lux meter off the
pedestals' shadow: 0.45x as bright as where these bounds were first met). About 1.5 minutes here.

The floor is the scenario's cluttered one (five listed objects and about a hundred seeded goods; 20
true obstacles inside this window). The sensor met the height bounds with four objects in the
window (RMSE 7.1 mm, p95 12.5 mm, 2-sigma 0.94, the floor reference and the occluded band); among the
goods the heights do not yet: the misses are strict xfails with the measured figures
(:data:`CLUTTER`). The goods are uniform (untextured) on a textured floor: the matcher's disparity
on their tops and edges is pulled toward the floor's (a 0.12 m tray top 0.9 px low, 0.8 m goods
read as floor several cells in), which no choice among the pairs' cell medians undoes (the best pair
per cell, chosen with the truth, would still give 29.8 mm; the most overhead pair gives 32.3 mm). The stated sigma holds those edges (2-sigma coverage passes).
"""
from __future__ import annotations

import pytest

from dataclasses import replace

from harness.mapping.run import load_map_scenario, plan_from_mapping, run_map, with_quick

SCENARIO = "scenes/mapping/paper-lab-objects.toml"


#: Disparity offset [px] that the fusion's floor datum may still find in a pair the sensor ranged
#: from the floor itself (measured: hundredths; a pair the floor did not range: 1 to 10 px).
DATUM_LEFT_PX = 0.1
#: The slipped stop's fault: 0.15 m of trolley travel at 3.14e-4 m per count.
SLIP_COUNTS = 478
#: What the sensor measured on this window of the cluttered floor (seed 0), where it misses a bound.
CLUTTER = "cluttered floor, seed 0, nine stops + slip, full resolution: "


def _misses(figure: str):
    return pytest.mark.xfail(strict=True, reason=CLUTTER + figure)


#: The scan window of these bounds (nine stops; the scenario's own plan is the whole floor's 32).
WINDOW = {"x_range_m": [0.8, 4.4], "y_range_m": [1.2, 4.4], "scan_x_m": [1.0, 4.2], "scan_y_m": [1.4, 4.2],
          "overlap": 0.3}


def _window_plan(exp):
    _, section = load_map_scenario(SCENARIO)
    plan = plan_from_mapping({**section, **WINDOW}, exp)
    assert len(plan.stops) == 9, plan.stops
    return plan


@pytest.fixture(scope="module")
def run():
    exp, _ = load_map_scenario(SCENARIO)
    plan = _window_plan(exp)
    plan = replace(plan, stops=plan.stops + (plan.stops[4],))
    r = run_map(exp, plan, count_faults={len(plan.stops) - 1: (SLIP_COUNTS, 0)})
    assert not r.no_measurement, r.no_measurement
    return r


@pytest.fixture(scope="module")
def scores(run):
    return run.scores


@pytest.mark.slow
def test_the_slipped_pair_is_rejected_with_its_reason(run):
    rep = run.fusion.reports[-1]
    assert rep.n_cells > 500, rep  # a healthy dense map, only its counts are wrong
    assert not rep.accepted and rep.reason == "pose_inconsistent", rep


@pytest.mark.slow
def test_every_healthy_pair_is_accepted(run):
    assert all(r.accepted for r in run.fusion.reports[:-1]), [r.reason for r in run.fusion.reports]


@pytest.mark.slow
def test_a_slipped_repeat_of_a_healthy_pair_is_caught_as_slip():
    """Half resolution: the centre stop, a far stop, the centre stop again with the slipped count.
    Ranked by the share of cells beyond k sigma the best shift was (-3, -1): 2 disagreeing cells of
    765 against 4 of 797 at (-3, 0); the truncated mean squared residual ranks every cell's fit."""
    exp, _ = load_map_scenario(SCENARIO)
    exp = with_quick(exp)
    plan = _window_plan(exp)
    plan = replace(plan, stops=(plan.stops[4], plan.stops[8], plan.stops[4]))
    r = run_map(exp, plan, count_faults={2: (SLIP_COUNTS, 0)})
    rep = r.fusion.reports[-1]
    assert rep.n_cells > 500, rep  # a healthy pair
    assert not rep.accepted and rep.reason == "pose_inconsistent", rep
    assert rep.best_shift_cells == (-3, 0)  # the counts put it 0.15 m (3 cells) too far along +x


@pytest.mark.slow
@_misses("p95 54.0 mm vs <= 20 mm (56.0 with the median of all pairs; seeds 1, 2: 61.7, 45.3)")
def test_height_p95(scores):
    assert scores.p95_m["all"] <= 0.020


@pytest.mark.slow
@_misses("RMSE 32.3 mm vs <= 10 mm (15.8 mm over the smooth cells: the error is at the goods' edges; "
         "37.3 with the median of all pairs; seeds 1, 2: 64.8, 56.0)")
def test_height_rmse(scores):
    assert scores.rmse_m["all"] <= 0.010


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
    """The stated sigma holds the goods' edges (the relief term): 0.942, 0.939, 0.933 on seeds 0-2 of this window (0.83, 0.81, 0.85 without)."""
    assert 0.9 <= scores.coverage_2sigma <= 0.99


@pytest.mark.slow
def test_a_pair_whose_rotation_fit_misses_is_ranged_from_the_floor():
    """Seed 1, the first three stops: on the first pair's bare floor the feature fit puts the turn
    about the image's vertical axis 9.8 mrad off at a stated 1.6 mrad (10.6 px of disparity, 0.48 m
    of height: beyond its own floor search, so neither the sensor nor the fusion's datum found the
    floor, and the pairs after it were rejected against it). The calibrated floor, searched as far as
    the crane's rotation tolerance allows, ranges it: the fusion's own floor datum finds under a
    tenth of a pixel left to take out. (Three stops are not the scan the RMSE bound is for: 10.3 mm
    here, 8.4 mm over the whole scan of this seed.)"""
    exp, _ = load_map_scenario(SCENARIO, overrides=["seed=1"])
    plan = _window_plan(exp)
    r = run_map(exp, replace(plan, stops=plan.stops[:3]))
    assert not r.no_measurement, r.no_measurement
    reps = r.fusion.reports
    assert all(rep.accepted for rep in reps), [rep.reason for rep in reps]
    assert all(abs(rep.datum_offset_px) < DATUM_LEFT_PX for rep in reps), [rep.datum_offset_px for rep in reps]
    # The height bounds are the whole scan's (the tests above); on the cluttered floor these three
    # stops' p95 is 77 mm (the goods' edges), 10.3 mm on the bare floor where this case was found.
    assert r.scores.coverage >= 0.98
