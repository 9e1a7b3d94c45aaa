"""The sensors' own calibration, as a crane's commissioning would give it, from the scenario.

This is installation knowledge (intrinsics, encoder resolutions, where the cameras are mounted, the
staff's graduation), never per-frame truth: the same calibration serves every frame of a run.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from scenes.camera import project
from scenes.feasibility import disparity_levels
from scenes.rig import camera_pose, camera_spec, mount_rotation, reference_pose, rope_length, rope_pivot
from scenes.scenario import Scenario
from sensors.stereo import StereoCalibration
from sensors.sway import SwayCalibration

#: The sway camera's region of interest: full width, this share of the height around the centre
#: (the paper's "full width, part of the height").
SWAY_ROI_HEIGHT_FRACTION = 0.25
#: Rows kept clear below the pivot's image (SwayCalibration needs the pivot above the ROI).
SWAY_ROI_PIVOT_MARGIN_PX = 5


def stereo_calibration(scn: Scenario) -> StereoCalibration:
    spec = camera_spec(scn, "stereo_camera")
    cam = scn.stereo_camera
    R_world_from_cv = mount_rotation(cam)
    # Camera centre in crane coordinates with every encoder count at zero (homing position).
    origin = np.array([0.0, 0.0, scn.crane.trolley_bottom_z_m]) + np.asarray(cam.offset_m)
    # The search covers stereo.min_mapping_depth_m (paper-lab: 1.1 m, 32 levels, the required
    # "32-level disparity range"); the feasibility checks keep every marker inside it.
    n_levels = disparity_levels(scn, spec)
    return StereoCalibration(
        fx_px=spec.fx_px, fy_px=spec.fx_px, cx_px=spec.cx_px, cy_px=spec.cy_px,
        width_px=spec.width_px, height_px=spec.height_px, dist_coeffs=tuple(spec.distortion),
        trolley_m_per_count=scn.encoders.trolley_m_per_count, bridge_m_per_count=scn.encoders.bridge_m_per_count,
        hoist_m_per_count=scn.encoders.hoist_m_per_count,
        encoder_jitter_counts=scn.encoders.count_noise_sigma,
        R_cam_from_crane=tuple(map(tuple, R_world_from_cv.T.tolist())),
        camera_origin_crane_m=tuple(origin.tolist()),
        staff_graduation_m=scn.staff.graduation_m, marker_squares=scn.markers.squares,
        marker_square_m=scn.markers.square_m, disparity_range_px=(0, n_levels))


def sway_roi_rows(scn: Scenario) -> tuple[int, int]:
    """The sway camera's ROI rows: :data:`SWAY_ROI_HEIGHT_FRACTION` of the height, centred on the
    image middle where the rope hangs there, else moved into the rows between the pivot (plus
    :data:`SWAY_ROI_PIVOT_MARGIN_PX`) and the rope's end at rest, where the rope is (a camera level
    with the pivot, or one that sees the hook). Too few such rows: SwayCalibration says so."""
    spec = camera_spec(scn, "sway_camera")
    pose = reference_pose(scn)
    cam = camera_pose(scn, "sway_camera", pose)
    pivot = rope_pivot(scn, pose)
    h = spec.height_px
    half = max(4, round(h * SWAY_ROI_HEIGHT_FRACTION / 2))
    end = pivot - np.array([0.0, 0.0, rope_length(scn, pose)])
    v_pivot, v_end = float(project(spec, cam, pivot)[1]), float(project(spec, cam, end)[1])
    lo = max(0, math.ceil(v_pivot) + SWAY_ROI_PIVOT_MARGIN_PX)
    hi = h if not math.isfinite(v_end) or v_end < v_pivot else min(h, math.floor(v_end))
    top = min(max(h // 2 - half, lo), max(lo, hi - 2 * half))
    return top, min(hi, top + 2 * half) if hi > top else top + 2 * half


def sway_calibration(scn: Scenario) -> SwayCalibration:
    """The sway camera's calibration; with lens distortion every pixel quantity (pivot, ROI, rope
    width) is on the undistorted pinhole grid the sensor remaps its ROI onto."""
    spec = camera_spec(scn, "sway_camera")
    lens = (spec.fx_px, spec.fx_px, spec.cx_px, spec.cy_px)
    spec = replace(spec, distortion=(0.0, 0.0, 0.0, 0.0, 0.0))
    pose = reference_pose(scn)
    pivot = project(spec, camera_pose(scn, "sway_camera", pose), rope_pivot(scn, pose))
    # The rope's expected width in pixels follows the resolution (diameter x fx / distance).
    cam = camera_pose(scn, "sway_camera", pose)
    dist_m = abs(float(cam.R_world_from_cv[:, 2] @ (rope_pivot(scn, pose) - cam.centre_m)))
    width_px = scn.rope.diameter_m * spec.fx_px / max(dist_m, 1e-6)
    return SwayCalibration(roi_rows=sway_roi_rows(scn), pivot_px=(float(pivot[0]), float(pivot[1])),
                           rope_width_px=(max(2.0, 0.4 * width_px), 2.5 * width_px + 3.0),
                           intrinsics_px=lens, dist_coeffs=tuple(camera_spec(scn, "sway_camera").distortion))
