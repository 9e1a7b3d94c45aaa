"""The sweep report: ``DIR/index.html`` and its PNGs (``DIR/report/``), from a sweep's results.

Written at the end of ``craneval sweep`` and rewritten by ``craneval report DIR``. The page is
self-contained (inline CSS, no script, no network) and holds:

* **each metric against each swept axis**, the mean with its **95 % confidence band**: Student's t
  interval of the mean, ``mean ± t(0.975, n-1) s / √n``, over the tasks at that axis value — the
  seeds and, where other axes vary too, their values (the axis's main effect). Axes with more than
  :data:`MAX_DISCRETE_VALUES` distinct values (random or Latin-hypercube samplers) are cut into
  :data:`N_BINS` quantile bins. A task without a value (no measurement) is left out of the mean and
  counted under the plot;
* **heat maps for pairs of axes**, one figure per headline metric, coloured around its tolerance;
* the **operating envelope in words**, per headline metric: the largest box of swept values —
  one cut per axis, found greedily — in which every condition (a point of the sweep, over its
  seeds) measured in every task and has the upper end of its 95 % interval within the tolerance.
  The cuts are where the metric crosses its tolerance;
* a **failure gallery** of the worst tasks: the stereo view and the sway frame re-sensed from the
  render cache (decided so: a sweep stores no images, and the cache holds the exact radiance), the
  module's estimate drawn over the truth, the sway series, and a one-line command that reproduces
  the task (a one-task sweep file written beside the page);
* a **trend** over earlier runs of the same sweep in the same results directory (sibling output
  directories of ``DIR`` whose plan names the same sweep and was created earlier), when there are
  any;
* the tasks that failed, with their errors.

Tolerances for the report are defined in one place, :data:`TOLERANCES` (operating limits, looser
than the gate's regression thresholds in the metric registry); the headline metrics are its keys.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from harness.report.envelope import MISS_COST, envelope
from harness.report.figures import (
    code_series,
    plot_axis,
    plot_heatmaps,
    plot_pair_heatmaps,
    plot_trend,
)
from harness.report.gallery import plot_case, worst_cases
from harness.report.html import CSS, escape, img_tag, num, slug
from harness.report.sweep_data import (
    TOLERANCES,
    SweepData,
    commit_of,
    earlier_runs,
    read_sweep,
    tolerance_text,
    value,
    value_label,
    within,
)
from harness.sweep.toml_writer import case_sweep_text

#: Where the PNGs and the reproduction files go, beside DIR/index.html.
ASSET_DIR = "report"

PAGE = "index.html"

#: Up to this many pairs of axes get one heat-map figure each (a panel per metric); more get one
#: figure per metric (a panel per pair).
MAX_PAIR_FIGURES = 3


def _summary_table(data: SweepData) -> str:
    rows = [["metric", "tolerance", "tasks with a value", "median", "min", "max", "within tolerance"]]
    for m in data.headline:
        v = np.array([value(r, m) for r in data.rows])
        fin = v[np.isfinite(v)]
        n_in = sum(within(m, x) for x in v)
        rows.append([m, escape(tolerance_text(m).split(" ", 1)[1]), f"{fin.size} of {v.size}",
                     num(float(np.median(fin))) if fin.size else "–", num(float(fin.min())) if fin.size else "–",
                     num(float(fin.max())) if fin.size else "–", f"{n_in} of {v.size}"])
    head = "".join(f"<th>{c}</th>" for c in rows[0])
    body = "".join("<tr>" + "".join(f'<td{" class=num" if 1 < i < 6 else ""}>{c if i else escape(c)}</td>'
                                    for i, c in enumerate(r)) + "</tr>" for r in rows[1:])
    return f"<table><tr>{head}</tr>{body}</table>"


def _cmd_path(p: Path) -> str:
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p.resolve())


def write_report(root: str | Path, *, cache=None, progress: str | None = None) -> Path:
    """Write ``root/index.html`` and ``root/report/`` (atomically); returns the page's path.

    ``progress``: show the sections' progress on stderr under this name (:class:`harness.progress.Progress`).
    """
    from harness.io.atomic import atomic_directory, atomic_path
    from harness.progress import Progress
    with Progress(1 + len(_SECTIONS), progress or "", unit="step", file=None if progress else _Silent()) as bar:
        bar.set_description("reading results")
        data = read_sweep(root)
        bar.update(1)
        root = data.root
        with atomic_directory(root / ASSET_DIR, overwrite=True) as assets:
            body = _build(data, assets, cache=cache, bar=bar)
        with atomic_path(root / PAGE) as tmp:
            tmp.write_text(body, encoding="utf-8")
    return root / PAGE


class _Silent:
    """A stream that drops what is written (progress nobody asked for)."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass


#: The page's sections in order: (name in the progress, function(data, assets, cache) -> HTML parts).
_SECTIONS = (
    ("header", lambda d, a, c: _header(d)),
    ("envelope", lambda d, a, c: _envelope_section(d)),
    ("axes", lambda d, a, c: _axes_section(d, a)),
    ("heat maps", lambda d, a, c: _heatmap_section(d, a)),
    ("gallery", lambda d, a, c: _gallery_section(d, a, cache=c)),
    ("trend", lambda d, a, c: _trend_section(d, a)),
    ("failed", lambda d, a, c: _failed_section(d)),
    ("setup", lambda d, a, c: _setup_section(d)),
)


def _build(data: SweepData, assets: Path, *, cache, bar) -> str:
    """The page: a header, then one section per concern (each a function below)."""
    parts: list[str] = []
    for name, section in _SECTIONS:
        bar.set_description(name)
        parts += section(data, assets, cache)
        bar.update(1)
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"><title>{escape(data.name)} — "
            f"craneval sweep report</title><style>{CSS}</style></head><body><main>\n" + "\n".join(parts)
            + "\n</main></body></html>\n")


def _adequacy_banner(ok_rows: list[dict]) -> list[str]:
    """A warning when any task's render noise exceeds the adequacy bound (``count.render.inadequate``,
    :func:`harness.render.adequacy.assess_task`): those scores measure the renderer, not the sensor."""
    from harness.render.adequacy import MAX_RENDER_TO_SENSOR_NOISE
    bad = [r for r in ok_rows if r.get("count.render.inadequate") == 1]
    if not bad:
        return []
    worst = max(bad, key=lambda r: r.get("metric.render.noise_ratio", 0.0))
    ids = ", ".join(escape(str(r.get("task_id"))) for r in bad[:8]) + (", ..." if len(bad) > 8 else "")
    return [f'<p class="bad"><b>Render noise too high in {len(bad)} of {len(ok_rows)} tasks</b>: their render noise '
            f'exceeds {MAX_RENDER_TO_SENSOR_NOISE:.2f} of the camera\'s temporal noise (worst '
            f'{worst.get("metric.render.noise_ratio", float("nan")):.2f}, task {escape(str(worst.get("task_id")))}), '
            f'so their scores measure Monte-Carlo noise; raise <code>render.spp</code> '
            f'(column <code>render.inadequate</code>). Tasks: {ids}.</p>']


def _banner(n_plan: int, n_failed: int, n_missing: int) -> list[str]:
    """A visible line at the top when the sweep did not succeed: failed tasks, tasks not run."""
    parts = []
    if n_failed:
        parts.append(f'<p class="banner bad"><strong>{n_failed} of {n_plan} tasks failed</strong>: their '
                     f'metrics are missing from every plot below; see <a href="#failed">failed tasks</a> '
                     f'(<code>craneval sweep --resume --retry-failed</code> runs them again).</p>')
    if n_missing:
        parts.append(f'<p class="banner warn"><strong>{n_missing} of {n_plan} tasks not run</strong> (the sweep '
                     f'was stopped, or lost its workers): <code>craneval sweep --resume</code> runs them.</p>')
    return parts


def _header(data: SweepData) -> list[str]:
    plan = data.plan
    sw = plan.get("sweep", {})
    n_plan = len(plan.get("tasks", []))
    ok = data.ok_rows
    failed = [r for r in data.rows if r.get("status") != "ok"]
    parts: list[str] = []
    commit = commit_of(data)
    first = data.rows[0] if data.rows else {}
    versions = ", ".join(f"{k} {first.get(k + '_version')}" for k in ("craneval", "mitsuba", "drjit", "opencv", "numpy")
                         if first.get(k + "_version"))
    sampler = sw.get("sampler", {})
    parts.append(f"<h1>Sweep report: {escape(data.name)}</h1>")
    parts.extend(_banner(n_plan, len(failed), n_plan - len(data.rows)))
    parts += _adequacy_banner(ok)
    parts.append(
        f'<p class="meta">{escape(str(data.root))} · {n_plan} tasks planned, {len(ok)} ok, {len(failed)} failed, '
        f'{n_plan - len(data.rows)} not run · {sampler.get("kind", "grid")} sampler, '
        f'{sampler.get("seeds_per_point", 1)} seed(s) per point · created {escape(plan.get("created_at", "?"))} · '
        f'git {escape(commit)} · {escape(versions or "-")}</p>')
    nav = ["envelope", "axes", "heat maps" if len(data.axes) >= 2 else None, "gallery", "trend", "failed" if failed else None,
           "setup"]
    parts.append("<nav>" + "".join(f'<a href="#{slug(n)}">{n}</a>' for n in nav if n) + "</nav>")
    return parts


def _envelope_section(data: SweepData) -> list[str]:
    parts: list[str] = []
    parts.append('<h2 id="envelope">Operating envelope</h2>')
    head = data.headline
    if not head:
        parts.append("<p>None of the report's headline metrics is in these results (see "
                     "<code>harness.report.sweep_data.TOLERANCES</code>).</p>")
    else:
        envs = [envelope(data, m) for m in head]
        parts.append(
            "<p>Per headline metric, a box of swept values — one range per axis — whose conditions meet the "
            "tolerance: every task of the condition measured, and the upper end of the 95 % interval of its mean "
            "over the seeds is within the tolerance. The box's edges are where the metric crosses its tolerance "
            "(found by a local search over the axes' values or quantile bins; a condition that misses it inside the box "
            f"counts as much as {MISS_COST:g} that meet it outside, and the sentence says how many).</p><ul>")
        for env in envs:
            cls = "ok" if "everywhere" in env.text else ("bad" if "nowhere" in env.text else "")
            held = (f' <span class="meta">(the box holds {env.in_box} of the {env.total} conditions)</span>'
                    if env.in_box else "")
            parts.append(f'<li class="{cls}">{escape(env.text)}{held}</li>')
        parts.append("</ul>")
        parts.append(_summary_table(data))
        parts.append("<details><summary>Where the tolerances come from</summary><table><tr><th>metric</th>"
                     "<th>tolerance</th><th>why</th></tr>" + "".join(
                         f"<tr><td>{escape(m)}</td><td>{escape(tolerance_text(m))}</td><td>{escape(TOLERANCES[m].why)}</td></tr>"
                         for m in head) + "</table></details>")
    return parts


def _axes_section(data: SweepData, assets: Path) -> list[str]:
    parts: list[str] = []
    a, head = f"{ASSET_DIR}/", data.headline
    parts.append('<h2 id="axes">Metrics against each swept axis</h2>')
    if not data.axes:
        parts.append("<p>This sweep has no axes (one condition).</p>")
    else:
        parts.append("<p>Mean over the tasks at each value (dots: single tasks) with the 95 % Student-t interval "
                     "of the mean, mean ± t(0.975, n−1)·s/√n, over the seeds — and over the other axes' values where "
                     "they vary too. Dashed red: the tolerance. Tasks without a value (no measurement) are counted "
                     "in the corner, not averaged.</p>")
        others = [m for m in data.metrics if m not in head]
        for i, axis in enumerate(data.axes):
            parts.append(f"<h3>{escape(axis.key)}</h3>")
            if head:
                name = f"axis-{i}-{slug(axis.key)}.png"
                plot_axis(data, axis, head, assets / name, ncols=3, scatter=True)
                parts.append(img_tag(a + name, f"headline metrics against {axis.key}"))
            if others:
                name = f"axis-{i}-{slug(axis.key)}-all.png"
                plot_axis(data, axis, others, assets / name, ncols=5, scatter=False, size=(2.6, 1.9), dpi=75)
                parts.append(f"<details><summary>every other metric against {escape(axis.key)} ({len(others)})</summary>"
                             + img_tag(a + name, f"every other metric against {axis.key}") + "</details>")
    return parts


def _heatmap_section(data: SweepData, assets: Path) -> list[str]:
    parts: list[str] = []
    a, head = f"{ASSET_DIR}/", data.headline
    if len(data.axes) < 2:
        return parts
    parts.append('<h2 id="heat-maps">Heat maps for pairs of axes</h2>')
    parts.append("<p>Mean per cell over its tasks (|mean| for signed errors), coloured green within and red "
                 "beyond the tolerance; grey: no value.</p>")
    shown = head or data.metrics[:8]
    pairs = [(i, j) for i in range(len(data.axes)) for j in range(i + 1, len(data.axes))]
    if len(pairs) <= MAX_PAIR_FIGURES:  # few pairs: one figure per pair, a panel per metric
        for i, j in pairs:
            name = f"heat-{i}-{j}.png"
            plot_pair_heatmaps(data, i, j, shown, assets / name)
            parts.append(f"<h3>{escape(data.axes[j].key)} against {escape(data.axes[i].key)}</h3>"
                         + img_tag(a + name, f"heat maps over {data.axes[i].key} and {data.axes[j].key}"))
    else:  # many pairs: one figure per metric, a panel per pair
        for m in shown:
            name = f"heat-{slug(m)}.png"
            plot_heatmaps(data, m, assets / name)
            parts.append(f"<h3>{escape(m)}</h3>" + img_tag(a + name, f"heat maps of {m}"))
    return parts


def _gallery_section(data: SweepData, assets: Path, *, cache) -> list[str]:
    parts: list[str] = []
    a, head = f"{ASSET_DIR}/", data.headline
    parts.append('<h2 id="gallery">Failure gallery</h2>')
    cases = worst_cases(data)
    if not cases:
        parts.append("<p>No task misses a tolerance.</p>" if head else "<p>No headline metrics to judge.</p>")
    else:
        parts.append(f"<p>The {len(cases)} worst conditions, each by its worst seed (most headline metrics beyond "
                     "tolerance, then by how far), re-sensed from the render cache. Each reproduces with its one-task "
                     "sweep file.</p>")
    for k, case in enumerate(cases):
        r = case.row
        params = ", ".join(f"{key.removeprefix('param.')}={value_label(v)}" for key, v in r.items()
                           if key.startswith("param."))
        case_file = assets / f"case-{r['task_id']}.toml"
        case_file.write_text(case_sweep_text(data.plan, r))
        img = f"case-{r['task_id']}.png"
        try:
            note = plot_case(data, case, assets / img, cache=cache)
        except Exception as exc:  # one bad case must not cost the page
            note = f"figure failed: {type(exc).__name__}: {exc}"
            img = None
        final_case = data.root / ASSET_DIR / case_file.name
        cmd = f"craneval sweep {_cmd_path(final_case)} --out out/case-{r['task_id']}"
        bad = "; ".join(f"{m} = {num(v) if math.isfinite(v) else 'no measurement'} "
                        f"(tolerance {tolerance_text(m).split(' ', 1)[1]})" for m, v in case.bad[:5])
        parts.append(f'<div class="case"><h3>{k + 1}. task {escape(r["task_id"])} · {escape(params or "nominal")}, '
                     f'seed {escape(r["seed"])}</h3><p class="bad">{escape(bad)}'
                     f'{" and " + str(len(case.bad) - 5) + " more" if len(case.bad) > 5 else ""}</p>'
                     + (img_tag(a + img, f"task {r['task_id']}: images and sway series") if img else "")
                     + (f'<p class="warn">{escape(note)}</p>' if note else "")
                     + f"<p>Reproduce: <code>{escape(cmd)}</code></p></div>")
    return parts


def _trend_section(data: SweepData, assets: Path) -> list[str]:
    parts: list[str] = []
    a, head = f"{ASSET_DIR}/", data.headline
    parts.append('<h2 id="trend">Trend over earlier runs</h2>')
    runs = earlier_runs(data)
    if not runs:
        parts.append(f"<p>No earlier run of the sweep {escape(data.name)!s} beside this one in "
                     f"{escape(str(data.root.resolve().parent))}.</p>")
    else:
        series = runs + [data]
        metrics = head or data.metrics[:6]
        plot_trend(series, metrics, assets / "trend.png")
        parts.append(f"<p>{len(runs)} earlier run(s) of {escape(data.name)} in {escape(str(data.root.resolve().parent))}, "
                     "this one last: median and quartiles over each run's tasks.</p>" + img_tag(a + "trend.png", "trend"))
        nums = code_series(series)
        if nums[-1]:
            parts.append(f"<p>The code that made the results changed {nums[-1]} time(s) over these runs (render-code "
                         "digest or metric definitions): the series breaks there and is not joined.</p>")
        parts.append("<table><tr><th>run</th><th>created</th><th>git</th><th>render code</th><th>series</th>"
                     "<th>tasks ok / planned</th></tr>" + "".join(
            f"<tr><td>{escape(d.root.name)}</td><td>{escape(d.plan.get('created_at', ''))}</td><td>{escape(commit_of(d))}</td>"
            f"<td><code>{escape((d.plan.get('code', {}).get('render_code') or 'unrecorded')[:12])}</code></td>"
            f"<td class=num>{n + 1}</td>"
            f"<td class=num>{len(d.ok_rows)} / {len(d.plan.get('tasks', []))}</td></tr>" for d, n in zip(series, nums))
            + "</table>")
    return parts


def _failed_section(data: SweepData) -> list[str]:
    parts: list[str] = []
    failed = [r for r in data.rows if r.get("status") != "ok"]
    if failed:
        parts.append('<h2 id="failed">Failed tasks</h2><table><tr><th>task</th><th>values</th><th>seed</th>'
                     "<th>attempts</th><th>error</th></tr>")
        for r in failed[:50]:
            params = ", ".join(f"{key.removeprefix('param.')}={value_label(v)}" for key, v in r.items()
                               if key.startswith("param."))
            parts.append(f"<tr><td>{escape(r['task_id'])}</td><td>{escape(params)}</td><td>{escape(r['seed'])}</td>"
                         f"<td class=num>{escape(r.get('attempts'))}</td><td>{escape(r.get('error') or '?')}</td></tr>")
        parts.append("</table>" + (f"<p>… and {len(failed) - 50} more.</p>" if len(failed) > 50 else ""))
    return parts


def _setup_section(data: SweepData) -> list[str]:
    parts: list[str] = []
    sw = data.plan.get("sweep", {})
    parts.append('<h2 id="setup">Set-up</h2>')
    parts.append(f"<p>Base <code>{escape(sw.get('base', '?'))}</code>, sweep file "
                 f"<code>{escape(sw.get('source') or '-')}</code>.</p>")
    fixed = sw.get("set", {})
    if fixed:
        parts.append("<table><tr><th>fixed key</th><th>value</th></tr>" + "".join(
            f"<tr><td>{escape(k)}</td><td>{escape(value_label(v))}</td></tr>" for k, v in fixed.items()) + "</table>")
    if sw.get("axes"):
        parts.append("<table><tr><th>swept key</th><th>values</th></tr>" + "".join(
            f"<tr><td>{escape(ax['key'])}</td><td>{escape(value_label(ax.get('values') or ax.get('range')))}"
            f"{' (log)' if ax.get('log') else ''}</td></tr>" for ax in sw["axes"]) + "</table>")
    return parts


def report_after_sweep(out_dir: str | Path, *, cache=None) -> None:
    """The sweep command's hook: write the report; a failure is a warning, never the sweep's exit code."""
    try:
        path = write_report(out_dir, cache=cache, progress="craneval report")
    except Exception as exc:  # the sweep's results are complete and safe; the page is a convenience
        print(f"craneval sweep: warning: report not written ({type(exc).__name__}: {exc}); "
              f"run craneval report {out_dir}", file=sys.stderr)
        return
    print(f"craneval sweep: report in {path}")
