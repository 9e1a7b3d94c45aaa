"""Measure the production modules (refined mode) on a preset: marker range errors and 2-sigma
coverage over seeded stereo pairs, and the sway RMSE over a free sway (harness/experiment/trials.py).

    PYTHONPATH=. python tools/measure_anycrane.py industrial-bay --pairs 10 --scale 0.5 --spp 16 [--sway]

``PYTHONPATH=.``: the shared venv would otherwise import the main checkout's packages.
``-s key=value`` (repeatable) overrides the preset, as on the command line of ``craneval``.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

from harness.experiment.spec import experiment_from_mapping
from harness.experiment.trials import free_sway_overrides, stereo_trials, summarise_markers, sway_trial


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("preset")
    ap.add_argument("--pairs", type=int, default=10)
    ap.add_argument("--scale", type=float, default=0.5, help="render.resolution_scale")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--seed", type=int, default=20240404)
    ap.add_argument("--sway", action="store_true", help="also a free sway from 10 deg, 12 frames at 3 Hz")
    ap.add_argument("--sway-scale", type=float, default=1.0)
    ap.add_argument("-s", action="append", default=[])
    a = ap.parse_args()
    t0 = time.time()
    if a.pairs:
        outs = stereo_trials(a.preset, n_pairs=a.pairs, seed=a.seed, resolution_scale=a.scale, spp=a.spp, extra=a.s)
        n = len(experiment_from_mapping({"preset": a.preset}, overrides=a.s).scenario.markers.markers)
        for o in outs:
            ms = o.details.get("markers", [])
            print(o.details.get("stereo.reason"), [round(m.get("error_pct", np.nan), 3) for m in ms],
                  [round(m["error_m"] / m["uncertainty_m"], 2) for m in ms if "error_m" in m], o.details.get("baseline"))
        print("STEREO", summarise_markers(outs, n).line())
    if a.sway:
        ov = free_sway_overrides(initial_sway_deg=10.0, n_frames=12, frame_rate_hz=3.0, blur_samples=2)
        _, out = sway_trial(a.preset, resolution_scale=a.sway_scale, spp=a.spp, extra=ov + a.s)
        print("SWAY", json.dumps({"metrics": out.metrics, "counts": out.counts}))
        print("error [deg]", np.round(np.asarray(out.details["sway_est_deg"]) - out.details["sway_true_deg"], 4).tolist())
    print(f"wall {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
