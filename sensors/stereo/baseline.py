"""The baseline: camera translation from the encoder counts, fused with the levelling staff.

Encoder quantisation: each latched count is the position rounded to one count, so the displacement
between two shots is off by the difference of two independent uniform errors, a triangular
distribution on (-1, +1) count with sigma = resolution / sqrt(6) (0.128 mm for the trolley's
0.314 mm count, 0.43 % of a 30 mm baseline).

Fusion model (parameters ``B`` [m] and ``eps`` [px], the common horizontal disparity offset that an
error in the estimated rotation about the image's vertical axis leaves after rectification):

* encoders:  ``B_enc = B``                  +- ``sigma_enc``
* rotation:  ``0 = eps``                    +- ``sigma_eps`` (from the rotation fit's covariance)
* staff:     ``d_staff / p = B / g + eps / p``  +- ``sigma_ratio`` (graduation units)

solved by weighted least squares. The staff alone cannot tell ``B`` from ``eps``; the encoders and
the rotation fit can, and the staff ties them together so that markers near the floor inherit
almost none of the rotation error.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sensors.common import EncoderCounts, NoMeasurement
from sensors.stereo.contract import BaselineEstimate, StereoCalibration

#: A staff reading further than this many combined sigmas from the encoders is rejected.
STAFF_CONSISTENCY_SIGMAS = 5.0
#: Below this share of the information on B from the encoders, the source is called "staff".
STAFF_ONLY_ENCODER_WEIGHT = 0.1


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
    1-sigma ``sigma_ratio``; ``n_edges`` band edges were used.
    """

    period_px: float
    disparity_px: float
    ratio: float
    sigma_ratio: float
    n_edges: int
    rows: tuple[int, int]


@dataclass(frozen=True)
class BaselineFit:
    """The fused parameters and their covariance (order: B [m], eps [px])."""

    estimate: BaselineEstimate
    eps_px: float
    cov: np.ndarray


def fuse(*, encoder_baseline_m: float, encoder_sigma_m: float, sigma_eps_px: float,
         staff: StaffReading | NoMeasurement | None, graduation_m: float | None,
         translation_cam_m: np.ndarray) -> BaselineFit:
    """Weighted least squares over encoders, rotation prior and (if usable) the staff."""
    rows = [[1.0, 0.0], [0.0, 1.0]]
    y = [encoder_baseline_m, 0.0]
    w = [1.0 / encoder_sigma_m ** 2, 1.0 / sigma_eps_px ** 2]
    staff_b = staff_s = None
    rejected = staff if isinstance(staff, NoMeasurement) else None
    if isinstance(staff, StaffReading) and graduation_m:
        g, p = graduation_m, staff.period_px
        staff_b = staff.ratio * g
        staff_s = g * float(np.hypot(staff.sigma_ratio, sigma_eps_px / p))
        gap = abs(staff_b - encoder_baseline_m)
        allowed = STAFF_CONSISTENCY_SIGMAS * float(np.hypot(encoder_sigma_m, staff_s))
        if gap > allowed:
            rejected = NoMeasurement("staff_inconsistent",
                                     f"staff reads B = {staff_b * 1e3:.3f} mm, encoders {encoder_baseline_m * 1e3:.3f} mm: "
                                     f"{gap * 1e3:.3f} mm apart, more than {allowed * 1e3:.3f} mm")
            staff_b = staff_s = None
        else:
            rows.append([1.0 / g, 1.0 / p])
            y.append(staff.ratio)
            w.append(1.0 / max(staff.sigma_ratio, 1e-6) ** 2)
    A = np.asarray(rows)
    W = np.diag(w)
    cov = np.linalg.inv(A.T @ W @ A)
    theta = cov @ A.T @ W @ np.asarray(y)
    sigma_b = float(np.sqrt(cov[0, 0]))
    if staff_b is None:
        source = "encoders"
    else:
        source = "staff" if cov[0, 0] / encoder_sigma_m ** 2 < STAFF_ONLY_ENCODER_WEIGHT else "fused"
    b = float(theta[0])
    direction = translation_cam_m / max(float(np.linalg.norm(translation_cam_m)), 1e-12)
    est = BaselineEstimate(baseline_m=b, sigma_m=sigma_b, source=source,
                           encoder_baseline_m=float(encoder_baseline_m), encoder_sigma_m=float(encoder_sigma_m),
                           staff_baseline_m=staff_b, staff_sigma_m=staff_s,
                           translation_cam_m=tuple(float(v) for v in direction * b),
                           staff_rejected=rejected)
    return BaselineFit(est, float(theta[1]), cov)
