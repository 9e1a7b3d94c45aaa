"""Synthetic depth for mapping tests: a down-looking camera over a floor with axis-aligned boxes,
ray cast exactly (box tops and the floor; a ray that would enter a box through its side is a hole)."""
from __future__ import annotations

import numpy as np

from sensors.stereo.contract import BaselineEstimate, StereoCalibration, StereoResult

#: Camera centre height above the floor [m] (the paper lab's).
CAMERA_Z_M = 2.85


def calibration(*, scale: float = 1.0) -> StereoCalibration:
    w, h = int(640 * scale), int(480 * scale)
    return StereoCalibration(fx_px=1081.081 * scale, fy_px=1081.081 * scale, cx_px=w / 2, cy_px=h / 2,
                             width_px=w, height_px=h, camera_origin_crane_m=(0.0, 0.0, CAMERA_Z_M))


def depth_over_boxes(cal: StereoCalibration, centre_m, boxes) -> np.ndarray:
    """z-depth (H, W) float32 from ``centre_m`` (crane) looking straight down; ``boxes`` are
    ``(x0, y0, x1, y1, top_m)`` on the floor."""
    v, u = np.mgrid[0:cal.height_px, 0:cal.width_px]
    x = (u + 0.5 - cal.cx_px) / cal.fx_px
    y = (v + 0.5 - cal.cy_px) / cal.fy_px
    cx, cy, cz = centre_m
    # default R: camera x = crane x, camera y = -crane y, depth = crane -z
    depth = np.full(x.shape, cz, np.float64)
    for x0, y0, x1, y1, top in boxes:
        zt = cz - top
        on_top = (cx + x * zt >= x0) & (cx + x * zt < x1) & (cy - y * zt >= y0) & (cy - y * zt < y1)
        under = (cx + x * cz >= x0) & (cx + x * cz < x1) & (cy - y * cz >= y0) & (cy - y * cz < y1)
        depth = np.where(on_top, np.minimum(depth, zt), depth)
        depth = np.where(under & ~on_top & (depth == cz), np.nan, depth)
    return depth.astype(np.float32)


#: Baseline of the drawn pairs [m].
BASELINE_M = 0.15


def result(depth_m: np.ndarray, centre_m, *, cal: StereoCalibration, sigma_m: float = 0.002,
           offset_px: float = 0.0, roll_px: float = 0.0) -> StereoResult:
    """A result with the depth given, or, with ``offset_px`` / ``roll_px``, every disparity shifted by
    ``offset_px (1 + x^2) + roll_px y`` (a residual rotation about the camera y / z axis, normalised
    image coordinates) and the depth to match."""
    fB = cal.fx_px * BASELINE_M
    x = (np.arange(depth_m.shape[1]) + 0.5 - cal.cx_px) / cal.fx_px
    y = (np.arange(depth_m.shape[0]) + 0.5 - cal.cy_px) / cal.fy_px
    disp = (fB / depth_m + offset_px * (1 + x * x)[None, :] + roll_px * y[:, None]).astype(np.float32)
    if offset_px or roll_px:
        depth_m = (fB / disp).astype(np.float32)
    be = BaselineEstimate(BASELINE_M, 1e-5, "encoders", BASELINE_M, 1e-5)
    return StereoResult(mode="refined", baseline=be, rotation_rad=(0.0, 0.0, 0.0), markers=(), missing_markers=(),
                        disparity_px=disp, depth_m=depth_m,
                        depth_sigma_m=np.full_like(depth_m, sigma_m), timings_ms={},
                        camera_centre_crane_m=tuple(float(c) for c in centre_m))


def with_outliers(depth_m: np.ndarray, share: float, *, seed: int) -> np.ndarray:
    """``share`` of the valid pixels replaced by uniform depths 0.5..4 m (wild mismatches)."""
    rng = np.random.default_rng(seed)
    d = depth_m.copy()
    ok = np.flatnonzero(np.isfinite(d))
    pick = rng.choice(ok, int(share * len(ok)), replace=False)
    d.flat[pick] = rng.uniform(0.5, 4.0, len(pick)).astype(np.float32)
    return d
