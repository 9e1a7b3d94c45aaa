"""Geometry of the down-looking sway camera: the disc's image as a cone section, the rope from it.

See :mod:`sensors.sway.downlook` for the frames and the sign conventions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sensors.sway.downlook_contract import DownlookCalibration

def section_of_cone(theta_rad: float, alpha_rad: float) -> tuple[float, float, float]:
    """Centre offset and semi-axes (radial, tangential) of a circular cone's section by z = 1.

    The cone has its apex at the origin, half-angle ``alpha`` and its axis ``theta`` from +z; the
    results are in normalised image units along (and across) the axis' radial direction. Derived
    from ``(p . a)^2 = cos^2(alpha) |p|^2`` with ``p = (x, y, 1)``.
    """
    d = math.cos(alpha_rad) ** 2 - math.sin(theta_rad) ** 2
    return (math.sin(theta_rad) * math.cos(theta_rad) / d, math.sin(alpha_rad) * math.cos(alpha_rad) / d,
            math.sin(alpha_rad) / math.sqrt(d))


def _tan_axis(r_c: float, s2: float) -> float:
    """tan(theta) of the cone's axis from the section centre's radius ``r_c`` and sin^2(alpha) ``s2``.

    Solves ``r_c (cos^2 a - t^2 sin^2 a) = t`` (the section centre, with ``t = tan(theta)``) in the form
    that stays exact at ``r_c -> 0``.
    """
    c2 = 1.0 - s2
    return 2.0 * r_c * c2 / (1.0 + math.sqrt(1.0 + 4.0 * r_c * r_c * s2 * c2))


def axis_from_section(xc: float, yc: float, *, minor2: float | None = None,
                      sin2_alpha: float | None = None) -> tuple[float, float, float]:
    """The cone's axis point on z = 1 and sin^2(alpha) from the section's centre and size.

    Give either the squared tangential semi-axis ``minor2`` (normalised units; then alpha follows
    from ``minor^2 = sin^2 a / D``) or ``sin2_alpha`` (alpha known from the range).
    """
    r_c = math.hypot(xc, yc)
    s2 = sin2_alpha if sin2_alpha is not None else minor2 / (1.0 + minor2)
    for _ in range(1 if sin2_alpha is not None else 4):
        t = _tan_axis(r_c, s2)
        if sin2_alpha is None:
            sin2_theta = t * t / (1.0 + t * t)
            s2 = minor2 * (1.0 - sin2_theta) / (1.0 + minor2)
    t = _tan_axis(r_c, s2)
    k = t / r_c if r_c > 0 else 1.0
    return xc * k, yc * k, s2


def rotation_from_down(d: np.ndarray) -> np.ndarray:
    """The smallest rotation taking the downward vertical (0, 0, -1) to the unit vector ``d``."""
    v = np.array([d[1], -d[0], 0.0])            # (0, 0, -1) x d
    c = -float(d[2])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


@dataclass(frozen=True)
class Blob:
    """What the image gives: the disc's and the marker's centres (normalised), the disc's size, noise."""

    xc: float
    yc: float
    cov_c: np.ndarray          # 2x2 covariance of (xc, yc) from pixel noise
    minor2: float              # squared tangential semi-axis, normalised units, pixel blur removed
    marker: tuple[float, float] | None
    centroid_px: tuple[float, float]
    radius_px: float
    level_dn: float            # the disc's plateau above black [DN]
    background_dn: float       # the background around it, above black [DN]


def _ray(cal: DownlookCalibration, x: float, y: float) -> np.ndarray:
    """The unit ray through normalised image point (x, y), in the trolley frame."""
    (a, b, c), (d, e, f), (g, h, i) = cal.cam_to_trolley
    n = math.sqrt(x * x + y * y + 1.0)
    return np.array([a * x + b * y + c, d * x + e * y + f, g * x + h * y + i]) / n


def _range_for_length(ray: np.ndarray, pivot: np.ndarray, length_m: float) -> float:
    """Distance along the unit ``ray`` at which the point is ``length_m`` from the pivot."""
    rp = float(ray @ pivot)
    return rp + math.sqrt(max(rp * rp - float(pivot @ pivot) + length_m * length_m, 0.0))


def disc_image_centre(centre_cam: np.ndarray, normal_cam: np.ndarray, radius_m: float) -> tuple[float, float]:
    """Centre of a disc's image ellipse on z = 1 (camera frame), exact for any pose: from its conic.

    The plane-to-image homography ``H = [e1 e2 centre]`` maps the disc's outline
    ``a^2 + b^2 = R^2`` to the conic ``H^-T diag(1, 1, -R^2) H^-1``, whose centre solves
    ``A c = -b`` (its 2x2 block and first two entries of its last column).
    """
    n = normal_cam / math.sqrt(float(normal_cam @ normal_cam))
    e1 = np.cross(n, (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0))
    e1 /= math.sqrt(float(e1 @ e1))
    hi = np.linalg.inv(np.column_stack([e1, np.cross(n, e1), centre_cam]))
    c = hi.T @ np.diag([1.0, 1.0, -radius_m * radius_m]) @ hi
    det = c[0, 0] * c[1, 1] - c[0, 1] * c[1, 0]
    return ((-c[1, 1] * c[0, 2] + c[0, 1] * c[1, 2]) / det, (c[1, 0] * c[0, 2] - c[0, 0] * c[1, 2]) / det)


def solve_pose(cal: DownlookCalibration, xc: float, yc: float, minor2: float,
               length_m: float | None, *, refine: bool = True) -> tuple[float, float, float, np.ndarray, np.ndarray]:
    """``(sway_x_deg, sway_y_deg, rope_length_m, target_centre, rope_unit)`` from the disc's image.

    First the cone section (the disc facing the camera): with ``length_m`` (encoder) the range
    follows from it and alpha from the range; otherwise both from the section's minor axis. Then,
    with ``refine``, the disc is turned to face along the rope it hangs from (when the pivot is
    off the optical centre the two differ by ``offset / L``, and the image centre of a disc
    tilted by that is ~0.05 px off at 2 m for 3 cm) and the axis point is corrected by the
    exact image centre's miss (:func:`disc_image_centre`), twice: the correction is smooth and small.
    """
    pivot = np.asarray(cal.pivot_m, float)
    big_r = cal.pattern.radius_m
    if length_m is None:
        xa, ya, s2 = axis_from_section(xc, yc, minor2=minor2)
        rng = big_r * math.sqrt((1.0 - s2) / s2)
    else:
        xa, ya = xc, yc
        for _ in range(2):
            rng = _range_for_length(_ray(cal, xa, ya), pivot, length_m)
            xa, ya, _s2 = axis_from_section(xc, yc, sin2_alpha=big_r ** 2 / (big_r ** 2 + rng ** 2))
        rng = _range_for_length(_ray(cal, xa, ya), pivot, length_m)
    rot = cal.rotation()
    for _ in range(2 if refine and any(cal.pivot_m) else 0):
        centre = rng * _ray(cal, xa, ya)
        px, py = disc_image_centre(rot.T @ centre, rot.T @ (pivot - centre), big_r)
        xa, ya = xa + (xc - px), ya + (yc - py)
        if length_m is not None:
            rng = _range_for_length(_ray(cal, xa, ya), pivot, length_m)
    centre = rng * _ray(cal, xa, ya)
    d = centre - pivot
    length = math.sqrt(float(d @ d))
    return (math.degrees(math.atan2(d[0], -d[2])), math.degrees(math.atan2(d[1], -d[2])), length,
            centre, d / length)


def hook_rotation_deg(cal: DownlookCalibration, centre: np.ndarray, rope: np.ndarray,
                      marker_xy: tuple[float, float]) -> float:
    """The marker's angle about the rope in the swing frame (module docstring) [deg]."""
    ray = _ray(cal, *marker_xy)
    m = ray * float(centre @ rope) / float(ray @ rope)        # the marker ray meets the target plane
    o = rotation_from_down(rope).T @ (m - centre)
    return math.degrees(math.atan2(o[1], o[0]))


