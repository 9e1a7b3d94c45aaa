"""The pinhole camera: focal length, pixel pitch and principal point, in Mitsuba and in OpenCV.

Conventions (the one place they are written down):

* OpenCV camera frame: x right, y down, z forward (optical axis). ``K[R|t]`` maps crane-world
  points to pixels, with pixel ``i`` spanning ``[i, i+1)`` so that its centre is ``i + 0.5``.
* Mitsuba's camera frame is x **left**, y up, z forward, so ``to_world`` has the columns
  ``(-x_cv, -y_cv, z_cv)`` of the OpenCV axes expressed in world coordinates.
* Mitsuba's ``principal_point_offset_x/y`` are fractions of the film: ``cx = W (0.5 - offset_x)``,
  ``cy = H (0.5 - offset_y)`` (measured, tests/scenes/test_camera.py checks it by ray casting).
* Crane world: x along the trolley travel, y along the bridge travel, z up, metres.
* Lens distortion (``distortion``): OpenCV's Brown–Conrady ``(k1, k2, p1, p2, k3)`` on normalized
  coordinates (:mod:`scenes.lens`); :func:`project` and :func:`pixel_ray` apply it, so every truth
  pixel follows the distorted grid. All zero = the pinhole, computed exactly as without the key.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes import lens
from scenes.spec import param


@dataclass(frozen=True)
class CameraSpec:
    """Intrinsics of a pinhole camera with square pixels."""

    focal_length_mm: float = param(8.0, unit="mm", gt=0.0, range=(None, 1000.0), doc="lens focal length")
    pixel_pitch_um: float = param(7.4, unit="um", gt=0.0, range=(None, 100.0), doc="pixel pitch (square)")
    width_px: int = param(640, unit="px", range=(8, 16384), doc="image width")
    height_px: int = param(480, unit="px", range=(8, 16384), doc="image height")
    principal_point_px: tuple[float, float] | None = param(
        None, unit="px", doc="(cx, cy) in pixel coordinates (pixel centres at i + 0.5); absent = image centre")
    distortion: tuple[float, float, float, float, float] = param(
        (0.0, 0.0, 0.0, 0.0, 0.0), unit="1", range=(-10.0, 10.0),
        doc="Brown-Conrady lens distortion, OpenCV's order and signs: [k1, k2, p1, p2, k3]")

    def __post_init__(self):
        if self.principal_point_px is not None:
            cx, cy = self.principal_point_px
            if not (0 < cx < self.width_px and 0 < cy < self.height_px):
                raise ValueError(f"principal_point_px {self.principal_point_px} lies outside the "
                                 f"{self.width_px}x{self.height_px} image")
        if self.has_distortion:
            problem = lens.invertibility_problem(self.distortion, self.width_px, self.height_px, self.fx_px,
                                                 self.cx_px, self.cy_px)
            if problem:
                raise ValueError(f"distortion: {problem}")

    @property
    def has_distortion(self) -> bool:
        return any(c != 0 for c in self.distortion)

    @property
    def fx_px(self) -> float:
        return self.focal_length_mm * 1e-3 / (self.pixel_pitch_um * 1e-6)

    @property
    def cx_px(self) -> float:
        return self.width_px / 2 if self.principal_point_px is None else self.principal_point_px[0]

    @property
    def cy_px(self) -> float:
        return self.height_px / 2 if self.principal_point_px is None else self.principal_point_px[1]

    @property
    def K(self) -> np.ndarray:
        f = self.fx_px
        return np.array([[f, 0.0, self.cx_px], [0.0, f, self.cy_px], [0.0, 0.0, 1.0]])

    @property
    def fov_x_deg(self) -> float:
        return math.degrees(2 * math.atan(self.width_px / (2 * self.fx_px)))

    def scaled(self, factor: float) -> "CameraSpec":
        """The same lens on a sensor with ``factor`` times the pixels per side (for fast tests)."""
        w, h = max(8, round(self.width_px * factor)), max(8, round(self.height_px * factor))
        pp = None if self.principal_point_px is None else (self.cx_px * w / self.width_px,
                                                           self.cy_px * h / self.height_px)
        # Distortion acts on normalized coordinates: the same lens keeps its coefficients.
        return CameraSpec(self.focal_length_mm, self.pixel_pitch_um * self.width_px / w, w, h, pp, self.distortion)


def rotation_look(forward, down) -> np.ndarray:
    """R_world_from_cv for a camera whose optical axis is ``forward`` and image-down is ``down``."""
    z = np.asarray(forward, float)
    z = z / np.linalg.norm(z)
    y = np.asarray(down, float)
    y = y - z * (y @ z)
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


def rotvec_matrix(rotvec) -> np.ndarray:
    """Rodrigues: rotation matrix of a rotation vector [rad]."""
    r = np.asarray(rotvec, float)
    th = np.linalg.norm(r)
    if th < 1e-15:
        return np.eye(3)
    k = r / th
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * Kx + (1 - math.cos(th)) * Kx @ Kx


@dataclass(frozen=True)
class CameraPose:
    """Where a camera is: its centre in crane-world metres and R_world_from_cv."""

    centre_m: np.ndarray
    R_world_from_cv: np.ndarray

    def to_world(self) -> np.ndarray:
        """The 4x4 Mitsuba ``to_world`` (Mitsuba's x and y are OpenCV's negated)."""
        M = np.eye(4)
        M[:3, :3] = self.R_world_from_cv @ np.diag([-1.0, -1.0, 1.0])
        M[:3, 3] = self.centre_m
        return M

    def Rt(self) -> tuple[np.ndarray, np.ndarray]:
        """OpenCV extrinsics: x_cv = R @ X_world + t."""
        R = self.R_world_from_cv.T
        return R, -R @ np.asarray(self.centre_m, float)

    def to_camera(self, points_world) -> np.ndarray:
        P = np.asarray(points_world, float)
        return (P - self.centre_m) @ self.R_world_from_cv

    def rotated(self, rotvec_cv_rad) -> "CameraPose":
        """This pose turned by a small rotation given in its own (OpenCV) camera frame."""
        return CameraPose(np.asarray(self.centre_m, float), self.R_world_from_cv @ rotvec_matrix(rotvec_cv_rad))


def project(spec: CameraSpec, pose: CameraPose, points_world) -> np.ndarray:
    """Pixel coordinates (u, v) of world points through K[R|t] and the lens distortion; the one
    projection we use."""
    Pc = pose.to_camera(points_world)
    uv = Pc[..., :2] / Pc[..., 2:3]
    if spec.has_distortion:
        uv = np.stack(lens.distort(uv[..., 0], uv[..., 1], spec.distortion), axis=-1)
    return uv * spec.fx_px + np.array([spec.cx_px, spec.cy_px])


def pixel_ray(spec: CameraSpec, pose: CameraPose, u, v) -> np.ndarray:
    """Unit ray direction (world) through pixel coordinate (u, v) (through the lens distortion)."""
    x, y = (u - spec.cx_px) / spec.fx_px, (v - spec.cy_px) / spec.fx_px
    if spec.has_distortion:
        x, y = lens.undistort(x, y, spec.distortion)
    d_cv = np.array([x, y, 1.0])
    d = pose.R_world_from_cv @ d_cv
    return d / np.linalg.norm(d)


def mitsuba_sensor(spec: CameraSpec, pose: CameraPose, *, exact: bool = False, spp: int = 16,
                   near_clip_m: float = 0.01, far_clip_m: float = 1000.0, pixel_format: str = "rgb") -> dict:
    """The Mitsuba ``perspective`` sensor dict for this camera.

    ``exact`` makes the truth-pass sensor: one stratified, un-jittered sample per pixel, so every
    pixel is sampled exactly at its centre, and a box filter so nothing blends across edges.
    The radiance sensor also uses a box filter: renders are then bit-identical across runs and
    thread counts (mitsuba.md).
    """
    # multijitter stratifies the light and bounce choices over a pixel's samples: measured here
    # (paper-lab, 64 spp) it cuts per-pixel noise from 6 % to 1.2 % (direct) or 2.8 % (one bounce)
    # at the same cost as the independent sampler.
    sampler = ({"type": "stratified", "sample_count": 1, "jitter": False} if exact
               else {"type": "multijitter", "sample_count": int(spp)})
    return {
        "type": "perspective",
        "fov": spec.fov_x_deg,
        "fov_axis": "x",
        "principal_point_offset_x": 0.5 - spec.cx_px / spec.width_px,
        "principal_point_offset_y": 0.5 - spec.cy_px / spec.height_px,
        "near_clip": near_clip_m,
        "far_clip": far_clip_m,
        "to_world": pose.to_world(),
        "sampler": sampler,
        "film": {"type": "hdrfilm", "width": spec.width_px, "height": spec.height_px,
                 "rfilter": {"type": "box"}, "pixel_format": pixel_format, "component_format": "float32"},
    }
