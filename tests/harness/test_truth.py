"""Exact ground truth of the paper-lab stereo pair, checked against analytic geometry and OpenCV."""
from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from harness.render.adapter import load_scene, render
from harness.render.capture import capture_stereo
from harness.render.hall import HallRenderer
from scenes.camera import pixel_ray
from scenes.hall import scene_dict
from scenes.lighting import LightingSpec, Luminaire
from scenes.rig import camera_spec, marker_geometry

#: Float32 positions from the renderer vs float64 analytics: ~1e-6 relative, far below these.
DISPARITY_DEPTH_TOL_PX = 1e-4
RANGE_TOL_M = 1e-4            # required: 0.1 mm
OPENCV_CORNER_TOL_PX = 0.15   # required for cv2 corners in the rendered image


@pytest.fixture(scope="module")
def full_capture(paper_lab):
    scn = dataclasses.replace(paper_lab, render=dataclasses.replace(paper_lab.render, spp=16))
    r = HallRenderer(scn)
    return scn, r, capture_stereo(scn, r)


@pytest.mark.slow  # full-resolution capture (full_capture)
def test_disparity_times_depth_is_f_times_baseline(full_capture):
    scn, _, cap = full_capture
    spec = camera_spec(scn, "stereo_camera")
    valid = np.isfinite(cap.disparity_px)
    assert valid.mean() > 0.99
    fB = spec.fx_px * scn.stereo.baseline_m
    err = np.abs(cap.disparity_px[valid] - fB / cap.views[0].depth_z_m[valid])
    assert err.max() < DISPARITY_DEPTH_TOL_PX
    # Markers span the paper's disparity range (13..27 px, shared/notes/paper.md).
    d = cap.disparity_px[valid]
    assert 10.5 < d.min() and d.max() < 26.0


@pytest.mark.slow  # full-resolution capture (full_capture)
def test_visibility_mask_excludes_points_leaving_the_second_view(full_capture):
    _, _, cap = full_capture
    W = cap.disparity_px.shape[1]
    u1 = np.arange(W)[None, :] + 0.5
    leaving = (u1 - cap.disparity_px) < 0
    assert leaving.any() and not cap.visible_both[leaving].any()
    assert 0.85 < cap.visible_both.mean() < 0.99


@pytest.mark.slow  # full-resolution capture (full_capture)
def test_marker_truth_ranges_are_the_presets(full_capture, paper_lab):
    _, _, cap = full_capture
    got = [m["range_m"] for m in cap.markers[0]]
    want = [m.range_m for m in paper_lab.markers.markers]
    assert np.max(np.abs(np.subtract(got, want))) < RANGE_TOL_M


@pytest.mark.slow  # full-resolution capture (full_capture)
def test_rendered_range_on_boards_matches_ray_plane_intersection(full_capture):
    """The exact pass's range on every board pixel equals the analytic ray/board-plane range."""
    scn, r, cap = full_capture
    spec = camera_spec(scn, "stereo_camera")
    pose = cap.poses[0]
    names = r.object_names
    view = cap.views[0]
    for g in marker_geometry(scn):
        oid = names.index(f"marker_{g.index}") + 1
        vv, uu = np.nonzero(view.object_id == oid)
        assert len(vv) > 500
        dirs = np.array([pixel_ray(spec, pose, u + 0.5, v + 0.5) for u, v in zip(uu[::37], vv[::37])])
        t = ((g.centre_m - pose.centre_m) @ g.normal) / (dirs @ g.normal)
        err = np.abs(view.range_m[vv[::37], uu[::37]] - t)
        assert err.max() < RANGE_TOL_M, (g.index, err.max())


@pytest.mark.slow  # full-resolution capture and a 64 spp render
def test_opencv_finds_the_rendered_corners_where_truth_says(full_capture):
    """This checks where the geometry lands in the image, so the light is chosen not to disturb
    the corner detector: one downlight above the camera (no shadow edge crosses a board; with the
    preset's six lamps hard shadows across board 2 bias cv2.cornerSubPix by 0.2 px) and direct
    light only at 64 spp (the indirect bounce only adds render noise, ~0.1 px of corner scatter)."""
    scn, _, cap = full_capture
    lamp = Luminaire(kind="spot", position_m=(3.0, 5.9, 3.9), intensity_cd=2500.0, cutoff_deg=75.0, beam_deg=55.0)
    quiet = dataclasses.replace(scn, lighting=LightingSpec(lamps=(lamp,)),
                                render=dataclasses.replace(scn.render, max_depth=2))
    img = render(load_scene(scene_dict(quiet, cap.crane_poses[0])), spp=64, seed=3).mean(axis=2)
    img8 = np.clip(img / np.percentile(img, 99.5) * 230, 0, 255).astype(np.uint8)
    nx, ny = scn.markers.squares
    for m in cap.markers[0]:
        truth = np.array(m["corners_px"])
        u0, v0 = truth.min(0) - 40
        u1, v1 = truth.max(0) + 40
        u0, v0 = int(max(u0, 0)), int(max(v0, 0))
        crop = img8[v0:int(v1), u0:int(u1)]
        ok, corners = cv2.findChessboardCorners(crop, (nx - 1, ny - 1))
        assert ok, f"marker {m['id']} not found"
        corners = cv2.cornerSubPix(crop, corners, (5, 5), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4))
        # OpenCV's pixel centres are integers; ours are i + 0.5.
        found = corners.reshape(-1, 2) + [u0 + 0.5, v0 + 0.5]
        d = np.linalg.norm(found[:, None, :] - truth[None, :, :], axis=2)
        err = d.min(axis=1)
        print(f"marker {m['id']}: max corner error {err.max():.3f} px")
        assert err.max() < OPENCV_CORNER_TOL_PX, (m["id"], err.max())


def test_rotation_between_shots_shows_in_vertical_disparity(paper_lab_small):
    """A pitch of the second shot shifts rows: v1 - v2 ≈ fx * rot_x for small angles."""
    scn = dataclasses.replace(paper_lab_small,
                              stereo=dataclasses.replace(paper_lab_small.stereo, rotation_mrad=(2.0, 0.0, 0.0)))
    cap = capture_stereo(scn)
    spec = camera_spec(scn, "stereo_camera")
    med = np.nanmedian(cap.vertical_disparity_px)
    assert med == pytest.approx(-spec.fx_px * 2e-3, rel=0.05)
    assert cap.rotation_rad == pytest.approx([2e-3, 0, 0])


def test_same_seed_renders_bit_identically(paper_lab_small):
    a = HallRenderer(paper_lab_small).radiance("stereo_camera", spp=4, seed=11)
    b = HallRenderer(paper_lab_small).radiance("stereo_camera", spp=4, seed=11)
    c = HallRenderer(paper_lab_small).radiance("stereo_camera", spp=4, seed=12)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
