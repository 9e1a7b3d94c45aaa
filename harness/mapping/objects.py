"""Test objects on the floor, injected into the hall's scene dict (TEST-ONLY, see below).

The scenes package gets its own obstacle section (boxes, cylinders, meshes) on another branch; until
that lands, a mapping run can place a few plain objects here: each becomes one Mitsuba shape with an
explicit id (``obj_<index>``) added to the scene dict before it is loaded, with the analytic truth
(footprint, top height) beside it. On merge, switch :func:`shapes` to the scenes' obstacle section.

Shapes (crane frame, metres, resting on the floor z = 0):

* ``box``: centre (x, y), size (sx, sy, sz), ``yaw_deg`` about z;
* ``cylinder``: lying along crane x or y (``axis``), centre (x, y), ``radius_m``, ``length_m``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.errors import HarnessError
from scenes import textures
from scenes.geometry import box, diffuse, rotation, scale, translate

#: Material of every test object: a concrete-like texture (the matcher needs texture on the tops).
MATERIAL_ID = "mat_test_object"
KINDS = ("box", "cylinder")


@dataclass(frozen=True)
class FloorObject:
    """One test object (module docstring); ``size_m`` is (sx, sy, sz) for a box, ignored for a cylinder."""

    kind: str
    centre_m: tuple[float, float]
    size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    radius_m: float = 0.0
    length_m: float = 0.0
    axis: str = "x"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise HarnessError(f"floor object kind {self.kind!r} unknown; valid: {', '.join(KINDS)}")
        if self.kind == "box" and not min(self.size_m) > 0:
            raise HarnessError(f"box size_m must be positive on every axis, got {self.size_m!r}")
        if self.kind == "cylinder" and not (self.radius_m > 0 and self.length_m > 0 and self.axis in ("x", "y")):
            raise HarnessError(f"cylinder needs radius_m > 0, length_m > 0 and axis 'x' or 'y', got "
                               f"{self.radius_m!r}, {self.length_m!r}, {self.axis!r}")

    @property
    def top_m(self) -> float:
        return self.size_m[2] if self.kind == "box" else 2 * self.radius_m

    @property
    def footprint_m(self) -> tuple[float, float]:
        """Axis-aligned footprint extent (along x, y) [m] (a yawed box: its bounding box)."""
        if self.kind == "cylinder":
            return ((self.length_m, 2 * self.radius_m) if self.axis == "x" else (2 * self.radius_m, self.length_m))
        c, s = abs(math.cos(math.radians(self.yaw_deg))), abs(math.sin(math.radians(self.yaw_deg)))
        return (c * self.size_m[0] + s * self.size_m[1], s * self.size_m[0] + c * self.size_m[1])

    @property
    def width_m(self) -> float:
        """The smaller horizontal extent of the object itself [m] (its size class)."""
        return min(self.size_m[:2]) if self.kind == "box" else min(2 * self.radius_m, self.length_m)


def from_mapping(rows: list[dict]) -> list[FloorObject]:
    """Objects from TOML rows (``[[map.objects]]``: kind, centre_m, size_m, yaw_deg, radius_m, length_m, axis)."""
    out = []
    for i, r in enumerate(rows):
        unknown = sorted(set(r) - set(FloorObject.__dataclass_fields__))
        if unknown:
            raise HarnessError(f"map.objects[{i}]: unknown keys {unknown}; known: {sorted(FloorObject.__dataclass_fields__)}")
        kw = {k: tuple(v) if isinstance(v, list) else v for k, v in r.items()}
        out.append(FloorObject(**kw))
    return out


def shapes(objects: list[FloorObject], *, texture_seed: int = 11) -> dict:
    """Mitsuba shape dicts (``obj_<index>``, 1-based) and their one shared material."""
    if not objects:
        return {}
    d = {MATERIAL_ID: diffuse({"type": "bitmap", "data": textures.concrete(texture_seed, albedo=0.45, contrast=0.5,
                                                                            size=256),
                               "filter_type": "bilinear"})}
    for i, o in enumerate(objects, start=1):
        x, y = o.centre_m
        ref = {"type": "ref", "id": MATERIAL_ID}
        if o.kind == "box":
            a = math.radians(o.yaw_deg)
            R = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
            d[f"obj_{i}"] = box([x, y, o.size_m[2] / 2], o.size_m, ref, R3=R)
        else:
            # Mitsuba's cylinder runs along local +z from 0 to 1 with radius 1
            R = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]]) if o.axis == "x" else np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]])
            half = np.array([-o.length_m / 2, 0, 0]) if o.axis == "x" else np.array([0, -o.length_m / 2, 0])
            M = translate(np.array([x, y, o.radius_m]) + half) @ rotation(R) @ scale([o.radius_m, o.radius_m, o.length_m])
            d[f"obj_{i}"] = {"type": "cylinder", "to_world": M, "bsdf": ref}
    return d
