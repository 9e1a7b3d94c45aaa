"""``craneval bench sway``: per-step timings of the rope sway sensor, both modes, and the hand-over.

Frames are synthetic 640x480 8-bit rope images drawn here (textured, vignetted wall, a 10.8 px
rope through the paper-lab pivot, shot and read noise), 16 of them at angles across +-14 deg,
cycled; the sensor is warmed up on them first. OpenCV is held to one thread, so the figures are
one core's. Series [ms], one sample per frame: ``sway.<mode>.<step>`` for the steps in
``SwayReading.timings_ms`` and ``sway.<mode>.total`` (the ``measure`` call, acquisition excluded,
as the paper's steps 2-6); ``sway.handover.publish`` (writing one record to shared memory),
``sway.handover.roundtrip`` (publish over a local datagram socket, a second process echoes it,
read back; one way is about half) and ``sway.handover.seqlock.roundtrip`` (the same through the
shared-memory seqlock slot, both ends spinning: fastest on idle cores, but on a busy 2-core
machine a spinning reader gets descheduled and its median jumps to ~0.5 ms, where the kernel
wakes a blocked datagram reader within tens of microseconds).
"""
from __future__ import annotations

import math
import time

import cv2
import numpy as np

from harness.benchmarks import one_opencv_thread
from sensors.common import Frame
from sensors.handover import SeqlockPublisher, measure_roundtrip
from sensors.sway import RopeSwaySensor, SwayCalibration

PIVOT_PX = (320.0, 240.0 - 1081.081 * 0.6 / 0.8)   # paper-lab sway camera (tests/sensors/rope_synth.py)
ROPE_WIDTH_PX = 10.8
ROI_ROWS = (200, 320)
N_FRAMES = 16


def synthetic_frames(n: int = N_FRAMES, seed: int = 0) -> list[Frame]:
    """``n`` noisy rope frames at angles spread over +-14 deg (a quick drawing, good for timing)."""
    rng = np.random.default_rng(seed)
    h, w = 480, 640
    v, u = np.mgrid[0:h, 0:w].astype(np.float32) + np.float32(0.5)
    tex = cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), 2.5)
    tex /= tex.std()
    rr = ((u - w / 2) ** 2 + (v - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    wall = 0.65 * (1 - 0.15 * rr) * (1 + 0.04 * tex)
    frames = []
    for i, deg in enumerate(np.linspace(-14, 14, n)):
        t = math.radians(deg)
        d = (u - PIVOT_PX[0]) * math.cos(t) - (v - PIVOT_PX[1]) * math.sin(t)
        cov = np.clip(ROPE_WIDTH_PX / 2 + 0.5 - np.abs(d), 0, 1)
        img = cv2.GaussianBlur(wall * (1 - cov) + 0.10 * cov, (0, 0), 0.6)
        e = img * 10_000
        e = e + np.sqrt(e + 64) * rng.standard_normal(e.shape, dtype=np.float32)
        dn = np.clip(np.rint(e * (255 / 10_000)), 0, 255).astype(np.uint8)
        frames.append(Frame(dn, timestamp_s=i * 0.01))
    return frames


def _time_mode(mode: str, frames: list[Frame], repeats: int) -> dict[str, list[float]]:
    sensor = RopeSwaySensor(SwayCalibration(roi_rows=ROI_ROWS, pivot_px=PIVOT_PX), mode=mode)
    for f in frames:
        sensor.measure(f)
    series: dict[str, list[float]] = {}
    total = series.setdefault(f"sway.{mode}.total", [])
    for k in range(repeats):
        f = frames[k % len(frames)]
        t0 = time.perf_counter_ns()
        r = sensor.measure(f)
        total.append((time.perf_counter_ns() - t0) * 1e-6)
        if r:
            for step, ms in r.timings_ms.items():
                if step != "total":
                    series.setdefault(f"sway.{mode}.{step}", []).append(ms)
    return series


def run(*, repeats: int) -> dict[str, list[float]]:
    with one_opencv_thread():
        frames = synthetic_frames()
        out: dict[str, list[float]] = {}
        for mode in ("refined", "paper"):
            out.update(_time_mode(mode, frames, repeats))
        reading = RopeSwaySensor(SwayCalibration(roi_rows=ROI_ROWS, pivot_px=PIVOT_PX)).measure(frames[3])
        with SeqlockPublisher() as pub:
            pub.publish(reading)
            pubs = []
            for _ in range(repeats):
                t0 = time.perf_counter_ns()
                pub.publish(reading)
                pubs.append((time.perf_counter_ns() - t0) * 1e-6)
        out["sway.handover.publish"] = pubs
        out["sway.handover.roundtrip"] = measure_roundtrip(repeats, transport="datagram", payload=reading)
        out["sway.handover.seqlock.roundtrip"] = measure_roundtrip(repeats, transport="seqlock", payload=reading)
        return out
