"""Outputs of a workspace map (:mod:`.mapping`) for path planning: the obstacle map (known cells
above the floor, grouped into obstacles with footprint and height), the 16-bit height PNG with its
scale and offset in a JSON sidecar, and a PLY of the known cells. Files are written atomically.

Obstacle decision (:func:`obstacle_map`): a known cell is *above* when its fused height exceeds the
floor by more than ``threshold_m``; above cells group 8-connected. A group is an obstacle only when
its footprint could be one the planner is asked to find: an obstacle at least ``min_width_m`` wide
covers at least ``n_w = floor(min_width_m / cell_m)`` cell centres across in both directions, and
the matcher loses up to :data:`EDGE_LOSS_CELLS` of them at its depth edges (the edge cells are
pulled toward the floor), so the group must hold a full ``b x b`` block of above cells,
``b = max(n_w - EDGE_LOSS_CELLS, 1)``; the whole group is kept (its footprint and top height).

False-alarm model: floor cells read above the threshold through the height tail of single pairs
(mismatched disparities that the cell median and the overlap check do not remove, most of them
seen by one pair only). A floor blip is an obstacle only when ``b^2`` adjacent floor cells all read
above: were the cells independent with a per-cell rate ``p`` [1/cell], the expected false obstacles
per map would be about ``N_floor p^(b^2)``. The blips are not independent (they come as 1-10 cell
clusters), so the rate is measured. On the rendered coil-store (camera 8.5 m, 5 cm cells, 0.1 m
threshold, half resolution, four stops, seeds 0-3): ``p`` = 0.18-0.45 % of the ~32 000 free floor
cells (more than one cell from an obstacle), 84-111 estimated obstacles for 12-15 true without the
block; with ``min_width_m`` 0.2 m (``b`` 3) no false one is left (precision 1.0, recall 1.0 on every
seed; ``b`` 2 left 5-21 % of them false). On the rendered paper-lab window (5 cm cells, 0.03 m
threshold, ``min_width_m`` 0.1 m: ``b`` 1, the threshold rule unchanged; seeds 0-2) ``p`` is 0-0.2 %
and precision and recall are 1.0. Rejected: a per-cell confidence test (``h - k sigma >
threshold``, the fused sigma): the blips sit at 0.1-0.24 m with a stated sigma of 1-5 cm (their
error is not in the sigma), while paper-lab's 5 cm goods read only 1.4-2 sigma above the 3 cm
threshold. With ``b`` 1, ``k`` 1 left coil-store precision at 0.81-0.98 and cost paper-lab recall
on seed 2 (0.95), ``k`` 2 cost it 0.85-0.95; ``k`` 1 with ``b`` 2 left 0.94 on coil-store seed 3 and
cost paper-lab recall (0.80-0.84).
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


#: Cells the matcher's depth edges may cut off an obstacle's footprint across (module docstring;
#: rendered, coil-store seeds 0-3, paper-lab 0-2: b = n_w lost 0-4 of 12-15 coil-store obstacles and
#: 1-2 of 19-20 paper-lab ones, b = n_w - 1 none).
EDGE_LOSS_CELLS = 1


def footprint_block_cells(min_width_m: float, cell_m: float) -> int:
    """Side ``b`` [cells] of the square of above cells an obstacle must hold (module docstring)."""
    if not (np.isfinite(min_width_m) and min_width_m > 0):
        raise ValueError(f"min_width_m must be a positive width in m, got {min_width_m!r}")
    return max(int(np.floor(min_width_m / cell_m + 1e-9)) - EDGE_LOSS_CELLS, 1)


def obstacle_map(height_m: np.ndarray, grid: MapGrid, *, threshold_m: float = 0.03, min_width_m: float | None = None,
                 min_cells: int = 1, floor_m: float = 0.0) -> tuple[np.ndarray, list[Obstacle]]:
    """Label image (ny, nx) int32 (0 = free or unknown) and the obstacles: known cells more than
    ``threshold_m`` above ``floor_m``, 8-connected, groups of at least ``min_cells`` cells that hold a
    full block of :func:`footprint_block_cells` (``min_width_m`` [m], the least obstacle width the
    planner needs; None: any footprint) cells a side (module docstring)."""
    if not threshold_m > 0:
        raise ValueError(f"threshold_m must be a positive height in m, got {threshold_m!r}")
    b = 1 if min_width_m is None else footprint_block_cells(min_width_m, grid.cell_m)
    with np.errstate(invalid="ignore"):
        occ = (np.nan_to_num(height_m, nan=-np.inf) - floor_m > threshold_m).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(occ, connectivity=8)
    has_block = np.ones(n, bool)
    if b > 1:
        core = cv2.erode(occ, np.ones((b, b), np.uint8), anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0)
        has_block[:] = False
        has_block[np.unique(labels[core > 0])] = True
    out = np.zeros_like(labels)
    obstacles = []
    c = grid.cell_m
    for lab in range(1, n):
        x, y, w, h, area = (int(v) for v in stats[lab])
        if area < min_cells or not has_block[lab]:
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
