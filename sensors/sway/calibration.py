"""The sway sensor's calibration: where to look, where the rope hangs from, and how image angles map to sway.

The chain from a fitted image line to the sway angle (every step is a no-op at the defaults):

1. ``d = (du, dv)``, the rope direction going down in the image;
2. undo the camera roll: ``d' = R(-roll_deg) d``, where ``roll_deg`` is the image angle at which a
   plumb line appears (``atan2(du, dv)`` of a plumb line going down);
3. undo the plane mapping: ``(sin t, cos t) ∝ A^-1 d'``. ``A`` (``plane_matrix``) maps a direction
   in the sway plane to its image direction. Lines through the pivot in the sway plane image to
   lines through ``pivot_px``, and that map of directions is linear in homogeneous form, so a 2x2
   matrix up to scale (3 degrees of freedom) is exact for any camera pose, not an approximation;
   the identity means the image plane is parallel to the sway plane;
4. ``sway_deg = t - zero_deg``.

Helpers here find ``roll_deg``/``zero_deg`` from frames of the rope at rest
(:func:`calibrate_rest`), ``plane_matrix`` from a few frames at known sway angles
(:func:`calibrate_plane`), and ``pivot_px`` from frames of a swinging rope (:func:`calibrate_pivot`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

from sensors.common import Frame, SensorInputError

if TYPE_CHECKING:  # the helpers take a sensor; the sensor module imports this one
    from sensors.sway.sensor import RopeSwaySensor

_IDENTITY = ((1.0, 0.0), (0.0, 1.0))


@dataclass(frozen=True)
class SwayCalibration:
    """What one installed sway camera needs to know about its view; set once per installation.

    ==================  ======  =================================================================
    field               unit    meaning
    ==================  ======  =================================================================
    roi_rows            px      ``(top, bottom)`` image rows of the region of interest, half-open
    pivot_px            px      ``(u, v)`` of the rope's suspension point, pixel centres at i+0.5;
                                it must lie above the ROI (``v < top``), usually above the image
    roll_deg            deg     image angle of a plumb line, ``atan2(du, dv)`` going down
    zero_deg            deg     subtracted from the mapped angle (mechanical zero)
    roi_cols            px      ``(left, right)`` columns, half-open; None = full width
    polarity            -       ``"dark"`` rope darker than the background, or ``"bright"``
    rope_width_px       px      ``(min, max)`` apparent rope width to accept
    plane_matrix        -       2x2 map sway-plane direction -> roll-corrected image direction
    pivot_sigma_px      px      how well ``pivot_px`` is known: the fit uses it as a prior with
                                this standard error; 0 = hard constraint; None = not in the fit
    pivot_tolerance_px  px      a line passing further than this beside the pivot is not the
                                rope; None = no such test
    black_level_dn      DN      the camera's black offset (dark-frame mean)
    intrinsics_px       px      ``(fx, fy, cx, cy)``, pixel centres at i+0.5; needed with distortion
    dist_coeffs         1       OpenCV ``(k1, k2, p1, p2, k3)``; non-zero: the sensor undistorts
                                the ROI (``cv2.remap`` onto the pinhole grid of ``intrinsics_px``)
                                first, and every pixel quantity above is on that undistorted grid
    ==================  ======  =================================================================
    """

    roi_rows: tuple[int, int]
    pivot_px: tuple[float, float]
    roll_deg: float = 0.0
    zero_deg: float = 0.0
    roi_cols: tuple[int, int] | None = None
    polarity: str = "dark"
    rope_width_px: tuple[float, float] = (3.0, 24.0)
    plane_matrix: tuple[tuple[float, float], tuple[float, float]] = _IDENTITY
    pivot_sigma_px: float | None = 0.1
    pivot_tolerance_px: float | None = 25.0
    black_level_dn: float = 0.0
    intrinsics_px: tuple[float, float, float, float] | None = None
    dist_coeffs: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def has_distortion(self) -> bool:
        return any(c != 0 for c in self.dist_coeffs)

    def __post_init__(self) -> None:
        problems = []
        if len(self.dist_coeffs) != 5 or not all(math.isfinite(c) for c in self.dist_coeffs):
            problems.append(f"dist_coeffs must be 5 finite numbers (k1, k2, p1, p2, k3), got {self.dist_coeffs!r}")
        if self.intrinsics_px is not None and (len(self.intrinsics_px) != 4 or not all(
                math.isfinite(c) for c in self.intrinsics_px) or min(self.intrinsics_px[:2]) <= 0):
            problems.append(f"intrinsics_px must be (fx, fy, cx, cy) with positive focal lengths, got "
                            f"{self.intrinsics_px!r}")
        elif self.intrinsics_px is None and self.has_distortion:
            problems.append("dist_coeffs are set but intrinsics_px is None: undistorting needs (fx, fy, cx, cy)")
        top, bottom = _pair(self.roi_rows, "roi_rows", int)
        if not (0 <= top and bottom - top >= 8):
            problems.append(f"roi_rows {self.roi_rows}: need 0 <= top and at least 8 rows (top < bottom)")
        if self.roi_cols is not None:
            left, right = _pair(self.roi_cols, "roi_cols", int)
            if not (0 <= left and right - left >= 32):
                problems.append(f"roi_cols {self.roi_cols}: need 0 <= left and at least 32 columns")
        u_p, v_p = _pair(self.pivot_px, "pivot_px", float)
        if not (math.isfinite(u_p) and math.isfinite(v_p)):
            problems.append(f"pivot_px {self.pivot_px} must be finite")
        elif v_p >= top - 4:
            problems.append(f"pivot_px v={v_p} must lie above the ROI (v < roi_rows[0] - 4 = {top - 4}): "
                            "the rope enters the ROI from above")
        for name in ("roll_deg", "zero_deg", "black_level_dn"):
            if not math.isfinite(getattr(self, name)):
                problems.append(f"{name} must be finite, got {getattr(self, name)!r}")
        if abs(self.roll_deg) > 45:
            problems.append(f"roll_deg {self.roll_deg} is beyond +-45 deg; mount the camera upright")
        if self.polarity not in ("dark", "bright"):
            problems.append(f"polarity {self.polarity!r}: use 'dark' (rope darker than the background) or 'bright'")
        w_lo, w_hi = _pair(self.rope_width_px, "rope_width_px", float)
        if not (2.0 <= w_lo < w_hi):
            problems.append(f"rope_width_px {self.rope_width_px}: need 2 <= min < max")
        m = np.asarray(self.plane_matrix, dtype=float)
        if m.shape != (2, 2) or not np.all(np.isfinite(m)) or abs(np.linalg.det(m)) < 1e-9 * max(1.0, np.abs(m).max() ** 2):
            problems.append(f"plane_matrix {self.plane_matrix} must be a finite, invertible 2x2 matrix")
        elif (m @ np.array([0.0, 1.0]))[1] <= 0:
            problems.append(f"plane_matrix {self.plane_matrix} maps a hanging rope upward; negate it")
        if self.pivot_sigma_px is not None and not (self.pivot_sigma_px >= 0 and math.isfinite(self.pivot_sigma_px)):
            problems.append(f"pivot_sigma_px {self.pivot_sigma_px}: need >= 0 or None")
        if self.pivot_tolerance_px is not None and not self.pivot_tolerance_px > 0:
            problems.append(f"pivot_tolerance_px {self.pivot_tolerance_px}: need > 0 or None")
        if problems:
            raise SensorInputError("SwayCalibration: " + "; ".join(problems))

    # --- the chain of the module docstring -------------------------------------------------------

    def sway_from_direction_deg(self, du: float, dv: float) -> float:
        """Sway angle [deg] of an image rope direction ``(du, dv)`` (going down, any length)."""
        c, s = math.cos(math.radians(self.roll_deg)), math.sin(math.radians(self.roll_deg))
        # R(-roll) applied to (du, dv), with angles measured from +v toward +u
        du_r, dv_r = c * du - s * dv, s * du + c * dv
        if self.plane_matrix != _IDENTITY:
            (a, b), (cc, d) = self.plane_matrix
            det = a * d - b * cc
            du_r, dv_r = (d * du_r - b * dv_r) / det, (-cc * du_r + a * dv_r) / det
        if dv_r < 0:  # the mapping is defined up to scale; the rope hangs down
            du_r, dv_r = -du_r, -dv_r
        return math.degrees(math.atan2(du_r, dv_r)) - self.zero_deg

    def direction_from_sway(self, sway_deg: float) -> tuple[float, float]:
        """Unit image direction going down of a rope at ``sway_deg`` (the inverse of the chain)."""
        t = math.radians(sway_deg + self.zero_deg)
        (a, b), (c, d) = self.plane_matrix
        du, dv = a * math.sin(t) + b * math.cos(t), c * math.sin(t) + d * math.cos(t)
        cr, sr = math.cos(math.radians(self.roll_deg)), math.sin(math.radians(self.roll_deg))
        du, dv = cr * du + sr * dv, -sr * du + cr * dv
        n = math.hypot(du, dv)
        return du / n, dv / n

    def roi(self, height_px: int, width_px: int) -> tuple[int, int, int, int]:
        """``(top, bottom, left, right)`` for a frame of this size, or SensorInputError if it does not fit."""
        top, bottom = self.roi_rows
        left, right = (0, width_px) if self.roi_cols is None else self.roi_cols
        if bottom > height_px or right > width_px:
            raise SensorInputError(
                f"the ROI rows {self.roi_rows}, cols {(left, right)} do not fit a {width_px}x{height_px} "
                "frame; set SwayCalibration.roi_rows/roi_cols for this camera")
        return top, bottom, left, right


def _pair(value, name: str, kind):
    try:
        a, b = value
        return kind(a), kind(b)
    except (TypeError, ValueError):
        raise SensorInputError(f"SwayCalibration.{name} must be a pair of numbers, got {value!r}") from None


# --- calibration helpers -------------------------------------------------------------------------

@dataclass(frozen=True)
class CalibrationResult:
    """A calibration found from frames, with how well the frames agreed.

    ``residual_deg`` is the RMS of the per-frame residuals [deg] (rest: spread of the rest angle;
    plane: sway error of the fitted mapping at the known poses; pivot: angle equivalent of the
    lines' miss distances); ``frames_used`` counts frames that gave a reading.
    """

    calibration: SwayCalibration
    residual_deg: float
    frames_used: int


def _readings(sensor: "RopeSwaySensor", frames: Iterable[Frame]) -> list:
    out = []
    for f in frames:
        r = sensor.measure(f)
        out.append(r if r else None)
    return out


def calibrate_rest(sensor: "RopeSwaySensor", frames: Iterable[Frame], *, solve: str = "roll") -> CalibrationResult:
    """Roll or zero from frames of the rope hanging at rest (a plumb line); returns the new calibration.

    A rope at rest hangs along gravity, so its image angle is the camera roll when the image plane
    is parallel to the sway plane. ``solve="roll"`` sets ``roll_deg`` to the mean rest image angle
    (``zero_deg`` = 0, for an identity ``plane_matrix``); ``solve="zero"`` keeps roll and plane
    mapping and sets ``zero_deg`` to the mean sway reading at rest (for an already mapped camera,
    or when roll comes from an inclinometer). The frames are measured with ``sensor``'s own
    calibration; at least three must give readings.
    """
    cal = sensor.calibration
    if solve not in ("roll", "zero"):
        raise SensorInputError(f"calibrate_rest: solve={solve!r}; use 'roll' or 'zero'")
    if solve == "roll":
        if cal.plane_matrix != _IDENTITY:
            raise SensorInputError("calibrate_rest(solve='roll') needs an identity plane_matrix; "
                                   "use solve='zero' for a mapped camera")
        probe = sensor.with_calibration(replace(cal, roll_deg=0.0, zero_deg=0.0))
    else:
        probe = sensor.with_calibration(replace(cal, zero_deg=0.0))
    angles = np.array([r.sway_deg for r in _readings(probe, frames) if r is not None])
    if angles.size < 3:
        raise SensorInputError(f"calibrate_rest: only {angles.size} frames gave a reading; need 3")
    mean = float(np.mean(angles))
    new = replace(cal, roll_deg=mean, zero_deg=0.0) if solve == "roll" else replace(cal, zero_deg=mean)
    return CalibrationResult(new, float(np.std(angles)), int(angles.size))


def fit_plane_matrix(image_angles_deg: Sequence[float], sway_deg: Sequence[float]) -> tuple[tuple[float, float], tuple[float, float]]:
    """The 2x2 direction map ``A`` with ``A (sin t, cos t) ∝ (sin p, cos p)`` from pose pairs (t, p).

    ``image_angles_deg`` must already be roll-corrected. Each pose gives one linear equation in the
    four entries (the cross product of ``A s`` and ``d`` vanishes); the least-squares null vector of
    three or more poses fixes ``A`` up to scale. Returned normalised to unit determinant with a
    hanging rope mapped downward.
    """
    p = np.radians(np.asarray(image_angles_deg, float))
    t = np.radians(np.asarray(sway_deg, float))
    if p.shape != t.shape or p.size < 3:
        raise SensorInputError("fit_plane_matrix: need at least three (image angle, sway) pairs of equal length")
    s1, s2, d1, d2 = np.sin(t), np.cos(t), np.sin(p), np.cos(p)
    # cross((A s), d) = (a s1 + b s2) d2 - (c s1 + d s2) d1 = 0
    m = np.column_stack([s1 * d2, s2 * d2, -s1 * d1, -s2 * d1])
    _, sv, vt = np.linalg.svd(m)
    a = vt[-1].reshape(2, 2)
    det = np.linalg.det(a)
    if abs(det) < 1e-12:
        raise SensorInputError("fit_plane_matrix: the poses do not determine an invertible mapping; "
                               "use at least three distinct sway angles")
    a = a / math.sqrt(abs(det))
    if (a @ np.array([0.0, 1.0]))[1] < 0:
        a = -a
    return ((float(a[0, 0]), float(a[0, 1])), (float(a[1, 0]), float(a[1, 1])))


def calibrate_plane(sensor: "RopeSwaySensor", frames: Sequence[Frame], sway_deg: Sequence[float]) -> CalibrationResult:
    """``plane_matrix`` from frames of the rope held at known sway angles (three or more, spread out).

    Uses the sensor's roll; sets ``zero_deg`` to 0 because the mapping absorbs any constant offset
    at the poses. For a camera whose image plane is not parallel to the sway plane.
    """
    cal = sensor.calibration
    if len(frames) != len(sway_deg):
        raise SensorInputError(f"calibrate_plane: {len(frames)} frames but {len(sway_deg)} angles")
    probe = sensor.with_calibration(replace(cal, plane_matrix=_IDENTITY, zero_deg=0.0))
    pairs = [(r.sway_deg, t) for r, t in zip(_readings(probe, frames), sway_deg) if r is not None]
    if len(pairs) < 3:
        raise SensorInputError(f"calibrate_plane: only {len(pairs)} frames gave a reading; need 3")
    p, t = np.array(pairs).T
    a = fit_plane_matrix(p, t)
    new = replace(cal, plane_matrix=a, zero_deg=0.0)
    d = np.array([new.sway_from_direction_deg(*_unrolled_direction(new, pi)) for pi in p])
    return CalibrationResult(new, float(np.sqrt(np.mean((d - t) ** 2))), len(pairs))


def _unrolled_direction(cal: SwayCalibration, roll_corrected_angle_deg: float) -> tuple[float, float]:
    a = math.radians(roll_corrected_angle_deg + cal.roll_deg)
    return math.sin(a), math.cos(a)


def calibrate_pivot(sensor: "RopeSwaySensor", frames: Iterable[Frame]) -> CalibrationResult:
    """``pivot_px`` from frames of the rope at several sway angles: the point all rope lines pass through.

    Each frame's line is fitted without the pivot (free line). The pivot is the least-squares
    intersection: it minimises the squared perpendicular distances to all lines. Needs lines at
    angles at least a few degrees apart; the further apart, the better conditioned the row of the
    pivot.
    """
    cal = sensor.calibration
    probe = sensor.with_calibration(replace(cal, pivot_sigma_px=None, pivot_tolerance_px=None))
    lines = [r.line for r in _readings(probe, frames) if r is not None]
    if len(lines) < 2:
        raise SensorInputError(f"calibrate_pivot: only {len(lines)} frames gave a reading; need 2")
    # line i: n_i . x = n_i . p_i with the unit normal n_i = (dv, -du)
    n = np.array([[ln.dv, -ln.du] for ln in lines])
    c = np.array([ln.dv * ln.u_px - ln.du * ln.v_px for ln in lines])
    angles = np.degrees(np.arctan2(-n[:, 1], n[:, 0]))
    if np.ptp(angles) < 1.0:
        raise SensorInputError(f"calibrate_pivot: the rope angles span only {np.ptp(angles):.2f} deg; "
                               "swing the rope by a few degrees")
    x, *_ = np.linalg.lstsq(n, c, rcond=None)
    miss = n @ x - c
    lever = np.array([max(1.0, ln.v_px - x[1]) for ln in lines])
    new = replace(cal, pivot_px=(float(x[0]), float(x[1])))
    return CalibrationResult(new, float(np.degrees(np.sqrt(np.mean((miss / lever) ** 2)))), len(lines))
