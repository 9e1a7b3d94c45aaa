"""Outputs of a workspace map (:mod:`.mapping`) for path planning: the obstacle map (known cells
above the floor, grouped into obstacles with footprint and height), the 16-bit height PNG with its
scale and offset in a JSON sidecar, and a PLY of the known cells. Files are written atomically.
"""
from __future__ import annotations

import json
import os
import tempfile
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from sensors.stereo.mapping import MapGrid
from sensors.stereo.workspace import export_ply


@dataclass(frozen=True)
class Obstacle:
    """A connected group of cells above the floor: footprint bbox [m] (x0, y0, x1, y1), area [m^2],
    top height [m] (largest cell height) and cells."""

    label: int
    bbox_m: tuple[float, float, float, float]
    area_m2: float
    height_m: float
    n_cells: int


def obstacle_map(height_m: np.ndarray, grid: MapGrid, *, threshold_m: float = 0.03, min_cells: int = 1,
                 floor_m: float = 0.0) -> tuple[np.ndarray, list[Obstacle]]:
    """Label image (ny, nx) int32 (0 = free or unknown) and the obstacles: known cells more than
    ``threshold_m`` above ``floor_m``, 8-connected, groups of at least ``min_cells`` cells."""
    if not threshold_m > 0:
        raise ValueError(f"threshold_m must be a positive height in m, got {threshold_m!r}")
    with np.errstate(invalid="ignore"):
        occ = (np.nan_to_num(height_m, nan=-np.inf) - floor_m > threshold_m).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(occ, connectivity=8)
    out = np.zeros_like(labels)
    obstacles = []
    c = grid.cell_m
    for lab in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[lab])
        if area < min_cells:
            continue
        k = len(obstacles) + 1
        mask = labels == lab
        out[mask] = k
        obstacles.append(Obstacle(k, (grid.x0_m + x * c, grid.y0_m + y * c, grid.x0_m + (x + w) * c,
                                      grid.y0_m + (y + h) * c), area * c * c, float(np.nanmax(height_m[mask])), area))
    return out, obstacles


def _atomic_write(path, data: bytes) -> None:
    path = os.fspath(path)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", dir=os.path.dirname(path) or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_height_png(path, height_m: np.ndarray, grid: MapGrid, *, scale_m: float = 1e-4,
                    offset_m: float = -1.0) -> dict:
    """16-bit PNG of ``height = offset_m + scale_m * value`` (value 0 = unknown) and its JSON sidecar
    (``path`` + ``.json``); returns the sidecar. Defaults: 0.1 mm steps from -1 m to 5.55 m."""
    h = np.asarray(height_m, np.float64)
    v = np.rint((h - offset_m) / scale_m)
    known = np.isfinite(v)
    if known.any() and (v[known].min() < 1 or v[known].max() > 65535):
        raise ValueError(f"heights {np.nanmin(h):.3f}..{np.nanmax(h):.3f} m do not fit 16 bits at scale "
                         f"{scale_m} m and offset {offset_m} m")
    img = np.where(known, v, 0).astype(np.uint16)[::-1]  # image row 0 = largest y (north up)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise ValueError("cv2 could not encode the height PNG")
    _atomic_write(path, buf.tobytes())
    side = {"height_m": "offset_m + scale_m * value", "scale_m": scale_m, "offset_m": offset_m, "unknown_value": 0,
            "row0": "largest y (image flipped so that +y is up)", "grid": asdict(grid)}
    _atomic_write(os.fspath(path) + ".json", (json.dumps(side, indent=2) + "\n").encode())
    return side


def export_map_ply(path, height_m: np.ndarray, grid: MapGrid) -> int:
    """The known cells as points (cell centre x, y, height) in a binary PLY; returns the count."""
    xs, ys = grid.centres_m()
    X, Y = np.meshgrid(xs, ys)
    ok = np.isfinite(height_m)
    return export_ply(path, np.column_stack([X[ok], Y[ok], height_m[ok]]))
