"""The dense matcher on the real Middlebury 2014 Motorcycle pair (scikit-image, quarter resolution).

Metrics per ``shared/notes/metrics.md`` (Middlebury SDK ``evaldisp``), over pixels with finite truth,
at 741 x 500, 64 levels: bad-2.0 over estimated pixels, totbad-2.0 (holes count as bad), median
absolute error A50, density. Targets: the Motorcycle bounds; plain OpenCV SGBM (3-way, block 3) scores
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


def _rank_by_definition(img: np.ndarray, window_px: int) -> np.ndarray:
    """Per pixel, how many of its window's other pixels are darker (mirror border), times 255 // n."""
    h = window_px // 2
    pad = np.pad(img.astype(np.int64), h, mode="reflect")
    out = np.zeros(img.shape, np.int64)
    for y in range(img.shape[0]):
        for x in range(img.shape[1]):
            win = pad[y:y + window_px, x:x + window_px]
            out[y, x] = np.count_nonzero(win < img[y, x])
    return out * (255 // (window_px * window_px - 1))


@pytest.mark.parametrize("dtype, high", [(np.uint8, 256), (np.uint16, 65536)])
@pytest.mark.parametrize("window_px", [3, 5, 7])
def test_rank_transform_is_the_count_of_darker_neighbours(dtype, high, window_px):
    from sensors.stereo.dense import rank_transform
    img = np.random.default_rng(window_px).integers(0, high, (13, 17)).astype(dtype)
    img[4:9, 5:11] = img[4, 5]  # ties are not "darker"
    got = rank_transform(img, window_px)
    assert got.dtype == np.uint8
    np.testing.assert_array_equal(got, _rank_by_definition(img, window_px))


def test_rank_transform_ignores_gain_and_offset():
    from sensors.stereo.dense import rank_transform
    img = np.random.default_rng(3).integers(0, 120, (24, 31)).astype(np.uint8)
    brighter = (img.astype(np.int32) * 2 + 7).astype(np.uint8)  # monotonic, no clipping
    np.testing.assert_array_equal(rank_transform(img), rank_transform(brighter))


def test_rank_transform_rejects_bad_windows_and_images():
    from sensors.common import SensorInputError
    from sensors.stereo.dense import rank_transform
    img = np.zeros((8, 8), np.uint8)
    for bad in (1, 4, 17):
        with pytest.raises(ValueError, match=f"got {bad}"):
            rank_transform(img, bad)
    with pytest.raises(SensorInputError, match="float32"):
        rank_transform(img.astype(np.float32))
    with pytest.raises(ValueError, match="rank_window_px"):
        DenseMatcherSpec(rank_window_px=17)


def test_robust_smooth_averages_within_a_surface_and_not_across_edges():
    from sensors.stereo.dense import _robust_smooth
    rng = np.random.default_rng(5)
    d = rng.normal(20.0, 0.1, (40, 60)).astype(np.float32)
    d[:, 30:] += 10.0  # a depth edge
    d[rng.random(d.shape) < 0.2] = np.nan
    d[20, 27], d[20, 29] = 20.05, 19.95  # the two pixels checked below are not holes
    out = _robust_smooth(d.copy(), 5, 0.5)
    np.testing.assert_array_equal(np.isnan(out), np.isnan(d))  # holes stay holes
    # every output is the mean of the finite window pixels on its own side of the edge
    y, x = 20, 27  # window spans columns 25..29: all on the near side
    win = d[18:23, 25:30]
    assert out[y, x] == pytest.approx(np.nanmean(win), abs=1e-5)
    # next to the edge, the mixed mean is more than 0.5 px away: the pixel keeps its value
    assert out[20, 29] == d[20, 29]
    assert np.nanstd(out[:, 2:28]) < 0.6 * np.nanstd(d[:, 2:28])  # noise averaged down


def test_robust_smooth_passes_are_the_single_passes_in_turn():
    """Several tolerances: each pass smooths the previous one's output (holes never move, so the
    passes may share the count of valid neighbours); the wide pass moves values the narrow one keeps."""
    from sensors.stereo.dense import _robust_smooth
    rng = np.random.default_rng(6)
    d = rng.normal(20.0, 0.4, (40, 60)).astype(np.float32)
    d[:, 30:] += 10.0
    d[rng.random(d.shape) < 0.2] = np.nan
    both = _robust_smooth(d.copy(), 5, 1.0, 0.5)
    np.testing.assert_array_equal(both, _robust_smooth(_robust_smooth(d.copy(), 5, 1.0), 5, 0.5))
    narrow = _robust_smooth(d.copy(), 5, 0.5)
    assert np.sum(both != narrow) > 0.05 * np.isfinite(d).sum()


@pytest.mark.parametrize("h", [480, 481])
def test_half_rows_is_the_rounded_mean_of_each_row_pair(h):
    from sensors.stereo.dense import _half_rows
    img = np.random.default_rng(h).integers(0, 256, (h, 64)).astype(np.uint8)
    got = _half_rows(img)
    pairs = img[:h - h % 2].reshape(-1, 2, 64).astype(np.int32)
    assert got.shape == (h // 2, 64)
    np.testing.assert_array_equal(got, np.rint(pairs.sum(axis=1) / 2))  # x.5 to even, as INTER_AREA
    np.testing.assert_array_equal(got, cv2.resize(img[:h - h % 2], (64, h // 2), interpolation=cv2.INTER_AREA))
