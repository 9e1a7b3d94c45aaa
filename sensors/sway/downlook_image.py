"""The down-looking camera's image side: pixel maps, the window's blob analysis, the full-frame search.

See :mod:`sensors.sway.downlook` for the method.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from sensors.common import NoMeasurement
from sensors.sway.downlook_contract import DownlookCalibration, DownlookParams
from sensors.sway.downlook_geometry import Blob

_MAD = 1.4826

class Maps:
    """Undistorted normalised coordinates of pixel centres and each pixel's normalised area."""

    def __init__(self, cal: DownlookCalibration) -> None:
        self.cal = cal
        self.full = None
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

    def to_pixel(self, x: float, y: float) -> tuple[float, float]:
        """Normalised undistorted coordinates -> distorted pixel coordinates (package convention)."""
        cal = self.cal
        r2 = x * x + y * y
        k = 1 + r2 * (cal.k1 + r2 * (cal.k2 + r2 * cal.k3))
        xd = x * k + 2 * cal.p1 * x * y + cal.p2 * (r2 + 2 * x * x)
        yd = y * k + cal.p1 * (r2 + 2 * y * y) + 2 * cal.p2 * x * y
        return cal.fx * xd + cal.cx, cal.fy * yd + cal.cy


def _background_plane(win: np.ndarray) -> tuple[np.ndarray, float]:
    """A plane fitted to the window's 2-px border (robustly: off-median pixels dropped) and its noise sigma."""
    h, w = win.shape
    mask = np.zeros((h, w), bool)
    mask[:2], mask[-2:], mask[:, :2], mask[:, -2:] = True, True, True, True
    rr, cc = np.nonzero(mask)
    val = win[rr, cc].astype(np.float64)
    med = float(np.median(val))
    sigma = max(_MAD * float(np.median(np.abs(val - med))), 0.3)
    keep = np.abs(val - med) <= 4 * sigma
    a = np.stack([np.ones(int(keep.sum())), cc[keep] - w / 2, rr[keep] - h / 2], axis=1)
    coef = np.linalg.lstsq(a, val[keep], rcond=None)[0]
    yy = (np.arange(h, dtype=np.float32) - np.float32(h / 2))[:, None]
    xx = (np.arange(w, dtype=np.float32) - np.float32(w / 2))[None, :]
    plane = np.float32(coef[0]) + np.float32(coef[1]) * xx + np.float32(coef[2]) * yy
    return plane, sigma


def _weighted_moments(x, y, wgt, var_w):
    """Weighted centroid, second central moments and the centroid's 2x2 noise covariance."""
    sw = float(wgt.sum())
    xc, yc = float(wgt @ x) / sw, float(wgt @ y) / sw
    dx, dy = x - xc, y - yc
    m = np.array([[float(wgt @ (dx * dx)), float(wgt @ (dx * dy))],
                  [0.0, float(wgt @ (dy * dy))]]) / sw
    m[1, 0] = m[0, 1]
    # d(xc)/d(w_i) = dx_i / sw: the centroid's covariance from independent weight noise
    cov = np.array([[float(var_w @ (dx * dx)), float(var_w @ (dx * dy))],
                    [0.0, float(var_w @ (dy * dy))]]) / (sw * sw)
    cov[1, 0] = cov[0, 1]
    return xc, yc, m, cov


class Analysis:
    """One window's blob analysis (the module docstring's steps 1-2); see :meth:`run`."""

    def __init__(self, cal: DownlookCalibration, p: DownlookParams, maps: Maps, sat_dn: float) -> None:
        self.cal, self.p, self.maps, self.sat = cal, p, maps, sat_dn
        pat = cal.pattern
        self.marker_area_share = (pat.marker_radius_m / pat.radius_m) ** 2
        self.marker_offset_share = pat.marker_offset_m / pat.radius_m
        self.kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))

    def run(self, raw: np.ndarray, u0: int, v0: int) -> Blob | NoMeasurement | str:
        """The blob in ``raw`` (a window whose top-left pixel is image ``(u0, v0)``).

        Returns "retry" when the disc touches the window's side but not the image's (the window
        was too small: the caller searches the whole frame).
        """
        p, cal = self.p, self.cal
        win = raw.astype(np.float32) - np.float32(cal.black_level_dn)
        plane, sigma_bg = _background_plane(win)
        sig = win - plane
        peak = float(cv2.boxFilter(sig, -1, (3, 3)).max())
        full = self.sat - cal.black_level_dn
        if peak < max(p.detect_snr * sigma_bg, p.min_contrast * full):
            return NoMeasurement("target_lost", f"the brightest 3x3 mean is {peak:.1f} DN above the "
                                 f"background (noise {sigma_bg:.2f} DN)")
        binary = (sig > np.float32(0.5 * peak)).astype(np.uint8)
        n, labels, stats, cents = cv2.connectedComponentsWithStats(binary, connectivity=8)
        if n < 2:
            return NoMeasurement("target_lost", "nothing above half the peak level")
        areas = stats[1:, cv2.CC_STAT_AREA]
        order = np.argsort(areas)[::-1] + 1
        main = int(order[0])
        a_main = int(stats[main, cv2.CC_STAT_AREA])
        if a_main < p.min_area_px:
            return NoMeasurement("target_lost", f"the brightest blob has {a_main} px above half level, "
                                 f"fewer than {p.min_area_px}")
        marker = self._marker(stats, cents, order, main)
        others = [int(k) for k in order[1:] if k != marker and stats[k, cv2.CC_STAT_AREA] >= p.two_target_share * a_main]
        if others:
            return NoMeasurement("two_targets", f"blobs of {a_main} and {int(stats[others[0], cv2.CC_STAT_AREA])} px")
        edge = self._edge(stats[main], raw.shape, u0, v0)
        if edge is not None:
            return edge
        return self._moments(raw, win, plane, sigma_bg, labels, stats, main, marker, u0, v0)

    def _marker(self, stats, cents, order, main) -> int | None:
        """The component that is the marker: the right size share and distance from the disc."""
        a_main = stats[main, cv2.CC_STAT_AREA]
        r_main = math.sqrt(a_main / math.pi)
        for k in order[1:]:
            share = stats[k, cv2.CC_STAT_AREA] / a_main
            dist = math.hypot(*(cents[k] - cents[main])) / (r_main * self.marker_offset_share)
            if 0.3 * self.marker_area_share <= share <= 3 * self.marker_area_share and 0.7 <= dist <= 1.3:
                return int(k)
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

    def _mask(self, labels, k, bbox_pad, shape):
        """Component ``k`` dilated by 2 px, as (rows, cols) of the window, and the bbox offset used."""
        x, y, w, h = bbox_pad
        sub = (labels[y:y + h, x:x + w] == k).astype(np.uint8)
        return cv2.dilate(sub, self.kernel), x, y

    def _moments(self, raw, win, plane, sigma_bg, labels, stats, main, marker, u0, v0) -> Blob | NoMeasurement:
        p, cal = self.p, self.cal
        H, W = raw.shape
        st = stats[main]
        x0, y0 = max(int(st[0]) - 3, 0), max(int(st[1]) - 3, 0)
        x1, y1 = min(int(st[0] + st[2]) + 3, W), min(int(st[1] + st[3]) + 3, H)
        core = (labels[y0:y1, x0:x1] == main).astype(np.uint8)
        grown = cv2.dilate(core, self.kernel).astype(bool)
        # pixels of other blobs (the marker, specks) and their surroundings are not the disc's
        others = cv2.dilate(((labels[y0:y1, x0:x1] != main) & (labels[y0:y1, x0:x1] > 0)).astype(np.uint8),
                            self.kernel).astype(bool)
        grown &= ~others
        inner = cv2.erode(core, self.kernel).astype(bool)
        if not inner.any():
            inner = core.astype(bool)
        sub_raw = raw[y0:y1, x0:x1]
        clipped = int(np.count_nonzero(sub_raw[grown] >= self.sat))
        if clipped > p.saturated_share * st[cv2.CC_STAT_AREA]:
            return NoMeasurement("saturated", f"{clipped} of the target's {int(st[cv2.CC_STAT_AREA])} px are at "
                                 f"full scale ({self.sat:g} DN)")
        level = win[y0:y1, x0:x1][inner]
        top = float(np.median(level))
        sigma_top = max(_MAD * float(np.median(np.abs(level - top))), sigma_bg)
        bg = plane[y0:y1, x0:x1][grown]
        contrast = top - float(np.median(bg))
        full = self.sat - cal.black_level_dn
        if contrast < max(p.detect_snr * sigma_bg, p.min_contrast * full):
            return NoMeasurement("target_lost", f"the blob's plateau is only {contrast:.1f} DN above the background")
        rr, cc = np.nonzero(grown)
        denom = np.maximum(top - bg, np.float32(1e-3))
        c = (win[y0:y1, x0:x1][grown] - bg) / denom
        var_c = (sigma_bg ** 2 + (sigma_top ** 2 - sigma_bg ** 2) * np.clip(c, 0, 1)) / (denom * denom)
        rows, cols = rr + (v0 + y0), cc + (u0 + x0)
        x, y, area = self.maps.at(rows, cols)
        wgt = c.astype(np.float64) * area
        xc, yc, m2, cov = _weighted_moments(x, y, wgt, var_c.astype(np.float64) * area * area)
        # the tangential direction (across the radius to the principal point) carries alpha
        r = math.hypot(xc, yc)
        e = (-yc / r, xc / r) if r > 1e-9 else (1.0, 0.0)
        blur = cal.size_var_px2 * (e[0] ** 2 / cal.fx ** 2 + e[1] ** 2 / cal.fy ** 2)
        minor2 = 4.0 * max(e[0] ** 2 * m2[0, 0] + 2 * e[0] * e[1] * m2[0, 1] + e[1] ** 2 * m2[1, 1] - blur, 1e-12)
        # whole-disc test: pixel count at half level against the moments' ellipse area (in pixels)
        n_half = int(np.count_nonzero(c > 0.5))
        m2_px = m2 / float(np.mean(area)) - cal.size_var_px2 * np.eye(2)
        px_area = max(4.0 * math.pi * math.sqrt(max(np.linalg.det(m2_px), 0.0)), 1.0)
        if abs(n_half / px_area - 1.0) > p.shape_tolerance:
            return NoMeasurement("occluded", f"the blob's {n_half} px at half level do not fill its moments' "
                                 f"ellipse of {px_area:.0f} px: not a whole disc")
        mk = self._marker_centre(raw, win, plane, labels, marker, u0, v0) if marker is not None else None
        u_px, v_px = self.maps.to_pixel(xc, yc)
        return Blob(xc, yc, cov, minor2, mk, (u_px, v_px), math.sqrt(n_half / math.pi))

    def _marker_centre(self, raw, win, plane, labels, k, u0, v0) -> tuple[float, float] | None:
        """The marker's centroid (normalised), background-subtracted over its 2-px dilation."""
        H, W = raw.shape
        ys, xs = np.nonzero(labels == k)
        x0, y0 = max(int(xs.min()) - 3, 0), max(int(ys.min()) - 3, 0)
        x1, y1 = min(int(xs.max()) + 4, W), min(int(ys.max()) + 4, H)
        lab = labels[y0:y1, x0:x1]
        grown = cv2.dilate((lab == k).astype(np.uint8), self.kernel).astype(bool)
        grown &= ~cv2.dilate(((lab != k) & (lab > 0)).astype(np.uint8), self.kernel).astype(bool)
        rr, cc = np.nonzero(grown)
        s = (win[y0:y1, x0:x1] - plane[y0:y1, x0:x1])[grown].astype(np.float64)
        x, y, area = self.maps.at(rr + v0 + y0, cc + u0 + x0)
        w = s * area
        sw = float(w.sum())
        if sw <= 0:
            return None
        return float(w @ x) / sw, float(w @ y) / sw


def full_search(img: np.ndarray, cal: DownlookCalibration, p: DownlookParams,
                sat_dn: float) -> tuple[int, int, int, int] | NoMeasurement:
    """The whole frame at 1/4 scale (4x4 block means): a window ``(u0, v0, u1, v1)`` around the target.

    Also where ``frame_black`` is decided: only a frame without a tracked target needs the check.
    """
    h, w = img.shape
    small = cv2.resize(img, (w // 4, h // 4), interpolation=cv2.INTER_AREA).astype(np.float32)
    black = cal.black_level_dn
    full = sat_dn - black
    top = float(small.max())
    floor = black + p.dark_floor * full
    if top < floor:
        return NoMeasurement("frame_black", f"the brightest 4x4 block is {top:.1f} DN, below the dark floor "
                             f"{floor:.1f} DN")
    sub = small[::2, ::2].ravel()
    bg = float(np.median(sub))
    sigma = max(_MAD * float(np.median(np.abs(sub - bg))), 0.1)
    if top - bg < max(p.detect_snr * sigma, p.min_contrast * full):
        return NoMeasurement("target_lost", f"the brightest 4x4 block is {top - bg:.1f} DN above the background "
                             f"(block noise {sigma:.2f} DN)")
    binary = (small > np.float32(bg + 0.5 * (top - bg))).astype(np.uint8)
    n, _labels, stats, cents = cv2.connectedComponentsWithStats(binary, connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    order = np.argsort(areas)[::-1] + 1
    k = int(order[0])
    big = [int(j) for j in order[1:] if areas[j - 1] >= p.two_target_share * areas[k - 1]]
    if big:
        return NoMeasurement("two_targets", f"blobs of {areas[k - 1] * 16} and {areas[big[0] - 1] * 16} px "
                             f"(at 1/4 scale) in the frame")
    # block i covers pixels 4i .. 4i + 3; the pattern reaches (offset + marker radius) / radius disc radii
    u, v = 4.0 * cents[k] + 2.0
    r_px = math.sqrt(16.0 * areas[k - 1] / math.pi)
    pat = cal.pattern
    half = r_px * (pat.marker_offset_m + pat.marker_radius_m) / pat.radius_m + p.margin_px + 4
    return window(u, v, half, w, h)


def window(u: float, v: float, half: float, w: int, h: int) -> tuple[int, int, int, int]:
    """The square window of half-size ``half`` around ``(u, v)``, clipped to a w x h image."""
    return (max(int(u - half), 0), max(int(v - half), 0), min(int(math.ceil(u + half)), w),
            min(int(math.ceil(v + half)), h))
