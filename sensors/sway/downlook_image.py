"""The down-looking camera's image side: pixel maps, the window's blob analysis, the full-frame search.

See :mod:`sensors.sway.downlook` for the method.
"""
from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np
from scipy.special import ndtri

from sensors.common import NoMeasurement
from sensors.sway.downlook_contract import DownlookCalibration, DownlookParams
from sensors.sway.downlook_geometry import Blob

_MAD = 1.4826


def _median(a: np.ndarray) -> float:
    """Upper median by partition (several times faster than np.median on the short arrays here)."""
    k = a.size // 2
    return float(np.partition(a, k)[k])

def _components(binary: np.ndarray):
    """8-connected components with their stats and centroids (OpenCV's): the BBDT algorithm, 3x faster
    than OpenCV's default (Spaghetti) with stats on these windows (measured: 88 vs 291 us at 200x200)."""
    return cv2.connectedComponentsWithStatsWithAlgorithm(binary, 8, cv2.CV_32S, cv2.CCL_BBDT)


def _components_in_bounds(binary: np.ndarray):
    """:func:`_components` of a window labelled only within the bounding box of its set pixels (the
    target's pattern fills a third of its tracking window): labels, stats and centroids in window
    coordinates, as if the whole window had been labelled."""
    x, y, w, h = cv2.boundingRect(binary)
    if w == 0:
        return 1, np.zeros(binary.shape, np.int32), np.zeros((1, 5), np.int32), np.zeros((1, 2))
    n, lab, stats, cents = _components(binary[y:y + h, x:x + w])
    labels = np.zeros(binary.shape, np.int32)
    labels[y:y + h, x:x + w] = lab
    stats[:, 0] += x
    stats[:, 1] += y
    cents += (x, y)
    return n, labels, stats, cents


class Maps:
    """Undistorted normalised coordinates of pixel centres, each pixel's normalised area, the flat-field gain."""

    def __init__(self, cal: DownlookCalibration) -> None:
        self.cal = cal
        self.full = None
        self.gain = cal.flat_field_gain_map()
        if cal.distorted:
            h, w = cal.height_px, cal.width_px
            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
            k, dc = cal.camera_matrix(), cal.dist_coeffs()

            def und(us, vs):
                uu, vv = np.meshgrid(us, vs)
                pts = np.stack([uu.ravel(), vv.ravel()], axis=1)[:, None, :].astype(np.float64)
                return cv2.undistortPoints(pts, k, dc, criteria=crit).reshape(vv.shape + (2,))

            # OpenCV's K has pixel centres at integers: centre of pixel i is i, its corners i -+ 0.5
            c = und(np.arange(w, dtype=float), np.arange(h, dtype=float))
            q = und(np.arange(w + 1, dtype=float) - 0.5, np.arange(h + 1, dtype=float) - 0.5)
            # area of each pixel's image quad (shoelace on its corners, both diagonals)
            d1 = q[1:, 1:] - q[:-1, :-1]
            d2 = q[:-1, 1:] - q[1:, :-1]
            area = 0.5 * np.abs(d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0])
            self.full = (c[..., 0].astype(np.float32), c[..., 1].astype(np.float32), area.astype(np.float32))

    def at(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, area) of the pixels at image ``rows``, ``cols`` (integer index arrays), float64."""
        cal = self.cal
        if self.full is None:
            x = (cols + 0.5 - cal.cx) / cal.fx
            y = (rows + 0.5 - cal.cy) / cal.fy
            return x, y, np.full(x.shape, 1.0 / (cal.fx * cal.fy))
        mx, my, ma = self.full
        return (mx[rows, cols].astype(np.float64), my[rows, cols].astype(np.float64),
                ma[rows, cols].astype(np.float64))

    def moments(self, w: np.ndarray, var: np.ndarray | None, r0: int, c0: int, mask: np.ndarray):
        """Area-weighted moments of the dense weight box ``w`` (zero off the blob ``mask``), top-left
        image pixel ``(r0, c0)``: ``(sum of weights x area, xc, yc, m2, cov, px)``.

        ``xc, yc`` the weighted centroid and ``m2`` the 2x2 second central moments (normalised
        units); ``cov`` the centroid's covariance from independent weight noise of variance ``var``
        (None: zeros); ``px`` a pixel's mean normalised area on the blob. Without distortion every
        pixel has the same area and ``x`` is linear in the column, so OpenCV's moments (double
        accumulators) give it all in two passes; with distortion the per-pixel maps do.
        """
        cal = self.cal
        if self.full is None:
            fx, fy = cal.fx, cal.fy
            m = cv2.moments(w)
            m00 = m["m00"]
            if m00 <= 0:
                return 0.0, 0.0, 0.0, np.zeros((2, 2)), np.zeros((2, 2)), 1.0 / (fx * fy)
            ju, iv = m["m10"] / m00, m["m01"] / m00
            s = np.array([[1.0 / (fx * fx), 1.0 / (fx * fy)], [1.0 / (fx * fy), 1.0 / (fy * fy)]])
            m2 = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / m00 * s
            cov = np.zeros((2, 2))
            if var is not None:
                v = cv2.moments(var)
                if v["m00"] > 0:
                    dj, di = v["m10"] / v["m00"] - ju, v["m01"] / v["m00"] - iv
                    cov = np.array([[v["mu20"] + v["m00"] * dj * dj, v["mu11"] + v["m00"] * dj * di],
                                    [v["mu11"] + v["m00"] * dj * di, v["mu02"] + v["m00"] * di * di]]) / (m00 * m00) * s
            px = 1.0 / (fx * fy)
            return (m00 * px, (c0 + ju + 0.5 - cal.cx) / fx, (r0 + iv + 0.5 - cal.cy) / fy, m2, cov, px)
        h, wd = w.shape
        mx, my, ma = (a[r0:r0 + h, c0:c0 + wd].astype(np.float64) for a in self.full)
        wa = w * ma
        sw = float(wa.sum())
        if sw <= 0:
            return 0.0, 0.0, 0.0, np.zeros((2, 2)), np.zeros((2, 2)), float(ma[mask].mean())
        xc, yc = _dot(wa, mx) / sw, _dot(wa, my) / sw
        dx, dy = mx - xc, my - yc
        dxx, dxy, dyy = dx * dx, dx * dy, dy * dy
        m2 = np.array([[_dot(wa, dxx), _dot(wa, dxy)], [_dot(wa, dxy), _dot(wa, dyy)]]) / sw
        cov = np.zeros((2, 2))
        if var is not None:
            va = var * ma * ma
            cov = np.array([[_dot(va, dxx), _dot(va, dxy)], [_dot(va, dxy), _dot(va, dyy)]]) / (sw * sw)
        return sw, xc, yc, m2, cov, float(ma[mask].mean())

    def to_pixel(self, x: float, y: float) -> tuple[float, float]:
        """Normalised undistorted coordinates -> distorted pixel coordinates (package convention)."""
        cal = self.cal
        r2 = x * x + y * y
        k = 1 + r2 * (cal.k1 + r2 * (cal.k2 + r2 * cal.k3))
        xd = x * k + 2 * cal.p1 * x * y + cal.p2 * (r2 + 2 * x * x)
        yd = y * k + cal.p1 * (r2 + 2 * y * y) + 2 * cal.p2 * x * y
        return cal.fx * xd + cal.cx, cal.fy * yd + cal.cy


@lru_cache(maxsize=64)
def _border_offsets(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Column and row offsets from the middle of a h x w array's 2-px border, in :func:`_border`'s order."""
    cols, rows = np.arange(w) - w / 2, np.arange(h) - h / 2
    side = rows[2:-2]
    cc = np.concatenate((np.tile(cols, 4), np.tile(cols[:2], side.size), np.tile(cols[-2:], side.size)))
    rr = np.concatenate((np.repeat(rows[:2], w), np.repeat(rows[-2:], w), np.repeat(side, 2), np.repeat(side, 2)))
    return cc, rr


def _border(a: np.ndarray) -> np.ndarray:
    """The values of a 2-D array's 2-px border (top rows, bottom rows, left and right columns)."""
    return np.concatenate((a[:2].ravel(), a[-2:].ravel(), a[2:-2, :2].ravel(), a[2:-2, -2:].ravel()))


def _solve3(m, r) -> np.ndarray:
    """``m x = r`` for a 3x3 ``m`` by its adjugate (np.linalg.solve costs ~40 us per call at this size)."""
    (a, b, c), (d, e, f), (g, h, i) = m
    co = ((e * i - f * h, c * h - b * i, b * f - c * e), (f * g - d * i, a * i - c * g, c * d - a * f),
          (d * h - e * g, b * g - a * h, a * e - b * d))
    det = a * co[0][0] + b * co[1][0] + c * co[2][0]
    return np.array([sum(co[k][j] * r[j] for j in range(3)) / det for k in range(3)])


class _Plane:
    """A plane ``a + b x + c y`` fitted to a window's 2-px border (robustly: off-median pixels dropped).

    ``x, y`` are column and row offsets from the window's middle; :meth:`box` evaluates it on a
    sub-box only (the whole window never needs it). ``median`` and ``sigma`` are the border's.
    """

    def __init__(self, raw: np.ndarray, black_dn: float) -> None:
        h, w = raw.shape
        self.h, self.w = h, w
        cc, rr = _border_offsets(h, w)
        val = _border(raw).astype(np.float64) - black_dn
        med = _median(val)
        self.median, self.sigma = med, max(_MAD * _median(np.abs(val - med)), 0.3)
        keep = np.abs(val - med) <= 4 * self.sigma
        v, x, y = val[keep], cc[keep], rr[keep]
        # normal equations of v = a + b x + c y
        n, sx, sy = float(v.size), float(x.sum()), float(y.sum())
        sxx, sxy, syy = _dot(x, x), _dot(x, y), _dot(y, y)
        rhs = np.array([float(v.sum()), _dot(x, v), _dot(y, v)])
        self.coef = _solve3(((n, sx, sy), (sx, sxx, sxy), (sy, sxy, syy)), rhs)

    def box(self, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
        a, b, c = self.coef
        # one full-size sum: the row and column terms are evaluated as a column and a row
        cols = (np.arange(x0, x1) - self.w / 2) * b
        rows = (np.arange(y0, y1) - self.h / 2) * c + a
        return np.add(rows.astype(np.float32)[:, None], cols.astype(np.float32)[None, :])


#: the annulus outside the disc's half-level outline that gives the background around it [px]
_RIM_IN_PX, _RIM_OUT_PX = 3.0, 7.0


def _padded_box(st, shape) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)``: a component's bounding box (its stats row) grown to hold the rim annulus."""
    pad = int(_RIM_OUT_PX) + 3
    return (max(int(st[0]) - pad, 0), max(int(st[1]) - pad, 0), min(int(st[0] + st[2]) + pad, shape[1]),
            min(int(st[1] + st[3]) + pad, shape[0]))


def _rim_background(res: np.ndarray, core: np.ndarray, blocked: np.ndarray, gy: np.ndarray, gx: np.ndarray,
                    sigma_bg: float):
    """What the background around a blob adds to the window's plane, per direction, and how well.

    A textured floor is not a plane: under the disc's 2-px rim its deviation from the window's
    plane would weigh in the centroid. The annulus 3-7 px outside the outline (in the metric of
    the outline's own ellipse, other blobs excluded) is cut into sectors ~6 px long; each sector's
    mean residual, interpolated in angle, is the correction for the pixels in its direction.

    Returns ``(correction, sector, sigma_white, sigma_sector)`` for the rim pixels at rows ``gy``,
    columns ``gx`` of ``res``: the correction [DN], each pixel's nearest sector, the residuals' robust
    sigma within sectors [DN], and the standard error of a sector's correction at the rim [DN]: the
    sectors' inner-half minus outer-half difference (2 px apart), less its white-noise part, scaled
    by 2.25 for the ~4.5 px from the annulus' middle to the rim (a smooth texture changes about
    linearly over so little).
    """
    m = cv2.moments(core)              # (a 0/1 image: binaryImage=True is the same, 5x slower)
    cu, cv_ = m["m10"] / m["m00"], m["m01"] / m["m00"]
    mu = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / m["m00"]
    r_eq = 2.0 * max(_det2(mu), 1e-12) ** 0.25
    inv = _inv2(4.0 * mu) * r_eq * r_eq
    h, w = res.shape
    dy = np.arange(h, dtype=np.float32)[:, None] - np.float32(cv_)
    dx = np.arange(w, dtype=np.float32)[None, :] - np.float32(cu)
    rho2 = (np.float32(2 * inv[0, 1]) * dx) * dy          # one full-size product, the squares as a row and a column
    rho2 += np.float32(inv[0, 0]) * dx * dx
    rho2 += np.float32(inv[1, 1]) * dy * dy
    r_in, r_mid, r_out = r_eq + _RIM_IN_PX, r_eq + 0.5 * (_RIM_IN_PX + _RIM_OUT_PX), r_eq + _RIM_OUT_PX
    band = cv2.inRange(rho2, r_in * r_in, r_out * r_out)
    band[blocked] = 0
    ay, ax = _nonzero(band)
    k = int(min(64, max(8, 2 * math.pi * (r_eq + 5) / 6)))
    if ay.size < 3 * k:
        return np.zeros(gy.size, np.float32), np.zeros(gy.size, np.intp), sigma_bg, 0.0
    scale = k / (2 * math.pi)
    vals = res[ay, ax].astype(np.float64)
    ok = np.abs(vals - _median(vals)) <= 4 * sigma_bg
    vals, ay, ax = vals[ok], ay[ok], ax[ok]
    sec = (_angle(ax, ay, cu, cv_) * scale).astype(np.intp) % k
    outer = rho2[ay, ax] > r_mid * r_mid
    counts = np.bincount(sec, minlength=k)
    means = np.bincount(sec, vals, minlength=k) / np.maximum(counts, 1)
    means[counts < 3] = _median(vals)
    sigma = _MAD * _median(np.abs(vals - means[sec]))
    n_out = np.bincount(sec, outer, minlength=k)
    n_in = counts - n_out
    both = (n_in >= 2) & (n_out >= 2)
    sigma_sector = 0.0
    if both.any():
        s_out = np.bincount(sec, vals * outer, minlength=k)[both]
        m_in, m_out = n_in[both], n_out[both]
        d = (means[both] * counts[both] - s_out) / m_in - s_out / m_out
        excess = float((d * d - sigma ** 2 * (1 / m_in + 1 / m_out)).sum()) / d.size
        sigma_sector = 2.25 * math.sqrt(max(excess, 0.0))
    # the grown pixels get the correction of their direction, interpolated between sector centres
    f = _angle(gx, gy, cu, cv_) * scale
    g = f - 0.5
    k0 = np.floor(g)
    t = g - k0
    k0 = k0.astype(np.intp) % k
    return (1 - t) * means[k0] + t * means[(k0 + 1) % k], f.astype(np.intp) % k, sigma, sigma_sector


def _nonzero(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of a uint8 mask's set pixels in row-major order, as np.nonzero (OpenCV's is faster)."""
    pts = cv2.findNonZero(mask)
    if pts is None:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    pts = pts.reshape(-1, 2).astype(np.intp)
    return pts[:, 1], pts[:, 0]


def _angle(cols: np.ndarray, rows: np.ndarray, cu: float, cv_: float) -> np.ndarray:
    """Direction of pixels ``(cols, rows)`` seen from ``(cu, cv_)`` in [0, 2 pi) [rad], float32: OpenCV's
    phase, 30x faster than np.arctan2 here and within 0.01 deg of it (measured), far below a sector's
    5.6 deg or more."""
    dx = cols.astype(np.float32)
    dx -= np.float32(cu)
    dy = rows.astype(np.float32)
    dy -= np.float32(cv_)
    return cv2.phase(dx, dy).ravel()


def _sector_covariance(dx, dy, sens, sector, sigma_sector: float) -> np.ndarray:
    """Centroid covariance from one independent background error per sector: ``sens = d(weight)/d(bg)``."""
    if sigma_sector == 0:
        return np.zeros((2, 2))
    k = int(sector.max()) + 1
    gx = np.bincount(sector, sens * dx, minlength=k)
    gy = np.bincount(sector, sens * dy, minlength=k)
    return sigma_sector ** 2 * np.array([[_dot(gx, gx), _dot(gx, gy)], [_dot(gx, gy), _dot(gy, gy)]])


def _det2(m) -> float:
    return float(m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0])


def _inv2(m) -> np.ndarray:
    """Inverse of a 2x2 matrix in closed form (np.linalg costs ~30 us per call on 2x2)."""
    return np.array([[m[1, 1], -m[0, 1]], [-m[1, 0], m[0, 0]]]) / _det2(m)


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """Sum of products without BLAS: OpenBLAS threads a long dot product, and on a busy machine
    its threads wait on each other for 100x the work (measured: 140 ms instead of 0.1 ms)."""
    return float(np.multiply(a, b).sum())


def _segment(raw: np.ndarray, level_dn: float):
    """Components of ``raw`` above ``level_dn``: ``(n, labels, stats, centroids, order)``, ``order``
    the component labels by decreasing area (label 0 is the background and not among them)."""
    binary = cv2.threshold(raw, level_dn, 1, cv2.THRESH_BINARY)[1].astype(np.uint8, copy=False)
    n, labels, stats, cents = _components_in_bounds(binary)
    return n, labels, stats, cents, np.argsort(stats[1:, cv2.CC_STAT_AREA])[::-1] + 1


#: the most a rim pixel's coverage noise (its sigma at half coverage, 3 sigmas) may span of the 0.1-0.9
#: edge band before the edge ring is classified on 3x3 means instead of single pixels
_EDGE_NOISE_SPAN = 0.2
#: what a 3x3 box mean adds to an edge's blur variance [px^2] (a 3-px uniform kernel: (3^2 - 1) / 12)
_BOX3_VAR_PX2 = 2.0 / 3.0


def _edge_coverage(c, var_c, c_rim, var_rim, rr, cc, sd_half: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The rim pixels' coverage for classifying the edge ring: ``(coverage, variance, added blur [px^2])``.

    ``sd_half`` is a pixel's coverage noise at half coverage. Where 3 of it span more than
    :data:`_EDGE_NOISE_SPAN` (a noisy plateau: low light, speckle, a dim target in haze through few
    render samples) hardly a pixel is clearly partial and the ring would be lost: the 3x3 mean then
    has a ninth of the variance (independent pixel noise) for an edge blurred by
    :data:`_BOX3_VAR_PX2` more, which the outline check allows for.
    """
    if 3.0 * sd_half <= _EDGE_NOISE_SPAN:
        return c_rim, var_rim, 0.0
    cs = cv2.blur(c, (3, 3), borderType=cv2.BORDER_CONSTANT)
    vs = cv2.blur(var_c, (3, 3), borderType=cv2.BORDER_CONSTANT)
    return cs[rr, cc].astype(np.float64), vs[rr, cc].astype(np.float64) / 9.0, _BOX3_VAR_PX2


class Analysis:
    """One window's blob analysis (the module docstring's steps 1-2); see :meth:`run`."""

    def __init__(self, cal: DownlookCalibration, p: DownlookParams, maps: Maps, sat_dn: float) -> None:
        self.cal, self.p, self.maps, self.sat = cal, p, maps, sat_dn
        pat = cal.pattern
        self.marker_area_share = (pat.marker_radius_m / pat.radius_m) ** 2
        self.marker_offset_share = pat.marker_offset_m / pat.radius_m
        self.kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
        self.kernel3 = np.ones((3, 3), np.uint8)

    def run(self, raw: np.ndarray, u0: int, v0: int) -> Blob | NoMeasurement | str:
        """The blob in ``raw`` (a window whose top-left pixel is image ``(u0, v0)``).

        Returns "retry" when the disc touches the window's side but not the image's (the window
        was too small: the caller searches the whole frame).
        """
        p, cal = self.p, self.cal
        plane = _Plane(raw, cal.black_level_dn)
        # segmentation on the raw DN at half the peak's height over the border's level: a gentle
        # background slope moves that level by far less than half the disc's contrast
        raw_max, level = self._peak(raw, cal.black_level_dn + plane.median)
        peak = level - cal.black_level_dn - plane.median
        full = self.sat - cal.black_level_dn
        if peak < max(p.detect_snr * plane.sigma, p.min_contrast * full):
            return NoMeasurement("target_lost", f"the peak is {peak:.1f} DN above the "
                                 f"background (noise {plane.sigma:.2f} DN)")
        n, labels, stats, cents, order = _segment(raw, cal.black_level_dn + plane.median + 0.5 * peak)
        if n < 2:
            return NoMeasurement("target_lost", "nothing above half the peak level")
        main = int(order[0])
        a_main = int(stats[main, cv2.CC_STAT_AREA])
        if a_main < p.min_area_px:
            return NoMeasurement("target_lost", f"the brightest blob has {a_main} px above half level, "
                                 f"fewer than {p.min_area_px}")
        marker = self._marker(stats, cents, order, main, labels.shape)
        others = [int(k) for k in order[1:]
                  if k != marker and stats[k, cv2.CC_STAT_AREA] >= p.two_target_share * a_main]
        if others:
            return NoMeasurement("two_targets", f"blobs of {a_main} and {int(stats[others[0], cv2.CC_STAT_AREA])} px")
        edge = self._edge(stats[main], raw.shape, u0, v0)
        if edge is not None:
            return edge
        return self._moments(raw, raw_max, plane, labels, stats, main, marker, u0, v0)

    def _peak(self, raw: np.ndarray, base_dn: float) -> tuple[float, float]:
        """The brightest pixel and the disc's level for the segmentation [DN], ``base_dn`` the
        background's. The level is the brightest pixel unless the floor (minimum) of the 3x3 patch
        around it is less than half as high above ``base_dn`` (an isolated hot pixel, a glint or a
        noise spike, on the plateau or off it): then the brightest 3x3 patch's floor in the window
        (its grey erosion's maximum). Half a spike's height would cut the plateau into pieces or
        leave the spike alone; the erosion (~50 us) waits for a spike."""
        _lo, top, _at, (x, y) = cv2.minMaxLoc(raw)
        floor = float(raw[max(y - 1, 0):y + 2, max(x - 1, 0):x + 2].min())
        if floor - base_dn >= 0.5 * (top - base_dn):
            return top, top
        return top, float(cv2.erode(raw, self.kernel3).max())

    def _signal(self, raw, plane: _Plane, u0: int, v0: int, y0: int, y1: int, x0: int, x1: int):
        """``(signal, plane)`` on the window's box ``[y0:y1, x0:x1]`` [DN above black], float32.

        With a flat field (the calibration's relative illumination) both are divided by the lens'
        fall-off there, the window's top-left pixel being image ``(u0, v0)``: the disc's plateau is
        then as flat as its radiance (the plane, fitted on raw DN, carries the fall-off over the
        window's border; over the box it is the raw background).
        """
        sub = np.subtract(raw[y0:y1, x0:x1], np.float32(self.cal.black_level_dn), dtype=np.float32)
        bg = plane.box(y0, y1, x0, x1)
        gain = self.maps.gain
        if gain is not None:
            g = gain[v0 + y0:v0 + y1, u0 + x0:u0 + x1]
            sub *= g
            bg *= g
        return sub, bg

    def _marker(self, stats, cents, order, main, shape) -> int | None:
        """The component that is the marker: the right size share and distance from the disc."""
        a_main = stats[main, cv2.CC_STAT_AREA]
        r_main = math.sqrt(a_main / math.pi)
        for k in order[1:]:
            share = stats[k, cv2.CC_STAT_AREA] / a_main
            dist = math.hypot(*(cents[k] - cents[main])) / (r_main * self.marker_offset_share)
            if 0.3 * self.marker_area_share <= share <= 3 * self.marker_area_share and 0.7 <= dist <= 1.3:
                x, y, w, h = (int(stats[k, i]) for i in range(4))
                # a marker cut by the window's side would pull the rotation: better none
                return int(k) if x > 0 and y > 0 and x + w < shape[1] and y + h < shape[0] else None
        return None

    def _edge(self, st, shape, u0: int, v0: int):
        x, y, w, h = (int(st[i]) for i in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
        H, W = self.cal.height_px, self.cal.width_px
        if u0 + x <= 1 or v0 + y <= 1 or u0 + x + w >= W - 1 or v0 + y + h >= H - 1:
            return NoMeasurement("occluded", f"the target's blob (columns {u0 + x}-{u0 + x + w - 1}, rows "
                                 f"{v0 + y}-{v0 + y + h - 1}) touches the image edge")
        if x <= 2 or y <= 2 or x + w >= shape[1] - 2 or y + h >= shape[0] - 2:
            return "retry"
        return None

    def _masks(self, lab: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(core, blocked, grown)`` in a box of the labels: component ``k`` (uint8 0/1), the other
        blobs dilated by 2 px (bool; no dilation when there are none, the usual case) and ``k``
        dilated by 2 px less those."""
        core = (lab == k).astype(np.uint8)
        if cv2.countNonZero(core) == np.count_nonzero(lab):
            blocked = np.zeros(lab.shape, bool)
            return core, blocked, cv2.dilate(core, self.kernel).astype(bool)
        blocked = cv2.dilate(((lab != k) & (lab > 0)).astype(np.uint8), self.kernel).astype(bool)
        return core, blocked, cv2.dilate(core, self.kernel).astype(bool) & ~blocked

    def _moments(self, raw, raw_max: float, plane: _Plane, labels, stats, main, marker, u0,
                 v0) -> Blob | NoMeasurement:
        """Checks, coverage weights and moments of the disc (module docstring, step 2).

        Dense over the disc's box: the coverage weights are zero off the disc's 2-px dilation, the
        moments come from :meth:`Maps.moments`; only the rim (the dilation less the 2-px erosion,
        where coverage is partial) is gathered pixel by pixel for its local background, the
        sectors' covariance and the outline check.
        """
        p, cal = self.p, self.cal
        st = stats[main]
        x0, y0, x1, y1 = _padded_box(st, raw.shape)
        lab = labels[y0:y1, x0:x1]
        # the disc dilated by 2 px (its partial pixels), less other blobs (marker, specks) and their rims
        core, blocked, grown = self._masks(lab, main)
        inner = cv2.erode(core, self.kernel).astype(bool)
        if not inner.any():
            inner = core.astype(bool)
        clipped = int(np.count_nonzero(raw[y0:y1, x0:x1][grown] >= self.sat)) if raw_max >= self.sat else 0
        if clipped > p.saturated_share * st[cv2.CC_STAT_AREA]:
            return NoMeasurement("saturated", f"{clipped} of the target's {int(st[cv2.CC_STAT_AREA])} px are at "
                                 f"full scale ({self.sat:g} DN)")
        sub, bg = self._signal(raw, plane, u0, v0, y0, y1, x0, x1)
        sigma_bg = plane.sigma
        level = sub[inner]
        top = _median(level)
        sigma_top = max(_MAD * _median(np.abs(level - top)), sigma_bg)
        # only the rim needs the local background: inside, c = (T - b) / (T - b) = 1 whatever b is
        ring = grown & ~inner
        rr, cc = _nonzero(ring.view(np.uint8))
        rim, sec, sigma_rim, sigma_sector = _rim_background(sub - bg, core, blocked, rr, cc, sigma_bg)
        bg[rr, cc] += rim.astype(np.float32)
        sigma_bg = max(min(sigma_rim, sigma_bg), 0.3)
        contrast = top - _median(bg[rr, cc])
        if contrast < max(p.detect_snr * sigma_bg, p.min_contrast * (self.sat - cal.black_level_dn)):
            return NoMeasurement("target_lost", f"the blob's plateau is only {contrast:.1f} DN above the background")
        denom = np.maximum(np.float32(top) - bg, np.float32(1e-3))
        c = (sub - bg) / denom
        c *= grown
        var_c = np.float32(sigma_top ** 2 - sigma_bg ** 2) * np.clip(c, 0, 1)
        var_c += np.float32(sigma_bg ** 2)
        var_c /= denom * denom
        var_c *= grown
        sw, xc, yc, m2, cov, px = self.maps.moments(c, var_c, v0 + y0, u0 + x0, grown)
        x, y, area = self.maps.at(rr + (v0 + y0), cc + (u0 + x0))
        c_rim, var_rim = c[rr, cc].astype(np.float64), var_c[rr, cc].astype(np.float64)
        # d(c)/d(b) = -(1 - c) / (T - b): the rim's pixels carry a sector's background error
        sens = area * (1.0 - np.clip(c_rim, 0, 1)) / denom[rr, cc] / sw
        cov = cov + _sector_covariance(x - xc, y - yc, sens, sec, sigma_sector)
        m2 -= cal.size_var_px2 * px * np.eye(2)    # what pixels and lens add
        sd_half = math.sqrt(0.5 * (sigma_top ** 2 + sigma_bg ** 2)) / contrast    # var_c at c = 0.5, T - b = contrast
        c_edge, var_edge, blur_px2 = _edge_coverage(c, var_c, c_rim, var_rim, rr, cc, sd_half)
        # the edge ring: rim pixels of clearly partial coverage (interior pixels dipped by noise stay out)
        sd = np.sqrt(var_edge)
        edge = (c_edge - 3 * sd > 0.1) & (c_edge + 3 * sd < 0.9)
        bad = self._outline(x - xc, y - yc, c_edge, edge, m2, px, blur_px2)
        if bad is not None:
            return bad
        # the tangential direction (across the radius to the principal point) carries alpha
        r = math.hypot(xc, yc)
        e = np.array([-yc / r, xc / r]) if r > 1e-9 else np.array([1.0, 0.0])
        minor2 = 4.0 * max(float(e @ m2 @ e), 1e-12)
        mk = self._marker_centre(raw, plane, labels, stats[marker], marker, u0, v0) if marker is not None else None
        radius_px = 2.0 * max(_det2(m2), 0.0) ** 0.25 / math.sqrt(px)   # uniform disc: m2 = r^2 / 4
        return Blob(xc, yc, cov, minor2, mk, self.maps.to_pixel(xc, yc), radius_px, top, top - contrast)

    def _outline(self, dx, dy, c, band, m2, px, blur_px2: float = 0.0) -> NoMeasurement | None:
        """target_lost when the blob has no sharp edge, occluded when its edge is not the moments' ellipse.

        The edge pixels ``band`` (coverage clearly within 0.1-0.9, off the disc's interior) each
        give a sub-pixel edge radius: the pixel's own radius in the ellipse's metric plus its
        distance inside the edge, ``sigma_e * Phi^-1(c)`` for an edge blurred by
        ``sigma_e^2 = size_var_px2``. A whole disc puts them all on the ellipse of
        its moments; a disc cut by an edge or an object in front does not.
        """
        p = self.p
        det = _det2(m2)
        if det <= 0 or np.count_nonzero(band) < 8:
            return NoMeasurement("target_lost", "the blob has no edge ring to speak of")
        inv = _inv2(4.0 * m2)
        bx, by = dx[band], dy[band]
        rho = np.sqrt(inv[0, 0] * bx * bx + 2 * inv[0, 1] * bx * by + inv[1, 1] * by * by)
        r_px = 2.0 * det ** 0.25 / math.sqrt(px)              # equivalent radius in pixels
        sigma_e = math.sqrt(max(self.cal.size_var_px2, 1.0 / 12.0) + blur_px2)
        edge_px = rho * r_px + sigma_e * ndtri(c[band])
        width_px = np.count_nonzero(band) / (2 * math.pi * r_px)
        if width_px > p.max_edge_width_px + 3 * sigma_e:
            return NoMeasurement("target_lost", f"the blob's edge is {width_px:.1f} px wide: a smooth patch, "
                                 f"not the target")
        # a cut shows as a run of edge pixels off the ellipse; one pixel off is an interior noise dip
        miss = np.abs(edge_px - r_px)
        n_off = int(np.count_nonzero(miss > p.outline_tolerance_px))
        if n_off >= p.outline_min_pixels:
            return NoMeasurement("occluded", f"{n_off} edge pixels lie up to {miss.max():.1f} px off the disc's "
                                 f"moments' ellipse: not a whole disc")
        return None

    def _marker_centre(self, raw, plane: _Plane, labels, st, k, u0, v0) -> tuple[float, float] | None:
        """The marker's centroid (normalised) over its 2-px dilation, less the local background.

        The local background is the median residual over the plane on the 2-px frame of a box
        ~8 px around the marker: the marker is small, so one level does what the disc's sectors do.
        """
        x0, y0, x1, y1 = _padded_box(st, raw.shape)
        _core, _blocked, grown = self._masks(labels[y0:y1, x0:x1], k)
        sub, bg = self._signal(raw, plane, u0, v0, y0, y1, x0, x1)
        res = sub - bg
        res -= np.float32(_median(_border(res)))
        res *= grown
        sw, xc, yc, *_ = self.maps.moments(res, None, v0 + y0, u0 + x0, grown)
        return (xc, yc) if sw > 0 else None
