"""Obstacles on the hall floor: boxes, cylinders and user meshes, given one by one or placed from the seed.

Scenario section ``[objects]`` (all lists may be empty)::

    [[objects.boxes]]      name, position_m, size_m, yaw_deg, albedo
    [[objects.cylinders]]  name, position_m, radius_m, length_m, axis ("z" upright, "x"/"y" lying), yaw_deg, albedo
    [[objects.meshes]]     name, path (OBJ or PLY, relative to the scenario file), position_m, rotation_deg, scale, albedo
    [objects.procedural]   seeded goods (:mod:`scenes.goods`)

Conventions: ``position_m`` of a box or cylinder is the centre of its footprint's *bottom* (z = 0
stands it on the floor); ``yaw_deg`` turns it about the vertical, counter-clockwise from +x seen
from above (a lying cylinder's axis is along x or y before the yaw). A mesh's vertices are scaled,
rotated (about x, then y, then z, fixed axes) and moved by ``position_m``.

Every object has a unique ``name``; its shapes in the scene are ``obj_<name>`` (a cylinder adds its
end discs ``obj_<name>__cap0/1``), so the truth's object-id channel names the object of each pixel.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from scenes.goods import ProceduralGoodsSpec
from scenes.meshes import vertex_bounds
from scenes.solids import Solid, box_solid, cylinder_solid
from scenes.spec import param

Vec3 = tuple[float, float, float]
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")
MESH_SUFFIXES = (".obj", ".ply")


def _check_name(name: str) -> None:
    if not _NAME.match(name) or "__" in name:
        raise ValueError(f"name {name!r} must start with a letter and hold only letters, digits, '_' and '-' "
                         "(no '__', which the end discs of cylinders use)")


@dataclass(frozen=True, kw_only=True)
class BoxObjectSpec:
    """A box standing on its bottom face."""

    name: str = param(doc="unique object name (truth and scene id obj_<name>)")
    position_m: Vec3 = param(unit="m", doc="centre of the bottom face")
    size_m: Vec3 = param(unit="m", gt=0.0, doc="size along its own x, y, z (before the yaw)")
    yaw_deg: float = param(0.0, unit="deg", range=(-360.0, 360.0), doc="turn about the vertical")
    albedo: Vec3 = param((0.5, 0.5, 0.5), unit="1", range=(0.0, 1.0), doc="linear RGB diffuse reflectance")

    def __post_init__(self):
        _check_name(self.name)


@dataclass(frozen=True, kw_only=True)
class CylinderObjectSpec:
    """A closed cylinder, upright (axis z) or lying on its side (axis x or y, then the yaw)."""

    name: str = param(doc="unique object name")
    position_m: Vec3 = param(unit="m", doc="centre of the footprint's bottom (lowest point's height)")
    radius_m: float = param(unit="m", gt=0.0)
    length_m: float = param(unit="m", gt=0.0, doc="along the axis (a coil's width)")
    axis: Literal["z", "x", "y"] = param("z", doc="z = upright, x or y = lying along that axis before the yaw")
    yaw_deg: float = param(0.0, unit="deg", range=(-360.0, 360.0))
    albedo: Vec3 = param((0.5, 0.5, 0.5), unit="1", range=(0.0, 1.0))

    def __post_init__(self):
        _check_name(self.name)


@dataclass(frozen=True, kw_only=True)
class MeshObjectSpec:
    """A triangle mesh from an OBJ or PLY file (Mitsuba reads it), posed and scaled."""

    name: str = param(doc="unique object name")
    path: str = param(doc="OBJ or PLY file; a relative path is relative to the scenario file")
    position_m: Vec3 = param((0.0, 0.0, 0.0), unit="m", doc="where the mesh's origin goes")
    rotation_deg: Vec3 = param((0.0, 0.0, 0.0), unit="deg", range=(-360.0, 360.0),
                               doc="turns about the fixed x, then y, then z axes")
    scale: Vec3 = param((1.0, 1.0, 1.0), unit="1", gt=0.0, doc="scale along the mesh's own axes (file units to m)")
    albedo: Vec3 = param((0.5, 0.5, 0.5), unit="1", range=(0.0, 1.0))

    def __post_init__(self):
        _check_name(self.name)
        if not self.path.lower().endswith(MESH_SUFFIXES):
            raise ValueError(f"path {self.path!r} must name an .obj or .ply file")


@dataclass(frozen=True, kw_only=True)
class ObjectsSpec:
    """Every obstacle of the scenario: listed boxes, cylinders and meshes, and seeded goods."""

    boxes: tuple[BoxObjectSpec, ...] = param((), doc="boxes standing on the floor (or on each other)")
    cylinders: tuple[CylinderObjectSpec, ...] = param((), doc="upright or lying cylinders")
    meshes: tuple[MeshObjectSpec, ...] = param((), doc="OBJ/PLY meshes, e.g. a user's own hall geometry")
    procedural: ProceduralGoodsSpec | None = param(None, doc="seeded goods (absent: none)")

    def __post_init__(self):
        seen: set[str] = set()
        for o in (*self.boxes, *self.cylinders, *self.meshes):
            if o.name in seen:
                raise ValueError(f"object name {o.name!r} is used twice; names must be unique")
            seen.add(o.name)


@dataclass(frozen=True)
class Part:
    """One scene shape of an object: a closed solid, or a mesh file with its ``to_world``."""

    shape_id: str
    kind: Literal["box", "cylinder", "mesh"]
    to_world: np.ndarray
    path: str = ""

    def solid(self) -> Solid | None:
        return None if self.kind == "mesh" else Solid(self.shape_id, self.kind, self.to_world)


@dataclass(frozen=True)
class SceneObject:
    """An obstacle as the scene builds it: name, kind, albedo, its shapes, and its spec's key path."""

    name: str
    kind: str                 # "box", "cylinder", "mesh", or a procedural kind ("coil", "pallet", ...)
    albedo: Vec3
    parts: tuple[Part, ...]
    key: str                  # e.g. "objects.boxes[2]" or "objects.procedural.coils"
    info: dict = field(default_factory=dict, compare=False)  # sizes for the truth table

    @property
    def shape_ids(self) -> list[str]:
        return [p.shape_id for p in self.parts]

    def solids(self) -> list[Solid]:
        return [s for s in (p.solid() for p in self.parts) if s is not None]


def yaw_matrix(yaw_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_xyz_matrix(rotation_deg) -> np.ndarray:
    """Rotation about fixed x, then y, then z: R = Rz @ Ry @ Rx."""
    rx, ry, rz = (math.radians(a) for a in rotation_deg)
    Rx = np.array([[1, 0, 0], [0, math.cos(rx), -math.sin(rx)], [0, math.sin(rx), math.cos(rx)]])
    Ry = np.array([[math.cos(ry), 0, math.sin(ry)], [0, 1, 0], [-math.sin(ry), 0, math.cos(ry)]])
    return yaw_matrix(math.degrees(rz)) @ Ry @ Rx


def box_object(name: str, position_m, size_m, yaw_deg: float, albedo, key: str, kind: str = "box") -> SceneObject:
    c = np.asarray(position_m, float) + [0.0, 0.0, size_m[2] / 2]
    s = box_solid(f"obj_{name}", c, size_m, yaw_matrix(yaw_deg))
    return SceneObject(name, kind, tuple(albedo), (Part(s.name, "box", s.to_world),), key,
                       {"size_m": list(map(float, size_m)), "yaw_deg": float(yaw_deg)})


def cylinder_object(name: str, position_m, radius_m: float, length_m: float, axis: str, yaw_deg: float,
                    albedo, key: str, kind: str = "cylinder") -> SceneObject:
    R = yaw_matrix(yaw_deg)
    p = np.asarray(position_m, float)
    if axis == "z":
        start, d = p, np.array([0.0, 0.0, 1.0])
    else:
        d = R @ (np.array([1.0, 0.0, 0.0]) if axis == "x" else np.array([0.0, 1.0, 0.0]))
        start = p + [0.0, 0.0, radius_m] - d * length_m / 2
    s = cylinder_solid(f"obj_{name}", start, d, length_m, radius_m)
    return SceneObject(name, kind, tuple(albedo), (Part(s.name, "cylinder", s.to_world),), key,
                       {"radius_m": float(radius_m), "length_m": float(length_m),
                        "axis_direction": d.tolist(), "axis_start_m": np.asarray(start).tolist()})


def mesh_to_world(spec: MeshObjectSpec) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = euler_xyz_matrix(spec.rotation_deg) @ np.diag(spec.scale)
    M[:3, 3] = spec.position_m
    return M


def explicit_objects(objects) -> list[SceneObject]:
    """The objects listed one by one in the scenario, in file order: boxes, cylinders, meshes."""
    out = [box_object(b.name, b.position_m, b.size_m, b.yaw_deg, b.albedo, f"objects.boxes[{i}]")
           for i, b in enumerate(objects.boxes)]
    out += [cylinder_object(c.name, c.position_m, c.radius_m, c.length_m, c.axis, c.yaw_deg, c.albedo,
                            f"objects.cylinders[{i}]") for i, c in enumerate(objects.cylinders)]
    out += [SceneObject(m.name, "mesh", m.albedo, (Part(f"obj_{m.name}", "mesh", mesh_to_world(m), m.path),),
                        f"objects.meshes[{i}]", {"path": m.path}) for i, m in enumerate(objects.meshes)]
    return out


def mesh_bounds_m(part: Part) -> tuple[np.ndarray, np.ndarray]:
    """World bounding box of a mesh part (its file's vertex bounds through ``to_world``)."""
    lo, hi = vertex_bounds(part.path)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    w = corners @ part.to_world[:3, :3].T + part.to_world[:3, 3]
    return w.min(axis=0), w.max(axis=0)


def part_bounds_m(part: Part) -> tuple[np.ndarray, np.ndarray]:
    return mesh_bounds_m(part) if part.kind == "mesh" else part.solid().aabb_m()
