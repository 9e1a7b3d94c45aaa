"""The lens model against OpenCV's: same coefficients, order and signs; an exact inverse; truth pixels
that move with the model."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from harness.render.truth import marker_truth
from scenes import lens
from scenes.camera import CameraSpec, pixel_ray, project
from scenes.errors import ScenarioError
from scenes.rig import camera_pose, camera_spec, marker_geometry, reference_pose
from scenes.scenario import load_preset

#: A wide-angle lens with every term on (OpenCV order k1, k2, p1, p2, k3).
DIST = (-0.28, 0.09, 0.0012, -0.0009, -0.012)
#: Required: a marker corner's truth pixel equals cv2.projectPoints within 0.01 px.
CORNER_TOL_PX = 0.01
#: float64 Newton inverse vs forward model: at rounding level.
INVERSE_TOL = 1e-12


def _cv_project(spec: CameraSpec, pose, points_world) -> np.ndarray:
    """cv2.projectPoints in our pixel-centre-at-i+0.5 convention (cv2's K has c - 0.5)."""
    R, t = pose.Rt()
    K = spec.K.copy()
    K[0, 2] -= 0.5
    K[1, 2] -= 0.5
    px, _ = cv2.projectPoints(np.asarray(points_world, float).reshape(-1, 1, 3), cv2.Rodrigues(R)[0], t, K,
                              np.asarray(spec.distortion, float))
    return px.reshape(-1, 2) + 0.5


def test_distort_is_opencvs_model():
    """Source: cv2.projectPoints with the same five coefficients, on a grid over a 100° field."""
    x, y = np.meshgrid(np.linspace(-0.9, 0.9, 41), np.linspace(-0.7, 0.7, 31))
    pts = np.stack([x.ravel(), y.ravel(), np.ones(x.size)], axis=1)
    cv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), np.eye(3), np.array(DIST))
    xd, yd = lens.distort(x.ravel(), y.ravel(), DIST)
    assert np.abs(np.column_stack([xd, yd]) - cv.reshape(-1, 2)).max() < 1e-12


def test_undistort_inverts_distort_exactly():
    xd, yd = np.meshgrid(np.linspace(-0.8, 0.8, 33), np.linspace(-0.6, 0.6, 25))
    x, y = lens.undistort(xd, yd, DIST)
    bx, by = lens.distort(x, y, DIST)
    assert max(np.abs(bx - xd).max(), np.abs(by - yd).max()) < INVERSE_TOL
    assert np.abs(x - xd).max() > 0.05   # the lens really moves these points


def test_zero_distortion_is_the_pinhole_bit_for_bit():
    spec0 = CameraSpec()
    spec_zero = CameraSpec(distortion=(0.0, 0.0, 0.0, 0.0, 0.0))
    pose = camera_pose(load_preset("paper-lab"), "stereo_camera", reference_pose(load_preset("paper-lab")))
    pts = pose.centre_m + np.array([[0.3, -0.2, -2.0], [-1.0, 0.4, -2.5]])
    assert not spec_zero.has_distortion
    assert np.array_equal(project(spec0, pose, pts), project(spec_zero, pose, pts))
    assert np.array_equal(pixel_ray(spec0, pose, 10.5, 400.5), pixel_ray(spec_zero, pose, 10.5, 400.5))


def test_pixel_ray_and_project_are_inverse_through_the_lens():
    spec = CameraSpec(distortion=DIST)
    pose = camera_pose(load_preset("paper-lab"), "stereo_camera", reference_pose(load_preset("paper-lab")))
    for u, v in [(0.5, 0.5), (639.5, 479.5), (100.25, 300.75), (320.0, 240.0)]:
        p = pose.centre_m + 3.0 * pixel_ray(spec, pose, u, v)
        assert np.abs(project(spec, pose, p) - (u, v)).max() < 1e-9


def test_marker_corner_truth_pixels_follow_the_model():
    """Marker corners (truth) against cv2.projectPoints with the distortion, and not the pinhole's."""
    scn = load_preset("paper-lab", overrides=[f"stereo_camera.camera.distortion={list(DIST)}"])
    spec = camera_spec(scn, "stereo_camera")
    pose = camera_pose(scn, "stereo_camera", reference_pose(scn))
    geoms = marker_geometry(scn)
    truth = marker_truth(geoms, spec, pose)
    for g, m in zip(geoms, truth):
        cv = _cv_project(spec, pose, g.corners_m)
        assert np.abs(np.asarray(m["corners_px"]) - cv).max() < CORNER_TOL_PX
        # placement: the board centre appears at its target pixel through the distorted lens
        target = scn.markers.markers[g.index - 1].image_target_px
        assert np.abs(np.asarray(m["centre_px"]) - target).max() < 1e-6
    pinhole = CameraSpec(spec.focal_length_mm, spec.pixel_pitch_um, spec.width_px, spec.height_px)
    moved = [np.abs(np.asarray(m["corners_px"]) - project(pinhole, pose, g.corners_m)).max()
             for g, m in zip(geoms, truth)]
    assert max(moved) > 1.0   # the lens moves the outer markers by pixels: the check has teeth


@pytest.mark.parametrize("dist, word", [((-2.0, 0.0, 0.0, 0.0, 0.0), "folds"),
                                        ((0.0, -8.0, 0.0, 0.0, 0.0), "folds")])
def test_a_folding_lens_is_refused_with_its_key(dist, word):
    with pytest.raises(ScenarioError, match=r"stereo_camera\.camera.*distortion.*" + word):
        load_preset("paper-lab", overrides=[f"stereo_camera.camera.distortion={list(dist)}"])


def test_distortion_needs_five_coefficients():
    with pytest.raises(ScenarioError, match=r"stereo_camera\.camera\.distortion.*4 values"):
        load_preset("paper-lab", overrides=["stereo_camera.camera.distortion=[-0.1, 0.0, 0.0, 0.0]"])
