"""The paper's motion stereo as published: whole-pixel disparity, no rectification, eq. (1) and (2).

eq. (1): ``r = B f / (d phi)``; eq. (2): ``dr = r^2 phi / (B f)`` for one disparity step, quoted at
half a step (``shared/notes/paper.md`` §1: ``r^2 / (+-) = 64.5`` means +-0.5 px). With ``f / phi``
the focal length in pixels, ``r = B fx / d``. The paper calls ``r`` the range and does not separate
it from the depth along the optical axis; this mode does the same.
"""
from __future__ import annotations

import numpy as np

#: The paper's disparity uncertainty: half a whole-pixel step.
PAPER_DISPARITY_SIGMA_PX = 0.5


def range_eq1_m(baseline_m: float, fx_px: float, disparity_px):
    """Eq. (1): range from baseline, focal length in pixels and disparity (NaN where d <= 0)."""
    d = np.asarray(disparity_px, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(d > 0, baseline_m * fx_px / d, np.nan)


def sigma_eq2_m(range_m, baseline_m: float, fx_px: float, step_px: float = PAPER_DISPARITY_SIGMA_PX):
    """Eq. (2) scaled to ``step_px``: ``r^2 / (B fx) * step``."""
    return np.asarray(range_m, dtype=np.float64) ** 2 / (baseline_m * fx_px) * step_px
