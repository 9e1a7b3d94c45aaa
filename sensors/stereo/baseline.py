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


def camera_centre_crane_m(cal: StereoCalibration, counts: EncoderCounts) -> np.ndarray:
    """Camera centre in crane coordinates at these counts (the hoist does not move the camera)."""
    return np.asarray(cal.camera_origin_crane_m, float) + np.array(
        [counts.trolley * cal.trolley_m_per_count, counts.bridge * cal.bridge_m_per_count, 0.0])


def encoder_translation(cal: StereoCalibration, first: EncoderCounts, second: EncoderCounts
                        ) -> tuple[np.ndarray, float]:
    """Translation between the shots in crane axes [m] and the 1-sigma of its length [m].

    Only axes whose count changed contribute quantisation: an axis with an unchanged count is taken
    as not driven (the crane drives trolley and bridge separately).
    """
    dt = (second.trolley - first.trolley) * cal.trolley_m_per_count
    db = (second.bridge - first.bridge) * cal.bridge_m_per_count
    t = np.array([dt, db, 0.0])
    length = float(np.linalg.norm(t))
    sig_axis = np.array([cal.trolley_m_per_count if dt else 0.0, cal.bridge_m_per_count if db else 0.0, 0.0]) / np.sqrt(6.0)
    sigma = float(np.sqrt(np.sum((t / max(length, 1e-12)) ** 2 * sig_axis ** 2)))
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


def fuse(*, encoder_baseline_m: float, encoder_sigma_m: float, sigma_eps_px: float,
         references: list[ScaleReading] = (), staff: StaffReading | NoMeasurement | None = None,
         translation_cam_m: np.ndarray) -> BaselineFit:
    """Weighted least squares over encoders, rotation prior and the references of known size.

    A reference whose own baseline reading (at zero offset, with the offset prior's spread) lies
    more than :data:`STAFF_CONSISTENCY_SIGMAS` from the encoders is dropped; so is, one at a time,
    any whose residual in the joint fit exceeds :data:`REFERENCE_OUTLIER_SIGMAS` (a tilted board,
    a misread staff). ``staff`` is the staff's own reading (or why there is none), for the record.
    """
    base = [((1.0, 0.0), encoder_baseline_m, encoder_sigma_m), ((0.0, 1.0), 0.0, sigma_eps_px)]
    names = ["encoders", "rotation"]
    rejected = staff if isinstance(staff, NoMeasurement) else None
    staff_b = staff_s = None
    for ref in references:
        b_ref = ref.baseline_at_zero_offset_m
        s_ref = ref.graduation_m * float(np.hypot(ref.sigma_ratio, ref.gain * sigma_eps_px / ref.period_px))
        gap = abs(b_ref - encoder_baseline_m)
        allowed = STAFF_CONSISTENCY_SIGMAS * float(np.hypot(encoder_sigma_m, s_ref))
        if ref.name == "staff":
            staff_b, staff_s = b_ref, s_ref
        if gap > allowed:
            if ref.name == "staff":
                rejected = NoMeasurement("staff_inconsistent",
                                         f"staff reads B = {b_ref * 1e3:.3f} mm, encoders {encoder_baseline_m * 1e3:.3f} mm: "
                                         f"{gap * 1e3:.3f} mm apart, more than {allowed * 1e3:.3f} mm")
                staff_b = staff_s = None
            continue
        base.append(((1.0 / ref.graduation_m, ref.gain / ref.period_px), ref.ratio, max(ref.sigma_ratio, 1e-6)))
        names.append(ref.name)
    while True:
        theta, cov = _solve(base)
        z = [abs(y - np.dot(a, theta)) / s for a, y, s in base]
        worst = int(np.argmax([zi if i >= 2 else -1.0 for i, zi in enumerate(z)])) if len(base) > 2 else 0
        if worst < 2 or z[worst] <= REFERENCE_OUTLIER_SIGMAS:
            break
        if names[worst] == "staff":
            rejected = NoMeasurement("staff_inconsistent",
                                     f"the staff disagrees with the other references by {z[worst]:.1f} sigma")
            staff_b = staff_s = None
        del base[worst], names[worst]
    sigma_b = float(np.sqrt(cov[0, 0]))
    refs = tuple(n for n in names[2:])
    if not refs:
        source = "encoders"
    else:
        source = "images" if cov[0, 0] / encoder_sigma_m ** 2 < STAFF_ONLY_ENCODER_WEIGHT else "fused"
    b = float(theta[0])
    direction = translation_cam_m / max(float(np.linalg.norm(translation_cam_m)), 1e-12)
    est = BaselineEstimate(baseline_m=b, sigma_m=sigma_b, source=source,
                           encoder_baseline_m=float(encoder_baseline_m), encoder_sigma_m=float(encoder_sigma_m),
                           staff_baseline_m=staff_b, staff_sigma_m=staff_s,
                           translation_cam_m=tuple(float(v) for v in direction * b),
                           staff_rejected=rejected, references=refs)
    return BaselineFit(est, float(theta[1]), cov, tuple(base), tuple(names))
