"""A triangle mesh in crane-world metres, with the point and segment tests the feasibility checks need.

``contains`` answers "is this point inside the mesh's solid?" only where the mesh has an inside:

* a closed mesh (every edge shared by exactly two triangles, once vertices at the same position
  are welded) whose triangles are consistently
  wound: the generalised winding number (the triangles' signed solid angles over 4 pi, exact for a
  closed surface and free of the edge cases of ray casting) is > 0.5 inside. A room modelled as
  one surface with its faces turned inward winds -1 around its interior, which is free air, so a
  camera in it is outside the solid, as it should be;
* a closed mesh with inconsistent winding: the parity of a ray's crossings, the majority of three
  rays in skew directions (a ray through an edge or vertex miscounts in one of them at most);
* an open mesh (walls, a terrain, a single plate) has no inside: nothing is contained.

``segment_hits`` says whether an open segment crosses any triangle (open or closed mesh alike: a
surface hides what lies behind it). Both prune by bounding boxes first, so meshes of ~100k
triangles cost milliseconds per point or segment.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

#: Skew ray directions of the parity test (no axis, no diagonal: a ray along a mesh's own grid
#: would graze edges).
_PARITY_DIRECTIONS = np.array([[0.5773, 0.6123, 0.5402], [-0.7071, 0.3010, 0.6398], [0.2113, -0.8660, 0.4531]])
#: Triangles per block of the vectorised tests (bounds the temporary arrays to a few MB).
_BLOCK = 65536


@dataclass(frozen=True, eq=False)
class MeshSolid:
    """A named triangle mesh: world vertices (n, 3) and triangles (m, 3) of vertex indices."""

    name: str
    vertices_m: np.ndarray
    triangles: np.ndarray

    @functools.cached_property
    def _corners(self) -> np.ndarray:
        return self.vertices_m[self.triangles]  # (m, 3 corners, 3)

    @functools.cached_property
    def _edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(v0, e1 = v1 - v0, e2 = v2 - v0) per triangle, as contiguous (m, 3) arrays."""
        c = self._corners
        return (np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1] - c[:, 0]),
                np.ascontiguousarray(c[:, 2] - c[:, 0]))

    @functools.cached_property
    def aabb_m(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices_m.min(axis=0), self.vertices_m.max(axis=0)

    @functools.cached_property
    def topology(self) -> str:
        """``"open"``, ``"closed"`` (consistently wound) or ``"closed_unoriented"``."""
        # Exporters split vertices where normals or texture coordinates jump (a cube often has 24
        # vertices): weld equal positions first, or every such seam would look like an open edge.
        t = _welded(self.vertices_m)[self.triangles]
        a = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
        b = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
        n = np.int64(len(self.vertices_m))
        # Edges as one integer each (np.unique over rows is ~20x slower).
        _, counts = np.unique(np.minimum(a, b) * n + np.maximum(a, b), return_counts=True)
        if not np.all(counts == 2):
            return "open"
        # Consistent winding: each edge is walked once in each direction.
        _, dcounts = np.unique(a * n + b, return_counts=True)
        return "closed" if np.all(dcounts == 1) else "closed_unoriented"

    def contains(self, points_m) -> np.ndarray:
        """(N,) bool: is each point inside the mesh's solid (see the module docstring)."""
        P = np.atleast_2d(np.asarray(points_m, float))
        out = np.zeros(len(P), bool)
        lo, hi = self.aabb_m
        cand = np.flatnonzero(np.all((P > lo) & (P < hi), axis=1))
        if self.topology == "open" or len(cand) == 0:
            return out
        for n in cand:
            if self.topology == "closed":
                out[n] = self.winding_number(P[n]) > 0.5
            else:
                votes = [self._crossings(P[n], d) % 2 for d in _PARITY_DIRECTIONS]
                out[n] = sum(votes) >= 2
        return out

    def winding_number(self, point_m) -> float:
        """Sum of the triangles' signed solid angles seen from the point, over 4 pi (Van Oosterom
        and Strackee's formula, IEEE Trans. Biomed. Eng. 30 (1983) 125)."""
        total = 0.0
        for s in range(0, len(self.triangles), _BLOCK):
            r = self._corners[s:s + _BLOCK] - np.asarray(point_m, float)
            a, b, c = r[:, 0], r[:, 1], r[:, 2]
            la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
            det = _dot(a, _cross(b, c))
            den = la * lb * lc + _dot(a, b) * lc + _dot(b, c) * la + _dot(c, a) * lb
            total += 2.0 * np.arctan2(det, den).sum()
        return total / (4.0 * math.pi)

    def _crossings(self, origin_m, direction) -> int:
        """How many triangles the ray origin + t direction (t > 0) crosses."""
        d = np.asarray(direction, float)
        return int(self._hits(np.asarray(origin_m, float), d, slice(None), math.inf).sum())

    def _hits(self, a: np.ndarray, d: np.ndarray, sel, t_max: float) -> np.ndarray:
        """Möller-Trumbore: which triangles ``sel`` the lines a + t d cross for t in (1e-9, t_max - 1e-9)
        (``a``, ``d``: one 3-vector or one row per selected triangle; a ray: t_max = inf)."""
        v0, e1, e2 = (x[sel] for x in self._edges)
        pv = _cross(d, e2)
        det = _dot(e1, pv)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            s = a - v0
            u = _dot(s, pv) * inv
            q = _cross(s, e1)
            v = _dot(np.broadcast_to(d, q.shape), q) * inv
            t = _dot(e2, q) * inv
        return (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9) & (t < t_max - 1e-9)

    @functools.cached_property
    def _planes(self) -> tuple[np.ndarray, np.ndarray]:
        """Each triangle's plane n . x = k (n not normalised)."""
        v0, e1, e2 = self._edges
        n = _cross(e1, e2)
        return n, _dot(n, v0)

    @functools.cached_property
    def _triangle_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        return self._corners.min(axis=1), self._corners.max(axis=1)

    def segment_hits(self, start_m, end_m) -> np.ndarray:
        """(N,) bool: does the open segment n cross a triangle (touching at an end point does not count).

        Per segment, only the triangles whose bounding box meets the segment's and whose plane
        separates its end points go through Möller-Trumbore."""
        A, B = np.atleast_2d(np.asarray(start_m, float)), np.atleast_2d(np.asarray(end_m, float))
        out = np.zeros(len(A), bool)
        lo, hi = self._triangle_boxes
        mlo, mhi = self.aabb_m
        n, k = self._planes
        for i, (a, b) in enumerate(zip(A, B)):
            slo, shi = np.minimum(a, b), np.maximum(a, b)
            if np.any(shi < mlo) or np.any(slo > mhi):
                continue
            idx = np.flatnonzero((lo[:, 0] <= shi[0]) & (hi[:, 0] >= slo[0]) & (lo[:, 1] <= shi[1])
                                 & (hi[:, 1] >= slo[1]) & (lo[:, 2] <= shi[2]) & (hi[:, 2] >= slo[2]))
            nn, kk = n[idx], k[idx]
            idx = idx[(nn @ a - kk) * (nn @ b - kk) < 0]
            out[i] = len(idx) > 0 and bool(self._hits(a, b - a, idx, 1.0).any())
        return out


def _welded(vertices: np.ndarray) -> np.ndarray:
    """Per vertex, the index of the first vertex at the same position (a lexicographic sort; np.unique
    over rows is ~10x slower)."""
    order = np.lexsort(vertices.T[::-1])
    ordered = vertices[order]
    first = np.concatenate([[True], np.any(ordered[1:] != ordered[:-1], axis=1)])
    group_first = order[np.flatnonzero(first)][np.cumsum(first) - 1]
    out = np.empty(len(vertices), np.int64)
    out[order] = group_first
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product (either side may be one 3-vector); np.cross is several times slower."""
    a, b = np.broadcast_arrays(a, b)
    return np.column_stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]])


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def mesh_solid(name: str, vertices: np.ndarray, triangles: np.ndarray, to_world: np.ndarray) -> MeshSolid:
    """The mesh of a file (file units) placed by its 4x4 ``to_world``."""
    v = np.asarray(vertices, float) @ to_world[:3, :3].T + to_world[:3, 3]
    return MeshSolid(name, v, np.asarray(triangles, np.int64))
