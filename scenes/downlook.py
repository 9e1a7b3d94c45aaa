"""The two-axis sway rig: a down-looking camera at the suspension point, a retroreflective target on
the hook block and an infrared illuminator beside the lens. Off by default.

Geometry (crane world: x along the trolley travel, y along the bridge, z up; metres):

* the camera sits at the rope's suspension point (the trolley's bottom centre) plus
  ``camera.offset_m``, looking along ``-z`` with image right = +x and image down = -y, then turned
  by ``camera.tilt_deg`` about its own x, y, z (as :func:`scenes.rig.mount_rotation`); so
  ``R_world_from_cv = diag(1, -1, -1)`` untilted: the sensor's nominal ``cam_to_trolley``;
* the target (the pattern of ``sensors.sway.downlook.TargetPattern``): a disc of ``radius_m``
  centred on the rope's axis at ``standoff_m`` above the hook block's top face, perpendicular to
  the rope and facing up it, and a marker disc of ``marker_radius_m`` whose centre lies
  ``marker_offset_m`` along the target's +x axis; behind both, ``backing_gap_m`` lower, a dark
  diffuse backing plate. The target's axes: the rest axes (x, y, z of the world) carried by the
  smallest rotation from the downward vertical to the rope (the sensor's "swing frame", hook
  rotation 0);
* the illuminator: a spot light at the camera centre plus ``illuminator.offset_m``, aimed along
  the optical axis, ``radiant_intensity_w_sr`` [W/sr] on axis in the camera's band.

Retroreflection (what the harness's ``retroreflector`` BSDF implements): the coefficient of
retroreflection ``R_A = I / (E_perp A)`` [cd lx^-1 m^-2 = sr^-1, the same number in any band]
holds for observation angles (source to camera, seen from the target) up to
``lobe_half_angle_deg`` and entrance angles up to ``max_entrance_deg``; elsewhere the sheeting
returns nothing. Radiance seen from within the lobe: ``L = I / (A cos(theta_o)) = R_A E_perp /
cos(theta_o)``. The lobe must not return more than it receives:
``R_A 2 pi (1 - cos(lobe)) / cos(max_entrance) <= 1`` (checked).

The hoist rope is not part of the down-looking view (:func:`target_shapes` returns only the
target): on a real hook block the rope falls run beside the reflector, while the paper's single
rope would cross the disc's centre (a documented simplification of the harness's view).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from scenes.camera import CameraPose, CameraSpec, project
from scenes.geometry import diffuse, rot_from_to, scale, translate
from scenes.objects import euler_xyz_matrix
from scenes.spec import param

Vec3 = tuple[float, float, float]

#: The down-looking camera's untilted R_world_from_cv: optical axis -z, image right +x, image down -y.
NOMINAL_R_WORLD_FROM_CV = np.diag([1.0, -1.0, -1.0])
#: The scene-dict plug-in name of the retroreflective BSDF (registered by harness.render.retroreflector).
RETROREFLECTOR_PLUGIN = "retroreflector"
DOWNLOOK_SENSOR_KEY = "downlook_camera"
TARGET_KEYS = ("downlook_target", "downlook_marker", "downlook_backing")
ILLUMINATOR_KEY = "downlook_illuminator"


def lobe_albedo(retro_coefficient_sr: float, lobe_half_angle_deg: float, entrance_deg: float) -> float:
    """Share of the light arriving at ``entrance_deg`` that the lobe returns: R_A Omega / cos(entrance)."""
    omega_sr = 2 * math.pi * (1 - math.cos(math.radians(lobe_half_angle_deg)))
    return retro_coefficient_sr * omega_sr / math.cos(math.radians(entrance_deg))


@dataclass(frozen=True, kw_only=True)
class DownlookCameraSpec:
    """The down-looking sway camera on the trolley."""

    camera: CameraSpec = param(CameraSpec(), doc="intrinsics (scaled by render.resolution_scale)")
    offset_m: Vec3 = param((0.05, 0.0, -0.02), unit="m", range=(-2.0, 2.0),
                           doc="camera centre relative to the rope's suspension point (crane axes)")
    tilt_deg: Vec3 = param((0.0, 0.0, 0.0), unit="deg", range=(-30.0, 30.0),
                           doc="mount tilt about the camera's own x, y, z, in that order")


@dataclass(frozen=True, kw_only=True)
class RetroTargetSpec:
    """The retroreflective disc + marker disc on the hook block, and its dark backing plate."""

    radius_m: float = param(0.05, unit="m", gt=0.0, range=(None, 2.0), doc="main disc radius R")
    marker_radius_m: float = param(0.012, unit="m", gt=0.0, range=(None, 1.0), doc="marker disc radius")
    marker_offset_m: float = param(0.09, unit="m", gt=0.0, range=(None, 4.0),
                                   doc="marker centre from the main centre along the target's +x")
    retro_coefficient_cd_lx_m2: float = param(250.0, unit="cd lx^-1 m^-2", gt=0.0, range=(None, 5000.0),
                                              doc="coefficient of retroreflection R_A (road-sign sheeting)")
    lobe_half_angle_deg: float = param(1.5, unit="deg", gt=0.0, range=(None, 10.0),
                                       doc="observation angle up to which R_A holds (0 beyond)")
    max_entrance_deg: float = param(40.0, unit="deg", gt=0.0, range=(None, 80.0),
                                    doc="entrance angle beyond which the sheeting returns nothing")
    standoff_m: float = param(0.002, unit="m", gt=0.0, range=(None, 0.5), doc="target above the hook block's top")
    backing_gap_m: float = param(0.001, unit="m", gt=0.0, range=(None, 0.1), doc="backing plate behind the discs")
    backing_albedo: float = param(0.04, unit="1", range=(0.0, 1.0), doc="diffuse reflectance of the backing")

    def __post_init__(self):
        if not self.marker_radius_m < self.radius_m:
            raise ValueError(f"marker_radius_m {self.marker_radius_m} must be below radius_m {self.radius_m}")
        gap = self.marker_offset_m - self.marker_radius_m - self.radius_m
        if gap < 0.2 * self.radius_m:
            raise ValueError(f"the dark gap between disc and marker ({gap:.4f} m) must be at least "
                             f"0.2 radius_m ({0.2 * self.radius_m:.4f} m): the sensor separates them by it")
        albedo = lobe_albedo(self.retro_coefficient_cd_lx_m2, self.lobe_half_angle_deg, self.max_entrance_deg)
        if albedo > 1.0:
            raise ValueError(f"R_A {self.retro_coefficient_cd_lx_m2} cd/lx/m^2 over a {self.lobe_half_angle_deg} deg "
                             f"lobe returns {albedo:.3f} of the incident light at {self.max_entrance_deg} deg "
                             f"entrance (> 1): lower R_A, the lobe or max_entrance_deg")


@dataclass(frozen=True, kw_only=True)
class IlluminatorSpec:
    """The infrared lamp beside the lens, pulsed with the exposure (on for every frame's exposure)."""

    enabled: bool = param(True, doc="lamp on (false: the camera sees only ambient light in its band)")
    radiant_intensity_w_sr: float = param(1.0, unit="W/sr", gt=0.0, range=(None, 1000.0),
                                          doc="on-axis radiant intensity in the camera's band")
    beam_deg: float = param(20.0, unit="deg", gt=0.0, range=(None, 89.0), doc="half-angle of full intensity")
    cutoff_deg: float = param(30.0, unit="deg", gt=0.0, range=(None, 90.0), doc="half-angle where the beam ends")
    offset_m: Vec3 = param((0.01, 0.0, 0.0), unit="m", range=(-0.5, 0.5),
                           doc="lamp centre relative to the camera centre (crane axes)")

    def __post_init__(self):
        if not self.beam_deg < self.cutoff_deg:
            raise ValueError(f"beam_deg {self.beam_deg} must be below cutoff_deg {self.cutoff_deg}")


@dataclass(frozen=True, kw_only=True)
class NirReflectanceSpec:
    """Diffuse reflectance of the hall's materials in the camera's band; absent = their visible RGB
    reflectance. A textured material keeps its texture's relative pattern (grey) at the given mean."""

    floor: float | None = param(None, unit="1", range=(0.0, 1.0), doc="concrete floor")
    wall: float | None = param(None, unit="1", range=(0.0, 1.0), doc="painted walls")
    ceiling: float | None = param(None, unit="1", range=(0.0, 1.0), doc="ceiling")
    steel: float | None = param(None, unit="1", range=(0.0, 1.0), doc="painted crane steel")
    hook: float | None = param(None, unit="1", range=(0.0, 1.0), doc="hook block")
    payload: float | None = param(None, unit="1", range=(0.0, 1.0), doc="payload")


@dataclass(frozen=True, kw_only=True)
class DownlookSpec:
    """The two-axis sway rig (module docstring); ``enabled = false`` leaves the hall as it was."""

    enabled: bool = param(False, doc="build the down-looking camera, target and illuminator")
    camera: DownlookCameraSpec = param(DownlookCameraSpec(), doc="the down-looking camera")
    target: RetroTargetSpec = param(RetroTargetSpec(), doc="the retroreflective target")
    illuminator: IlluminatorSpec = param(IlluminatorSpec(), doc="the infrared illuminator")
    nir_reflectance: NirReflectanceSpec = param(NirReflectanceSpec(), doc="hall materials in the camera's band")
    ambient_in_band_w_per_lm: float = param(0.0, unit="W/lm", range=(0.0, 1.0),
                                            doc="band radiance per unit luminance of the hall's light that "
                                                "passes the camera's filter (white LEDs ~1e-6, daylight "
                                                "~5e-4 for a 50 nm band at 850 nm); 0 = dark in band")


def camera_pose(spec: DownlookSpec, pivot_m) -> CameraPose:
    """The down-looking camera's pose for the suspension point ``pivot_m``."""
    R = NOMINAL_R_WORLD_FROM_CV
    tx, ty, tz = spec.camera.tilt_deg
    if any(spec.camera.tilt_deg):
        R = R @ (euler_xyz_matrix((tx, 0, 0)) @ euler_xyz_matrix((0, ty, 0)) @ euler_xyz_matrix((0, 0, tz)))
    return CameraPose(np.asarray(pivot_m, float) + np.asarray(spec.camera.offset_m), R)


def target_frame(rope_dir) -> np.ndarray:
    """R_world_from_target: columns x, y (in the disc's plane) and the normal, up the rope."""
    return rot_from_to([0.0, 0.0, -1.0], rope_dir)


def target_centre_m(spec: DownlookSpec, pivot_m, rope_dir, rope_length_m: float) -> np.ndarray:
    """The main disc's centre: on the rope's axis, ``standoff_m`` above the hook block's top."""
    return np.asarray(pivot_m, float) + np.asarray(rope_dir, float) * (rope_length_m - spec.target.standoff_m)


def _disc(centre, R, radius_m: float) -> np.ndarray:
    M = translate(centre)
    M[:3, :3] = R
    return M @ scale([radius_m, radius_m, 1.0])


def target_transforms(spec: DownlookSpec, pivot_m, rope_dir, rope_length_m: float) -> dict[str, np.ndarray]:
    """``to_world`` of the main disc, the marker disc and the backing (Mitsuba unit disks)."""
    t = spec.target
    R = target_frame(rope_dir)
    c = target_centre_m(spec, pivot_m, rope_dir, rope_length_m)
    behind = -R[:, 2] * t.backing_gap_m
    return {"downlook_target": _disc(c, R, t.radius_m),
            "downlook_marker": _disc(c + R[:, 0] * t.marker_offset_m, R, t.marker_radius_m),
            "downlook_backing": _disc(c + behind + R[:, 0] * t.marker_offset_m / 2, R,
                                      t.marker_offset_m / 2 + t.radius_m + 2 * t.marker_radius_m)}


def retroreflector_bsdf(t: RetroTargetSpec) -> dict:
    return {"type": RETROREFLECTOR_PLUGIN, "coefficient": t.retro_coefficient_cd_lx_m2,
            "lobe_half_angle_deg": t.lobe_half_angle_deg, "max_entrance_deg": t.max_entrance_deg}


def target_shapes(spec: DownlookSpec, pivot_m, rope_dir, rope_length_m: float) -> dict:
    """The target's three Mitsuba ``disk`` shapes (the discs share one retroreflector BSDF)."""
    M = target_transforms(spec, pivot_m, rope_dir, rope_length_m)
    retro = {"type": "ref", "id": "mat_retroreflector"}
    return {"mat_retroreflector": retroreflector_bsdf(spec.target),
            "downlook_target": {"type": "disk", "to_world": M["downlook_target"], "bsdf": retro},
            "downlook_marker": {"type": "disk", "to_world": M["downlook_marker"], "bsdf": retro},
            "downlook_backing": {"type": "disk", "to_world": M["downlook_backing"],
                                 "bsdf": diffuse(spec.target.backing_albedo)}}


def illuminator_emitter(spec: DownlookSpec, camera: CameraPose) -> dict:
    """The illuminator as a Mitsuba ``spot`` [W/sr], aimed along the optical axis (grey in RGB)."""
    il = spec.illuminator
    p = np.asarray(camera.centre_m, float) + np.asarray(il.offset_m)
    M = np.eye(4)
    M[:3, :3] = camera.R_world_from_cv   # local +z = the optical axis
    M[:3, 3] = p
    value = il.radiant_intensity_w_sr if il.enabled else 0.0
    return {"type": "spot", "to_world": M, "cutoff_angle": il.cutoff_deg, "beam_width": il.beam_deg,
            "intensity": {"type": "rgb", "value": [value] * 3}}


def _angle_deg(a, b) -> float:
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _pattern_points(spec: DownlookSpec, pivot_m, rope_dir, length_m: float) -> np.ndarray:
    """The discs' outermost points along the target's in-plane axes."""
    t = spec.target
    R = target_frame(rope_dir)
    c = target_centre_m(spec, pivot_m, rope_dir, length_m)
    m = c + R[:, 0] * t.marker_offset_m
    return np.array([c + s * R[:, i] * t.radius_m for i in (0, 1) for s in (-1, 1)]
                    + [m + R[:, 0] * t.marker_radius_m])


def rig_problems(spec: DownlookSpec, pivot_m, poses: list[tuple[np.ndarray, float]]) -> list[str]:
    """Why the rig cannot see its target at some ``(rope_dir, rope_length_m)`` pose (empty: it can).

    The illuminator must lie inside the retro lobe seen from the target (else the target is black),
    its light must arrive within the sheeting's entrance angle and inside the beam's full-intensity
    core, and the whole pattern must be inside the image."""
    if not spec.enabled:
        return []
    cam = camera_pose(spec, pivot_m)
    lamp = cam.centre_m + np.asarray(spec.illuminator.offset_m)
    cs, t, il = spec.camera.camera, spec.target, spec.illuminator
    worst = {"obs": (0.0, None), "entr": (0.0, None), "beam": (0.0, None)}
    problems = []
    for d, length in poses:
        c = target_centre_m(spec, pivot_m, d, length)
        for key, value in (("obs", _angle_deg(lamp - c, cam.centre_m - c)), ("entr", _angle_deg(lamp - c, -d)),
                           ("beam", _angle_deg(c - lamp, cam.R_world_from_cv[:, 2]))):
            if value > worst[key][0]:
                worst[key] = (value, length)
        uv = project(cs, cam, _pattern_points(spec, pivot_m, d, length))
        if not np.all((uv >= 0) & (uv < [cs.width_px, cs.height_px])):
            problems.append(f"downlook.camera: the target leaves the {cs.width_px}x{cs.height_px} image at a rope "
                            f"length of {length:.3f} m and a sway of {_angle_deg(d, [0, 0, -1]):.2f} deg")
            break
    for key, limit, path, what in (("obs", t.lobe_half_angle_deg, "downlook.illuminator.offset_m", "observation angle"),
                                   ("entr", t.max_entrance_deg, "downlook.target.max_entrance_deg", "entrance angle"),
                                   ("beam", il.beam_deg, "downlook.illuminator.beam_deg", "angle off the beam axis")):
        value, length = worst[key]
        if value > limit:
            problems.append(f"{path}: the target sees the illuminator at an {what} of {value:.2f} deg (rope "
                            f"{length:.3f} m); it must stay within {limit} deg")
    return problems


def band_materials(spec: NirReflectanceSpec, scene: dict) -> dict:
    """The scene's hall materials (``mat_<name>``) replaced by their band reflectance where given."""
    out = dict(scene)
    for f in dataclasses.fields(spec):
        value = getattr(spec, f.name)
        key = f"mat_{f.name}"
        if value is None or key not in out:
            continue
        refl = out[key]["reflectance"]
        if refl.get("type") == "bitmap":
            grey = np.asarray(refl["data"], float).mean(axis=2, keepdims=True)
            data = np.clip(grey * (value / max(float(grey.mean()), 1e-12)), 0.0, 1.0)
            out[key] = diffuse({**refl, "data": np.repeat(data, 3, axis=2)})
        else:
            out[key] = diffuse(value)
    return out

