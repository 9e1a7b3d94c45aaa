"""The down-looking 2-axis rig in experiments: the sensor's calibration from the rig's design
values (and the lens' flat field from a flat-field frame, as at commissioning), the NIR camera,
frames at given poses and along the scenario's sway sequence."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from harness import seeds
from harness.camera.sensor import CameraSensor, CameraSensorSpec
from harness.render.downlook import (DownlookRenderer, camera_spec, nir_camera_spec, render_downlook_radiance,
                                     target_truth)
from scenes import downlook
from scenes.rig import reference_pose, rope_length, rope_pivot
from sensors.common import EncoderCounts, Frame
from sensors.sway import DownlookCalibration, TargetPattern, fit_flat_field

#: A flat-field frame's level: half of full scale above black.
FLAT_FIELD_SHARE = 0.5


def nominal_calibration(scn, *, black_level_dn: float = 0.0, flat_field: Frame | None = None) -> DownlookCalibration:
    """The 2-axis sensor's calibration from the rig's design values (no rest-frame fit); the hoist
    encoder as the scenario's, zero where the target's centre is at the pivot (rope length minus
    the target's standoff). With ``flat_field`` (:func:`flat_field_frame`) the lens' relative
    illumination is fitted from it (:func:`sensors.sway.fit_flat_field`)."""
    spec = camera_spec(scn)
    dl = scn.downlook
    pivot = rope_pivot(scn, reference_pose(scn))
    cam = downlook.camera_pose(dl, pivot)
    t = dl.target
    cal = DownlookCalibration(fx=spec.fx_px, fy=spec.fx_px, cx=spec.cx_px, cy=spec.cy_px,
                               width_px=spec.width_px, height_px=spec.height_px,
                               cam_to_trolley=tuple(map(tuple, cam.R_world_from_cv)),
                               pivot_m=tuple(float(v) for v in pivot - cam.centre_m),
                               pattern=TargetPattern(t.radius_m, t.marker_radius_m, t.marker_offset_m),
                               black_level_dn=black_level_dn,
                               hoist_m_per_count=scn.encoders.hoist_m_per_count,
                               hoist_zero_m=-t.standoff_m)
    if flat_field is None:
        return cal
    return replace(cal, flat_field_gain=fit_flat_field(flat_field, cal))


def flat_field_frame(camera: CameraSensor, *, seed: int) -> Frame:
    """What commissioning takes for the flat field: the camera looking at a uniform radiance (a lit
    diffuser over the lens), exposed to :data:`FLAT_FIELD_SHARE` of full scale at the image centre,
    through the camera model (its lens fall-off, shot and read noise, PRNU); no scene, no truth."""
    spec = camera.spec
    unit = np.ones((int(spec.height_px), int(spec.width_px)))
    h, w = unit.shape
    centre = camera.expected_dn(unit, input_unit="W/(m2 sr)")[h // 2, w // 2] - spec.black_level_dn
    level = FLAT_FIELD_SHARE * (spec.saturation_dn - spec.black_level_dn) / centre
    cap = camera.capture(level * unit, seed=seed, input_unit="W/(m2 sr)")
    return Frame(cap.image_dn, 0.0, bit_depth=cap.bit_depth)


def downlook_camera_sensor_spec(scn, **overrides) -> CameraSensorSpec:
    """The rig's monochrome NIR camera matching its render size (:func:`harness.render.downlook.nir_camera_spec`:
    850 nm, QE 0.15 in that band, 12 bit with the full well at full scale); keys override."""
    return nir_camera_spec(scn, **overrides)


def render_downlook_frames(scn, poses, camera: CameraSensor, *, spp: int, seed: int,
                           frame_period_s: float = 0.05) -> tuple[list[Frame], list[dict]]:
    """Render the down-looking camera at each crane pose, then :func:`capture_downlook_frames`."""
    renderer = DownlookRenderer(scn, poses[0])
    images = []
    for i, pose in enumerate(poses):
        renderer.set_crane_pose(pose)
        images.append(renderer.radiance(spp=spp, seed=seeds.render_seed(seed, "downlook.frame", i)))
    return capture_downlook_frames(scn, poses, images, camera, seed=seed, frame_period_s=frame_period_s)


def capture_downlook_frames(scn, poses, images, camera: CameraSensor, *, seed: int,
                            frame_period_s: float = 0.05) -> tuple[list[Frame], list[dict]]:
    """Frames (DN, through the EMVA model) of band-radiance renders at ``poses``, with the hoist
    count of the scenario's encoder and the truth (:func:`target_truth`)."""
    m_per_count = scn.encoders.hoist_m_per_count
    frames, truth = [], []
    for i, (pose, img) in enumerate(zip(poses, images, strict=True)):
        cap = camera.capture(img, seed=seeds.render_seed(seed, "downlook.noise", i), input_unit="W/(m2 sr)")
        counts = EncoderCounts(0, 0, round(rope_length(scn, pose) / m_per_count))
        frames.append(Frame(cap.image_dn, i * frame_period_s, bit_depth=cap.bit_depth, counts=counts))
        truth.append(target_truth(scn, pose))
    return frames, truth


def render_downlook_sequence(scn, camera: CameraSensor, *, seed: int) -> tuple[list[Frame], list[dict]]:
    """The scenario's sway sequence (free 2-axis sway, hoisting) seen by the down-looking camera:
    :func:`harness.render.downlook.render_downlook_radiance` (motion blur from sub-frames, truth at
    mid-exposure) at ``camera``'s exposure, then :func:`capture_sequence` with noise seeded from ``seed``."""
    radiance, truth = render_downlook_radiance(scn, exposure_s=camera.spec.exposure_s)
    frames = capture_sequence(scn, camera, radiance, truth, seed=seed)
    keys = ("sway_x_deg", "sway_y_deg", "rope_length_m")
    return frames, [{k: truth[k][i] for k in keys} for i in range(len(frames))]


def capture_sequence(scn, camera: CameraSensor, radiance: np.ndarray, truth: dict, *, seed: int) -> list[Frame]:
    """DN frames (EMVA 1288 model, noise seeded per frame from ``seed``) of a rendered down-looking
    sequence, with the hoist encoder's count of ``truth["hoist_rope_m"]`` and its timestamps."""
    m_per_count = scn.encoders.hoist_m_per_count
    frames = []
    for i, img in enumerate(radiance):
        cap = camera.capture(img, seed=seeds.render_seed(seed, "downlook.noise", i), input_unit="W/(m2 sr)")
        counts = EncoderCounts(0, 0, round(truth["hoist_rope_m"][i] / m_per_count))
        frames.append(Frame(cap.image_dn, float(truth["timestamp_s"][i]), bit_depth=cap.bit_depth, counts=counts))
    return frames
