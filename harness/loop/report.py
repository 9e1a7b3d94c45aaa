"""What ``craneval loop`` writes: a summary, the trajectories and readings as CSV, plots, an HTML page.

Files in the output directory:

* ``summary.json``: the experiment's ``[loop]`` section, the acceptance spec, the registry metrics
  of each run (``sensor``: the move with the sensor in the loop; ``perfect``, ``shaper``: the
  references), the sensor's per-frame statistics, costs, and whatever the caller adds (adequacy,
  sensitivity). Strict JSON: a non-finite number is ``null`` (a settle time that never came, a
  failing level the sensitivity search never met; ``loop.passed`` and ``at_least`` say which);
* ``trajectory.csv``: every control tick of every run (long format, a ``run`` column);
* ``readings.csv``: the readings the controller received (stamp, arrival, value, truth at the stamp);
* ``frames.csv``: the module's answer per sensor frame (rendered sensor only), with its costs;
* ``position.png``, ``sway.png``, ``readings.png`` and ``index.html`` showing them.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from harness.io.atomic import write_json
from harness.metrics.loop import loop_metrics
from harness.report.html import CSS, escape, img_tag, num, pyplot

__all__ = ["summary", "write_outputs"]

_TRAJECTORY = ("time_s", "trolley_x_m", "trolley_velocity_m_s", "command_m_s", "sway_x_deg", "hook_offset_x_m",
               "sway_m", "estimate_sway_x_deg")


def _sensor_stats(run) -> dict:
    recs = run.records
    if not recs:
        return {"frames": int(run.result.frames), "readings_received": int(run.result.reading_timestamp_s.size)}
    reasons: dict[str, int] = {}
    for r in recs:
        if r.reason:
            reasons[r.reason] = reasons.get(r.reason, 0) + 1
    err = np.array([r.reading_deg - r.sway_true_deg for r in recs])
    ok = np.isfinite(err)
    lat = np.array([r.latency_s for r in recs])[ok]
    return {"frames": len(recs), "no_measurement": reasons, "dropout_rate": float(1.0 - ok.mean()),
            "reading_rmse_deg": float(np.sqrt(np.mean(err[ok] ** 2))) if ok.any() else math.nan,
            "reading_max_abs_deg": float(np.max(np.abs(err[ok]))) if ok.any() else math.nan,
            "latency_median_ms": float(1e3 * np.median(lat)) if lat.size else math.nan,
            "latency_p99_ms": float(1e3 * np.percentile(lat, 99)) if lat.size else math.nan,
            "readings_received": int(run.result.reading_timestamp_s.size)}


def _costs(run) -> dict:
    n = max(1, len(run.records))
    out = {"wall_s": run.wall_s, "cpu_s": run.cpu_s}
    if run.records:
        out.update(frame_s=run.frame_s, measure_s=run.measure_s, overhead_s=run.overhead_s,
                   overhead_share=run.overhead_s / run.wall_s, frame_ms_per_frame=1e3 * run.frame_s / n,
                   measure_ms_per_frame=1e3 * run.measure_s / n)
    return out


def summary(exp, section, runs: dict, **extra) -> dict:
    """The JSON summary (module docstring); ``runs``: name -> :class:`harness.loop.move.MoveRun`."""
    from scenes.spec import to_dict
    main = runs["sensor"] if "sensor" in runs else next(iter(runs.values()))
    spec = main.scores.spec
    return {"scenario": exp.scenario.name, "loop": to_dict(section),
            "acceptance": {"band_mm": 1e3 * spec.band_m, "within_s": spec.within_s,
                           "rope_length_m": spec.rope_length_m},
            "passed": bool(main.scores.passed),
            "runs": {k: {"metrics": loop_metrics(r.scores).as_metrics(), "halt_s": r.scores.halt_s,
                         "peak_sway_mm": r.scores.peak_sway_mm, "sensor": _sensor_stats(r), "costs": _costs(r)}
                     for k, r in runs.items()},
            **extra}


def _write_csv(path: Path, header, rows) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def _write_tables(out: Path, runs: dict) -> None:
    rows = []
    for name, r in runs.items():
        cols = [getattr(r.result, c) for c in _TRAJECTORY]
        rows += [[name, *map(repr, map(float, vals))] for vals in zip(*cols)]
    _write_csv(out / "trajectory.csv", ("run", *_TRAJECTORY), rows)
    rows = []
    for name, r in runs.items():
        res = r.result
        ticks = np.rint(res.reading_timestamp_s / res.spec.control_period_s).astype(int)
        truth = res.sway_x_deg[np.clip(ticks, 0, res.time_s.size - 1)]
        rows += [[name, repr(float(a)), repr(float(b)), repr(float(c)), repr(float(d))]
                 for a, b, c, d in zip(res.reading_timestamp_s, res.reading_arrival_s, res.reading_sway_x_deg, truth)]
    _write_csv(out / "readings.csv", ("run", "timestamp_s", "arrival_s", "reading_sway_x_deg", "true_sway_x_deg"),
               rows)
    main = runs.get("sensor")
    if main is not None and main.records:
        _write_csv(out / "frames.csv", ("timestamp_s", "sway_true_deg", "reading_deg", "reason", "latency_s",
                                        "frame_s", "measure_s"),
                   [[repr(r.timestamp_s), repr(r.sway_true_deg), repr(r.reading_deg), r.reason, repr(r.latency_s),
                     repr(r.frame_s), repr(r.measure_s)] for r in main.records])


def _plots(out: Path, runs: dict) -> None:
    plt = pyplot()
    main = runs.get("sensor") or next(iter(runs.values()))
    spec = main.scores.spec
    fig, ax = plt.subplots(figsize=(9, 3.2))
    for name, r in runs.items():
        ax.plot(r.result.time_s, r.result.trolley_x_m, label=name)
    ax.axhline(main.result.target_m, color="k", lw=0.6, ls=":")
    ax.set(xlabel="time [s]", ylabel="trolley x [m]", title="trolley position")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "position.png", dpi=90)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(9, 3.6))
    for name, r in runs.items():
        ax.plot(r.result.time_s, 1e3 * r.result.hook_offset_x_m, label=name, lw=1)
    band = 1e3 * spec.band_m
    t_end = main.result.time_s[-1]
    ax.fill_between([main.scores.halt_s + spec.within_s, t_end], -band, band, color="g", alpha=0.15,
                    label=f"spec ±{band:.3g} mm from halt + {spec.within_s:.3g} s")
    ax.axvline(main.scores.halt_s, color="k", lw=0.6, ls=":")
    ax.set(xlabel="time [s]", ylabel="hook sway x [mm]", title="sway at the hook")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "sway.png", dpi=90)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(9, 3.6))
    res = main.result
    ax.plot(res.time_s, res.sway_x_deg, "k", lw=1, label="truth")
    ax.plot(res.reading_timestamp_s, res.reading_sway_x_deg, ".", ms=3, label="readings (at their stamps)")
    if np.isfinite(res.estimate_sway_x_deg).any():
        ax.plot(res.time_s, res.estimate_sway_x_deg, lw=0.8, label="controller's estimate")
    ax.set(xlabel="time [s]", ylabel="sway x [deg]", title=f"readings over the truth ({main.name} run)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "readings.png", dpi=90)
    plt.close(fig)


def _html(data: dict) -> str:
    rows = []
    for name, r in data["runs"].items():
        m = r["metrics"]
        ok = m["loop.passed"] == 1.0
        rows.append(f"<tr><td>{escape(name)}</td><td class='{'ok' if ok else 'bad'}'>{'pass' if ok else 'FAIL'}</td>"
                    + "".join(f"<td class='num'>{num(m[k])}</td>" for k in
                              ("loop.residual_sway_mm", "loop.settle_time_s", "loop.peak_sway_deg",
                               "loop.move_time_s", "loop.position_error_mm")) + "</tr>")
    a = data["acceptance"]
    head = ("<tr><th>run</th><th>verdict</th><th>residual sway [mm]</th><th>settle time [s]</th>"
            "<th>peak sway [deg]</th><th>move time [s]</th><th>position error [mm]</th></tr>")
    extra = {k: v for k, v in data.items() if k not in ("runs", "loop", "acceptance", "scenario", "passed")}
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>loop {escape(data['scenario'])}</title>"
            f"<style>{CSS}</style></head><body><main><h1>Closed-loop anti-sway: {escape(data['scenario'])}</h1>"
            f"<p class='meta'>spec: ±{num(a['band_mm'])} mm within {num(a['within_s'])} s after the halt "
            f"(rope {num(a['rope_length_m'])} m)</p><table>{head}{''.join(rows)}</table>"
            + "".join(img_tag(f, f) for f in ("position.png", "sway.png", "readings.png"))
            + f"<h2>details</h2><pre>{escape(_json(extra))}</pre></main></body></html>\n")


def _json(d) -> str:
    import json

    from harness.io.atomic import _json_default
    return json.dumps(d, indent=1, default=_json_default)


def _finite_or_null(x):
    if isinstance(x, dict):
        return {k: _finite_or_null(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite_or_null(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_outputs(out: Path, data: dict, runs: dict) -> None:
    """Write every file of the module docstring into the (temporary) directory ``out``."""
    write_json(out / "summary.json", _finite_or_null(data))
    _write_tables(out, runs)
    _plots(out, runs)
    (out / "index.html").write_text(_html(data))
