"""What ``craneval map`` writes: maps, truth maps, error image, ``summary.json`` and ``index.html``.

Layout of the output directory (built whole, :func:`harness.io.atomic.atomic_directory`):

==========================  ===============================================================
file                        content
==========================  ===============================================================
``height.npy``              fused height [m] (ny, nx) float32, NaN = unknown
``sigma.npy``, ``n_obs.npy``  its 1-sigma [m] and accepted pairs per cell
``height.png`` (+ .json)    16-bit height PNG with scale and offset (sidecar)
``height.ply``              known cells as points (cell centre x, y, height)
``truth.npy``               exact truth height [m] (centre ray), ``truth_steps.npy`` step cells
``obstacles.npy``           obstacle label image (0 = free or unknown)
``seen.npy``                cells the scan sees (both shots of a pair; occlusion included)
``map.png``, ``truth.png``, ``error.png``, ``coverage.png``  the images of the HTML page (coverage:
                            seen and mapped, seen and unknown, mapped but unseen; the stops'
                            stereo footprints outlined)
``summary.json``            metrics, pair reports, plan, obstacles, timings
``index.html``              the page
==========================  ===============================================================
"""
from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from harness.io.atomic import atomic_directory, write_json
from harness.mapping.run import MapRun
from harness.report.html import CSS, escape, num, pyplot
from sensors.stereo.map_output import export_map_ply, save_height_png

#: Colour range of the error image [m] (symmetric).
ERROR_RANGE_M = 0.05


#: Classes of the coverage image: value, colour, legend.
COVERAGE_CLASSES = ((1, "#4caf50", "seen, mapped"), (2, "#e53935", "seen, unknown"), (3, "#212121", "mapped, unseen"))


def _image(path: Path, a: np.ndarray, grid, title: str, *, cmap, vmin: float, vmax: float, label: str = "m",
           decorate=None) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 5.0))
    ext = (grid.x0_m, grid.x0_m + grid.nx * grid.cell_m, grid.y0_m, grid.y0_m + grid.ny * grid.cell_m)
    im = ax.imshow(np.ma.masked_invalid(a), origin="lower", extent=ext, cmap=cmap, vmin=vmin, vmax=vmax,
                   interpolation="nearest")
    ax.set_xlabel("crane x [m]")
    ax.set_ylabel("crane y [m]")
    ax.set_title(title)
    if decorate:
        decorate(ax)
    else:
        fig.colorbar(im, ax=ax, label=label)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def coverage_classes(seen: np.ndarray, height_m: np.ndarray) -> np.ndarray:
    """Per cell the class of :data:`COVERAGE_CLASSES` (NaN: neither seen nor mapped)."""
    known = np.isfinite(height_m)
    out = np.full(seen.shape, np.nan)
    out[seen & known], out[seen & ~known], out[~seen & known] = 1, 2, 3
    return out


def _coverage_image(path: Path, run: MapRun, footprint) -> None:
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch, Rectangle
    (fx0, fx1), (fy0, fy1) = footprint

    def decorate(ax):
        for x, y in run.plan.stops:
            ax.add_patch(Rectangle((x + fx0, y + fy0), fx1 - fx0, fy1 - fy0, fill=False, lw=0.6, ec="#1565c0"))
        handles = [Patch(color=c, label=t) for _, c, t in COVERAGE_CLASSES]
        ax.legend(handles=handles + [Patch(fill=False, ec="#1565c0", label="stop footprints")], fontsize=7,
                  loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)

    cmap = ListedColormap([c for _, c, _ in COVERAGE_CLASSES])
    cov = run.scores.coverage
    _image(path, coverage_classes(run.seen, run.fusion.height_m), run.plan.grid,
           f"coverage {cov:.3f} of the seen floor ({len(run.plan.stops)} stops)", cmap=cmap, vmin=0.5, vmax=3.5,
           decorate=decorate)


def summary(run: MapRun, *, scenario: str, quick: bool, footprint) -> dict:
    labels, obs = run.obstacles
    return {"format": 1, "scenario": scenario, "quick": quick, "metrics": run.scores.as_metrics(),
            "counts": run.scores.counts, "grid": asdict(run.plan.grid), "stops": [list(s) for s in run.plan.stops],
            "scan": {"stereo_footprint_m": [list(map(float, a)) for a in footprint], "seen_cells": int(run.seen.sum()),
                     "grid_cells": int(run.seen.size)},
            "pairs": [asdict(r) for r in run.fusion.reports],
            "no_measurement": {str(k): v for k, v in run.no_measurement.items()},
            "obstacles": [asdict(o) for o in obs],
            "true_obstacles": run.true_obstacles, "objects": run.objects,
            "timings": {"fuse_ms": run.fuse_ms, "fuse_max_ms": max(run.fuse_ms, default=float("nan")),
                        "sense_ms": run.sense_ms, "render_s": run.render_s}}, labels


#: The images of the page, in order, with their captions.
PAGE_IMAGES = (("map", "fused height map (white: unknown)"), ("truth", "exact truth height (seen floor)"),
               ("error", f"map - truth, +-{ERROR_RANGE_M * 1e3:.0f} mm"),
               ("coverage", "what the scan sees and what the map knows"))


def _page(s: dict) -> str:
    rows = "".join(f"<tr><td>{escape(k)}</td><td>{num(v)}</td></tr>" for k, v in s["metrics"].items())
    rej = [p for p in s["pairs"] if not p["accepted"]]
    rej_rows = "".join(f"<tr><td>{p['pair_id']}</td><td>{escape(p['reason'])}</td><td>{num(p['offset_m'])}</td>"
                       f"<td>{escape(p['best_shift_cells'])}</td></tr>" for p in rej) or "<tr><td colspan=4>none</td></tr>"
    imgs = "".join(f'<figure><img src="{n}.png" alt="{n}"><figcaption>{escape(cap)}</figcaption></figure>'
                   for n, cap in PAGE_IMAGES)
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>map {escape(s['scenario'])}</title>"
            f"<style>{CSS}</style></head><body><h1>Workspace map: {escape(s['scenario'])}</h1>"
            f"<p>{len(s['stops'])} stops, {len(s['true_obstacles'])} true obstacles, {len(s['obstacles'])} found"
            f"{' (quick)' if s['quick'] else ''}.</p>{imgs}<h2>Metrics</h2><table>{rows}</table>"
            f"<h2>Rejected pairs</h2><table><tr><th>pair</th><th>reason</th><th>offset [m]</th>"
            f"<th>best shift [cells]</th></tr>{rej_rows}</table></body></html>")


def write_output(out: str | Path, run: MapRun, *, scenario: str, quick: bool, footprint, overwrite: bool = False) -> dict:
    """Write the whole output directory atomically; returns the summary. ``footprint``: a stop's
    stereo footprint relative to it (:func:`harness.mapping.run.stereo_footprint_m`)."""
    f, g = run.fusion, run.plan.grid
    with atomic_directory(out, overwrite=overwrite) as tmp:
        h = f.height_m
        np.save(tmp / "height.npy", h)
        np.save(tmp / "sigma.npy", f.sigma_m)
        np.save(tmp / "n_obs.npy", f.n_obs)
        np.save(tmp / "truth.npy", run.truth.height_m)
        np.save(tmp / "truth_steps.npy", run.truth.step_cells(0.01))
        np.save(tmp / "seen.npy", run.seen)
        save_height_png(tmp / "height.png", h, g)
        export_map_ply(tmp / "height.ply", h, g)
        s, labels = summary(run, scenario=scenario, quick=quick, footprint=footprint)
        np.save(tmp / "obstacles.npy", labels)
        top = float(np.nanmax(run.truth.height_m)) if np.isfinite(run.truth.height_m).any() else 1.0
        _image(tmp / "map.png", h, g, "fused height", cmap="viridis", vmin=0.0, vmax=top)
        _image(tmp / "truth.png", np.where(run.seen, run.truth.height_m, np.nan), g, "truth (seen floor)",
               cmap="viridis", vmin=0.0, vmax=top)
        _image(tmp / "error.png", np.where(run.seen, h - run.truth.height_m, np.nan), g, "map - truth",
               cmap="RdBu_r", vmin=-ERROR_RANGE_M, vmax=ERROR_RANGE_M)
        _coverage_image(tmp / "coverage.png", run, footprint)
        write_json(tmp / "summary.json", s)
        (tmp / "index.html").write_text(_page(s))
    return s
