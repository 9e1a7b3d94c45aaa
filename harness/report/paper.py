"""The page of ``craneval paper``: its figures (PNG, matplotlib Agg) and a self-contained index.html.

Everything here reads the summary dict that :mod:`harness.paper.run` writes to ``summary.json`` (and
the per-frame sway series), so the page can be rebuilt from those alone and says nothing that the
summary does not hold.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.report.html import escape, pyplot
from harness.paper.plan import RAIL_TEXT

MODES = ("paper", "refined")
_COLOUR = {"paper": "#c0392b", "refined": "#1f6fb2", "published": "#444444", "true": "#222222"}
#: Sideways shift of each point series in Fig. 4/5 [m], so that markers at one range stay apart.
_SHIFT_M = {("paper", "level"): 0.015, ("paper", "rotated"): 0.03, ("refined", "level"): -0.03,
            ("refined", "rotated"): -0.015}


# --- figures ------------------------------------------------------------------------------------

def _ours_sigma_m(r: np.ndarray, model: dict) -> np.ndarray:
    return np.sqrt((model["baseline_rel"] * r) ** 2 + (model["disparity_sigma_px"] * r ** 2 / model["k_px_m"]) ** 2)


def plot_uncertainty(summary: dict, path: Path) -> None:
    """Fig. 4/5: range error against distance, eq. (2)'s ±0.5 px band and ours, the markers on them."""
    plt = pyplot()
    ref = summary["paper_reference"]
    k = ref["k_px_m"]
    st = summary["stereo"]
    r = np.linspace(1.0, 2.8, 200)
    eq2 = r ** 2 / k * ref["eq2_disparity_step_px"]
    ours = _ours_sigma_m(r, st["refined"]["uncertainty_model"])
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.4), layout="constrained")
    for ax, zoom in zip(axes, (False, True)):
        if not zoom:
            ax.fill_between(r, -eq2, eq2, color="#f2c9c4", label="eq. (2), ±0.5 px disparity")
        ax.fill_between(r, -ours, ours, color="#b9d3ee", alpha=0.9, label="ours (refined), ±1σ stated")
        ax.axhline(0, color="#888", lw=0.8)
        if not zoom:
            pub = ref["tab2"]
            ax.errorbar([m["range_real_m"] for m in pub], [m["range_est_m"] - m["range_real_m"] for m in pub],
                        yerr=[m["uncertainty_m"] for m in pub], fmt="s", color=_COLOUR["published"], capsize=3,
                        label="paper's estimate (Tab. 2)")
        for mode in (("refined",) if zoom else MODES):
            for rail, marker, fill in (("level", "o", "full"), ("rotated", "^", "none")):
                rows = st[mode]["markers"] if rail == "level" else st[mode]["rotated"]["markers"]
                # a small sideways shift per series keeps points at the same range apart
                dx = _SHIFT_M[mode, rail] if not zoom else _SHIFT_M[mode, rail] - _SHIFT_M["refined", "level"]
                ax.errorbar([m["range_true_m"] + dx for m in rows], [m["error_m"] for m in rows],
                            yerr=[m["error_sd_m"] for m in rows], fmt=marker, fillstyle=fill, color=_COLOUR[mode],
                            capsize=3, label=f"ours, {mode} mode, {RAIL_TEXT[rail]}")
        ax.set_xlabel("range to the marker [m]")
        ax.set_ylabel("range error, estimate − truth [m]")
        ax.grid(alpha=0.3)
        ax.set_xlim(r[0], r[-1])
        if zoom:
            span = max(float(ours.max()), *(abs(m["error_m"]) + m["error_sd_m"] for rail in ("level", "rotated")
                                            for m in (st["refined"]["markers"] if rail == "level"
                                                      else st["refined"]["rotated"]["markers"])))
            ax.set_ylim(-1.3 * span, 1.3 * span)
            ax.set_title("(b) refined mode, zoomed")
        else:
            ax.set_title("(a) paper's band and markers, ours in both modes")
    handles = {}
    for ax in axes:  # one legend for both panels, below them, where it hides no point
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncol=3, fontsize=8.5, frameon=False)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_sway(summary: dict, series: dict, path: Path) -> None:
    """Fig. 7: the free sway, true and measured angle over time, and each mode's error trace."""
    plt = pyplot()
    t = np.asarray(series["timestamp_s"], float)
    true = np.asarray(series["true_deg"], float)
    fig, axes = plt.subplots(3, 1, figsize=(12, 7.5), sharex=True, constrained_layout=True,
                             gridspec_kw={"height_ratios": [2, 1, 1]})
    tt = np.linspace(t[0], t[-1], 400)
    axes[0].plot(tt, np.interp(tt, t, true), color=_COLOUR["true"], lw=1, alpha=0.5)
    axes[0].plot(t, true, ".", color=_COLOUR["true"], label="true sway (pendulum, mid-exposure)")
    for mode, mk in zip(MODES, ("o", "x")):
        est = np.asarray(series[f"{mode}_deg"], float)
        ok = np.isfinite(est)
        axes[0].plot(t[ok], est[ok], mk, fillstyle="none", color=_COLOUR[mode], label=f"measured, {mode} mode")
    axes[0].set_ylabel("sway angle [deg]")
    lo, hi = axes[0].get_ylim()
    axes[0].set_ylim(lo, hi + 0.3 * (hi - lo))  # headroom: the legend sits above the swing, not on it
    axes[0].legend(fontsize=8, loc="upper center", ncol=3)
    axes[0].grid(alpha=0.3)
    axes[0].set_title("(a) free sway, true and measured angle")
    for ax, mode, tag in zip(axes[1:], MODES, ("b", "c")):
        est = np.asarray(series[f"{mode}_deg"], float)
        ok = np.isfinite(est)
        s = summary["sway"][mode]
        ax.axhline(0, color="#888", lw=0.8)
        if ok.any():
            ax.plot(t[ok], est[ok] - true[ok], "o-", ms=3, lw=0.8, color=_COLOUR[mode])
        if (~ok).any():
            lo = ax.get_ylim()[0] if ok.any() else -1.0
            ax.plot(t[~ok], np.full((~ok).sum(), lo), "|", ms=12, color="#e67e22", label="no measurement")
            ax.legend(fontsize=8, loc="upper right")
        if not ok.any():
            ax.text(0.5, 0.5, f"no measurement in any of {s['frames']} frames", transform=ax.transAxes,
                    ha="center", va="center", color="#e67e22")
        ax.set_ylabel("error [deg]")
        ax.grid(alpha=0.3)
        ax.set_title(f"({tag}) {mode} mode, estimate − truth: RMSE {s['rmse_deg']:.3f}°, "
                     f"bias {s['bias_deg']:+.3f}°, dropouts {s['frames'] - s['frames_measured']}/{s['frames']}")
    axes[-1].set_xlabel("time [s]")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_figures(out_dir: Path, summary: dict, series: dict) -> dict[str, str]:
    """Both figures into ``out_dir``; returns file name -> meaning."""
    plot_uncertainty(summary, out_dir / "fig4_uncertainty.png")
    plot_sway(summary, series, out_dir / "fig7_sway.png")
    return {"fig4_uncertainty.png": "Fig. 4/5: range error and uncertainty bands against distance",
            "fig7_sway.png": "Fig. 7: free sway, true and measured angle, error traces"}


# --- the page -----------------------------------------------------------------------------------

_CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; color: #222; margin: 0; background: #fafafa; }
main { max-width: 1180px; margin: 0 auto; padding: 24px 32px 64px; background: #fff; }
h1 { font-size: 26px; margin: 0 0 4px; } h2 { font-size: 20px; margin: 36px 0 8px; border-bottom: 1px solid #ddd; }
.sub { color: #666; margin: 0 0 16px; }
table { border-collapse: collapse; margin: 8px 0 4px; font-variant-numeric: tabular-nums; }
th, td { padding: 4px 8px; border-bottom: 1px solid #e4e4e4; text-align: right; vertical-align: top; white-space: nowrap; }
.scroll { overflow-x: auto; } table.left td { text-align: left; }
th { background: #f3f5f7; font-weight: 600; } td:first-child, th:first-child { text-align: left; }
td small, th small { color: #777; display: block; font-size: 12px; font-weight: normal; }
.bad { color: #b03a2e; } .good { color: #1e7b3c; }
.note { color: #555; font-size: 13.5px; max-width: 980px; }
.glance { background: #f3f7fb; border-left: 4px solid #1f6fb2; padding: 10px 16px; margin: 12px 0; }
.glance li { margin: 3px 0; }
figure { margin: 12px 0; } figure img { max-width: 100%; border: 1px solid #e4e4e4; }
figcaption { color: #555; font-size: 13.5px; }
.thumbs { display: flex; flex-wrap: wrap; gap: 10px; } .thumbs figure { width: 270px; margin: 0; }
.thumbs img { width: 270px; }
code { background: #f2f2f2; padding: 1px 4px; border-radius: 3px; font-size: 13px; }
pre { background: #f6f6f6; padding: 10px; overflow-x: auto; font-size: 12.5px; }
"""


def _f(x: float, nd: int = 3) -> str:
    return f"{x:.{nd}f}"


def _pct(x: float, nd: int = 2) -> str:
    return f"{x:+.{nd}f}"


def _table(head: list[str] | None, rows: list[list[str]], *, cls: str = "") -> str:
    """A table from pre-escaped cell HTML (``head`` None: no header row)."""
    th = "" if head is None else "<thead><tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr></thead>"
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f'<div class="scroll"><table class="{cls}">{th}<tbody>{body}</tbody></table></div>'.replace(' class=""', "")


def _tab2(summary: dict, rail: str) -> str:
    st = summary["stereo"]
    rows_by_mode = {m: (st[m]["markers"] if rail == "level" else st[m]["rotated"]["markers"]) for m in MODES}
    out = []
    for i, pm in enumerate(summary["paper_reference"]["tab2"]):
        row = [f"{pm['id']}", f"{_f(pm['range_real_m'])}<small>ours {_f(rows_by_mode['refined'][i]['range_true_m'], 4)}"
               "</small>", f"{_f(pm['range_est_m'])} ± {_f(pm['uncertainty_m'])}"
               f"<small>error {_pct(100 * (pm['range_est_m'] - pm['range_real_m']) / pm['range_real_m'], 1)} %</small>"]
        for m in MODES:
            r = rows_by_mode[m][i]
            found = "" if r["pairs_found"] == r["pairs"] else \
                f'<small class="bad">found in {r["pairs_found"]} of {r["pairs"]}</small>'
            row.append(f"{_f(r['range_est_m'], 4)} ± {_f(r['uncertainty_m'], 4)}"
                       f"<small>sd {_f(r['range_est_sd_m'], 4)}</small>{found}")
            row.append(f"{_pct(r['error_pct'])}<small>sd {_f(r['error_sd_pct'], 2)}</small>")
        out.append(row)
    agg = ["RMS error", "", f"{summary['paper_reference']['tab2_rms_rel_pct']:.1f} %"]
    for m in MODES:
        s = st[m] if rail == "level" else st[m]["rotated"]
        agg += ["", f"{s['rms_rel_pct']:.2f} %<small>max {s['max_abs_rel_pct']:.2f} %</small>"]
    out.append([f"<b>{c}</b>" if c else "" for c in agg])
    n = st["paper"]["pairs"]
    head = ["marker", "real range [m]", "paper's estimate [m]",
            f"ours, paper mode [m]<small>mean of {n} pairs</small>", "error [%]",
            f"ours, refined [m]<small>mean of {n} pairs</small>", "error [%]"]
    return _table(head, out)


def _failures(d: dict) -> str:
    return ", ".join(f"{escape(k)} × {v}" for k, v in sorted(d.items())) or "none"


def _sway_table(summary: dict) -> str:
    rows = []
    for m in MODES:
        s = summary["sway"][m]
        cls = "bad" if s["frames_measured"] < s["frames"] else ""
        rows.append([f"{m} mode", _f(s["rmse_deg"], 4), _pct(s["bias_deg"], 4), _f(s["max_abs_deg"], 4),
                     _f(s["p95_abs_deg"], 4), f'<span class="{cls}">{s["dropout_rate"]:.0%}</span>'
                     f"<small>{s['frames_measured']} of {s['frames']} measured</small>", _failures(s["failures"]),
                     _f(s["latency_ms_median_rendered"], 3)])
    return _table(["", "RMSE [°]", "bias [°]", "max |err| [°]", "p95 |err| [°]", "dropouts", "no measurement",
                   "ms / frame (rendered)"], rows)


def _tab3(summary: dict) -> str:
    ref, tm = summary["paper_reference"], summary["timing"]
    rows = []
    for step, p in ref["tab3_ms"].items():
        row = [escape(p["label"]), f"{p['mean']:.2f} ± {p['sd']:.2f}<small>{p['min']:.2f} – {p['max']:.2f}</small>"]
        for m in MODES:
            s = tm[m]["sway_steps_ms"].get(step)
            row.append("not comparable<small>simulated camera</small>" if s is None else
                       f"{s['median_ms']:.4f}<small>mean {s['mean_ms']:.4f} ± {s['sd_ms']:.4f}, "
                       f"{s['min_ms']:.4f} – {s['max_ms']:.4f}</small>")
        rows.append(row)
    steps_26 = ref["tab3_total_ms"]["mean"] - ref["tab3_ms"]["acquire"]["mean"]
    rows.append(["<b>steps 2–6</b>", f"<b>{steps_26:.2f}</b>"] +
                [f"<b>{tm[m]['sway_steps_2_to_6_median_ms']:.3f}</b><small>sum of medians</small>" for m in MODES])
    rows.append(["<b>total per frame</b>", f"<b>{ref['tab3_total_ms']['mean']:.2f}</b>"
                 f"<small>{ref['tab3_total_ms']['min']:.2f} – {ref['tab3_total_ms']['max']:.2f}, with step 1</small>"] +
                [f"<b>{tm[m]['sway_ms_per_frame_median']:.3f}</b><small>measure() median, "
                 f"{tm[m]['sway_ms_per_frame']['n']} frames</small>" for m in MODES])
    rows.append(["stereo, one pair", "–"] +
                [f"{tm[m]['stereo_ms_per_pair_median']:.1f}<small>median of {tm[m]['stereo_pairs_timed']} "
                 "rendered pairs</small>" for m in MODES])
    return _table(["step", "paper [ms]", "ours, paper mode [ms]", "ours, refined [ms]"], rows)


def _glance(summary: dict) -> str:
    st, sw, tm = summary["stereo"], summary["sway"], summary["timing"]
    ref = summary["paper_reference"]
    items = [
        f"Motion stereo, paper mode: RMS range error <b>{st['paper']['rms_rel_pct']:.2f} %</b> on a level rail and "
        f"<b>{st['paper']['rotated']['rms_rel_pct']:.2f} %</b> with a 1 mrad camera yaw between the shots "
        f"(the paper: {ref['tab2_rms_rel_pct']:.1f} %). Refined mode: <b>{st['refined']['rms_rel_pct']:.2f} %</b> "
        f"and <b>{st['refined']['rotated']['rms_rel_pct']:.2f} %</b> on the same images.",
        f"Rope sway, free swing from {summary['plan']['sway_initial_deg']:g}°: RMSE "
        f"<b>{sw['refined']['rmse_deg']:.4f}°</b> refined, <b>{sw['paper']['rmse_deg']:.4f}°</b> paper mode; "
        f"frames without a measurement: {sw['refined']['frames'] - sw['refined']['frames_measured']} refined, "
        f"{sw['paper']['frames'] - sw['paper']['frames_measured']} paper mode, of {sw['paper']['frames']}.",
        f"Timing on one core: <b>{tm['refined']['sway_ms_per_frame_median']:.2f} ms</b> (refined) and "
        f"<b>{tm['paper']['sway_ms_per_frame_median']:.3f} ms</b> (paper mode) per sway frame against the paper's "
        f"{ref['tab3_total_ms']['mean']:.2f} ms loop; stereo {tm['refined']['stereo_ms_per_pair_median']:.0f} ms "
        f"(refined) and {tm['paper']['stereo_ms_per_pair_median']:.0f} ms (paper mode) per pair.",
    ]
    for m in MODES:
        if sw[m]["frames_measured"] == 0:
            items.append(f'<span class="bad">The {m} mode measured no sway frame ({_failures(sw[m]["failures"])}); '
                         "its error statistics are those of a constant 0° reading (see summary.json).</span>")
        if st[m]["pairs_failed"] or st[m]["markers_missing"]:
            items.append(f'<span class="bad">Stereo {m} mode: {st[m]["pairs_failed"]} failed pairs '
                         f'({_failures(st[m]["failures"])}), {st[m]["markers_missing"]} markers not found on '
                         "the level rail.</span>")
    return '<ul class="glance">' + "".join(f"<li>{i}</li>" for i in items) + "</ul>"


def _inputs(summary: dict) -> str:
    files = summary["files"]
    pick = [n for n in files if n.endswith("_dn.png") and ("_00_view" in n)]
    sway = sorted(n for n in files if n.startswith("inputs/sway/") and n.endswith("_dn.png"))
    if sway:
        pick += [sway[i] for i in sorted({round(j * (len(sway) - 1) / 3) for j in range(4)})]
    thumbs = "".join(f'<figure><a href="{escape(n)}"><img src="{escape(n)}" alt="{escape(n)}"></a>'
                     f"<figcaption>{escape(files[n].split(':')[0])}</figcaption></figure>" for n in pick)
    listing = "".join(f'<li><a href="{escape(n)}">{escape(n)}</a> — {escape(m)}</li>'
                      for n, m in files.items() if not n.endswith("_dn.png") or n in pick)
    n_dn = sum(n.endswith("_dn.png") for n in files)
    return (f'<div class="thumbs">{thumbs}</div><p class="note">All {n_dn} DN images the modules measured are in '
            f"<code>inputs/</code>; the radiance EXR files hold linear RGB (Y = cd/m² scale) of the first level "
            f"pair and the first sway frame.</p><ul class=\"note\">{listing}</ul>")


def _plan_note(summary: dict) -> str:
    p, prov = summary["plan"], summary["provenance"]
    return (f"<p class=\"note\">Plan <b>{escape(p['name'])}</b>: {p['stereo_pairs']} stereo pairs per rail at "
            f"{p['stereo_spp']} spp, resolution scale {p['stereo_resolution_scale']:g}, trolley start offsets evenly "
            f"over ±{p['trolley_offset_span_m']:g} m, seeds {p['seed']}–{p['seed'] + p['stereo_pairs'] - 1} (the "
            f"same on both rails, so the rails differ only in the yaw); sway: {p['sway_frames']} frames at "
            f"{p['sway_frame_rate_hz']:g} Hz, {p['sway_spp']} spp, resolution scale {p['sway_resolution_scale']:g}, "
            f"released from {p['sway_initial_deg']:g}° at rest, rope {prov['sway_condition']['rope_length_m']:g} m, "
            f"exposure {1e3 * prov['sway_condition']['exposure_s']:g} ms, no motion blur; timing over "
            f"{p['timing_frames']} frames per mode. Every pair and frame is rendered once and both modes measure the "
            f"same DN images. Wall time {prov['wall_s']:.0f} s on {escape(prov['backend']['variant'])} with "
            f"{prov['backend']['thread_count']} threads ({prov['machine']['cpu_count']} cores, shared).</p>")


def write_page(out_dir: Path, summary: dict) -> None:
    """``index.html``: one self-contained page (inline CSS) over the figures and inputs beside it."""
    prov = summary["provenance"]
    git = prov["git"]
    commit = f"{git['commit'][:12]}{' (uncommitted changes)' if git['dirty'] else ''}"
    b = prov["backend"]
    versions = _table(None, [[k, escape(v)] for k, v in (
        ("command", prov["command"]), ("git commit", commit), ("backend", b["variant"]),
        ("mitsuba / drjit", f"{b['mitsuba_version']} / {b['drjit_version']}"),
        ("python", prov["machine"]["python"]), ("platform", prov["machine"]["platform"]),
        ("started", prov["started_at"]), ("extra overrides", " ".join(prov["overrides_user"]) or "none"))],
                      cls="left")
    model = summary["stereo"]["refined"]["uncertainty_model"]
    body = f"""
<h1>The paper's experiments in the synthetic hall</h1>
<p class="sub">craneval paper · plan {escape(summary['plan']['name'])} · {escape(prov['started_at'])} · commit {escape(commit)}</p>
{_glance(summary)}
{_plan_note(summary)}

<h2>Tab. 2 — marker ranges, level rail</h2>
{_tab2(summary, 'level')}
<p class="note">Each of ours is the mean over the pairs ± the module's stated uncertainty (paper mode: eq. (2) at
±0.5 px, as the paper quotes it; refined: one standard deviation), with the spread (sd) of the estimates over the
pairs beneath. Errors are against each pair's own true range (the trolley offset moves it by a few mm; their mean is
beneath the paper's real range).</p>

<h2>Tab. 2 — with a 1 mrad camera yaw between the shots</h2>
{_tab2(summary, 'rotated')}
<p class="note">The same seeds and trolley offsets, the second shot yawed by 1 mrad (about 1.08 px of disparity at
f/φ = 1081 px) — the error source <code>shared/notes/paper.md</code> reads out of the paper's numbers. The paper mode
has no rotation estimate, so every disparity shifts; the refined mode estimates the rotation from the image pair
and rectifies.</p>

<h2>Fig. 4/5 — uncertainty against distance</h2>
<figure><img src="fig4_uncertainty.png" alt="range error and uncertainty bands against distance">
<figcaption>Error bars on our points are the spread over the pairs; the series are shifted sideways by up to 3 cm
so that points at one range stay apart. Our band is fitted to the refined mode's stated
uncertainties: σ² = (a·r)² + (σ<sub>d</sub>·r²/K)² with a = {model['baseline_rel'] * 100:.3f} % (baseline) and
σ<sub>d</sub> = {model['disparity_sigma_px']:.3f} px (disparity), K = B·f/φ = {model['k_px_m']:.2f} px·m.</figcaption></figure>

<h2>Fig. 7 — free sway</h2>
<figure><img src="fig7_sway.png" alt="free sway: true and measured angle, error traces"></figure>
{_sway_table(summary)}
<p class="note">Statistics over the frames with a measurement (<code>shared/notes/metrics.md</code>); a frame without
one counts as a dropout, with its reason. Were no frame measured, the statistics would be those of a constant 0°
reading, so that a silent sensor never scores as a perfect one. The per-frame series is in
<a href="sway_series.csv">sway_series.csv</a>.</p>

<h2>Tab. 3 — time per step</h2>
{_tab3(summary)}
<p class="note">Ours: median over the series, mean ± sd and range beneath. {escape(summary['timing']['source'])}. The
paper's smart camera ran its loop at about 16 Hz; the steps here run on one core of a shared 2-core machine.</p>

<h2>Rendered inputs</h2>
{_inputs(summary)}

<h2>Provenance</h2>
{versions}
<p class="note">Seeds, per-condition overrides, backend and machine are in <a href="summary.json">summary.json</a>
(<code>provenance</code>); every pair and marker is in <a href="stereo_pairs.csv">stereo_pairs.csv</a>.</p>
"""
    page = (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">\n'
            f"<title>craneval paper — {escape(summary['plan']['name'])}</title>\n<style>{_CSS}</style>\n</head>\n"
            f"<body>\n<main>{body}</main>\n</body>\n</html>\n")
    (Path(out_dir) / "index.html").write_text(page, encoding="utf-8")


__all__ = ["plot_sway", "plot_uncertainty", "write_figures", "write_page"]
