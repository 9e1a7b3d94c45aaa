"""The band beside a disparity step that the second shot cannot see: unknown, not the step's height.

On the rectified pair the baseline runs along +x, so the second camera sees past a raised
surface's -x edge less far than the first: the first image's pixels in a band left of the edge
(as wide as the step in disparity) have no match. A left-reference matcher gives them the raised
surface's disparity (the occluded background takes the foreground's value, widened by its window),
and their rays then put the raised height on floor that lies beside the object: rendered paper-lab
pairs put a 0.25 m box's height on the floor cell next to it (0.25 m of error, 5 cm from the box).

:func:`occluded_band` marks the pixels that stand above a pixel to their left by more than their
distance from it less a margin for the matcher's window, smoothing and hole fill: the occluded band
as the matcher filled it. They become holes (unknown); a raised surface loses a strip about its
step in disparity wide (plus the margin) at its -x edge.
"""
from __future__ import annotations

import cv2
import numpy as np

#: A pixel whose disparity exceeds a pixel's to its left by more than this is above an edge [px]
#: (a 5 cm object at 2.9 m and a 0.15 m baseline: 1 px; a floor's slope: hundredths).
STEP_MIN_PX = 1.0
#: Pixels beyond the step's own width that the matcher spreads a raised surface over (its window,
#: sub-pixel smoothing and hole fill: 6 to 7 px beside a 0.25 m box on rendered pairs) [px].
WINDOW_MARGIN_PX = 7
#: Farthest left neighbour compared [px]: a step of up to this less the margin is caught whole.
MAX_REACH_PX = 24


def occluded_band(disp_px: np.ndarray) -> np.ndarray:
    """(H, W) bool: the pixels of a rectified disparity map (baseline along +x) in the band a step
    leaves unseen by the second shot, or smeared by the matcher (module docstring).

    Pixel ``u`` is in the band when a pixel ``k`` columns to its left (``k <=`` :data:`MAX_REACH_PX`)
    lies lower by ``step > STEP_MIN_PX`` and ``k <= step + WINDOW_MARGIN_PX``. Holes (NaN) compare
    false, so a band reaches across the holes the matcher left in the occluded strip. Only the
    pixels with some pixel lower by ``STEP_MIN_PX`` within reach (a running minimum: one erosion)
    are tested neighbour by neighbour: on a floor that is a few per cent of the map.
    """
    d = np.asarray(disp_px, np.float32)
    w = d.shape[1]
    reach = min(MAX_REACH_PX, w - 1)
    band = np.zeros(d.shape, bool)
    if reach < 1:
        return band
    # the least disparity over the reach to the left of each pixel: [u - reach, u - 1] at u + 1
    a = np.where(np.isnan(d), np.float32(1e9), d)
    left = cv2.erode(a, np.ones((1, reach), np.uint8), anchor=(reach - 1, 0), borderType=cv2.BORDER_CONSTANT,
                     borderValue=1e9)
    with np.errstate(invalid="ignore"):
        cand = np.flatnonzero((left[:, :-1] < d[:, 1:] - np.float32(STEP_MIN_PX)).ravel())
    cand = cand + cand // (w - 1) + 1  # flat index into d (the comparison dropped column 0)
    flat = d.ravel()
    u = cand % w
    here = flat[cand]
    hit = np.zeros(len(cand), bool)
    for k in range(1, reach + 1):
        step = here - flat[np.maximum(cand - k, 0)]
        hit |= (u >= k) & (step > np.float32(STEP_MIN_PX)) & (step >= np.float32(k - WINDOW_MARGIN_PX))
    band.ravel()[cand[hit]] = True
    return band
