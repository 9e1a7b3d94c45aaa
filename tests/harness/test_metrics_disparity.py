"""Middlebury v3, ETH3D and KITTI D1 scores on a tiny crafted disparity map (harness.metrics.disparity).

The 3 x 4 map below is scored by hand. Truth has one inf (Middlebury's unknown) and one NaN;
the estimate has one hole at (1, 0). Absolute errors of the 9 valid known pixels:
(0,0) 0.2, (0,1) 0, (0,2) 2.5, (1,1) 0.7, (1,2) 0, (1,3) 5.0, (2,0) 0.4, (2,1) 3.5, (2,3) 0.05.
"""
from __future__ import annotations

import numpy as np
import pytest

from harness.metrics import (
    MetricInputError,
    eth3d,
    kitti_d1,
    middlebury,
    score_disparity,
)

#: Hand-computed values are exact up to float rounding.
EXACT = 1e-9
INF, NAN = np.inf, np.nan
TRUTH = np.array([[1.0, 2.0, 3.0, INF],
                  [4.0, 5.0, 6.0, 7.0],
                  [8.0, 9.0, NAN, 10.0]])
EST = np.array([[1.2, 2.0, 5.5, 9.0],
                [NAN, 5.7, 6.0, 2.0],
                [8.4, 12.5, 3.0, 10.05]])
NONOCC = np.ones_like(TRUTH, dtype=bool)
NONOCC[:, 3] = False                         # the right column is occluded in the other view
ERRORS = np.array([0.2, 0.0, 2.5, 0.7, 0.0, 5.0, 0.4, 3.5, 0.05])


def test_middlebury_all_mask():
    """n = 10 known pixels, 9 valid: bad/invalid/totbad in % of 10, avgerr/rms/quantiles over the 9."""
    s = middlebury(TRUTH, EST)
    assert (s.n_evaluated, s.n_valid) == (10, 9)
    assert s.invalid_pct == pytest.approx(10.0, abs=EXACT)
    assert s.bad_pct == pytest.approx({0.5: 40.0, 1.0: 30.0, 2.0: 30.0, 4.0: 10.0}, abs=EXACT)
    assert s.totbad_pct == pytest.approx({0.5: 50.0, 1.0: 40.0, 2.0: 40.0, 4.0: 20.0}, abs=EXACT)
    assert s.avgerr_px == pytest.approx(12.35 / 9, abs=EXACT)            # SDK 2014: over valid only
    assert s.rms_px == pytest.approx(np.sqrt(44.1925 / 9), abs=EXACT)
    # sorted errors 0, 0, .05, .2, .4, .7, 2.5, 3.5, 5.0; linear quantile at position q (n - 1)
    assert s.quantiles_px == pytest.approx({50: 0.4, 90: 3.8, 95: 4.4, 99: 4.88}, abs=EXACT)


def test_middlebury_nonocc_mask_and_clipping():
    s = middlebury(TRUTH, EST, mask=NONOCC)
    assert (s.n_evaluated, s.n_valid) == (8, 7)
    assert s.invalid_pct == pytest.approx(12.5, abs=EXACT)
    assert s.bad_pct[0.5] == pytest.approx(37.5, abs=EXACT)              # 2.5, 0.7, 3.5 of 8
    assert s.bad_pct[4.0] == 0.0
    # the SDK clips estimates to [0, max]: at 9.5, 12.5 -> 9.5 and 10.05 -> 9.5 leave 0.5 px errors
    # at (2, 1) and (2, 3), which are not > 0.5
    c = middlebury(TRUTH, EST, max_disparity_px=9.5)
    assert c.bad_pct[1.0] == pytest.approx(20.0, abs=EXACT)
    assert c.bad_pct[0.5] == pytest.approx(30.0, abs=EXACT)


def test_eth3d_counts_holes_as_not_estimated():
    e = eth3d(TRUTH, EST)
    assert (e.n_truth, e.n_estimated) == (10, 9)
    assert e.coverage_pct == pytest.approx(90.0, abs=EXACT)
    assert e.bad_pct == pytest.approx({0.5: 400 / 9, 1.0: 300 / 9, 2.0: 300 / 9, 4.0: 100 / 9}, abs=EXACT)


def test_kitti_d1_needs_both_thresholds():
    """Outliers: (1,3) 5 px > 3 and > 5 % of 7; (2,1) 3.5 px > 3 and > 5 % of 9; plus the hole."""
    assert kitti_d1(TRUTH, EST) == pytest.approx(30.0, abs=EXACT)
    assert kitti_d1(TRUTH, EST, mask=NONOCC) == pytest.approx(25.0, abs=EXACT)
    # 3.5 px at d_gt = 100 px is 3.5 %: not an outlier; 6 px there (6 %) is
    assert kitti_d1([100.0, 100.0], [103.5, 106.0]) == pytest.approx(50.0, abs=EXACT)


def test_score_disparity_bundles_both_masks():
    s = score_disparity(TRUTH, EST, nonocc=NONOCC)
    m = s.as_metrics()
    assert m["disparity.bad_0.5px_pct[all]"] == pytest.approx(40.0, abs=EXACT)
    assert m["disparity.bad_0.5px_pct[nonocc]"] == pytest.approx(37.5, abs=EXACT)
    assert m["disparity.eth3d_coverage_pct[all]"] == pytest.approx(90.0, abs=EXACT)
    assert m["disparity.kitti_d1_pct[nonocc]"] == pytest.approx(25.0, abs=EXACT)
    assert set(score_disparity(TRUTH, EST).masks) == {"all"}


def test_nothing_estimated():
    """All holes: invalid 100 %, bad 0 %, coverage 0; valid-only figures NaN (nothing to score)."""
    est = np.full_like(TRUTH, np.nan)
    s = middlebury(TRUTH, est)
    assert s.invalid_pct == 100.0 and s.bad_pct[2.0] == 0.0 and s.totbad_pct[2.0] == 100.0
    assert np.isnan(s.avgerr_px) and np.isnan(s.quantiles_px[50])
    e = eth3d(TRUTH, est)
    assert e.coverage_pct == 0.0 and np.isnan(e.bad_pct[1.0])
    assert kitti_d1(TRUTH, est) == 100.0


def test_empty_nonocc_mask_gives_nan():
    s = score_disparity(TRUTH, EST, nonocc=np.zeros_like(NONOCC))
    assert np.isnan(s.masks["nonocc"].middlebury.bad_pct[1.0])


@pytest.mark.parametrize("gt, est, kwargs, name", [
    (np.array([]), np.array([]), {}, "disparity_true"),
    (TRUTH, EST[:, :3], {}, "disparity_est"),
    (np.full((2, 2), np.inf), np.ones((2, 2)), {}, "disparity_true"),
    (TRUTH, EST, {"nonocc": np.full(TRUTH.shape, 0.5)}, "nonocc"),
    (TRUTH, EST, {"nonocc": NONOCC[:, :2]}, "nonocc"),
    (TRUTH, EST, {"max_disparity_px": -1.0}, "max_disparity_px"),
])
def test_bad_input_names_the_argument(gt, est, kwargs, name):
    with pytest.raises(MetricInputError, match=name):
        score_disparity(gt, est, **kwargs)
