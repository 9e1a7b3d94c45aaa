"""Is the scenario physically possible? Checks run on the validated scenario before anything renders.

Each check returns problems in the style of :mod:`scenes.spec` (``key.path: what is wrong; what
is expected``), and :func:`feasibility_problems` collects all of them, so a user sees every problem
of a file at once (``ScenarioError``, exit 2, nothing written). What is checked:

* camera frames: ``forward`` and ``image_down`` non-zero and perpendicular;
* cameras (stereo at both shots, sway) inside the hall and outside every solid: runway, girders,
  trolley, pedestals, staff, hook, payload, boxes, cylinders and closed meshes
  (:mod:`scenes.mesh_solid`: an open mesh has no inside);
* sight lines: no object (listed, seeded or mesh) between the stereo camera and a marker board's
  centre and corners or the staff, at either shot; none between the sway camera and the rope
  where the rope is in its image;
* markers: target pixel inside the image, every inner corner inside both stereo views, the board
  above the floor and inside the hall; the staff inside the hall;
* rope: hook and payload above the floor at the longest rope and the largest sway of the still
  pose and the sway sequence;
* objects: inside the hall; mesh files readable; seeded goods all placed; names unique;
* stereo: every marker's and the staff's disparity inside the matcher's search ``[0, N)``;
* lighting: the lux meter's point is lit by every lamp whose beam reaches it (no solid or mesh shadows it);
* the 2-axis rig (when on): illuminator inside the retro lobe and beam, target inside the image.
"""
from __future__ import annotations

import math

import numpy as np

from scenes import downlook, hall
from scenes.camera import CameraSpec, project
from scenes.constants import STANDARD_GRAVITY_M_S2
from scenes.geometry import rot_down_to
from scenes.mesh_solid import MeshSolid, mesh_solid
from scenes.meshes import MeshFileError, read_mesh
from scenes.objects import part_bounds_m
from scenes.pendulum import simulate_pendulum
from scenes.placement import place_goods, scene_objects, stereo_sight_lines
from scenes.rig import (CranePose, camera_pose, camera_spec, marker_geometry, marker_target_px, reference_pose,
                        rope_direction, rope_pivot, stereo_crane_poses, sway_pendulum_spec)
from scenes.scenario import MOUNTED_CAMERAS, Scenario
from scenes.solids import Solid, contains_matrix, hits_matrix

#: |cos| between forward and image_down above which the frame counts as not perpendicular.
PERPENDICULAR_TOL = 1e-6
#: Distance [m] a surface may poke through the hall's shell (float noise of the builders).
SHELL_TOL_M = 1e-9
#: Samples of the sway sequence's pendulum where crane moves drive it (a free sway is analytic).
SWAY_SAMPLES = 400
#: Sway poses (evenly spread over the still pose and the sequence's) whose rope the sway camera
#: must see unobstructed, and points checked at each along the part of the rope in its image.
ROPE_VIEW_POSES = 9
ROPE_VIEW_POINTS = 8


def feasibility_problems(scn: Scenario) -> list[str]:
    """Every reason ``scn`` cannot be rendered as a physical scene (empty: feasible)."""
    problems = camera_frame_problems(scn)
    if problems:  # poses are undefined: the other checks need them
        return problems
    solids, objects = _solids(scn)
    meshes = _mesh_solids(objects)
    problems += camera_problems(scn, solids, meshes)
    problems += marker_problems(scn)
    problems += sight_problems(scn, objects, meshes)
    problems += staff_problems(scn)
    problems += rope_problems(scn)
    problems += object_problems(scn, objects)
    problems += disparity_problems(scn)
    problems += lux_point_problems(scn, solids, meshes)
    problems += downlook_problems(scn)
    return problems


def downlook_problems(scn: Scenario) -> list[str]:
    """The 2-axis rig at the still pose and the sway sequence's extremes (:func:`scenes.downlook.rig_problems`)."""
    if not scn.downlook.enabled:
        return []
    poses = [(rope_direction(p.sway_x_deg, p.sway_y_deg), scn.rope.length_m if p.rope_length_m is None
              else p.rope_length_m) for p in _sway_poses(scn)]
    return downlook.rig_problems(scn.downlook, rope_pivot(scn, reference_pose(scn)), poses)


def camera_frame_problems(scn: Scenario) -> list[str]:
    out = []
    for which in MOUNTED_CAMERAS:
        cam = getattr(scn, which)
        f, d = np.asarray(cam.forward, float), np.asarray(cam.image_down, float)
        nf, nd = np.linalg.norm(f), np.linalg.norm(d)
        if not nf > 0:
            out.append(f"{which}.forward: {list(cam.forward)} is zero; expected the optical axis direction")
        if not nd > 0:
            out.append(f"{which}.image_down: {list(cam.image_down)} is zero; expected the image's down direction")
        if nf > 0 and nd > 0 and abs(f @ d) / (nf * nd) > PERPENDICULAR_TOL:
            ang = math.degrees(math.acos(np.clip(f @ d / (nf * nd), -1, 1)))
            out.append(f"{which}.image_down: {list(cam.image_down)} is at {ang:.4g} deg to forward "
                       f"{list(cam.forward)}; expected perpendicular (for a tilted mount keep them "
                       "perpendicular and set tilt_deg)")
    return out


def _solids(scn: Scenario) -> tuple[list[Solid], tuple]:
    """The closed solids of the reference pose (crane, pedestals, staff, hook, payload, objects)."""
    pose = reference_pose(scn)
    shapes = {**hall.crane_shapes(scn, pose), **hall.marker_shapes(scn), **hall.staff_shapes(scn)}
    solids = [Solid(k, "box", v["to_world"]) for k, v in shapes.items() if v["type"] == "cube"]
    M = hall.rope_transforms(scn, pose)
    solids += [Solid("hook", "box", M["hook"]), Solid("payload", "box", M["payload"])]
    objects = scene_objects(scn)
    for o in objects:
        solids += o.solids()
    return solids, objects


def _mesh_solids(objects) -> list[MeshSolid]:
    """The mesh parts of the objects in world metres (unreadable files are left to :func:`object_problems`)."""
    out = []
    for o in objects:
        for part in o.parts:
            if part.kind == "mesh":
                try:
                    m = read_mesh(part.path)
                except MeshFileError:
                    continue
                out.append(mesh_solid(part.shape_id, m.vertices, m.triangles, part.to_world))
    return out


def _inside_hall(scn: Scenario, lo, hi) -> bool:
    size = np.asarray(scn.hall.size_m)
    return bool(np.all(np.asarray(lo) >= -SHELL_TOL_M) and np.all(np.asarray(hi) <= size + SHELL_TOL_M))


def _fmt(v) -> str:
    return "(" + ", ".join(f"{float(x):.4g}" for x in v) + ")"


#: Solids that move with the crane, so with the cameras: checked against the reference pose only.
_MOVING = ("girder_", "trolley", "hook", "payload")


def camera_problems(scn: Scenario, solids: list[Solid], meshes: list[MeshSolid] = ()) -> list[str]:
    out = []
    ref = reference_pose(scn)
    places = [("stereo_camera", f"stereo shot {k + 1}", cp) for k, cp in enumerate(stereo_crane_poses(scn))]
    places.append(("sway_camera", "reference pose", ref))
    for which, when, cp in places:
        c = camera_pose(scn, which, cp).centre_m
        c_ref = camera_pose(scn, which, ref).centre_m
        if not _inside_hall(scn, c, c):
            out.append(f"{which}.offset_m: the camera centre {_fmt(c)} ({when}) lies outside the hall "
                       f"{_fmt(scn.hall.size_m)}")
        inside_now, inside_ref = contains_matrix(solids, [c, c_ref]).T
        inside = [s.name.removeprefix("obj_") for s, a, b in zip(solids, inside_now, inside_ref)
                  if (b if s.name.startswith(_MOVING) else a)]
        inside += [m.name.removeprefix("obj_") for m in meshes if m.contains(c)[0]]
        if inside:
            out.append(f"{which}.offset_m: the camera centre {_fmt(c)} ({when}) lies inside {', '.join(inside)}; "
                       "a camera must sit outside every solid")
    return out


def _board_corners_m(g, size_m) -> np.ndarray:
    w, h = size_m
    return np.array([g.centre_m + a * w / 2 * g.u_axis + b * h / 2 * g.v_axis for a in (-1, 1) for b in (-1, 1)])


def _outside_view(spec: CameraSpec, pose, points_m) -> np.ndarray | None:
    """The points' pixels if any of them leaves the image (or lies behind the camera), else None."""
    uv = project(spec, pose, points_m)
    inside = (pose.to_camera(points_m)[:, 2] > 0) & np.all(uv >= 0, axis=1) \
        & (uv[:, 0] < spec.width_px) & (uv[:, 1] < spec.height_px)
    return None if inside.all() else uv


def marker_problems(scn: Scenario) -> list[str]:
    out = []
    full = scn.stereo_camera.camera
    ref_pose = camera_pose(scn, "stereo_camera", reference_pose(scn))
    spec = camera_spec(scn, "stereo_camera")
    shots = [camera_pose(scn, "stereo_camera", cp) for cp in stereo_crane_poses(scn)]
    for g, m in zip(marker_geometry(scn), scn.markers.markers):
        key = f"markers.markers[{g.index - 1}]"
        if ref_pose.to_camera(g.centre_m)[2] <= 0:
            out.append(f"{key}.centre_m: {_fmt(g.centre_m)} lies behind the stereo camera")
            continue
        u, v = marker_target_px(m, full, ref_pose)
        given = next(k for k in ("image_target_px", "image_target_frac", "centre_m") if getattr(m, k) is not None)
        if not (0 <= u < full.width_px and 0 <= v < full.height_px):
            out.append(f"{key}.{given}: the board centre maps to pixel ({u:.1f}, {v:.1f}), outside the "
                       f"{full.width_px}x{full.height_px} image")
        for k, pose in enumerate(shots):
            uv = _outside_view(spec, pose, g.corners_m)
            if uv is not None:
                out.append(f"{key}: inner corners leave the image in stereo shot {k + 1} "
                           f"(u {uv[:, 0].min():.1f}..{uv[:, 0].max():.1f}, "
                           f"v {uv[:, 1].min():.1f}..{uv[:, 1].max():.1f} "
                           f"of {spec.width_px}x{spec.height_px}); move the marker or shorten stereo.baseline_m / "
                           "stereo.trolley_start_offset_m")
                break
        corners = _board_corners_m(g, scn.markers.board_size_m)
        if corners[:, 2].min() <= 0:
            out.append(f"{key}: the board reaches z = {corners[:, 2].min():.3f} m, below the floor (range "
                       f"{g.range_m:.3f} m from a camera {ref_pose.centre_m[2]:.3f} m high); "
                       "shorten its range or aim it higher")
        elif not _inside_hall(scn, corners.min(0), corners.max(0)):
            out.append(f"{key}: the board {_fmt(corners.min(0))}..{_fmt(corners.max(0))} leaves the hall "
                       f"{_fmt(scn.hall.size_m)}")
    return out


def _blocking(objects, meshes: list[MeshSolid], start_m, end_m):
    """(object, (N,) bool) for every object one of whose solids or meshes crosses a segment."""
    solids = [(o, s) for o in objects for s in o.solids()]
    hits = hits_matrix([s for _, s in solids], start_m, end_m) if solids else np.zeros((0, len(start_m)), bool)
    by_shape = {s.name: h for (_, s), h in zip(solids, hits)}
    by_shape.update({m.name: m.segment_hits(start_m, end_m) for m in meshes})
    for o in objects:
        hit = np.zeros(len(start_m), bool)
        for sid in o.shape_ids:
            if sid in by_shape:
                hit |= by_shape[sid]
        if hit.any():
            yield o, hit


def _rope_view_lines(scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Sway camera centre -> ``ROPE_VIEW_POINTS`` points spread over the part of the rope in its
    image, at up to ``ROPE_VIEW_POSES`` sway poses (the still pose first, then spread over the sequence)."""
    poses = _sway_poses(scn)
    pick = np.unique(np.linspace(0, len(poses) - 1, min(ROPE_VIEW_POSES, len(poses))).round().astype(int))
    spec = camera_spec(scn, "sway_camera")
    t = np.linspace(0.0, 1.0, 257)[1:]
    a_pts, b_pts = [], []
    for i in pick:
        pose = poses[i]
        cam = camera_pose(scn, "sway_camera", pose)
        L = scn.rope.length_m if pose.rope_length_m is None else pose.rope_length_m
        P = rope_pivot(scn, pose) + np.outer(t * L, rope_direction(pose.sway_x_deg, pose.sway_y_deg))
        uv = project(spec, cam, P)
        seen = np.flatnonzero((cam.to_camera(P)[:, 2] > 0) & np.all(uv >= 0, axis=1)
                              & (uv[:, 0] < spec.width_px) & (uv[:, 1] < spec.height_px))
        if len(seen):
            keep = seen[np.unique(np.linspace(0, len(seen) - 1, ROPE_VIEW_POINTS).round().astype(int))]
            a_pts += [cam.centre_m] * len(keep)
            b_pts += list(P[keep])
    return np.array(a_pts, float).reshape(-1, 3), np.array(b_pts, float).reshape(-1, 3)


def sight_problems(scn: Scenario, objects, meshes: list[MeshSolid] = ()) -> list[str]:
    """Objects between the stereo camera and a marker board or the staff, or between the sway
    camera and the rope: one problem per object and camera, naming what it hides."""
    lines = stereo_sight_lines(scn)
    ra, rb = _rope_view_lines(scn)
    n = len(lines.start_m)
    out = []
    for o, hit in _blocking(objects, meshes, np.vstack([lines.start_m, ra]), np.vstack([lines.end_m, rb])):
        if hit[:n].any():
            hidden = list(dict.fromkeys(k for k, h in zip(lines.target, hit) if h))
            shots = sorted({s for s, h in zip(lines.shot, hit) if h})
            out.append(f"{o.key}: object {o.name!r} hides {', '.join(hidden)} from the stereo camera (stereo shot "
                       f"{', '.join(map(str, shots))}); move it off the camera's line of sight to them")
        if hit[n:].any():
            out.append(f"{o.key}: object {o.name!r} hides the rope from the sway camera ({int(hit[n:].sum())} of "
                       f"{len(ra)} rope points in its image, still pose and sway extremes); move it off the "
                       "camera's line of sight to the rope")
    return out


def staff_problems(scn: Scenario) -> list[str]:
    st = scn.staff
    lo = np.array([st.centre_m[0] - st.length_m / 2, st.centre_m[1] - st.width_m / 2, 0.0])
    hi = np.array([st.centre_m[0] + st.length_m / 2, st.centre_m[1] + st.width_m / 2, st.thickness_m])
    if _inside_hall(scn, lo, hi):
        return []
    return [f"staff.centre_m: the staff spans {_fmt(lo[:2])}..{_fmt(hi[:2])}, outside the hall floor "
            f"{_fmt(scn.hall.size_m[:2])}"]


def _sway_poses(scn: Scenario) -> list[CranePose]:
    """The still pose and the sway sequence's poses of largest sway and longest rope."""
    ref = reference_pose(scn)
    q = scn.sway_sequence
    poses = [ref]
    if q.trolley_moves or q.bridge_moves or q.hoist_moves:
        t_end = q.timing.start_s + q.timing.n_frames / q.timing.frame_rate_hz
        tr = simulate_pendulum(sway_pendulum_spec(scn), np.linspace(0.0, t_end, SWAY_SAMPLES))
        poses += [ref.moved(sway_x_deg=float(tr.sway_x_deg[i]), sway_y_deg=float(tr.sway_y_deg[i]),
                            rope_length_m=float(tr.length_m[i])) for i in range(len(tr.time_s))]
        return poses
    # Free sway: energy bounds the angle, cos θmax = 1 - E / (g L); the rope length stays.
    L = scn.rope.length_m
    rate2 = math.radians(q.initial_rate_x_deg_s) ** 2 + math.radians(q.initial_rate_y_deg_s) ** 2
    d0 = rope_direction(q.initial_sway_x_deg, q.initial_sway_y_deg)
    energy = 0.5 * L * L * rate2 + STANDARD_GRAVITY_M_S2 * L * (1 + d0[2])
    th = math.degrees(math.acos(max(-1.0, 1 - energy / (STANDARD_GRAVITY_M_S2 * L))))
    if th > 0:
        poses += [ref.moved(sway_x_deg=sx * min(th, 60.0), sway_y_deg=0.0) for sx in (-1, 1)]
        poses += [ref.moved(sway_x_deg=0.0, sway_y_deg=sy * min(th, 60.0)) for sy in (-1, 1)]
    return poses


def _lowest_z(centre, R, size) -> float:
    return float(centre[2] - np.abs(R[2, :]) @ (np.asarray(size) / 2))


def rope_problems(scn: Scenario) -> list[str]:
    r = scn.rope
    worst = None
    for pose in _sway_poses(scn):
        p = rope_pivot(scn, pose)
        d = rope_direction(pose.sway_x_deg, pose.sway_y_deg)
        L = r.length_m if pose.rope_length_m is None else pose.rope_length_m
        R = rot_down_to(d)
        z = min(_lowest_z(p + d * (L + r.hook_m[2] / 2), R, r.hook_m),
                _lowest_z(p + d * (L + r.hook_m[2] + r.payload_m[2] / 2), R, r.payload_m))
        if worst is None or z < worst[0]:
            worst = (z, L, math.degrees(math.acos(-d[2])))
    z, L, th = worst
    if z > 0:
        return []
    room = scn.crane.trolley_bottom_z_m - r.hook_m[2] - r.payload_m[2]
    return [f"rope.length_m: at a rope length of {L:.3f} m and a sway of {th:.2f} deg the payload reaches "
            f"z = {z:.3f} m, below the floor; the trolley at {scn.crane.trolley_bottom_z_m:.3f} m leaves "
            f"at most {room:.3f} m of rope (hook {r.hook_m[2]} m + payload {r.payload_m[2]} m below it)"]


def object_problems(scn: Scenario, objects) -> list[str]:
    out = []
    seen: dict[str, str] = {}
    for o in objects:
        if o.name in seen:
            out.append(f"{o.key}: object name {o.name!r} is already used by {seen[o.name]}")
        seen.setdefault(o.name, o.key)
        for part in o.parts:
            try:
                lo, hi = part_bounds_m(part)
            except MeshFileError as exc:
                out.append(f"{o.key}.path: {exc}")
                continue
            if not _inside_hall(scn, lo, hi):
                out.append(f"{o.key}: object {o.name!r} spans {_fmt(lo)}..{_fmt(hi)}, outside the hall "
                           f"{_fmt(scn.hall.size_m)}")
                break
    res = place_goods(scn)
    for kind, n in res.missing.items():
        group = getattr(scn.objects.procedural, kind + "s")
        out.append(f"objects.procedural.{kind}s.count: only {group.count - n} of {group.count} fit in region_m "
                   f"{list(scn.objects.procedural.region_m)} after {scn.objects.procedural.max_tries} draws each; "
                   "lower the count or the clearances, or enlarge the region")
    return out


def disparity_levels(scn: Scenario, spec: CameraSpec | None = None) -> int:
    """The matcher's disparity levels N (search [0, N)): ``ceil(fx B / z_min / 16) * 16``, at least 16."""
    spec = spec or camera_spec(scn, "stereo_camera")
    n = int(math.ceil(spec.fx_px * scn.stereo.baseline_m / scn.stereo.min_mapping_depth_m / 16.0) * 16)
    return max(16, n)


def disparity_problems(scn: Scenario) -> list[str]:
    spec = camera_spec(scn, "stereo_camera")
    p1, p2 = (camera_pose(scn, "stereo_camera", cp) for cp in stereo_crane_poses(scn))
    n = disparity_levels(scn, spec)
    st = scn.staff
    points = {f"marker {g.index}": g.corners_m for g in marker_geometry(scn)}
    points["the staff"] = np.array([[st.centre_m[0] + a * st.length_m / 2, st.centre_m[1], st.thickness_m]
                                    for a in (-0.5, 0.0, 0.5)])
    out = []
    for what, P in points.items():
        d = project(spec, p1, P)[:, 0] - project(spec, p2, P)[:, 0]
        if d.min() < 0 or d.max() >= n:
            z = p1.to_camera(P)[:, 2].min()
            out.append(f"stereo.min_mapping_depth_m: {what} (depth {z:.3f} m) has disparities "
                       f"{d.min():.2f}..{d.max():.2f} px, outside the matcher's search [0, {n}) for baseline "
                       f"{scn.stereo.baseline_m} m along the {scn.stereo.axis}; set min_mapping_depth_m below "
                       f"{z:.3f} m (or turn the camera so the baseline runs along +image x)")
    return out


def lamps_reaching(scn: Scenario, solids: list[Solid] | None = None,
                   meshes: list[MeshSolid] | None = None) -> dict[str, list[int]]:
    """Which lamps light the lux meter's point: ``lit`` (in their beam, unshadowed), ``shadowed``
    (in their beam but a solid or mesh blocks them), ``off`` (failed, dimmed to 0, or not aimed
    there); lamp indices from 0, and the names of the solids that shadow each shadowed lamp."""
    if solids is None:
        solids, objects = _solids(scn)
        meshes = _mesh_solids(objects)
    lt = scn.lighting
    P = np.asarray(lt.target_point_m, float)
    n = np.asarray(lt.target_normal, float) / np.linalg.norm(lt.target_normal)
    out = {"lit": [], "shadowed": [], "off": [], "blockers": {}}
    lamps = np.array([lamp.position_m for lamp in lt.lamps], float).reshape(-1, 3)
    # Lift the point off its plane so the surface it lies on (floor) does not count.
    start = np.broadcast_to(P + 1e-6 * n, lamps.shape)
    hits = np.vstack([hits_matrix(solids, start, lamps)] + [m.segment_hits(start, lamps)[None] for m in meshes or ()])
    solids = [*solids, *(meshes or ())]
    for i, lamp in enumerate(lt.lamps):
        L = lamps[i]
        to_p = (P - L) / np.linalg.norm(P - L)
        aim = np.asarray(lamp.aim, float) / np.linalg.norm(lamp.aim)
        beam = lamp.kind == "point" or math.degrees(math.acos(np.clip(aim @ to_p, -1, 1))) < (
            lamp.cutoff_deg if lamp.kind == "spot" else 90.0)
        if lamp.failed or lamp.dimming == 0 or not beam or (L - P) @ n <= 0:
            out["off"].append(i)
            continue
        blockers = [s.name for s, hit in zip(solids, hits[:, i]) if hit]
        if blockers:
            out["shadowed"].append(i)
            out["blockers"][i] = blockers
        else:
            out["lit"].append(i)
    return out


def lux_point_problems(scn: Scenario, solids: list[Solid], meshes: list[MeshSolid] = ()) -> list[str]:
    if scn.lighting.target_illuminance_lux is None or not scn.lighting.lamps:
        return []
    reach = lamps_reaching(scn, solids, list(meshes))
    p = _fmt(scn.lighting.target_point_m)
    if reach["shadowed"]:
        who = "; ".join(f"lamp {i} by {', '.join(b.removeprefix('obj_') for b in reach['blockers'][i])}"
                        for i in reach["shadowed"])
        return [f"lighting.target_point_m: the lux meter at {p} lies in a shadow ({who}); a lux target means "
                "what a meter reads on open floor: move the point where every lamp that reaches it is unobstructed"]
    if not reach["lit"]:
        return [f"lighting.target_point_m: no lamp reaches the lux meter at {p} (all failed, dimmed to 0 or "
                "aimed elsewhere), so target_illuminance_lux cannot be met"]
    return []
