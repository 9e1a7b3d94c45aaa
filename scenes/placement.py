"""Placing the seeded goods of ``[objects.procedural]`` (:mod:`scenes.goods`), and the scene's object list.

Rejection sampling from the scenario's seed: every item draws its sizes (once, from its own child
seed), then tries a yaw of 0 or 90 deg and a footprint position inside the region; a draw is kept
when its footprint keeps ``clearance_m`` to every placed item and ``keep_clear_m`` to the markers,
the staff and the payload's sway range, and none of its solids crosses a sight line (stereo
camera -> marker boards and staff, at both shots; lux meter point -> lamps). Items are named
``<kind>_<k>`` (k from 1 per kind), in placement order, so a seed gives the same names, ids and
poses on every machine.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from scenes.goods import ProceduralGoodsSpec
from scenes.objects import Part, SceneObject, box_object, cylinder_object, explicit_objects, yaw_matrix
from scenes.rig import (camera_pose, marker_geometry, reference_pose, rope_direction, rope_pivot,
                        stereo_crane_poses)
from scenes.scenario import Scenario
from scenes.solids import hits_matrix

#: Seed stream of the placement (a fixed label mixed with the scenario seed).
PLACEMENT_STREAM = 0x0B1EC75


@dataclass(frozen=True)
class PlacementResult:
    """The placed goods, and per kind how many of the requested count did not fit."""

    objects: tuple[SceneObject, ...]
    missing: dict[str, int]


def scene_objects(scn: Scenario) -> tuple[SceneObject, ...]:
    """Every obstacle in scene order: listed boxes, cylinders, meshes, then the seeded goods."""
    return tuple(explicit_objects(scn.objects)) + place_goods(scn).objects


@functools.lru_cache(maxsize=16)
def place_goods(scn: Scenario) -> PlacementResult:
    """The seeded goods of the scenario (cached: the scene builder and the checks both ask)."""
    spec = scn.objects.procedural
    if spec is None:
        return PlacementResult((), {})
    rng = np.random.default_rng([scn.seed, PLACEMENT_STREAM])
    placer = _Placer(scn, spec, rng)
    # Listed boxes and cylinders are there first: the goods keep their clearance to them too.
    listed = [o for o in explicit_objects(scn.objects) if o.solids()]
    if listed:
        placer.footprints = np.array([np.concatenate(_footprint(o)) for o in listed])
    missing = {}
    for kind, make in (("container", _container), ("rack", _rack), ("coil", _coil), ("pallet", _pallet)):
        group = getattr(spec, kind + "s")
        for k in range(1, group.count + 1):
            # The item's sizes come from its own child seed, so both yaws are the same item.
            item_seed = int(rng.integers(2**63))
            variants = [make(kind, k, group, (0.0, 0.0), yaw, np.random.default_rng(item_seed)) for yaw in (0.0, 90.0)]
            if not placer.place(variants):
                missing[kind] = group.count - k + 1
                break
    return PlacementResult(tuple(placer.placed), missing)


class _Placer:
    """Footprints placed so far, keep-out zones and sight lines, and the rejection loop."""

    def __init__(self, scn: Scenario, spec: ProceduralGoodsSpec, rng: np.random.Generator):
        self.spec, self.rng = spec, rng
        self.placed: list[SceneObject] = []
        self.footprints = np.empty((0, 4))   # (x0, y0, x1, y1) of placed items, clearance not included
        self.keep_out = np.array(_keep_out(scn, spec.keep_clear_m)).reshape(-1, 4)
        self.seg_a, self.seg_b = _sight_lines(scn)

    def place(self, variants: list[SceneObject]) -> bool:
        """Try positions for one item (its yaw variants, built at the origin) until one fits."""
        x0, y0, x1, y1 = self.spec.region_m
        c = self.spec.clearance_m
        boxes = [_footprint(v) for v in variants]
        for _ in range(self.spec.max_tries):
            j = int(self.rng.integers(len(variants)))
            lo, hi = boxes[j]
            w, d = hi - lo
            if w > x1 - x0 or d > y1 - y0:
                continue
            xy = np.array([self.rng.uniform(x0, x1 - w), self.rng.uniform(y0, y1 - d)]) - lo
            fp = np.concatenate([lo + xy, hi + xy])
            if _overlaps(fp, self.footprints, c) or _overlaps(fp, self.keep_out, 0.0):
                continue
            obj = _moved(variants[j], xy)
            if hits_matrix(obj.solids(), self.seg_a, self.seg_b).any():
                continue
            self.placed.append(obj)
            self.footprints = np.vstack([self.footprints, fp])
            return True
        return False


def _overlaps(a: np.ndarray, others: np.ndarray, gap: float) -> bool:
    """Does footprint ``a`` come closer than ``gap`` to any of ``others`` (n, 4)?"""
    if len(others) == 0:
        return False
    apart = ((a[2] + gap <= others[:, 0]) | (others[:, 2] + gap <= a[0])
             | (a[3] + gap <= others[:, 1]) | (others[:, 3] + gap <= a[1]))
    return not bool(apart.all())


def _footprint(obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    bounds = [s.aabb_m() for s in obj.solids()]
    return np.min([b[0][:2] for b in bounds], axis=0), np.max([b[1][:2] for b in bounds], axis=0)


def _moved(obj: SceneObject, xy) -> SceneObject:
    T = np.eye(4)
    T[:2, 3] = xy
    parts = tuple(Part(p.shape_id, p.kind, T @ p.to_world, p.path) for p in obj.parts)
    return SceneObject(obj.name, obj.kind, obj.albedo, parts, obj.key, obj.info)


def _keep_out(scn: Scenario, margin_m: float) -> list[np.ndarray]:
    """Footprints (x0, y0, x1, y1) no good may touch: pedestals, staff, the payload's sway range."""
    out = []
    px, py = scn.markers.pedestal_m
    for g in marker_geometry(scn):
        half = np.array([max(px, scn.markers.board_size_m[0]) / 2, max(py, scn.markers.board_size_m[1]) / 2])
        out.append(np.concatenate([g.centre_m[:2] - half - margin_m, g.centre_m[:2] + half + margin_m]))
    st = scn.staff
    half = np.array([st.length_m / 2, st.width_m / 2])
    out.append(np.concatenate([np.asarray(st.centre_m) - half - margin_m, np.asarray(st.centre_m) + half + margin_m]))
    pose = reference_pose(scn)
    reach = scn.rope.length_m + scn.rope.hook_m[2] + scn.rope.payload_m[2]
    swing = reach * math.sin(math.radians(min(60.0, _largest_sway_deg(scn))))
    r = max(scn.rope.payload_m[:2]) / 2 + swing + margin_m
    p = rope_pivot(scn, pose)[:2] + reach * rope_direction(pose.sway_x_deg, pose.sway_y_deg)[:2]
    out.append(np.concatenate([p - r, p + r]))
    return out


def _largest_sway_deg(scn: Scenario) -> float:
    q, r = scn.sway_sequence, scn.rope
    return max(abs(r.sway_x_deg), abs(r.sway_y_deg), math.hypot(q.initial_sway_x_deg, q.initial_sway_y_deg))


@dataclass(frozen=True)
class SightLines:
    """Segments from the stereo camera centre (at each shot) to what it must see: ``start_m``,
    ``end_m`` (n, 3), and per segment the key path of its target (``markers.markers[i]`` or
    ``staff.centre_m``) and the shot (1 or 2)."""

    start_m: np.ndarray
    end_m: np.ndarray
    target: tuple[str, ...]
    shot: tuple[int, ...]


def stereo_sight_lines(scn: Scenario) -> SightLines:
    """Camera -> each board's centre and outer corners, camera -> the staff's ends and middle, at
    both stereo shots: what no solid may cross for the stereo camera to see its targets."""
    w, h = scn.markers.board_size_m
    targets: list[tuple[str, np.ndarray]] = []
    for g in marker_geometry(scn):
        key = f"markers.markers[{g.index - 1}]"
        targets.append((key, g.centre_m))
        targets += [(key, g.centre_m + a * w / 2 * g.u_axis + b * h / 2 * g.v_axis) for a in (-1, 1) for b in (-1, 1)]
    st = scn.staff
    for a in (-1, 0, 1):
        targets.append(("staff.centre_m", np.array([st.centre_m[0] + a * st.length_m / 2, st.centre_m[1],
                                                    st.thickness_m])))
    a_pts, b_pts, keys, shots = [], [], [], []
    for k, cp in enumerate(stereo_crane_poses(scn)):
        c = camera_pose(scn, "stereo_camera", cp).centre_m
        for key, p in targets:
            a_pts.append(c)
            b_pts.append(p)
            keys.append(key)
            shots.append(k + 1)
    return SightLines(np.array(a_pts, float), np.array(b_pts, float), tuple(keys), tuple(shots))


def _sight_lines(scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Segments goods must not cross: the stereo sight lines, and lux meter point -> each lamp."""
    lines = stereo_sight_lines(scn)
    lux = np.asarray(scn.lighting.target_point_m, float)
    lamps = np.array([lamp.position_m for lamp in scn.lighting.lamps], float).reshape(-1, 3)
    return (np.vstack([lines.start_m, np.broadcast_to(lux, lamps.shape)]), np.vstack([lines.end_m, lamps]))


# --- the goods ----------------------------------------------------------------------------------

def _uniform(rng: np.random.Generator, lo_hi) -> float:
    return float(rng.uniform(*lo_hi)) if lo_hi[1] > lo_hi[0] else float(lo_hi[0])


def _container(kind, k, spec, xy, yaw, rng) -> SceneObject:
    return box_object(f"{kind}_{k}", (*xy, 0.0), spec.size_m, yaw, spec.albedo, "objects.procedural.containers",
                      kind=kind)


def _coil(kind, k, spec, xy, yaw, rng) -> SceneObject:
    d, w = _uniform(rng, spec.diameter_m), _uniform(rng, spec.width_m)
    return cylinder_object(f"{kind}_{k}", (*xy, 0.0), d / 2, w, "x", yaw, spec.albedo,
                           "objects.procedural.coils", kind=kind)


def _pallet(kind, k, spec, xy, yaw, rng) -> SceneObject:
    """A pallet and its carton stack: one object, the cartons are its parts ``__load<j>``."""
    name = f"{kind}_{k}"
    pallet = box_object(name, (*xy, 0.0), spec.pallet_m, yaw, spec.pallet_albedo, "objects.procedural.pallets")
    parts = list(pallet.parts)
    n = int(rng.integers(spec.layers[0], spec.layers[1] + 1))
    z = spec.pallet_m[2]
    size_xy = np.asarray(spec.pallet_m[:2]) - 2 * spec.box_inset_m
    for j in range(1, n + 1):
        hgt = _uniform(rng, spec.box_height_m)
        b = box_object(f"{name}__load{j}", (*xy, z), (*size_xy, hgt), yaw, spec.box_albedo, "")
        parts.append(Part(f"obj_{name}__load{j}", "box", b.parts[0].to_world))
        z += hgt
    return SceneObject(name, kind, tuple(spec.pallet_albedo), tuple(parts), "objects.procedural.pallets",
                       {"pallet_m": list(spec.pallet_m), "cartons": n, "height_m": float(z),
                        "carton_albedo": list(spec.box_albedo)})


def _rack(kind, k, spec, xy, yaw, rng) -> SceneObject:
    """Four uprights and ``levels`` decks (the lowest deck one deck pitch above the floor)."""
    name = f"{kind}_{k}"
    L, D, H = spec.size_m
    R = yaw_matrix(yaw)
    u = spec.upright_m
    parts = []
    for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (-1, 1), (1, 1))):
        off = R @ [sx * (L - u) / 2, sy * (D - u) / 2, 0.0]
        b = box_object("x", (xy[0] + off[0], xy[1] + off[1], 0.0), (u, u, H), yaw, spec.albedo, "")
        parts.append(Part(f"obj_{name}" if i == 0 else f"obj_{name}__upright{i}", "box", b.parts[0].to_world))
    pitch = H / spec.levels
    for j in range(1, spec.levels + 1):
        z = j * pitch - spec.deck_m
        b = box_object("x", (*xy, z), (L - 2 * u, D, spec.deck_m), yaw, spec.albedo, "")
        parts.append(Part(f"obj_{name}__deck{j}", "box", b.parts[0].to_world))
    return SceneObject(name, kind, tuple(spec.albedo), tuple(parts), "objects.procedural.racks",
                       {"size_m": list(spec.size_m), "levels": spec.levels, "yaw_deg": yaw})
