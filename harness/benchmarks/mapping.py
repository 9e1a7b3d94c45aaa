"""Mapping benchmark: fusing one 640x480 pair into a whole-hall map (6 m x 10 m, 5 cm cells), against
the one-pair height map (:func:`sensors.stereo.workspace.height_map`) in the same run. Budget:
fusion <= 10 ms per pair on one core; quote it as the ratio to the one-pair map too. The
default stride (2) and stride 3 (every third pixel each way) are timed.

The pairs are drawn in code: a down-looking camera 2.85 m over a floor with one box, depth noise of
the dense matcher's size (0.03 m), the mapping scan's 0.15 m baseline, 2 % wild mismatches, at a raster of stops that overlap.
"""
from __future__ import annotations

import time

import numpy as np

from harness.benchmarks import one_opencv_thread
from sensors.stereo.contract import BaselineEstimate, StereoCalibration, StereoResult
from sensors.stereo.mapping import FusionConfig, MapFusion, MapGrid
from sensors.stereo.workspace import height_map

_BASELINE_M = 0.15
_CAL = StereoCalibration(fx_px=1081.081, fy_px=1081.081, cx_px=320.0, cy_px=240.0,
                         camera_origin_crane_m=(0.0, 0.0, 2.85))


def _pair(centre_m, rng: np.random.Generator) -> StereoResult:
    v, u = np.mgrid[0:480, 0:640]
    x = (u + 0.5 - 320.0) / 1081.081
    y = (v + 0.5 - 240.0) / 1081.081
    cx, cy, cz = centre_m
    on_box = (np.abs(cx + x * (cz - 0.3) - 3.0) < 0.2) & (np.abs(cy - y * (cz - 0.3) - 5.0) < 0.2)
    depth = np.where(on_box, cz - 0.3, cz) + rng.normal(0.0, 0.03, x.shape)
    wild = rng.random(x.shape) < 0.02
    depth[wild] = rng.uniform(0.5, 4.0, int(wild.sum()))
    d = depth.astype(np.float32)
    be = BaselineEstimate(_BASELINE_M, 1e-5, "encoders", _BASELINE_M, 1e-5)
    return StereoResult("refined", be, (0.0, 0.0, 0.0), (), (), (1081.081 * _BASELINE_M / d).astype(np.float32), d,
                        np.full_like(d, 0.03), {}, tuple(float(c) for c in centre_m))


def run(*, repeats: int) -> dict[str, list[float]]:
    rng = np.random.default_rng(13)
    stops = [(2.4 + 0.6 * (k % 3), 4.4 + 0.6 * (k // 3 % 3), 2.85) for k in range(9)]
    pairs = [_pair(c, rng) for c in stops]
    names = {2: "mapping.fuse_pair_640x480", 3: "mapping.fuse_pair_640x480_stride3"}
    out: dict[str, list[float]] = {n: [] for n in names.values()}
    out["mapping.one_pair_height_map_640x480"] = []
    with one_opencv_thread():
        for i in range(repeats):
            p = pairs[1 + i % (len(pairs) - 1)]
            for stride, name in names.items():
                fusion = MapFusion(MapGrid.covering((0.0, 6.0), (0.0, 10.0), 0.05), _CAL, FusionConfig(stride=stride))
                fusion.add_pair(pairs[0])  # the map already holds a pair: every timed one is checked
                t0 = time.perf_counter()
                fusion.add_pair(p)
                out[name].append((time.perf_counter() - t0) * 1e3)
            t1 = time.perf_counter()
            height_map(p, _CAL, cell_m=0.05, statistic="median")
            out["mapping.one_pair_height_map_640x480"].append((time.perf_counter() - t1) * 1e3)
    return out
