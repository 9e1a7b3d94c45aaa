"""Dense disparity scores as the stereo benchmarks define them: Middlebury v3, ETH3D two-view, KITTI D1.

Conventions shared by all three (``shared/notes/metrics.md``):

* ``disparity_true``: NaN or ±inf = unknown truth; such pixels are never evaluated (Middlebury
  writes unknown as inf). Every finite value, 0 included, is a known disparity.
* ``disparity_est``: NaN or ±inf = a hole, "no estimate" at that pixel.
* Masks: ``all`` = every pixel with known truth; ``nonocc`` = those that are also visible in both
  views (``nonocc`` True). Without a ``nonocc`` mask only ``all`` is scored.
* **Resolution**: every threshold (0.5, 1, 2, 4 px; KITTI's 3 px) applies in pixels of the images
  given. Middlebury's tables quote full-resolution pixels: on a quarter-resolution pair (e.g.
  scikit-image's Motorcycle, 741×500) 1 px here is 4 px at full resolution.

Definitions:

* **Middlebury v3** (SDK ``evaldisp.cpp``): over the ``n`` evaluated pixels, ``bad_t`` = share of
  pixels with a valid estimate and ``|d - d_gt| > t``; ``invalid`` = share of holes;
  ``totbad_t = bad_t + invalid``; ``avgerr`` = mean ``|d - d_gt|`` over valid estimates only
  (the SDK's 2014 change); with ``max_disparity_px`` estimates are clipped to ``[0, max]`` first, as
  the SDK does. ``rms`` and the error quantiles ``A50/A90/A95/A99`` (numpy's linear quantile) are
  taken over the same valid estimates as ``avgerr``, so holes never count as small errors — they
  show in ``invalid`` and ``totbad``. Shares are in percent, as Middlebury reports them.
* **ETH3D two-view**: holes are "not estimated": ``coverage = N_est / N_gt`` and ``bad_t`` is the
  share of *estimated* pixels with ``|err| > t`` (holes neither good nor bad). avgerr, rms and the
  quantiles are the Middlebury ones above (the same valid-only set).
* **KITTI 2015 D1**: a pixel is an outlier when ``|err| > 3 px`` **and** ``|err| / d_gt > 5 %``;
  D1 is the outlier share of evaluated pixels. The KITTI devkit fills holes by background
  interpolation before counting; here a hole counts as an outlier (no interpolation is invented),
  so D1 is an upper bound of the devkit's figure for a sparse map and equal for a dense one.

Degenerate input: empty or mismatched arrays, a non-boolean mask, or truth with no finite value
raise :class:`~harness.metrics._validate.MetricInputError` naming the argument. When nothing is
estimated the valid-only figures (avgerr, rms, quantiles, ETH3D bad) are NaN ("no estimate to
score") while ``invalid`` = 100 % and coverage = 0. A ``nonocc`` mask that selects no known pixel
gives all-NaN scores for that mask.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.metrics._validate import (
    MetricInputError,
    bool_mask,
    float_array,
    same_shape,
    share,
)

__all__ = ["BAD_THRESHOLDS_PX", "ERROR_QUANTILES_PCT", "KITTI_OUTLIER_PX", "KITTI_OUTLIER_REL",
           "MiddleburyScores", "Eth3dScores", "MaskScores", "DisparityScores",
           "middlebury", "eth3d", "kitti_d1", "score_disparity"]

#: Middlebury v3 / ETH3D bad-pixel thresholds [px of the given image].
BAD_THRESHOLDS_PX: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0)
#: Middlebury v3 error quantiles A50, A90, A95, A99 [%].
ERROR_QUANTILES_PCT: tuple[int, ...] = (50, 90, 95, 99)
#: KITTI 2015 D1: absolute [px] and relative [1] outlier thresholds, both must be exceeded.
KITTI_OUTLIER_PX = 3.0
KITTI_OUTLIER_REL = 0.05


def _threshold_tag(t: float) -> str:
    return f"{t:g}px"


@dataclass(frozen=True)
class MiddleburyScores:
    """Middlebury v3 ``evaldisp`` figures over one mask.

    ``bad_pct`` and ``totbad_pct`` map each threshold [px] to a share [%]; ``quantiles_px`` maps
    50, 90, 95, 99 to the error quantile [px]; ``n_evaluated`` counts the pixels of the mask with
    known truth, ``n_valid`` those of them with an estimate.
    """

    n_evaluated: int
    n_valid: int
    bad_pct: dict[float, float]
    invalid_pct: float
    totbad_pct: dict[float, float]
    avgerr_px: float
    rms_px: float
    quantiles_px: dict[int, float]


@dataclass(frozen=True)
class Eth3dScores:
    """ETH3D two-view figures over one mask: coverage [%] and bad over estimated pixels [%]."""

    n_truth: int
    n_estimated: int
    coverage_pct: float
    bad_pct: dict[float, float]


@dataclass(frozen=True)
class MaskScores:
    """All three benchmarks' figures over one mask (``all`` or ``nonocc``)."""

    middlebury: MiddleburyScores
    eth3d: Eth3dScores
    kitti_d1_pct: float

    def as_metrics(self, mask: str) -> dict[str, float]:
        """Registry names qualified by the mask, e.g. ``disparity.bad_2px_pct[nonocc]``."""
        mb, e = self.middlebury, self.eth3d
        out: dict[str, float] = {}
        for t in BAD_THRESHOLDS_PX:
            out[f"disparity.bad_{_threshold_tag(t)}_pct[{mask}]"] = mb.bad_pct[t]
        out[f"disparity.invalid_pct[{mask}]"] = mb.invalid_pct
        for t in BAD_THRESHOLDS_PX:
            out[f"disparity.totbad_{_threshold_tag(t)}_pct[{mask}]"] = mb.totbad_pct[t]
        out[f"disparity.avgerr_px[{mask}]"] = mb.avgerr_px
        out[f"disparity.rms_px[{mask}]"] = mb.rms_px
        for q in ERROR_QUANTILES_PCT:
            out[f"disparity.a{q}_px[{mask}]"] = mb.quantiles_px[q]
        for t in BAD_THRESHOLDS_PX:
            out[f"disparity.eth3d_bad_{_threshold_tag(t)}_pct[{mask}]"] = e.bad_pct[t]
        out[f"disparity.eth3d_coverage_pct[{mask}]"] = e.coverage_pct
        out[f"disparity.kitti_d1_pct[{mask}]"] = self.kitti_d1_pct
        return out


@dataclass(frozen=True)
class DisparityScores:
    """Scores per mask name (``"all"``, and ``"nonocc"`` when a mask was given)."""

    masks: dict[str, MaskScores]

    def as_metrics(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for name, scores in self.masks.items():
            out.update(scores.as_metrics(name))
        return out


def _prepare(disparity_true, disparity_est, mask):
    """Validated arrays: evaluated pixels, their truth and estimate, and which have an estimate."""
    gt = float_array("disparity_true", disparity_true)
    est = float_array("disparity_est", disparity_est)
    same_shape("disparity_true", gt, "disparity_est", est)
    known = np.isfinite(gt)
    if not known.any():
        raise MetricInputError("disparity_true has no finite value: nothing to evaluate "
                               "(unknown truth is NaN or inf, so at least one pixel must be finite)")
    if mask is not None:
        known &= bool_mask("mask", mask, "disparity_true", gt)
    g, d = gt[known], est[known]
    return g, d, np.isfinite(d)


def middlebury(disparity_true, disparity_est, *, mask=None, max_disparity_px: float | None = None
               ) -> MiddleburyScores:
    """Middlebury v3 SDK ``evaldisp`` scores of a disparity map (see the module docstring).

    ==================  ====  =============================================================
    argument            unit  meaning
    ==================  ====  =============================================================
    disparity_true      px    truth, any shape; NaN/inf = unknown
    disparity_est       px    estimate, same shape; NaN/inf = hole
    mask                -     optional bool, same shape: evaluate only where True
    max_disparity_px    px    optional: clip estimates to ``[0, max]`` like the SDK
    ==================  ====  =============================================================
    """
    g, d, valid = _prepare(disparity_true, disparity_est, mask)
    if max_disparity_px is not None:
        if not (np.isfinite(max_disparity_px) and max_disparity_px > 0):
            raise MetricInputError(f"max_disparity_px must be a positive number of px, got {max_disparity_px!r}")
        d = np.where(valid, np.clip(d, 0.0, max_disparity_px), d)
    n, k = g.size, int(valid.sum())
    err = np.abs(d[valid] - g[valid])
    invalid = 100.0 * share(n - k, n)
    bad = {t: 100.0 * share(int(np.count_nonzero(err > t)), n) for t in BAD_THRESHOLDS_PX}
    nan = float("nan")
    return MiddleburyScores(
        n_evaluated=n, n_valid=k, bad_pct=bad, invalid_pct=invalid,
        totbad_pct={t: bad[t] + invalid for t in BAD_THRESHOLDS_PX},
        avgerr_px=float(err.mean()) if k else nan,
        rms_px=float(np.sqrt(np.mean(err * err))) if k else nan,
        quantiles_px={q: float(np.percentile(err, q)) if k else nan for q in ERROR_QUANTILES_PCT})


def eth3d(disparity_true, disparity_est, *, mask=None) -> Eth3dScores:
    """ETH3D two-view scores: coverage of the truth by estimates, and bad over estimated pixels.

    Arguments as :func:`middlebury` (no clipping: ETH3D scores the estimate as delivered).
    """
    g, d, valid = _prepare(disparity_true, disparity_est, mask)
    n, k = g.size, int(valid.sum())
    err = np.abs(d[valid] - g[valid])
    return Eth3dScores(n_truth=n, n_estimated=k, coverage_pct=100.0 * share(k, n),
                       bad_pct={t: 100.0 * share(int(np.count_nonzero(err > t)), k) for t in BAD_THRESHOLDS_PX})


def kitti_d1(disparity_true, disparity_est, *, mask=None) -> float:
    """KITTI 2015 D1 [%]: share of evaluated pixels with |err| > 3 px and |err| > 5 % of d_gt.

    Holes count as outliers (see the module docstring). Arguments as :func:`middlebury`.
    """
    g, d, valid = _prepare(disparity_true, disparity_est, mask)
    err = np.abs(d - g)
    with np.errstate(invalid="ignore"):
        outlier = ~valid | ((err > KITTI_OUTLIER_PX) & (err > KITTI_OUTLIER_REL * np.abs(g)))
    return 100.0 * share(int(outlier.sum()), g.size)


def _mask_scores(gt, est, mask, max_disparity_px) -> MaskScores:
    return MaskScores(middlebury=middlebury(gt, est, mask=mask, max_disparity_px=max_disparity_px),
                      eth3d=eth3d(gt, est, mask=mask), kitti_d1_pct=kitti_d1(gt, est, mask=mask))


def score_disparity(disparity_true, disparity_est, *, nonocc=None,
                    max_disparity_px: float | None = None) -> DisparityScores:
    """Every dense-disparity figure, over ``all`` and (with a ``nonocc`` mask) ``nonocc``.

    ``nonocc``: optional bool array of the truth's shape, True where the pixel is visible in both
    views. See :func:`middlebury` for the other arguments.
    """
    gt = float_array("disparity_true", disparity_true)
    masks = {"all": _mask_scores(gt, disparity_est, None, max_disparity_px)}
    if nonocc is not None:
        m = bool_mask("nonocc", nonocc, "disparity_true", gt)
        if not (m & np.isfinite(gt)).any():
            nan = float("nan")
            masks["nonocc"] = MaskScores(
                MiddleburyScores(0, 0, dict.fromkeys(BAD_THRESHOLDS_PX, nan), nan,
                                 dict.fromkeys(BAD_THRESHOLDS_PX, nan), nan, nan,
                                 dict.fromkeys(ERROR_QUANTILES_PCT, nan)),
                Eth3dScores(0, 0, nan, dict.fromkeys(BAD_THRESHOLDS_PX, nan)), nan)
        else:
            masks["nonocc"] = _mask_scores(gt, disparity_est, m, max_disparity_px)
    return DisparityScores(masks=masks)
