"""Calibration of the down-looking sway camera from frames of the hook at rest at several hoist heights.

At rest the rope hangs plumb, so the target's centre lies at ``pivot - L e_z`` for each rope
length ``L`` (from the hoist encoder or a tape: the only outside input). From those frames:

* the target's true radius and what pixels and lens add to its image's variance (``radius_m``,
  ``size_var_px2``): the disc's tangential image variance is ``R^2 / (4 s^2 (1 - sin^2 theta)) + v``
  at range ``s``, linear in ``(R^2, v)`` (one height: ``v`` stays as given);
* the camera's tilt against the plumb line (a rotation about the trolley's x and y axes applied to
  ``cam_to_trolley``) and, with two or more heights, the pivot's horizontal offset from the
  optical centre: the rest direction moves as ``offset / L``, the tilt does not. The model is the
  exact image centre of the horizontal disc at each height (:func:`disc_image_centre`), so the
  perspective offset of a large, slightly oblique disc does not leak into the fit. The camera's yaw
  about the vertical is not observable at rest; it stays as given (mechanical alignment; a yaw
  error ``e`` leaks ``e * theta_y`` into ``theta_x`` and back).

The lens' fall-off (relative illumination, the flat field) comes from a flat-field frame: the camera
looking at a uniform radiance (a diffuser over the lens, lit evenly), fitted by
:func:`fit_flat_field` into the calibration's ``flat_field_gain``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares

from sensors.common import Frame, SensorInputError
from sensors.sway.downlook import DownlookSwaySensor
from sensors.sway.downlook_contract import DownlookCalibration, DownlookParams, field_angle_tan2
from sensors.sway.downlook_geometry import disc_image_centre


@dataclass(frozen=True)
class DownlookCalibrationResult:
    """A fitted calibration and how well the rest frames agree with it.

    ``residual_deg``: RMS angle between the measured and the fitted rest directions [deg];
    ``radius_residual``: RMS relative misfit of the size model; ``fitted``: the names fitted.
    """

    calibration: DownlookCalibration
    residual_deg: float
    radius_residual: float
    frames_used: int
    fitted: tuple[str, ...]


def _rotvec_matrix(wx: float, wy: float) -> np.ndarray:
    """Rotation by the small rotation vector (wx, wy, 0) [rad] (Rodrigues)."""
    th = math.hypot(wx, wy)
    if th == 0:
        return np.eye(3)
    k = np.array([wx, wy, 0.0]) / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * kx @ kx


def _fit_size(cal: DownlookCalibration, blobs, lengths: np.ndarray, fit_var: bool) -> tuple[float, float, float]:
    """``(radius_m, size_var_px2, rms relative misfit)`` from the rest blobs' tangential variances."""
    f2 = cal.fx * cal.fy
    piv = np.asarray(cal.pivot_m, float)
    ranges = np.linalg.norm(piv[None, :] - lengths[:, None] * np.array([0.0, 0.0, 1.0]), axis=1)
    raw = np.array([b.minor2 / 4.0 for b in blobs]) + cal.size_var_px2 / f2
    t2 = np.array([(b.xc ** 2 + b.yc ** 2) / (1 + b.xc ** 2 + b.yc ** 2) for b in blobs])
    g = 1.0 / (4.0 * ranges ** 2 * (1.0 - t2))
    if fit_var:
        a = np.stack([g, np.full_like(g, 1.0 / f2)], axis=1)
        (r2, v), *_ = np.linalg.lstsq(a, raw, rcond=None)
    else:
        v = cal.size_var_px2
        r2 = float(g @ (raw - v / f2) / (g @ g))
    if r2 <= 0:
        raise SensorInputError(f"rest frames give a non-positive target radius^2 ({r2:.3g} m^2)")
    misfit = (g * r2 + v / f2 - raw) / raw
    return math.sqrt(r2), float(v), float(np.sqrt(np.mean(misfit ** 2)))


def fit_flat_field(flat: Frame, cal: DownlookCalibration, *, degree: int = 2) -> tuple[float, ...]:
    """The gain that undoes the lens' fall-off, from a flat-field frame: ``flat_field_gain`` coefficients.

    ``flat`` shows a uniform radiance (well above black, nowhere clipped); the inverse of every
    pixel's DN above black is fitted (least squares) by a polynomial of ``degree`` in ``s`` (tan^2
    of the field angle, :class:`DownlookCalibration`: cos^4 fall-off is degree 2 exactly; higher
    degrees chase the noise of the few corner pixels: 1e-3 off at degree 3, 1.2e-4 at 2, measured),
    then scaled to 1 at the principal point. A radial model of the whole frame averages the noise of
    ~10^4-10^5 pixels. Raises SensorInputError on a frame that is too dark, clipped or the wrong size.
    """
    img = flat.image
    if img.shape != (cal.height_px, cal.width_px):
        raise SensorInputError(f"flat-field frame is {img.shape[1]}x{img.shape[0]} px, the calibration is for "
                               f"{cal.width_px}x{cal.height_px}")
    if not 1 <= degree <= 8:
        raise SensorInputError(f"degree must be 1..8, got {degree}")
    dn = img.astype(np.float64) - cal.black_level_dn
    full = flat.saturation_dn - cal.black_level_dn
    clipped, median = int(np.count_nonzero(img >= flat.saturation_dn)), float(np.median(dn))
    if clipped > 0.001 * img.size or median < 0.05 * full:
        raise SensorInputError(f"a flat-field frame must lie well above black and below full scale: median "
                               f"{median:.1f} DN above black, {clipped} px at full scale ({flat.saturation_dn} DN)")
    coef = np.polynomial.polynomial.polyfit(field_angle_tan2(cal).ravel(), 1.0 / np.maximum(dn.ravel(), 1.0), degree)
    if coef[0] <= 0:
        raise SensorInputError(f"the flat-field fit gives {1 / coef[0]:.3g} DN at the principal point")
    return tuple(float(c) for c in coef / coef[0])


def calibrate_downlook(rest: Sequence[tuple[Frame, float]], base: DownlookCalibration, *,
                       params: DownlookParams = DownlookParams()) -> DownlookCalibrationResult:
    """Fit radius, blur variance, tilt and pivot offset from ``(frame, rope_length_m)`` pairs at rest.

    ``base`` holds the intrinsics, distortion, nominal mounting and pattern; its ``radius_m`` is the
    starting value. Raises SensorInputError when a frame gives no target or too few frames remain.
    """
    if len(rest) < 1:
        raise SensorInputError("calibrate_downlook needs at least one (frame, rope_length_m) pair")
    sensor = DownlookSwaySensor(base, params)
    blobs, lengths = [], []
    for i, (frame, length) in enumerate(rest):
        b = sensor.locate(frame)
        if not b:
            raise SensorInputError(f"rest frame {i} (rope {length} m) gives no target: {b.reason}: {b.detail}")
        blobs.append(b)
        lengths.append(float(length))
    lengths_m = np.asarray(lengths)
    several = np.ptp(lengths_m) > 0.2 * lengths_m.max()
    radius, var, size_res = _fit_size(base, blobs, lengths_m, fit_var=several)
    pivot0 = np.asarray(base.pivot_m, float)
    rot0 = base.rotation()
    # the rest images' centres against the exact image centre of a horizontal disc at each height
    meas = np.array([(b.xc, b.yc) for b in blobs])
    up = np.array([0.0, 0.0, 1.0])

    def predicted(q):
        rot = _rotvec_matrix(q[0], q[1]) @ rot0
        piv = pivot0 + (np.array([q[2], q[3], 0.0]) if several else 0.0)
        return np.array([disc_image_centre(rot.T @ (piv - length * up), rot.T @ up, radius) for length in lengths_m])

    q0 = np.zeros(4 if several else 2)
    sol = least_squares(lambda q: (predicted(np.r_[q, 0, 0][:4]) - meas).ravel(), q0, xtol=1e-15, ftol=1e-15)
    q = np.r_[sol.x, 0, 0][:4]
    rot = _rotvec_matrix(q[0], q[1]) @ rot0
    pivot = pivot0 + (np.array([q[2], q[3], 0.0]) if several else 0.0)
    res = predicted(q) - meas
    cal = replace(base, cam_to_trolley=tuple(map(tuple, rot)), pivot_m=tuple(float(c) for c in pivot),
                  pattern=replace(base.pattern, radius_m=radius), size_var_px2=var)
    fitted = ("radius_m", "tilt") + (("size_var_px2", "pivot_m") if several else ())
    return DownlookCalibrationResult(cal, math.degrees(float(np.sqrt(np.mean(np.sum(res ** 2, axis=1))))),
                                     size_res, len(blobs), fitted)
