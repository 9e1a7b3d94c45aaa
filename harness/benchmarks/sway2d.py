"""``craneval bench sway2d``: time per frame of the 2-axis down-looking sway sensor, tracked and searching.

Frames are drawn here (a quick drawing, good for timing; the exact oracle is the tests' renderer):
the disc-and-marker target (:class:`sensors.sway.TargetPattern`) on a dark floor, anti-aliased
discs at the pinhole projection of the hook on an elliptical 2-axis sway path (10 x 7 deg), shot
and read noise, 8 bit. Two cameras of the same field of view: 640x480 (f = 700 px) and 1920x1200
(f = 2100 px), rope 2 m (the largest target image) and 10 m. 32 frames per path, cycled in order,
so the tracker follows the target as it would in a stream. OpenCV is held to one thread: one core.

Series [ms], one sample per ``measure`` call:

* ``sway2d.<W>x<H>.<L>m.window``: tracked frames (search window around the predicted position);
* ``sway2d.<W>x<H>.<L>m.full``: the sensor reset before every frame (whole-frame search first);
* ``... .cpu``: the same calls' thread CPU time (what a busy machine's descheduling leaves out);
* ``sway2d.reference.refined_rope``: the 1-axis refined rope sensor on ``craneval bench sway``'s
  frames, measured interleaved with the above, so that a shared machine's drift cancels in the
  ratio of medians (quote ratios against it, not a single absolute figure).
"""
from __future__ import annotations

import math
import time

import cv2
import numpy as np

from harness.benchmarks.sway import PIVOT_PX, ROI_ROWS, synthetic_frames
from sensors.common import Frame
from sensors.sway import (DownlookCalibration, DownlookSwaySensor, RopeSwaySensor, SwayCalibration,
                          TargetPattern)

CAMERAS = {"640x480": (640, 480, 700.0), "1920x1200": (1920, 1200, 2100.0)}
LENGTHS_M = (2.0, 10.0)
N_FRAMES = 32
BLACK_DN, TARGET_DN, FLOOR_DN = 8.0, 200.0, 3.0


def _draw(w: int, h: int, f: float, sway_x_deg: float, sway_y_deg: float, length_m: float,
          rng: np.random.Generator) -> np.ndarray:
    """The target straight below the camera (nominal mounting: image right = +x, image down = -y)."""
    pat = TargetPattern()
    d = np.array([math.tan(math.radians(sway_x_deg)), math.tan(math.radians(sway_y_deg)), -1.0])
    d *= length_m / np.linalg.norm(d)
    u0, v0 = w / 2 + f * d[0] / -d[2], h / 2 - f * d[1] / -d[2]
    r_px = f * pat.radius_m / length_m
    v, u = np.mgrid[0:h, 0:w].astype(np.float32) + np.float32(0.5)
    cov = np.clip(r_px + 0.5 - np.hypot(u - u0, v - v0), 0, 1)
    um = u0 + f * pat.marker_offset_m / length_m
    cov += np.clip(f * pat.marker_radius_m / length_m + 0.5 - np.hypot(u - um, v - v0), 0, 1)
    e = (FLOOR_DN + (TARGET_DN - FLOOR_DN) * cov) * 10.0                 # electrons, K = 0.1 DN/e
    e = rng.poisson(e).astype(np.float32)
    dn = BLACK_DN + 0.1 * e + 2.0 * rng.standard_normal(e.shape, dtype=np.float32)
    return np.clip(np.rint(dn), 0, 255).astype(np.uint8)


def frames_for(camera: str, length_m: float, n: int = N_FRAMES, seed: int = 0) -> list[Frame]:
    """``n`` frames around one elliptical sway period, timestamps at 50 Hz."""
    w, h, f = CAMERAS[camera]
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        ph = 2 * math.pi * k / n
        out.append(Frame(_draw(w, h, f, 10.0 * math.cos(ph), 7.0 * math.sin(ph), length_m, rng), k * 0.02))
    return out


def calibration_for(camera: str) -> DownlookCalibration:
    w, h, f = CAMERAS[camera]
    return DownlookCalibration(fx=f, fy=f, cx=w / 2, cy=h / 2, width_px=w, height_px=h, black_level_dn=BLACK_DN)


def _timed(fn, cpu: list[float] | None = None) -> float:
    """Wall time of ``fn()`` [ms]; its thread CPU time is appended to ``cpu`` (robust to a busy machine)."""
    c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
    fn()
    t1, c1 = time.perf_counter_ns(), time.thread_time_ns()
    if cpu is not None:
        cpu.append((c1 - c0) * 1e-6)
    return (t1 - t0) * 1e-6


def run(*, repeats: int) -> dict[str, list[float]]:
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        rope_frames = synthetic_frames()
        rope = RopeSwaySensor(SwayCalibration(roi_rows=ROI_ROWS, pivot_px=PIVOT_PX))
        out: dict[str, list[float]] = {"sway2d.reference.refined_rope": [], "sway2d.reference.refined_rope.cpu": []}
        ref_cpu = out["sway2d.reference.refined_rope.cpu"]
        for camera in CAMERAS:
            for length in LENGTHS_M:
                frames = frames_for(camera, length)
                sensor = DownlookSwaySensor(calibration_for(camera))
                for fr in frames:                          # warm up and start the track
                    sensor.measure(fr)
                key = f"sway2d.{camera}.{length:g}m"
                win, full = out.setdefault(f"{key}.window", []), out.setdefault(f"{key}.full", [])
                win_cpu, full_cpu = out.setdefault(f"{key}.window.cpu", []), out.setdefault(f"{key}.full.cpu", [])
                fresh = DownlookSwaySensor(calibration_for(camera))
                for k in range(repeats):
                    # time stamps keep increasing, so the tracker sees a continuing stream
                    f = frames[k % len(frames)]
                    f = Frame(f.image, f.timestamp_s + (k // len(frames) + 1) * len(frames) * 0.02)
                    win.append(_timed(lambda: sensor.measure(f), win_cpu))
                    fresh.reset()
                    full.append(_timed(lambda: fresh.measure(f), full_cpu))
                    rf = rope_frames[k % len(rope_frames)]
                    out["sway2d.reference.refined_rope"].append(_timed(lambda: rope.measure(rf), ref_cpu))
        return out
    finally:
        cv2.setNumThreads(threads)
