"""The crane hall as a Mitsuba scene dict: shell, runway, bridge, trolley, markers, staff, rope.

Every dimension comes from the :class:`~scenes.scenario.Scenario`; the only constants here are
texture resolutions and the small gaps that keep coplanar faces apart. Each shape gets an explicit
name (its Mitsuba id); :data:`OBJECT_NAMES` order is the object-id table of the truth pass.
"""
from __future__ import annotations

import numpy as np

from scenes import haze, lighting, textures
from scenes.camera import mitsuba_sensor
from scenes.geometry import box, cylinder_to_world, diffuse, rectangle, rot_down_to, scale, translate
from scenes.placement import scene_objects
from scenes.rig import (CranePose, camera_pose, camera_spec, marker_geometry, rope_direction, rope_length,
                        rope_pivot, trolley_bottom_centre)
from scenes.scenario import Scenario

_GAP_M = 0.002  # keeps a board or the staff face off the surface below it


def _bitmap(data, *, nearest=False, to_uv=None) -> dict:
    t = {"type": "bitmap", "data": data, "filter_type": "nearest" if nearest else "bilinear"}
    if to_uv is not None:
        t["to_uv"] = to_uv
    return t


def _textured(data, **kw) -> dict:
    return diffuse(_bitmap(data, **kw))


def _ref(name: str) -> dict:
    return {"type": "ref", "id": name}


def materials(scn: Scenario) -> dict:
    """The scene's BSDFs, each defined once and referenced by name.

    Shared instances matter for speed: every distinct BSDF is one more target of the renderer's
    virtual calls (measured: separate copies per shape cost about 40 % of the frame time).
    """
    h, c, mb = scn.hall, scn.crane, scn.markers
    seed, k = h.texture_seed, h.texture_contrast
    sx, sy, sz = h.size_m
    n_bands = max(1, round(scn.staff.length_m / scn.staff.graduation_m))
    return {
        # One floor tile per metre: ~1 mm texels, finer than a pixel's footprint on the floor.
        "mat_floor": _textured(textures.concrete(seed, albedo=h.floor_albedo, contrast=k), to_uv=scale([sx, sy, 1.0])),
        "mat_wall": _textured(textures.paint(seed + 1, colour=h.wall_albedo, contrast=k), to_uv=scale([4.0, 2.0, 1.0])),
        "mat_ceiling": diffuse(h.ceiling_albedo),
        "mat_steel": _textured(textures.paint(seed + 2, colour=c.steel_albedo, contrast=k)),
        "mat_board": _textured(textures.checkerboard(mb.squares, mb.margin_squares, black=mb.black_albedo,
                                                     white=mb.white_albedo), nearest=True),
        "mat_pedestal": _textured(textures.paint(seed + 3, colour=(0.25, 0.27, 0.3), contrast=k)),
        "mat_staff": _textured(textures.staff_bands(n_bands, black=0.05, white=0.85), nearest=True),
        "mat_staff_body": diffuse(0.7),
        "mat_rope": diffuse(scn.rope.albedo),
        "mat_hook": diffuse(0.5),
        "mat_payload": diffuse(scn.rope.payload_albedo),
    }


def hall_shapes(scn: Scenario) -> dict:
    """Floor, ceiling and the four walls, facing inward."""
    sx, sy, sz = scn.hall.size_m
    wall = _ref("mat_wall")
    return {
        "floor": rectangle([sx / 2, sy / 2, 0.0], (sx, sy), [0, 0, 1], _ref("mat_floor"), u_axis=[1, 0, 0]),
        "ceiling": rectangle([sx / 2, sy / 2, sz], (sx, sy), [0, 0, -1], _ref("mat_ceiling"), u_axis=[1, 0, 0]),
        "wall_x0": rectangle([0.0, sy / 2, sz / 2], (sy, sz), [1, 0, 0], wall, u_axis=[0, 1, 0]),
        "wall_x1": rectangle([sx, sy / 2, sz / 2], (sy, sz), [-1, 0, 0], wall, u_axis=[0, 1, 0]),
        "wall_y0": rectangle([sx / 2, 0.0, sz / 2], (sx, sz), [0, 1, 0], wall, u_axis=[1, 0, 0]),
        "wall_y1": rectangle([sx / 2, sy, sz / 2], (sx, sz), [0, -1, 0], wall, u_axis=[1, 0, 0]),
    }


def crane_shapes(scn: Scenario, pose: CranePose) -> dict:
    """Runway beams (along y), the two bridge girders (along x) and the trolley on them."""
    sx, sy, _ = scn.hall.size_m
    c = scn.crane
    steel = _ref("mat_steel")
    bw, bh = c.runway_beam_m
    gw, gh = c.girder_m
    out = {}
    for i, x in enumerate((c.runway_inset_m, sx - c.runway_inset_m)):
        out[f"runway_{i}"] = box([x, sy / 2, c.runway_height_m - bh / 2], [bw, sy, bh], steel)
    span = sx - 2 * c.runway_inset_m + bw
    for i, dy in enumerate((-c.girder_spacing_m / 2, c.girder_spacing_m / 2)):
        out[f"girder_{i}"] = box([sx / 2, pose.bridge_y_m + dy, c.runway_height_m + gh / 2], [span, gw, gh], steel)
    tb = trolley_bottom_centre(scn, pose)
    out["trolley"] = box(tb + [0, 0, c.trolley_size_m[2] / 2], c.trolley_size_m, steel)
    return out


def marker_shapes(scn: Scenario) -> dict:
    mb = scn.markers
    board, ped = _ref("mat_board"), _ref("mat_pedestal")
    w, h = mb.board_size_m
    out = {}
    for g in marker_geometry(scn):
        out[f"marker_{g.index}"] = rectangle(g.centre_m, (w, h), g.normal, board, u_axis=g.u_axis)
        top = g.centre_m[2] - _GAP_M
        px, py = mb.pedestal_m
        out[f"pedestal_{g.index}"] = box([g.centre_m[0], g.centre_m[1], top / 2], [px, py, top], ped)
    return out


def staff_shapes(scn: Scenario) -> dict:
    st = scn.staff
    n = max(1, round(st.length_m / st.graduation_m))
    length = n * st.graduation_m  # a whole number of bands, so every band is exactly one graduation
    x, y = st.centre_m
    return {
        "staff": rectangle([x, y, st.thickness_m + _GAP_M], (length, st.width_m), [0, 0, 1], _ref("mat_staff"), u_axis=[1, 0, 0]),
        "staff_body": box([x, y, st.thickness_m / 2], [length, st.width_m, st.thickness_m], _ref("mat_staff_body")),
    }


def rope_transforms(scn: Scenario, pose: CranePose) -> dict[str, np.ndarray]:
    """``to_world`` of the rope, hook and payload for a crane pose (what a sequence updates)."""
    r = scn.rope
    p = rope_pivot(scn, pose)
    d = rope_direction(pose.sway_x_deg, pose.sway_y_deg)
    L = rope_length(scn, pose)
    R = rot_down_to(d)
    hook_c = p + d * (L + r.hook_m[2] / 2)
    pay_c = p + d * (L + r.hook_m[2] + r.payload_m[2] / 2)

    def boxm(c, size):
        M = translate(c)
        M[:3, :3] = R @ np.diag(np.asarray(size) / 2)
        return M

    return {"rope": cylinder_to_world(p, d, L, r.diameter_m / 2),
            "hook": boxm(hook_c, r.hook_m), "payload": boxm(pay_c, r.payload_m)}


def rope_shapes(scn: Scenario, pose: CranePose) -> dict:
    M = rope_transforms(scn, pose)
    return {"rope": {"type": "cylinder", "to_world": M["rope"], "bsdf": _ref("mat_rope")},
            "hook": {"type": "cube", "to_world": M["hook"], "bsdf": _ref("mat_hook")},
            "payload": {"type": "cube", "to_world": M["payload"], "bsdf": _ref("mat_payload")}}


def _albedo_key(albedo) -> str:
    return "mat_obj_" + "_".join(f"{float(a):.6g}".replace(".", "p").replace("-", "m") for a in albedo)


def object_materials(scn: Scenario) -> dict:
    """One diffuse BSDF per distinct object albedo (shared: see :func:`materials`)."""
    out = {}
    for o in scene_objects(scn):
        for alb in (o.albedo, *([o.info["carton_albedo"]] if "carton_albedo" in o.info else [])):
            out.setdefault(_albedo_key(alb), diffuse(alb))
    return out


def _cap(M: np.ndarray, z: float, flip: bool) -> np.ndarray:
    """An end disc of a unit cylinder (``M``) at local height z; normal out of the cylinder."""
    return M @ translate([0.0, 0.0, z]) @ (np.diag([1.0, -1.0, -1.0, 1.0]) if flip else np.eye(4))


def object_shapes(scn: Scenario) -> dict:
    """Every obstacle's shapes: ``obj_<name>`` (+ ``__cap0/1`` end discs, ``__<part>`` parts)."""
    out = {}
    for o in scene_objects(scn):
        for part in o.parts:
            alb = o.info["carton_albedo"] if "__load" in part.shape_id else o.albedo
            bsdf = _ref(_albedo_key(alb))
            if part.kind == "box":
                out[part.shape_id] = {"type": "cube", "to_world": part.to_world, "bsdf": bsdf}
            elif part.kind == "cylinder":
                out[part.shape_id] = {"type": "cylinder", "to_world": part.to_world, "bsdf": bsdf}
                out[part.shape_id + "__cap0"] = {"type": "disk", "to_world": _cap(part.to_world, 0.0, True), "bsdf": bsdf}
                out[part.shape_id + "__cap1"] = {"type": "disk", "to_world": _cap(part.to_world, 1.0, False), "bsdf": bsdf}
            else:
                kind = "obj" if part.path.lower().endswith(".obj") else "ply"
                out[part.shape_id] = {"type": kind, "filename": part.path, "to_world": part.to_world, "bsdf": bsdf}
    return out


def object_table(scn: Scenario, shape_names: list[str]) -> list[dict]:
    """The truth's table of obstacles: name, kind, key path, sizes and the object ids of its shapes
    (``shape_names`` is the scene's object-id table, id = index + 1)."""
    index = {n: i + 1 for i, n in enumerate(shape_names)}
    rows = []
    for o in scene_objects(scn):
        ids = [index[k] for k in shape_names if k == o.shape_ids[0] or k.startswith(f"obj_{o.name}__")]
        rows.append({"name": o.name, "kind": o.kind, "key": o.key, "object_ids": ids, **o.info})
    return rows


def object_names(scn: Scenario) -> list[str]:
    """The object-id table: id = index + 1 (0 = nothing hit)."""
    return list(_shapes(scn, CranePose(scn.crane.trolley_x_m, scn.crane.bridge_y_m)))


def _shapes(scn: Scenario, pose: CranePose) -> dict:
    shapes = {}
    shapes.update(hall_shapes(scn))
    shapes.update(crane_shapes(scn, pose))
    shapes.update(marker_shapes(scn))
    shapes.update(staff_shapes(scn))
    shapes.update(rope_shapes(scn, pose))
    shapes.update(object_shapes(scn))  # last: the built-in shapes keep their ids
    return shapes


def hall_box_m(scn: Scenario) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(lo, hi) corners of the hall's inside [m]: the box a plume grid fills."""
    return (0.0, 0.0, 0.0), tuple(float(c) for c in scn.hall.size_m)


def scene_dict(scn: Scenario, pose: CranePose) -> dict:
    """The whole scene with both cameras (sensor 0: stereo camera, 1: sway camera)."""
    d = {"type": "scene",
         "integrator": {"type": "path", "max_depth": scn.render.max_depth}}
    for which in ("stereo_camera", "sway_camera"):
        d[which] = mitsuba_sensor(camera_spec(scn, which), camera_pose(scn, which, pose), spp=scn.render.spp)
    d.update(materials(scn))
    d.update(object_materials(scn))
    d.update(_shapes(scn, pose))
    # Lamps at their rated output and time-average flicker; the renderer applies the target
    # illuminance scale and each exposure window's flicker by parameter updates.
    d.update(lighting.emitters(scn.lighting))
    if scn.haze.enabled:
        d = haze.add_haze(d, scn.haze, max_depth=max(scn.render.max_depth, haze.DEFAULT_MAX_DEPTH),
                          bounds_m=hall_box_m(scn))
    return d


def moving_transforms(scn: Scenario, pose: CranePose) -> dict[str, np.ndarray]:
    """``to_world`` of every shape that moves with the crane: girders, trolley, rope, hook, payload."""
    crane = crane_shapes(scn, pose)
    out = {k: v["to_world"] for k, v in crane.items() if k.startswith(("girder_", "trolley"))}
    out.update(rope_transforms(scn, pose))
    return out
