"""The refined rope detector: the paper's steps made sub-pixel, adaptive and robust.

Per frame, on the region of interest only (all vectorised numpy/OpenCV, no per-pixel Python):

* threshold (adaptive): frame checks (black, saturated) relative to the bit depth, then the noise
  level of the horizontal gradient (robust: median absolute value, the rope's few edge pixels do
  not move a median); every significance test below is a multiple of it, so thresholds follow the
  lighting, the gain and the wall texture.
* edges: a dark-bar score per pixel, ``min(falling edge here, strongest rising edge one rope width
  to the right)``, which a single step (a column edge, a shadow) cannot fake. Significant bar
  pixels vote for the line from the pivot through them (a 1-D Hough transform in pivot angle);
  each peak is a candidate rope. Per candidate, every row's bar is located to the pixel and a
  robust line fitted; the winner's two edges are then located to sub-pixel precision per row, as
  the extremum of a derivative-of-Gaussian response (sigma 1 px) refined by a Gaussian fitted to
  its five samples around the peak (:func:`_peak_offset`: at most 0.003 px of pixel locking for
  any blur from none to 1 px). Smoothing first makes the edge response near-Gaussian whatever the
  lens does, which is what keeps the interpolation nearly free of pixel locking. When structure
  sits next to the edges (a specular stripe along the rope), the frame switches to the 3-point
  fit, which that structure pulls less, and the pivot prior is dropped (see ``geometry``).
* geometry: the rope centre per row (mid-point of its two edges), an iteratively re-weighted
  (Tukey biweight) line fit that rejects rows spoiled by dust, glare and clutter, then the pivot
  as a prior (``pivot_sigma_px``) when it agrees with the free line and the edges are clean, and
  the confidence from the residuals. The pivot is what makes the angle precise: 120 ROI rows
  spread 35 px (standard deviation) about their middle, while the pivot is ~830 px away, so a
  centre error tilts a line through the pivot ~24x less than a free line's slope. But structure along the edges shifts the whole centre
  line sideways, which a free line shrugs off and a pivot-constrained one turns into a tilt; hence
  the two gates (consistency with the free line, edge contamination).

Known limit: an asymmetric specular stripe within ~3 px of an edge on a rope hanging within ~1 deg
of the image vertical is the hardest case tried (errors up to ~0.03 deg with the pivot prior,
up to ~0.1 deg for a free line): the sub-pixel phase then hardly changes along the rope, so a
phase-dependent edge error tilts the line instead of averaging out.

Never a confident wrong number: when no candidate, or more than one, survives these tests the
result is a :class:`~sensors.common.NoMeasurement` with the reason.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from sensors.common import NoMeasurement
from sensors.sway.calibration import SwayCalibration

_MAD = 1.4826  # MAD -> standard deviation for Gaussian data


@dataclass(frozen=True)
class RefinedParams:
    """Tuning of the refined detector; the defaults are what the tests and benchmarks use.

    ==========================  ======  ========================================================
    field                       unit    meaning
    ==========================  ======  ========================================================
    dark_floor                  -       frame_black when the ROI's 90th percentile (99th for a
                                        bright rope) is below this share of full scale above black
    saturated_share             -       frame_saturated when this share of ROI pixels is clipped
    detect_snr                  -       bar pixels vote when their score exceeds this many noise
                                        standard deviations of the gradient
    edge_snr                    -       a row's sub-pixel edge counts when its response exceeds
                                        this many noise standard deviations
    min_row_share               -       share of ROI rows the rope must be found in
    candidate_share             -       Hough peaks below this share of the rows are not ropes
    edge_sigma_px               px      sigma of the derivative-of-Gaussian edge filter
    search_px                   px      per-row window around the coarse line (stage A)
    max_sigma_deg               deg     fit_uncertain when the angle's standard error is larger
    confidence_ref_deg          deg     standard error at which confidence falls to half
    pivot_gate                  -       the pivot prior is used while the free line passes it
                                        within this many combined standard errors
    max_contamination           -       ... and while the median edge contamination (structure
                                        next to the edges, :meth:`subpixel_edges`) stays below;
                                        when the pivot is not used, the free and the pivot line's
                                        disagreement adds to the reported standard error
    robust_interp_contamination -       above this median contamination the 3-point sub-pixel
                                        fit replaces the 5-point one for the frame
    slope_floor_px              px      systematic centre error between the top and the bottom
                                        of the used rows that no residual shows (sub-pixel
                                        locking, wall texture along the edges): it adds
                                        ``slope_floor_px / row span`` to the free line's slope
                                        error in the pivot gate, so that the gate's width
                                        scales with the pivot's lever arm at any resolution
    ==========================  ======  ========================================================
    """

    dark_floor: float = 0.01
    saturated_share: float = 0.98
    detect_snr: float = 4.0
    edge_snr: float = 5.0
    min_row_share: float = 0.5
    candidate_share: float = 0.25
    edge_sigma_px: float = 1.0
    search_px: int = 8
    max_sigma_deg: float = 0.25
    confidence_ref_deg: float = 0.05
    pivot_gate: float = 3.0
    max_contamination: float = 0.25
    robust_interp_contamination: float = 0.15
    max_candidates: int = 4
    slope_floor_px: float = 0.1


@dataclass
class LineFit:
    """A robust straight-line fit ``u = a + b (v - v_mid)`` of the rope centre over the ROI rows."""

    a: float
    b: float
    v_mid: float
    sigma_a: float
    sigma_b: float
    scale_px: float
    inliers: np.ndarray        # bool per fitted row
    n_used: int
    inflation: float = 1.0     # factor applied to the textbook standard errors (row correlation)


class RoiGeometry:
    """What depends only on the calibration and the frame size: ROI bounds, row coordinates, vote bins.

    Detection (votes, the coarse line) runs on every second ROI row: the rope is nearly vertical,
    the Sobel filter already averages three rows, and half the rows halve the cost of the two
    widest array passes. The sub-pixel stage uses every row.
    """

    DETECT_STEP = 2

    def __init__(self, cal: SwayCalibration, height_px: int, width_px: int, search_px: int) -> None:
        self.shape = (height_px, width_px)
        self.top, self.bottom, self.left, self.right = cal.roi(height_px, width_px)
        self.n_rows, self.n_cols = self.bottom - self.top, self.right - self.left
        self.v = np.arange(self.top, self.bottom, dtype=np.float64) + 0.5
        self.u_p, self.v_p = cal.pivot_px
        self.v_mid = float(self.v.mean())
        w_lo, w_hi = cal.rope_width_px
        self.w_lo, self.w_hi = float(w_lo), float(w_hi)
        self.k_lo, self.k_hi = max(1, math.floor(w_lo) - 1), math.ceil(w_hi) + 1
        self.lever = self.v - self.v_p
        self.v_det = self.v[::self.DETECT_STEP]
        self.lever_det = self.lever[::self.DETECT_STEP]
        self.pad = search_px + self.k_hi + 2
        # Votes are binned by the angle of the line from the pivot; half a pixel at mid-ROI per bin.
        self.bin_rad = 0.5 / (self.v_mid - self.v_p)
        u = np.arange(self.left, self.right, dtype=np.float64) + 0.5
        phi = np.arctan2(u[None, :] - self.u_p, self.lever_det[:, None])
        self.phi0 = float(phi.min())
        self.bins = np.floor((phi - self.phi0) / self.bin_rad).astype(np.intp)
        self.n_bins = int(self.bins.max()) + 1
        self.dilate_kernel = np.ones((1, self.k_hi - self.k_lo + 1), np.uint8)
        # flat-index bases: gathering with np.take on raveled arrays costs a fraction of fancy or
        # take_along_axis indexing at these sizes, and clipping is done with plain ufuncs
        self.padded_width = self.n_cols + 2 * self.pad
        self.base_det = (np.arange(self.v_det.size, dtype=np.intp) * self.padded_width)[:, None]
        self.base_roi = (np.arange(self.n_rows, dtype=np.intp) * self.n_cols)[:, None]


def _clip_(a: np.ndarray, lo, hi) -> None:
    """In-place clip with two ufuncs (np.clip's wrapper costs more than the work at these sizes)."""
    np.maximum(a, lo, out=a)
    np.minimum(a, hi, out=a)


def _median(a: np.ndarray) -> float:
    """Upper median by partition (several times faster than np.median on the short arrays here)."""
    k = a.size // 2
    return float(np.partition(a, k)[k])


def _sobel_noise(g: np.ndarray) -> float:
    """Robust standard deviation of the gradient image (median of |g| over a subsample)."""
    return _median(np.abs(g[::4, ::8]).ravel()) * _MAD


def _dog_kernel(sigma: float) -> np.ndarray:
    r = max(2, math.ceil(3 * sigma))
    j = np.arange(-r, r + 1, dtype=np.float64)
    k = j * np.exp(-0.5 * (j / sigma) ** 2)
    k /= (j * k).sum()  # unit response to a unit ramp (correlation, as cv2.filter2D applies it)
    return k.astype(np.float32)


def frame_checks(roi_raw: np.ndarray, sat_dn: float, black_dn: float, p: RefinedParams,
                 bright: bool = False) -> NoMeasurement | None:
    """frame_saturated / frame_black on the raw ROI, relative to the bit depth; None when usable.

    ``bright`` (a bright rope on a dark background) swaps which end of the range hides the rope:
    the checks are on the light the camera got, so they read the raw ROI either way.
    """
    n = roi_raw.shape[0] * roi_raw.shape[1]
    clip = roi_raw >= sat_dn
    clipped = np.count_nonzero(clip) if roi_raw.ndim == 2 else np.count_nonzero(clip.any(axis=-1))
    if clipped >= p.saturated_share * n:
        return NoMeasurement("frame_saturated", f"{100 * clipped / n:.1f} % of the ROI is at full scale ({sat_dn:g} DN)")
    sub = roi_raw[::4, ::8].ravel()
    # the lit part is the wall for a dark rope (most of the ROI) and the rope itself for a bright one
    q = 0.99 if bright else 0.9
    k = int(q * (sub.size - 1))
    level = float(np.partition(sub, k)[k])
    floor = black_dn + p.dark_floor * (sat_dn - black_dn)
    if level < floor:
        return NoMeasurement("frame_black", f"the ROI's {round(100 * q)}th percentile is {level:.1f} DN, "
                             f"below the dark floor {floor:.1f} DN")
    return None


class RefinedDetector:
    """The refined pipeline's steps after the ROI is cut; see the module docstring."""

    def __init__(self, cal: SwayCalibration, params: RefinedParams) -> None:
        self.cal, self.p = cal, params
        self.kernel = _dog_kernel(params.edge_sigma_px)[None, :]
        self.kernel_norm = float(np.sqrt((self.kernel.astype(np.float64) ** 2).sum()))

    # -- threshold ---------------------------------------------------------------------------------

    def gradient(self, roi: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Horizontal Sobel gradient of the detection rows, its robust noise, and the per-pixel noise [DN]."""
        g = cv2.Sobel(roi, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)[::RoiGeometry.DETECT_STEP]
        sg = _sobel_noise(g)
        # the Sobel x kernel has squared norm 2 * (1 + 4 + 1) = 12 for white noise
        return g, sg, sg / math.sqrt(12.0)

    # -- edges -------------------------------------------------------------------------------------

    def bar_score(self, g: np.ndarray, geo: RoiGeometry) -> tuple[np.ndarray, np.ndarray]:
        """Dark-bar score ``min(-g(u), max g(u + [k_lo, k_hi]))`` and ``g``, both zero-padded by ``geo.pad``.

        A falling edge with a rising edge one rope width to its right scores high; a lone step
        scores at most zero on one side. Not clipped at zero: only ``score > thr > 0`` matters.
        """
        n, w = g.shape
        pad = geo.pad
        dmax = cv2.dilate(g, geo.dilate_kernel, anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0)
        score = np.zeros((n, w + 2 * pad), np.float32)
        m = w - geo.k_lo
        np.minimum(np.negative(g[:, :m]), dmax[:, geo.k_lo:], out=score[:, pad:pad + m])
        gp = np.zeros((n, w + 2 * pad), np.float32)
        gp[:, pad:pad + w] = g
        return score, gp

    def candidates(self, score: np.ndarray, thr: float, geo: RoiGeometry) -> list[tuple[float, float]]:
        """Hough peaks in pivot angle: ``[(phi_rad, votes)]``, strongest first."""
        core = score[:, geo.pad:geo.pad + geo.n_cols]
        votes = geo.bins[core > thr]
        if votes.size == 0:
            return []
        acc = np.bincount(votes, minlength=geo.n_bins).astype(np.float32)
        acc = np.convolve(acc, np.ones(5, np.float32), mode="same")
        sep = max(3, int(math.ceil(geo.w_hi / 0.5)))
        # votes are counted on the detection rows, so the floor is a share of those
        floor = self.p.candidate_share * geo.v_det.size
        out = []
        for _ in range(self.p.max_candidates):
            i = int(np.argmax(acc))
            if acc[i] < floor:
                break
            out.append((geo.phi0 + (i + 0.5) * geo.bin_rad, float(acc[i])))
            acc[max(0, i - sep):i + sep + 1] = 0
        return out

    def coarse_line(self, score: np.ndarray, gp: np.ndarray, thr: float, phi: float, geo: RoiGeometry):
        """Stage A: per detection row the integer bar near the pivot line at ``phi``, then a robust line.

        Returns ``(fit, width_px)`` in image coordinates (``u`` of the rope centre), or None when
        the bar is found in too few rows or they do not line up.
        """
        s, pad, pw = self.p.search_px, geo.pad, geo.padded_width
        u_left = geo.u_p + geo.lever_det * math.tan(phi)               # image u of the left edge
        c0 = np.rint(u_left - 0.5 - geo.left).astype(np.intp) - s
        cols = c0[:, None] + np.arange(pad, pad + 2 * s + 1)
        _clip_(cols, 0, pw - 1)
        win = np.take(score, geo.base_det + cols)
        j = win.argmax(axis=1)
        ok = np.take_along_axis(win, j[:, None], axis=1)[:, 0] > thr
        L = c0 + j
        # the right edge: strongest rising gradient one rope width to the right
        rc = L[:, None] + np.arange(pad + geo.k_lo, pad + geo.k_hi + 1)
        _clip_(rc, 0, pw - 1)
        R = L + geo.k_lo + np.take(gp, geo.base_det + rc).argmax(axis=1)
        ok &= (L >= 0) & (R < geo.n_cols)
        min_rows = self.p.min_row_share * ok.size
        if ok.sum() < min_rows:
            return None
        centre = geo.left + (L[ok] + R[ok]) * 0.5 + 0.5
        v = geo.v_det[ok]
        # integer positions: reject rows off the median offset from the pivot line, then least squares
        r = centre - (geo.u_p + (v - geo.v_p) * math.tan(phi))
        x = v - geo.v_mid
        keep = np.abs(r - _median(r)) <= 3.0
        for tol in (1.5, 1.5):
            ab = _wls(x, centre, keep.astype(np.float64))
            if ab is None:
                return None
            keep = np.abs(centre - (ab[0] + ab[1] * x)) <= tol
        n_keep = int(keep.sum())
        if n_keep < min_rows:
            return None
        # a coarse line needs no standard errors; the sub-pixel stage refits
        fit = LineFit(ab[0], ab[1], geo.v_mid, 0.0, 0.0, 0.35, keep, n_keep)
        return fit, _median((R - L)[ok][keep].astype(np.float64))

    def subpixel_edges(self, roi: np.ndarray, fit: LineFit, width_px: float, noise_px: float, geo: RoiGeometry):
        """Stage B: both rope edges per row to sub-pixel, as extrema of the derivative-of-Gaussian response.

        Returns ``(centre_u, width, ok, contamination)`` per ROI row (image coordinates;
        contamination: the strongest response near either edge that a clean step would not have,
        as a share of that edge's strength; see the comment at its computation).
        """
        n, w = roi.shape
        half = int(math.ceil(geo.w_hi / 2)) + 6
        bw = 2 * half + 1
        centre = fit.a + fit.b * (geo.v - fit.v_mid)                  # image u
        first = np.rint(centre - 0.5 - geo.left).astype(np.intp) - half   # band's first ROI column
        ok = (first >= 0) & (first + bw <= w)
        cols = first[:, None] + np.arange(bw)
        _clip_(cols, 0, w - 1)
        band = np.take(roi, geo.base_roi + cols)
        resp = cv2.filter2D(band, cv2.CV_32F, self.kernel, borderType=cv2.BORDER_REPLICATE)
        # predicted edge columns inside the band; the extremum is searched +-2 px around them
        x_c = centre - 0.5 - geo.left - first                         # band coordinate of the centre
        base = (np.arange(n, dtype=np.intp) * bw)[:, None]
        offs = np.arange(-2, 3)
        lw = np.rint(x_c - width_px / 2).astype(np.intp)[:, None] + offs
        rw = np.rint(x_c + width_px / 2).astype(np.intp)[:, None] + offs
        _clip_(lw, 2, bw - 3)
        _clip_(rw, 2, bw - 3)
        li = np.take(resp, base + lw).argmin(axis=1)
        ri = np.take(resp, base + rw).argmax(axis=1)
        ok &= (li > 0) & (li < 4) & (ri > 0) & (ri < 4)   # an extremum, not the window's end
        r1 = np.arange(n)
        lc, rc = lw[r1, li], rw[r1, ri]
        # Each edge's neighbourhood in one gather: left edge offsets -7..3, right edge -3..7 (the
        # outside of the rope first), from which come the five samples around each peak (left
        # negated so both are peaks) and the contamination test below.
        il = lc[:, None] + np.arange(-7, 4)
        ir = rc[:, None] + np.arange(-3, 8)
        _clip_(il, 0, bw - 1)
        _clip_(ir, 0, bw - 1)
        wl, wr = np.take(resp, base + il), np.take(resp, base + ir)
        y = np.concatenate([-wl[:, 5:10], wr[:, 1:6]])
        sl, sr = y[:n, 2], y[n:, 2]
        # Structure next to an edge (a specular stripe, a speck) shows as a response of the opposite
        # sign within 3 px of it, or of the same sign 4-7 px outside it (the silhouette is further
        # out than the edge found); a clean blurred step has neither. Either shifts the edge, and so
        # the whole centre line sideways when it runs along the rope: harmless to a free line's
        # slope, but a line forced through the pivot would tilt. The caller drops the pivot then.
        opp_l, out_l = wl[:, 4:].max(axis=1), -wl[:, :4].min(axis=1)
        opp_r, out_r = -wr[:, :7].min(axis=1), wr[:, 7:].max(axis=1)
        contamination = np.maximum(np.maximum(opp_l, out_l) / np.maximum(sl, 1e-6),
                                   np.maximum(opp_r, out_r) / np.maximum(sr, 1e-6))
        # A clean rope: the 5-point fit (least pixel locking). Structure next to its edges: the
        # 3-point fit, which that structure pulls far less (on a small angle the 5-point fit's error
        # there tilted a free line by up to 0.1 deg, the 3-point one by 0.03 deg). One choice per
        # frame: rows switching between two estimators with different biases would bend the line.
        cand = ok & (np.minimum(sl, sr) > 0)
        dirty = cand.any() and _median(contamination[cand]) > self.p.robust_interp_contamination
        off = _peak_offset3(y) if dirty else _peak_offset(y)
        xl, xr = lc + off[:n], rc + off[n:]
        ok &= np.isfinite(off[:n]) & np.isfinite(off[n:])
        weak = np.minimum(sl, sr)
        ok &= weak > self.p.edge_snr * noise_px * self.kernel_norm
        # a row whose edge contrast collapsed (glare, a speck on the edge) is not this rope's row
        if ok.any():
            med = _median(weak[ok])
            ok &= (weak > 0.4 * med) & (np.maximum(sl, sr) < 2.5 * med)
        wid = xr - xl
        ok &= (wid >= geo.w_lo) & (wid <= geo.w_hi)
        if ok.sum() >= 3:
            mw = _median(wid[ok])
            ok &= np.abs(wid - mw) <= max(1.0, 4 * _MAD * _median(np.abs(wid[ok] - mw)))
        # band x -> image u: column (first + x) has its centre at left + first + x + 0.5
        u = geo.left + first + (xl + xr) * 0.5 + 0.5
        return u, wid, ok, contamination


def _peak_offset(y: np.ndarray) -> np.ndarray:
    """Sub-pixel offset of a peak from its 5 samples ``y[:, 0..4]`` (centre at index 2), within +-1.

    Least-squares parabola through the logarithms (a Gaussian fitted to 5 points). Measured on
    rope edges blurred by 0 to 1 px, box or Gaussian pixels: at most 0.003 px of pixel locking,
    where the usual 3-point parabola has up to 0.03 px and a 3-point Gaussian up to 0.035 px
    (both enough to tilt a free line by 0.03 deg at small angles, where the sub-pixel phase
    hardly changes along the rope). The price is about 12 % more noise than 3 points.
    """
    floor = np.maximum(np.abs(y[:, 2:3]) * np.float32(1e-3), np.float32(1e-12))
    ly = np.log(np.maximum(y, floor))
    # least-squares parabola over x = -2..2: c1 = sum(x y)/10, c2 = sum((x^2 - 2) y)/14
    c1 = ly @ np.array([-0.2, -0.1, 0.0, 0.1, 0.2], np.float32)
    c2 = ly @ np.array([2, -1, -2, -1, 2], np.float32) / np.float32(14)
    with np.errstate(divide="ignore", invalid="ignore"):
        off = -c1 / (2 * c2)
    off[~((c2 < -1e-6) & (np.abs(off) <= 1.0))] = np.nan
    return off


def _wls(x: np.ndarray, u: np.ndarray, w: np.ndarray) -> tuple[float, float] | None:
    """Weighted least-squares ``u = a + b x``; None when the rows do not determine a slope."""
    sw = float(w.sum())
    if sw < 3:
        return None
    wx = w * x
    sx, su = float(wx.sum()), float(w @ u)
    sxx, sxu = float(wx @ x), float(wx @ u)
    den = sw * sxx - sx * sx
    if den <= 1e-12 * max(1.0, sw * sxx):
        return None
    b = (sw * sxu - sx * su) / den
    return (su - b * sx) / sw, b


def _peak_offset3(y: np.ndarray) -> np.ndarray:
    """Sub-pixel offset from the middle three of five samples (Gaussian 3-point interpolation), within +-1.

    More pixel locking than :func:`_peak_offset` on a clean edge (up to 0.035 px with no blur), but
    much less pulled by structure 2-3 px from the edge, which the outer two samples see.
    """
    floor = np.maximum(np.abs(y[:, 2]) * np.float32(1e-3), np.float32(1e-12))
    lm, l0, lp = (np.log(np.maximum(y[:, i], floor)) for i in (1, 2, 3))
    den = lm - 2 * l0 + lp
    with np.errstate(divide="ignore", invalid="ignore"):
        off = 0.5 * (lm - lp) / den
    off[~((den < -1e-9) & (np.abs(off) <= 1.0))] = np.nan
    return off


def robust_line(v: np.ndarray, u: np.ndarray, *, v_mid: float, floor_px: float = 0.02,
                clip_px: float | None = None, iterations: int = 3) -> LineFit | None:
    """Tukey-biweight IRLS fit ``u = a + b (v - v_mid)``; outlier rows get weight 0. None if degenerate.

    ``v`` must be ascending (ROI rows in order). The scale is the MAD of the residuals (floored at
    ``floor_px`` so that a perfect synthetic line does not reject everything); ``clip_px`` rejects
    gross outliers before the first fit, relative to the line through the medians of the upper
    and the lower half, a start that one bad half cannot drag.
    """
    if v.size < 3:
        return None
    x = v - v_mid
    w = np.ones_like(u)
    if clip_px is not None:
        h = v.size // 2
        xa, ua = _median(x[:h]), _median(u[:h])
        xb, ub = _median(x[h:]), _median(u[h:])
        b0 = (ub - ua) / (xb - xa) if xb != xa else 0.0
        r0 = u - (ua + b0 * (x - xa))
        r0 -= _median(r0)
        w = (np.abs(r0) <= clip_px).astype(np.float64)
    scale = floor_px
    a = b = 0.0
    for _ in range(iterations):
        ab = _wls(x, u, w)
        if ab is None:
            return None
        a, b = ab
        r = u - (a + b * x)
        scale = max(floor_px, _MAD * _median(np.abs(r[w > 0])))
        z = np.minimum(np.abs(r) / (4.685 * scale), 1.0)
        w = (1 - z * z) ** 2
    inl = np.abs(u - (a + b * x)) <= 3.0 * scale
    n = int(inl.sum())
    if n < 3:
        return None
    xi, ui = x[inl], u[inl]
    # final ordinary least squares on the inliers, so the standard errors mean what they say
    ab = _wls(xi, ui, np.ones_like(ui))
    if ab is None:
        return None
    a, b = ab
    xm = float(xi.mean())
    sxx = float((xi - xm) @ (xi - xm))
    res = ui - (a + b * xi)
    s = max(floor_px, math.sqrt(float(res @ res) / max(1, n - 2)))
    # Neighbouring rows share wall texture and lens blur, so their errors are correlated and the
    # textbook standard errors are too small; inflate them as for an AR(1) series (lag-1
    # autocorrelation of the residuals in row order), which is what makes the pivot gate honest.
    rho = 0.0
    if n > 8:
        rho = min(0.95, max(0.0, float(res[1:] @ res[:-1]) / max(float(res @ res), 1e-30)))
    k = math.sqrt((1 + rho) / (1 - rho))
    sigma_b = k * s / math.sqrt(sxx)
    sigma_a = k * s * math.sqrt(1.0 / n + xm * xm / sxx)
    return LineFit(a, b, v_mid, sigma_a, sigma_b, s, inl, n, k)


def with_pivot(v: np.ndarray, u: np.ndarray, fit: LineFit, u_p: float, v_p: float,
               sigma_p: float) -> tuple[float, float, float]:
    """Line ``(a, b, sigma_b)`` at ``fit.v_mid`` and the slope's standard error with the pivot as one more observation of standard error ``sigma_p``.

    ``v, u`` are the rows the free ``fit`` used (its inliers). Every row has the free fit's residual
    scale as its standard error; ``sigma_p = 0`` is the hard constraint (the line through the pivot).
    """
    s2 = (fit.scale_px * fit.inflation) ** 2   # per-row standard error, correlation-inflated
    if sigma_p == 0:
        x = v - v_p
        sxx = float((x * x).sum())
        b = float((x * (u - u_p)).sum() / sxx)
        return u_p + b * (fit.v_mid - v_p), b, math.sqrt(s2 / sxx)
    wr, wp = 1.0 / s2, 1.0 / sigma_p ** 2
    x = v - fit.v_mid
    xp = v_p - fit.v_mid
    # normal equations of [a, b] for sum w (u - a - b x)^2
    s0 = wr * x.size + wp
    s1 = wr * float(x.sum()) + wp * xp
    s11 = wr * float((x * x).sum()) + wp * xp * xp
    t0 = wr * float(u.sum()) + wp * u_p
    t1 = wr * float((x * u).sum()) + wp * xp * u_p
    det = s0 * s11 - s1 * s1
    b = (s0 * t1 - s1 * t0) / det
    a = (s11 * t0 - s1 * t1) / det
    return float(a), float(b), math.sqrt(s0 / det)
