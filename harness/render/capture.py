"""Capturing a scenario as the crane would: two stereo snapshots and a sway frame, with their truth."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from harness import seeds
from harness.render.hall import HallRenderer
from harness.render.truth import (
    ViewTruth,
    marker_truth,
    pair_truth,
    rope_line_truth,
    view_truth,
)
from scenes import encoders
from scenes.camera import CameraPose
from scenes.rig import (
    CranePose,
    camera_pose,
    camera_spec,
    marker_geometry,
    reference_pose,
    rope_direction,
    rope_length,
    rope_pivot,
    stereo_crane_poses,
)
from scenes.scenario import Scenario


@dataclass
class StereoCapture:
    """Two views of the stereo camera at trolley positions x and x + B, with per-pixel truth."""

    radiance: list[np.ndarray]
    views: list[ViewTruth]
    disparity_px: np.ndarray
    vertical_disparity_px: np.ndarray
    visible_both: np.ndarray
    poses: list[CameraPose]
    crane_poses: list[CranePose]
    counts: list[dict[str, int]]
    timestamps_s: list[float]
    rotation_rad: np.ndarray
    markers: list[list[dict]]
    render_seeds: list[int]


@dataclass
class SwayCapture:
    """Sway-camera frames with the rope truth per frame."""

    radiance: list[np.ndarray]
    views: list[ViewTruth]
    timestamps_s: list[float]
    rope: list[dict] = field(default_factory=list)
    render_seeds: list[int] = field(default_factory=list)


def stereo_plan(scn: Scenario) -> tuple[list[CranePose], np.ndarray]:
    """The two crane poses (moved along ``stereo.axis``) and the second shot's rotation [rad]
    (camera frame), from the seed."""
    poses = stereo_crane_poses(scn)
    rot = np.asarray(scn.stereo.rotation_mrad, float) * 1e-3
    if scn.stereo.rotation_sigma_mrad > 0:
        rot = rot + seeds.rng(scn.seed, "stereo.rotation").normal(0.0, scn.stereo.rotation_sigma_mrad * 1e-3, 3)
    return poses, rot


def capture_stereo(scn: Scenario, renderer: HallRenderer | None = None, *, exposure_s: float | None = None,
                   progress=None) -> StereoCapture:
    """Render both shots; with ``exposure_s`` each shot sees the lamps' flicker averaged over its
    own exposure window (centred on its timestamp), else the time-average light."""
    renderer = renderer or HallRenderer(scn)
    timestamps = [0.0, scn.stereo.time_between_shots_s]
    spec = camera_spec(scn, "stereo_camera")
    crane_poses, rot = stereo_plan(scn)
    cam_poses = [camera_pose(scn, "stereo_camera", crane_poses[0]),
                 camera_pose(scn, "stereo_camera", crane_poses[1]).rotated(rot)]
    count_rng = seeds.rng(scn.seed, "encoders")
    radiance, views, counts, rseeds = [], [], [], []
    for k, (cp, pose) in enumerate(zip(crane_poses, cam_poses)):
        renderer.set_camera_pose("stereo_camera", pose)
        if exposure_s is not None:
            renderer.set_exposure_window(timestamps[k] - exposure_s / 2, timestamps[k] + exposure_s / 2)
        rs = seeds.render_seed(scn.seed, "stereo.view", k)
        radiance.append(renderer.radiance("stereo_camera", spp=scn.render.spp, seed=rs))
        if progress:
            progress(1)
        pos, oid = renderer.truth("stereo_camera")
        views.append(view_truth(pos, oid, pose))
        # Only the moving axis jitters: a standing drive's encoder reports a constant count.
        counts.append(encoders.counts(cp.trolley_x_m, cp.bridge_y_m, rope_length(scn, cp), spec=scn.encoders,
                                      rng=count_rng, moving=(scn.stereo.axis,)))
        rseeds.append(rs)
        if progress:
            progress(1)
    disp, vdisp, vis = pair_truth(views[0], views[1], spec, cam_poses[0], cam_poses[1])
    geoms = marker_geometry(scn)
    markers = [marker_truth(geoms, spec, p) for p in cam_poses]
    return StereoCapture(radiance, views, disp, vdisp, vis, cam_poses, crane_poses, counts,
                         timestamps, rot, markers, rseeds)


def capture_sway_still(scn: Scenario, renderer: HallRenderer | None = None, *, progress=None) -> SwayCapture:
    """One sway-camera frame of the rope in the scenario's still pose (sequences: harness.render.sequence)."""
    renderer = renderer or HallRenderer(scn)
    pose = reference_pose(scn)
    spec = camera_spec(scn, "sway_camera")
    cam = camera_pose(scn, "sway_camera", pose)
    renderer.set_camera_pose("sway_camera", cam)
    rs = seeds.render_seed(scn.seed, "sway.frame", 0)
    rad = renderer.radiance("sway_camera", spp=scn.render.spp, seed=rs)
    if progress:
        progress(1)
    pos, oid = renderer.truth("sway_camera")
    d = rope_direction(pose.sway_x_deg, pose.sway_y_deg)
    rope = {"sway_x_deg": pose.sway_x_deg, "sway_y_deg": pose.sway_y_deg,
            "rope_length_m": rope_length(scn, pose),
            **rope_line_truth(rope_pivot(scn, pose), d, rope_length(scn, pose), spec, cam)}
    if progress:
        progress(1)
    return SwayCapture([rad], [view_truth(pos, oid, cam)], [0.0], [rope], [rs])
