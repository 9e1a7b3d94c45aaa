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

import argparse
import csv
import gc
import math
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from harness.errors import UsageError

#: Bump when a key of summary.json changes meaning or goes away.
SUMMARY_FORMAT_VERSION = 1
MODES = ("paper", "refined")
#: The two rails of Tab. 2: name -> camera rotation of the second shot [mrad] (camera frame x, y, z).
#: The yaw (about the image's y axis) shifts every disparity by about fx * 1 mrad = 1.08 px.
RAILS = {"level": (0.0, 0.0, 0.0), "yaw_1mrad": (0.0, 1.0, 0.0)}
_RAIL_TEXT = {"level": "level rail", "yaw_1mrad": "1 mrad yaw"}


@dataclass(frozen=True)
class PaperMarker:
    """One row of the paper's Tab. 2 [m]: real range, estimate and its stated ± (half a pixel)."""

    id: int
    range_real_m: float
    range_est_m: float
    uncertainty_m: float


PAPER_TAB2 = (PaperMarker(1, 2.456, 2.489, 0.096), PaperMarker(2, 2.209, 2.157, 0.072),
              PaperMarker(3, 1.953, 1.903, 0.056), PaperMarker(4, 1.713, 1.618, 0.041),
              PaperMarker(5, 1.453, 1.348, 0.028), PaperMarker(6, 1.267, 1.198, 0.022))
#: Tab. 2's RMS relative error over its six markers [%] (shared/notes/paper.md).
PAPER_TAB2_RMS_REL_PCT = 4.6
#: The paper's ``K = B f / phi`` [px m]: ``r_est^2 / (+-) = 64.5`` at half a pixel (shared/notes/paper.md §1).
PAPER_K_PX_M = 32.35

#: The paper's Tab. 3 [ms] over 500 loops: step -> (label, mean, sigma, min, max), and the series of
#: ours that times the same step (``None``: not comparable, the simulated camera has no acquisition
#: time). Step 6 is the hand-over to the controller: ours is half the datagram round trip.
PAPER_TAB3 = {
    "acquire": ("1 image acquiring", 5.38, 1.89, 4.00, 12.0),
    "roi": ("2 ROI creating", 2.96, 0.2, 2.65, 3.45),
    "threshold": ("3 threshold (binarisation)", 2.08, 0.52, 1.00, 3.00),
    "edges": ("4 edge finding", 10.35, 0.99, 9.36, 13.6),
    "geometry": ("5 geometry measure", 10.64, 0.92, 9.68, 13.0),
    "handover": ("6 variable sharing", 31.33, 1.78, 27.34, 36.3),
}
PAPER_TAB3_TOTAL_MS = {"mean": 62.74, "min": 54.03, "max": 82.35}


@dataclass(frozen=True, kw_only=True)
class PaperPlan:
    """How big one replication is: what it renders, how often, at what quality.

    ========================  ======  ==========================================================
    field                     unit    meaning
    ========================  ======  ==========================================================
    name                      -       plan name (recorded in summary.json)
    seed                      1       base seed: stereo pair k uses seed + k, the sway run seed
    stereo_pairs              1       pairs per rail (level, yaw 1 mrad), each its own seed
    trolley_offset_span_m     m       trolley start offsets spread evenly over ±span (all six
                                      markers stay in view up to ±0.08 m)
    stereo_spp                1       samples per pixel of the stereo renders
    stereo_resolution_scale   1       render.resolution_scale of the stereo renders
    sway_frames               1       frames of the free-sway run
    sway_frame_rate_hz        Hz      their frame rate
    sway_initial_deg          deg     free-sway start angle (released at rest)
    sway_spp                  1       samples per pixel of the sway frames
    sway_resolution_scale     1       render.resolution_scale of the sway frames
    timing_frames             1       frames per mode of the sway timing series (Tab. 3: 500)
    ========================  ======  ==========================================================
    """

    name: str
    seed: int = 0
    stereo_pairs: int
    trolley_offset_span_m: float = 0.08
    stereo_spp: int
    stereo_resolution_scale: float = 1.0
    sway_frames: int
    sway_frame_rate_hz: float
    sway_initial_deg: float = 10.0
    sway_spp: int
    sway_resolution_scale: float = 1.0
    timing_frames: int = 500

    def __post_init__(self):
        problems = [f"{k} = {getattr(self, k)} must be >= 1" for k in
                    ("stereo_pairs", "sway_frames", "stereo_spp", "sway_spp", "timing_frames") if getattr(self, k) < 1]
        if not 0.0 <= self.trolley_offset_span_m <= 0.5:
            problems.append(f"trolley_offset_span_m = {self.trolley_offset_span_m} must lie in [0, 0.5] m")
        if problems:
            raise UsageError("PaperPlan: " + "; ".join(problems))

    def trolley_offsets_m(self) -> list[float]:
        n, s = self.stereo_pairs, self.trolley_offset_span_m
        return [0.0] if n == 1 else [float(x) for x in np.linspace(-s, s, n)]

    def stereo_overrides(self, rail: str, k: int) -> list[str]:
        rx, ry, rz = RAILS[rail]
        return [f"seed={self.seed + k}", f"stereo.trolley_start_offset_m={self.trolley_offsets_m()[k]!r}",
                f"stereo.rotation_mrad=[{rx!r}, {ry!r}, {rz!r}]", f"render.spp={self.stereo_spp}",
                f"render.resolution_scale={self.stereo_resolution_scale!r}"]

    def sway_overrides(self) -> list[str]:
        return [f"seed={self.seed}", f"sway_sequence.initial_sway_x_deg={self.sway_initial_deg!r}",
                f"sway_sequence.timing.n_frames={self.sway_frames}",
                f"sway_sequence.timing.frame_rate_hz={self.sway_frame_rate_hz!r}",
                f"render.spp={self.sway_spp}", f"render.resolution_scale={self.sway_resolution_scale!r}"]


# Sizes measured on the 2-core machine while other people's tests ran (one full-resolution pair at
# 16 spp: 3-10 s; a sway frame at 32 spp: 3-10 s). The sway frames need >= 32 spp: at 16 spp the
# renderer's own noise spikes cross the paper mode's fixed threshold and it reads 70 deg off
# (spp are squares: the stratified sampler takes the next square anyway).
# Frame rates stay >= 10 Hz: the sway lag metric of evaluate_sway needs two frame periods within
# its 0.25 s search window. The sensor measures each frame on its own, so the rate only sets how
# densely the trace is sampled (the paper's loop ran at 16 Hz).
# The default plan renders the stereo pairs at the preset's 64 spp, where render noise stays under a
# third of the camera's (`craneval adequacy`: 0.30); --quick keeps 16 spp (about 0.6) for speed.
# The stereo pairs stay at full resolution even in --quick: at half resolution the refined
# module's marker ranges fall apart (errors of 1-100 %), which would say nothing about the paper.
PLANS: dict[str, PaperPlan] = {
    "default": PaperPlan(name="default", stereo_pairs=10, stereo_spp=64, sway_frames=30, sway_frame_rate_hz=10.0,
                         sway_spp=36),
    "quick": PaperPlan(name="quick", stereo_pairs=3, stereo_spp=16, sway_frames=16, sway_frame_rate_hz=10.0,
                       sway_spp=36, sway_resolution_scale=0.5),
}


def plan_named(name: str) -> PaperPlan:
    try:
        return PLANS[name]
    except KeyError:
        raise UsageError(f"unknown paper plan {name!r}; known: {', '.join(PLANS)}") from None


# --- statistics ---------------------------------------------------------------------------------

def sway_statistics(true_deg, est_deg) -> dict:
    """Error statistics of one sway trace [deg], always finite (the metrics of shared/notes/metrics.md).

    Over the frames with a measurement (``est_deg`` finite). When no frame has one, the errors are
    those of a constant 0° reading (``-true_deg``): a sensor that never answers scores as badly as
    having no sensor, never as a perfect 0. ``statistics_over`` says which applies.
    """
    t, e = np.asarray(true_deg, float), np.asarray(est_deg, float)
    ok = np.isfinite(e)
    if ok.any():
        err, over = e[ok] - t[ok], "frames with a measurement"
    else:
        err, over = -t, "no frame measured: errors of a constant 0 deg reading"
    a = np.abs(err)
    return {"rmse_deg": float(np.sqrt(np.mean(err ** 2))), "bias_deg": float(np.mean(err)),
            "max_abs_deg": float(a.max()), "p95_abs_deg": float(np.percentile(a, 95)),
            "dropout_rate": float(1.0 - ok.mean()), "frames": int(t.size), "frames_measured": int(ok.sum()),
            "statistics_over": over}


@dataclass
class PairResult:
    """One rendered stereo pair and what each mode made of it."""

    rail: str
    index: int
    seed: int
    trolley_start_offset_m: float
    rotation_rad: list
    true_range_m: dict          # marker id -> range from the first view's camera centre [m]
    est: dict                   # mode -> {marker id: (range_est_m, uncertainty_m)}
    reason: dict                # mode -> NoMeasurement reason of the whole pair, or None
    total_ms: dict              # mode -> wall time of measure() [ms]


def marker_rows(pairs: list[PairResult], mode: str) -> list[dict]:
    """Tab. 2 for one mode over several pairs: per marker mean and spread of the estimates.

    ``range_true_m`` is the mean true range over the pairs (the trolley offset moves it by a few
    mm); ``error_*`` are the per-pair errors' mean and standard deviation (ddof 1; 0 for one
    pair). ``uncertainty_m`` is the mean of the module's stated uncertainty (paper mode: eq. (2) at
    ±0.5 px; refined: one standard deviation). A marker found in no pair reads 0 m with an
    uncertainty as large as its range (error -100 %), so that every value stays finite.
    """
    paper = {m.id: m for m in PAPER_TAB2}
    rows = []
    for mid in sorted(pairs[0].true_range_m):
        true = np.array([p.true_range_m[mid] for p in pairs])
        hits = [(p.est[mode][mid], p.true_range_m[mid]) for p in pairs if mid in p.est[mode]]
        if hits:
            est = np.array([h[0][0] for h in hits])
            sig = np.array([h[0][1] for h in hits])
            err = est - np.array([h[1] for h in hits])
            rel = 100 * err / np.array([h[1] for h in hits])
            inside = float(np.mean(np.abs(err) <= sig))
        else:
            est, sig = np.array([0.0]), np.array([true.mean()])
            err, rel, inside = -true, np.full(true.shape, -100.0), 0.0
        sd = (lambda a: float(np.std(a, ddof=1)) if a.size > 1 else 0.0)
        pm = paper[mid]
        rows.append({
            "id": int(mid), "range_true_m": float(true.mean()),
            "range_real_paper_m": pm.range_real_m, "range_paper_m": pm.range_est_m,
            "range_paper_uncertainty_m": pm.uncertainty_m,
            "error_paper_pct": 100 * (pm.range_est_m - pm.range_real_m) / pm.range_real_m,
            "range_est_m": float(est.mean()), "range_est_sd_m": sd(est), "uncertainty_m": float(sig.mean()),
            "error_m": float(err.mean()), "error_sd_m": sd(err), "error_pct": float(rel.mean()),
            "error_sd_pct": sd(rel), "inside_uncertainty_share": inside,
            "pairs": len(pairs), "pairs_found": len(hits),
        })
    return rows


def stereo_mode_summary(pairs: list[PairResult], mode: str) -> dict:
    """Tab. 2 of one mode on one rail: the marker rows and the errors pooled over markers and pairs."""
    rows = marker_rows(pairs, mode)
    per_pair, pooled = [], []
    for p in pairs:
        rel = [100 * (p.est[mode][m][0] - t) / t for m, t in p.true_range_m.items() if m in p.est[mode]]
        if not rel:  # the same convention as marker_rows: nothing found reads 0 m (-100 %)
            rel = [-100.0] * len(p.true_range_m)
        pooled += rel
        per_pair.append(float(np.sqrt(np.mean(np.square(rel)))))
    failures: dict[str, int] = {}
    for p in pairs:
        if p.reason[mode]:
            failures[p.reason[mode]] = failures.get(p.reason[mode], 0) + 1
    pooled = np.asarray(pooled)
    return {"markers": rows, "rms_rel_pct": float(np.sqrt(np.mean(pooled ** 2))),
            "rms_rel_pct_sd_over_pairs": float(np.std(per_pair, ddof=1)) if len(per_pair) > 1 else 0.0,
            "mean_rel_pct": float(pooled.mean()), "max_abs_rel_pct": float(np.abs(pooled).max()),
            "inside_uncertainty_share": float(np.mean([r["inside_uncertainty_share"] for r in rows])),
            "pairs": len(pairs), "pairs_failed": sum(failures.values()), "failures": failures,
            "markers_missing": int(sum(r["pairs"] - r["pairs_found"] for r in rows))}


def fit_uncertainty_model(range_m, sigma_m, k_px_m: float) -> dict:
    """A smooth band through the refined mode's stated uncertainties: ``σ² = (a r)² + (σ_d r² / K)²``.

    ``a`` is the relative baseline uncertainty (range scales with the baseline), ``σ_d`` the
    disparity uncertainty [px] (eq. (2) scaled), ``K = B fx`` [px m]; non-negative least squares
    on ``σ²``, which is linear in ``a²`` and ``σ_d²``.
    """
    from scipy.optimize import nnls
    r, s = np.asarray(range_m, float), np.asarray(sigma_m, float)
    coef, _ = nnls(np.column_stack([r ** 2, r ** 4 / k_px_m ** 2]), s ** 2)
    return {"baseline_rel": float(math.sqrt(coef[0])), "disparity_sigma_px": float(math.sqrt(coef[1])),
            "k_px_m": float(k_px_m)}


# --- the run ------------------------------------------------------------------------------------

def _exposure_overrides(which: str, scale: float) -> list[str]:
    """Keep the full-resolution DN levels on a scaled render: the same lens on ``1/scale``-times
    bigger pixels collects ``1/scale²`` the light, so the exposure shrinks by ``scale²`` (else a
    half-resolution sway camera clips the wall white)."""
    if scale == 1.0:
        return []
    from harness.experiment.spec import experiment_from_mapping
    exposure_s = getattr(experiment_from_mapping({"preset": "paper-lab"}), f"{which}_sensor").exposure_s
    return [f"{which}_sensor.exposure_s={exposure_s * scale ** 2!r}"]


def _experiments(plan: PaperPlan, overrides: list[str]):
    """Every experiment of the plan, validated before anything renders (one error lists all).

    Returns the stereo experiments by ``(rail, pair)``, the sway experiment, and the overrides
    each got (plan, exposure compensation, then the user's)."""
    from harness.experiment.spec import experiment_from_mapping
    from scenes.errors import ScenarioError
    stereo, used, problems = {}, {}, []
    for rail in RAILS:
        for k in range(plan.stereo_pairs):
            used[rail, k] = (plan.stereo_overrides(rail, k)
                             + _exposure_overrides("stereo", plan.stereo_resolution_scale) + overrides)
            try:
                stereo[rail, k] = experiment_from_mapping({"preset": "paper-lab"}, overrides=used[rail, k])
            except ScenarioError as exc:
                problems += [p for p in exc.problems if p not in problems]
    used["sway"] = plan.sway_overrides() + _exposure_overrides("sway", plan.sway_resolution_scale) + overrides
    try:
        sway = experiment_from_mapping({"preset": "paper-lab"}, overrides=used["sway"])
    except ScenarioError as exc:
        problems += [p for p in exc.problems if p not in problems]
    if problems:
        raise ScenarioError(problems, source="craneval paper")
    n = len(stereo["level", 0].scenario.markers.markers)
    if n != len(PAPER_TAB2):
        raise UsageError(f"the paper comparison needs the paper's {len(PAPER_TAB2)} markers; the scenario has {n}")
    return stereo, sway, used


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


class _OneCore:
    """OpenCV on one thread while the modules are timed, as ``craneval bench`` does: one core's figures."""

    def __enter__(self):
        import cv2
        self._n = cv2.getNumThreads()
        cv2.setNumThreads(1)

    def __exit__(self, *exc):
        import cv2
        cv2.setNumThreads(self._n)


def _run_stereo(stereo_exps: dict, bar) -> tuple[list[PairResult], dict]:
    from harness.render.capture import capture_stereo
    from harness.experiment.pipeline import evaluate_stereo, stereo_frames, stereo_renders
    from harness.render.hall import HallRenderer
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
        with _OneCore():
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
    from harness.experiment.pipeline import Renders, evaluate_sway, sway_frames
    from harness.render.hall import HallRenderer
    from harness.render.sequence import render_sway_sequence
    bar.set_description("sway frames")
    renderer = HallRenderer(exp.scenario)
    seq = render_sway_sequence(exp.scenario, renderer, exposure_s=exp.sway_sensor.exposure_s,
                               progress=lambda n: bar.update(n))
    del renderer
    gc.collect()
    renders = Renders({"sway/radiance": seq.radiance}, {"sway": seq.truth})
    results, series = {}, {"timestamp_s": list(seq.truth["timestamp_s"]), "true_deg": list(seq.truth["sway_x_deg"])}
    with _OneCore():
        for mode in MODES:
            out = evaluate_sway(_with_mode(exp, mode), renders)
            stats = sway_statistics(out.details["sway_true_deg"], out.details["sway_est_deg"])
            stats["failures"] = {k.removeprefix("sway.no_measurement."): v for k, v in out.counts.items()
                                 if k.startswith("sway.no_measurement.")}
            stats["latency_ms_median_rendered"] = float(np.median(out.details["latency_ms"]))
            results[mode] = stats
            series[f"{mode}_deg"] = list(out.details["sway_est_deg"])
    frames = [f.image for f in sway_frames(exp, renders)]
    return results, {"series": series, "frames": frames, "radiance0": seq.radiance[0],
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
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return {"commit": "unknown", "dirty": False}
    if head.returncode != 0:
        return {"commit": "unknown", "dirty": False}
    return {"commit": head.stdout.strip(), "dirty": bool(dirty.stdout.strip())}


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
            files[name] = f"stereo pair {k} ({_RAIL_TEXT[rail]}), view {v}: the DN image the modules measured ({bits}-bit)"
            if radiance is not None:
                name = f"inputs/stereo/{rail}_{k:02d}_view{v}.exr"
                write_exr(tmp / name, {"RGB": radiance[v]})
                files[name] = f"stereo pair {k} ({_RAIL_TEXT[rail]}), view {v}: linear RGB radiance (Y = cd/m^2 scale)"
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

    ``overrides`` (``key=value``, TOML values) apply to every experiment after the plan's own.
    An existing ``out_dir`` is a UsageError unless ``force``; it is checked, and every experiment
    validated, before anything renders.
    """
    from tqdm import tqdm

    from harness.render import backend
    from harness.io.atomic import atomic_directory, write_json
    from harness.benchmarks.runner import machine_description
    from harness.experiment.calibration import stereo_calibration
    from harness.report import paper as report_paper

    t0 = time.perf_counter()
    out_dir, overrides = Path(out_dir), list(overrides)
    if out_dir.exists() and not force:
        raise UsageError(f"{out_dir} already exists; pass --force to replace it")
    stereo_exps, sway_exp, used = _experiments(plan, overrides)
    backend.mitsuba(threads=threads)
    total = 4 * len(stereo_exps) + plan.sway_frames + 2
    with tqdm(total=total, desc="paper", unit="pass", file=sys.stderr, disable=None, dynamic_ncols=True) as bar:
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
            stereo[mode] = {**by_rail["level"], "rotated": {**by_rail["yaw_1mrad"],
                                                            "rotation_mrad": list(RAILS["yaw_1mrad"])}}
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
                "started_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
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


# --- command line (registered by harness.cli.main) ---------------------------------------------------

def cmd_paper(args) -> int:
    plan = plan_named("quick" if args.quick else "default")
    command = " ".join(["craneval paper --out", str(args.out)] + (["--quick"] if args.quick else [])
                       + (["--force"] if args.force else []) + [f"-s {o}" for o in args.set])
    s = run_paper(args.out, plan=plan, overrides=args.set, force=args.force, threads=args.threads,
                  command=command)
    st, sw, tm = s["stereo"], s["sway"], s["timing"]
    print(f"craneval paper: wrote {args.out} in {s['provenance']['wall_s']:.0f} s ({plan.name} plan)")
    for mode in MODES:
        print(f"  {mode:8s} stereo RMS {st[mode]['rms_rel_pct']:.2f} % level, "
              f"{st[mode]['rotated']['rms_rel_pct']:.2f} % with 1 mrad yaw (paper {PAPER_TAB2_RMS_REL_PCT} %); "
              f"sway RMSE {sw[mode]['rmse_deg']:.3f} deg, dropouts {sw[mode]['dropout_rate']:.0%}; "
              f"{tm[mode]['sway_ms_per_frame_median']:.2f} ms/frame")
    return 0


def add_parser(sub) -> None:
    """Register ``craneval paper`` on the command line's subparsers."""
    p = sub.add_parser("paper", help="reproduce the paper's experiments beside its numbers (HTML + summary.json)",
                       description="Reproduce Tab. 2, Fig. 4/5, Fig. 7 and Tab. 3 of the paper in the synthetic "
                                   "hall; writes DIR/index.html, DIR/summary.json and the rendered inputs.")
    p.add_argument("--out", required=True, help="output directory (appears only when complete)")
    p.add_argument("--quick", action="store_true", help="the small plan (about 2 minutes instead of 10)")
    p.add_argument("--force", action="store_true", help="replace an existing output directory")
    p.add_argument("-s", "--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key in every experiment, after the plan's own (repeatable)")
    p.add_argument("--threads", type=int, default=None, help="renderer threads (default: all cores)")
    p.set_defaults(func=cmd_paper)
