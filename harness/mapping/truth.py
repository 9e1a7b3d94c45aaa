"""Exact truth maps: the height of the highest surface in each cell, by ray casting straight down.

One downward ray per cell centre (and, with ``supersample`` n > 1, an n x n grid of rays inside the
cell: the cell's lowest and highest surface, so that a scorer can tell a cell on a step edge from a
flat one). The rays start above the hall and see only what stands on the floor: the floor itself,
the markers with their pedestals, the staff and the scenario's ``[objects]`` (the same shapes the
renders hold); the hall's walls and ceiling and the crane rig (runway, girders, trolley, rope, hook,
payload) are not in the truth scene, so they never hide the floor. A ray that hits nothing (outside
the hall) gives NaN.

The true obstacles are the scene's objects (one label per object name, whatever its parts) and
the other shapes standing above the floor (a marker pedestal with its board, the staff), one label
per connected group of cells. Visibility: a cell is seen by a stereo pair when its truth surface
point lies inside both images and nothing of the truth scene stands between it and either camera
centre (a shadow ray each); the rig is above the cameras, so leaving it out hides nothing.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from harness.render import backend
from harness.render.adapter import load_scene
from scenes.camera import CameraPose, CameraSpec, project
from scenes.hall import (
    hall_shapes,
    marker_shapes,
    materials,
    object_materials,
    object_shapes,
    staff_shapes,
)
from scenes.scenario import Scenario
from sensors.stereo.mapping import MapGrid

#: Ray origins this far above the hall's ceiling [m].
ABOVE_CEILING_M = 1.0
#: Shadow rays start this far above the surface point and stop this short of the camera [m].
SHADOW_EPS_M = 1e-3
#: Scene shapes of the scenario's objects: ``obj_<name>`` and its parts ``obj_<name>__<part>``.
OBJECT_PREFIX = "obj_"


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

    def object_names(self) -> np.ndarray:
        """Per cell the name of the scenario object the centre ray hit ('' = another shape or none)."""
        return np.array([object_name(str(n)) for n in self.shape_name.ravel()], dtype=object).reshape(self.shape_name.shape)

    def obstacle_labels(self, threshold_m: float) -> tuple[np.ndarray, list[str]]:
        """True obstacles (module docstring): int label per cell above ``threshold_m`` (0 = free or
        unknown) and the name of label k at index k - 1 (objects by name, other shapes ``other_<k>``)."""
        occ = np.nan_to_num(self.height_m, nan=-np.inf) > threshold_m
        names = self.object_names()
        labels = np.zeros(occ.shape, np.int32)
        out: list[str] = []
        for name in sorted(set(names[occ]) - {""}):
            out.append(name)
            labels[occ & (names == name)] = len(out)
        n, comp = cv2.connectedComponents((occ & (names == "")).astype(np.uint8), connectivity=8)
        for k in range(1, n):
            out.append(f"other_{k}")
            labels[comp == k] = len(out)
        return labels, out


def object_name(shape_id: str) -> str:
    """The scenario object a scene shape belongs to ('' = not an object's shape)."""
    if not shape_id.startswith(OBJECT_PREFIX):
        return ""
    return shape_id[len(OBJECT_PREFIX):].split("__", 1)[0]


def floor_scene_dict(scn: Scenario) -> dict:
    """The truth scene: the scene's materials and the shapes on the floor, no rig, no shell."""
    d = {"type": "scene", **materials(scn), **object_materials(scn), "floor": hall_shapes(scn)["floor"]}
    d.update(marker_shapes(scn))
    d.update(staff_shapes(scn))
    d.update(object_shapes(scn))
    return d


def floor_scene(scn: Scenario):
    """The loaded truth scene (:func:`floor_scene_dict`)."""
    return load_scene(floor_scene_dict(scn))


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


def truth_map(scn: Scenario, grid: MapGrid, *, supersample: int = 1, scene=None) -> TruthMap:
    """The exact height map of ``scn`` on ``grid`` (module docstring); ``scene``: an already loaded
    :func:`floor_scene` of ``scn``."""
    if not (isinstance(supersample, int) and supersample >= 1):
        raise ValueError(f"supersample must be an integer >= 1, got {supersample!r}")
    scene = floor_scene(scn) if scene is None else scene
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


def unblocked(scene, points_m: np.ndarray, centre_m) -> np.ndarray:
    """Whether nothing of ``scene`` lies between each point (n, 3) [m] and ``centre_m`` (shadow rays)."""
    mi = backend.mitsuba()
    p = np.asarray(points_m, np.float64) + [0.0, 0.0, SHADOW_EPS_M]
    d = np.asarray(centre_m, np.float64) - p
    dist = np.linalg.norm(d, axis=1)
    d /= dist[:, None]
    f = [mi.Float(np.ascontiguousarray(c, np.float32)) for c in (*p.T, *d.T)]
    ray = mi.Ray3f(mi.Point3f(*f[:3]), mi.Vector3f(*f[3:]))
    ray.maxt = mi.Float(np.ascontiguousarray(dist - SHADOW_EPS_M, np.float32))
    return ~np.array(scene.ray_test(ray), bool)


def _in_image(spec: CameraSpec, pose: CameraPose, P: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Which of the points ``P[mask]`` project in front of the camera and inside its image."""
    out = np.zeros(len(P), bool)
    idx = np.nonzero(mask)[0]
    front = pose.to_camera(P[idx])[:, 2] > 0
    idx = idx[front]
    uv = project(spec, pose, P[idx])
    out[idx] = (uv[:, 0] >= 0) & (uv[:, 0] < spec.width_px) & (uv[:, 1] >= 0) & (uv[:, 1] < spec.height_px)
    return out


def seen_cells(scene, truth: TruthMap, spec: CameraSpec, pairs: list[tuple[CameraPose, CameraPose]]) -> np.ndarray:
    """Cells whose truth surface point both cameras of some pair see (module docstring)."""
    xs, ys = truth.grid.centres_m()
    X, Y = np.meshgrid(xs, ys)
    P = np.stack([X.ravel(), Y.ravel(), truth.height_m.ravel()], axis=1)
    known = np.isfinite(P[:, 2])
    seen = np.zeros(len(P), bool)
    for pair in pairs:
        both = known & ~seen
        for pose in pair:
            both &= _in_image(spec, pose, P, both)
        idx = np.nonzero(both)[0]
        for pose in pair:
            if len(idx):
                idx = idx[unblocked(scene, P[idx], pose.centre_m)]
        seen[idx] = True
    return seen.reshape(X.shape)
