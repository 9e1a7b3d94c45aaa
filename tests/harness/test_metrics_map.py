"""The ``map`` metric family on hand-made maps with known answers."""
from __future__ import annotations

import numpy as np
import pytest

from harness.metrics import MetricInputError, score_map

CELL_M = 0.05


def _truth():
    gt = np.zeros((40, 40))
    gt[10:16, 10:14] = 0.25      # 30 x 20 cm, 25 cm tall: both classes
    gt[25:27, 30:32] = 0.06      # 10 x 10 cm, 6 cm tall: the small class only
    gt[30:31, 5:6] = 0.04        # 5 cm wide: no class
    return gt


def test_perfect_map_scores_perfectly():
    gt = _truth()
    s = score_map(gt, gt.copy(), np.full(gt.shape, 0.002), seen=np.ones(gt.shape, bool),
                  step_cells=np.zeros(gt.shape, bool), cell_m=CELL_M, threshold_m=0.03)
    assert s.rmse_m["all"] == 0 and s.coverage == 1 and s.coverage_2sigma == 1 and s.outlier_share == 0
    assert s.recall == {"ge5cm_ge10cm": 1.0, "ge20cm": 1.0}
    assert s.precision == {"ge5cm_ge10cm": 1.0, "ge20cm": 1.0}
    assert s.free_space_false_alarm == 0
    assert s.counts["true_obstacles"] == 3


def test_known_errors_misses_and_false_alarms():
    gt = _truth()
    est = gt + 0.01
    est[25:27, 30:32] = 0.0          # the small obstacle missed
    est[0, 0] = 0.5                  # a false obstacle in free space
    est[35:40, :] = np.nan           # 200 cells unknown
    s = score_map(gt, est, np.full(gt.shape, 0.006), seen=np.ones(gt.shape, bool),
                  step_cells=np.zeros(gt.shape, bool), cell_m=CELL_M, threshold_m=0.03)
    assert s.coverage == pytest.approx(1400 / 1600)
    assert s.recall["ge5cm_ge10cm"] == pytest.approx(0.5) and s.recall["ge20cm"] == 1.0
    # estimates: the big box, the 5 cm one (touches a true obstacle of no class) and the false one
    assert s.precision["ge20cm"] == pytest.approx(1 / 2)
    assert s.max_abs_m["all"] == pytest.approx(0.5)
    assert s.coverage_2sigma == pytest.approx((1400 - 1 - 4) / 1400)
    assert s.free_space_false_alarm > 0


def test_nothing_seen_is_an_error():
    gt = _truth()
    with pytest.raises(MetricInputError, match="seen"):
        score_map(gt, gt, gt, seen=np.zeros(gt.shape, bool), step_cells=np.zeros(gt.shape, bool),
                  cell_m=CELL_M, threshold_m=0.03)


def test_the_maps_own_obstacle_decision_is_scored():
    """``occupied`` replaces the threshold rule: a floor blip the map itself rejected costs nothing,
    one it keeps counts against precision."""
    gt = _truth()
    est = gt.copy()
    est[0, 0] = 0.5                  # a floor blip above the threshold
    kw = dict(seen=np.ones(gt.shape, bool), step_cells=np.zeros(gt.shape, bool), cell_m=CELL_M, threshold_m=0.03)
    above = est > 0.03
    assert score_map(gt, est, np.full(gt.shape, 0.002), **kw).precision["ge20cm"] == pytest.approx(1 / 2)
    assert score_map(gt, est, np.full(gt.shape, 0.002), occupied=above, **kw).precision["ge20cm"] == pytest.approx(1 / 2)
    decided = above.copy()
    decided[0, 0] = False
    s = score_map(gt, est, np.full(gt.shape, 0.002), occupied=decided, **kw)
    assert s.precision["ge20cm"] == 1.0 and s.free_space_false_alarm == 0
    with pytest.raises(ValueError, match="occupied"):
        score_map(gt, est, np.full(gt.shape, 0.002), occupied=decided[:-1], **kw)
