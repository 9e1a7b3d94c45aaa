"""``craneval evaluate``: render a scenario's stereo pairs and sway sequence, run the modules under
test on what the cameras deliver, score markers, dense depth, height map and sway against the truth.

One run (its size is an :class:`~harness.evaluate.plan.EvaluatePlan`) writes a directory that
appears only when complete: ``summary.json`` (keys and units: README, "summary.json (craneval
evaluate)"), ``index.html`` (:mod:`harness.evaluate.report`), the error plots, per-marker and
per-frame CSV tables and the DN images the modules measured. Nothing assumes the paper's hall:
markers are counted from the scenario, calibrations come from it (``harness.experiment.calibration``).
"""
from __future__ import annotations

import csv
import gc
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from harness.benchmarks import one_opencv_thread
from harness.errors import UsageError
from harness.evaluate.plan import EvaluatePlan, plan_experiments
from harness.progress import Progress
from harness.provenance import git_commit, software_versions

#: Bump when a key of summary.json changes meaning or goes away.
SUMMARY_FORMAT_VERSION = 1


def finite(v):
    """JSON-safe number: NaN and inf (no measurement) become None (``null``)."""
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v


def json_safe(obj):
    """``obj`` with every NaN/inf replaced by None, recursively (summary.json is strict JSON)."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    return finite(obj)


def _scene_part(exp) -> dict:
    from scenes.spec import to_dict
    d = to_dict(exp.scenario)
    for k in ("seed", "name", "stereo"):
        d.pop(k, None)
    d.get("render", {}).pop("spp", None)
    return d


def _run_stereo(exps: list, bar) -> tuple[list[dict], list[dict]]:
    """Every pair rendered with one renderer, sensed and scored: (pair rows, page inputs)."""
    from harness.experiment.pipeline import score_stereo, sense_stereo, stereo_frames
    from harness.render.capture import capture_stereo
    from harness.render.hall import HallRenderer
    from harness.render.renders import stereo_renders
    part = _scene_part(exps[0])
    odd = [k for k, e in enumerate(exps) if _scene_part(e) != part]
    if odd:  # one renderer serves every pair: only the seed and the stereo plan may differ
        raise UsageError(f"stereo pairs {odd} differ from the first beyond seed, render.spp and stereo.*")
    renderer = HallRenderer(exps[0].scenario)
    pairs, inputs = [], []
    for k, exp in enumerate(exps):
        bar.set_description(f"stereo pair {k + 1}/{len(exps)}")
        cap = capture_stereo(exp.scenario, renderer, exposure_s=exp.stereo_sensor.exposure_s,
                             progress=lambda n: bar.update(n))
        renders = stereo_renders(exp, renderer, cap)
        with one_opencv_thread():
            _, result, wall_ms = sense_stereo(exp, renders)
            out = score_stereo(exp, renders, result, wall_ms)
        pairs.append({"pair": k, "seed": exp.scenario.seed,
                      "trolley_start_offset_m": exp.scenario.stereo.trolley_start_offset_m,
                      "no_measurement_reason": out.details.get("stereo.reason"),
                      # a pair without any measurement still lists its markers, as not found
                      "markers": out.details.get("markers") or [
                          {"id": m["id"], "range_true_m": m["range_m"]} for m in renders.truth["stereo"]["markers"]],
                      "stereo_ms": wall_ms,
                      "metrics": {k_: finite(v) for k_, v in out.metrics.items() if not k_.startswith("marker.")
                                  or "[" not in k_},
                      "baseline": out.details.get("baseline")})
        depth_err = None
        if result:
            with np.errstate(invalid="ignore"):
                depth_err = np.asarray(result.depth_m, float) - renders.arrays["stereo/depth_z_m"]
        inputs.append({"dn": [f.image for f in stereo_frames(exp, renders)], "bits": exp.stereo_sensor.bit_depth,
                       "depth_error_m": depth_err})
    del renderer
    gc.collect()
    return pairs, inputs


def _run_sway(exp, bar) -> tuple[dict, dict]:
    from harness.experiment.pipeline import evaluate_sway, render_sway, sway_frames
    bar.set_description("sway frames")
    renders = render_sway(exp, progress=lambda n: bar.update(n))
    with one_opencv_thread():
        out = evaluate_sway(exp, renders)
    d = out.details
    sway = {"frames": len(d["sway_true_deg"]), "metrics": {k: finite(v) for k, v in out.metrics.items()},
            "dropouts": out.counts.get("sway.dropouts", 0), "no_measurement": d["reasons"],
            "rope_length_m": exp.scenario.rope.length_m, "true_sway_range_deg":
                [float(np.min(d["sway_true_deg"])), float(np.max(d["sway_true_deg"]))]}
    series = {"timestamp_s": d["timestamp_s"], "true_deg": d["sway_true_deg"], "est_deg": d["sway_est_deg"]}
    sway["true_sway_y_range_deg"] = [float(np.min(renders.truth["sway"]["sway_y_deg"])),
                                     float(np.max(renders.truth["sway"]["sway_y_deg"]))]
    return sway, {"series": series, "frames": [f.image for f in sway_frames(exp, renders)],
                  "bits": exp.sway_sensor.bit_depth, "truth": renders.truth["sway"]}


def _run_sway2d(exp, bar, side: dict, side_truth: dict) -> tuple[dict, dict]:
    """The down-looking rig's sequence (the same sway), the 2-axis sensor on it, and the side
    sensor's figures beside it (``side``: :func:`_run_sway`'s summary part)."""
    from harness.experiment import sway2d
    bar.set_description("down-looking frames")
    arrays, truth = sway2d.render_downlook(exp, progress=lambda n: bar.update(n))
    with one_opencv_thread():
        metrics, counts, _, d = sway2d.evaluate_sway2d(exp, arrays["downlook/radiance"], truth)
    cross = sway2d.side_cross_axis_deg(exp.scenario, side_truth)
    rmse_2d = metrics["sway2d.rmse_x_deg"]
    side_rmse = side["metrics"].get("sway.rmse_deg")
    out = {"sensor": sway2d.SENSOR, "frames": len(d["timestamp_s"]), "dropouts": counts["sway2d.dropouts"],
           "no_measurement": d["reasons"], "metrics": {k: finite(v) for k, v in metrics.items()},
           "exposure_s": d["exposure_s"],
           "true_sway_x_range_deg": [float(min(d["sway_x_true_deg"])), float(max(d["sway_x_true_deg"]))],
           "true_sway_y_range_deg": [float(min(d["sway_y_true_deg"])), float(max(d["sway_y_true_deg"]))],
           "rope_length_range_m": [float(min(d["rope_length_true_m"])), float(max(d["rope_length_true_m"]))],
           "side_camera": {"rmse_deg": side_rmse, "max_abs_deg": side["metrics"].get("sway.max_abs_deg"),
                           "cross_axis_rms_deg": float(np.sqrt(np.mean(cross ** 2))),
                           "cross_axis_max_abs_deg": float(np.max(np.abs(cross))),
                           "rmse_ratio_to_sway2d_x": finite(side_rmse / rmse_2d)
                           if side_rmse is not None and math.isfinite(rmse_2d) and rmse_2d > 0 else None}}
    frames = sway2d.downlook_frames(exp, arrays["downlook/radiance"], truth)
    return out, {"series": d, "cross_axis_deg": cross.tolist(), "frames": [f.image for f in frames],
                 "bits": frames[0].bit_depth if frames else 12}


def _marker_summary(pairs: list[dict]) -> tuple[dict, list[dict]]:
    """Pooled over every (pair, marker), and per marker over the pairs."""
    from harness import metrics as metrics_lib
    rows = [(p["pair"], m) for p in pairs for m in p["markers"]]
    ids = sorted({m["id"] for _, m in rows})
    n_expected = len(pairs) * len(ids)
    if not rows:
        return {"markers": 0, "pairs": len(pairs), "measured": 0, "found_share": 0.0}, []
    pooled = metrics_lib.marker_range_errors(
        np.array([m["range_true_m"] for _, m in rows]), np.array([m.get("range_est_m", np.nan) for _, m in rows]),
        sigma_m=np.array([m.get("uncertainty_m", np.nan) for _, m in rows]),
        marker_ids=[f"{k}.{m['id']}" for k, m in rows])
    measured = int(np.isfinite(pooled.range_est_m).sum())
    overall = {"markers": len(ids), "pairs": len(pairs), "measured": measured,
               "found_share": measured / n_expected if n_expected else 0.0,
               "range_error_rms_pct": finite(pooled.rms_rel_error_pct),
               "range_error_abs_max_pct": finite(pooled.max_abs_rel_error_pct),
               "range_error_mean_pct": finite(pooled.mean_error_pct),
               "inside_1sigma_share": finite(pooled.coverage_1sigma),
               "inside_2sigma_share": finite(pooled.coverage_2sigma)}
    per = []
    for mid in ids:
        sel = [m for _, m in rows if m["id"] == mid]
        err = np.array([m["error_pct"] for m in sel if "error_pct" in m], float)
        inside = [abs(m["error_m"]) <= 2 * m["uncertainty_m"] for m in sel if "error_m" in m]
        per.append({"id": mid, "range_true_m": float(np.mean([m["range_true_m"] for m in sel])),
                    "pairs_found": int(err.size),
                    "error_mean_pct": finite(float(err.mean())) if err.size else None,
                    "error_abs_max_pct": finite(float(np.abs(err).max())) if err.size else None,
                    "uncertainty_median_m": finite(float(np.median([m["uncertainty_m"] for m in sel
                                                                    if "uncertainty_m" in m])))
                    if err.size else None,
                    "inside_2sigma_share": float(np.mean(inside)) if inside else None})
    return overall, per


def _dense_summary(pairs: list[dict]) -> dict:
    """Median over the pairs of every dense metric (disparity, depth, height map), NaN-free."""
    keys = sorted({k for p in pairs for k in p["metrics"] if not k.startswith("marker.")})
    out = {}
    for k in keys:
        v = np.array([p["metrics"].get(k) for p in pairs if p["metrics"].get(k) is not None], float)
        out[k] = float(np.median(v)) if v.size else None
    return out


def _write_png(path: Path, dn: np.ndarray) -> None:
    import cv2
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), dn if dn.ndim == 2 else dn[..., ::-1]):
        raise UsageError(f"cannot write {path}")


def _write_outputs(tmp: Path, pairs: list[dict], stereo_inputs: list[dict], sway_data: dict) -> dict:
    """The DN images and CSV tables; returns relative path -> meaning."""
    files = {}
    for k, inp in enumerate(stereo_inputs):
        for v, dn in enumerate(inp["dn"]):
            name = f"inputs/stereo/pair_{k:02d}_view{v}_dn.png"
            _write_png(tmp / name, dn)
            files[name] = f"stereo pair {k}, view {v}: the DN image the stereo module measured ({inp['bits']}-bit)"
    for i, dn in enumerate(sway_data["frames"]):
        name = f"inputs/sway/frame_{i:04d}_dn.png"
        _write_png(tmp / name, dn)
        files[name] = f"sway frame {i}: the DN image the sway module measured ({sway_data['bits']}-bit)"
    with open(tmp / "stereo_markers.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["pair", "seed", "trolley_start_offset_m", "marker", "range_true_m", "range_est_m",
                    "uncertainty_m", "error_pct", "pair_failure"])
        for p in pairs:
            for m in p["markers"] or [{"id": "", "range_true_m": ""}]:
                w.writerow([p["pair"], p["seed"], f"{p['trolley_start_offset_m']:.4f}", m["id"], m["range_true_m"],
                            m.get("range_est_m", ""), m.get("uncertainty_m", ""), m.get("error_pct", ""),
                            p["no_measurement_reason"] or ""])
    files["stereo_markers.csv"] = "every pair and marker: truth, estimate, stated 1 sigma, error (empty = not found)"
    s = sway_data["series"]
    with open(tmp / "sway_series.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["timestamp_s", "true_deg", "est_deg"])
        for row in zip(s["timestamp_s"], s["true_deg"], s["est_deg"]):
            w.writerow(["" if not math.isfinite(v) else f"{v:.6f}" for v in row])
    files["sway_series.csv"] = "the sway sequence per frame: time, true and measured angle (empty = no measurement)"
    return files


def _write_sway2d(tmp: Path, data: dict, side_series: dict) -> dict:
    """The rig's DN images, its per-frame CSV and the error plot beside the side camera's."""
    from harness.evaluate import report
    files = {}
    for i, dn in enumerate(data["frames"]):
        name = f"inputs/downlook/frame_{i:04d}_dn.png"
        _write_png(tmp / name, dn)
        files[name] = f"down-looking frame {i}: the DN image the 2-axis sensor measured ({data['bits']}-bit)"
    s = data["series"]
    cols = ["timestamp_s", "sway_x_true_deg", "sway_x_est_deg", "sway_y_true_deg", "sway_y_est_deg",
            "rope_length_true_m", "rope_length_est_m"]
    with open(tmp / "sway2d_series.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols + ["side_cross_axis_deg"])
        for row in zip(*(s[c] for c in cols), data["cross_axis_deg"]):
            w.writerow(["" if not math.isfinite(v) else f"{v:.6f}" for v in row])
    files["sway2d_series.csv"] = ("the down-looking sequence per frame: time, true and measured θx, θy, rope length "
                                  "(empty = no measurement), the side camera's cross-axis image angle")
    report.plot_sway2d(s, side_series, tmp / "sway2d.png")
    files["sway2d.png"] = "2-axis sway: error over time per axis, the side camera's θx error beside it"
    return files


def run_evaluate(scenario_path: str | Path, out_dir: str | Path, *, plan: EvaluatePlan, overrides=(),
                 force: bool = False, threads: int | None = None, command: str | None = None) -> dict:
    """Evaluate the modules of the experiment file ``scenario_path`` into ``out_dir`` (appears only
    when complete); returns summary.json's content. Everything is validated before anything renders."""
    from harness.benchmarks.runner import machine_description
    from harness.evaluate import report
    from harness.io.atomic import atomic_directory, write_json
    from harness.render import backend
    from harness.render.memory import check_renderable
    from scenes.scenario import _read_toml
    from scenes.spec import to_dict

    t0 = time.perf_counter()
    started_at = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    out_dir, overrides, scenario_path = Path(out_dir), list(overrides), Path(scenario_path)
    if out_dir.exists() and not force:
        raise UsageError(f"{out_dir} already exists; pass --force to replace it")
    stereo_exps, sway_exp, used = plan_experiments(plan, _read_toml(scenario_path), str(scenario_path), overrides)
    check_renderable([e.scenario for e in stereo_exps] + [sway_exp.scenario])
    backend.mitsuba(threads=threads)
    rig = sway_exp.scenario.downlook.enabled
    n_passes = 4 * len(stereo_exps) + (1 + rig) * sway_exp.scenario.sway_sequence.timing.n_frames + 1
    with Progress(n_passes, "craneval evaluate", unit="pass") as bar:
        t_r = time.perf_counter()
        pairs, stereo_inputs = _run_stereo(stereo_exps, bar)
        stereo_s = time.perf_counter() - t_r
        t_r = time.perf_counter()
        sway, sway_data = _run_sway(sway_exp, bar)
        sway_s = time.perf_counter() - t_r
        t_r = time.perf_counter()
        sway2d, sway2d_data = _run_sway2d(sway_exp, bar, sway, sway_data["truth"]) if rig else (None, None)
        sway2d_s = time.perf_counter() - t_r
        bar.set_description("writing")
        overall, per_marker = _marker_summary(pairs)
        base = stereo_exps[0]
        summary = {
            "format_version": SUMMARY_FORMAT_VERSION,
            "kind": "craneval evaluate",
            "scenario": {"file": str(scenario_path), "name": base.scenario.name,
                         "markers": len(base.scenario.markers.markers), "resolved": to_dict(base.scenario)},
            "plan": asdict(plan),
            "modules": asdict(base.modules),
            "stereo": {"markers": overall, "per_marker": per_marker, "dense_median": _dense_summary(pairs),
                       "pairs": pairs},
            "sway": sway,
            "sway2d": sway2d,
            "timing": {"stereo_ms_per_pair_median": float(np.median([p["stereo_ms"] for p in pairs])),
                       "sway_ms_per_frame_median": sway["metrics"].get("sway.latency_median_ms"),
                       "sway2d_ms_per_frame_median": sway2d["metrics"]["sway2d.latency_median_ms"] if rig else None,
                       "stereo_stage_s": stereo_s, "sway_stage_s": sway_s, "sway2d_stage_s": sway2d_s if rig else None},
            "provenance": {
                "command": command or "craneval evaluate", "started_at": started_at, "software": software_versions(),
                "git": dict(zip(("commit", "dirty"), git_commit())), "backend": backend.info_dict(),
                "machine": machine_description(), "overrides_user": overrides,
                "stereo_conditions": [{"pair": p["pair"], "seed": p["seed"],
                                       "trolley_start_offset_m": p["trolley_start_offset_m"],
                                       "exposure_s": e.stereo_sensor.exposure_s, "overrides": used[p["pair"]]}
                                      for p, e in zip(pairs, stereo_exps)],
                "sway_condition": {"seed": sway_exp.scenario.seed, "overrides": used["sway"],
                                   "exposure_s": sway_exp.sway_sensor.exposure_s,
                                   "resolution_scale": sway_exp.scenario.render.resolution_scale},
                "seeds_note": "every render and noise draw derives from the scenario seed (harness.seeds)",
            },
        }
        with atomic_directory(out_dir, overwrite=force) as tmp:
            files = _write_outputs(tmp, pairs, stereo_inputs, sway_data)
            files.update(report.write_figures(tmp, summary, stereo_inputs, sway_data["series"]))
            if rig:
                files.update(_write_sway2d(tmp, sway2d_data, sway_data["series"]))
            summary["files"] = files
            summary["provenance"]["wall_s"] = time.perf_counter() - t0
            summary = json_safe(summary)
            write_json(tmp / "summary.json", summary)
            report.write_page(tmp, summary)
        bar.update(1)
    return summary
