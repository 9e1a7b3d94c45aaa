"""The two-axis sway sensor's contract: target pattern, calibration, tuning, reading, reasons.

Conventions (frames, angles, the pattern) are stated in :mod:`sensors.sway.downlook`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sensors.common import SensorInputError

#: Reason codes of a NoMeasurement from :class:`DownlookSwaySensor`, with their meaning.
REASONS_2D: dict[str, str] = {
    "frame_black": "the frame holds no usable light (its brightest 4x4 block is below the dark floor)",
    "target_lost": "no bright, disc-like blob stands out of the background",
    "two_targets": "more than one target-sized blob; refusing to guess which is the hook",
    "saturated": "the target's image is clipped at full scale, its centroid would be biased",
    "occluded": "the target is cut by the image edge or its outline is not a whole disc",
}

#: Step names in ``DownlookReading.timings_ms``.
STEPS_2D: tuple[str, ...] = ("search_centroid", "geometry")

NOMINAL_CAM_TO_TROLLEY: tuple = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))


@dataclass(frozen=True)
class TargetPattern:
    """The retroreflective target (module docstring): a disc and an offset marker disc [m]."""

    radius_m: float = 0.125
    marker_radius_m: float = 0.03
    marker_offset_m: float = 0.22

    def __post_init__(self) -> None:
        if not 0 < self.marker_radius_m < self.radius_m:
            raise SensorInputError(f"TargetPattern: need 0 < marker_radius_m < radius_m, got "
                                   f"{self.marker_radius_m} and {self.radius_m}")
        if self.marker_offset_m - self.marker_radius_m - self.radius_m < 0.2 * self.radius_m:
            raise SensorInputError(f"TargetPattern: the gap between disc and marker "
                                   f"({self.marker_offset_m - self.marker_radius_m - self.radius_m:.3f} m) "
                                   f"must be at least 0.2 radius_m ({0.2 * self.radius_m:.3f} m)")


@dataclass(frozen=True)
class DownlookCalibration:
    """Everything the 2-axis sensor knows about its camera and target.

    ===================  =====  ===============================================================
    field                unit   meaning
    ===================  =====  ===============================================================
    fx, fy, cx, cy       px     pinhole intrinsics, (cx, cy) in this package's pixel convention
    width_px, height_px  px     the frame size the camera delivers
    k1, k2, k3, p1, p2   -      Brown-Conrady distortion (OpenCV's model)
    cam_to_trolley       -      3x3 rotation, camera vectors -> trolley frame (rows)
    pivot_m              m      the rope's suspension point in the trolley frame, camera at 0
    pattern              -      the target (:class:`TargetPattern`)
    size_var_px2         px^2   what pixels and lens add to the disc image's variance per axis
    black_level_dn       DN     the camera's black level
    hoist_m_per_count    m      hoist encoder scale; None: rope length from the target's size
    hoist_zero_m         m      rope length at hoist count 0
    flat_field_gain      -      the lens' fall-off undone (flat field): coefficients ``g_k`` of the
                                gain ``G(s) = sum g_k s^k = 1 / relative illumination``, with
                                ``s = ((u - cx) / fx)^2 + ((v - cy) / fy)^2`` (tan^2 of the field
                                angle on a pinhole; cos^4 fall-off is ``(1, 2, 1)`` exactly),
                                ``g_0 = 1``; the sensor multiplies the target's pixels by it.
                                Empty: a flat field.
    ===================  =====  ===============================================================

    The principal point ``(cx, cy)`` is in the pixel-centre convention of this package: the point
    ``(u, v)`` (continuous, centre of pixel i at i + 0.5) has ``x = (u - cx) / fx``.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width_px: int
    height_px: int
    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    cam_to_trolley: tuple = NOMINAL_CAM_TO_TROLLEY
    pivot_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pattern: TargetPattern = field(default_factory=TargetPattern)
    size_var_px2: float = 1.0 / 12.0
    black_level_dn: float = 0.0
    hoist_m_per_count: float | None = None
    hoist_zero_m: float = 0.0
    flat_field_gain: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        r = np.asarray(self.cam_to_trolley, float)
        if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-9) or np.linalg.det(r) < 0:
            raise SensorInputError(f"cam_to_trolley must be a 3x3 rotation, got {self.cam_to_trolley!r}")
        if min(self.fx, self.fy) <= 0 or min(self.width_px, self.height_px) <= 0:
            raise SensorInputError(f"focal lengths and frame size must be positive, got fx={self.fx}, "
                                   f"fy={self.fy}, {self.width_px}x{self.height_px}")
        if self.flat_field_gain and not math.isclose(self.flat_field_gain[0], 1.0, rel_tol=1e-9):
            raise SensorInputError(f"flat_field_gain must be 1 at the principal point (g_0 = 1), got "
                                   f"g_0 = {self.flat_field_gain[0]!r}")

    @property
    def distorted(self) -> bool:
        return any((self.k1, self.k2, self.k3, self.p1, self.p2))

    def camera_matrix(self) -> np.ndarray:
        """OpenCV's K, whose pixel centres are at integers (hence the half-pixel shift)."""
        return np.array([[self.fx, 0, self.cx - 0.5], [0, self.fy, self.cy - 0.5], [0, 0, 1.0]])

    def dist_coeffs(self) -> np.ndarray:
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    def rotation(self) -> np.ndarray:
        return np.asarray(self.cam_to_trolley, float)

    def flat_field_gain_map(self) -> np.ndarray | None:
        """The gain ``G`` per pixel (H, W) float32 that undoes the lens' fall-off; None for a flat field.

        Raises SensorInputError when the model is not positive everywhere on the frame.
        """
        if not self.flat_field_gain:
            return None
        gain = np.polynomial.polynomial.polyval(field_angle_tan2(self), self.flat_field_gain)
        if not np.all(gain > 0):
            raise SensorInputError(f"flat_field_gain {self.flat_field_gain!r} falls to {float(gain.min()):.3g} "
                                   f"on the frame: it must stay positive")
        return gain.astype(np.float32)


def field_angle_tan2(cal: DownlookCalibration) -> np.ndarray:
    """``s = ((u - cx) / fx)^2 + ((v - cy) / fy)^2`` at every pixel centre (H, W): the flat field's variable."""
    u = (np.arange(cal.width_px) + 0.5 - cal.cx) / cal.fx
    v = (np.arange(cal.height_px) + 0.5 - cal.cy) / cal.fy
    return u[None, :] ** 2 + v[:, None] ** 2


@dataclass(frozen=True)
class DownlookParams:
    """Tuning of the 2-axis sensor; the defaults are what the tests and the benchmark use.

    =====================  ======  ==========================================================
    field                  unit    meaning
    =====================  ======  ==========================================================
    dark_floor             -       frame_black when the brightest 4x4 block mean is below this
                                   share of full scale above black
    min_contrast           -       the disc's plateau must exceed the background by this share
                                   of full scale, and by ``detect_snr`` noise sigmas
    detect_snr             -       see ``min_contrast``
    min_area_px            px      smallest disc image (pixels above half level)
    two_target_share       -       a second blob of this share of the disc's area is a target
    saturated_share        -       saturated when this share of the disc's pixels is clipped
    outline_tolerance_px   px      occluded when ``outline_min_pixels`` edge pixels' sub-pixel
    outline_min_pixels     -       edges lie further than this from the moments' ellipse
    max_edge_width_px      px      target_lost when the edge ring (coverage 0.1-0.9) is wider
                                   than this plus 3 blur sigmas (a smooth patch, not a disc)
    margin_px              px      search window beyond the predicted pattern extent
    confidence_ref_deg     deg     per-axis sigma at which confidence falls to half
    max_rate_gap_s         s       no rate from a previous reading older than this
    =====================  ======  ==========================================================
    """

    dark_floor: float = 0.03
    min_contrast: float = 0.05
    detect_snr: float = 6.0
    min_area_px: int = 20
    two_target_share: float = 0.3
    saturated_share: float = 0.01
    outline_tolerance_px: float = 1.0
    outline_min_pixels: int = 4
    max_edge_width_px: float = 3.0
    margin_px: int = 12
    confidence_ref_deg: float = 0.01
    max_rate_gap_s: float = 0.5


@dataclass(frozen=True)
class DownlookReading:
    """One 2-axis measurement from one frame.

    ====================  =====  ==============================================================
    field                 unit   meaning
    ====================  =====  ==============================================================
    sway_x_deg            deg    rope from the vertical projected on x-z, + toward +x
    sway_y_deg            deg    likewise on y-z, + toward +y
    rope_length_m         m      pivot to target centre
    length_source         -      "encoder" or "size" (from the disc's apparent size)
    hook_rotation_deg     deg    marker angle about the rope (None when the marker is not seen)
    rate_x_deg_s          deg/s  from the previous reading (None without one)
    rate_y_deg_s          deg/s
    sigma_x_deg           deg    standard error of sway_x_deg from the centroid's noise
    sigma_y_deg           deg
    confidence            0..1   from the larger sigma
    timestamp_s           s      the frame's timestamp
    centroid_px           px     the disc image's centre (u, v), distorted pixel coordinates
    radius_px             px     the disc image's equivalent radius
    search                -      "window" (tracked) or "full" (whole-frame search)
    timings_ms            ms     per step (:data:`STEPS_2D`) and "total"
    ====================  =====  ==============================================================
    """

    sway_x_deg: float
    sway_y_deg: float
    rope_length_m: float
    length_source: str
    hook_rotation_deg: float | None
    rate_x_deg_s: float | None
    rate_y_deg_s: float | None
    sigma_x_deg: float
    sigma_y_deg: float
    confidence: float
    timestamp_s: float
    centroid_px: tuple[float, float]
    radius_px: float
    search: str
    timings_ms: dict[str, float]
    mode: str = "downlook"

    def __bool__(self) -> bool:
        return True


