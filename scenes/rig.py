"""Where things are: camera poses on the moving trolley, marker boards and the rope, analytically.

These functions are the geometric truth the harness scores against; the scene builder uses the
same functions, so image and truth cannot disagree.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from scenes.camera import CameraPose, CameraSpec, pixel_ray, rotation_look
from scenes.objects import euler_xyz_matrix
from scenes.pendulum import PendulumSpec
from scenes.scenario import MountedCameraSpec, Scenario


@dataclass(frozen=True)
class CranePose:
    """The moving parts: trolley and bridge positions [m], the rope's sway [deg] and length [m]."""

    trolley_x_m: float
    bridge_y_m: float
    sway_x_deg: float = 0.0
    sway_y_deg: float = 0.0
    rope_length_m: float | None = None  # None: the scenario's rope.length_m

    def moved(self, **kw) -> "CranePose":
        return replace(self, **kw)


def reference_pose(scn: Scenario) -> CranePose:
    return CranePose(scn.crane.trolley_x_m, scn.crane.bridge_y_m, scn.rope.sway_x_deg, scn.rope.sway_y_deg)


def trolley_bottom_centre(scn: Scenario, pose: CranePose) -> np.ndarray:
    return np.array([pose.trolley_x_m, pose.bridge_y_m, scn.crane.trolley_bottom_z_m])


def camera_spec(scn: Scenario, which: str) -> CameraSpec:
    """The camera's intrinsics at the render resolution (``render.resolution_scale``)."""
    cam: MountedCameraSpec = getattr(scn, which)
    s = scn.render.resolution_scale
    return cam.camera if s == 1.0 else cam.camera.scaled(s)


def mount_rotation(cam: MountedCameraSpec) -> np.ndarray:
    """R_world_from_cv of a mounted camera: the look (forward, image_down), then its ``tilt_deg``.

    The tilt turns the camera about its own (OpenCV) axes: x (image right), then y (image down),
    then z (the optical axis), i.e. ``R = R_look @ Rx @ Ry @ Rz``.
    """
    R = rotation_look(cam.forward, cam.image_down)
    if any(cam.tilt_deg):  # untilted: R exactly as before (no product with an identity)
        R = R @ _intrinsic_xyz(*cam.tilt_deg)
    return R


def _intrinsic_xyz(tx_deg: float, ty_deg: float, tz_deg: float) -> np.ndarray:
    rx = euler_xyz_matrix((tx_deg, 0.0, 0.0))
    ry = euler_xyz_matrix((0.0, ty_deg, 0.0))
    rz = euler_xyz_matrix((0.0, 0.0, tz_deg))
    return rx @ ry @ rz


def camera_pose(scn: Scenario, which: str, pose: CranePose) -> CameraPose:
    """Pose of ``"stereo_camera"`` or ``"sway_camera"`` with the trolley at ``pose``."""
    cam: MountedCameraSpec = getattr(scn, which)
    return CameraPose(trolley_bottom_centre(scn, pose) + np.asarray(cam.offset_m), mount_rotation(cam))


def stereo_crane_poses(scn: Scenario) -> list[CranePose]:
    """The crane at the two stereo shots: the first at the start offset along ``stereo.axis``, the
    second ``stereo.baseline_m`` further along it (the other axis stands still)."""
    ref = reference_pose(scn)
    st = scn.stereo
    if st.axis == "trolley":
        x1 = ref.trolley_x_m + st.trolley_start_offset_m
        return [ref.moved(trolley_x_m=x1), ref.moved(trolley_x_m=x1 + st.baseline_m)]
    y1 = ref.bridge_y_m + st.trolley_start_offset_m
    return [ref.moved(bridge_y_m=y1), ref.moved(bridge_y_m=y1 + st.baseline_m)]


def sway_pendulum_spec(scn: Scenario) -> PendulumSpec:
    """The payload pendulum of the sway sequence, from the scenario."""
    q = scn.sway_sequence
    return PendulumSpec(length_m=scn.rope.length_m, damping_ratio=q.damping_ratio,
                        initial_sway_x_deg=q.initial_sway_x_deg, initial_sway_y_deg=q.initial_sway_y_deg,
                        initial_rate_x_deg_s=q.initial_rate_x_deg_s, initial_rate_y_deg_s=q.initial_rate_y_deg_s,
                        trolley_start_m=scn.crane.trolley_x_m, bridge_start_m=scn.crane.bridge_y_m,
                        trolley_moves=q.trolley_moves, bridge_moves=q.bridge_moves, hoist_moves=q.hoist_moves)


# --- markers ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class MarkerGeometry:
    """One board in crane-world metres: centre, in-plane axes, normal and inner corners."""

    index: int                   # 1-based, the paper's marker number
    centre_m: np.ndarray
    u_axis: np.ndarray           # board x (along the first camera's image x)
    v_axis: np.ndarray           # board y (along the first camera's image y, i.e. down in the image)
    normal: np.ndarray           # towards the camera
    corners_m: np.ndarray        # (N, 3) inner corners, row-major: v slowest, u fastest
    range_m: float               # the preset's range from the reference camera centre


def marker_geometry(scn: Scenario) -> list[MarkerGeometry]:
    """Boards placed on the ray through their target pixel at their range, facing the camera."""
    spec = scn.stereo_camera.camera      # placement is defined at full resolution
    pose = camera_pose(scn, "stereo_camera", reference_pose(scn))
    R = pose.R_world_from_cv
    u_axis, v_axis, normal = R[:, 0], R[:, 1], -R[:, 2]
    mb = scn.markers
    nx, ny = mb.squares
    s = mb.square_m
    du = (np.arange(nx - 1) - (nx - 2) / 2) * s
    dv = (np.arange(ny - 1) - (ny - 2) / 2) * s
    out = []
    for i, m in enumerate(mb.markers, start=1):
        c = marker_centre_m(m, spec, pose)
        corners = np.array([c + a * u_axis + b * v_axis for b in dv for a in du])
        r = m.range_m if m.range_m is not None else float(np.linalg.norm(c - pose.centre_m))
        out.append(MarkerGeometry(i, c, u_axis, v_axis, normal, corners, r))
    return out


def marker_target_px(m, spec: CameraSpec, pose: CameraPose) -> tuple[float, float]:
    """Where the board centre appears in the first view at full resolution [px]."""
    if m.image_target_px is not None:
        return m.image_target_px
    if m.image_target_frac is not None:
        return (m.image_target_frac[0] * spec.width_px, m.image_target_frac[1] * spec.height_px)
    Pc = pose.to_camera(np.asarray(m.centre_m, float))
    return (spec.fx_px * Pc[0] / Pc[2] + spec.cx_px, spec.fx_px * Pc[1] / Pc[2] + spec.cy_px)


def marker_centre_m(m, spec: CameraSpec, pose: CameraPose) -> np.ndarray:
    """The board centre in the hall: given, or on the ray through its target pixel at its range."""
    if m.centre_m is not None:
        return np.asarray(m.centre_m, float)
    return pose.centre_m + m.range_m * pixel_ray(spec, pose, *marker_target_px(m, spec, pose))


# --- rope ---------------------------------------------------------------------------------------

def rope_direction(sway_x_deg: float, sway_y_deg: float) -> np.ndarray:
    """Unit direction from the pivot down the rope.

    ``sway_x_deg`` is the angle of the rope projected on the x-z plane from the downward vertical,
    positive toward +x; ``sway_y_deg`` likewise in the y-z plane. So d ∝ (tan θx, tan θy, -1).
    """
    d = np.array([math.tan(math.radians(sway_x_deg)), math.tan(math.radians(sway_y_deg)), -1.0])
    return d / np.linalg.norm(d)


def rope_pivot(scn: Scenario, pose: CranePose) -> np.ndarray:
    return trolley_bottom_centre(scn, pose)


def rope_length(scn: Scenario, pose: CranePose) -> float:
    return scn.rope.length_m if pose.rope_length_m is None else pose.rope_length_m
