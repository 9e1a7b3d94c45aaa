"""Timings of the motion-stereo sensor on one core: a 640x480 pair drawn in code, and Middlebury.

Series (ms per repetition), refined mode by lap (``StereoResult.timings_ms``):
``stereo.refined.check`` (frame checks), ``.rectify`` (features, rotation fit, warp), ``.dense``
(the sensor's "fast" profile, 32 levels), ``.markers`` (board detection in both views, pairing,
column fits and ranging: ``markers_detect + markers_range``), ``.baseline`` (staff and fusion),
``.depth`` and ``.total``; ``stereo.paper.total``; ``stereo.dense.fast`` and
``stereo.dense.accurate`` (the "fast" and "two_costs" profiles on the raw pair, 32 levels);
``stereo.middlebury.dense`` (Motorcycle, 741x500, 64 levels, "two_costs": the profile the
Middlebury test asserts; skipped without scikit-image).
The pair is drawn with ``tests/sensors/stereo_synth.py``'s paper-lab scene (2 mrad-class rotation).

Before/after on one machine: ``python -m harness.benchmarks.stereo --ab <git ref> [--repeats N]``
loads ``sensors/stereo`` as it was at that commit next to the working tree's and times both on
the same pair, interleaved in one process (the machines are shared, so only such a comparison
means much); it prints each lap's medians and their ratio. ``--cpu`` times the laps in process CPU
time (one core's work, less inflated by the other jobs than the wall clock).
"""
from __future__ import annotations

import argparse
import importlib
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from harness.benchmarks import one_opencv_thread

REPO = Path(__file__).resolve().parents[2]
#: Laps of the refined mode reported as series (``markers`` is detection + ranging).
LAPS = ("check", "rectify", "dense", "markers", "baseline", "depth", "total")


def _synthetic_pair():
    tests = REPO / "tests" / "sensors"
    if str(tests) not in sys.path:
        sys.path.insert(0, str(tests))
    import stereo_synth as S
    p = S.draw_pair(rotation_rad=(0.0015, -0.0012, 0.001))
    return S.calibration(), p.first, p.second


def _laps(timings_ms: dict) -> dict[str, float]:
    t = dict(timings_ms)
    t["markers"] = t.get("markers_detect", 0.0) + t.get("markers_range", 0.0)
    return {k: float(t[k]) for k in LAPS if k in t}


def run(*, repeats: int) -> dict[str, list[float]]:
    from sensors.stereo import DenseMatcherSpec, MotionStereo
    from sensors.stereo.dense import match
    with one_opencv_thread():
        cal, f1, f2 = _synthetic_pair()
        out: dict[str, list[float]] = {f"stereo.refined.{k}": [] for k in LAPS}
        out.update({"stereo.paper.total": [], "stereo.dense.fast": [], "stereo.dense.accurate": []})
        refined, paper = MotionStereo(cal, "refined"), MotionStereo(cal, "paper")
        refined.measure(f1, f2)  # warm caches
        fast = DenseMatcherSpec(num_disparities=32, profile="fast")
        accurate = DenseMatcherSpec(num_disparities=32, profile="two_costs")
        for _ in range(repeats):
            for k, v in _laps(refined.measure(f1, f2).timings_ms).items():
                out[f"stereo.refined.{k}"].append(v)
            out["stereo.paper.total"].append(paper.measure(f1, f2).timings_ms["total"])
            for name, spec in (("fast", fast), ("accurate", accurate)):
                t0 = time.perf_counter()
                match(f1.image, f2.image, spec)
                out[f"stereo.dense.{name}"].append((time.perf_counter() - t0) * 1e3)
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


def load_reference(ref: str, into: Path):
    """``sensors/stereo`` at git commit ``ref`` as the package ``stereo_ref`` under ``into``."""
    listing = subprocess.run(["git", "-C", str(REPO), "ls-tree", "--name-only", f"{ref}:sensors/stereo"],
                             capture_output=True, text=True)
    if listing.returncode != 0:
        raise SystemExit(f"cannot list sensors/stereo at {ref!r}: {listing.stderr.strip()}")
    pkg = into / "stereo_ref"
    pkg.mkdir(parents=True, exist_ok=True)
    for name in listing.stdout.split():
        if not name.endswith(".py"):
            continue
        src = subprocess.run(["git", "-C", str(REPO), "show", f"{ref}:sensors/stereo/{name}"],
                             capture_output=True, text=True, check=True).stdout
        (pkg / name).write_text(re.sub(r"\bsensors\.stereo\b", "stereo_ref", src))
    if str(into) not in sys.path:
        sys.path.insert(0, str(into))
    return importlib.import_module("stereo_ref")


def ab(ref: str, *, repeats: int = 21, cpu: bool = False) -> dict[str, tuple[float, float]]:
    """Median lap times [ms] of the stereo sensor at ``ref`` and in the working tree, interleaved.

    ``cpu=True`` switches both sensors' lap clocks to the process's CPU time: what one core spends,
    less sensitive to the other jobs on a shared machine than the wall clock.
    """
    import sensors.stereo.sensor as work_sensor
    from sensors.stereo import MotionStereo
    clocks = []
    with one_opencv_thread():
        try:
            cal, f1, f2 = _synthetic_pair()
            with tempfile.TemporaryDirectory() as tmp:
                old = load_reference(ref, Path(tmp))
                if cpu:
                    cpu_clock = type("CpuClock", (), {"perf_counter": staticmethod(time.process_time)})
                    for mod in (work_sensor, importlib.import_module("stereo_ref.sensor")):
                        clocks.append((mod, mod.time))
                        mod.time = cpu_clock
                fields = old.StereoCalibration.__dataclass_fields__
                old_cal = old.StereoCalibration(**{k: getattr(cal, k) for k in fields if hasattr(cal, k)})
                sensors = {"ref": old.MotionStereo(old_cal), "work": MotionStereo(cal)}
                series = {name: {k: [] for k in LAPS} for name in sensors}
                for s in sensors.values():
                    s.measure(f1, f2)
                for _ in range(repeats):
                    for name, s in sensors.items():
                        for k, v in _laps(s.measure(f1, f2).timings_ms).items():
                            series[name][k].append(v)
            return {k: (float(np.median(series["ref"][k])), float(np.median(series["work"][k]))) for k in LAPS}
        finally:
            for mod, clock in clocks:
                mod.time = clock


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ab", metavar="REF", required=True, help="git commit to compare the working tree with")
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--cpu", action="store_true", help="time the laps in process CPU time instead of wall time")
    args = ap.parse_args(argv)
    res = ab(args.ab, repeats=args.repeats, cpu=args.cpu)
    print(f"{'lap [ms, median]':18s}{args.ab[:10]:>10s}{'working':>10s}{'ratio':>8s}")
    for k, (a, b) in res.items():
        print(f"{k:18s}{a:10.2f}{b:10.2f}{b / a:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
