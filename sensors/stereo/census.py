"""Census transform and its Hamming matching cost, evaluated only where a candidate disparity is asked for.

The census of a pixel is one bit per neighbour of its window: set when the neighbour is darker than
the pixel (Zabih & Woodfill 1994). Only the order of intensities enters, so gain and offset
differences between the views leave it unchanged, and unlike an intensity cost it weighs a dark,
low-contrast texture as much as a bright one. Two pixels match well when few of their bits differ
(the Hamming distance).

The dense matcher uses it to choose between a few candidate disparities per pixel (never a full
cost volume): :func:`census_cost_at` costs two gathers per pixel and candidate; a sparse window
(every other pixel of 7 x 7) stands in for aggregating the cost over a neighbourhood.
"""
from __future__ import annotations

import cv2
import numpy as np

#: Largest number of census bits (one 32-bit word per pixel).
CENSUS_BITS_MAX = 32


def census_offsets(window_px: int, stride_px: int = 1) -> list[tuple[int, int]]:
    """Neighbour offsets ``(dy, dx)`` of a census window ``window_px`` wide, sampled every ``stride_px``."""
    h = window_px // 2
    steps = range(-h, h + 1, stride_px)
    return [(dy, dx) for dy in steps for dx in steps if dy or dx]


def census_offsets_checked(window_px: int, stride_px: int) -> list[tuple[int, int]]:
    """:func:`census_offsets`, or a ValueError naming the values when the window does not fit a word."""
    ok = window_px >= 3 and window_px % 2 == 1 and 1 <= stride_px <= window_px // 2
    offsets = census_offsets(window_px, stride_px) if ok else []
    if not ok or len(offsets) > CENSUS_BITS_MAX:
        raise ValueError(f"census window must be odd and >= 3, the stride 1..half the window, and at most "
                         f"{CENSUS_BITS_MAX} neighbours; got census_window_px={window_px}, "
                         f"census_stride_px={stride_px} ({len(offsets)} neighbours)")
    return offsets


def census_transform(img: np.ndarray, window_px: int = 5, stride_px: int = 1) -> np.ndarray:
    """Census of a 2-D uint8 image: one word per pixel (uint16 for up to 16 neighbours, else uint32),
    bit ``k`` set where neighbour ``k`` of :func:`census_offsets` is darker than the pixel (borders
    reflected). With a stride that does not divide half the window, the samples skip the centre's
    row and column (window 7, stride 2: the 16 pixels at offsets -3, -1, 1, 3)."""
    offsets = census_offsets_checked(window_px, stride_px)
    if img.ndim != 2 or img.dtype != np.uint8:
        raise ValueError(f"census_transform needs a 2-D uint8 image, got {img.ndim}-D {img.dtype}")
    h = window_px // 2
    a = np.ascontiguousarray(img)
    H, W = a.shape
    pad = cv2.copyMakeBorder(a, h, h, h, h, cv2.BORDER_REFLECT_101)
    n_bytes = 2 if len(offsets) <= 16 else 4
    planes = [np.zeros((H, W), np.uint8) for _ in range(n_bytes)]  # the bytes of each word
    darker = np.empty((H, W), np.uint8)
    for bit, (dy, dx) in enumerate(offsets):
        cv2.compare(pad[h + dy:h + dy + H, h + dx:h + dx + W], a, cv2.CMP_LT, dst=darker)
        plane = planes[bit // 8]
        cv2.add(plane, float(1 << (bit % 8)), dst=plane, mask=darker)  # the bits are disjoint: add = or
    return cv2.merge(planes).view(np.uint16 if n_bytes == 2 else np.uint32).reshape(H, W)  # little-endian


def census_cost_at(census_left: np.ndarray, census_right: np.ndarray, at: np.ndarray,
                   disparity_px: np.ndarray) -> np.ndarray:
    """Hamming distance [bits] between the left census at the flat pixels ``at`` and the right
    census ``disparity_px`` (rounded to whole pixels) to their left, in the same row.

    Every match must lie inside the right image (``0 <= u - d < width``; ``d`` may be negative): a
    ValueError names the first pixel whose match does not.
    """
    w = census_left.shape[1]
    shift = np.rint(disparity_px).astype(np.intp)
    u = at % w
    outside = (shift > u) | (u - shift >= w)
    if outside.any():
        k = int(np.argmax(outside))
        raise ValueError(f"census_cost_at: the match of pixel u={u[k]} at disparity {disparity_px[k]} px lies "
                         f"outside the right image")
    return np.bitwise_count(census_left.ravel()[at] ^ census_right.ravel()[at - shift])
