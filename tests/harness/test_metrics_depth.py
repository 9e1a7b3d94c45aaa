"""Depth (AbsRel, RMSE, δ1, coverage) and height-map (RMSE, max, coverage) scores on hand-made maps."""
from __future__ import annotations

import numpy as np
import pytest

from harness.metrics import MetricInputError, depth_errors, heightmap_errors

#: Hand-computed values are exact up to float rounding.
EXACT = 1e-12


def test_depth_hand_computed():
    """Known truth 1, 2, 4 m (NaN and 0 are unknown); estimates 1.1, 1.5 m and a hole.

    AbsRel = (0.1/1 + 0.5/2) / 2; RMSE = sqrt((0.01 + 0.25) / 2); ratios 1.1 and 1.33: δ1 = 1/2.
    """
    d = depth_errors([1.0, 2.0, 4.0, np.nan, 0.0], [1.1, 1.5, np.nan, 3.0, 2.0])
    assert (d.n_truth, d.n_scored) == (3, 2)
    assert d.abs_rel == pytest.approx(0.175, abs=EXACT)
    assert d.rmse_m == pytest.approx(np.sqrt(0.13), abs=EXACT)
    assert d.delta1 == 0.5
    assert d.coverage == pytest.approx(2 / 3, abs=EXACT)


def test_depth_negative_estimate_is_scored_and_never_within_delta1():
    d = depth_errors([1.0, 2.0], [-1.0, 2.0])
    assert d.abs_rel == pytest.approx(1.0, abs=EXACT) and d.delta1 == 0.5


def test_depth_nothing_estimated():
    d = depth_errors(np.ones((2, 3)), np.full((2, 3), np.nan))
    assert d.coverage == 0.0 and np.isnan(d.abs_rel) and np.isnan(d.delta1)


@pytest.mark.parametrize("gt, est, name", [
    ([], [], "depth_true_m"),
    ([1.0, 2.0], [1.0], "depth_est_m"),
    ([np.nan, 0.0], [1.0, 1.0], "depth_true_m"),
])
def test_depth_bad_input(gt, est, name):
    with pytest.raises(MetricInputError, match=name):
        depth_errors(gt, est)


def test_heightmap_hand_computed():
    """Cells both defined: errors +0.1 and -0.2 m -> RMSE sqrt(0.025), max 0.2; 2 of 3 truth cells."""
    h = heightmap_errors([[0.0, 0.5], [np.nan, 1.0]], [[0.1, np.nan], [2.0, 0.8]])
    assert h.rmse_m == pytest.approx(np.sqrt(0.025), abs=EXACT)
    assert h.max_abs_error_m == pytest.approx(0.2, abs=EXACT)
    assert h.coverage == pytest.approx(2 / 3, abs=EXACT)
    assert h.as_metrics()["heightmap.coverage"] == h.coverage


def test_heightmap_degenerate():
    h = heightmap_errors([[0.0, 1.0]], [[np.nan, np.inf]])
    assert h.coverage == 0.0 and np.isnan(h.rmse_m)
    with pytest.raises(MetricInputError, match="height_true_m"):
        heightmap_errors([[np.nan]], [[1.0]])
    with pytest.raises(MetricInputError, match="height_est_m"):
        heightmap_errors(np.zeros((2, 2)), np.zeros((2, 3)))
