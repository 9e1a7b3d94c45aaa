"""Runs of holes in a disparity map and the checked values that fill them (the "accurate" profile).

A hole run along a row is bounded by the nearest valid values before and after it. Those two
values say which holes the second view cannot see (:meth:`HoleRuns.hidden`), which ones lie in the
left border strip whose matches fall outside the second image (:meth:`HoleRuns.outside`), and they
are the surfaces that :func:`census_choice` weighs against a coarse match. Everything works on the
holes' flat indices (no full-frame pass besides the census transform).
"""
from __future__ import annotations

import numpy as np

from sensors.stereo.census import census_cost_at, census_transform


class HoleRuns:
    """The runs of holes along the rows of a disparity map, and the valid values that bound them.

    ``hole``: sorted flat indices of the holes of ``flat``, a row-major map ``w`` wide. Per run:
    its first pixel's column, its length, the nearest valid value on its left (``before``, NaN at
    the left border) and on its right (``after``, NaN at the right border) and the column of the
    latter. Everything works on the holes alone (no full-frame pass).
    """

    def __init__(self, hole: np.ndarray, w: int, flat: np.ndarray) -> None:
        n = hole.size
        self.pos = hole % w
        new_run = np.empty(n, bool)
        new_run[0] = True
        np.not_equal(np.diff(hole), 1, out=new_run[1:])
        new_run[1:] |= self.pos[1:] == 0
        first = np.flatnonzero(new_run)
        self.length = np.diff(first, append=n)
        start = hole[first]
        self.start_pos = self.pos[first]
        self.end_pos = self.start_pos + self.length - 1  # last hole of the run
        nan = np.float32(np.nan)
        self.before = np.where(self.start_pos > 0, flat[np.maximum(start - 1, 0)], nan)
        self.after = np.where(self.end_pos < w - 1, flat[np.minimum(start + self.length, flat.size - 1)], nan)
        self.after_u = (self.end_pos + 1).astype(np.float32)

    def hidden(self, tol_px: float) -> tuple[np.ndarray, np.ndarray]:
        """Which holes the second view cannot see (a mask over ``hole``), and their values.

        In the left view the background just left of a nearer surface is hidden from the right
        view. Continued at disparity ``b = before``, pixel ``u`` lands at ``u - b`` in the right
        image, where the nearer surface (``a = after > b``, at column ``u_a``) lands at ``u_a - a``.
        A hole is hidden, and takes ``b``, when ``u_a - a <= u - b + tol_px``: the occluded band is
        ``a - b`` wide. Runs at the left border (no ``b``: the strip whose matches fall outside
        the second image) or at the right border are never hidden.
        """
        b, a = self.before, self.after
        with np.errstate(invalid="ignore"):
            jump = a > b + tol_px
            lo = np.where(jump, np.ceil(self.after_u - a + b - tol_px), np.inf)
        first = np.maximum(lo, self.start_pos)  # first hidden column of each run (inf: none)
        count = np.clip(self.end_pos + 1 - first, 0, None).astype(np.int64)
        return self.pos >= np.repeat(first, self.length), np.repeat(b, count)

    def outside(self) -> np.ndarray:
        """Holes of the left border strip whose right-hand surface, continued, would match outside
        the second image (``u < after`` in a run that starts at column 0): a mask over ``hole``."""
        with np.errstate(invalid="ignore"):
            end = np.where(self.start_pos == 0, np.ceil(self.after), 0)
        end = np.nan_to_num(end, nan=0.0)  # a row without any valid pixel: nothing to continue
        return self.pos < np.repeat(end, self.length)


def census_choice(left: np.ndarray, right: np.ndarray, flat: np.ndarray, at: np.ndarray, coarse: np.ndarray, *,
                  window_px: int = 7, stride_px: int = 2, margin_bits: float = 3.0) -> np.ndarray:
    """Per hole (flat indices ``at``, NaN in the row-major map ``flat``): the candidate whose census
    matches best, among the coarse value and the nearest valid values before and after along the row.

    The coarse match is kept unless a row neighbour's surface, continued into the hole, matches by
    more than ``margin_bits`` better: SGBM on averaged images fattens a nearer surface over
    the background (and misses thin structures), and the census cost (one sample per pixel of a
    sparse window, indifferent to gain and to the texture's contrast) tells the two apart. A
    candidate whose match falls left of the second image is not considered; NaN where none is left.
    ``window_px``, ``stride_px``: the census window (:func:`~sensors.stereo.census.census_transform`).
    """
    runs = HoleRuns(at, left.shape[1], flat)
    cands = np.stack([coarse, np.repeat(runs.before, runs.length), np.repeat(runs.after, runs.length)])
    u = runs.pos.astype(np.float32)
    with np.errstate(invalid="ignore"):  # the match u - d would fall outside the second image
        cands[(cands > u) | (cands < u - (left.shape[1] - 0.5))] = np.nan
    usable = np.isfinite(cands)
    out = np.where(usable[0], cands[0], np.where(usable[1], cands[1], cands[2]))  # the first usable one
    # a contest only where the usable candidates' matches differ: candidates that round to one
    # whole-pixel shift cost the same, and the first usable one (the coarse value) wins the tie
    whole = np.rint(cands)
    contest = np.flatnonzero(np.fmax.reduce(whole) != np.fmin.reduce(whole))
    if contest.size == 0:
        return out
    for k, j in ((1, 0), (2, 0), (2, 1)):  # nor is a candidate costed whose shift an earlier one has
        usable[k] &= whole[k] != whole[j]  # (it would lose the tie); NaN: unequal to all
    cl, cr = (census_transform(img, window_px, stride_px) for img in (left, right))
    cost = np.full((3, contest.size), np.inf, np.float32)
    for k in range(3):
        ok = np.flatnonzero(usable[k, contest])
        cost[k, ok] = census_cost_at(cl, cr, at[contest[ok]], cands[k, contest[ok]])
    cost[0] -= np.float32(margin_bits)
    best = np.argmin(cost, axis=0)
    out[contest] = cands[best, contest]
    return out
