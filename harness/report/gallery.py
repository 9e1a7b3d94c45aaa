"""The failure gallery: the worst tasks, re-sensed from the render cache with the estimate over the
truth, each with a one-task sweep file that reproduces it."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.report.html import pyplot
from harness.report.sweep_data import TOLERANCES, SweepData, metric_info, value, within
from harness.sweep.toml_writer import case_sweep_text

#: Tasks in the failure gallery.
GALLERY_SIZE = 6


@dataclass
class Case:
    row: dict
    bad: list[tuple[str, float]]     # (metric, value) out of tolerance, worst first
    score: float


def worst_cases(data: SweepData, n: int = GALLERY_SIZE) -> list[Case]:
    """The worst task of each of the worst conditions: ranked by how many headline metrics miss their
    tolerance, then by how far."""
    cases = []
    for r in data.rows:
        if r.get("status") != "ok":
            continue
        bad, worst = [], 0.0
        for m in data.headline:
            v = value(r, m)
            if within(m, v):
                continue
            tol = TOLERANCES[m].value
            _, better = metric_info(m)
            if not math.isfinite(v):
                ratio = math.inf
            elif better == "higher":
                ratio = (tol - v) / max(abs(tol), 1e-12) + 1
            else:
                ratio = (abs(v) if better == "zero" else v) / max(abs(tol), 1e-12)
            bad.append((m, v, ratio))
            worst = max(worst, min(ratio, 1e6))
        if bad:
            bad.sort(key=lambda e: -min(e[2], 1e6))
            cases.append(Case(r, [(m, v) for m, v, _ in bad], len(bad) + worst / (1 + worst)))
    cases.sort(key=lambda c: -c.score)
    # one task per condition: its seeds usually fail alike, and the gallery should show how they differ
    seen, out = set(), []
    for c in cases:
        key = json.dumps({k: v for k, v in c.row.items() if k.startswith("param.")}, sort_keys=True, default=str)
        if key not in seen:
            seen.add(key)
            out.append(c)
    return out[:n]


def _experiment_of(plan: dict, row: dict):
    """The task's Experiment, rebuilt from its one-task sweep (None if that no longer resolves)."""
    import tomllib

    from harness.sweep.spec import sweep_from_mapping
    try:
        sweep = sweep_from_mapping(tomllib.loads(case_sweep_text(plan, row)))
    except Exception:  # a moved base file, a changed preset: the gallery then shows the series only
        return None
    t = sweep.tasks[0]
    return t.experiment if t.task_id == row["task_id"] else None


def _resense(exp, renders):
    """Re-run the task's modules on its cached renders: the stereo result and the sway readings."""
    from harness.experiment.pipeline import sense_stereo, sense_sway
    out = {}
    try:
        f1, out["stereo"], _ = sense_stereo(exp, renders)
        out["stereo_image"] = f1.image
    except Exception as exc:  # the gallery must not fail the report
        out["stereo_error"] = f"{type(exc).__name__}: {exc}"
    try:
        frames, out["sway"], _ = sense_sway(exp, renders)
        out["sway_frames"] = [f.image for f in frames]
    except Exception as exc:
        out["sway_error"] = f"{type(exc).__name__}: {exc}"
    return out


def _say(ax, text: str) -> None:
    """A panel that has no image: the reason, centred."""
    ax.text(0.5, 0.5, text, ha="center", va="center", wrap=True, fontsize=8, transform=ax.transAxes)


def _no_ticks(ax) -> None:
    ax.set_xticks([])
    ax.set_yticks([])


def _worst_frame(details: dict) -> int:
    est = np.asarray([math.nan if v is None else v for v in details.get("sway_est_deg", [])], float)
    true = np.asarray(details.get("sway_true_deg", []), float)
    if not est.size:
        return 0
    if np.isnan(est).any():
        return int(np.flatnonzero(np.isnan(est))[0])
    return int(np.argmax(np.abs(est - true)))


def plot_case(data: SweepData, case: Case, path: Path, *, cache) -> str:
    """The case's figure (stereo view, worst sway frame, sway series); returns a note on what it could show."""
    from harness.sweep.results import ResultsStore
    plt = pyplot()
    row = case.row
    rec = ResultsStore(data.root).read(row["task_id"]) or {}
    details = rec.get("details", {}) or {}
    sway_d = details.get("sway", {}) or {}
    stereo_d = details.get("stereo", {}) or {}
    note = ""
    sensed = {}
    renders = None
    if cache is not None and row.get("render_key"):
        try:
            renders = cache.get(row["render_key"])
        except Exception:
            renders = None
    exp = _experiment_of(data.plan, row) if renders is not None else None
    if renders is None:
        note = "render not in the cache: images left out (the command below renders it again)"
    elif exp is None:
        note = "the sweep no longer resolves to this task: images left out"
    else:
        sensed = _resense(exp, renders)
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.6), layout="constrained",
                            gridspec_kw={"width_ratios": [1.25, 1.0, 1.35]})
    _stereo_panel(axs[0], sensed, renders, stereo_d, note)
    k = _worst_frame(sway_d)
    _sway_frame_panel(axs[1], sensed, renders, k, note)
    _sway_series_panel(axs[2], sway_d, k)
    fig.savefig(path, dpi=85)
    plt.close(fig)
    return note


def _stereo_panel(ax, sensed: dict, renders, stereo_d: dict, note: str) -> None:
    """The stereo view with true (green) and estimated (red) marker centres and each marker's error."""
    if "stereo_image" in sensed:
        ax.imshow(sensed["stereo_image"], cmap="gray", interpolation="nearest")
        truth = renders.truth["stereo"]["markers"]
        for m in truth:
            c = m["centre_px"]
            ax.plot(c[0] - 0.5, c[1] - 0.5, "+", color="#2ecc71", ms=9, mew=1.5)
        res = sensed.get("stereo")
        if res:
            for e in res.markers:
                ax.plot(e.centre_px[0] - 0.5, e.centre_px[1] - 0.5, "x", color="#e74c3c", ms=7, mew=1.5)
        for m in stereo_d.get("markers", []):
            t = next((x for x in truth if x.get("id") == m.get("id")), None)
            if t is None:
                continue
            missing = "error_pct" not in m
            if missing:
                ax.plot(t["centre_px"][0] - 0.5, t["centre_px"][1] - 0.5, "o", ms=22, mfc="none", mec="#e74c3c",
                        mew=2)
            ax.annotate("missing" if missing else f"{m['error_pct']:+.2f} %", (t["centre_px"][0], t["centre_px"][1]),
                        xytext=(8, -14), textcoords="offset points", color="white", fontsize=7,
                        bbox=dict(boxstyle="round,pad=0.2", fc="#c0392b" if missing else "#1d2733", ec="none",
                                  alpha=0.8))
        ax.set_title("stereo view 1: + true marker centre, × estimate, range error", fontsize=8)
        if not res:
            ax.set_title(f"stereo view 1: no measurement ({getattr(res, 'reason', '?')})", fontsize=8)
    else:
        _say(ax, sensed.get("stereo_error", note or "no image"))
    _no_ticks(ax)


def _sway_frame_panel(ax, sensed: dict, renders, k: int, note: str) -> None:
    """Sway frame ``k``: the true rope line (green) and the module's fitted line (red)."""
    if "sway_frames" in sensed and k < len(sensed["sway_frames"]):
        img = sensed["sway_frames"][k]
        ax.imshow(img, cmap="gray", interpolation="nearest")
        t = renders.truth["sway"]
        p0, p1 = np.asarray(t["pivot_px"][k]), np.asarray(t["end_px"][k])
        ax.plot([p0[0] - 0.5, p1[0] - 0.5], [p0[1] - 0.5, p1[1] - 0.5], "-", color="#2ecc71", lw=1.2,
                label="truth")
        r = sensed["sway"][k]
        h = img.shape[0]
        if r and getattr(r, "line", None) is not None:
            ln = r.line
            vs = np.array([0.0, float(h)])
            ax.plot([ln.u_at(v) - 0.5 for v in vs], vs - 0.5, "--", color="#e74c3c", lw=1.2, label="estimate")
            err = r.sway_deg - t["sway_x_deg"][k]
            ax.set_title(f"sway frame {k}: error {err:+.3f}°", fontsize=8)
        else:
            ax.set_title(f"sway frame {k}: no measurement ({getattr(r, 'reason', '?')})", fontsize=8)
        ax.set_xlim(0, img.shape[1])
        ax.set_ylim(h, 0)
        ax.legend(loc="lower right", fontsize=6.5)
    else:
        _say(ax, sensed.get("sway_error", note or "no image"))
    _no_ticks(ax)


def _sway_series_panel(ax, sway_d: dict, k: int) -> None:
    """The sway series over time, measured over true, frame ``k`` marked."""
    ts = np.asarray(sway_d.get("timestamp_s", []), float)
    if ts.size:
        est = np.asarray([math.nan if v is None else v for v in sway_d.get("sway_est_deg", [])], float)
        true = np.asarray(sway_d.get("sway_true_deg", []), float)
        ax.plot(ts, true, "-", color="#2ecc71", lw=1.5, label="true")
        ax.plot(ts, est, "o", color="#e74c3c", ms=3, label="measured")
        drop = np.isnan(est)
        if drop.any():
            ax.plot(ts[drop], true[drop], "x", color="#7f8c8d", ms=5, label="no measurement")
        ax.axvline(ts[min(k, ts.size - 1)], color="#999", lw=0.8, ls=":")
        ax.set_xlabel("time [s]", fontsize=8)
        ax.set_ylabel("sway angle [deg]", fontsize=8)
        ax.legend(fontsize=6.5, loc="best")
        ax.grid(alpha=0.3)
        ax.set_title("sway: measured over true", fontsize=8)
    else:
        ax.axis("off")
    ax.tick_params(labelsize=7)
