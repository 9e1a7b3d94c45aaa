"""Self-rectification: the small rotation between the two shots, from features matched across the pair.

The encoders give the translation's direction and length; what the rails add is a small rotation
(up to a few mrad). With the direction ``t`` known, each match gives one linear-ish equation in the
three rotation parameters (the coplanarity of ``t``, the first ray and the de-rotated second ray),
solved by iteratively reweighted Gauss-Newton (Huber weights) over a few hundred corners tracked by
pyramidal Lucas-Kanade with a forward-backward check.

Observability, for the usual baseline along the image rows: rotation about the baseline (x) moves
points vertically by ``f (1 + y^2) w_x``, rotation about the optical axis by ``-f x w_z``: both are
well determined. Rotation about the image's vertical axis shifts points *horizontally*, like a
disparity, and shows in the vertical direction only through the small ``f x y w_y`` term, so its
sigma is large; :mod:`sensors.stereo.baseline` narrows it with the levelling staff.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from sensors.common import NoMeasurement
from sensors.stereo.contract import StereoCalibration

#: Corners tracked across the pair (at most).
TRACK_MAX_POINTS = 300
#: A corner's weaker structure-tensor eigenvalue must reach this share of the strongest corner's ...
CORNER_QUALITY = 0.01
#: ... or, where that is the lower bar, this many times ``(sigma_n / 255)^2`` (the image noise
#: ``sigma_n`` [DN of the 8-bit image]; on pure noise the weaker eigenvalue is 0.5 of it in the
#: median and 2 at most). A bright checkerboard or staff in view puts its corners 10^4 times above
#: the noise, and then 1 % of it leaves too few floor corners (26 on a coil-store stop at 8.5 m,
#: where the other stops give 48-62; with this bar 64-102). 100 keeps all ten paper-lab mapping pairs
#: at the 1 % bar; 60 lowered it on three of them, 30 on nine and cost obstacle precision there.
CORNER_NOISE_FACTOR = 100.0
#: Immerkaer's noise estimator: sigma = sqrt(pi / 2) / 6 * mean |I * L| for this Laplacian mask L.
_NOISE_MASK = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
#: Lucas-Kanade window [px] and pyramid levels above full resolution (level 2 halves twice, so a
#: 15 px window follows the up to 32 px of disparity from a mid-range start).
TRACK_WINDOW_PX = 15
TRACK_PYRAMID_LEVELS = 2
#: Matches whose forward-backward tracking error exceeds this are dropped [px].
FB_MAX_PX = 0.25
#: Fewer matches than this: the rotation is not estimated.
MIN_MATCHES = 30
#: Huber threshold in robust sigmas.
HUBER_K = 1.5
#: Gauss-Newton iterations of the rotation fit (at most), and the step that ends them [rad]
#: (1e-7 rad moves a point by 1e-4 px).
ROTATION_MAX_ITERATIONS = 8
ROTATION_STEP_TOL_RAD = 1e-7
#: Floor on the per-match epipolar residual sigma [px] (tracking is not better than this).
RESIDUAL_SIGMA_FLOOR_PX = 0.02


@dataclass(frozen=True)
class RotationEstimate:
    """Relative rotation of the second shot (Rodrigues vector, ``X2 = R (X1 - t)``) and its fit."""

    rotation_rad: np.ndarray
    cov: np.ndarray
    n_matches: int
    rms_px: float


def rodrigues(w: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(w, float).reshape(3, 1))[0]


def rectifying_rotation(t_dir: np.ndarray) -> np.ndarray:
    """The smallest rotation taking the baseline direction onto +x (identity when it already is)."""
    t = np.asarray(t_dir, float) / np.linalg.norm(t_dir)
    ex = np.array([1.0, 0.0, 0.0])
    c = float(np.dot(t, ex))
    if c > 1 - 1e-12:
        return np.eye(3)
    if c < -1 + 1e-12:
        return rodrigues(np.array([0.0, 0.0, np.pi]))
    axis = np.cross(t, ex)
    axis /= np.linalg.norm(axis)
    return rodrigues(axis * np.arccos(c))


def track(first_u8: np.ndarray, second_u8: np.ndarray, flow_guess_px: np.ndarray,
          max_points: int = TRACK_MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Corners of the first image and their positions in the second (array coordinates), checked both ways.

    The corners are picked at half resolution (a quarter of the work; Lucas-Kanade refines them
    at full resolution anyway). OpenCV 5's Python binding does not take prebuilt pyramids, so each
    pass builds its own.
    """
    win = (TRACK_WINDOW_PX, TRACK_WINDOW_PX)
    half = cv2.pyrDown(first_u8)
    pts = cv2.goodFeaturesToTrack(half, maxCorners=max_points, qualityLevel=corner_quality(half), minDistance=6,
                                  blockSize=5)
    if pts is None:
        return np.empty((0, 2), np.float32), np.empty((0, 2), np.float32)
    p1 = (pts.reshape(-1, 2) * 2.0).astype(np.float32)
    guess = (p1 + flow_guess_px.astype(np.float32)).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 20, 0.003)
    p2, st, _ = cv2.calcOpticalFlowPyrLK(first_u8, second_u8, p1.reshape(-1, 1, 2), guess.copy(), winSize=win,
                                         maxLevel=TRACK_PYRAMID_LEVELS, criteria=crit,
                                         flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    p1b, st2, _ = cv2.calcOpticalFlowPyrLK(second_u8, first_u8, p2, p1.reshape(-1, 1, 2).copy(), winSize=win,
                                           maxLevel=TRACK_PYRAMID_LEVELS, criteria=crit,
                                           flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    p2 = p2.reshape(-1, 2)
    fb = np.linalg.norm(p1b.reshape(-1, 2) - p1, axis=1)
    h, w = first_u8.shape
    ok = (st.ravel() == 1) & (st2.ravel() == 1) & (fb < FB_MAX_PX)
    ok &= (p2[:, 0] >= 0) & (p2[:, 0] <= w - 1) & (p2[:, 1] >= 0) & (p2[:, 1] <= h - 1)
    return p1[ok], p2[ok]


def image_noise_dn(img_u8: np.ndarray) -> float:
    """The image noise sigma [DN] by Immerkaer's estimator (texture raises it a little: conservative)."""
    if min(img_u8.shape) < 3:
        return 0.0
    lap = cv2.filter2D(img_u8.astype(np.float32), -1, _NOISE_MASK)[1:-1, 1:-1]
    return float(np.sqrt(np.pi / 2) / 6 * np.mean(np.abs(lap)))


def corner_quality(img_u8: np.ndarray) -> float:
    """``qualityLevel`` for :func:`cv2.goodFeaturesToTrack` on ``img_u8``: :data:`CORNER_QUALITY` of
    the strongest corner, lowered to :data:`CORNER_NOISE_FACTOR` times the noise's eigenvalue scale
    where a few very strong corners would set the bar far above the texture."""
    strongest = float(cv2.cornerMinEigenVal(img_u8, 5).max())
    if strongest <= 0:
        return CORNER_QUALITY
    noise_bar = CORNER_NOISE_FACTOR * (image_noise_dn(img_u8) / 255.0) ** 2
    return float(min(CORNER_QUALITY, max(noise_bar / strongest, 1e-4)))


def normalised(points_px: np.ndarray, cal: StereoCalibration) -> np.ndarray:
    """Undistorted homogeneous rays (x, y, 1) of array-coordinate pixels."""
    xy = cv2.undistortPoints(points_px.reshape(-1, 1, 2).astype(np.float64), cal.K, np.asarray(cal.dist_coeffs, float))
    xy = xy.reshape(-1, 2)
    return np.column_stack([xy, np.ones(len(xy))])


def _residuals_px(w: np.ndarray, x1: np.ndarray, x2: np.ndarray, t: np.ndarray, f: float) -> np.ndarray:
    """Distance of each de-rotated second ray from its epipolar line [px]."""
    y2 = x2 @ rodrigues(w)  # rows of (R^T x2)
    n = np.cross(t, x1)
    return f * np.einsum("ij,ij->i", y2, n) / (y2[:, 2] * np.hypot(n[:, 0], n[:, 1]))


def _residuals_and_jacobian(w: np.ndarray, x2: np.ndarray, n: np.ndarray, n_xy: np.ndarray, f: float
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Epipolar residuals [px] (as :func:`_residuals_px`, with ``n = t x x1``) and their Jacobian [px/rad].

    With ``y2 = R(w)^T x2`` and ``r = f (y2 . n) / (y2_z |n_xy|)``, a small extra turn ``d`` moves
    ``y2`` by ``y2 x d``, so ``dr/dd = g x y2`` with ``g = dr/dy2 = f (n - (y2 . n / y2_z) e_z) /
    (y2_z |n_xy|)``: exact for the composed turn and to first order in ``w`` for the Rodrigues
    parameters (a few mrad here), so Gauss-Newton converges as with the numerical Jacobian, at a
    quarter of the residual evaluations.
    """
    y2 = x2 @ rodrigues(w)
    dot = (y2 * n).sum(axis=1)
    scale = f / (y2[:, 2] * n_xy)
    r = dot * scale
    g = n * scale[:, None]
    g[:, 2] -= (dot / y2[:, 2]) * scale
    return r, _cross(g, y2)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (``np.cross`` costs 5x more at this size)."""
    return np.column_stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]])


def estimate_rotation(p1_px: np.ndarray, p2_px: np.ndarray, cal: StereoCalibration,
                      t_dir: np.ndarray) -> RotationEstimate | NoMeasurement:
    """Robust Gauss-Newton fit of the relative rotation, with its covariance."""
    if len(p1_px) < MIN_MATCHES:
        return NoMeasurement("too_few_features",
                             f"{len(p1_px)} features tracked across the pair, need {MIN_MATCHES} to estimate the rotation")
    x1, x2 = normalised(p1_px, cal), normalised(p2_px, cal)
    t = np.asarray(t_dir, float) / np.linalg.norm(t_dir)
    f = float(np.sqrt(cal.fx_px * cal.fy_px))
    n = _cross(np.broadcast_to(t, x1.shape), x1)
    n_xy = np.sqrt(n[:, 0] ** 2 + n[:, 1] ** 2)
    w = np.zeros(3)
    for _ in range(ROTATION_MAX_ITERATIONS):
        r, J = _residuals_and_jacobian(w, x2, n, n_xy, f)
        s = max(1.4826 * float(np.median(np.abs(r - np.median(r)))), RESIDUAL_SIGMA_FLOOR_PX)
        a = np.abs(r) / s
        weights = np.where(a <= HUBER_K, 1.0, HUBER_K / np.maximum(a, 1e-12))
        JW = J * weights[:, None]
        step = np.linalg.lstsq(JW.T @ J, -(JW.T @ r), rcond=None)[0]
        w = w + step
        if np.max(np.abs(step)) < ROTATION_STEP_TOL_RAD:
            break
    r, J = _residuals_and_jacobian(w, x2, n, n_xy, f)
    inl = np.abs(r) < 3 * max(1.4826 * float(np.median(np.abs(r))), RESIDUAL_SIGMA_FLOOR_PX)
    Ji, ri = J[inl], r[inl]
    dof = max(1, int(inl.sum()) - 3)
    s2 = max(float(ri @ ri) / dof, RESIDUAL_SIGMA_FLOOR_PX ** 2)
    cov = s2 * np.linalg.pinv(Ji.T @ Ji)
    return RotationEstimate(rotation_rad=w, cov=cov, n_matches=int(inl.sum()), rms_px=float(np.sqrt(np.mean(ri ** 2))))


@dataclass(frozen=True)
class Rectification:
    """Rotations and pixel maps that make the pair row-aligned with the baseline along +x.

    ``R_rect`` rotates first-camera axes into rectified axes; the second camera's rectifying rotation
    is ``R_rect R^T``. ``first_identity`` is True when the first image needs no warp (baseline
    already along +x, no distortion): then the rectified first grid *is* the first image grid.
    """

    R_rect: np.ndarray
    R_second: np.ndarray
    first_identity: bool


def rectification(cal: StereoCalibration, R: np.ndarray, t_dir: np.ndarray) -> Rectification:
    R_rect = rectifying_rotation(t_dir)
    ident = bool(np.allclose(R_rect, np.eye(3)) and not cal.has_distortion)
    return Rectification(R_rect=R_rect, R_second=R_rect @ R.T, first_identity=ident)


def warp(img: np.ndarray, cal: StereoCalibration, R_param: np.ndarray) -> np.ndarray:
    """The image as seen by the rectified camera ``R_param`` (OpenCV's rectification rotation).

    Without distortion the rectification is the homography ``K R_param K^-1``: ``warpPerspective``
    gives the same pixels as ``initUndistortRectifyMap`` + ``remap`` at a quarter of the time.
    """
    if not cal.has_distortion:
        M = cal.K @ np.asarray(R_param, float).T @ np.linalg.inv(cal.K)   # rectified pixel -> original
        return cv2.warpPerspective(img, M, (cal.width_px, cal.height_px),
                                   flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
    mx, my = cv2.initUndistortRectifyMap(cal.K, np.asarray(cal.dist_coeffs, float), R_param, cal.K,
                                         (cal.width_px, cal.height_px), cv2.CV_32FC1)
    return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def to_rectified(points_px: np.ndarray, cal: StereoCalibration, R_param: np.ndarray) -> np.ndarray:
    """Array-coordinate pixels of an original image -> pixels of the rectified image."""
    out = cv2.undistortPoints(points_px.reshape(-1, 1, 2).astype(np.float64), cal.K,
                              np.asarray(cal.dist_coeffs, float), R=R_param, P=cal.K)
    return out.reshape(-1, 2)


def from_rectified(points_px: np.ndarray, cal: StereoCalibration, R_param: np.ndarray) -> np.ndarray:
    """Pixels of the rectified image ``R_param`` -> array-coordinate pixels of the original image."""
    p = np.asarray(points_px, float).reshape(-1, 2)
    rays = np.column_stack([p, np.ones(len(p))]) @ np.linalg.inv(cal.K).T @ np.asarray(R_param, float)
    out, _ = cv2.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cal.K,
                               np.asarray(cal.dist_coeffs, float))
    return out.reshape(-1, 2)


@lru_cache(maxsize=8)
def _first_grid_maps(cal: StereoCalibration, R_rect_key: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every first-image pixel: its rectified position (maps) and the depth factor z1 / z_rect."""
    R_rect = np.asarray(R_rect_key).reshape(3, 3)
    v, u = np.mgrid[0:cal.height_px, 0:cal.width_px].astype(np.float64)
    pts = np.column_stack([u.ravel(), v.ravel()])
    rect = to_rectified(pts, cal, R_rect)
    ray_r = np.linalg.inv(cal.K) @ np.vstack([rect.T, np.ones(len(rect))])
    z1_over_zr = (R_rect.T @ ray_r)[2]
    shape = (cal.height_px, cal.width_px)
    return (rect[:, 0].reshape(shape).astype(np.float32), rect[:, 1].reshape(shape).astype(np.float32),
            z1_over_zr.reshape(shape).astype(np.float32))


def to_first_grid(rect_map: np.ndarray, cal: StereoCalibration, rect: Rectification) -> tuple[np.ndarray, np.ndarray]:
    """Resample a rectified-grid map onto the first image's pixel grid (nearest, NaN stays a hole).

    Returns the resampled map and the factor that turns a rectified z-depth into first-camera z.
    """
    if rect.first_identity:
        return rect_map, np.ones_like(rect_map)
    mx, my, factor = _first_grid_maps(cal, tuple(np.round(rect.R_rect, 12).ravel()))
    out = cv2.remap(rect_map, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    return out, factor
