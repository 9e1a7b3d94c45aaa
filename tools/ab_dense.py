"""A/B timing of the dense matcher (Middlebury Motorcycle, 64 levels, one core): the working tree
against a git revision, calls interleaved in one process.

This VM's speed drifts by tens of percent between hours with unchanged code, so an absolute median
from another day says little; the ratio of two medians taken in alternation does.

    .venv/bin/python tools/ab_dense.py REV [--calls 25]
"""
from __future__ import annotations

import argparse
import importlib
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from harness.benchmarks.stereo import load_reference  # noqa: E402
from sensors.stereo import dense as tree_dense  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rev", help="git revision to compare the working tree's dense matcher with")
    p.add_argument("--calls", type=int, default=25, help="calls of each version (alternating)")
    args = p.parse_args()
    from skimage import data
    cv2.setNumThreads(1)
    left, right, _ = data.stereo_motorcycle()
    lg, rg = (cv2.cvtColor(im, cv2.COLOR_RGB2GRAY) for im in (left, right))
    with tempfile.TemporaryDirectory() as tmp:
        load_reference(args.rev, Path(tmp))
        versions = {"tree": tree_dense, args.rev: importlib.import_module("stereo_ref.dense")}
        times: dict[str, list[float]] = {k: [] for k in versions}
        cpu: dict[str, list[float]] = {k: [] for k in versions}
        specs = {k: m.DenseMatcherSpec(num_disparities=64) for k, m in versions.items()}
        for _ in range(args.calls):
            for k, m in versions.items():
                t0, c0 = time.perf_counter(), time.process_time()
                m.match(lg, rg, specs[k])
                times[k].append((time.perf_counter() - t0) * 1e3)
                cpu[k].append((time.process_time() - c0) * 1e3)
    med = {k: float(np.median(v)) for k, v in times.items()}
    med_cpu = {k: float(np.median(v)) for k, v in cpu.items()}
    for k, v in times.items():
        print(f"{k:>12s}: median {med[k]:7.1f} ms  min {min(v):7.1f} ms  CPU time median {med_cpu[k]:7.1f} ms"
              f"  ({len(v)} calls, one core)")
    print(f"ratio tree / {args.rev}: {med['tree'] / med[args.rev]:.3f} wall, "
          f"{med_cpu['tree'] / med_cpu[args.rev]:.3f} CPU time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
