"""Exact truth maps: the height of the highest surface in each cell, by ray casting straight down.

One downward ray per cell centre (and, with ``supersample`` n > 1, an n x n grid of rays inside the
cell: the cell's lowest and highest surface, so that a scorer can tell a cell on a step edge from a
flat one). The rays start above the hall and see only what stands on the floor: the floor itself,
the markers with their pedestals, the staff and any injected objects; the hall's walls and ceiling
and the crane rig (runway, girders, trolley, rope, hook, payload) are not in the truth scene, so
they never hide the floor. A ray that hits nothing (outside the hall) gives NaN.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.render import backend
from harness.render.adapter import load_scene
from scenes.hall import hall_shapes, marker_shapes, materials, staff_shapes
from scenes.scenario import Scenario
from sensors.stereo.mapping import MapGrid

#: Ray origins this far above the hall's ceiling [m].
ABOVE_CEILING_M = 1.0


@dataclass
class TruthMap:
    """Per cell (ny, nx): centre-ray height [m] (NaN = nothing below), the lowest and highest of the
    sub-rays [m], and the name of the shape the centre ray hit ('' = none)."""

    grid: MapGrid
    height_m: np.ndarray
    low_m: np.ndarray
    high_m: np.ndarray
    shape_name: np.ndarray

    def step_cells(self, tol_m: float) -> np.ndarray:
        """Cells whose sub-rays differ by more than ``tol_m``: a step edge crosses them."""
        with np.errstate(invalid="ignore"):
            return (self.high_m - self.low_m) > tol_m


def floor_scene_dict(scn: Scenario, extra_shapes: dict | None = None) -> dict:
    """The truth scene: the scene's materials and the shapes on the floor, no rig, no shell."""
    d = {"type": "scene", **materials(scn), "floor": hall_shapes(scn)["floor"]}
    d.update(marker_shapes(scn))
    d.update(staff_shapes(scn))
    d.update(extra_shapes or {})
    return d


def cast_down(scene, x_m: np.ndarray, y_m: np.ndarray, z0_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Hit height [m] (NaN: nothing) and shape index into ``scene.shapes()`` (-1: nothing) of vertical
    rays from (x, y, z0) down."""
    mi = backend.mitsuba()
    dr = backend.drjit()
    x = np.ascontiguousarray(x_m, np.float32).ravel()
    y = np.ascontiguousarray(y_m, np.float32).ravel()
    o = mi.Point3f(mi.Float(x), mi.Float(y), mi.Float(np.full_like(x, z0_m)))
    ray = mi.Ray3f(o, mi.Vector3f(0.0, 0.0, -1.0))
    si = scene.ray_intersect(ray)
    hit = np.array(si.is_valid(), bool)
    z = np.where(hit, np.array(si.p.z, np.float64), np.nan)
    rid = np.array(dr.reinterpret_array(mi.UInt32, si.shape), np.int64)
    lut = {int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]): i for i, s in enumerate(scene.shapes())}
    idx = np.array([lut.get(int(r), -1) for r in rid], np.int64) if len(rid) else np.zeros(0, np.int64)
    idx[~hit] = -1
    return z, idx


def truth_map(scn: Scenario, grid: MapGrid, *, extra_shapes: dict | None = None, supersample: int = 1) -> TruthMap:
    """The exact height map of ``scn`` (plus ``extra_shapes``) on ``grid`` (module docstring)."""
    if not (isinstance(supersample, int) and supersample >= 1):
        raise ValueError(f"supersample must be an integer >= 1, got {supersample!r}")
    scene = load_scene(floor_scene_dict(scn, extra_shapes))
    names = np.array([s.id() for s in scene.shapes()] + [""], dtype=object)
    z0 = float(scn.hall.size_m[2]) + ABOVE_CEILING_M
    xs, ys = grid.centres_m()
    X, Y = np.meshgrid(xs, ys)
    h, idx = cast_down(scene, X, Y, z0)
    h = h.reshape(X.shape)
    n = supersample
    if n == 1:
        low = high = h.copy()
    else:
        off = ((np.arange(n) + 0.5) / n - 0.5) * grid.cell_m * (1 - 1e-6)
        subs = [cast_down(scene, X + dx, Y + dy, z0)[0].reshape(X.shape) for dy in off for dx in off]
        stack = np.stack(subs + [h])
        low, high = np.min(stack, axis=0), np.max(stack, axis=0)  # NaN propagates: part of the cell has nothing
    return TruthMap(grid, h, low, high, names[idx].reshape(X.shape))
