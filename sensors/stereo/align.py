"""Sub-pixel refinement of a disparity map by aligning the two images (one Lucas-Kanade step along the row).

SGBM's sub-pixel step fits a parabola through aggregated matching costs and locks to whole pixels;
this step instead asks which sub-pixel shift ``delta`` of the right image best explains the left
image in a window around each pixel, to first order: with ``R_w`` the right image sampled at
``u - d`` (bilinear) and ``G`` its horizontal gradient,

    L(u) - mean(L) ~ R_w(u) - mean(R_w) - delta * (G(u) - mean(G))    over the window

(sampling at ``u - d - delta`` instead of ``u - d``),

whose least-squares solution is ``delta = cov(G, R_w - L) / var(G)``. The window means remove an
offset between the views; a gain between them would leak the left image's own texture into the
residual, so the right image is first scaled by the ratio of the two images' standard deviations
(one global gain: exposure and sensor gain, not vignetting). The step is taken where it is shorter than ``max_step_px`` and
where the disparity is smooth around the pixel (its ``edge_window_px`` window spans at most
``edge_tol_px``): a window that straddles a depth edge aligns the other surface too.
"""
from __future__ import annotations

import functools

import cv2
import numpy as np


def align_step(disparity_px: np.ndarray, left: np.ndarray, right: np.ndarray, window_px: int = 7,
               max_step_px: float = 0.5, edge_window_px: int = 5, edge_tol_px: float = 1.0) -> np.ndarray:
    """``disparity_px`` (C-contiguous float32, NaN = hole; ``u_left - u_right``) after one alignment
    step, in place. ``left``, ``right``: the rectified uint8 images it was measured on (same shape).

    Pixels next to a hole take no step (the hole counts as a depth edge). Every full-frame buffer
    is reused (each new one costs its page faults: as much as the arithmetic here).
    """
    if window_px < 3 or window_px % 2 == 0:
        raise ValueError(f"align_step: window_px must be odd and >= 3, got {window_px}")
    h, w = disparity_px.shape
    valid = cv2.compare(disparity_px, disparity_px, cv2.CMP_EQ)  # 255 where finite (NaN != NaN)
    d = disparity_px.copy()
    cv2.patchNaNs(d, 0.0)
    cols, rows = _pixel_grid(h, w)
    a = cv2.subtract(cols, d)  # u - d
    r_w = cv2.remap(right, a, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    b = np.empty_like(a)
    gain = _gain(left, right)
    # smooth surface: the disparity spans at most edge_tol_px over the edge window (a hole is 0)
    kernel = np.ones((edge_window_px, edge_window_px), np.uint8)
    cv2.subtract(cv2.dilate(d, kernel, dst=a), cv2.erode(d, kernel, dst=b), dst=a)
    take = cv2.compare(a, float(edge_tol_px), cv2.CMP_LE)
    cv2.bitwise_and(take, valid, dst=take)
    step = _least_squares_step(left, r_w, gain, window_px, a, b, d)
    cv2.bitwise_and(take, cv2.compare(cv2.absdiff(step, 0.0, dst=b), float(max_step_px), cv2.CMP_LT), dst=take)
    cv2.add(disparity_px, step, dst=disparity_px, mask=take)
    return disparity_px


@functools.lru_cache(maxsize=4)
def _pixel_grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Column and row coordinates [px] of every pixel (float32, read-only; one pair per image size)."""
    cols = np.arange(w, dtype=np.float32)[None, :].repeat(h, axis=0)
    rows = np.arange(h, dtype=np.float32)[:, None].repeat(w, axis=1)
    cols.flags.writeable = rows.flags.writeable = False
    return cols, rows


def _gain(left: np.ndarray, right: np.ndarray) -> float:
    """Ratio of the left image's standard deviation to the right one's (1 for a flat right image)."""
    sd_l, sd_r = (float(cv2.meanStdDev(img)[1][0, 0]) for img in (left, right))
    return sd_l / sd_r if sd_r > 0 else 1.0


def _least_squares_step(left, r_w, gain, window_px, res, grad, mean_g):
    """``cov(G, g R_w - L) / var(G)`` with ``G`` the gradient of ``g R_w``, over the window (0 where
    the window has no texture); the last three arguments are float32 buffers of the image's shape
    that it overwrites (the result is ``res``)."""
    k = (window_px, window_px)
    cv2.addWeighted(r_w, gain, left, -1.0, 0.0, dst=res, dtype=cv2.CV_32F)  # g R_w - L [DN]
    cv2.Sobel(r_w, cv2.CV_32F, 1, 0, dst=grad, ksize=1, scale=0.5 * gain)  # central difference [DN/px]
    cv2.boxFilter(grad, -1, k, dst=mean_g)
    cov = cv2.multiply(grad, res)
    cv2.boxFilter(cov, -1, k, dst=cov)
    cv2.boxFilter(res, -1, k, dst=res)
    cv2.subtract(cov, cv2.multiply(mean_g, res, dst=res), dst=cov)
    cv2.multiply(grad, grad, dst=grad)
    cv2.boxFilter(grad, -1, k, dst=grad)
    cv2.subtract(grad, cv2.multiply(mean_g, mean_g, dst=mean_g), dst=grad)  # var(G)
    return cv2.divide(cov, grad, dst=res)
