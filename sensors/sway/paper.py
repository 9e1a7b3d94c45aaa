"""The published pipeline (shared/paper/000_fc8f834b4af6384a.txt §3.2, Tab. 3), kept as it was, for comparison.

Steps, as the paper lists them: the ROI (full width, part of the height), binarisation with one
fixed threshold, edge finding (the rope edge in each row: the first bright-to-dark transition from
the left, to the whole pixel), and the geometry measure (the angle of the line through those edge
points against the image vertical). Nothing adapts: a fixed threshold that suits the default light
sees no transition at all in a dim frame ("does not work in darkness") and the first transition
from the left may be a dust speck or a column edge instead of the rope. Its failures are what the
refined mode is measured against, so none are papered over here: nothing in the steps adapts.

What the steps find is checked, though, so that a frame in which they find no rope gives no
number (without these checks, noise, a second rope and a wall below the threshold all gave angles):
too few edge rows, a dark run after the edge that is not rope-wide (the calibration's
``rope_width_px``), edge points that do not lie on a line (:attr:`PaperParams.max_residual_px`)
give ``rope_not_found``; a line beside the pivot (the calibration's ``pivot_tolerance_px``)
``rope_off_pivot``; a second rope-wide dark run in most edge rows ``two_candidate_lines``. None
of these moves the angle of a frame it accepts.

The sensor (:mod:`sensors.sway.sensor`) puts the fitted edge line through the same calibration
chain as refined mode (roll, plane mapping, zero), so that a comparison of the two modes is a
comparison of their image processing alone; the pivot is not used (the paper had none).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PaperParams:
    """The paper pipeline's one knob and its acceptance rule.

    ``threshold`` is the fixed binarisation level as a share of full scale (0.4 = 102 DN at 8 bit,
    between the default rope and wall levels); ``min_row_share`` the share of ROI rows that must
    hold an edge. ``max_residual_px``: the whole-pixel edges of a straight rope scatter 0.3 px rms
    about their line (quantisation, 1/sqrt(12); at most 0.5 px on clean synthetic frames at any
    sway, blur and pixel filter), a row whose first transition is a speck or texture adds tens of
    px: beyond this rms there is no line. ``max_two_run_share``: the share of edge rows that may
    hold a second rope-wide dark run before the frame counts as showing two ropes.
    """

    threshold: float = 0.4
    min_row_share: float = 0.5
    max_residual_px: float = 1.5
    max_two_run_share: float = 0.5


def binarise(roi: np.ndarray, threshold_dn: float) -> np.ndarray:
    """Step 3: 1 where the pixel is brighter than the fixed threshold."""
    return roi > threshold_dn


def find_edges(binary: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step 4: per row, the column boundary of the first bright-to-dark transition (whole pixels).

    Returns ``(edge_col, found)``: ``edge_col`` is the ROI-relative continuous column of the boundary
    (the left side of the first dark pixel), ``found`` whether the row has such a transition.
    """
    trans = binary[:, :-1] & ~binary[:, 1:]
    found = trans.any(axis=1)
    return trans.argmax(axis=1) + 1.0, found


def measure_line(v: np.ndarray, u: np.ndarray) -> tuple[float, float, float, float]:
    """Step 5: least-squares line ``u = a + b (v - mean v)``; returns ``(a, b, v_mean, rms residual)``."""
    vm = float(v.mean())
    x = v - vm
    sxx = float((x * x).sum())
    b = float((x * (u - u.mean())).sum() / sxx) if sxx > 0 else 0.0
    a = float(u.mean())
    r = u - (a + b * x)
    return a, b, vm, float(np.sqrt((r * r).mean()))


def dark_runs(binary: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every dark run of every ROI row: ``(row, start, stop)``, row by row, left to right.

    ``start`` is the run's first dark column, ``stop`` one past its last (ROI-relative); a run that
    starts at column 0 has no bright-to-dark transition (``start == 0``). Each row is padded bright
    at both ends, so its changes alternate start, stop: one flat search finds them all.
    """
    n, w = binary.shape
    padded = np.ones((n, w + 2), np.int8)
    padded[:, 1:-1] = binary
    change = np.flatnonzero(padded[:, 1:] != padded[:, :-1])
    starts, stops = change[0::2], change[1::2]
    return starts // (w + 1), starts % (w + 1), stops % (w + 1)


def run_widths(binary: np.ndarray, width_px: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Per ROI row: the width of the dark run that starts at the row's edge (:func:`find_edges`; NaN
    without an edge) [px], and the number of rope-wide runs (``width_px = (min, max)``) with an edge."""
    rows, start, stop = dark_runs(binary)
    edged = start >= 1
    rows, width = rows[edged], (stop - start)[edged].astype(np.float64)
    first = np.r_[True, rows[1:] != rows[:-1]] if rows.size else np.zeros(0, bool)
    first_w = np.full(binary.shape[0], np.nan)
    first_w[rows[first]] = width[first]
    wide = (width >= width_px[0]) & (width <= width_px[1])
    return first_w, np.bincount(rows[wide], minlength=binary.shape[0])
