"""The sub-pixel alignment step (``sensors.stereo.align``): one Lucas-Kanade step along the row."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from sensors.stereo.align import align_step

SHIFT_PX = 7.3


def _shifted_pair(gain: float = 1.0, offset_dn: float = 0.0, h: int = 60, w: int = 160, seed: int = 5):
    """A smooth random texture and the right view that sees it ``SHIFT_PX`` further left (bilinear)."""
    rng = np.random.default_rng(seed)
    scene = cv2.GaussianBlur(rng.uniform(0, 255, (h, w + 16)).astype(np.float32), (0, 0), 1.5)
    scene = cv2.normalize(scene, None, 20, 230, cv2.NORM_MINMAX)
    u = np.arange(w, dtype=np.float32)[None, :].repeat(h, axis=0)
    v = np.arange(h, dtype=np.float32)[:, None].repeat(w, axis=1)
    left = cv2.remap(scene, u + 8.0, v, cv2.INTER_CUBIC)
    right = cv2.remap(scene, u + 8.0 + SHIFT_PX, v, cv2.INTER_CUBIC) * gain + offset_dn  # left[u] = right[u - d]
    return (np.clip(np.rint(img), 0, 255).astype(np.uint8) for img in (left, right))


@pytest.mark.parametrize("gain, offset_dn", [(1.0, 0.0), (0.8, 10.0)])
def test_one_step_recovers_the_subpixel_shift(gain, offset_dn):
    """From the whole-pixel estimate 7 px, one (first-order) step removes most of the 0.3 px error:
    in the interior the median error is under 0.075 px and the largest under 0.15 px, with and
    without a gain and offset between the views (without the gain correction, a quarter of the
    pixels with gain 0.8 take no step at all)."""
    left, right = _shifted_pair(gain, offset_dn)
    d = np.full(left.shape, 7.0, np.float32)
    align_step(d, left, right)
    inner = d[8:-8, 16:-8]
    err = np.abs(inner - SHIFT_PX)
    assert np.median(err) < 0.075 and err.max() < 0.15
    assert np.abs(inner - 7.0).max() < 0.5  # never more than max_step_px


def test_no_step_at_holes_depth_edges_or_next_to_holes():
    left, right = _shifted_pair()
    d = np.full(left.shape, 7.0, np.float32)
    d[:, 100:] = 12.0  # a depth edge at u = 100
    d[30, 50] = np.nan
    before = d.copy()
    align_step(d, left, right)
    assert np.isnan(d[30, 50])
    np.testing.assert_array_equal(d[:, 98:102], before[:, 98:102])  # the 5 px window spans the edge
    np.testing.assert_array_equal(d[29:32, 49:52], before[29:32, 49:52])
    assert np.abs(d[10:20, 20:40] - SHIFT_PX).max() < 0.1  # elsewhere it steps


def test_even_window_is_an_error_naming_it():
    left, right = _shifted_pair()
    with pytest.raises(ValueError, match="window_px must be odd and >= 3, got 6"):
        align_step(np.zeros(left.shape, np.float32), left, right, window_px=6)


@pytest.mark.parametrize("field, value, message", [
    ("align_window_px", 4, "align_window_px must be odd and >= 3, or 0, got 4"),
    ("census_window_px", 9, r"census_window_px=9, census_stride_px=1 \(80 neighbours\)"),
    ("coarse_factor", 1, "need coarse_factor >= 2 and coarse_rows >= 1, got 1 and 4"),
    ("census_margin_bits", -1.0, "census_margin_bits must be >= 0, got -1.0")])
def test_accurate_settings_that_do_not_fit_are_errors_naming_them(field, value, message):
    from sensors.stereo.dense import DenseMatcherSpec
    kw = {field: value, **({"census_stride_px": 1} if field == "census_window_px" else {})}
    with pytest.raises(ValueError, match=message):
        DenseMatcherSpec(**kw)
