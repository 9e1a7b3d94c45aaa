"""The motion-stereo contract: calibration in, result out, and the Protocol a user's module implements.

Image coordinates follow the calibration's convention: pixel ``i`` spans ``[i, i + 1)``, so its
centre is at ``i + 0.5`` (``cx_px = 320`` is the middle of a 640-pixel row). Arrays (disparity,
depth) are indexed ``[v, u]`` by pixel; a value belongs to that pixel's centre.

Frames: *crane* axes are x = trolley travel, y = bridge travel, z = up; *camera* axes are OpenCV's
(x right, y down, z forward). ``R_cam_from_crane`` turns a crane vector into camera axes. The
relative rotation of the second shot is the Rodrigues vector ``rotation_rad`` of ``R`` with
``X_cam2 = R (X_cam1 - t_cam1)``, where ``t_cam1`` is the camera's translation between the shots
in first-camera axes.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from sensors.common import Frame, NoMeasurement


@dataclass(frozen=True)
class StereoCalibration:
    """What a motion-stereo sensor knows about its own camera and crane (never the scene).

    =========================  =====================================================  =========
    field                      meaning                                                unit
    =========================  =====================================================  =========
    ``fx_px, fy_px``           focal length                                           px
    ``cx_px, cy_px``           principal point, pixel-centre-at-``i + 0.5``           px
    ``width_px, height_px``    image size                                             px
    ``dist_coeffs``            OpenCV ``k1, k2, p1, p2, k3``                          1
    ``*_m_per_count``          encoder resolution of trolley, bridge, hoist           m/count
    ``encoder_jitter_counts``  1-sigma of the Gaussian jitter on a latched count      count
                               (data sheet, or a standing axis's spread at
                               commissioning), before rounding to a whole count
    ``R_cam_from_crane``       rotation crane axes -> camera axes (rows)              1
    ``camera_origin_crane_m``  camera centre at all counts 0 (z = above the floor)    m
    ``camera_height_sigma_m``  1-sigma of that height above the floor (the floor is a  m
                               reference of known range: :mod:`sensors.stereo.floor`)
    ``rotation_sigma_rad``     1-sigma per axis of the rotation between the two shots rad
                               that the rails and wheels allow (where the floor is
                               searched: :func:`sensors.stereo.floor.read_floor`)
    ``staff_graduation_m``     band width of the levelling staff on the floor         m
                               (lying along crane x); None = no staff
    ``marker_squares``         checkerboard squares (columns, rows)                   1
    ``marker_square_m``        square edge                                            m
    ``disparity_range_px``     searched disparities, half-open ``[lo, hi)``           px
    =========================  =====================================================  =========

    The camera hangs under the trolley: trolley and bridge counts move it, the hoist count (payload
    altitude) does not.
    """

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    width_px: int = 640
    height_px: int = 480
    dist_coeffs: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    trolley_m_per_count: float = 3.14e-4
    bridge_m_per_count: float = 7.85e-4
    hoist_m_per_count: float = 4.19e-4
    encoder_jitter_counts: float = 0.0
    R_cam_from_crane: tuple[tuple[float, float, float], ...] = ((1, 0, 0), (0, -1, 0), (0, 0, -1))
    camera_origin_crane_m: tuple[float, float, float] = (0.0, 0.0, 2.9)
    camera_height_sigma_m: float = 0.002
    rotation_sigma_rad: float = 0.003
    staff_graduation_m: float | None = 0.01
    marker_squares: tuple[int, int] = (5, 4)
    marker_square_m: float = 0.027
    disparity_range_px: tuple[int, int] = (0, 32)

    def __post_init__(self) -> None:
        problems = []
        for name in ("fx_px", "fy_px"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                problems.append(f"{name} must be a positive focal length in px, got {v!r}")
        for name in ("cx_px", "cy_px"):
            if not np.isfinite(getattr(self, name)):
                problems.append(f"{name} must be finite, got {getattr(self, name)!r}")
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 32):
                problems.append(f"{name} must be an integer >= 32, got {v!r}")
        if len(self.dist_coeffs) != 5 or not np.all(np.isfinite(self.dist_coeffs)):
            problems.append(f"dist_coeffs must be 5 finite numbers (k1, k2, p1, p2, k3), got {self.dist_coeffs!r}")
        for name in ("trolley_m_per_count", "bridge_m_per_count", "hoist_m_per_count"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                problems.append(f"{name} must be positive, got {v!r}")
        if not (np.isfinite(self.encoder_jitter_counts) and self.encoder_jitter_counts >= 0):
            problems.append(f"encoder_jitter_counts must be a finite sigma >= 0 in counts, got {self.encoder_jitter_counts!r}")
        R = np.asarray(self.R_cam_from_crane, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            problems.append(f"R_cam_from_crane must be a 3x3 rotation (orthonormal, det +1), got {self.R_cam_from_crane!r}")
        if len(self.camera_origin_crane_m) != 3 or not np.all(np.isfinite(self.camera_origin_crane_m)):
            problems.append(f"camera_origin_crane_m must be 3 finite numbers, got {self.camera_origin_crane_m!r}")
        if not (np.isfinite(self.camera_height_sigma_m) and self.camera_height_sigma_m > 0):
            problems.append(f"camera_height_sigma_m must be a positive 1-sigma in m, got {self.camera_height_sigma_m!r}")
        if not (np.isfinite(self.rotation_sigma_rad) and self.rotation_sigma_rad > 0):
            problems.append(f"rotation_sigma_rad must be a positive 1-sigma in rad, got {self.rotation_sigma_rad!r}")
        if self.staff_graduation_m is not None and not (self.staff_graduation_m > 0):
            problems.append(f"staff_graduation_m must be positive or None, got {self.staff_graduation_m!r}")
        if (len(self.marker_squares) != 2 or min(self.marker_squares) < 3):
            problems.append(f"marker_squares must be (columns, rows) with at least 3 each, got {self.marker_squares!r}")
        if not self.marker_square_m > 0:
            problems.append(f"marker_square_m must be positive, got {self.marker_square_m!r}")
        lo, hi = self.disparity_range_px
        if not (0 <= lo < hi):
            problems.append(f"disparity_range_px must be [lo, hi) with 0 <= lo < hi, got {self.disparity_range_px!r}")
        if problems:
            raise ValueError("StereoCalibration: " + "; ".join(problems))

    @property
    def K(self) -> np.ndarray:
        """Camera matrix in OpenCV's array convention (pixel centres at integers: c - 0.5)."""
        return np.array([[self.fx_px, 0.0, self.cx_px - 0.5],
                         [0.0, self.fy_px, self.cy_px - 0.5],
                         [0.0, 0.0, 1.0]])

    @property
    def R(self) -> np.ndarray:
        return np.asarray(self.R_cam_from_crane, dtype=float)

    @property
    def has_distortion(self) -> bool:
        return any(c != 0 for c in self.dist_coeffs)

    @property
    def inner_corners(self) -> tuple[int, int]:
        """Inner corners of a marker (columns, rows): one fewer than the squares each way."""
        return self.marker_squares[0] - 1, self.marker_squares[1] - 1


@dataclass(frozen=True)
class BaselineEstimate:
    """The camera translation between the two shots, and where its length came from.

    ``source`` is ``"encoders"`` (counts x resolution only), ``"fused"`` (encoders and image
    references of known size, weighted by their variances) or ``"images"`` (the image references,
    with the encoders carrying under 10 % of the weight; they still resolve the staff's period
    ambiguity; or, with ``encoders_rejected`` set, no weight at all: the counts contradicted the
    images, see :func:`sensors.stereo.baseline.fuse`). ``references`` names the image references
    used: ``"staff"`` (the levelling staff's graduation) and ``"marker <index>"`` (a checkerboard's
    known square). ``staff_baseline_m`` is the
    staff's own reading at zero rotation offset (None when the staff was not usable;
    ``staff_rejected`` then says why). ``translation_cam_m`` is the translation in first-camera axes.
    """

    baseline_m: float
    sigma_m: float
    source: str
    encoder_baseline_m: float
    encoder_sigma_m: float
    staff_baseline_m: float | None = None
    staff_sigma_m: float | None = None
    translation_cam_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    staff_rejected: NoMeasurement | None = None
    references: tuple[str, ...] = ()
    encoders_rejected: NoMeasurement | None = None


@dataclass(frozen=True)
class MarkerRange:
    """One checkerboard marker seen in both shots and ranged.

    ``index`` counts the markers found in the first image in reading order (rows top to bottom,
    left to right within a row). ``range_m`` is the Euclidean distance from the first camera centre
    to the board centre, ``z_m`` its depth along the optical axis. ``sigma_m`` is the 1-sigma of
    ``range_m``; ``sigma_baseline_m`` is the part of it from the baseline length and the residual
    rotation offset estimated with it (fitted without this marker's own square-size reading, so
    the two parts are independent; across markers this part is correlated);
    ``sigma_disparity_m`` is the marker's own disparity part. ``disparity_px`` is the mean
    disparity of its corners after rectification and the offset correction; ``corners_px`` the
    inner corners in the first image, (N, 2) as (u, v), row by row.
    """

    index: int
    centre_px: tuple[float, float]
    range_m: float
    z_m: float
    sigma_m: float
    sigma_baseline_m: float
    sigma_disparity_m: float
    disparity_px: float
    corners_px: np.ndarray = field(repr=False)


@dataclass
class StereoResult:
    """Everything one motion-stereo pair gives.

    ``disparity_px``, ``depth_m`` and ``depth_sigma_m`` are (H, W) float32 on the first image's
    pixel grid (unrectified), NaN where there is no estimate. For a pure translation B along the
    camera x axis ``disparity_px = fx * B / Z``. ``rotation_rad`` is None in paper mode (the paper
    does not estimate it). ``camera_centre_crane_m`` is the first camera centre from its counts.
    """

    mode: str
    baseline: BaselineEstimate
    rotation_rad: tuple[float, float, float] | None
    markers: tuple[MarkerRange, ...]
    missing_markers: tuple[NoMeasurement, ...]
    disparity_px: np.ndarray = field(repr=False)
    depth_m: np.ndarray = field(repr=False)
    depth_sigma_m: np.ndarray = field(repr=False)
    timings_ms: dict[str, float]
    camera_centre_crane_m: tuple[float, float, float]
    rotation_sigma_rad: tuple[float, float, float] | None = None
    n_features: int = 0

    def __bool__(self) -> bool:
        return True


@runtime_checkable
class StereoSensor(Protocol):
    """What the harness calls on any motion-stereo module (ours or a user's).

    ``measure(first, second)`` gets two :class:`~sensors.common.Frame` objects with encoder
    ``counts`` and returns a :class:`StereoResult`, or a falsy :class:`~sensors.common.NoMeasurement`
    with a reason code when the pair cannot give one (see :data:`sensors.stereo.REASONS`). It raises
    :class:`~sensors.common.SensorInputError` only for input that no camera delivers (wrong type,
    missing counts, a DN outside the frame's bit depth). It must not look at anything but the frames and its own calibration.
    """

    def measure(self, first: Frame, second: Frame) -> StereoResult | NoMeasurement:
        ...
