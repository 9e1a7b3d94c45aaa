"""The census transform and its Hamming cost (``sensors.stereo.census``), and the accurate profile's
choice between a coarse fill and the row neighbours' surfaces that uses them."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from sensors.stereo.census import census_cost_at, census_offsets, census_transform


def _texture(h: int = 40, w: int = 120, seed: int = 3, blur_px: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (h, w)).astype(np.float32)
    if blur_px:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def test_census_bits_follow_the_offsets_and_the_word_size():
    """Bit k is set where neighbour k of ``census_offsets`` is darker (checked against a plain loop);
    16 neighbours fit a uint16, 24 a uint32; the sparse 7 x 7 window skips the centre row/column."""
    img = _texture()
    for window, stride, dtype in ((7, 2, np.uint16), (5, 1, np.uint32)):
        c = census_transform(img, window, stride)
        assert c.dtype == dtype
        h = window // 2
        pad = np.pad(img.astype(int), h, mode="reflect")
        expect = np.zeros(img.shape, np.int64)
        for bit, (dy, dx) in enumerate(census_offsets(window, stride)):
            expect |= (pad[h + dy:h + dy + img.shape[0], h + dx:h + dx + img.shape[1]] < img).astype(np.int64) << bit
        np.testing.assert_array_equal(c.astype(np.int64), expect)
    assert census_offsets(7, 2) == [(dy, dx) for dy in (-3, -1, 1, 3) for dx in (-3, -1, 1, 3)]


def test_census_is_blind_to_gain_and_offset():
    """0.8 x + 10 keeps the order of the grey levels (multiples of 5 stay distinct), so every bit."""
    img = (_texture() // 5 * 5).astype(np.uint8)
    darker = np.clip(np.rint(img * 0.8 + 10.0), 0, 255).astype(np.uint8)
    np.testing.assert_array_equal(census_transform(img), census_transform(darker))


def test_census_cost_is_zero_at_the_true_shift_and_rejects_matches_outside():
    scene = _texture(w=140)
    left, right = scene[:, :120].copy(), scene[:, 8:128].copy()  # left[u] = right[u - 8]
    cl, cr = census_transform(left, 7, 2), census_transform(right, 7, 2)
    at = np.ravel_multi_index((np.full(50, 20), np.arange(30, 80)), left.shape)
    assert (census_cost_at(cl, cr, at, np.full(50, 8.0)) == 0).all()
    assert census_cost_at(cl, cr, at, np.full(50, 5.0)).mean() > 4  # of 16 bits
    with pytest.raises(ValueError, match=r"u=3 at disparity 8\.0 px"):
        census_cost_at(cl, cr, np.array([20 * 120 + 3]), np.array([8.0]))
    with pytest.raises(ValueError, match=r"u=117 at disparity -3\.0 px"):  # u - d = 120: right of the image
        census_cost_at(cl, cr, np.array([20 * 120 + 117]), np.array([-3.0]))
    assert census_cost_at(cl, cr, np.array([20 * 120 + 117]), np.array([-2.0])).shape == (1,)


@pytest.mark.parametrize("window, stride", [(4, 1), (1, 1), (9, 1), (7, 0)])
def test_census_window_that_does_not_fit_is_an_error_naming_it(window, stride):
    with pytest.raises(ValueError, match=f"census_window_px={window}, census_stride_px={stride}"):
        census_transform(_texture(), window, stride)


def test_census_choice_takes_the_neighbour_surface_only_where_it_matches_better():
    """A pair shifted by 6 px everywhere; one 40 px hole run per row. Row 10: the coarse value is a
    fattened 12 px and the left neighbour continues the true 6 px: the neighbour wins wherever the
    wrong coarse value's census cost is not within the margin of a perfect match (>= 90 % of the
    run on this texture). Row 20: the coarse value is right (6) and the neighbours say 12: it stays
    everywhere. Row 30: no coarse value, only the neighbours (12 and 6): the better-matching 6 (>= 90 %)."""
    from sensors.stereo.holes import census_choice
    scene = _texture(w=140, blur_px=0.0)  # independent bits: a wrong shift matches no pixel exactly
    left, right = scene[:, :120].copy(), scene[:, 6:126].copy()
    d = np.full(left.shape, 6.0, np.float32)
    d[:, 50:90] = np.nan
    d[20, 49], d[20, 90] = 12.0, 12.0
    d[30, 49] = 12.0
    at = np.flatnonzero(np.isnan(d.ravel()))
    coarse = np.full(at.size, 6.0, np.float32)
    row = at // 120
    coarse[row == 10] = 12.0
    coarse[row == 30] = np.nan
    out = census_choice(left, right, d.ravel(), at, coarse)
    for r in (10, 30):
        assert np.mean(out[row == r] == 6.0) >= 0.9
        np.testing.assert_array_equal(out[row == r][out[row == r] != 6.0], 12.0)
    np.testing.assert_array_equal(out[row == 20], 6.0)
    assert np.isfinite(out).all()


def test_census_choice_keeps_the_first_candidate_where_all_round_to_one_shift():
    """Candidates 6.2 (coarse), 5.8 and 6.4 (neighbours) all match at a 6 px shift: they cost the
    same, and the coarse value is returned unchanged, whatever the texture."""
    from sensors.stereo.holes import census_choice
    scene = _texture(w=140, blur_px=0.0)
    left, right = scene[:, :120].copy(), scene[:, 9:129].copy()  # true shift 9: no candidate is right
    d = np.full(left.shape, np.nan, np.float32)
    d[:, 49], d[:, 90] = 5.8, 6.4
    at = np.flatnonzero(np.isnan(d.ravel()) & (np.arange(d.size) % 120 > 49) & (np.arange(d.size) % 120 < 90))
    out = census_choice(left, right, d.ravel(), at, np.full(at.size, 6.2, np.float32))
    np.testing.assert_array_equal(out, np.float32(6.2))
