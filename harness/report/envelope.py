"""The operating envelope: the largest box of swept values where every condition meets the tolerance."""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from harness.report.sweep_data import (
    Point,
    SweepData,
    bins_of,
    is_number,
    metric_info,
    point_inside,
    points_of,
    tolerance_text,
    value,
    value_label,
)


@dataclass
class Envelope:
    metric: str
    text: str                  # the sentence
    inside: int                # conditions in the box that meet the tolerance
    in_box: int                # conditions in the box
    total: int                 # conditions in the sweep
    box: dict                  # axis key -> (lo, hi) or allowed categories

#: Keeping a condition that misses the tolerance in the envelope costs as much as dropping this
#: many that meet it: a box edge moves past a slice of the sweep when that slice mostly misses.
MISS_COST = 3.0


def fmt_num(v) -> str:
    return nice(float(v)) if is_number(v) else value_label(v)


def nice(v: float) -> str:
    """Three significant digits without an exponent for hall-sized numbers (4010, 0.000315)."""
    return f"{v:.0f}" if 1000 <= abs(v) < 1e6 else f"{v:.3g}"


def point_bins(data: SweepData, points: list[Point]) -> list[tuple[list, list[int]]]:
    """Per axis: its bins (values, or quantile bins of a sampled axis) and each point's bin index."""
    out = []
    for a in data.axes:
        bins = bins_of(data, a)
        idx = []
        for p in points:
            v = p.params[a.key]
            if not a.numeric:
                idx.append(next(i for i, b in enumerate(bins) if b.label == value_label(v)))
                continue
            x = float(v)
            hit = [i for i, b in enumerate(bins) if b.lo <= x <= b.hi]
            idx.append(hit[-1])  # a value on a quantile edge belongs to the bin it starts (as in bins_of)
        out.append((bins, idx))
    return out


def envelope(data: SweepData, metric: str) -> Envelope:
    """The operating envelope of one metric: a box of swept values, one range (or set of
    categories) per axis, whose conditions meet the tolerance.

    Local search over slices of the sweep (an axis value, or a quantile bin of a sampled axis):
    starting from the whole sweep, set the one axis (to any range of its slices, or any set of its
    categories) that most increases ``kept conditions that meet it - MISS_COST x kept conditions
    that miss it`` (ties: the larger box); stop when no axis change does; "nowhere" when the best box
    scores 0 or less. On a grid this removes exactly the values where the metric fails; on a sampled design
    single stray conditions stay in the box and are counted in the sentence, instead of each
    cutting an axis of its own.
    """
    points = points_of(data)
    ok = np.array([point_inside(p, metric) for p in points], bool)
    per_axis = point_bins(data, points)
    box, current, best = _search_box(data, per_axis, ok)
    if best <= 0:  # no box holds more that meet it than the misses cost: "nowhere"
        current = np.zeros(len(points), bool)
    tol = tolerance_text(metric)
    n_box, n_ok_box = int(current.sum()), int(ok[current].sum())
    if n_box == 0 or n_ok_box == 0:
        best_i = best_point(points, metric)
        where = ""
        if best_i is not None and data.axes:
            where = "; best condition: " + ", ".join(
                f"{k.rsplit('.', 1)[-1]} {fmt_num(v)}" if isinstance(v, dict) else f"{k.rsplit('.', 1)[-1]}={fmt_num(v)}"
                for k, v in points[best_i].params.items())
        text = f"{tol} nowhere in the sweep ({int(ok.sum())} of {len(points)} conditions meet it{where})"
        return Envelope(metric, text, 0, 0, len(points), {})
    clauses, out_box = _box_clauses(data, box, per_axis)
    misses = n_box - n_ok_box
    if clauses:
        text = f"{tol} for " + " and ".join(clauses)
    else:
        text = f"{tol} everywhere in the sweep"
    if misses:
        text += f" (except {misses} of the {n_box} conditions there)"
    return Envelope(metric, text, n_ok_box, n_box, len(points), out_box)


def _search_box(data: SweepData, per_axis, ok: np.ndarray):
    """:func:`envelope`'s local search: ``(box, its members, its score)``; numeric axes as [first, last]
    bin index, categorical ones as a set of bin indices."""
    box: list = [(0, len(bins) - 1) if a.numeric else set(range(len(bins)))
                 for a, (bins, _) in zip(data.axes, per_axis)]
    idx = [np.array(ix, int) for _, ix in per_axis]

    def members(bx) -> np.ndarray:
        m = np.ones(len(ok), bool)
        for a, lim, ix in zip(data.axes, bx, idx):
            m &= (ix >= lim[0]) & (ix <= lim[1]) if a.numeric else np.isin(ix, sorted(lim))
        return m

    def score(m) -> float:
        return float(ok[m].sum() - MISS_COST * (~ok[m]).sum())

    # every range of slices of each numeric axis, every non-empty set of each categorical one's values
    options = []
    for a, (bins, _) in zip(data.axes, per_axis):
        nb = len(bins)
        if a.numeric:
            options.append([(lo, hi) for lo in range(nb) for hi in range(lo, nb)])
        else:
            options.append([set(sub) for r in range(1, nb + 1) for sub in itertools.combinations(range(nb), r)])
    current = members(box)
    best = (score(current), int(current.sum()))
    while True:  # local search: set one axis to its best range given the others, while that helps
        top = None
        for k, opts in enumerate(options):
            for lim in opts:
                if lim == box[k]:
                    continue
                trial = list(box)
                trial[k] = lim
                m = members(trial)
                key = (score(m), int(m.sum()))  # ties: the larger box
                if key > best and (top is None or key > top[0]):
                    top = (key, k, lim)
        if top is None:
            break
        best, box[top[1]] = top[0], top[2]
        current = members(box)
    return box, current, best[0]


def _box_clauses(data: SweepData, box, per_axis) -> tuple[list[str], dict]:
    """The box in words, one clause per axis it cuts, and as ``{key: (lo, hi) or [labels]}``."""
    clauses, out_box = [], {}
    for a, lim, (bins, _) in zip(data.axes, box, per_axis):
        if a.numeric:
            lo_b, hi_b = bins[lim[0]], bins[lim[1]]
            out_box[a.key] = (lo_b.lo, hi_b.hi)
            u = f" {a.unit}" if a.unit else ""
            cut_lo, cut_hi = lim[0] > 0, lim[1] < len(bins) - 1
            if cut_lo and cut_hi and lo_b is hi_b and lo_b.lo == lo_b.hi:
                clauses.append(f"{a.name} = {nice(lo_b.lo)}{u}")
            elif cut_lo and cut_hi:
                clauses.append(f"{a.name} from {nice(lo_b.lo)} to {nice(hi_b.hi)}{u}")
            elif cut_lo:
                clauses.append(f"{a.name} ≥ {nice(lo_b.lo)}{u}")
            elif cut_hi:
                clauses.append(f"{a.name} ≤ {nice(hi_b.hi)}{u}")
        else:
            labs = [bins[i].label for i in sorted(lim)]
            out_box[a.key] = labs
            if len(lim) < len(bins):
                if len(labs) == 1:
                    clauses.append(f"{a.name} {labs[0]}" if "=" in labs[0] else f"{a.name} = {labs[0]}")
                else:
                    clauses.append(f"{a.name} in {{{'; '.join(labs)}}}")
    return clauses, out_box


def best_point(points: list[Point], metric: str):
    _, better = metric_info(metric)
    best, best_v = None, math.inf
    for i, p in enumerate(points):
        vals = np.array([value(r, metric) for r in p.rows])
        if not vals.size or not np.isfinite(vals).any():
            continue
        v = float(np.nanmean(np.abs(vals) if better == "zero" else vals))
        v = -v if better == "higher" else v
        if v < best_v:
            best, best_v = i, v
    return best
