"""Timings of the motion-stereo sensor on one core: a 640x480 pair drawn in code, and Middlebury.

Series (ms per repetition): ``stereo.refined.{rectify,dense,markers,total}``,
``stereo.paper.total``, ``stereo.dense.fast`` (the "single" profile), and
``stereo.middlebury.dense`` (Motorcycle, 741x500, 64 levels; skipped without scikit-image).
The pair is drawn with ``tests/sensors/stereo_synth.py``'s scene if that file is importable.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2


def _synthetic_pair():
    tests = Path(__file__).resolve().parents[2] / "tests" / "sensors"
    if str(tests) not in sys.path:
        sys.path.insert(0, str(tests))
    import stereo_synth as S
    p = S.draw_pair(rotation_rad=(0.0015, -0.0012, 0.001))
    return S.calibration(), p.first, p.second


def run(*, repeats: int) -> dict[str, list[float]]:
    from sensors.stereo import DenseMatcherSpec, MotionStereo
    from sensors.stereo.dense import match
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        cal, f1, f2 = _synthetic_pair()
        out: dict[str, list[float]] = {k: [] for k in (
            "stereo.refined.rectify", "stereo.refined.dense", "stereo.refined.markers", "stereo.refined.total",
            "stereo.paper.total", "stereo.dense.fast")}
        refined, paper = MotionStereo(cal, "refined"), MotionStereo(cal, "paper")
        refined.measure(f1, f2)  # warm caches
        fast = DenseMatcherSpec(num_disparities=32, profile="single")
        for _ in range(repeats):
            r = refined.measure(f1, f2)
            t = r.timings_ms
            out["stereo.refined.rectify"].append(t["rectify"])
            out["stereo.refined.dense"].append(t["dense"])
            out["stereo.refined.markers"].append(t["markers_detect"] + t["markers_range"])
            out["stereo.refined.total"].append(t["total"])
            out["stereo.paper.total"].append(paper.measure(f1, f2).timings_ms["total"])
            t0 = time.perf_counter()
            match(f1.image, f2.image, fast)
            out["stereo.dense.fast"].append((time.perf_counter() - t0) * 1e3)
        try:
            from skimage import data
        except ImportError:
            return out
        left, right, _ = data.stereo_motorcycle()
        lg, rg = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY), cv2.cvtColor(right, cv2.COLOR_RGB2GRAY)
        spec = DenseMatcherSpec(num_disparities=64)
        series = out["stereo.middlebury.dense"] = []
        for _ in range(max(3, repeats // 3)):
            t0 = time.perf_counter()
            match(lg, rg, spec)
            series.append((time.perf_counter() - t0) * 1e3)
        return out
    finally:
        cv2.setNumThreads(threads)
