"""Ground truth from the exact pass: z-depth, range, disparity and visibility, at pixel centres.

Definitions (written into the manifest too):

* ``depth_z_m``: z-depth, the distance along the camera's optical axis from the camera centre to
  the surface seen at the pixel centre (not the ray length); NaN where nothing is hit.
* ``range_m``: Euclidean distance from the camera centre to that surface point (the ray length).
* ``disparity_px``: for the surface point seen at each pixel centre of the first view, u1 - u2 of
  its projections through the *true* first and second poses (u1 is the pixel centre to ~1e-4 px). For a pure translation B along the
  image x axis this is exactly fx * B / Z.
* ``visible_both``: the point lies inside the second image and is the surface the second camera
  sees there (not occluded): its z-depth in camera 2 agrees with camera 2's own truth at the
  nearest pixel centre within ``max(OCCLUSION_ABS_M, OCCLUSION_REL * Z)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenes.camera import CameraPose, CameraSpec, project

OCCLUSION_ABS_M = 0.005
OCCLUSION_REL = 0.005


@dataclass(frozen=True)
class ViewTruth:
    """Per-pixel truth of one view."""

    position_m: np.ndarray   # (H, W, 3) crane-world, float64
    object_id: np.ndarray    # (H, W) int32, 0 = nothing hit
    depth_z_m: np.ndarray    # (H, W) float64, NaN = no hit
    range_m: np.ndarray      # (H, W) float64, NaN = no hit


def view_truth(position_m: np.ndarray, object_id: np.ndarray, pose: CameraPose) -> ViewTruth:
    hit = object_id > 0
    Pc = pose.to_camera(position_m)
    z = np.where(hit, Pc[..., 2], np.nan)
    r = np.where(hit, np.linalg.norm(Pc, axis=-1), np.nan)
    return ViewTruth(position_m, object_id, z, r)


def pair_truth(first: ViewTruth, second: ViewTruth, spec: CameraSpec, pose1: CameraPose,
               pose2: CameraPose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(disparity_px, vertical_disparity_px, visible_both) on the first view's grid."""
    H, W = first.object_id.shape
    hit = first.object_id > 0
    uv2 = project(spec, pose2, first.position_m)
    # Project the point into the first view too, rather than using the pixel centre: the renderer's
    # float32 positions sit ~1e-4 px off the centre, and d must be the same point's shift.
    uv1 = project(spec, pose1, first.position_m)
    disp = np.where(hit, uv1[..., 0] - uv2[..., 0], np.nan)
    vdisp = np.where(hit, uv1[..., 1] - uv2[..., 1], np.nan)
    z2 = pose2.to_camera(first.position_m)[..., 2]
    inside = hit & (z2 > 0) & (uv2[..., 0] >= 0) & (uv2[..., 0] < W) & (uv2[..., 1] >= 0) & (uv2[..., 1] < H)
    iu = np.clip(np.floor(uv2[..., 0]).astype(np.int64), 0, W - 1)
    iv = np.clip(np.floor(uv2[..., 1]).astype(np.int64), 0, H - 1)
    z2_seen = second.depth_z_m[iv, iu]
    tol = np.maximum(OCCLUSION_ABS_M, OCCLUSION_REL * np.abs(z2))
    with np.errstate(invalid="ignore"):
        visible = inside & np.isfinite(z2_seen) & (np.abs(z2_seen - z2) <= tol)
    return disp, vdisp, visible


def marker_truth(markers, spec: CameraSpec, pose: CameraPose) -> list[dict]:
    """Per marker, in one view: corners in the camera frame [m] and pixels, range to the centre."""
    out = []
    for g in markers:
        corners_cam = pose.to_camera(g.corners_m)
        centre_cam = pose.to_camera(g.centre_m)
        out.append({
            "id": g.index,
            "range_m": float(np.linalg.norm(centre_cam)),
            "depth_z_m": float(centre_cam[2]),
            "centre_camera_m": centre_cam.tolist(),
            "centre_px": project(spec, pose, g.centre_m).tolist(),
            "corners_camera_m": corners_cam.tolist(),
            "corners_px": project(spec, pose, g.corners_m).tolist(),
        })
    return out


def rope_line_truth(pivot_m: np.ndarray, direction: np.ndarray, length_m: float, spec: CameraSpec,
                    pose: CameraPose) -> dict:
    """The rope's axis in the image: pivot and rope-end projections, the angle from image vertical."""
    p0 = project(spec, pose, pivot_m)
    p1 = project(spec, pose, pivot_m + direction * length_m)
    du, dv = p1 - p0
    return {"pivot_px": p0.tolist(), "end_px": p1.tolist(),
            "image_angle_deg": float(np.degrees(np.arctan2(du, dv)))}
