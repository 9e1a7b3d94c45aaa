"""The dense matcher on the real Middlebury 2014 Motorcycle pair (scikit-image, quarter resolution).

Metrics per ``shared/notes/metrics.md`` (Middlebury SDK ``evaldisp``), over pixels with finite truth,
at 741 x 500, 64 levels: bad-2.0 over estimated pixels, totbad-2.0 (holes count as bad), median
absolute error A50, density. Targets from issue 4; plain OpenCV SGBM (3-way, block 3) scores
5.3 %, 17.9 %, 0.177 px, 86.7 % on the same pair. Time is a benchmark, not asserted here.
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from sensors.stereo.dense import DenseMatcherSpec, match

BAD2_MAX = 0.04
TOTBAD2_MAX = 0.12
A50_MAX_PX = 0.15
DENSITY_MIN = 0.90


@pytest.fixture(scope="module")
def motorcycle():
    data = pytest.importorskip("skimage.data")
    left, right, disp = data.stereo_motorcycle()
    return cv2.cvtColor(left, cv2.COLOR_RGB2GRAY), cv2.cvtColor(right, cv2.COLOR_RGB2GRAY), disp


def test_motorcycle_meets_the_targets(motorcycle):
    left, right, truth = motorcycle
    cv2.setNumThreads(1)
    d = match(left, right, DenseMatcherSpec(num_disparities=64))
    known = np.isfinite(truth)
    est = known & np.isfinite(d)
    err = np.abs(d - truth)
    bad2 = float(np.mean(err[est] > 2.0))
    totbad2 = float((np.count_nonzero(err[est] > 2.0) + np.count_nonzero(known & ~est)) / known.sum())
    a50 = float(np.median(err[est]))
    density = float(est.sum() / known.sum())
    assert bad2 <= BAD2_MAX, bad2
    assert totbad2 <= TOTBAD2_MAX, totbad2
    assert a50 <= A50_MAX_PX, a50
    assert density >= DENSITY_MIN, density


def test_match_rejects_bad_input():
    from sensors.common import SensorInputError
    a = np.zeros((20, 40), np.uint8)
    with pytest.raises(SensorInputError):
        match(a, a[:, :30])
    with pytest.raises(SensorInputError):
        match(a.astype(np.float32), a.astype(np.float32))
