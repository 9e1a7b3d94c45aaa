"""Scene-build benchmark: what 200 seeded goods add to building the industrial bay.

Times, per repeat and for both the empty bay and the bay with 200 goods (a fresh seed each repeat,
so no cache helps): validating the scenario with its feasibility checks and the placement
(``load``), building the scene dict (``dict``), and Mitsuba loading it (``mitsuba``). The budget
is on the difference: <= 1 s added. No lux meter and no render (those do not depend on the count).
"""
from __future__ import annotations

import time

from harness.render.adapter import load_scene, release
from scenes.hall import scene_dict
from scenes.rig import reference_pose
from scenes.scenario import load_preset

#: 200 goods over the whole bay: 2 containers, 4 racks, 120 smaller coils, 74 pallets.
GOODS_200 = ["objects.procedural.region_m=[0.5, 0.5, 19.5, 39.5]", "objects.procedural.clearance_m=0.3",
             "objects.procedural.coils.count=120", "objects.procedural.coils.diameter_m=[0.6, 1.0]",
             "objects.procedural.coils.width_m=[0.5, 1.0]", "objects.procedural.pallets.count=74"]


def _build(preset: str, overrides: list[str]) -> tuple[float, float, float]:
    t0 = time.perf_counter()
    scn = load_preset(preset, overrides=overrides)
    t1 = time.perf_counter()
    d = scene_dict(scn, reference_pose(scn))
    t2 = time.perf_counter()
    s = load_scene(d)
    t3 = time.perf_counter()
    release(s)
    return t1 - t0, t2 - t1, t3 - t2


def run(*, repeats: int) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {f"objects.{w}_{p}": [] for w in ("empty", "goods200")
                                   for p in ("load", "dict", "mitsuba", "total")}
    _build("industrial-bay", [])  # warm-up: imports, textures, Mitsuba's first scene
    for i in range(repeats):
        for what, preset, ov in (("empty", "industrial-bay", [f"seed={i + 1}"]),
                                 ("goods200", "coil-store", [f"seed={i + 1}", *GOODS_200])):
            times = _build(preset, ov)
            for part, t in zip(("load", "dict", "mitsuba"), times):
                out[f"objects.{what}_{part}"].append(t * 1e3)
            out[f"objects.{what}_total"].append(sum(times) * 1e3)
    return out
