"""Solid primitives in crane-world metres, as Mitsuba places them, with exact point and segment tests.

A solid is its 4x4 ``to_world`` applied to a unit primitive (the conventions of
:mod:`scenes.geometry`): a ``box`` is Mitsuba's cube [-1, 1]^3, a ``cylinder`` its cylinder from
(0, 0, 0) to (0, 0, 1) with radius 1 (the hall closes it with two end discs). Tests run in the
primitive's own frame through the inverse transform, so they are exact for any rotation and any
positive (also non-uniform) scale: the same numbers the renderer traces.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

_UNIT_BOX_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
_UNIT_CYL_BOX = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (0, 1)], float)


@dataclass(frozen=True, eq=False)
class Solid:
    """One closed primitive: a named box or cylinder with its ``to_world``."""

    name: str
    kind: Literal["box", "cylinder"]
    to_world: np.ndarray  # 4x4

    @functools.cached_property
    def world_to_local(self) -> np.ndarray:
        return np.linalg.inv(self.to_world)

    def _local(self, points_m) -> np.ndarray:
        inv = self.world_to_local
        P = np.asarray(points_m, float)
        return P @ inv[:3, :3].T + inv[:3, 3]

    def contains(self, points_m, *, margin: float = 0.0) -> np.ndarray:
        """Whether each point lies inside (strictly, by ``margin`` in unit-primitive coordinates)."""
        q = self._local(np.atleast_2d(points_m))
        if self.kind == "box":
            return np.all(np.abs(q) < 1.0 - margin, axis=-1)
        r2 = q[:, 0] ** 2 + q[:, 1] ** 2
        return (r2 < (1.0 - margin) ** 2) & (q[:, 2] > margin) & (q[:, 2] < 1.0 - margin)

    def aabb_m(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo, hi) in world coordinates (exact for boxes; a cylinder's bounding box)."""
        c = _UNIT_BOX_CORNERS if self.kind == "box" else _UNIT_CYL_BOX
        w = c @ self.to_world[:3, :3].T + self.to_world[:3, 3]
        return w.min(axis=0), w.max(axis=0)

    def segment_hits(self, start_m, end_m) -> np.ndarray:
        """For segments (N, 3) -> (N, 3): does the open segment pass through the solid?

        Touching the surface at an end point (a board lying on a box, a camera on a bracket) does
        not count: the parameter interval is shrunk by 1e-9 at both ends.
        """
        return hits_matrix([self], start_m, end_m)[0]


def contains_matrix(solids: list[Solid], points_m) -> np.ndarray:
    """(S, N) bool: is point n strictly inside solid s (batched :meth:`Solid.contains`)."""
    P = np.atleast_2d(np.asarray(points_m, float))
    out = np.zeros((len(solids), len(P)), bool)
    for kind in ("box", "cylinder"):
        idx = [i for i, s in enumerate(solids) if s.kind == kind]
        if not idx:
            continue
        inv = np.stack([solids[i].world_to_local for i in idx])
        q = np.einsum("gij,nj->gni", inv[:, :3, :3], P) + inv[:, None, :3, 3]
        if kind == "box":
            out[idx] = np.all(np.abs(q) < 1.0, axis=-1)
        else:
            out[idx] = (q[..., 0] ** 2 + q[..., 1] ** 2 < 1.0) & (q[..., 2] > 0.0) & (q[..., 2] < 1.0)
    return out


def hits_matrix(solids: list[Solid], start_m, end_m) -> np.ndarray:
    """(S, N) bool: does segment n pass through solid s (see :meth:`Solid.segment_hits`); one
    batched pass per primitive kind, so hundreds of solids against dozens of segments stay cheap."""
    A, B = np.atleast_2d(np.asarray(start_m, float)), np.atleast_2d(np.asarray(end_m, float))
    out = np.zeros((len(solids), len(A)), bool)
    for kind, interval in (("box", _box_interval), ("cylinder", _cylinder_interval)):
        idx = [i for i, s in enumerate(solids) if s.kind == kind]
        if not idx:
            continue
        inv = np.stack([solids[i].world_to_local for i in idx])
        a = np.einsum("gij,nj->gni", inv[:, :3, :3], A) + inv[:, None, :3, 3]
        b = np.einsum("gij,nj->gni", inv[:, :3, :3], B) + inv[:, None, :3, 3]
        lo, hi = interval(a, b - a)
        out[idx] = np.maximum(lo, 1e-9) < np.minimum(hi, 1.0 - 1e-9)
    return out


def _box_interval(a: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slab test: the parameter interval of a + t d inside [-1, 1]^3 (empty: lo >= hi)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-1.0 - a) / d, (1.0 - a) / d
    parallel = d == 0
    inside = np.abs(a) < 1.0
    # A segment parallel to a slab is inside it for every t, or for none.
    lo = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return lo.max(axis=-1), hi.min(axis=-1)


def _cylinder_interval(a: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The parameter interval of a + t d inside the unit cylinder (radius 1, 0 <= z <= 1)."""
    A = d[..., 0] ** 2 + d[..., 1] ** 2
    B = 2 * (a[..., 0] * d[..., 0] + a[..., 1] * d[..., 1])
    C = a[..., 0] ** 2 + a[..., 1] ** 2 - 1.0
    disc = B * B - 4 * A * C
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.sqrt(np.maximum(disc, 0.0))
        r_lo, r_hi = (-B - s) / (2 * A), (-B + s) / (2 * A)
        z1, z2 = (0.0 - a[..., 2]) / d[..., 2], (1.0 - a[..., 2]) / d[..., 2]
    axial = A == 0  # parallel to the axis: inside the radius for all t, or never
    r_lo = np.where(axial, np.where(C < 0, -np.inf, np.inf), np.where(disc < 0, np.inf, r_lo))
    r_hi = np.where(axial, np.where(C < 0, np.inf, -np.inf), np.where(disc < 0, -np.inf, r_hi))
    flat = d[..., 2] == 0
    z_in = (a[..., 2] > 0) & (a[..., 2] < 1)
    z_lo = np.where(flat, np.where(z_in, -np.inf, np.inf), np.minimum(z1, z2))
    z_hi = np.where(flat, np.where(z_in, np.inf, -np.inf), np.maximum(z1, z2))
    return np.maximum(r_lo, z_lo), np.minimum(r_hi, z_hi)


def box_solid(name: str, centre_m, size_m, R3=None) -> Solid:
    M = np.eye(4)
    M[:3, :3] = (np.eye(3) if R3 is None else np.asarray(R3, float)) @ np.diag(np.asarray(size_m, float) / 2)
    M[:3, 3] = centre_m
    return Solid(name, "box", M)


def cylinder_solid(name: str, start_m, axis, length_m: float, radius_m: float) -> Solid:
    """A cylinder from ``start_m`` along unit ``axis`` for ``length_m``, of ``radius_m``."""
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    # x = ref x z with ref = +z (or +x for a near-vertical axis), y = z x x; written out: np.cross
    # costs ~40 us a call, which 200 goods with two yaw variants each would feel.
    if abs(z[2]) < 0.9:
        x = np.array([-z[1], z[0], 0.0])
    else:
        x = np.array([0.0, -z[2], z[1]])
    x /= math.sqrt(x @ x)
    y = np.array([z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]])
    M = np.eye(4)
    M[:3, :3] = np.column_stack([x * radius_m, y * radius_m, z * length_m])
    M[:3, 3] = start_m
    return Solid(name, "cylinder", M)
