"""The baseline: camera translation from the encoder counts, fused with references of known size.

Encoder quantisation: each latched count is the position rounded to one count, so the displacement
between two shots is off by the difference of two independent uniform errors, a triangular
distribution on (-1, +1) count with sigma = resolution / sqrt(6) (0.128 mm for the trolley's
0.314 mm count, 0.43 % of a 30 mm baseline).

Fusion model, parameters ``B`` [m] and ``eps`` [px]: ``eps`` is the horizontal disparity offset at
the principal point that an error ``dw`` in the estimated rotation about the rectified vertical axis
leaves after rectification (``eps = f dw``; at rectified normalised column ``x`` the offset is
``eps (1 + x^2)``, the ``gain`` of a reference below):

* encoders:  ``B_enc = B``                            +- ``sigma_enc``
* rotation:  ``0 = eps``                              +- ``sigma_eps`` (the rotation fit's covariance)
* each reference of known size ``g`` (the levelling staff's band, a checkerboard's square) seen
  with ``p`` pixels per ``g`` and disparity ``d``:
  ``d / p = B / g + gain eps / p``                    +- ``sigma_ratio``

solved by weighted least squares. One reference cannot tell ``B`` from ``eps`` (only their
combination at its depth); references at different depths can, because ``p`` scales with
``1 / Z`` and the offset does not. On the paper-lab floor the staff sits at 2.89 m and the boards at
1.26 to 2.40 m, so the boards' known squares and the staff together pin ``B`` to about 0.1 %,
where the encoders alone give 0.43 % and the rotation fit (``sigma_eps`` ~ 0.16 px, 1.4 % of the
staff's disparity) cannot separate the two at all.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sensors.common import EncoderCounts, NoMeasurement
from sensors.stereo.contract import BaselineEstimate, StereoCalibration

#: A staff reading further than this many combined sigmas from the encoders is rejected.
STAFF_CONSISTENCY_SIGMAS = 5.0
#: Below this share of the information on B from the encoders, the source is called "images".
STAFF_ONLY_ENCODER_WEIGHT = 0.1
#: A reference whose residual in the joint fit exceeds this many sigmas is dropped.
REFERENCE_OUTLIER_SIGMAS = 4.0
#: A stationary axis's count may change by this many counts between the shots without being motion:
#: an encoder at rest flickers by a count at a code edge, electrical jitter adds a few. Five bridge
#: counts are 3.9 mm beside a 30 mm trolley baseline (a 7 deg tilt if taken as motion); a braked
#: bridge does not creep that far between two shots half a second apart.
MAX_CROSS_AXIS_COUNTS = 5
#: Image references that must agree among themselves to overrule encoders that contradict them.
MIN_OVERRULING_REFERENCES = 2


def camera_centre_crane_m(cal: StereoCalibration, counts: EncoderCounts) -> np.ndarray:
    """Camera centre in crane coordinates at these counts (the hoist does not move the camera)."""
    return np.asarray(cal.camera_origin_crane_m, float) + np.array(
        [counts.trolley * cal.trolley_m_per_count, counts.bridge * cal.bridge_m_per_count, 0.0])


def rounded_jitter_variance(sigma_counts: float) -> float:
    """Variance [count^2] of a Gaussian jitter of 1-sigma ``sigma_counts`` rounded to a whole count:
    ``sum n^2 (Phi((n + 1/2) / s) - Phi((n - 1/2) / s))`` (about ``s^2 + 1/12`` for ``s >= 0.5``; 0 at 0)."""
    if sigma_counts <= 0.0:
        return 0.0
    def cdf(x: float) -> float:
        return 0.5 * (1.0 + math.erf(x / (sigma_counts * math.sqrt(2.0))))
    # both signs: 2 * sum over n >= 1; beyond 10 sigma the terms are below double precision
    return 2.0 * sum(n * n * (cdf(n + 0.5) - cdf(n - 0.5)) for n in range(1, int(10.0 * sigma_counts) + 2))


def encoder_translation(cal: StereoCalibration, first: EncoderCounts, second: EncoderCounts
                        ) -> tuple[np.ndarray, float] | NoMeasurement:
    """Translation between the shots in crane axes [m] and the 1-sigma of its length [m].

    The crane drives trolley and bridge one at a time, so a pair moves along one axis: the travel
    axis is the one with the larger displacement. The other axis stood still; a change of its
    count by up to :data:`MAX_CROSS_AXIS_COUNTS` is count flicker (an edge of the code disc, electrical
    jitter), not motion: it is left out of the direction. The length's sigma is
    ``resolution * sqrt(1/6 + max(2 v, k^2))``: 1/6 for flooring both positions to whole counts
    (the mean of ``f (1 - f)`` over the count fraction ``f``), ``v`` the variance of one count's
    rounded jitter from the calibration's ``encoder_jitter_counts`` (:func:`rounded_jitter_variance`,
    twice: both counts jitter), and the standing axis's change ``k`` (the same electronics: ``k^2``
    estimates the variance of a difference of two noisy counts) where it says more. A larger
    cross-axis change means both axes moved (or a count is wrong): ``baseline_inconsistent``.
    """
    d_counts = {"trolley": second.trolley - first.trolley, "bridge": second.bridge - first.bridge}
    res = {"trolley": cal.trolley_m_per_count, "bridge": cal.bridge_m_per_count}
    travel = max(d_counts, key=lambda a: abs(d_counts[a]) * res[a])
    cross = "bridge" if travel == "trolley" else "trolley"
    k = d_counts[cross]
    if abs(k) > MAX_CROSS_AXIS_COUNTS:
        return NoMeasurement("baseline_inconsistent",
                             f"{travel} and {cross} counts both changed ({d_counts[travel]:+d} and {k:+d} counts): "
                             f"a pair moves along one axis, the other may flicker by at most "
                             f"{MAX_CROSS_AXIS_COUNTS} counts")
    t = np.zeros(3)
    t[0 if travel == "trolley" else 1] = d_counts[travel] * res[travel]
    jitter_var = 2.0 * rounded_jitter_variance(cal.encoder_jitter_counts)
    sigma = res[travel] * float(np.sqrt(1.0 / 6.0 + max(jitter_var, k * k))) if d_counts[travel] else 0.0
    return t, sigma


@dataclass(frozen=True)
class StaffReading:
    """The levelling staff measured in a rectified pair.

    ``period_px`` is pixels per graduation (one band), ``disparity_px`` the staff's disparity with the
    period ambiguity resolved by the encoders, ``ratio`` = ``disparity_px / period_px`` with its
    1-sigma ``sigma_ratio``; ``n_edges`` band edges were used; ``rows`` (first, last) and
    ``columns`` (first and last edge) say where the staff lies in the first (rectified) image.
    """

    period_px: float
    disparity_px: float
    ratio: float
    sigma_ratio: float
    n_edges: int
    rows: tuple[int, int]
    columns: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class ScaleReading:
    """A reference of known size seen in both rectified views, as one fusion observation.

    ``name`` is ``"staff"`` or ``"marker <index>"``; ``graduation_m`` its known length (a staff band,
    a checkerboard square), ``period_px`` the pixels it spans, ``ratio`` = disparity / period with
    1-sigma ``sigma_ratio``, and ``gain`` the mean of ``1 + x^2`` over its points (``x`` the rectified
    normalised column), the share of the centre offset ``eps`` that its disparity carries.
    """

    name: str
    graduation_m: float
    period_px: float
    ratio: float
    sigma_ratio: float
    gain: float = 1.0

    @property
    def baseline_at_zero_offset_m(self) -> float:
        return self.ratio * self.graduation_m


@dataclass(frozen=True)
class BaselineFit:
    """The fused parameters and their covariance (order: B [m], eps [px]), and the observations.

    :meth:`without` refits without one reference: a marker ranged with the baseline fitted without
    its own size reading has an error independent of the baseline's, so their variances add.
    """

    estimate: BaselineEstimate
    eps_px: float
    cov: np.ndarray
    rows: tuple = ()
    names: tuple[str, ...] = ()

    def without(self, name: str) -> tuple[float, float, np.ndarray]:
        """(B, eps, cov) fitted without the reference ``name`` (the full fit if it was not used)."""
        if name not in self.names:
            return self.estimate.baseline_m, self.eps_px, self.cov
        keep = [i for i, n in enumerate(self.names) if n != name]
        theta, cov = _solve([self.rows[i] for i in keep])
        return float(theta[0]), float(theta[1]), cov


def _solve(rows) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least squares over rows (a, y, sigma): y = a . (B, eps) +- sigma."""
    A = np.array([r[0] for r in rows], float)
    y = np.array([r[1] for r in rows], float)
    w = np.array([1.0 / r[2] ** 2 for r in rows], float)
    cov = np.linalg.inv((A * w[:, None]).T @ A)
    return cov @ (A * w[:, None]).T @ y, cov


def _reference_row(ref: ScaleReading, sigma_eps_px: float) -> tuple[tuple, float, float]:
    """A reference as a fit row, and its own baseline reading at zero offset with that reading's sigma."""
    b_ref = ref.baseline_at_zero_offset_m
    s_ref = ref.graduation_m * float(np.hypot(ref.sigma_ratio, ref.gain * sigma_eps_px / ref.period_px))
    row = ((1.0 / ref.graduation_m, ref.gain / ref.period_px), ref.ratio, max(ref.sigma_ratio, 1e-6))
    return row, b_ref, s_ref


def _chi2(rows) -> float:
    theta, _ = _solve(rows)
    return float(sum(((y - np.dot(a, theta)) / s) ** 2 for a, y, s in rows))


def _drop_outliers(rows: list, names: list, n_fixed: int, *, by_leverage: bool = False
                   ) -> tuple[np.ndarray, np.ndarray, list]:
    """Refit, dropping one reference at a time while a residual exceeds :data:`REFERENCE_OUTLIER_SIGMAS`.

    The dropped one is the largest residual, or with ``by_leverage`` the one whose removal lowers
    the chi^2 most: without the encoders, one precise wrong reference (a staff read a band period
    off) pins the fit and leaves the largest residuals on the right ones. The first ``n_fixed`` rows
    (encoders, rotation prior) are never dropped; ``rows`` and ``names`` are shortened in place.
    Returns the final ``(theta, cov)`` and ``[(name, z)]`` of the dropped.
    """
    dropped = []
    while True:
        theta, cov = _solve(rows)
        if len(rows) <= n_fixed:
            return theta, cov, dropped
        z = [abs(y - np.dot(a, theta)) / s for a, y, s in rows[n_fixed:]]
        if max(z) <= REFERENCE_OUTLIER_SIGMAS:
            return theta, cov, dropped
        if by_leverage and len(rows) - n_fixed > 1:
            worst = int(np.argmin([_chi2(rows[:n_fixed + i] + rows[n_fixed + i + 1:]) for i in range(len(z))]))
        else:
            worst = int(np.argmax(z))
        dropped.append((names[n_fixed + worst], z[worst]))
        del rows[n_fixed + worst], names[n_fixed + worst]


def _staff_dropped(dropped: list) -> NoMeasurement | None:
    for name, z in dropped:
        if name == "staff":
            return NoMeasurement("staff_inconsistent", f"the staff disagrees with the other references by {z:.1f} sigma")
    return None


def _images_only(rows: list, names: list) -> tuple[np.ndarray, np.ndarray, list]:
    """The fit of the references and the rotation prior alone, with their scatter in the sigma.

    References that agree less well than their sigmas say (chi^2 per degree of freedom above 1) get
    their sigmas scaled by sqrt(chi^2 / dof) (the Birge ratio): once the encoders are out, nothing
    else checks the references' stated errors.
    """
    theta, cov = _solve(rows)
    dof = len(rows) - 2
    if dof > 0:
        chi2 = sum(((y - np.dot(a, theta)) / s) ** 2 for a, y, s in rows)
        k = max(1.0, float(np.sqrt(chi2 / dof)))
        rows = [rows[0]] + [(a, y, s * k) for a, y, s in rows[1:]]
        theta, cov = _solve(rows)
    return theta, cov, rows


def fuse(*, encoder_baseline_m: float, encoder_sigma_m: float, sigma_eps_px: float,
         references: list[ScaleReading] = (), staff: StaffReading | NoMeasurement | None = None,
         translation_cam_m: np.ndarray) -> BaselineFit | NoMeasurement:
    """Weighted least squares over encoders, rotation prior and the references of known size.

    First the references are fitted alone (with the rotation prior, dropping outliers as below).
    Where that image baseline and the encoders' lie more than :data:`STAFF_CONSISTENCY_SIGMAS`
    combined sigmas apart, the encoders are contradicted (wheel slip, a wrong count): with at least
    :data:`MIN_OVERRULING_REFERENCES` references agreeing among themselves the baseline is theirs
    (``source = "images"``, ``encoders_rejected`` says why), with fewer there is no baseline
    (``baseline_inconsistent``): one reference against the encoders cannot say which is wrong.

    Otherwise, jointly with the encoders: a reference whose own baseline reading (at zero offset,
    with the offset prior's spread) lies more than :data:`STAFF_CONSISTENCY_SIGMAS` from the
    encoders is dropped; so is, one at a time, any whose residual in the joint fit exceeds
    :data:`REFERENCE_OUTLIER_SIGMAS` (a tilted board, a misread staff). ``staff`` is the staff's own
    reading (or why there is none), for the record.
    """
    prior = ((0.0, 1.0), 0.0, sigma_eps_px)
    readings = [(ref.name, *_reference_row(ref, sigma_eps_px)) for ref in references]
    rejected = staff if isinstance(staff, NoMeasurement) else None
    staff_b = staff_s = None
    for name, _, b_ref, s_ref in readings:
        if name == "staff":
            staff_b, staff_s = b_ref, s_ref
    record = dict(encoder_baseline_m=float(encoder_baseline_m), encoder_sigma_m=float(encoder_sigma_m),
                  translation_cam_m=translation_cam_m)
    if readings:
        rows, names = [prior] + [r[1] for r in readings], ["rotation"] + [r[0] for r in readings]
        theta, cov, dropped = _drop_outliers(rows, names, 1, by_leverage=True)
        b_img, s_img = float(theta[0]), float(np.sqrt(cov[0, 0]))
        gap_sigmas = abs(b_img - encoder_baseline_m) / float(np.hypot(encoder_sigma_m, s_img))
        if gap_sigmas > STAFF_CONSISTENCY_SIGMAS:
            why = (f"the encoders give B = {encoder_baseline_m * 1e3:.3f} mm, the image references "
                   f"({', '.join(names[1:])}) {b_img * 1e3:.3f} +- {s_img * 1e3:.3f} mm: {gap_sigmas:.1f} sigma apart")
            if len(names) - 1 < MIN_OVERRULING_REFERENCES:
                return NoMeasurement("baseline_inconsistent",
                                     f"{why}; fewer than {MIN_OVERRULING_REFERENCES} references cannot overrule them")
            theta, cov, rows = _images_only(rows, names)
            staff_rejected = _staff_dropped(dropped) or rejected
            keep_staff = "staff" in names
            est = _estimate(theta, cov, "images", names[1:], staff_rejected,
                            staff_b if keep_staff else None, staff_s if keep_staff else None,
                            encoders_rejected=NoMeasurement("baseline_inconsistent", why + "; ranged from the images"),
                            **record)
            return BaselineFit(est, float(theta[1]), cov, tuple(rows), tuple(names))
    base = [((1.0, 0.0), encoder_baseline_m, encoder_sigma_m), prior]
    names = ["encoders", "rotation"]
    for name, row, b_ref, s_ref in readings:
        gap = abs(b_ref - encoder_baseline_m)
        allowed = STAFF_CONSISTENCY_SIGMAS * float(np.hypot(encoder_sigma_m, s_ref))
        if gap > allowed:
            if name == "staff":
                rejected = NoMeasurement("staff_inconsistent",
                                         f"staff reads B = {b_ref * 1e3:.3f} mm, encoders {encoder_baseline_m * 1e3:.3f} mm: "
                                         f"{gap * 1e3:.3f} mm apart, more than {allowed * 1e3:.3f} mm")
                staff_b = staff_s = None
            continue
        base.append(row)
        names.append(name)
    theta, cov, dropped = _drop_outliers(base, names, 2)
    if _staff_dropped(dropped) is not None:
        rejected, staff_b, staff_s = _staff_dropped(dropped), None, None
    refs = tuple(names[2:])
    if not refs:
        source = "encoders"
    else:
        source = "images" if cov[0, 0] / encoder_sigma_m ** 2 < STAFF_ONLY_ENCODER_WEIGHT else "fused"
    est = _estimate(theta, cov, source, refs, rejected, staff_b, staff_s, **record)
    return BaselineFit(est, float(theta[1]), cov, tuple(base), tuple(names))


def _estimate(theta, cov, source: str, refs, staff_rejected, staff_b, staff_s, *, encoder_baseline_m: float,
              encoder_sigma_m: float, translation_cam_m: np.ndarray,
              encoders_rejected: NoMeasurement | None = None) -> BaselineEstimate:
    b = float(theta[0])
    direction = translation_cam_m / max(float(np.linalg.norm(translation_cam_m)), 1e-12)
    return BaselineEstimate(baseline_m=b, sigma_m=float(np.sqrt(cov[0, 0])), source=source,
                            encoder_baseline_m=encoder_baseline_m, encoder_sigma_m=encoder_sigma_m,
                            staff_baseline_m=staff_b, staff_sigma_m=staff_s,
                            translation_cam_m=tuple(float(v) for v in direction * b),
                            staff_rejected=staff_rejected, references=tuple(refs),
                            encoders_rejected=encoders_rejected)
