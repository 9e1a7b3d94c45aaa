"""One experiment end to end: render (cacheable), sense as the cameras would, run the modules
under test on what the crane gives them, score against the truth.

``render_experiment`` is the expensive half (Mitsuba) and returns plain arrays and JSON truth that
the render cache stores; ``evaluate`` is the cheap half that a sweep re-runs when only the camera
electronics or a module under test changed.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from harness import metrics as metrics_lib
from harness import seeds
from harness.camera.sensor import CameraSensor
from harness.experiment.calibration import stereo_calibration, sway_calibration
from harness.experiment.modules import build_module
from harness.experiment.spec import Experiment, camera_sensor_spec
from harness.render.adequacy import task_scores
from harness.render.renders import Renders
from scenes.constants import REC709_LUMINANCE_WEIGHTS
from sensors.common import EncoderCounts, Frame

# Rec. 709 luminance weights: the renderer's linear RGB has Y in cd/m^2.
_Y = np.array(REC709_LUMINANCE_WEIGHTS, np.float32)


@dataclass
class Outcome:
    """Scores of one experiment: metrics (NaN = no measurement), counts, timings, details, and the
    renderer backend that made its renders (None: not known to the scorer)."""

    metrics: dict[str, float]
    counts: dict[str, int] = field(default_factory=dict)
    timings_ms: dict[str, float] = field(default_factory=dict)
    details: dict = field(default_factory=dict)
    backend: str | None = None


def _luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb @ _Y


def sense(sensor: CameraSensor, radiance: np.ndarray, *, seed: int) -> np.ndarray:
    """The integer DN image the camera would deliver for a linear-RGB radiance image."""
    img = radiance if sensor.spec.colour == "rgb" else _luminance(radiance)
    return sensor.capture(img, seed=seed).image_dn


def stereo_frames(exp: Experiment, renders: Renders) -> list[Frame]:
    scn = exp.scenario
    cam = CameraSensor(camera_sensor_spec(exp, "stereo"))
    t = renders.truth["stereo"]
    frames = []
    for k in range(2):
        dn = sense(cam, renders.arrays["stereo/radiance"][k], seed=seeds.render_seed(scn.seed, "stereo.noise", k))
        frames.append(Frame(image=dn, timestamp_s=float(t["timestamps_s"][k]), bit_depth=exp.stereo_sensor.bit_depth,
                            counts=EncoderCounts(**t["counts"][k])))
    return frames


def sway_frames(exp: Experiment, renders: Renders) -> list[Frame]:
    scn = exp.scenario
    cam = CameraSensor(camera_sensor_spec(exp, "sway"))
    ts = renders.truth["sway"]["timestamp_s"]
    return [Frame(image=sense(cam, rad, seed=seeds.render_seed(scn.seed, "sway.noise", i)),
                  timestamp_s=float(ts[i]), bit_depth=exp.sway_sensor.bit_depth)
            for i, rad in enumerate(renders.arrays["sway/radiance"])]


def _match_markers(truth: list[dict], estimates) -> list[tuple[dict, object]]:
    """Pair each true marker with the estimate whose centre is nearest in the first image."""
    out = []
    used = set()
    for m in truth:
        c = np.asarray(m["centre_px"])
        best, best_d = None, np.inf
        for i, e in enumerate(estimates):
            d = float(np.linalg.norm(np.asarray(e.centre_px) - c))
            if d < best_d and i not in used:
                best, best_d = i, d
        if best is not None and best_d < 20.0:
            used.add(best)
            out.append((m, estimates[best]))
        else:
            out.append((m, None))
    return out


def render_sway(exp: Experiment, *, progress=None) -> Renders:
    """The sway sequence alone (no stereo pair), as the render cache would hold it; the hall's
    renderer is released before returning, so that the next scene loads without a recompile."""
    import gc

    from harness.render.hall import HallRenderer
    from harness.render.sequence import render_sway_sequence
    renderer = HallRenderer(exp.scenario)
    seq = render_sway_sequence(exp.scenario, renderer, exposure_s=exp.sway_sensor.exposure_s, progress=progress)
    del renderer
    gc.collect()
    return Renders({"sway/radiance": seq.radiance}, {"sway": seq.truth})


def sense_stereo(exp: Experiment, renders: Renders):
    """The experiment's stereo module on its pair of DN frames: ``(first frame, result, wall time [ms])``."""
    module = build_module(exp.modules.stereo, stereo_calibration(exp.scenario), mode=exp.modules.stereo_mode,
                          role="stereo")
    f1, f2 = stereo_frames(exp, renders)
    t0 = time.perf_counter()
    result = module.measure(f1, f2)
    return f1, result, (time.perf_counter() - t0) * 1e3


def sense_sway(exp: Experiment, renders: Renders):
    """The experiment's sway module on each DN frame: ``(frames, readings, latency per frame [ms])``."""
    # The camera's black level, not 0: a black frame is then "frame_black", not "rope_not_found".
    cal = replace(sway_calibration(exp.scenario), black_level_dn=exp.sway_sensor.black_level_dn)
    module = build_module(exp.modules.sway, cal, mode=exp.modules.sway_mode, role="sway")
    frames = sway_frames(exp, renders)
    readings, latency_ms = [], []
    for f in frames:
        t0 = time.perf_counter()
        readings.append(module.measure(f))
        latency_ms.append((time.perf_counter() - t0) * 1e3)
    return frames, readings, latency_ms


def evaluate_stereo(exp: Experiment, renders: Renders) -> Outcome:
    _, result, wall_ms = sense_stereo(exp, renders)
    return score_stereo(exp, renders, result, wall_ms)


def score_stereo(exp: Experiment, renders: Renders, result, wall_ms: float) -> Outcome:
    """Score one stereo module result (``sense_stereo``'s) against the renders' truth."""
    markers = []
    if not result:
        return Outcome({"stereo.markers_found": 0.0}, {"stereo.no_measurement": 1},
                       {"stereo.total": wall_ms}, {"stereo.reason": getattr(result, "reason", "?")})
    for m, e in _match_markers(renders.truth["stereo"]["markers"], result.markers):
        row = {"id": m["id"], "range_true_m": m["range_m"]}
        if e is not None:
            row.update(range_est_m=e.range_m, uncertainty_m=e.sigma_m, sigma_baseline_m=e.sigma_baseline_m,
                       error_m=e.range_m - m["range_m"], error_pct=100 * (e.range_m - m["range_m"]) / m["range_m"])
        markers.append(row)
    found = [r for r in markers if "error_m" in r]
    ids = [r["id"] for r in markers]
    metrics = metrics_lib.marker_range_errors(
        np.array([r["range_true_m"] for r in markers]),
        np.array([r.get("range_est_m", np.nan) for r in markers]),
        sigma_m=np.array([r.get("uncertainty_m", np.nan) for r in markers]), marker_ids=ids).as_metrics()
    metrics.update(_dense_metrics(exp, renders, result))
    bl = result.baseline
    details = {"markers": markers, "baseline": {"baseline_m": bl.baseline_m, "sigma_m": bl.sigma_m, "source": bl.source,
                                               "true_m": renders.truth["stereo"]["true_baseline_m"]},
               # The module reports R of X2 = R (X1 - t), the inverse of the second camera's own turn
               # (which is what the truth stores), so the truth is given here in the module's sense.
               "rotation_rad": result.rotation_rad,
               "true_rotation_rad": (-np.asarray(renders.truth["stereo"]["rotation_rad"])).tolist()}
    return Outcome(metrics, {"stereo.missing_markers": len(markers) - len(found)},
                   {"stereo.total": wall_ms, **{f"stereo.{k}": v for k, v in result.timings_ms.items()}}, details)

#: Cell size of the workspace height map that is scored [m].
HEIGHTMAP_CELL_M = 0.05


def _dense_metrics(exp: Experiment, renders: Renders, result) -> dict[str, float]:
    """Disparity (Middlebury, ETH3D, KITTI; all and nonocc masks), z-depth and height map."""
    truth = renders.arrays["stereo/disparity_px"]
    nonocc = renders.arrays["stereo/visible_both"].astype(bool)
    out = metrics_lib.score_disparity(truth, result.disparity_px, nonocc=nonocc).as_metrics()
    out.update(metrics_lib.depth_errors(renders.arrays["stereo/depth_z_m"], result.depth_m).as_metrics())
    try:
        from sensors.stereo.workspace import height_map
        est = height_map(result, stereo_calibration(exp.scenario), cell_m=HEIGHTMAP_CELL_M, statistic="median")
    except (ImportError, ValueError):
        return out
    pos = renders.arrays["stereo/position_m"].reshape(-1, 3)
    pos = pos[np.isfinite(pos).all(axis=1)]
    ny, nx = est.height_m.shape
    ix = np.floor((pos[:, 0] - est.x0_m) / est.cell_m).astype(int)
    iy = np.floor((pos[:, 1] - est.y0_m) / est.cell_m).astype(int)
    ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    # The same statistic as the estimate (median per cell) over the truth pass's surface points.
    cell = iy[ok] * nx + ix[ok]
    z = pos[ok, 2]
    order = np.lexsort((z, cell))
    cell, z = cell[order], z[order]
    starts = np.flatnonzero(np.r_[True, np.diff(cell) != 0])
    counts = np.diff(np.r_[starts, len(cell)])
    truth_h = np.full(ny * nx, np.nan)
    truth_h[cell[starts]] = 0.5 * (z[starts + (counts - 1) // 2] + z[starts + counts // 2])
    truth_h = truth_h.reshape(ny, nx)
    out.update(metrics_lib.heightmap_errors(truth_h, est.height_m).as_metrics())
    return out


def evaluate_sway(exp: Experiment, renders: Renders) -> Outcome:
    truth = np.asarray(renders.truth["sway"]["sway_x_deg"])
    _, readings, lat = sense_sway(exp, renders)
    est, conf = [], []
    reasons: dict[str, int] = {}
    for r in readings:
        if r:
            est.append(r.sway_deg)
            conf.append(float(r.confidence))
            if r.confidence == 0:  # a number the module itself does not stand behind: a dropout
                reasons["zero_confidence"] = reasons.get("zero_confidence", 0) + 1
        else:
            est.append(np.nan)
            conf.append(np.nan)
            reasons[r.reason] = reasons.get(r.reason, 0) + 1
    est = np.asarray(est)
    ok = np.isfinite(est) & (np.nan_to_num(np.asarray(conf), nan=0.0) > 0)
    times = np.asarray(renders.truth["sway"]["timestamp_s"])
    rope_m = float(np.median(renders.truth["sway"]["rope_length_m"]))
    scores = metrics_lib.score_sway(times, truth, est, latency_ms=np.asarray(lat), confidence=np.asarray(conf),
                                    frequency_hz=metrics_lib.pendulum_frequency_hz(rope_m))
    metrics = scores.as_metrics()
    return Outcome(metrics, {"sway.dropouts": int((~ok).sum()), **{f"sway.no_measurement.{k}": v for k, v in reasons.items()}},
                   {"sway.per_frame_median": float(np.median(lat))},
                   {"sway_est_deg": est.tolist(), "sway_true_deg": truth.tolist(), "timestamp_s": times.tolist(),
                    "latency_ms": lat, "reasons": reasons})


def evaluate(exp: Experiment, renders: Renders) -> Outcome:
    """Both sensors of one experiment (and the 2-axis sensor where the renders hold the rig's sequence), scored, with the renders' adequacy (``render.noise_ratio``,
    count ``render.inadequate``: :func:`harness.render.adequacy.task_scores`). Cheap: no rendering."""
    a, b = evaluate_stereo(exp, renders), evaluate_sway(exp, renders)
    ad_metrics, ad_counts = task_scores(renders.truth.get("adequacy"))
    out = Outcome({**a.metrics, **b.metrics, **ad_metrics}, {**a.counts, **b.counts, **ad_counts},
                  {**a.timings_ms, **b.timings_ms}, {"stereo": a.details, "sway": b.details})
    if "downlook/radiance" in renders.arrays:   # the 2-axis rig (harness.experiment.sway2d)
        from harness.experiment.sway2d import evaluate_sway2d
        metrics, counts, timings, details = evaluate_sway2d(exp, renders.arrays["downlook/radiance"],
                                                            renders.truth["downlook"])
        out.metrics.update(metrics)
        out.counts.update(counts)
        out.timings_ms.update(timings)
        out.details["sway2d"] = details
    return out
