"""Dense disparity: two semi-global matchers with different costs, kept where they agree.

Why this design (measured on the Middlebury 2014 Motorcycle pair, see ``tests/sensors/test_stereo_dense.py``):

* OpenCV's SGBM leaves the leftmost ``num_disparities`` columns empty; padding both images on the
  left lets those pixels match whenever their correspondence lies inside the second image.
* Most of SGBM's gross errors are foreground fattening into regions that the second view cannot see.
  A second SGBM on the rank transform of the images (a cost that is robust to the radiometric
  differences between the views and that fattens differently) agrees with the intensity SGBM almost
  everywhere the match is right (about 2 % bad-2 on the agreed pixels) and rarely where it is wrong.
* The holes left by disagreement are filled only from a candidate (either matcher's value) that agrees
  with at least two of the four nearest confident pixels along the row and column: a fill must
  continue a surface that is already known. The strip at the left border whose matches fall outside
  the second image takes the nearest confident value to its right (the background there).
* SGBM's sub-pixel step (a parabola through aggregated costs) locks to whole pixels; a robust 5x5
  mean over neighbours within ``smooth_tol_px`` removes most of that bias on smooth surfaces without
  crossing depth edges (median error 0.16 -> 0.12 px on Motorcycle).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from sensors.common import SensorInputError

#: Profiles of the matcher. "two_costs" is the accurate default (the Middlebury numbers); "single"
#: runs only the intensity SGBM (about a third of the time) and marks everything it is unsure of as
#: a hole; "fast" runs that SGBM on row pairs averaged into one row (half the rows, full columns, so
#: the horizontal sub-pixel disparity keeps its precision) and interpolates the rows back: about
#: 60 % of "single"'s time at the same median error on the paper-lab pairs (the real-time profile
#: of :class:`sensors.stereo.MotionStereo`).
PROFILES = ("two_costs", "single", "fast")

#: Holes wider than this (along a row or column) are not filled: nothing reliable spans them.
FILL_REACH_PX = 128


@dataclass(frozen=True)
class DenseMatcherSpec:
    """Settings of the dense matcher (all in pixels of the rectified images).

    ============================  ==========================================================
    ``min_disparity_px``          smallest disparity searched (integer)
    ``num_disparities``           number of disparity levels searched (rounded up to 16)
    ``block_px``                  SGBM matching block size (odd)
    ``p1``, ``p2``                SGM penalties per pixel of the block (OpenCV scales by block area)
    ``uniqueness_pct``            SGBM uniqueness margin [%]
    ``speckle_px``                largest speckle (connected blob) SGBM removes [px]
    ``speckle_range_px``          disparity step that separates speckles [px]
    ``rank_window_px``            window of the rank transform behind the second cost (odd)
    ``agree_tol_px``              two matchers agree when they differ by at most this
    ``fill_tol_px``               a fill candidate continues a neighbour within this
    ``fill_passes``               passes of the fill (each can extend the previous one)
    ``smooth_window_px``          window of the robust sub-pixel smoothing (odd; 0 = off)
    ``smooth_tol_px``             neighbours further than this from a pixel are not averaged
    ``profile``                   one of :data:`PROFILES`
    ============================  ==========================================================
    """

    min_disparity_px: int = 0
    num_disparities: int = 64
    block_px: int = 3
    p1: int = 8
    p2: int = 32
    uniqueness_pct: int = 10
    speckle_px: int = 100
    speckle_range_px: int = 2
    rank_window_px: int = 5
    agree_tol_px: float = 1.0
    fill_tol_px: float = 0.6
    fill_passes: int = 2
    smooth_window_px: int = 5
    smooth_tol_px: float = 0.5
    profile: str = "two_costs"

    def __post_init__(self) -> None:
        problems = []
        if self.num_disparities < 1:
            problems.append(f"num_disparities must be >= 1, got {self.num_disparities}")
        if self.block_px < 1 or self.block_px % 2 == 0:
            problems.append(f"block_px must be odd and >= 1, got {self.block_px}")
        if not 0 < self.p1 < self.p2:
            problems.append(f"need 0 < p1 < p2, got p1={self.p1}, p2={self.p2}")
        if self.rank_window_px < 3 or self.rank_window_px % 2 == 0:
            problems.append(f"rank_window_px must be odd and >= 3, got {self.rank_window_px}")
        if self.smooth_window_px and self.smooth_window_px % 2 == 0:
            problems.append(f"smooth_window_px must be odd or 0, got {self.smooth_window_px}")
        if self.profile not in PROFILES:
            problems.append(f"profile must be one of {', '.join(PROFILES)}, got {self.profile!r}")
        if problems:
            raise ValueError("DenseMatcherSpec: " + "; ".join(problems))

    @property
    def levels(self) -> int:
        """Disparity levels as SGBM needs them (a multiple of 16)."""
        return int(-(-self.num_disparities // 16) * 16)


def rank_transform(img: np.ndarray, window_px: int = 5) -> np.ndarray:
    """Rank transform: per pixel, the share of its window that is darker, scaled to 0..255 (uint8).

    Only the order of intensities survives, so gain and offset differences between the two views
    (exposure, vignetting) do not change the cost built on it (Zabih & Woodfill 1994).
    """
    h = window_px // 2
    a = img.astype(np.int16, copy=False)
    pad = np.pad(a, h, mode="reflect")
    H, W = a.shape
    acc = np.zeros((H, W), np.uint8)
    n = 0
    for dy in range(-h, h + 1):
        for dx in range(-h, h + 1):
            if dx == 0 and dy == 0:
                continue
            acc += pad[h + dy:h + dy + H, h + dx:h + dx + W] < a
            n += 1
    # 255 // n keeps the result integer and inside uint8 for any window
    return acc * np.uint8(255 // n)


def _sgbm(spec: DenseMatcherSpec) -> cv2.StereoSGBM:
    area = spec.block_px * spec.block_px
    return cv2.StereoSGBM_create(
        minDisparity=spec.min_disparity_px, numDisparities=spec.levels, blockSize=spec.block_px,
        P1=spec.p1 * area, P2=spec.p2 * area, disp12MaxDiff=1, preFilterCap=63,
        uniquenessRatio=spec.uniqueness_pct, speckleWindowSize=spec.speckle_px,
        speckleRange=spec.speckle_range_px, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)


def _sgbm_padded(matcher: cv2.StereoSGBM, left: np.ndarray, right: np.ndarray, pad: int) -> np.ndarray:
    """SGBM with both images padded on the left, so that the left border strip gets matched too."""
    lp = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    rp = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    raw = matcher.compute(lp, rp)[:, pad:]
    d = raw.astype(np.float32) * np.float32(1.0 / 16.0)
    d[raw < (matcher.getMinDisparity() * 16)] = np.nan
    return d


def _nearest_along(d: np.ndarray, axis: int, reach_px: int) -> tuple[np.ndarray, np.ndarray]:
    """Value of the nearest finite pixel before / after each pixel along ``axis``, NaN if none within reach.

    Doubling shifts (1, 2, 4, ...) give the nearest finite value in ``log2(reach)`` vectorised steps;
    holes wider than the reach stay unfilled on purpose (nothing reliable continues across them).
    """
    def sweep(a: np.ndarray, forward: bool) -> np.ndarray:
        a = a.copy()
        k = 1
        while k < reach_px:
            dst = [slice(None), slice(None)]
            src = [slice(None), slice(None)]
            dst[axis], src[axis] = (slice(k, None), slice(None, -k)) if forward else (slice(None, -k), slice(k, None))
            tgt = a[tuple(dst)]
            np.copyto(tgt, a[tuple(src)], where=np.isnan(tgt))
            k *= 2
        return a

    # the nearest *strictly* before / after: shift by one first
    before = np.full_like(d, np.nan)
    after = np.full_like(d, np.nan)
    if axis == 1:
        before[:, 1:] = d[:, :-1]
        after[:, :-1] = d[:, 1:]
    else:
        before[1:] = d[:-1]
        after[:-1] = d[1:]
    return sweep(before, True), sweep(after, False)


def _robust_smooth(d: np.ndarray, window_px: int, tol_px: float) -> np.ndarray:
    """Replace a pixel by the mean of its valid window when that mean is within ``tol_px`` of it."""
    valid = np.isfinite(d)
    w = valid.astype(np.float32)
    d0 = np.where(valid, d, 0).astype(np.float32)
    k = (window_px, window_px)
    s = cv2.boxFilter(d0, -1, k, normalize=False, borderType=cv2.BORDER_REPLICATE)
    n = cv2.boxFilter(w, -1, k, normalize=False, borderType=cv2.BORDER_REPLICATE)
    mu = s / np.maximum(n, 1e-6)
    return np.where(valid & (np.abs(mu - d) < tol_px), mu, d).astype(np.float32)


def to_uint8(img: np.ndarray, saturation_dn: int) -> np.ndarray:
    """Scale camera DN to 8 bit (SGBM works on 8-bit images); 8-bit input passes unchanged."""
    if img.dtype == np.uint8:
        return img
    scale = 255.0 / float(saturation_dn)
    return np.clip(img.astype(np.float32) * scale + 0.5, 0, 255).astype(np.uint8)


def match(left: np.ndarray, right: np.ndarray, spec: DenseMatcherSpec = DenseMatcherSpec()) -> np.ndarray:
    """Disparity of ``left`` against ``right`` (rectified, uint8, same shape); float32, NaN = hole.

    The disparity is ``u_left - u_right`` (positive for points in front of the cameras), on the
    left image's pixel grid.
    """
    if left.shape != right.shape or left.ndim != 2:
        raise SensorInputError(f"match needs two 2-D images of one shape, got {left.shape} and {right.shape}")
    if left.dtype != np.uint8 or right.dtype != np.uint8:
        raise SensorInputError(f"match needs uint8 images, got {left.dtype} and {right.dtype}")
    pad = spec.levels + max(spec.min_disparity_px, 0)
    matcher = _sgbm(spec)
    if spec.profile == "fast":
        return _match_row_pairs(matcher, left, right, pad, spec)
    d_int = _sgbm_padded(matcher, left, right, pad)
    if spec.profile == "single":
        out = d_int
    else:
        d_rank = _sgbm_padded(matcher, rank_transform(left, spec.rank_window_px),
                              rank_transform(right, spec.rank_window_px), pad)
        out = _combine(d_int, d_rank, spec)
    if spec.smooth_window_px:
        out = _robust_smooth(out, spec.smooth_window_px, spec.smooth_tol_px)
    return out


def _match_row_pairs(matcher: cv2.StereoSGBM, left: np.ndarray, right: np.ndarray, pad: int,
                     spec: DenseMatcherSpec) -> np.ndarray:
    """The "fast" profile: SGBM on row-pair averages, robust smoothing, rows interpolated back.

    Rectified matches lie on one row, so averaging two rows keeps every column (and the
    disparity's sub-pixel precision) and halves the matcher's work; it also averages the two rows'
    noise. A half-height row ``i`` sits at full-height row ``2 i + 0.5``: full row ``2 i`` is
    ``3/4 d[i] + 1/4 d[i - 1]``, row ``2 i + 1`` is ``3/4 d[i] + 1/4 d[i + 1]``, except across a
    depth edge (neighbours more than ``agree_tol_px`` apart) or next to a hole, where the nearer
    half row is taken alone: mixing a board's and the floor's disparities would invent a surface.
    """
    h, w = left.shape
    if h < 4:
        return _sgbm_padded(matcher, left, right, pad)
    hh = h // 2
    lh = cv2.resize(left[:2 * hh], (w, hh), interpolation=cv2.INTER_AREA)
    rh = cv2.resize(right[:2 * hh], (w, hh), interpolation=cv2.INTER_AREA)
    d = _sgbm_padded(matcher, lh, rh, pad)
    if spec.smooth_window_px:
        d = _robust_smooth(d, spec.smooth_window_px, spec.smooth_tol_px)
    out = np.full((h, w), np.nan, np.float32)
    for parity, nb in ((0, np.vstack([d[:1], d[:-1]])), (1, np.vstack([d[1:], d[-1:]]))):
        with np.errstate(invalid="ignore"):
            mix = np.abs(nb - d) <= spec.agree_tol_px
        out[parity:2 * hh:2] = np.where(mix, np.float32(0.75) * d + np.float32(0.25) * nb, d)
    if h > 2 * hh:
        out[-1] = out[-2]
    return out


def _combine(d_a: np.ndarray, d_b: np.ndarray, spec: DenseMatcherSpec) -> np.ndarray:
    """Agreement core of two disparity maps, the left border strip, and surface-continuing fills."""
    with np.errstate(invalid="ignore"):
        agree = np.abs(d_a - d_b) <= spec.agree_tol_px
    core = np.where(agree, 0.5 * (d_a + d_b), np.nan).astype(np.float32)
    # Left border: pixels whose match falls left of the second image (u - d < 0) have no confident
    # pixel before them in their row; the first confident value to their right is the background
    # they belong to.
    valid = np.isfinite(core)
    first = np.argmax(valid, axis=1)
    has = valid[np.arange(core.shape[0]), first]
    first_val = np.where(has, core[np.arange(core.shape[0]), first], np.nan)[:, None]
    u = np.arange(core.shape[1], dtype=np.float32)[None, :]
    with np.errstate(invalid="ignore"):
        strip = (u < first[:, None]) & (u < first_val)
    out = core.copy()
    out[strip] = np.broadcast_to(first_val, out.shape)[strip]
    for _ in range(spec.fill_passes):
        neighbours = _nearest_along(out, 1, FILL_REACH_PX) + _nearest_along(out, 0, FILL_REACH_PX)
        hole = np.flatnonzero(~np.isfinite(out))
        nb = [n.ravel()[hole] for n in neighbours]
        filled = np.full(hole.size, np.nan, np.float32)
        for cand in (d_a, d_b):
            c = cand.ravel()[hole]
            with np.errstate(invalid="ignore"):
                votes = sum((np.abs(c - n) <= spec.fill_tol_px).astype(np.uint8) for n in nb)
            ok = np.isnan(filled) & np.isfinite(c) & (votes >= 2)
            filled[ok] = c[ok]
        out = out.copy()
        out.ravel()[hole] = filled
    return out
