"""The down-looking sway camera's view: the hall in the illuminator's band, the retroreflective target
and the infrared lamp beside the lens (:mod:`scenes.downlook` describes the rig).

Band treatment (a documented simplification, the requirement asks for more): the render stays RGB and
the camera is monochrome, so the image it takes is the render's Rec. 709 luminance channel through
:class:`harness.camera.sensor.CameraSensor` with ``input_unit="W/(m2 sr)"``, its
``wavelength_nm`` (850) and ``quantum_efficiency`` in that band. Every value is a band radiance
[W m^-2 sr^-1]: the illuminator emits ``radiant_intensity_w_sr`` on every channel (grey); the
hall's lamps and daylight, rendered in photometric units, are scaled by
``downlook.ambient_in_band_w_per_lm`` (what passes the camera's filter per lumen), so 0 leaves a
hall lit by the illuminator alone. The hall materials' band reflectance is ``downlook.nir_reflectance``
where given (textures kept, grey), else their visible RGB reflectance; the target is grey.

One scene per renderer: the crane's moving shapes and the target move by parameter updates, so a
frame sequence compiles once (as :class:`harness.render.hall.HallRenderer`).
"""
from __future__ import annotations

import numpy as np

from harness import seeds
from harness.camera.sensor import CameraSensor, CameraSensorSpec, LensSpec
from harness.errors import RenderError
from harness.render import backend, integrators, retroreflector
from harness.render.adapter import ShapeMover, load_scene, render
from harness.render.luxmeter import apply_target_illuminance
from harness.render.sequence import crane_pose_at, plan
from scenes import downlook, haze, lighting
from scenes.camera import CameraSpec, mitsuba_sensor
from scenes.hall import moving_transforms, scene_dict
from scenes.rig import (
    CranePose,
    reference_pose,
    rope_direction,
    rope_length,
    rope_pivot,
)

#: Target plateau as a share of the range between black level and saturation (the design exposure).
PLATEAU_SHARE = 0.4
#: Longest exposure the design allows [s] (the lamp is pulsed with it; longer smears a swinging target).
MAX_EXPOSURE_S = 2e-3

#: Hall entries the down-looking view leaves out: the other cameras, and the rope (module docstring of
#: scenes.downlook: on a real block the falls run beside the reflector).
_DROPPED = ("stereo_camera", "sway_camera", "rope")


def camera_spec(scn) -> CameraSpec:
    cam = scn.downlook.camera.camera
    s = scn.render.resolution_scale
    return cam if s == 1.0 else cam.scaled(s)


def _scaled_rgb(entry, k: float):
    """``entry`` with every ``{"type": "rgb", "value": ...}`` inside it multiplied by ``k``."""
    if isinstance(entry, dict):
        if entry.get("type") == "rgb":
            return {**entry, "value": [float(v) * k for v in entry["value"]]}
        return {key: _scaled_rgb(v, k) for key, v in entry.items()}
    return entry


def _pose_parts(scn, pose: CranePose) -> tuple[np.ndarray, np.ndarray, float]:
    return rope_pivot(scn, pose), rope_direction(pose.sway_x_deg, pose.sway_y_deg), rope_length(scn, pose)


def downlook_scene_dict(scn, pose: CranePose, *, spp: int) -> dict:
    """The hall seen by the down-looking camera, in band radiance (module docstring)."""
    if not scn.downlook.enabled:
        raise RenderError("the scenario's downlook rig is off: set downlook.enabled = true")
    d = scene_dict(scn, pose)
    leak = scn.downlook.ambient_in_band_w_per_lm
    if leak > 0:
        # The lux meter solves the lamps' scale in the visible hall first; the band leak scales it after.
        d, _ = apply_target_illuminance(d, scn.lighting, seed=0)
    for key in lighting.emitter_keys(scn.lighting):
        if key in d:
            # Without a leak the hall's lights are dropped, not zeroed: the path tracer picks one
            # emitter per vertex uniformly, so dark ones would cost the illuminator its samples.
            if leak > 0:
                d[key] = _scaled_rgb(d[key], leak)
            else:
                del d[key]
    for key in _DROPPED:
        d.pop(key, None)
    d = downlook.band_materials(scn.downlook.nir_reflectance, d)
    pivot, rope_dir, length = _pose_parts(scn, pose)
    cam = downlook.camera_pose(scn.downlook, pivot)
    d[downlook.DOWNLOOK_SENSOR_KEY] = mitsuba_sensor(camera_spec(scn), cam, spp=spp)
    if haze.MEDIUM_ID in d:
        # The hall's haze hangs on its own cameras, dropped above: the rig's camera looks through it too.
        d[downlook.DOWNLOOK_SENSOR_KEY]["medium"] = haze.medium_ref()
    d.update(downlook.target_shapes(scn.downlook, pivot, rope_dir, length))
    n_hall = sum(key in d for key in lighting.emitter_keys(scn.lighting))
    if not scn.downlook.illuminator.enabled and n_hall:
        # A lamp that is off is left out: a dark emitter would still take its share of the picks.
        return d
    d[downlook.ILLUMINATOR_KEY] = downlook.illuminator_emitter(scn.downlook, cam)
    if n_hall:
        # Mitsuba picks an emitter per vertex in proportion to its sampling weight (1 each): the
        # lamp at the lens gets half the picks instead of 1 / (n + 1), though it lights the target.
        d[downlook.ILLUMINATOR_KEY]["sampling_weight"] = float(n_hall)
    return d


def direct_is_exact(scene, integrator_dict: dict) -> bool:
    """Whether Mitsuba's ``direct`` (one emitter sample, no BSDF sample) gives the very estimate of
    the scene's ``path`` at ``max_depth`` <= 2: every emitter is a delta light (the lamp at the lens,
    point and spot lamps leaking into the band, the sun; not the sky), so the BSDF-sampled ray that
    ``path`` traces at its last vertex never finds one; clear air (haze renders with ``volpath``)."""
    mi = backend.mitsuba()
    return (integrator_dict.get("type") == "path" and int(integrator_dict.get("max_depth", 2)) <= 2
            and all(mi.has_flag(e.flags(), mi.EmitterFlags.Delta) for e in scene.emitters()))


def _integrator(scene, integrator_dict: dict):
    """``direct`` where :func:`direct_is_exact`: two rays a sample instead of three, no shading of the
    third's hit (measured: the same means and noise to four digits, 0.41x the time at 16 spp on paper-lab by night, 0.54x on
    industrial-bay with its LEDs leaking in); else the hall's choice
    (:func:`harness.render.integrators.for_scene`: the scene's own for the retroreflector's
    non-diffuse BSDF)."""
    if direct_is_exact(scene, integrator_dict):
        return backend.mitsuba().load_dict({"type": "direct", "emitter_samples": 1, "bsdf_samples": 0})
    return integrators.for_scene(scene, integrator_dict)


class DownlookRenderer:
    """One loaded down-looking scene; the hook and target move with :meth:`set_crane_pose`."""

    def __init__(self, scn, pose: CranePose | None = None):
        mi = backend.mitsuba()
        retroreflector.register()
        self.scn = scn
        self.pose = pose or reference_pose(scn)
        d = downlook_scene_dict(scn, self.pose, spp=scn.render.spp)
        self.scene = load_scene(d)
        self.integrator = _integrator(self.scene, d.get("integrator", {}))
        self.params = mi.traverse(self.scene)
        self._mover = ShapeMover(d, self.params)

    def set_crane_pose(self, pose: CranePose) -> None:
        """Move the hook, payload and target to ``pose`` (the trolley and bridge must stay put: the
        camera and lamp are not moved)."""
        if (pose.trolley_x_m, pose.bridge_y_m) != (self.pose.trolley_x_m, self.pose.bridge_y_m):
            raise RenderError("DownlookRenderer moves the hook only; build a new one for another trolley position")
        moving = {k: v for k, v in moving_transforms(self.scn, pose).items() if k in ("hook", "payload")}
        moving.update(downlook.target_transforms(self.scn.downlook, *_pose_parts(self.scn, pose)))
        self._mover.move(moving)
        self.pose = pose

    def radiance(self, *, spp: int, seed: int) -> np.ndarray:
        """Band radiance (H, W, 3) float32 [W m^-2 sr^-1] of the down-looking camera."""
        return render(self.scene, spp=spp, seed=seed, sensor=0, integrator=self.integrator)


def target_truth(scn, pose: CranePose) -> dict:
    """What the 2-axis sensor should report for ``pose``: the sway, and the rope length in its
    convention (pivot to the target's centre)."""
    pivot, rope_dir, length = _pose_parts(scn, pose)
    c = downlook.target_centre_m(scn.downlook, pivot, rope_dir, length)
    return {"sway_x_deg": pose.sway_x_deg, "sway_y_deg": pose.sway_y_deg,
            "rope_length_m": float(np.linalg.norm(c - pivot)), "target_centre_m": c.tolist()}


def nir_camera_spec(scn, **overrides) -> CameraSensorSpec:
    """The rig's monochrome NIR camera matching its render size: 850 nm, QE 0.15 in that band, 12 bit
    with the full well at full scale; keys override. The same values as
    :func:`harness.experiment.downlook.downlook_camera_sensor_spec` (a test holds them equal), here
    because the render needs the exposure and render code must not import the sensors."""
    spec = camera_spec(scn)
    base = {"model": "downlook-nir", "width_px": spec.width_px, "height_px": spec.height_px,
            "pitch_um": spec.pixel_pitch_um, "bit_depth": 12, "wavelength_nm": 850.0, "quantum_efficiency": 0.15,
            "full_well_e": 20_000.0, "gain_dn_per_e": 4095 / 20_000.0,
            "lens": LensSpec(f_number=8.0, focal_length_mm=spec.focal_length_mm)}
    return CameraSensorSpec(**{**base, **overrides})


def design_exposure_s(scn, spec: CameraSensorSpec | None = None) -> float:
    """The exposure [s] that puts the target's plateau at :data:`PLATEAU_SHARE` of full scale at the
    scenario's rope length (:func:`nir_camera`), clipped to the camera's range and :data:`MAX_EXPOSURE_S`."""
    spec = spec or nir_camera_spec(scn)
    dl = scn.downlook
    pose = reference_pose(scn)
    pivot = rope_pivot(scn, pose)
    lamp = downlook.camera_pose(dl, pivot).centre_m + np.asarray(dl.illuminator.offset_m)
    target = downlook.target_centre_m(dl, pivot, rope_direction(pose.sway_x_deg, pose.sway_y_deg),
                                      rope_length(scn, pose))
    radiance = dl.target.retro_coefficient_cd_lx_m2 * dl.illuminator.radiant_intensity_w_sr / \
        float(np.sum((target - lamp) ** 2))
    cam = CameraSensor(spec)
    probe_s = 1e-6      # the camera's shortest: far below saturation, where the response is linear
    img = np.full((spec.height_px, spec.width_px), radiance, np.float64)
    cy, cx = spec.height_px // 2, spec.width_px // 2
    per_probe = float(cam.expected_dn(img, exposure_s=probe_s, input_unit="W/(m2 sr)")[cy, cx]
                      - cam.expected_dn(0 * img, exposure_s=probe_s, input_unit="W/(m2 sr)")[cy, cx])
    want = PLATEAU_SHARE * (spec.saturation_dn - spec.black_level_dn)
    t = probe_s * want / per_probe if per_probe > 0 else MAX_EXPOSURE_S
    lo, hi = 1e-6, MAX_EXPOSURE_S
    if spec.auto_exposure is not None:
        lo, hi = spec.auto_exposure.min_exposure_s, min(hi, spec.auto_exposure.max_exposure_s)
    return float(np.clip(t, lo, hi))


def nir_camera(scn) -> CameraSensor:
    """The rig's camera at the design exposure (:func:`design_exposure_s`): a design value like the
    sensor's calibration, known before rendering. The illuminator's on-axis irradiance at the target
    at the scenario's rope length, ``E = I / d^2``, returned as ``L = R_A E``
    (:mod:`scenes.downlook`), fills :data:`PLATEAU_SHARE` of the camera's range above its black level."""
    spec = nir_camera_spec(scn)
    return CameraSensor(nir_camera_spec(scn, exposure_s=design_exposure_s(scn, spec)))


def render_downlook_radiance(scn, *, exposure_s: float | None = None, progress=None) -> tuple[np.ndarray, dict]:
    """The scenario's sway sequence (free 2-axis sway, hoisting) in the down-looking camera's band:
    each frame the mean of ``timing.blur_samples`` sub-frame renders across an exposure of
    ``exposure_s`` (motion blur), ``render.spp`` split among them; truth at mid-exposure.

    Returns the band radiance (N, H, W, 3) float32 [W m^-2 sr^-1] (what the render cache stores;
    the camera model runs later) and the truth per frame: ``timestamp_s``, ``sway_x_deg``,
    ``sway_y_deg``, ``rope_length_m`` (pivot to the target's centre, :func:`target_truth`),
    ``hoist_rope_m`` (what the hoist encoder measures), ``exposure_s`` (default: the design
    exposure, :func:`nir_camera`). ``progress(n)`` is called after each frame.
    """
    exposure_s = nir_camera(scn).spec.exposure_s if exposure_s is None else exposure_s
    sched, sub, mid = plan(scn, exposure_s=exposure_s)
    n, n_sub = sched.subframe_times_s.shape
    spp_sub = max(1, scn.render.spp // n_sub)
    renderer = DownlookRenderer(scn, crane_pose_at(sub, (0, 0)))
    spec = camera_spec(scn)
    out = np.zeros((n, spec.height_px, spec.width_px, 3), np.float32)
    truth: dict = {k: [] for k in ("sway_x_deg", "sway_y_deg", "rope_length_m", "hoist_rope_m")}
    for i in range(n):
        acc = np.zeros(out.shape[1:], np.float64)
        for s in range(n_sub):
            renderer.set_crane_pose(crane_pose_at(sub, (i, s)))
            acc += renderer.radiance(spp=spp_sub, seed=seeds.render_seed(scn.seed, "downlook.sequence", i, s))
        out[i] = acc / n_sub
        pose = crane_pose_at(mid, i)
        t = target_truth(scn, pose)
        for k in ("sway_x_deg", "sway_y_deg", "rope_length_m"):
            truth[k].append(float(t[k]))
        truth["hoist_rope_m"].append(float(rope_length(scn, pose)))
        if progress is not None:
            progress(1)
    truth["timestamp_s"] = [float(v) for v in sched.timestamp_s]
    truth["exposure_s"] = float(exposure_s)
    return out, truth
