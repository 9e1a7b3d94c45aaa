"""``craneval paper``: the paper's experiments re-run in the synthetic hall and set beside its numbers.

What one run does (its size is a :class:`PaperPlan`, ``PLANS["default"]`` or ``PLANS["quick"]``):

* **Tab. 2** — the six markers ranged from stereo pairs taken at several trolley start positions,
  each pair with its own seed, once on a level rail and once with a camera yaw of 1 mrad between
  the shots (the error source that ``shared/notes/paper.md`` §1 reads out of the paper's numbers).
  Every pair is rendered once; both modes of the stereo module measure the same DN images.
* **Fig. 4/5** — eq. (2)'s band at ±0.5 px and ours against distance, with the markers on it.
* **Fig. 7** — a free sway from 10°: the true and the measured angle per frame in both modes.
* **Tab. 3** — per-step timing of the sway module over 500 frames (``harness.benchmarks.sway``),
  and the stereo module's time per rendered pair.

Everything lands in one directory that appears only when complete: ``summary.json`` (keys and
units: README, "summary.json"), ``index.html`` (:mod:`harness.report.paper`), the figures, and the
rendered inputs (the DN images the modules saw, radiance EXR of the first pair and sway frame).
"""
from __future__ import annotations

import csv
import gc
import math
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from harness.benchmarks import one_opencv_thread
from harness.errors import UsageError
from harness.paper.plan import (
    MODES,
    PAPER_K_PX_M,
    PAPER_TAB2,
    PAPER_TAB2_RMS_REL_PCT,
    PAPER_TAB3,
    PAPER_TAB3_TOTAL_MS,
    RAIL_TEXT,
    RAILS,
    PaperPlan,
    plan_experiments,
)
from harness.paper.stats import (
    PairResult,
    fit_uncertainty_model,
    stereo_mode_summary,
    sway_statistics,
)
from harness.progress import Progress
from harness.provenance import git_commit, software_versions

#: Bump when a key of summary.json changes meaning or goes away.
SUMMARY_FORMAT_VERSION = 1


def _scene_part(exp) -> dict:
    """What the stereo renderer's loaded scene depends on: the scenario less seed, name and the
    stereo capture plan (those only move the camera and pick render seeds)."""
    from scenes.spec import to_dict
    d = to_dict(exp.scenario)
    for k in ("seed", "name", "stereo"):
        d.pop(k, None)
    return d


def _with_mode(exp, mode: str):
    return replace(exp, modules=replace(exp.modules, stereo_mode=mode, sway_mode=mode))


def _run_stereo(stereo_exps: dict, bar) -> tuple[list[PairResult], dict]:
    from harness.experiment.pipeline import evaluate_stereo, stereo_frames
    from harness.render.capture import capture_stereo
    from harness.render.hall import HallRenderer
    from harness.render.renders import stereo_renders
    base = stereo_exps["level", 0]
    part = _scene_part(base)
    odd = [k for k, e in stereo_exps.items() if _scene_part(e) != part]
    if odd:  # an override that changes the hall would make one renderer wrong for the others
        raise UsageError(f"stereo conditions {odd} differ from the first beyond seed and stereo.*")
    renderer = HallRenderer(base.scenario)
    pairs, inputs = [], {}
    for (rail, k), exp in stereo_exps.items():
        bar.set_description(f"stereo {rail} {k + 1}/{sum(1 for r, _ in stereo_exps if r == rail)}")
        cap = capture_stereo(exp.scenario, renderer, exposure_s=exp.stereo_sensor.exposure_s,
                             progress=lambda n: bar.update(n))
        renders = stereo_renders(exp, renderer, cap)
        est, reason, ms = {}, {}, {}
        with one_opencv_thread():
            for mode in MODES:
                out = evaluate_stereo(_with_mode(exp, mode), renders)
                est[mode] = {r["id"]: (r["range_est_m"], r["uncertainty_m"])
                             for r in out.details.get("markers", []) if "range_est_m" in r}
                reason[mode] = out.details.get("stereo.reason")
                ms[mode] = out.timings_ms["stereo.total"]
        pairs.append(PairResult(rail, k, exp.scenario.seed, exp.scenario.stereo.trolley_start_offset_m,
                                cap.rotation_rad.tolist(), {m["id"]: m["range_m"] for m in cap.markers[0]},
                                est, reason, ms))
        # the same seeded camera noise as the frames evaluate_stereo measured
        inputs[rail, k] = ([f.image for f in stereo_frames(exp, renders)],
                           cap.radiance if (rail, k) == ("level", 0) else None, exp.stereo_sensor.bit_depth)
    del renderer  # free this scene before the sway renderer loads its own
    gc.collect()
    return pairs, inputs


def _run_sway(exp, bar) -> tuple[dict, dict]:
    from harness.experiment.pipeline import evaluate_sway, render_sway, sway_frames
    bar.set_description("sway frames")
    renders = render_sway(exp, progress=lambda n: bar.update(n))
    truth = renders.truth["sway"]
    results, series = {}, {"timestamp_s": list(truth["timestamp_s"]), "true_deg": list(truth["sway_x_deg"])}
    with one_opencv_thread():
        for mode in MODES:
            out = evaluate_sway(_with_mode(exp, mode), renders)
            stats = sway_statistics(out.details["sway_true_deg"], out.details["sway_est_deg"])
            stats["failures"] = {k.removeprefix("sway.no_measurement."): v for k, v in out.counts.items()
                                 if k.startswith("sway.no_measurement.")}
            stats["latency_ms_median_rendered"] = float(np.median(out.details["latency_ms"]))
            results[mode] = stats
            series[f"{mode}_deg"] = list(out.details["sway_est_deg"])
    frames = [f.image for f in sway_frames(exp, renders)]
    return results, {"series": series, "frames": frames, "radiance0": renders.arrays["sway/radiance"][0],
                     "bit_depth": exp.sway_sensor.bit_depth}


def _timing(plan: PaperPlan, pairs: list[PairResult], bar) -> dict:
    """Tab. 3 from the sway benchmark's series, and the stereo module's ms per rendered pair."""
    from harness.benchmarks import sway as sway_bench
    bar.set_description(f"timing ({plan.timing_frames} frames per mode)")
    series = sway_bench.run(repeats=plan.timing_frames)

    def stats(a) -> dict:
        a = np.asarray(a, float)
        return {"median_ms": float(np.median(a)), "mean_ms": float(a.mean()),
                "sd_ms": float(a.std(ddof=1)) if a.size > 1 else 0.0, "min_ms": float(a.min()),
                "max_ms": float(a.max()), "n": int(a.size)}

    one_way = np.asarray(series["sway.handover.roundtrip"], float) / 2
    out = {}
    for mode in MODES:
        steps = {s: stats(series[f"sway.{mode}.{s}"]) for s in ("roi", "threshold", "edges", "geometry")}
        steps["handover"] = stats(one_way)
        total = stats(series[f"sway.{mode}.total"])
        stereo_ms = [p.total_ms[mode] for p in pairs]
        out[mode] = {"sway_ms_per_frame_median": total["median_ms"], "sway_ms_per_frame": total,
                     "sway_steps_ms": steps,
                     "sway_steps_2_to_6_median_ms": float(sum(s["median_ms"] for s in steps.values())),
                     "stereo_ms_per_pair_median": float(np.median(stereo_ms)), "stereo_pairs_timed": len(stereo_ms)}
    out["frames_per_mode"] = plan.timing_frames
    out["source"] = ("harness.benchmarks.sway on its synthetic 640x480 rope frames, OpenCV on one thread; "
                     "step 6 = half the datagram round trip to a second process; stereo = measure() on the "
                     "rendered pairs of Tab. 2, OpenCV on one thread")
    return out


def _git_commit() -> dict:
    sha, dirty = git_commit()
    return {"commit": sha, "dirty": dirty}


def _write_png(path: Path, dn: np.ndarray) -> None:
    import cv2
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), dn if dn.ndim == 2 else dn[..., ::-1]):
        raise UsageError(f"cannot write {path}")


def _write_inputs(tmp: Path, stereo_inputs: dict, sway: dict) -> dict:
    """The rendered inputs; returns relative path -> meaning (for the page and summary.json)."""
    from harness.io.exr import write_exr
    files = {}
    for (rail, k), (dn, radiance, bits) in stereo_inputs.items():
        for v in range(2):
            name = f"inputs/stereo/{rail}_{k:02d}_view{v}_dn.png"
            _write_png(tmp / name, dn[v])
            files[name] = f"stereo pair {k} ({RAIL_TEXT[rail]}), view {v}: the DN image the modules measured ({bits}-bit)"
            if radiance is not None:
                name = f"inputs/stereo/{rail}_{k:02d}_view{v}.exr"
                write_exr(tmp / name, {"RGB": radiance[v]})
                files[name] = f"stereo pair {k} ({RAIL_TEXT[rail]}), view {v}: linear RGB radiance (Y = cd/m^2 scale)"
    for i, dn in enumerate(sway["frames"]):
        name = f"inputs/sway/frame_{i:04d}_dn.png"
        _write_png(tmp / name, dn)
        files[name] = f"sway frame {i}: the DN image the modules measured ({sway['bit_depth']}-bit)"
    write_exr(tmp / "inputs/sway/frame_0000.exr", {"RGB": sway["radiance0"]})
    files["inputs/sway/frame_0000.exr"] = "sway frame 0: linear RGB radiance (Y = cd/m^2 scale)"
    return files


def _write_tables(tmp: Path, pairs: list[PairResult], series: dict) -> None:
    with open(tmp / "stereo_pairs.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["rail", "pair", "seed", "trolley_start_offset_m", "mode", "marker", "range_true_m",
                    "range_est_m", "uncertainty_m", "error_pct", "pair_failure"])
        for p in pairs:
            for mode in MODES:
                for mid, t in p.true_range_m.items():
                    e = p.est[mode].get(mid)
                    w.writerow([p.rail, p.index, p.seed, f"{p.trolley_start_offset_m:.4f}", mode, mid, f"{t:.5f}",
                                "" if e is None else f"{e[0]:.5f}", "" if e is None else f"{e[1]:.5f}",
                                "" if e is None else f"{100 * (e[0] - t) / t:.4f}", p.reason[mode] or ""])
    with open(tmp / "sway_series.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        keys = ["timestamp_s", "true_deg"] + [f"{m}_deg" for m in MODES]
        w.writerow(keys)
        for row in zip(*(series[k] for k in keys)):
            w.writerow(["" if not math.isfinite(v) else f"{v:.6f}" for v in row])


def run_paper(out_dir: str | Path, *, plan: PaperPlan, overrides=(), force: bool = False,
              threads: int | None = None, command: str | None = None) -> dict:
    """Run the replication into ``out_dir`` (appears only when complete); returns summary.json's content.
    (About 80 lines: one short block per part of the job, in the order summary.json lists them.)

    ``overrides`` (``key=value``, TOML values) apply to every experiment after the plan's own.
    An existing ``out_dir`` is a UsageError unless ``force``; it is checked, and every experiment
    validated, before anything renders.
    """
    from harness.benchmarks.runner import machine_description
    from harness.experiment.calibration import stereo_calibration
    from harness.io.atomic import atomic_directory, write_json
    from harness.render import backend
    from harness.report import paper as report_paper

    t0 = time.perf_counter()
    started_at = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    out_dir, overrides = Path(out_dir), list(overrides)
    if out_dir.exists() and not force:
        raise UsageError(f"{out_dir} already exists; pass --force to replace it")
    stereo_exps, sway_exp, used = plan_experiments(plan, overrides)
    from harness.render.memory import check_renderable
    check_renderable([e.scenario for e in stereo_exps.values()] + [sway_exp.scenario])
    backend.mitsuba(threads=threads)
    total = 4 * len(stereo_exps) + plan.sway_frames + 2
    with Progress(total, "craneval paper", unit="pass") as bar:
        pairs, stereo_inputs = _run_stereo(stereo_exps, bar)
        sway, sway_data = _run_sway(sway_exp, bar)
        timing = _timing(plan, pairs, bar)
        bar.update(1)
        bar.set_description("writing")
        cal = stereo_calibration(stereo_exps["level", 0].scenario)
        k_px_m = stereo_exps["level", 0].scenario.stereo.baseline_m * cal.fx_px
        stereo = {}
        for mode in MODES:
            by_rail = {rail: stereo_mode_summary([p for p in pairs if p.rail == rail], mode) for rail in RAILS}
            stereo[mode] = {**by_rail["level"], "rotated": {**by_rail["rotated"],
                                                            "rotation_mrad": list(RAILS["rotated"])}}
        found = [r for r in stereo["refined"]["markers"] if r["pairs_found"]]
        stereo["refined"]["uncertainty_model"] = {
            **(fit_uncertainty_model([r["range_true_m"] for r in found], [r["uncertainty_m"] for r in found], k_px_m)
               if found else {"baseline_rel": 0.0, "disparity_sigma_px": 0.0, "k_px_m": float(k_px_m)}),
            "fitted_on_markers": len(found)}
        summary = {
            "format_version": SUMMARY_FORMAT_VERSION,
            "kind": "craneval paper",
            "plan": asdict(plan),
            "stereo": stereo,
            "sway": sway,
            "timing": timing,
            "paper_reference": {
                "tab2": [asdict(m) for m in PAPER_TAB2], "tab2_rms_rel_pct": PAPER_TAB2_RMS_REL_PCT,
                "tab3_ms": {k: dict(zip(("label", "mean", "sd", "min", "max"), v)) for k, v in PAPER_TAB3.items()},
                "tab3_total_ms": PAPER_TAB3_TOTAL_MS, "k_px_m": PAPER_K_PX_M,
                "eq2_disparity_step_px": 0.5,
            },
            "provenance": {
                "command": command or "craneval paper",
                "started_at": started_at,
                "software": software_versions(),
                "git": _git_commit(), "backend": backend.info_dict(), "machine": machine_description(),
                "overrides_user": overrides,
                "stereo_conditions": [{"rail": p.rail, "pair": p.index, "seed": p.seed,
                                       "trolley_start_offset_m": p.trolley_start_offset_m,
                                       "rotation_rad": p.rotation_rad,
                                       "overrides": used[p.rail, p.index]}
                                      for p in pairs],
                "sway_condition": {"seed": sway_exp.scenario.seed, "overrides": used["sway"],
                                   "rope_length_m": sway_exp.scenario.rope.length_m,
                                   "exposure_s": sway_exp.sway_sensor.exposure_s,
                                   "blur_samples": sway_exp.scenario.sway_sequence.timing.blur_samples},
                "seeds_note": "every render and noise draw derives from the scenario seed (harness.seeds)",
            },
        }
        with atomic_directory(out_dir, overwrite=force) as tmp:
            files = _write_inputs(tmp, stereo_inputs, sway_data)
            _write_tables(tmp, pairs, sway_data["series"])
            files["stereo_pairs.csv"] = "every pair, mode and marker: truth, estimate, uncertainty, error"
            files["sway_series.csv"] = "the free-sway run per frame: time, true angle, both modes (empty = dropped)"
            files.update(report_paper.write_figures(tmp, summary, sway_data["series"]))
            summary["files"] = files
            summary["provenance"]["wall_s"] = time.perf_counter() - t0
            write_json(tmp / "summary.json", summary)
            report_paper.write_page(tmp, summary)
        bar.update(1)
    return summary
