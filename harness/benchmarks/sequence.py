"""Sequence benchmark: a sway-camera sequence re-rendered by parameter updates against the same
number of warm single-frame renders (the sequence budget: at most 1.1x their cost), with and
without haze, at the preset's spp (the budget holds at the default). ``repeats`` is the number of
clear-air frames (the budget's figure: 100); haze frames cost about 20x as much, so the haze series
has a tenth as many (at least 2)."""
from __future__ import annotations

import time

from harness.render.hall import HallRenderer
from harness.render.sequence import render_sway_sequence
from scenes.scenario import load_preset


def _one(overrides: list[str], n: int, tag: str) -> dict[str, list[float]]:
    scn = load_preset("paper-lab", overrides=[f"sway_sequence.timing.n_frames={n}",
                                              "sway_sequence.initial_sway_x_deg=10", *overrides])
    spp = scn.render.spp
    r = HallRenderer(scn)
    r.radiance("sway_camera", spp=spp, seed=0)  # warm-up
    singles = []
    for i in range(n):
        t0 = time.perf_counter()
        r.radiance("sway_camera", spp=spp, seed=i + 1)
        singles.append((time.perf_counter() - t0) * 1e3)
    frame_times: list[float] = []
    last = [time.perf_counter()]

    def tick(_):
        now = time.perf_counter()
        frame_times.append((now - last[0]) * 1e3)
        last[0] = now

    last[0] = time.perf_counter()
    render_sway_sequence(scn, r, exposure_s=0.004, progress=tick)
    return {f"sequence.{tag}.single_frame": singles, f"sequence.{tag}.sequence_frame": frame_times}


def run(*, repeats: int) -> dict[str, list[float]]:
    n = max(2, repeats if repeats > 1 else 20)
    out = _one([], n, "clear")
    out.update(_one(["haze.enabled=true", "haze.visibility_m=30"], max(2, n // 10), "haze"))
    return out
