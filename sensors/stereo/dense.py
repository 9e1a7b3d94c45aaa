"""Dense disparity: semi-global matching (OpenCV SGBM) with checked fills, in several profiles.

The "accurate" profile (:func:`_match_accurate`) is measured on ten real pairs
(Middlebury 2005/2006, ETH3D), clean, with camera noise and with unequal gains, against plain SGBM
(``craneval bench stereo-real``, ``tests/sensors/test_stereo_dense_real.py``): it keeps plain SGBM's
verified pixels and adds only values that are checked, by the occlusion geometry of the verified
pixels, by a coarse SGBM's own checks, or by a census cost that prefers a row neighbour's surface
to the coarse value; a pixel whose match falls outside the second image stays a hole. One
Lucas-Kanade step along the row (:mod:`sensors.stereo.align`) then refines every value below
SGBM's sub-pixel precision (A50 0.16-0.26 px against SGBM's 0.19-0.33 px on the clean pairs).

Why the "two_costs" design (measured on the Middlebury 2014 Motorcycle pair, see
``tests/sensors/test_stereo_dense.py``):

* OpenCV's SGBM leaves the leftmost ``num_disparities`` columns empty; padding both images on the
  left lets those pixels match whenever their correspondence lies inside the second image.
* Most of SGBM's gross errors are foreground fattening into regions that the second view cannot see.
  A second SGBM on the rank transform of the images (a cost that is robust to the radiometric
  differences between the views and that fattens differently) agrees with the intensity SGBM almost
  everywhere the match is right (about 2 % bad-2 on the agreed pixels) and rarely where it is wrong.
  It only has to agree, so it runs on row-pair averages of the rank images (half the rows, every
  column; SGBM's time goes with the pixel count far more than with the levels), and SGBM's own
  left-right check is skipped in both (the agreement is the stricter test: same result without it).
  Where they agree, the intensity matcher's full-resolution value is kept (averaging in the half-row
  value had cost 0.01 px of median error: A50 0.134 -> 0.124 px on Motorcycle without it).
* The holes left by disagreement are filled only from a candidate (either matcher's value) that agrees
  with at least two of the four nearest confident pixels along the row and column: a fill must
  continue a surface that is already known. Where the row rises to the right across the hole (the
  left view's occlusion geometry) the nearer surface's side does not vote and the farther side votes
  twice, since that is where both matchers fatten the nearer surface. The strip at the left border
  whose matches fall outside the second image takes the nearest confident value to its right (the
  background there).
* SGBM's sub-pixel step (a parabola through aggregated costs) locks to whole pixels; a robust 5x5
  mean over neighbours within ``smooth_tol_px`` removes most of that bias on smooth surfaces without
  crossing depth edges (median error 0.16 -> 0.12 px on Motorcycle).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from sensors.common import SensorInputError
from sensors.stereo.align import align_step
from sensors.stereo.census import census_offsets_checked
from sensors.stereo.holes import HoleRuns, census_choice

#: Profiles of the matcher. "accurate" is the one for real images (clean, noisy, unequal gains; see
#: :func:`_match_accurate`): plain SGBM's verified pixels, holes filled only where a coarse match
#: passed its own checks or where the geometry shows the pixel hidden from the second view.
#: "two_costs" keeps the agreement of two costs (the Middlebury Motorcycle numbers; it guesses the
#: left border strip, see :func:`_combine`); "single" runs only the intensity SGBM (about a third
#: of the time) and marks everything it is unsure of as a hole; "fast" runs that SGBM on row pairs
#: averaged into one row (half the rows, full columns, so the horizontal sub-pixel disparity keeps
#: its precision) and interpolates the rows back: about 60 % of "single"'s time at the same median
#: error on the paper-lab pairs (the real-time profile of :class:`sensors.stereo.MotionStereo`).
PROFILES = ("accurate", "two_costs", "single", "fast")

#: Largest rank-transform window: its 224 neighbours still give each one a uint8 step (255 // 224).
RANK_WINDOW_MAX_PX = 15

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
    ``first_smooth_tol_px``       the "accurate" profile smooths twice: first with this wider
                                  tolerance, then with ``smooth_tol_px`` (0 = once)
    ``align_window_px``           window of the "accurate" sub-pixel alignment step (odd; 0 = off)
    ``coarse_factor``             the "accurate" fills' coarse SGBM averages this many columns
                                  (and searches 1/f of the levels) ...
    ``coarse_rows``               ... and this many rows
    ``census_window_px``          census window of the "accurate" fills' choice (odd)
    ``census_stride_px``          the census samples its window every this many pixels
    ``census_margin_bits``        a row neighbour's value replaces the coarse fill only when its
                                  census cost is lower by more than this [bits]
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
    fill_passes: int = 3
    smooth_window_px: int = 5
    smooth_tol_px: float = 0.5
    first_smooth_tol_px: float = 1.0
    coarse_factor: int = 2
    coarse_rows: int = 4
    align_window_px: int = 7
    census_window_px: int = 7
    census_stride_px: int = 2
    census_margin_bits: float = 3.0
    profile: str = "two_costs"

    def __post_init__(self) -> None:
        problems = []
        if self.num_disparities < 1:
            problems.append(f"num_disparities must be >= 1, got {self.num_disparities}")
        if self.block_px < 1 or self.block_px % 2 == 0:
            problems.append(f"block_px must be odd and >= 1, got {self.block_px}")
        if not 0 < self.p1 < self.p2:
            problems.append(f"need 0 < p1 < p2, got p1={self.p1}, p2={self.p2}")
        if not _rank_window_ok(self.rank_window_px):
            problems.append(f"rank_window_px must be odd, 3..{RANK_WINDOW_MAX_PX}, got {self.rank_window_px}")
        if self.smooth_window_px and self.smooth_window_px % 2 == 0:
            problems.append(f"smooth_window_px must be odd or 0, got {self.smooth_window_px}")
        try:
            census_offsets_checked(self.census_window_px, self.census_stride_px)
        except ValueError as exc:
            problems.append(str(exc))
        if self.align_window_px and (self.align_window_px < 3 or self.align_window_px % 2 == 0):
            problems.append(f"align_window_px must be odd and >= 3, or 0, got {self.align_window_px}")
        if self.coarse_factor < 2 or self.coarse_rows < 1:
            problems.append(f"need coarse_factor >= 2 and coarse_rows >= 1, got {self.coarse_factor} and "
                            f"{self.coarse_rows}")
        if self.first_smooth_tol_px < 0:
            problems.append(f"first_smooth_tol_px must be >= 0, got {self.first_smooth_tol_px}")
        if self.census_margin_bits < 0:
            problems.append(f"census_margin_bits must be >= 0, got {self.census_margin_bits}")
        if self.profile not in PROFILES:
            problems.append(f"profile must be one of {', '.join(PROFILES)}, got {self.profile!r}")
        if problems:
            raise ValueError("DenseMatcherSpec: " + "; ".join(problems))

    @property
    def levels(self) -> int:
        """Disparity levels as SGBM needs them (a multiple of 16)."""
        return int(-(-self.num_disparities // 16) * 16)


def _rank_window_ok(window_px: int) -> bool:
    return 3 <= window_px <= RANK_WINDOW_MAX_PX and window_px % 2 == 1


def rank_transform(img: np.ndarray, window_px: int = 5) -> np.ndarray:
    """Rank transform: per pixel, the share of its window that is darker, scaled to 0..255 (uint8).

    Only the order of intensities survives, so gain and offset differences between the two views
    (exposure, vignetting) do not change the cost built on it (Zabih & Woodfill 1994).
    """
    if not _rank_window_ok(window_px):
        raise ValueError(f"rank_transform: window_px must be odd, 3..{RANK_WINDOW_MAX_PX}, got {window_px}")
    if img.ndim != 2 or img.dtype.kind not in "ui":
        raise SensorInputError(f"rank_transform needs a 2-D integer image, got {img.ndim}-D {img.dtype}")
    h = window_px // 2
    n = window_px * window_px - 1
    step = 255 // n  # keeps the result integer and inside uint8 for any window
    if img.dtype == np.uint8:  # what match() passes: OpenCV's compare and masked add, 2x numpy's time
        a = np.ascontiguousarray(img)
        pad = cv2.copyMakeBorder(a, h, h, h, h, cv2.BORDER_REFLECT_101)  # = np.pad's "reflect"
        H, W = a.shape
        acc = np.zeros((H, W), np.uint8)
        darker = np.empty((H, W), np.uint8)
        for dy, dx in _window_offsets(h):
            cv2.compare(pad[h + dy:h + dy + H, h + dx:h + dx + W], a, cv2.CMP_LT, dst=darker)
            cv2.add(acc, float(step), dst=acc, mask=darker)
        return acc
    a = img.astype(np.int32, copy=False)
    pad = np.pad(a, h, mode="reflect")
    H, W = a.shape
    acc = np.zeros((H, W), np.uint8)
    for dy, dx in _window_offsets(h):
        acc += pad[h + dy:h + dy + H, h + dx:h + dx + W] < a
    return acc * np.uint8(step)


def _window_offsets(h: int) -> list[tuple[int, int]]:
    """Offsets (dy, dx) of a (2h+1)^2 window, its centre left out."""
    return [(dy, dx) for dy in range(-h, h + 1) for dx in range(-h, h + 1) if dy or dx]


def _sgbm(spec: DenseMatcherSpec, lr_check: bool = True, speckles: bool = True,
          prefilter_cap: int = 63) -> cv2.StereoSGBM:
    area = spec.block_px * spec.block_px
    return cv2.StereoSGBM_create(
        minDisparity=spec.min_disparity_px, numDisparities=spec.levels, blockSize=spec.block_px,
        P1=spec.p1 * area, P2=spec.p2 * area, disp12MaxDiff=1 if lr_check else -1, preFilterCap=prefilter_cap,
        uniquenessRatio=spec.uniqueness_pct, speckleWindowSize=spec.speckle_px if speckles else 0,
        speckleRange=spec.speckle_range_px, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)


def _sgbm_padded(matcher: cv2.StereoSGBM, left: np.ndarray, right: np.ndarray, pad: int) -> np.ndarray:
    """SGBM with both images padded on the left, so that the left border strip gets matched too."""
    lp = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    rp = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    raw = matcher.compute(lp, rp)[:, pad:]
    d = np.multiply(raw, np.float32(1.0 / 16.0), dtype=np.float32)
    np.copyto(d, np.float32(np.nan), where=raw < (matcher.getMinDisparity() * 16))
    return d


def _robust_smooth(d: np.ndarray, window_px: int, *tols_px: float) -> np.ndarray:
    """Replace a pixel by the mean of its valid window when that mean is within ``tol_px`` of it,
    once per tolerance in ``tols_px`` (in that order).

    Works in place on ``d`` (a C-contiguous float32 map that the caller owns) and returns it: each
    full-frame buffer costs its page faults, a third of this step's time when it allocates freely.
    A pass moves values but never fills or opens a hole, so the passes share the count of valid
    neighbours.
    """
    k = (window_px, window_px)
    finite = cv2.compare(d, d, cv2.CMP_EQ)  # 255 where finite: NaN != NaN
    n255 = cv2.boxFilter(finite, cv2.CV_32F, k, normalize=False, borderType=cv2.BORDER_REPLICATE)
    s, diff = np.empty_like(d), np.empty_like(d)
    for tol_px in tols_px:
        np.copyto(s, d)
        cv2.patchNaNs(s, 0.0)
        cv2.boxFilter(s, -1, k, dst=s, normalize=False, borderType=cv2.BORDER_REPLICATE)
        cv2.divide(s, n255, dst=s, scale=255.0)  # 0 where n = 0, which only happens at a hole
        cv2.absdiff(s, d, dst=diff)
        keep = cv2.compare(diff, float(tol_px), cv2.CMP_LT)  # never at a hole (NaN)
        cv2.copyTo(s, keep, d)
    return d


def to_uint8(img: np.ndarray, saturation_dn: int) -> np.ndarray:
    """Scale camera DN to 8 bit (SGBM works on 8-bit images); 8-bit input passes unchanged."""
    if img.dtype == np.uint8:
        return img
    scale = 255.0 / float(saturation_dn)
    return np.clip(img.astype(np.float32) * scale + 0.5, 0, 255).astype(np.uint8)


def match(left: np.ndarray, right: np.ndarray, spec: DenseMatcherSpec = DenseMatcherSpec()) -> np.ndarray:
    """Disparity of ``left`` against ``right`` (rectified, uint8, same shape); float32, NaN = hole.

    The disparity is ``u_left - u_right`` (positive for points in front of the cameras), on the
    left image's pixel grid. An image without texture (one grey level) gives all holes: nothing
    in it can be matched.
    """
    _check_images(left, right, spec)
    if not (np.ptp(left) and np.ptp(right)):
        return np.full(left.shape, np.nan, np.float32)
    pad = spec.levels + max(spec.min_disparity_px, 0)
    if spec.profile == "fast":
        return _match_row_pairs(_sgbm(spec), left, right, pad, spec)
    tols_px = (spec.smooth_tol_px,)
    if spec.profile == "accurate":
        out = _match_accurate(left, right, spec)
        if spec.align_window_px:
            out = align_step(out, left, right, spec.align_window_px, 0.5)
        if spec.first_smooth_tol_px:
            # a wider first pass pulls fills and noisy values that lie within a pixel of their
            # surface onto it; the narrow pass then refines (on the dev set under noise: A50
            # 0.414 -> 0.394 px on Laundry, total bad-2 0.701 -> 0.693 x SGBM's on Moebius)
            tols_px = (spec.first_smooth_tol_px, spec.smooth_tol_px)
    elif spec.profile == "single":
        out = _sgbm_padded(_sgbm(spec), left, right, pad)
    else:
        # the agreement of the two costs is a stricter check than SGBM's own left-right check
        # (identical result on Motorcycle), so both matchers skip it
        # nor does the intensity matcher need SGBM's speckle filter: a speckle only counts where
        # the rank matcher (which keeps its filter) agrees with it
        d_int = _sgbm_padded(_sgbm(spec, lr_check=False, speckles=False), left, right, pad)
        d_rank = _rank_row_pairs(_sgbm(spec, lr_check=False), left, right, pad, spec)
        out = _combine(d_int, d_rank, spec)
    if spec.smooth_window_px:
        out = _robust_smooth(out, spec.smooth_window_px, *tols_px)
    return out


def _check_images(left: np.ndarray, right: np.ndarray, spec: DenseMatcherSpec) -> None:
    """Two 2-D uint8 images of one shape, wide enough for the disparity range searched."""
    if left.shape != right.shape or left.ndim != 2:
        raise SensorInputError(f"match needs two 2-D (single-channel) images of one shape, got {left.shape} "
                               f"and {right.shape}")
    if left.dtype != np.uint8 or right.dtype != np.uint8:
        raise SensorInputError(f"match needs uint8 images, got {left.dtype} and {right.dtype}")
    span_px = abs(spec.min_disparity_px) + spec.levels
    if span_px >= left.shape[1]:
        raise SensorInputError(
            f"match: disparity range {spec.min_disparity_px}..{spec.min_disparity_px + spec.levels} px "
            f"(num_disparities {spec.num_disparities} rounded up to {spec.levels} levels) does not fit images "
            f"{left.shape[1]} px wide; need |min_disparity_px| + levels < width")


#: OpenCV SGBM's own pre-filter cap (its default, 0, stands for 15). The "accurate" profile's core
#: is plain SGBM: every pixel it keeps has plain SGBM's value and passed plain SGBM's checks.
PLAIN_PREFILTER_CAP = 15


def _match_accurate(left: np.ndarray, right: np.ndarray, spec: DenseMatcherSpec) -> np.ndarray:
    """The "accurate" profile: plain SGBM's verified pixels, and fills that are verified too.

    * Core: SGBM at full resolution with its left-right, uniqueness and speckle checks (no padding:
      the left border strip comes from the coarse match below, which is padded and cheap).
    * Hidden pixels (:meth:`HoleRuns.hidden`): a hole whose left neighbour's surface, continued, lands in the
      second image where its right neighbour (nearer) already lands is occluded there; it takes the
      farther surface. This is checked from the geometry of the verified pixels, never guessed at
      the border.
    * Coarse candidates (:func:`_coarse_match`): SGBM on block means of both images (4 rows x 2
      columns, half the levels) where that match passed its own left-right, uniqueness and speckle
      checks. Averaging eight pixels cuts the camera noise to a third (which is what keeps holes
      few under noise) at about 0.15 x the core's time (2 x 2 blocks: 0.25 x; 4 x 2 changed total
      bad-2 by at most 0.012 x SGBM's on the dev set). Where the surface on a border
      hole's right, continued, would match outside the second image, no value is taken: in that
      strip it is a match found for a pixel that has none.
    * Census choice (:func:`~sensors.stereo.holes.census_choice`): a hole takes the coarse value
      unless the surface of its row neighbour before or after matches by a clear census margin
      better (coarse SGBM fattens nearer surfaces over background and misses thin structures);
      where the coarse match failed its checks, the better-matching neighbour's surface. On the dev
      set (clean) this cut total bad-2 by 0.013-0.05 x SGBM's on the Middlebury pairs.

    The sub-pixel alignment step (:func:`~sensors.stereo.align.align_step`) and the robust smoothing
    follow in :func:`match`. Pixels whose match would fall outside the second image (``u - d < 0``)
    stay holes. All fills work on the holes' flat indices only (no full-frame passes besides the
    matchers, the census transform and the alignment step).
    """
    d = _sgbm_plain(_sgbm(spec, prefilter_cap=PLAIN_PREFILTER_CAP), left, right)
    flat = d.ravel()
    hole = np.flatnonzero(np.isnan(flat))  # a bool mask: np.flatnonzero takes 3 x longer on OpenCV's 0/255
    if hole.size == 0:
        return d
    runs = HoleRuns(hole, d.shape[1], flat)
    hidden, farther = runs.hidden(spec.agree_tol_px)
    flat[hole[hidden]] = farther
    rest = hole[~hidden & ~runs.outside()]
    if rest.size:
        flat[rest] = census_choice(left, right, flat, rest, _coarse_match(left, right, spec, rest),
                                   window_px=spec.census_window_px, stride_px=spec.census_stride_px,
                                   margin_bits=spec.census_margin_bits)
    return d


def _sgbm_plain(matcher: cv2.StereoSGBM, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """OpenCV SGBM as it is (its leftmost ``levels`` columns stay holes), in px, NaN = hole."""
    raw = matcher.compute(left, right)
    d = np.multiply(raw, np.float32(1.0 / 16.0), dtype=np.float32)
    np.copyto(d, np.float32(np.nan), where=raw < (matcher.getMinDisparity() * 16))
    return d


def _coarse_match(left: np.ndarray, right: np.ndarray, spec: DenseMatcherSpec, at: np.ndarray) -> np.ndarray:
    """Disparity [px] at the flat pixel indices ``at`` from SGBM on block averages of both images,
    ``coarse_rows`` rows by ``coarse_factor`` columns.

    The coarse match is padded on the left (so that the border strip can match) and each coarse
    pixel gives the full-resolution pixels of its block ``coarse_factor`` times its disparity.
    Pixels whose match falls left of the second image, and the last rows / columns of an image
    that the block does not divide, get NaN.
    """
    h, w = left.shape
    fy, fx = spec.coarse_rows, spec.coarse_factor
    out = np.full(at.size, np.nan, np.float32)
    if h < 2 * fy or w < 2 * fx or at.size == 0:
        return out
    lo = spec.min_disparity_px // fx
    hi = -(-(spec.min_disparity_px + spec.levels) // fx)
    coarse = replace(spec, min_disparity_px=lo, num_disparities=hi - lo)
    small = [_block_mean(img, fy, fx) for img in (left, right)]
    d = _sgbm_padded(_sgbm(coarse), *small, coarse.levels + max(lo, 0))
    return _upsample_at(d, at, w, fy, fx)


def _block_mean(img: np.ndarray, fy: int, fx: int) -> np.ndarray:
    """Means of the ``fy x fx`` blocks of a uint8 image (rounded; the incomplete last blocks dropped).

    A normalised box filter sampled at the blocks' corners: ``cv2.resize`` with ``INTER_AREA`` takes
    its general path for unequal factors (three times the time) and weighs in the partial blocks.
    """
    h, w = img.shape[0] // fy * fy, img.shape[1] // fx * fx
    mean = cv2.boxFilter(img[:h, :w], -1, (fx, fy), anchor=(0, 0))
    return np.ascontiguousarray(mean[::fy, ::fx])


def _upsample_at(d: np.ndarray, at: np.ndarray, w: int, fy: int, fx: int) -> np.ndarray:
    """``fx`` times the coarse disparity ``d`` (blocks of ``fy`` rows by ``fx`` columns) at the
    flat full-resolution indices ``at``.

    Coarse pixel ``(i, j)`` covers full pixels ``fy i..fy i + fy - 1`` (rows) and ``fx j..fx j + fx - 1``
    (bilinear interpolation inside surfaces changed no figure of the dev set by 0.01 for 2 x 2 blocks
    and cost 5 % of the profile's time). NaN outside the coarse grid and where the match would fall
    left of the second image.
    """
    y, x = np.divmod(at, w)
    out = np.full(at.size, np.nan, np.float32)
    inside = (y < fy * d.shape[0]) & (x < fx * d.shape[1])
    x = x[inside]
    vals = d[y[inside] // fy, x // fx] * np.float32(fx)
    with np.errstate(invalid="ignore"):
        vals[vals > x] = np.nan
    out[inside] = vals
    return out


def _half_rows(img: np.ndarray) -> np.ndarray:
    """Row pairs averaged into one row (half the rows, all columns), rounded half to even.

    ``cv2.addWeighted`` on the even and odd row views gives the same bytes as ``cv2.resize`` with
    ``INTER_AREA`` at a tenth of its time (that resize takes its general area path for a factor of 2
    in one axis).
    """
    h = img.shape[0] - img.shape[0] % 2
    return cv2.addWeighted(img[0:h:2], 0.5, img[1:h:2], 0.5, 0.0)


def _rows_back(d: np.ndarray, h: int, tol_px: float) -> np.ndarray:
    """Half-height disparity ``d`` back to ``h`` rows.

    A half-height row ``i`` sits at full-height row ``2 i + 0.5``: full row ``2 i`` is
    ``3/4 d[i] + 1/4 d[i - 1]``, row ``2 i + 1`` is ``3/4 d[i] + 1/4 d[i + 1]``, except across a
    depth edge (neighbours more than ``tol_px`` apart) or next to a hole, where the nearer half row
    is taken alone: mixing a board's and the floor's disparities would invent a surface.
    """
    hh = d.shape[0]
    out = np.empty((h, d.shape[1]), np.float32)
    even, odd = out[0:2 * hh:2], out[1:2 * hh:2]
    even[:] = d
    odd[:] = d
    with np.errstate(invalid="ignore"):
        for rows, cur, nb in ((even[1:], d[1:], d[:-1]), (odd[:-1], d[:-1], d[1:])):
            mix = np.abs(nb - cur) <= tol_px
            np.copyto(rows, np.float32(0.75) * cur + np.float32(0.25) * nb, where=mix)
    if h > 2 * hh:
        out[-1] = out[-2]
    return out


def _match_row_pairs(matcher: cv2.StereoSGBM, left: np.ndarray, right: np.ndarray, pad: int,
                     spec: DenseMatcherSpec) -> np.ndarray:
    """The "fast" profile: SGBM on row-pair averages, robust smoothing, rows interpolated back.

    Rectified matches lie on one row, so averaging two rows keeps every column (and the
    disparity's sub-pixel precision) and halves the matcher's work; it also averages the two rows'
    noise (see :func:`_rows_back` for the way back to full height).
    """
    h, w = left.shape
    if h < 4:
        return _inside(_sgbm_padded(matcher, left, right, pad))
    # filling its hidden holes (HoleRuns.hidden, as "accurate" does) would cut its total bad-2 on
    # the dev set from 0.76 to 0.69 x plain SGBM's but cost 0.04 x SGBM's time: the profile would
    # no longer keep to 0.7 x
    d = _inside(_sgbm_padded(matcher, _half_rows(left), _half_rows(right), pad))
    if spec.smooth_window_px:
        d = _robust_smooth(d, spec.smooth_window_px, spec.smooth_tol_px)
    return _rows_back(d, h, spec.agree_tol_px)


def _inside(d: np.ndarray) -> np.ndarray:
    """``d`` with holes where the match ``u - d`` falls left of the second image (in place).

    The padding lets the left border strip match; a value whose match lies in the padding is
    not a measurement.
    """
    u = np.arange(d.shape[1], dtype=np.float32)
    with np.errstate(invalid="ignore"):
        d[d > u] = np.nan
    return d


def _rank_row_pairs(matcher: cv2.StereoSGBM, left: np.ndarray, right: np.ndarray, pad: int,
                    spec: DenseMatcherSpec) -> np.ndarray:
    """The second opinion of "two_costs": SGBM on the rank transforms, averaged over row pairs.

    The rank transform is taken at full resolution (its window sees the true neighbourhood), the
    matcher runs on row-pair averages of it (half the rows: SGBM's time goes with the pixel count
    far more than with the levels), and each full row takes the value of the half row it was
    averaged into. The intensity matcher keeps full resolution and gives the value; this one only
    has to agree with it (interpolating the rows, as :func:`_rows_back` does, changes the agreement
    by less than 0.05 % of the pixels on Motorcycle and costs more than the repeat).
    """
    h = left.shape[0]
    rl, rr = rank_transform(left, spec.rank_window_px), rank_transform(right, spec.rank_window_px)
    if h < 4:
        return _sgbm_padded(matcher, rl, rr, pad)
    d = np.repeat(_sgbm_padded(matcher, _half_rows(rl), _half_rows(rr), pad), 2, axis=0)
    return d if h % 2 == 0 else np.vstack([d, d[-1:]])


def _run_ends(hole: np.ndarray, pos: np.ndarray, line_px: int, vals: np.ndarray, reach_px: int,
              lines: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Nearest valid value before / after each invalid pixel along its line (NaN if none within reach).

    ``hole`` are the sorted flat indices of the invalid pixels in a C-ordered layout whose lines are
    ``line_px`` long, ``pos`` their positions along the line, ``vals`` the image's flat (row-major)
    values; ``lines`` > 0 says the layout is the transposed image (columns as lines, ``lines`` of
    them = the image's width). An invalid pixel's nearest valid neighbours along a line are the two
    ends of the run of invalid pixels it lies in, so one pass over the holes finds them all (no
    full-frame work); holes wider than the reach stay unfilled on purpose (nothing reliable
    continues across them).
    """
    nan = np.float32(np.nan)
    n = hole.size
    new_run = np.empty(n, bool)
    new_run[0] = True
    np.not_equal(np.diff(hole), 1, out=new_run[1:])
    new_run[1:] |= pos[1:] == 0
    first = np.flatnonzero(new_run)  # index (into ``hole``) of each run's first pixel
    length = np.diff(first, append=n)
    start, start_pos = hole[first], pos[first]
    end_pos = start_pos + length - 1
    at_b = np.maximum(start - 1, 0)
    at_a = np.minimum(start + length, vals.size - 1)
    if lines:  # layout index -> row-major index
        at_b = (at_b % line_px) * lines + at_b // line_px
        at_a = (at_a % line_px) * lines + at_a // line_px
    b_val = np.where(start_pos > 0, vals[at_b], nan)
    a_val = np.where(end_pos < line_px - 1, vals[at_a], nan)
    before, after = np.repeat(b_val, length), np.repeat(a_val, length)
    for k in np.flatnonzero(length > reach_px):  # rare: at most (pixels / reach) runs
        s, run_px = first[k], length[k]
        before[s + reach_px:s + run_px] = nan
        after[s:s + run_px - reach_px] = nan
    return before, after


def _neighbours(out: np.ndarray, hole: np.ndarray, reach_px: int) -> tuple[np.ndarray, ...]:
    """Nearest valid values before / after the holes of ``out`` (sorted flat indices ``hole``, all
    its non-finite pixels) along the row and along the column: ``(before, after, above, below)``."""
    h, w = out.shape
    flat = out.ravel()
    r, c = np.divmod(hole, w)
    row_b, row_a = _run_ends(hole, c, w, flat, reach_px)
    # columns: the same in the transposed layout, then back to the row-major order of ``hole``
    at_t = c * h + r
    in_t = np.zeros(h * w, bool)
    in_t[at_t] = True
    hole_t = np.flatnonzero(in_t)
    col_b, col_a = _run_ends(hole_t, hole_t % h, h, flat, reach_px, lines=w)
    buf = np.empty(h * w, np.float32)
    buf[hole_t] = col_b
    col_b = buf[at_t]
    buf[hole_t] = col_a
    col_a = buf[at_t]
    return row_b, row_a, col_b, col_a


def _combine(d_a: np.ndarray, d_b: np.ndarray, spec: DenseMatcherSpec) -> np.ndarray:
    """Agreement core of two disparity maps, the left border strip, and surface-continuing fills.

    Fill votes come from the nearest confident pixel before and after along the row and above and
    below along the column. Where the row rises towards the right (``after`` more than
    ``agree_tol_px`` above ``before``) the hole lies where the left view sees background that a
    nearer surface hides from the right view: both matchers tend to fatten the nearer surface into
    it, so there the nearer side does not vote and the farther side (``before``) votes twice.
    """
    agree = cv2.compare(cv2.absdiff(d_a, d_b), float(spec.agree_tol_px), cv2.CMP_LE)  # 255/0; NaN: 0
    out = np.full(d_a.shape, np.nan, np.float32)
    cv2.copyTo(d_a, agree, out)  # the value of the first (full-resolution) matcher
    agree = agree != 0
    # Left border: pixels whose match falls left of the second image (u - d < 0) have no confident
    # pixel before them in their row; the first confident value to their right is the background
    # they belong to. Such pixels lie left of the largest disparity searched.
    valid = agree
    rows = np.arange(out.shape[0])
    first = np.argmax(valid, axis=1)
    first_val = np.where(valid[rows, first], out[rows, first], np.float32(np.nan))
    with np.errstate(invalid="ignore"):
        reach = np.minimum(np.ceil(first_val), first)  # strip: u < first and u < first_val
    span = int(np.nanmax(reach, initial=0))
    if span > 0:
        u = np.arange(span, dtype=np.float32)[None, :]
        with np.errstate(invalid="ignore"):
            strip = (u < first[:, None]) & (u < first_val[:, None])
        np.copyto(out[:, :span], np.broadcast_to(first_val[:, None], strip.shape), where=strip)
        valid[:, :span] |= strip
    cands = (d_a.ravel(), d_b.ravel())
    tol = np.float32(spec.fill_tol_px)
    hole = np.flatnonzero(~valid)
    flat = out.ravel()
    for _ in range(spec.fill_passes):
        if hole.size == 0:
            break
        before, after, above, below = _neighbours(out, hole, FILL_REACH_PX)
        with np.errstate(invalid="ignore"):
            rising = after > before + spec.agree_tol_px
        after[rising] = np.nan
        filled = np.full(hole.size, np.nan, np.float32)
        for cand in cands:
            c = cand[hole]
            with np.errstate(invalid="ignore"):  # a NaN candidate or neighbour gives no vote
                near_before = np.abs(c - before) <= tol
                votes = near_before.view(np.uint8) + (np.abs(c - after) <= tol).view(np.uint8)
                votes += (np.abs(c - above) <= tol).view(np.uint8)
                votes += (np.abs(c - below) <= tol).view(np.uint8)
                votes += (rising & near_before).view(np.uint8)
            ok = (votes >= 2) & np.isnan(filled)
            filled[ok] = c[ok]
        flat[hole] = filled
        hole = hole[np.isnan(filled)]
    return out
