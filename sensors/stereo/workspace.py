"""The workspace model: a height map of the floor area and a PLY point cloud, in crane coordinates.

Points come from the dense depth on the first image's grid and the first camera's pose (its centre
from the counts, its orientation from the calibration): ``X_crane = R_cam_from_crane^T X_cam + C``.
Heights are crane z (up), so the floor sits at 0 when ``camera_origin_crane_m`` z is the camera's
height above it.
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import numpy as np

from sensors.stereo.contract import StereoCalibration, StereoResult

#: Largest height map [cells]: a depth map with stray far points would otherwise ask for gigabytes.
MAX_CELLS = 4_000_000
#: Cell statistics: name -> reducer over the heights that fall into one cell.
STATISTICS = ("max", "median", "mean")


@dataclass
class HeightMap:
    """Heights [m] on a regular crane-xy grid; ``height_m[j, i]`` covers
    x in ``[x0_m + i cell_m, x0_m + (i + 1) cell_m)`` and likewise y. NaN = no point in the cell."""

    x0_m: float
    y0_m: float
    cell_m: float
    height_m: np.ndarray
    count: np.ndarray


def points_crane_m(result: StereoResult, cal: StereoCalibration, *, stride: int = 1) -> np.ndarray:
    """(N, 3) points in crane coordinates from every ``stride``-th valid depth pixel."""
    depth = result.depth_m[::stride, ::stride]
    v, u = np.mgrid[0:result.depth_m.shape[0]:stride, 0:result.depth_m.shape[1]:stride]
    ok = np.isfinite(depth)
    # pixel centres at i + 0.5 (see contract); ignore distortion for the ray (the depth map is
    # already on the first image's grid, and the rays of a well-corrected lens differ by < 1 px)
    x = (u[ok] + 0.5 - cal.cx_px) / cal.fx_px
    y = (v[ok] + 0.5 - cal.cy_px) / cal.fy_px
    z = depth[ok].astype(np.float64)
    cam = np.column_stack([x * z, y * z, z])
    return cam @ cal.R + np.asarray(result.camera_centre_crane_m)


def height_map(result: StereoResult, cal: StereoCalibration, *, cell_m: float = 0.05,
               statistic: str = "max", min_points: int = 3) -> HeightMap:
    """Grid the points by crane (x, y); ``statistic`` (one of :data:`STATISTICS`) per cell.

    "max" is the obstacle-aware choice (a path planner must clear the highest point); cells with
    fewer than ``min_points`` points stay empty so that single stray pixels do not make obstacles.
    """
    if statistic not in STATISTICS:
        raise ValueError(f"unknown statistic {statistic!r}; valid: {', '.join(STATISTICS)}")
    if not cell_m > 0:
        raise ValueError(f"cell_m must be positive, got {cell_m!r}")
    pts = points_crane_m(result, cal)
    if len(pts):
        extent = np.ptp(pts[:, :2], axis=0) / cell_m
        if float(extent[0] + 1) * float(extent[1] + 1) > MAX_CELLS:
            raise ValueError(f"the points span {np.ptp(pts[:, 0]):.1f} x {np.ptp(pts[:, 1]):.1f} m, more than "
                             f"{MAX_CELLS} cells of {cell_m} m; filter the depth map or use larger cells")
    x0, y0 = np.floor(pts[:, :2].min(axis=0) / cell_m) * cell_m if len(pts) else (0.0, 0.0)
    ix = ((pts[:, 0] - x0) / cell_m).astype(int)
    iy = ((pts[:, 1] - y0) / cell_m).astype(int)
    nx, ny = (ix.max() + 1, iy.max() + 1) if len(pts) else (0, 0)
    cell = iy * nx + ix
    order = np.lexsort((pts[:, 2], cell))
    cell_s, h_s = cell[order], pts[order, 2]
    starts = np.flatnonzero(np.r_[True, np.diff(cell_s) != 0])
    counts = np.diff(np.r_[starts, len(cell_s)])
    if statistic == "max":
        vals = h_s[starts + counts - 1]
    elif statistic == "median":
        vals = np.array([np.median(h_s[s:s + c]) for s, c in zip(starts, counts)])
    else:
        vals = np.add.reduceat(h_s, starts) / counts
    grid = np.full(ny * nx, np.nan, np.float32)
    cnt = np.zeros(ny * nx, np.int32)
    keep = counts >= min_points
    grid[cell_s[starts][keep]] = vals[keep]
    cnt[cell_s[starts]] = counts
    return HeightMap(float(x0), float(y0), float(cell_m), grid.reshape(ny, nx), cnt.reshape(ny, nx))


def export_ply(path, points_m: np.ndarray, *, intensity: np.ndarray | None = None) -> int:
    """Write points (N, 3) [m] as binary little-endian PLY, atomically (temp file + os.replace).

    ``intensity`` (N,) uint8 adds a gray colour. Returns the number of points written.
    """
    pts = np.asarray(points_m, dtype="<f4").reshape(-1, 3)
    n = len(pts)
    props = "property float x\nproperty float y\nproperty float z\n"
    if intensity is not None:
        props += "property uchar red\nproperty uchar green\nproperty uchar blue\n"
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\n{props}end_header\n".encode()
    if intensity is None:
        body = pts.tobytes()
    else:
        g = np.asarray(intensity, np.uint8).reshape(-1)
        rec = np.zeros(n, dtype=[("p", "<f4", 3), ("c", "u1", 3)])
        rec["p"], rec["c"] = pts, g[:, None]
        body = rec.tobytes()
    path = os.fspath(path)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".ply", dir=os.path.dirname(path) or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(header)
            f.write(body)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return n
