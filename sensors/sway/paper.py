"""The published pipeline (shared/paper/000_fc8f834b4af6384a.txt §3.2, Tab. 3), kept as it was, for comparison.

Steps, as the paper lists them: the ROI (full width, part of the height), binarisation with one
fixed threshold, edge finding (the rope edge in each row: the first bright-to-dark transition from
the left, to the whole pixel), and the geometry measure (the angle of the line through those edge
points against the image vertical). Nothing adapts: a fixed threshold that suits the default light
sees no transition at all in a dim frame ("does not work in darkness") and the first transition
from the left may be a dust speck or a column edge instead of the rope. Its failures are what the
refined mode is measured against, so none are papered over here; the only guard is that rows
without a transition give no edge, and too few edge rows give ``rope_not_found``.

The sensor (:mod:`sensors.sway.sensor`) puts the fitted edge line through the same calibration
chain as refined mode (roll, plane mapping, zero), so that a comparison of the two modes is a
comparison of their image processing alone; the pivot is not used (the paper had none).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sensors.common import NoMeasurement


@dataclass(frozen=True)
class PaperParams:
    """The paper pipeline's one knob and its acceptance rule.

    ``threshold`` is the fixed binarisation level as a share of full scale (0.4 = 102 DN at 8 bit,
    between the default rope and wall levels); ``min_row_share`` the share of ROI rows that must
    hold an edge.
    """

    threshold: float = 0.4
    min_row_share: float = 0.5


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
