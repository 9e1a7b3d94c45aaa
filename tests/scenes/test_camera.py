"""The camera mapping: OpenCV K[R|t] against Mitsuba's own rays, and the paper preset's numbers."""
from __future__ import annotations

import numpy as np
import pytest

from harness.render import backend
from harness.render.adapter import to_mitsuba_dict
from scenes.camera import (
    CameraPose,
    CameraSpec,
    mitsuba_sensor,
    pixel_ray,
    project,
    rotation_look,
)

#: Required for reprojected corners (0.01 px); float32 ray arithmetic is good to ~1e-4 px here.
REPROJECTION_TOL_PX = 0.01


def test_paper_camera_numbers():
    """mitsuba.md: 640x480, pitch 7.4 um, f = 8 mm -> fov_x = 32.977507 deg, fx = 1081.081 px."""
    c = CameraSpec()
    assert c.fx_px == pytest.approx(1081.081, abs=1e-3)
    assert c.fov_x_deg == pytest.approx(32.977507, abs=1e-6)
    assert (c.cx_px, c.cy_px) == (320.0, 240.0)


@pytest.mark.parametrize("pp", [None, (300.25, 251.5)])
def test_mitsuba_rays_hit_where_opencv_projects(pp):
    """Cast Mitsuba's own camera ray through the pixel OpenCV's K[R|t] gives for a 3-D point, and
    the ray must pass through that point: this pins fov, principal point and axis flips together."""
    mi = backend.mitsuba()
    spec = CameraSpec(principal_point_px=pp)
    pose = CameraPose(np.array([1.0, 2.0, 3.0]), rotation_look([0.1, 0.2, -1.0], [0.0, -1.0, 0.0]))
    sensor = mi.load_dict(to_mitsuba_dict(mitsuba_sensor(spec, pose)))
    rng = np.random.default_rng(0)
    pts_cam = np.column_stack([rng.uniform(-0.5, 0.5, 50), rng.uniform(-0.4, 0.4, 50), rng.uniform(1.0, 3.0, 50)])
    pts = pts_cam @ pose.R_world_from_cv.T + pose.centre_m
    uv = project(spec, pose, pts)
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(uv[:, 0] / spec.width_px, uv[:, 1] / spec.height_px),
                               mi.Point2f(0.5, 0.5))
    o = np.array(ray.o, dtype=np.float64).reshape(3, -1).T
    d = np.array(ray.d, dtype=np.float64).reshape(3, -1).T
    # Distance of each point from its ray, expressed in pixels at the point's depth.
    v = pts - o
    perp = v - (np.sum(v * d, axis=1) / np.sum(d * d, axis=1))[:, None] * d
    err_px = np.linalg.norm(perp, axis=1) / pts_cam[:, 2] * spec.fx_px
    assert err_px.max() < REPROJECTION_TOL_PX, err_px.max()


def test_pixel_ray_inverts_projection():
    spec = CameraSpec()
    pose = CameraPose(np.zeros(3), rotation_look([0, 0, -1], [0, -1, 0]))
    d = pixel_ray(spec, pose, 100.5, 400.5)
    assert project(spec, pose, d * 2.0) == pytest.approx([100.5, 400.5], abs=1e-9)


def test_scaled_keeps_the_field_of_view():
    c = CameraSpec()
    s = c.scaled(0.25)
    assert (s.width_px, s.height_px) == (160, 120)
    assert s.fov_x_deg == pytest.approx(c.fov_x_deg, rel=1e-12)
