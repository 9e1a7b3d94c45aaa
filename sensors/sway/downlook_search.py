"""The down-looking camera's whole-frame side: the search for the target at 1/4 scale and the cheap look
for a second target beside the tracked one.

See :mod:`sensors.sway.downlook` for the method.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from sensors.common import NoMeasurement
from sensors.sway.downlook_contract import DownlookCalibration, DownlookParams
from sensors.sway.downlook_image import _MAD, _components, _median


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
    bg = _median(sub)
    sigma = max(_MAD * _median(np.abs(sub - bg)), 0.1)
    if top - bg < max(p.detect_snr * sigma, p.min_contrast * full):
        return NoMeasurement("target_lost", f"the brightest 4x4 block is {top - bg:.1f} DN above the background "
                             f"(block noise {sigma:.2f} DN)")
    binary = (small > np.float32(bg + 0.5 * (top - bg))).astype(np.uint8)
    n, _labels, stats, cents = _components(binary)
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


def second_target(img: np.ndarray, blob, black_dn: float, p: DownlookParams,
                  box: tuple[int, int, int, int] | None = None) -> NoMeasurement | None:
    """two_targets when the frame, decimated, holds another target-sized blob beside the tracked one.

    The tracked frame's window sees only its surroundings; this cheap look at every 4th pixel of
    every 4th row (8th for frames wider than 1200 px), thresholded half-way between the tracked
    disc's background and plateau, catches a second reflector anywhere in the view. With the
    window ``box`` ``(u0, v0, u1, v1)`` the window analysed: when no pixel outside it is that bright
    the look ends there (a second target inside the window is the window's own two_targets).
    """
    step = 4 if img.shape[1] <= 1200 else 8
    dec = img[step // 2::step, step // 2::step]
    thr = black_dn + blob.background_dn + 0.5 * (blob.level_dn - blob.background_dn)
    binary = (dec > thr).astype(np.uint8)
    if box is not None:
        # decimated pixel j is image pixel step * j + step // 2: the first at or after c is ceil((c - step // 2) / step)
        j0, i0, j1, i1 = (max(-((step // 2 - c) // step), 0) for c in box)
        if cv2.countNonZero(binary) == cv2.countNonZero(binary[i0:i1, j0:j1]):
            return None
    n, _lab, stats, cents = _components(binary)
    if n <= 2:
        return None
    u, v = blob.centroid_px
    half = step / 2.0
    own = np.hypot(step * cents[1:, 0] + half - u, step * cents[1:, 1] + half - v) <= 0.5 * blob.radius_px + step
    big = stats[1:, cv2.CC_STAT_AREA] * float(step * step) >= p.two_target_share * math.pi * blob.radius_px ** 2
    others = np.flatnonzero(big & ~own)
    if others.size == 0:
        return None
    j = int(others[0]) + 1
    return NoMeasurement("two_targets", f"a second target-sized blob at ({step * cents[j, 0] + half:.0f}, "
                         f"{step * cents[j, 1] + half:.0f}) px beside the tracked one at ({u:.0f}, {v:.0f})")
