"""The truth self-checks of test_truth.py on every preset of the hall library, at tiny renders.

Each preset renders a stereo pair (exact pass) at a few percent of its pixels; the truth must hold
exactly however the hall, camera and objects look: disparity x z = fx B for a pure translation,
marker ranges equal to the analytic ones, marker corners where OpenCV's projection puts them,
every object id naming a shape and every obstacle named, box and cylinder hits on their surfaces.
"""
from __future__ import annotations

import functools

import cv2
import numpy as np
import pytest

from harness.render.capture import capture_stereo
from harness.render.hall import HallRenderer
from scenes.camera import project
from scenes.hall import object_table
from scenes.placement import scene_objects
from scenes.rig import camera_spec, marker_geometry
from scenes.scenario import load_preset, preset_names
from scenes.solids import Solid

DISPARITY_DEPTH_TOL_PX = 1e-4
RANGE_TOL_M = 1e-4            # the specified 0.1 mm
CORNER_TOL_PX = 0.01          # the specified reprojection bound
#: Float32 hit positions (about 2e-6 m of resolution at 20-40 m) against the float64 primitive.
SURFACE_TOL_M = 1e-5

#: Tiny renders: about 100-200 pixels per side, one sample (the truth pass is exact anyway).
TINY = {"paper-lab": 0.2, "industrial-bay": 0.08, "coil-store": 0.08}


@functools.lru_cache(maxsize=None)
def _capture(name: str):
    scn = load_preset(name, overrides=[f"render.resolution_scale={TINY.get(name, 0.08)}", "render.spp=1"])
    r = HallRenderer(scn)
    return name, scn, r, capture_stereo(scn, r)


@pytest.fixture(scope="module", params=preset_names())
def preset_capture(request):
    return _capture(request.param)


def test_every_preset_has_a_tiny_size():
    assert set(preset_names()) == set(TINY)


def test_disparity_times_depth_is_f_times_baseline(preset_capture):
    _, scn, _, cap = preset_capture
    spec = camera_spec(scn, "stereo_camera")
    valid = np.isfinite(cap.disparity_px)
    assert valid.mean() > 0.99
    fB = spec.fx_px * scn.stereo.baseline_m
    err = np.abs(cap.disparity_px[valid] - fB / cap.views[0].depth_z_m[valid])
    assert err.max() < DISPARITY_DEPTH_TOL_PX


def test_marker_ranges_are_the_analytic_ones(preset_capture):
    _, scn, _, cap = preset_capture
    pose = cap.poses[0]
    got = np.array([m["range_m"] for m in cap.markers[0]])
    want = np.array([np.linalg.norm(g.centre_m - pose.centre_m) for g in marker_geometry(scn)])
    assert np.max(np.abs(got - want)) < RANGE_TOL_M
    # With the trolley at its reference pose the range is the preset's own.
    if scn.stereo.trolley_start_offset_m == 0.0:
        given = [m.range_m for m in scn.markers.markers if m.range_m is not None]
        assert np.max(np.abs(got[:len(given)] - given), initial=0.0) < RANGE_TOL_M


def test_marker_corners_reproject_with_opencv_and_lie_on_their_boards(preset_capture):
    """corners_px equals cv2.projectPoints of the corners (same K, R, t) within 0.01 px, and the exact
    pass sees the marker's own board at each corner's pixel."""
    _, scn, r, cap = preset_capture
    spec = camera_spec(scn, "stereo_camera")
    for pose, markers in zip(cap.poses, cap.markers):
        R, t = pose.Rt()
        for m in markers:
            corners_m = np.asarray(m["corners_camera_m"]) @ R + pose.centre_m  # back to the world
            cv, _ = cv2.projectPoints(corners_m, cv2.Rodrigues(R)[0], t, spec.K, None)
            assert np.abs(cv.reshape(-1, 2) - np.asarray(m["corners_px"])).max() < CORNER_TOL_PX
    view = cap.views[0]
    oid = view.object_id
    for g, m in zip(marker_geometry(scn), cap.markers[0]):
        uv = np.floor(np.asarray(m["corners_px"])).astype(int)
        seen = oid[uv[:, 1], uv[:, 0]]
        assert np.all(seen == r.object_names.index(f"marker_{g.index}") + 1), (g.index, seen)


def test_exact_positions_reproject_to_their_pixel_centres(preset_capture):
    _, scn, _, cap = preset_capture
    spec = camera_spec(scn, "stereo_camera")
    view = cap.views[0]
    H, W = view.object_id.shape
    hit = view.object_id > 0
    uv = project(spec, cap.poses[0], view.position_m[hit])
    vv, uu = np.nonzero(hit)
    centres = np.column_stack([uu + 0.5, vv + 0.5])
    assert np.abs(uv - centres).max() < CORNER_TOL_PX


def test_object_ids_name_every_object(preset_capture):
    _, scn, r, cap = preset_capture
    ids = np.unique(np.concatenate([v.object_id.ravel() for v in cap.views]))
    assert ids.min() >= 0 and ids.max() <= len(r.object_names)
    table = object_table(scn, r.object_names)
    assert len({row["name"] for row in table}) == len(table)
    named = {i for row in table for i in row["object_ids"]}
    for row in table:
        assert row["object_ids"] and r.object_names[row["object_ids"][0] - 1] == f"obj_{row['name']}"
    # Every shape id of an obstacle belongs to exactly one obstacle.
    obstacle_shapes = [i + 1 for i, n in enumerate(r.object_names) if n.startswith("obj_")]
    assert sorted(named) == obstacle_shapes


def test_coil_store_goods_are_in_view_and_exact():
    """Box and cylinder hits of the exact pass lie on their primitives' surfaces (distance in metres
    from the face, the mantle or the end disc, within float32 precision)."""
    _, scn, r, cap = _capture("coil-store")
    parts = {p.shape_id: p for o in scene_objects(scn) for p in o.parts}
    view = cap.views[0]
    checked = 0
    for i, name in enumerate(r.object_names):
        base = name.split("__cap")[0]
        if base not in parts or parts[base].kind == "mesh":
            continue
        P = view.position_m[view.object_id == i + 1]
        if len(P) == 0:
            continue
        solid = Solid(base, parts[base].kind, parts[base].to_world)
        q = solid._local(P)
        scale_m = np.linalg.norm(solid.to_world[:3, :3], axis=0)  # half-sizes, or (r, r, length)
        if solid.kind == "box":
            axis = np.abs(q).argmax(axis=1)
            on_m = np.abs(np.abs(q[np.arange(len(q)), axis]) - 1.0) * scale_m[axis]
        elif "__cap" in name:
            on_m = np.abs(q[:, 2] - (0.0 if name.endswith("cap0") else 1.0)) * scale_m[2]
        else:
            on_m = np.abs(np.hypot(q[:, 0], q[:, 1]) - 1.0) * scale_m[0]
        assert on_m.max() < SURFACE_TOL_M, (name, on_m.max())
        checked += 1
    assert checked >= 3


def test_listed_box_and_lying_cylinder_truth_is_exact():
    """A box and a coil lying along y, put in paper-lab's view: every hit on them lies on the
    analytic surface, and the truth table names them with their ids."""
    box = "{name = 'crate', position_m = [3.7, 6.35, 0.0], size_m = [0.2, 0.25, 0.15], yaw_deg = 20.0}"
    cyl = "{name = 'coil', position_m = [2.45, 6.3, 0.0], radius_m = 0.09, length_m = 0.3, axis = 'y', yaw_deg = 10.0}"
    scn = load_preset("paper-lab", overrides=[f"objects.boxes=[{box}]", f"objects.cylinders=[{cyl}]",
                                              "render.resolution_scale=0.5", "render.spp=1"])
    r = HallRenderer(scn)
    cap = capture_stereo(scn, r)
    view = cap.views[0]
    rows = {row["name"]: row for row in object_table(scn, r.object_names)}
    assert set(rows) == {"crate", "coil"} and len(rows["coil"]["object_ids"]) == 3
    parts = {p.shape_id: p for o in scene_objects(scn) for p in o.parts}
    for name, oid in (("crate", rows["crate"]["object_ids"][0]), ("coil", rows["coil"]["object_ids"][0])):
        P = view.position_m[view.object_id == oid]
        assert len(P) > 50, name
        part = parts[f"obj_{name}"]
        q = Solid(name, part.kind, part.to_world)._local(P)
        s_m = np.linalg.norm(part.to_world[:3, :3], axis=0)
        if part.kind == "box":
            axis = np.abs(q).argmax(axis=1)
            on_m = np.abs(np.abs(q[np.arange(len(q)), axis]) - 1.0) * s_m[axis]
        else:
            on_m = np.abs(np.hypot(q[:, 0], q[:, 1]) - 1.0) * s_m[0]
        assert on_m.max() < SURFACE_TOL_M, (name, on_m.max())
    # The coil's end discs: seen from above at an angle, at least one shows.
    caps = [i for i in rows["coil"]["object_ids"][1:] if np.any(view.object_id == i)]
    for i in caps:
        P = view.position_m[view.object_id == i]
        q = Solid("coil", "cylinder", parts["obj_coil"].to_world)._local(P)
        assert np.hypot(q[:, 0], q[:, 1]).max() <= 1.0 + 1e-4
        assert np.abs(q[:, 2] - np.round(q[:, 2])).max() * 0.3 < SURFACE_TOL_M


def test_a_users_ply_mesh_renders_posed_and_named(tmp_path):
    """A 1 x 1 quad (file units) scaled to 0.3 m, lifted 0.05 m, in paper-lab's view: the exact
    pass hits it at z = 0.05 m, and the truth table names it."""
    (tmp_path / "quad.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n")
    f = tmp_path / "s.toml"
    f.write_text('preset = "paper-lab"\n[render]\nresolution_scale = 0.5\nspp = 1\n[[objects.meshes]]\n'
                 'name = "plate"\npath = "quad.ply"\nposition_m = [3.5, 6.2, 0.05]\nscale = [0.3, 0.3, 1.0]\n')
    from scenes.scenario import load_scenario
    scn = load_scenario(f)
    r = HallRenderer(scn)
    cap = capture_stereo(scn, r)
    row, = object_table(scn, r.object_names)
    assert row["name"] == "plate" and row["kind"] == "mesh"
    P = cap.views[0].position_m[cap.views[0].object_id == row["object_ids"][0]]
    assert len(P) > 100
    assert np.abs(P[:, 2] - 0.05).max() < SURFACE_TOL_M
    assert P[:, 0].min() >= 3.5 - SURFACE_TOL_M and P[:, 0].max() <= 3.8 + SURFACE_TOL_M


def test_the_own_hall_geometry_example_renders_and_names_its_mesh():
    """The example's machine plinth (12.6-13.8 x 19.8-20.6 m, 0.4 m high) is in the stereo view:
    the exact pass hits the mesh's object id on the plinth's top and sides, nowhere else."""
    from pathlib import Path
    from scenes.scenario import load_scenario
    f = Path(__file__).resolve().parents[2] / "scenes" / "examples" / "own-hall" / "hall.toml"
    scn = load_scenario(f, overrides=["render.resolution_scale=0.08", "render.spp=1"])
    r = HallRenderer(scn)
    cap = capture_stereo(scn, r)
    row, = object_table(scn, r.object_names)
    assert row["name"] == "steelwork" and row["kind"] == "mesh" and row["key"] == "objects.meshes[0]"
    P = cap.views[0].position_m[cap.views[0].object_id == row["object_ids"][0]]
    assert len(P) > 10
    assert P[:, 0].min() >= 12.6 - SURFACE_TOL_M and P[:, 0].max() <= 13.8 + SURFACE_TOL_M
    assert P[:, 1].min() >= 19.8 - SURFACE_TOL_M and P[:, 1].max() <= 20.6 + SURFACE_TOL_M
    assert P[:, 2].max() <= 0.4 + SURFACE_TOL_M


#: The specified bound on the rope's image angle, exact pass against the truth [deg].
ROPE_ANGLE_TOL_DEG = 0.01


# coil-store's rope and sway camera are industrial-bay's; only its scene load (~20 s under load) differs.
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "coil-store" else n
                                  for n in preset_names()])
def test_rope_image_angle_from_the_exact_pass_is_the_truth(name):
    """The rope swung 8 deg in x and 3 deg in y: a cylinder of the rope's radius fitted to the exact
    pass's hit positions on the rope (float32, residual ~5 um) gives an axis whose projection has
    the truth's ``image_angle_deg`` (the projection of pivot and rope end) within 0.01 deg
    (measured: 3e-5 deg on paper-lab, 6e-5 deg on the bay, at full resolution)."""
    from scipy.optimize import least_squares

    from harness.render.truth import rope_line_truth
    from scenes.rig import camera_pose, reference_pose, rope_direction, rope_length, rope_pivot
    scn = load_preset(name, overrides=["rope.sway_x_deg=8.0", "rope.sway_y_deg=3.0", "render.resolution_scale=0.5"])
    r = HallRenderer(scn)
    pose = reference_pose(scn)
    spec, cam = camera_spec(scn, "sway_camera"), camera_pose(scn, "sway_camera", pose)
    r.set_camera_pose("sway_camera", cam)
    pos, oid = r.truth("sway_camera")  # the exact pass alone (capture_sway_still adds the radiance)
    P = pos[oid == r.object_names.index("rope") + 1].astype(float)
    assert len(P) > 300
    radius = scn.rope.diameter_m / 2
    c0 = P.mean(axis=0)
    d0 = np.linalg.eigh(np.cov((P - c0).T))[1][:, -1]

    def off_surface(x):
        d = x[3:] / np.linalg.norm(x[3:])
        q = P - x[:3]
        return np.linalg.norm(q - np.outer(q @ d, d), axis=1) - radius

    fit = least_squares(off_surface, np.concatenate([c0, d0]), x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert np.sqrt(np.mean(fit.fun ** 2)) < SURFACE_TOL_M
    c, d = fit.x[:3], fit.x[3:] / np.linalg.norm(fit.x[3:])
    a, b = project(spec, cam, np.array([c - d, c + d]))
    du, dv = (b - a) if b[1] > a[1] else (a - b)
    truth = rope_line_truth(rope_pivot(scn, pose), rope_direction(pose.sway_x_deg, pose.sway_y_deg),
                            rope_length(scn, pose), spec, cam)["image_angle_deg"]
    assert abs(truth) > 5.0
    assert abs(np.degrees(np.arctan2(du, dv)) - truth) < ROPE_ANGLE_TOL_DEG
