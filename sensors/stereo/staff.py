"""The levelling staff on the floor: its band period and disparity give the baseline in graduations.

At the staff's depth Z one graduation g spans ``p = f g / Z`` pixels and the staff moves by
``d = f B / Z`` pixels between the shots, so ``d / p = B / g`` whatever f and Z are (the paper's
Fig. 2 reads the camera shift off the staff in the same way). The staff must lie along the baseline
(the rectified image rows) and along the rows of both original images, where its band edges are
found (:func:`staff_edges`) before only their coordinates are carried into the rectified frame
(:func:`staff_from_edges` says why). The band pattern repeats every two graduations, so ``d`` is
known only modulo ``2 p``; the encoders' prediction ``B_enc p / g`` picks the period. The staff
alone reads ``B / g + eps / p`` (``eps`` the offset a rotation error leaves); the known squares of
the boards at other depths separate the two (:mod:`sensors.stereo.baseline`).
"""
from __future__ import annotations

import numpy as np
import scipy.fft

from sensors.common import NoMeasurement
from sensors.stereo.baseline import StaffReading

#: A row belongs to the staff when this share of its power lies near the predicted band frequency.
ROW_BAND_POWER_MIN = 0.25
#: Crossings further than this from the fitted lattice are dropped [share of the band period].
LATTICE_OUTLIER = 0.2
#: Fewer usable edges than this in either image: no reading.
MIN_EDGES = 20
#: Floor on the ratio's sigma [graduations]: the edge model is not better than this.
SIGMA_RATIO_FLOOR = 2e-4


def _staff_rows(img: np.ndarray, period2_px: float) -> tuple[int, int] | None:
    """The run of rows whose profile is dominated by the staff's band frequency."""
    a = np.asarray(img, np.float32)
    x = a - a.mean(axis=1, keepdims=True)
    X = scipy.fft.rfft(x, axis=1)  # float32 in, complex64 out: a seventh of NumPy's float64 time
    spec = X.real ** 2 + X.imag ** 2
    f = np.fft.rfftfreq(img.shape[1])
    f0 = 1.0 / period2_px
    band = (f > 0.75 * f0) & (f < 1.33 * f0)
    share = spec[:, band].sum(axis=1) / np.maximum(spec[:, 1:].sum(axis=1), 1e-9)
    best = int(np.argmax(share))
    if share[best] < ROW_BAND_POWER_MIN:
        return None
    thr = max(ROW_BAND_POWER_MIN, 0.5 * share[best])
    lo = hi = best
    while lo > 0 and share[lo - 1] >= thr:
        lo -= 1
    while hi < img.shape[0] - 1 and share[hi + 1] >= thr:
        hi += 1
    # the outermost staff rows mix with the floor: keep the core
    if hi - lo >= 4:
        lo, hi = lo + 1, hi - 1
    return lo, hi


def _crossings(profile: np.ndarray, period2_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel mid-level crossings (rising, falling) inside the staff's extent of a row profile."""
    n = max(3, int(round(period2_px)))
    kernel = np.ones(n) / n
    mid = np.convolve(profile, kernel, mode="same")
    # local amplitude over one period: high on the staff, low on the floor texture beyond its ends
    from scipy.ndimage import maximum_filter1d, minimum_filter1d
    amp = maximum_filter1d(profile, n + 1) - minimum_filter1d(profile, n + 1)
    on = amp > 0.5 * np.percentile(amp, 95)
    # largest run of columns on the staff, shrunk by one period at each end
    edges = np.flatnonzero(np.diff(np.r_[0, on.astype(np.int8), 0]))
    starts, stops = edges[::2], edges[1::2]
    if starts.size == 0:
        return np.empty(0), np.empty(0)
    k = int(np.argmax(stops - starts))
    a, b = starts[k] + n, stops[k] - n
    s = profile - mid
    i = np.arange(max(a, 1), min(b, profile.size - 1))
    s0, s1 = s[i], s[i + 1]
    cross = (s0 * s1 < 0) | ((s0 == 0) & (s1 != 0))
    i, s0, s1 = i[cross], s0[cross], s1[cross]
    u = i + s0 / (s0 - s1)
    rising = s1 > s0
    return u[rising], u[~rising]


def _lattice_index(u: np.ndarray, period2_px: float) -> np.ndarray:
    """Integer band index of each sorted crossing, from the gaps between neighbours."""
    steps = np.maximum(1, np.round(np.diff(u) / period2_px)).astype(int)
    return np.r_[0, np.cumsum(steps)]


def find_staff_rows(first: np.ndarray, predicted_period_px: float) -> tuple[int, int] | NoMeasurement:
    """The staff's rows (first, last) in the first image, or why there is none."""
    p2 = 2.0 * predicted_period_px
    rows = _staff_rows(first, p2)
    if rows is None:
        return NoMeasurement("staff_not_found", f"no image rows dominated by a {p2:.2f} px band period")
    return rows


def staff_edges(rows_img: np.ndarray, predicted_period_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Band edges (rising, falling) of the staff's rows in one image, as sub-pixel columns.

    The rows are averaged into one profile first, so an edge found here lies on the staff's middle
    row ``(lo + hi) / 2`` (exactly so for a band edge that is tilted by a small rotation).
    """
    return _crossings(np.asarray(rows_img, np.float64).mean(axis=0), 2.0 * predicted_period_px)


def measure_staff(first_rows: np.ndarray, second_rows: np.ndarray, *, predicted_period_px: float,
                  predicted_disparity_px: float, rows: tuple[int, int] = (0, 0)) -> StaffReading | NoMeasurement:
    """Read the staff from its rows in a pair whose rows already run along the baseline.

    Convenience wrapper of :func:`staff_from_edges` for images that need no rectification (or that
    were resampled: then the resampling's interpolation bias goes into the reading, see
    :func:`staff_from_edges`).
    """
    return staff_from_edges(staff_edges(first_rows, predicted_period_px), staff_edges(second_rows, predicted_period_px),
                            predicted_period_px=predicted_period_px, predicted_disparity_px=predicted_disparity_px,
                            rows=rows)


def staff_from_edges(first_edges: tuple[np.ndarray, np.ndarray], second_edges: tuple[np.ndarray, np.ndarray], *,
                     predicted_period_px: float, predicted_disparity_px: float,
                     rows: tuple[int, int] = (0, 0)) -> StaffReading | NoMeasurement:
    """The staff's period and disparity from its band edges in both views, in rectified columns.

    ``first_edges`` / ``second_edges`` are (rising, falling) edge columns (see :func:`staff_edges`)
    already carried into the rectified frame. Carry the *edges*, not the images: resampling the
    second image's rows bilinearly before finding the edges moves them by a phase-dependent amount,
    which on the rendered paper-lab staff (3.7 px bands, sharp edges) was a +0.046 px bias in the
    staff's disparity at a 0.16 px shift (+0.4 % of the baseline, five times the stated sigma).
    ``predicted_period_px`` (pixels per graduation) and ``predicted_disparity_px`` (from the
    encoders) resolve the period ambiguity; ``rows`` is recorded in the reading.
    """
    p2 = 2.0 * predicted_period_px
    lo, hi = rows
    js, us, groups = [], [], []
    for img_i, edges in enumerate((first_edges, second_edges)):
        for pol, u in enumerate(edges):
            u = np.sort(np.asarray(u, np.float64))
            if u.size < MIN_EDGES // 2:
                return NoMeasurement("staff_not_found",
                                     f"only {u.size} band edges of one polarity in image {img_i + 1} (rows {lo}-{hi})")
            js.append(_lattice_index(u, p2))
            us.append(u)
            groups.append(np.full(u.size, 2 * img_i + pol))
    j, u, grp = np.concatenate(js), np.concatenate(us), np.concatenate(groups)
    keep = np.ones(u.size, bool)
    for _ in range(3):
        A = np.zeros((u.size, 5))
        A[:, 0] = j
        A[np.arange(u.size), 1 + grp] = 1.0
        coef, *_ = np.linalg.lstsq(A[keep], u[keep], rcond=None)
        res = u - A @ coef
        new_keep = np.abs(res) < LATTICE_OUTLIER * coef[0]
        if np.array_equal(new_keep, keep):
            break
        keep = new_keep
    if keep.sum() < MIN_EDGES:
        return NoMeasurement("staff_not_found", f"only {int(keep.sum())} band edges fit a lattice")
    A = np.zeros((u.size, 5))
    A[:, 0] = j
    A[np.arange(u.size), 1 + grp] = 1.0
    A, ub = A[keep], u[keep]
    coef, *_ = np.linalg.lstsq(A, ub, rcond=None)
    dof = max(1, ub.size - 5)
    s2 = float(np.sum((ub - A @ coef) ** 2) / dof)
    cov = s2 * np.linalg.inv(A.T @ A)
    period2 = float(coef[0])
    p = 0.5 * period2
    # intercepts are at each image's own first edge: the offsets are known modulo one band period
    d_r = coef[1] - coef[3]
    d_f = coef[2] - coef[4]
    var_r = cov[1, 1] + cov[3, 3] - 2 * cov[1, 3]
    var_f = cov[2, 2] + cov[4, 4] - 2 * cov[2, 4]

    def resolve(d0: float) -> float:
        return d0 + period2 * np.round((predicted_disparity_px - d0) / period2)

    d_r, d_f = resolve(d_r), resolve(d_f)
    if abs(d_r - d_f) > 0.25 * period2:
        return NoMeasurement("staff_ambiguous",
                             f"rising and falling band edges give disparities {d_r:.2f} and {d_f:.2f} px")
    d = 0.5 * (d_r + d_f)
    var_d = 0.25 * (var_r + var_f)
    var_p = 0.25 * cov[0, 0]
    ratio = d / p
    sigma_ratio = float(np.sqrt(var_d / p ** 2 + ratio ** 2 * var_p / p ** 2))
    first_u = np.concatenate([np.asarray(e, float) for e in first_edges])
    return StaffReading(period_px=p, disparity_px=float(d), ratio=float(ratio),
                        sigma_ratio=max(sigma_ratio, SIGMA_RATIO_FLOOR), n_edges=int(ub.size), rows=(lo, hi),
                        columns=(float(first_u.min()), float(first_u.max())))
