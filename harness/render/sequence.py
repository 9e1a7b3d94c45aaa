"""Sway-camera frame sequences: the pendulum drives the rope, frames re-render by parameter updates.

Each frame integrates its exposure window: ``timing.blur_samples`` sub-frames at distinct times and
seeds are averaged (Mitsuba 3.9 has no motion blur), the samples per pixel split among them. The
scene is built once; every frame only updates transforms (``mi.traverse``), so nothing recompiles.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness import seeds
from harness.render.hall import HallRenderer
from scenes.camera import project
from scenes.hall import moving_transforms
from scenes.motion import FrameSchedule, frame_schedule
from scenes.pendulum import PendulumSpec, RopeTrajectory, simulate_pendulum
from scenes.rig import CranePose, camera_pose, camera_spec, rope_direction, rope_pivot, sway_pendulum_spec
from scenes.scenario import Scenario


@dataclass
class SwaySequence:
    """Rendered frames (N, H, W, 3) linear radiance and the truth at each frame's mid-exposure."""

    radiance: np.ndarray
    schedule: FrameSchedule
    truth: dict          # JSON-able: per-frame lists


def pendulum_spec(scn: Scenario) -> PendulumSpec:
    return sway_pendulum_spec(scn)


def crane_pose_at(traj: RopeTrajectory, idx) -> CranePose:
    return CranePose(trolley_x_m=float(traj.trolley_x_m[idx]), bridge_y_m=float(traj.bridge_y_m[idx]),
                     sway_x_deg=float(traj.sway_x_deg[idx]), sway_y_deg=float(traj.sway_y_deg[idx]),
                     rope_length_m=float(traj.length_m[idx]))


def plan(scn: Scenario, *, exposure_s: float) -> tuple[FrameSchedule, RopeTrajectory, RopeTrajectory]:
    """Frame schedule, the trajectory at every sub-frame time (N, S) and at mid-exposure (N,)."""
    sched = frame_schedule(scn.sway_sequence.timing, exposure_s=exposure_s)
    spec = pendulum_spec(scn)
    return sched, simulate_pendulum(spec, sched.subframe_times_s), simulate_pendulum(spec, sched.timestamp_s)


def frame_truth(scn: Scenario, pose: CranePose) -> dict:
    spec = camera_spec(scn, "sway_camera")
    cam = camera_pose(scn, "sway_camera", pose)
    p = rope_pivot(scn, pose)
    d = rope_direction(pose.sway_x_deg, pose.sway_y_deg)
    p0, p1 = project(spec, cam, p), project(spec, cam, p + d * pose.rope_length_m)
    return {"sway_x_deg": pose.sway_x_deg, "sway_y_deg": pose.sway_y_deg, "rope_length_m": pose.rope_length_m,
            "trolley_x_m": pose.trolley_x_m, "bridge_y_m": pose.bridge_y_m,
            "pivot_px": p0.tolist(), "end_px": p1.tolist(),
            "image_angle_deg": float(np.degrees(np.arctan2(*(p1 - p0))))}


def set_crane_pose(renderer: HallRenderer, scn: Scenario, pose: CranePose) -> None:
    renderer.set_shape_transforms(moving_transforms(scn, pose))
    renderer.set_camera_pose("sway_camera", camera_pose(scn, "sway_camera", pose))


def render_sway_sequence(scn: Scenario, renderer: HallRenderer, *, exposure_s: float,
                         progress=None) -> SwaySequence:
    sched, sub, mid = plan(scn, exposure_s=exposure_s)
    n, S = sched.subframe_times_s.shape
    spp_sub = max(1, scn.render.spp // S)
    spec = camera_spec(scn, "sway_camera")
    out = np.zeros((n, spec.height_px, spec.width_px, 3), np.float32)
    truth = []
    for i in range(n):
        acc = np.zeros(out.shape[1:], np.float64)
        renderer.set_exposure_window(float(sched.start_s[i]), float(sched.end_s[i]))
        for s in range(S):
            set_crane_pose(renderer, scn, crane_pose_at(sub, (i, s)))
            acc += renderer.radiance("sway_camera", spp=spp_sub,
                                     seed=seeds.render_seed(scn.seed, "sway.frame", i, s))
        out[i] = acc / S
        truth.append(frame_truth(scn, crane_pose_at(mid, i)))
        if progress:
            progress(1)
    keys = truth[0].keys()
    table = {k: [t[k] for t in truth] for k in keys}
    table.update(timestamp_s=sched.timestamp_s.tolist(), exposure_start_s=sched.start_s.tolist(),
                 exposure_end_s=sched.end_s.tolist(), spp_per_subframe=spp_sub, blur_samples=S)
    return SwaySequence(out, sched, table)
