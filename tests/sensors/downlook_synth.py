"""The retroreflective hook target seen by the down-looking sway camera, drawn exactly: the test oracle.

Geometry (trolley frame: x along the trolley travel, y along the bridge, z up; metres). The camera's
optical centre is the origin; ``pivot_m`` is the rope's suspension point relative to it. Camera
coordinates are OpenCV's (X right, Y down, Z along the optical axis); ``cam_to_trolley`` rotates a
camera vector into the trolley frame (nominally ``diag(1, -1, -1)``: looking straight down, image
right = +x). The rope leaves the pivot along ``d ~ (tan sway_x, tan sway_y, -1)`` (the dataset's
convention, ``scenes/rig.py``); the target's centre is ``pivot + rope_length_m * d``; its plane is
perpendicular to the rope (the hook block hangs along it); its in-plane axes are those of the
rest orientation turned by ``hook_rotation_deg`` about the vertical and then carried along by the
smallest rotation that takes the downward vertical to ``d`` (the "swing frame"). The pattern is
``sensors.sway.downlook.TargetPattern``: a disc and a smaller marker disc on the target's +x axis.

How a pixel is formed: each pixel ``(i, j)`` spans ``[i, i+1) x [j, j+1)`` (centre at ``i + 0.5``).
Its coverage by the target is the exact ray cast of sub-pixel sample points: pixel corners whose
rays all land inside (or all outside) a disc are decided at once; pixels where they disagree, and
their neighbours, are supersampled on a ``supersample`` x ``supersample`` stratified grid, each
sample's ray undistorted by inverting the Brown-Conrady model with our own iteration (not OpenCV,
so that the oracle does not share the sensor's code), cast into the target plane and tested
against the discs. Motion blur: coverage averaged over sub-frame poses. The mean signal
``background * (1 - c) + target * c`` [DN above black] (the target is opaque) then goes through an
optional Gaussian lens blur (applied to the pixel-integrated signal, which keeps every centroid
exact) and an EMVA 1288-style sensor: Poisson shot noise on the electrons (``signal / gain``),
Gaussian read noise [DN], the black level, rounding, clipping to the bit depth; all draws from a
seeded Generator.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from sensors.common import Frame
from sensors.sway.downlook import TargetPattern

NOMINAL_CAM_TO_TROLLEY = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class HookPose:
    """Where the target is: sway angles [deg] (dataset convention), rope length [m], hook rotation [deg]."""

    sway_x_deg: float
    sway_y_deg: float
    rope_length_m: float
    hook_rotation_deg: float = 0.0


@dataclass(frozen=True)
class DownlookScene:
    """The camera, the target and the light; the defaults are a 640x480 camera with an 8-bit ADC."""

    fx: float = 700.0
    fy: float = 700.0
    cx: float = 320.0
    cy: float = 240.0
    width_px: int = 640
    height_px: int = 480
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)   # k1, k2, p1, p2, k3
    cam_to_trolley: tuple = tuple(map(tuple, NOMINAL_CAM_TO_TROLLEY))
    pivot_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pattern: TargetPattern = field(default_factory=TargetPattern)
    target_dn: float = 200.0          # the lit target's mean signal above black [DN]
    background_dn: float | np.ndarray = 3.0   # ambient / floor signal above black [DN], scalar or (H, W)
    black_dn: float = 8.0
    gain_dn_per_e: float = 0.1        # K of EMVA 1288
    read_noise_dn: float = 2.0
    bit_depth: int = 8
    supersample: int = 16
    psf_sigma_px: float = 0.0         # Gaussian lens blur of the optical image [px]; 0 = none


def rotation_from_down(d: np.ndarray) -> np.ndarray:
    """The smallest rotation taking the downward vertical (0, 0, -1) to the unit vector ``d``."""
    a = np.array([0.0, 0.0, -1.0])
    v = np.cross(a, d)
    c = float(a @ d)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def target_frame(scene: DownlookScene, pose: HookPose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The target's centre and its in-plane unit axes e1 (toward the marker), e2, in the trolley frame."""
    d = np.array([math.tan(math.radians(pose.sway_x_deg)), math.tan(math.radians(pose.sway_y_deg)), -1.0])
    d /= np.linalg.norm(d)
    r = rotation_from_down(d)
    psi = math.radians(pose.hook_rotation_deg)
    e1 = r @ np.array([math.cos(psi), math.sin(psi), 0.0])
    e2 = r @ np.array([-math.sin(psi), math.cos(psi), 0.0])
    return np.asarray(scene.pivot_m, float) + pose.rope_length_m * d, e1, e2


def discs(scene: DownlookScene) -> list[tuple[float, float, float]]:
    """The pattern's discs as ``(a_m, b_m, radius_m)`` in the target plane's (e1, e2) coordinates."""
    p = scene.pattern
    return [(0.0, 0.0, p.radius_m), (p.marker_offset_m, 0.0, p.marker_radius_m)]


def distort(scene: DownlookScene, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Brown-Conrady: undistorted normalised coordinates -> distorted ones (OpenCV's formula)."""
    k1, k2, p1, p2, k3 = scene.dist
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)


def pixel_to_normalised(scene: DownlookScene, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates -> undistorted normalised coordinates, by fixed-point iteration to 1e-13."""
    xd, yd = (u - scene.cx) / scene.fx, (v - scene.cy) / scene.fy
    if not any(scene.dist):
        return xd, yd
    x, y = xd.copy(), yd.copy()
    for _ in range(100):
        fx_, fy_ = distort(scene, x, y)
        ex, ey = fx_ - xd, fy_ - yd
        x, y = x - ex, y - ey
        if max(np.abs(ex).max(), np.abs(ey).max()) < 1e-13:
            return x, y
    raise ValueError(f"distortion {scene.dist} is too strong to invert at the image corners")


def project(scene: DownlookScene, pts: np.ndarray) -> np.ndarray:
    """Trolley-frame points (N, 3) -> pixel coordinates (N, 2) through the distorted pinhole."""
    cam = pts @ np.asarray(scene.cam_to_trolley, float)          # R^T p for each row
    x, y = cam[:, 0] / cam[:, 2], cam[:, 1] / cam[:, 2]
    xd, yd = distort(scene, x, y)
    return np.stack([scene.fx * xd + scene.cx, scene.fy * yd + scene.cy], axis=1)


def _inside(scene: DownlookScene, u: np.ndarray, v: np.ndarray, centre, e1, e2) -> np.ndarray:
    """Whether the ray through pixel point (u, v) hits one of the target's discs (bool, u's shape)."""
    x, y = pixel_to_normalised(scene, u, v)
    r = np.asarray(scene.cam_to_trolley, float)
    ray = np.stack([x, y, np.ones_like(x)], axis=-1) @ r.T      # trolley frame
    n = np.cross(e1, e2)
    t = (centre @ n) / (ray @ n)
    rel = ray * t[..., None] - centre
    a, b = rel @ e1, rel @ e2
    hit = np.zeros(u.shape, bool)
    for a0, b0, rad in discs(scene):
        hit |= (a - a0) ** 2 + (b - b0) ** 2 < rad * rad
    return hit


def _bbox(scene: DownlookScene, centre, e1, e2) -> tuple[int, int, int, int] | None:
    """Pixel bounding box (u0, v0, u1, v1) of the discs' outlines, padded, clipped to the image."""
    phi = np.linspace(0, 2 * math.pi, 256, endpoint=False)
    pts = [centre + (a0 + rad * np.cos(phi))[:, None] * e1 + (b0 + rad * np.sin(phi))[:, None] * e2
           for a0, b0, rad in discs(scene)]
    uv = project(scene, np.concatenate(pts))
    u0, v0 = np.floor(uv.min(axis=0)).astype(int) - 3
    u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + 3
    u0, v0 = max(u0, 0), max(v0, 0)
    u1, v1 = min(u1, scene.width_px), min(v1, scene.height_px)
    if u0 >= u1 or v0 >= v1:
        return None
    return u0, v0, u1, v1


def coverage(scene: DownlookScene, pose: HookPose) -> np.ndarray:
    """Share of each pixel's area covered by the target, (H, W) float64 in [0, 1]."""
    cov = np.zeros((scene.height_px, scene.width_px))
    centre, e1, e2 = target_frame(scene, pose)
    box = _bbox(scene, centre, e1, e2)
    if box is None:
        return cov
    u0, v0, u1, v1 = box
    cu, cv = np.meshgrid(np.arange(u0, u1 + 1, dtype=float), np.arange(v0, v1 + 1, dtype=float))
    corner = _inside(scene, cu, cv, centre, e1, e2)
    c4 = corner[:-1, :-1].astype(int) + corner[1:, :-1] + corner[:-1, 1:] + corner[1:, 1:]
    mixed = (c4 > 0) & (c4 < 4)
    grown = mixed.copy()                     # neighbours too: an outline may cross an edge between corners
    grown[1:] |= mixed[:-1]
    grown[:-1] |= mixed[1:]
    grown[:, 1:] |= mixed[:, :-1]
    grown[:, :-1] |= mixed[:, 1:]
    box_cov = (c4 == 4).astype(float)
    jj, ii = np.nonzero(grown)
    s = scene.supersample
    off = (np.arange(s) + 0.5) / s
    su = (u0 + ii)[:, None, None] + off[None, None, :]
    sv = (v0 + jj)[:, None, None] + off[None, :, None]
    su, sv = np.broadcast_arrays(su, sv)
    for k in range(0, ii.size, 4096):           # chunks bound the memory of the ray arrays
        hit = _inside(scene, su[k:k + 4096], sv[k:k + 4096], centre, e1, e2)
        box_cov[jj[k:k + 4096], ii[k:k + 4096]] = hit.mean(axis=(1, 2))
    cov[v0:v1, u0:u1] = box_cov
    return cov


def mean_signal_dn(scene: DownlookScene, poses: list[HookPose], *, others: tuple[HookPose, ...] = ()) -> np.ndarray:
    """The noiseless signal above black [DN]: the coverage averaged over the sub-frame ``poses``.

    ``others`` are further targets (the same pattern) in the view, e.g. a second crane's hook.
    """
    cov = sum(coverage(scene, p) for p in poses) / len(poses)
    for q in others:
        cov = np.minimum(cov + coverage(scene, q), 1.0)
    signal = scene.background_dn * (1.0 - cov) + scene.target_dn * cov
    if scene.psf_sigma_px > 0:
        signal = cv2.GaussianBlur(signal, (0, 0), scene.psf_sigma_px, borderType=cv2.BORDER_REFLECT)
    return signal


def expose(scene: DownlookScene, signal_dn: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """EMVA 1288-style sensor: shot noise, read noise, black level, rounding, clipping (integer DN)."""
    electrons = rng.poisson(np.maximum(signal_dn, 0.0) / scene.gain_dn_per_e)
    dn = scene.black_dn + scene.gain_dn_per_e * electrons + scene.read_noise_dn * rng.standard_normal(signal_dn.shape)
    full = (1 << scene.bit_depth) - 1
    return np.clip(np.rint(dn), 0, full).astype(np.uint8 if scene.bit_depth <= 8 else np.uint16)


def render(scene: DownlookScene, pose: HookPose | list[HookPose], *, seed: int, timestamp_s: float = 0.0,
           counts=None, others: tuple[HookPose, ...] = ()) -> Frame:
    """One camera frame of the target at ``pose`` (or averaged over sub-frame poses: motion blur)."""
    poses = pose if isinstance(pose, list) else [pose]
    img = expose(scene, mean_signal_dn(scene, poses, others=others), np.random.default_rng(seed))
    return Frame(img, timestamp_s=timestamp_s, bit_depth=scene.bit_depth, counts=counts)


def elliptical_pose(t_s: float, rope_length_m: float, amp_x_deg: float, amp_y_deg: float, *,
                    phase_rad: float = 0.0, spin_deg_s: float = 0.0) -> HookPose:
    """A closed-form 2-axis sway for test poses: ``theta_x = A cos(w t)``, ``theta_y = B sin(w t + phase)``.

    ``w = sqrt(g / L)`` (the small-amplitude pendulum); not a dynamics model, just a path of poses
    that covers an ellipse of sway angles and a hook turning at ``spin_deg_s``.
    """
    w = math.sqrt(9.80665 / rope_length_m)
    return HookPose(amp_x_deg * math.cos(w * t_s), amp_y_deg * math.sin(w * t_s + phase_rad), rope_length_m,
                    spin_deg_s * t_s)
