"""The floor as a reference of known range: what the rotation fit cannot see on a bare floor.

On a scene without parallax structure (a mostly flat floor seen about straight down) the feature
fit of the second shot's rotation cannot tell its part about the image's vertical axis from the
baseline: it shifts every disparity alike. Rendered paper-lab pairs at 300 lx and a 0.15 m baseline
leave offsets of -2 to +10 px (wy off by up to 9.8 mrad at a stated 1.3 to 3 mrad), 0.1 to 0.5 m of
height, and the dense map's floor gate then cut whole pairs to 2-8 % valid pixels.

The calibration knows where the floor is (the camera's height above it and its orientation), and
the encoders give the baseline, so the floor's disparity at every rectified pixel is known up to the
rotation's residual: a rotation error ``(wx, wy, wz)`` adds ``f (-wy (1 + x^2) + wx x y + wz y)`` to
the horizontal disparity at rectified normalised coordinates ``(x, y)`` (the basis
``(1 + x^2, x y, y)`` of :func:`basis`). :func:`read_floor` finds the floor among the dense
disparities as the lowest strong peak of their excess over the floor's predicted disparity, and
fits the three coefficients to its pixels by least squares (three passes, each on the pixels within
3 robust sigmas of the last fit). The ``x y`` and ``y`` terms come off the dense map only (on
rendered pairs they carry more than a rotation: the features pin ``wx`` far better, so the reported
rotation keeps the features' ``wx`` and ``wz``); the ``1 + x^2`` term enters the baseline fusion as
a reference of known range
(:meth:`FloorReading.as_reference`), beside the encoders, the staff and the boards, with the
calibrated camera height's sigma and the dense matcher's sub-pixel bias in its sigma.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from sensors.common import NoMeasurement
from sensors.stereo.baseline import ScaleReading
from sensors.stereo.contract import StereoCalibration

#: Every this-many-th row and column goes into the floor fit (the matcher's window correlates
#: neighbours anyway).
FLOOR_STRIDE_PX = 4
#: Histogram bin of the excess disparity [px], and the least half-width of the searched window [px].
EXCESS_BIN_PX = 0.1
EXCESS_WINDOW_MIN_PX = 2.0
#: The searched window spans this many of the rotation fit's offset sigmas each way.
EXCESS_WINDOW_SIGMAS = 4.0
#: The floor is the lowest excess peak holding at least this share of the highest one.
FLOOR_PEAK_SHARE = 0.5
#: Least share of the valid pixels on the floor for a reading, and least count of them.
MIN_FLOOR_SHARE = 0.1
MIN_FLOOR_PIXELS = 100
#: Every this-many-th floor residual estimates their robust sigma.
_MAD_STEP = 4
#: Least half-width of the band of pixels taken as floor around the fitted model [px].
FLOOR_BAND_MIN_PX = 0.2
#: Half-width of the first floor band around the peak [px], beside the offset's own spread.
INITIAL_BAND_PX = 0.5
#: Pixels per independent disparity (the matcher's 5 x 5 window), for the fit's covariance.
PIXELS_PER_SAMPLE = 25.0
#: 1-sigma of the dense matcher's sub-pixel bias on a surface at one disparity [px] (pixel locking:
#: a whole floor at one disparity shares it, so it does not average down).
SUBPIXEL_BIAS_SIGMA_PX = 0.05
#: Robust sigma of a normal sample from its median absolute deviation.
_MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True)
class FloorReading:
    """The floor seen in the rectified pair.

    ``coef_px`` (3,) are the disparity-offset coefficients on :func:`basis` (at the encoders'
    baseline) with covariance ``cov`` [px^2]; ``mean_disparity_px`` is the floor pixels' mean
    disparity without the ``x y`` and ``y`` terms, ``mean_scale`` their mean predicted floor
    disparity per ``f B`` [1/m] and ``mean_gain`` their mean ``1 + x^2``; ``share`` of the valid
    pixels lie on the floor (``n_pixels`` of them at :data:`FLOOR_STRIDE_PX`).
    """

    coef_px: np.ndarray
    cov: np.ndarray
    mean_disparity_px: float
    mean_scale: float
    mean_gain: float
    share: float
    n_pixels: int

    def as_reference(self, cal: StereoCalibration) -> ScaleReading:
        """The floor as a :class:`.baseline.ScaleReading`: the camera height ``h`` is its known size,
        spanning ``f h s`` pixels (``s`` the mean floor scale), so that ``ratio * h`` is the
        baseline at zero offset; its sigma holds the height's calibration sigma, the sub-pixel bias
        and the fit's own."""
        h = float(cal.camera_origin_crane_m[2])
        period = cal.fx_px * h * self.mean_scale
        ratio = self.mean_disparity_px / period
        sig_d = float(np.hypot(SUBPIXEL_BIAS_SIGMA_PX, np.sqrt(self.cov[0, 0]) * self.mean_gain))
        sigma = ratio * float(np.hypot(cal.camera_height_sigma_m / h, sig_d / self.mean_disparity_px))
        return ScaleReading("floor", h, period, ratio, sigma, gain=self.mean_gain)


def basis(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(3, N) ``(1 + x^2, x y, y)`` of normalised coordinates (module docstring)."""
    return np.stack([1.0 + x * x, x * y, y])


def rectified_floor_scale(cal: StereoCalibration, R_rect: np.ndarray, shape) -> tuple[np.ndarray, np.ndarray]:
    """Per rectified pixel (every :data:`FLOOR_STRIDE_PX`-th, flat): the floor's disparity per ``f B``
    [1/m] (0 where the ray misses the floor), and the (N, 3) :func:`basis` rows (read-only, cached).

    A rectified ray ``(x, y, 1)`` is ``R_rect^T (x, y, 1)`` in first-camera axes and loses
    ``drop = -(R^T R_rect^T (x, y, 1))_z`` of crane height per unit of rectified depth, so it meets
    the floor at rectified depth ``h / drop``, where the disparity is ``f B drop / h``.
    """
    return _floor_geometry(cal, tuple(np.round(np.asarray(R_rect, float), 12).ravel()), tuple(shape))


@lru_cache(maxsize=8)
def _floor_geometry(cal: StereoCalibration, R_rect_key: tuple, shape: tuple) -> tuple[np.ndarray, np.ndarray]:
    s = FLOOR_STRIDE_PX
    x = (np.arange(0, shape[1], s) + 0.5 - cal.cx_px) / cal.fx_px
    y = (np.arange(0, shape[0], s) + 0.5 - cal.cy_px) / cal.fy_px
    X, Y = (a.ravel() for a in np.meshgrid(x, y))
    v = np.asarray(R_rect_key).reshape(3, 3).T @ np.vstack([X, Y, np.ones(X.size)])
    scale = np.maximum(-(cal.R.T @ v)[2], 0.0) / float(cal.camera_origin_crane_m[2])
    A = np.ascontiguousarray(basis(X, Y).T)
    scale.flags.writeable = A.flags.writeable = False
    return scale, A


def _lowest_peak(excess: np.ndarray, half_px: float) -> float | None:
    """The excess [px] at the lowest histogram peak holding :data:`FLOOR_PEAK_SHARE` of the highest."""
    near = excess[np.abs(excess) < half_px]
    if not len(near):
        return None
    counts = np.bincount(((near + half_px) / EXCESS_BIN_PX).astype(np.int64),
                         minlength=int(2 * half_px / EXCESS_BIN_PX) + 1)
    smooth = np.convolve(counts, np.ones(5), mode="same")
    peak = int(np.flatnonzero(smooth >= FLOOR_PEAK_SHARE * smooth.max())[0])
    while peak + 1 < len(smooth) and smooth[peak + 1] > smooth[peak]:
        peak += 1  # the peak may rise over several bins: climb to its top
    return (peak + 0.5) * EXCESS_BIN_PX - half_px


def read_floor(disp_r: np.ndarray, cal: StereoCalibration, R_rect: np.ndarray, baseline_m: float,
               sigma_offset_px: float) -> FloorReading | NoMeasurement:
    """The floor's offset coefficients from the rectified disparity (module docstring).

    ``sigma_offset_px`` is the rotation fit's sigma of the ``1 + x^2`` offset. On a bare floor that
    fit is degenerate and its sigma cannot be trusted (a rendered pair: 9.8 mrad off at a stated
    1.6 mrad), so the floor is searched within :data:`EXCESS_WINDOW_SIGMAS` of the larger of it and
    the offset the crane's rotation tolerance allows (``f`` times the calibration's
    ``rotation_sigma_rad``), at least :data:`EXCESS_WINDOW_MIN_PX`, of its predicted disparity at
    ``baseline_m``.
    """
    scale, A_all = rectified_floor_scale(cal, R_rect, disp_r.shape)
    d = disp_r[::FLOOR_STRIDE_PX, ::FLOOR_STRIDE_PX].ravel().astype(np.float64)
    ok = np.flatnonzero(np.isfinite(d) & (scale > 0))
    if not len(ok):
        return NoMeasurement("floor_not_found", "no valid disparity where the calibrated floor can be seen")
    d, sc, A = d[ok], scale[ok], A_all[ok]
    excess = d - cal.fx_px * baseline_m * sc
    half = max(EXCESS_WINDOW_SIGMAS * max(sigma_offset_px, cal.fx_px * cal.rotation_sigma_rad), EXCESS_WINDOW_MIN_PX)
    mode = _lowest_peak(excess, half)
    if mode is None:
        return NoMeasurement("floor_not_found", f"no disparity within {half:.1f} px of the calibrated floor's")
    # first band: the offset's 1 + x^2 spread over the image, and the matcher's noise
    on = np.abs(excess - mode) < INITIAL_BAND_PX + abs(mode) * (float(A[:, 0].max()) - 1.0)
    for _ in range(3):
        n = int(np.count_nonzero(on))
        if n < MIN_FLOOR_SHARE * len(d) or n < MIN_FLOOR_PIXELS:
            return NoMeasurement("floor_not_found", f"{n / len(d):.1%} of the valid pixels on the floor, need "
                                                    f"{MIN_FLOOR_SHARE:.0%}")
        Af = A[on]
        normal = Af.T @ Af
        coef = np.linalg.solve(normal, Af.T @ excess[on])
        r = excess - A @ coef
        sig_r = _MAD_TO_SIGMA * float(np.median(np.abs(r[on][::_MAD_STEP])))
        on = np.abs(r) < max(3.0 * sig_r, FLOOR_BAND_MIN_PX)
    Af = A[on]
    n = int(on.sum())
    cov = (sig_r ** 2) * PIXELS_PER_SAMPLE / FLOOR_STRIDE_PX ** 2 * np.linalg.inv(Af.T @ Af)
    d_flat = d[on] - Af[:, 1:] @ coef[1:]
    return FloorReading(coef_px=coef, cov=cov, mean_disparity_px=float(d_flat.mean()), mean_scale=float(sc[on].mean()),
                        mean_gain=float(Af[:, 0].mean()), share=n / len(d), n_pixels=n)
