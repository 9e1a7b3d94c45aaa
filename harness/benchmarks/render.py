"""Render benchmark: one warm 640x480 view of the paper-lab hall (64 spp, no haze), and the exact
truth pass. The render budget: <= 2 s for the view and <= 0.5 s for the truth pass on this 2-core
machine with the CPU backend."""
from __future__ import annotations

import time

from harness.render.hall import HallRenderer
from scenes.scenario import load_preset


def run(*, repeats: int) -> dict[str, list[float]]:
    scn = load_preset("paper-lab", overrides=["render.spp=64"])
    r = HallRenderer(scn)
    r.radiance("stereo_camera", spp=64, seed=0)  # warm-up: kernel compilation
    r.truth("stereo_camera")
    out: dict[str, list[float]] = {"render.stereo_view_64spp": [], "render.truth_pass": [],
                                   "render.sway_view_64spp": []}
    for i in range(repeats):
        t0 = time.perf_counter()
        r.radiance("stereo_camera", spp=64, seed=i + 1)
        t1 = time.perf_counter()
        r.truth("stereo_camera")
        t2 = time.perf_counter()
        r.radiance("sway_camera", spp=64, seed=i + 1)
        t3 = time.perf_counter()
        out["render.stereo_view_64spp"].append((t1 - t0) * 1e3)
        out["render.truth_pass"].append((t2 - t1) * 1e3)
        out["render.sway_view_64spp"].append((t3 - t2) * 1e3)
    return out
