"""The page of ``craneval evaluate``: error plots (PNG, matplotlib Agg) and a self-contained index.html.

The page reads the summary dict (what ``summary.json`` holds) plus the per-frame sway series and
pair 0's depth error map, so it shows nothing the run did not measure.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.report.html import CSS, escape, img_tag, num, pyplot


def plot_markers(summary: dict, path: Path) -> None:
    """Range error [%] of every marker in every pair against its true range, with the stated ±2σ."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
    plotted = False
    for p in summary["stereo"]["pairs"]:
        rows = [m for m in p["markers"] if m.get("error_pct") is not None]
        if not rows:
            continue
        plotted = True
        r = np.array([m["range_true_m"] for m in rows])
        e = np.array([m["error_pct"] for m in rows])
        s2 = np.array([200 * (m.get("uncertainty_m") or np.nan) / m["range_true_m"] for m in rows])
        ax.errorbar(r, e, yerr=s2, fmt="o", ms=4, capsize=2, alpha=0.8, label=f"pair {p['pair']} (seed {p['seed']})")
    ax.axhline(0, color="#888", lw=0.8)
    ax.set_xlabel("true range to the marker [m]")
    ax.set_ylabel("range error, estimate − truth [%] (bars: stated ±2σ)")
    ax.grid(alpha=0.3)
    if plotted:
        ax.legend(fontsize=8, ncol=2)
    else:
        ax.set_title("no marker was measured in any pair")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_depth_error(depth_error_m: np.ndarray, path: Path) -> None:
    """Pair 0's per-pixel z-depth error map (estimate − truth), NaN (no estimate) in grey."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 5), layout="constrained")
    finite = np.isfinite(depth_error_m)
    lim = float(np.percentile(np.abs(depth_error_m[finite]), 95)) if finite.any() else 1.0
    cmap = plt.get_cmap("RdBu_r").with_extremes(bad="#bbbbbb")
    im = ax.imshow(np.ma.masked_invalid(depth_error_m), cmap=cmap, vmin=-lim, vmax=lim, interpolation="nearest")
    fig.colorbar(im, ax=ax, label="z-depth error [m] (grey: no estimate)")
    ax.set_title("pair 0: depth estimate − truth, first image grid")
    ax.set_axis_off()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_sway(series: dict, path: Path) -> None:
    """True and measured sway angle over time, and the error trace."""
    plt = pyplot()
    t = np.asarray(series["timestamp_s"], float)
    true = np.asarray(series["true_deg"], float)
    est = np.asarray(series["est_deg"], float)
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, layout="constrained")
    a.plot(t, true, "-", color="#222", label="truth")
    a.plot(t, est, "o", ms=4, color="#1f6fb2", label="module under test")
    a.set_ylabel("sway [deg]")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    b.plot(t, est - true, "o-", ms=3, color="#c0392b")
    b.axhline(0, color="#888", lw=0.8)
    b.set_ylabel("error [deg]")
    b.set_xlabel("time [s]")
    b.grid(alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_sway2d(series: dict, side: dict, path: Path) -> None:
    """The 2-axis sensor's error per axis over time (its own scale), and the side camera's θx error
    of the same sway (below: tens of times larger under a 2-axis sway)."""
    plt = pyplot()
    fig, (a, b, c) = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True, layout="constrained")
    t = np.asarray(series["timestamp_s"], float)
    for axis, colour in (("x", "#1f6fb2"), ("y", "#27ae60")):
        a.plot(t, np.asarray(series[f"sway_{axis}_true_deg"], float), "-", color=colour, label=f"θ{axis} truth")
        err = np.asarray(series[f"sway_{axis}_est_deg"], float) - np.asarray(series[f"sway_{axis}_true_deg"], float)
        b.plot(t, err, "o-", ms=3, color=colour, label=f"down-looking θ{axis}")
    ts = np.asarray(side["timestamp_s"], float)
    c.plot(ts, np.asarray(side["est_deg"], float) - np.asarray(side["true_deg"], float), "s--", ms=3,
           color="#c0392b", label="side camera θx")
    a.set_ylabel("sway [deg]")
    b.set_ylabel("2-axis error [deg]")
    c.set_ylabel("side camera error [deg]")
    c.set_xlabel("time [s]")
    for ax in (a, b, c):
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    for ax in (b, c):
        ax.axhline(0, color="#888", lw=0.8)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _sway2d_section(summary: dict) -> str:
    d = summary.get("sway2d")
    if not d:
        return ""
    side = d["side_camera"]
    rows = list(d["metrics"].items()) + [("dropouts", d["dropouts"])] + \
        [(f"no measurement: {k}", v) for k, v in d["no_measurement"].items()] + \
        [("exposure_s", d["exposure_s"]), ("true θx range [deg]", d["true_sway_x_range_deg"]),
         ("true θy range [deg]", d["true_sway_y_range_deg"])]
    side_rows = [(f"side camera {k}", v) for k, v in side.items()]
    return f"""<h2>2-axis sway, down-looking camera ({d['frames']} frames, {escape(d['sensor'])})</h2>
<p class="meta">The same sway seen from above (retroreflective target, infrared lamp at the lens) and by the
side camera, which sees only the image angle of the rope: a sway toward it changes that angle too
(cross-axis: the true rope's image angle minus the one without θy), so under a 2-axis sway its θx carries an
error that the down-looking sensor does not have.</p>
{_table(rows)}
{_table(side_rows)}"""


def write_figures(tmp: Path, summary: dict, stereo_inputs: list[dict], series: dict) -> dict:
    files = {"marker_errors.png": "range error of every marker in every pair against its range, stated ±2σ",
             "sway.png": "the sway sequence: true and measured angle, and the error"}
    plot_markers(summary, tmp / "marker_errors.png")
    plot_sway(series, tmp / "sway.png")
    depth = stereo_inputs[0]["depth_error_m"] if stereo_inputs else None
    if depth is not None:
        plot_depth_error(depth, tmp / "depth_error.png")
        files["depth_error.png"] = "pair 0: per-pixel z-depth error map"
    return files


def _table(rows: list[tuple]) -> str:
    body = "".join("<tr><th>" + escape(k) + "</th><td class='num'>" + escape(num(v)) + "</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def _marker_table(per_marker: list[dict]) -> str:
    cols = ["id", "range_true_m", "pairs_found", "error_mean_pct", "error_abs_max_pct", "uncertainty_median_m",
            "inside_2sigma_share"]
    head = "".join(f"<th>{escape(c)}</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td class='num'>{escape(num(m.get(c)))}</td>" for c in cols) + "</tr>"
                   for m in per_marker)
    return f"<table><tr>{head}</tr>{body}</table>"


def write_page(tmp: Path, summary: dict) -> None:
    st, sw, pv = summary["stereo"], summary["sway"], summary["provenance"]
    files = summary["files"]
    pairs_rows = "".join(
        f"<tr><td>{p['pair']}</td><td>{p['seed']}</td><td class='num'>{num(p['trolley_start_offset_m'])}</td>"
        f"<td>{escape(p['no_measurement_reason'] or 'measured')}</td>"
        f"<td class='num'>{num(p['metrics'].get('marker.rms_rel_error_pct'))}</td>"
        f"<td class='num'>{num(p['metrics'].get('depth.abs_rel'))}</td>"
        f"<td class='num'>{num(p['metrics'].get('heightmap.rmse_m'))}</td>"
        f"<td class='num'>{num(p['stereo_ms'])}</td></tr>" for p in st["pairs"])
    inputs = [k for k in files if k.startswith("inputs/stereo/pair_00")]
    sway_frames = [k for k in files if k.startswith("inputs/sway/")]
    shown = inputs + sway_frames[:1] + sway_frames[-1:]
    figures = [k for k in ("marker_errors.png", "depth_error.png", "sway.png", "sway2d.png") if k in files]
    downlook_frames = [k for k in files if k.startswith("inputs/downlook/")]
    shown += downlook_frames[:1]
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>craneval evaluate: {escape(summary['scenario']['name'])}</title>
<style>{CSS}</style></head><body><main>
<h1>craneval evaluate: {escape(summary['scenario']['name'])}</h1>
<p class="meta">{escape(pv['command'])} — started {escape(pv['started_at'])}, {num(pv['wall_s'])} s,
commit {escape(pv['git']['commit'])}{' (dirty)' if pv['git']['dirty'] else ''}; plan {escape(summary['plan']['name'])};
modules {escape(summary['modules']['stereo'])} ({escape(summary['modules']['stereo_mode'])}),
{escape(summary['modules']['sway'])} ({escape(summary['modules']['sway_mode'])})</p>
<h2>Markers ({st['markers'].get('markers', 0)} markers x {st['markers'].get('pairs', 0)} pairs)</h2>
{_table(list(st['markers'].items()))}
{_marker_table(st['per_marker'])}
<h2>Dense depth and height map (median over the pairs)</h2>
{_table(list(st['dense_median'].items()))}
<h2>Sway ({sw['frames']} frames, rope {num(sw['rope_length_m'])} m)</h2>
{_table(list(sw['metrics'].items()) + [('dropouts', sw['dropouts'])] + [(f'no measurement: {k}', v) for k, v in sw['no_measurement'].items()])}
{_sway2d_section(summary)}
<h2>Pairs</h2>
<table><tr><th>pair</th><th>seed</th><th>trolley offset [m]</th><th>result</th><th>marker RMS [%]</th>
<th>depth abs rel</th><th>height map RMSE [m]</th><th>module [ms]</th></tr>{pairs_rows}</table>
<h2>Error plots</h2>
{''.join(img_tag(f, files[f]) + f'<p class="meta">{escape(files[f])}</p>' for f in figures)}
<h2>What the modules saw</h2>
{''.join(img_tag(f, files[f], 480) + f'<p class="meta">{escape(files[f])}</p>' for f in shown)}
<h2>Files</h2><ul>{''.join(f'<li><code>{escape(k)}</code>: {escape(v)}</li>' for k, v in files.items() if not k.startswith('inputs/'))}
<li><code>inputs/</code>: {len(files) - sum(1 for k in files if not k.startswith('inputs/'))} DN images</li></ul>
</main></body></html>
"""
    (tmp / "index.html").write_text(page, encoding="utf-8")
