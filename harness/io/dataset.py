"""The on-disk layout of a rendered scenario, written atomically, with a manifest of every file.

::

    DIR/manifest.json            every file below with its meaning, channels and units
    DIR/scenario.json            the resolved, validated scenario (preset + overrides)
    DIR/objects.json             object-id table: id -> shape name (0 = nothing hit)
    DIR/stereo/view{0,1}.exr     linear radiance, channels R,G,B (renderer scale: Y = cd/m^2)
    DIR/stereo/view{0,1}_truth.exr   depth_z_m, range_m, object_id at pixel centres
    DIR/stereo/pair_truth.exr    disparity_px, vertical_disparity_px, visible_both (first view's grid)
    DIR/stereo/truth.json        poses, encoder counts, timestamps, rotation, intrinsics, marker truth
    DIR/sway/frame_0000.exr      linear radiance of the sway camera
    DIR/sway/frame_0000_truth.exr    depth_z_m, range_m, object_id
    DIR/sway/truth.json          rope truth per frame: sway angles, rope line in the image

The directory appears only when complete (built under a temporary name and renamed).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.errors import DatasetError
from harness.io.atomic import atomic_directory, write_json
from harness.io.exr import write_exr
from harness.render import backend
from harness.render.capture import StereoCapture, SwayCapture
from harness.render.truth import OCCLUSION_ABS_M, OCCLUSION_REL
from scenes.hall import hall_box_m, object_table
from scenes.plume import view_visibility_m
from scenes.rig import camera_spec
from scenes.scenario import Scenario
from scenes.spec import to_dict

FORMAT_VERSION = 1

_TRUTH_CHANNELS = {
    "depth_z_m": "z-depth along the optical axis to the surface at the pixel centre [m]; NaN = nothing hit",
    "range_m": "Euclidean distance from the camera centre to that surface point [m]; NaN = nothing hit",
    "object_id": "id of the shape seen at the pixel centre (objects.json), 0 = nothing hit [integer]",
}
#: Stereo views in haze add this channel (scenes.plume.view_visibility_m).
_VISIBILITY_CHANNEL = {"visibility_m": "meteorological visibility along the pixel's ray, ln(1/eps) L / tau for its "
                                       "length L and optical depth tau to the surface seen [m]; NaN = nothing hit"}


def _truth_channels(v) -> dict:
    return {"depth_z_m": v.depth_z_m, "range_m": v.range_m, "object_id": v.object_id.astype(np.float32)}


def _pose_json(p) -> dict:
    R, t = p.Rt()
    return {"centre_m": np.asarray(p.centre_m).tolist(), "R_world_from_cv": p.R_world_from_cv.tolist(),
            "R_cv_from_world": R.tolist(), "t_cv_m": t.tolist()}


def camera_images(exp, stereo: StereoCapture, sway: SwayCapture) -> dict[str, tuple[np.ndarray, int]]:
    """What the cameras deliver (integer DN, with bit depth) for the rendered views, by file name."""
    from harness import seeds
    from harness.camera.sensor import CameraSensor
    from harness.experiment.pipeline import sense
    from harness.experiment.spec import camera_sensor_spec
    s_cam, w_cam = CameraSensor(camera_sensor_spec(exp, "stereo")), CameraSensor(camera_sensor_spec(exp, "sway"))
    out = {f"stereo/view{k}_dn.png": (sense(s_cam, rad, seed=seeds.render_seed(exp.scenario.seed, "stereo.noise", k)),
                                      exp.stereo_sensor.bit_depth) for k, rad in enumerate(stereo.radiance)}
    out.update({f"sway/frame_{k:04d}_dn.png": (sense(w_cam, rad, seed=seeds.render_seed(exp.scenario.seed, "sway.noise", k)),
                                               exp.sway_sensor.bit_depth) for k, rad in enumerate(sway.radiance)})
    return out


def write_dataset(out_dir: str | Path, scn: Scenario, stereo: StereoCapture, sway: SwayCapture,
                  object_names: list[str], *, overwrite: bool = False,
                  camera_images: dict[str, tuple[np.ndarray, int]] | None = None,
                  integrator: str | None = None) -> Path:
    """Write the dataset layout (README, "Dataset layout") atomically; returns ``out_dir``.

    Longer than 80 lines for a reason: it is flat, one block per file written, each beside the
    meaning the manifest gives it, so that a file and its documentation cannot drift apart."""
    out_dir = Path(out_dir)
    files: dict[str, dict] = {}
    with atomic_directory(out_dir, overwrite=overwrite) as tmp:
        (tmp / "stereo").mkdir()
        (tmp / "sway").mkdir()
        write_json(tmp / "scenario.json", to_dict(scn))
        files["scenario.json"] = {"meaning": "the resolved scenario (preset merged with overrides)"}
        write_json(tmp / "objects.json", {str(i + 1): n for i, n in enumerate(object_names)})
        files["objects.json"] = {"meaning": "object id -> shape name; 0 = nothing hit"}
        write_json(tmp / "scene_objects.json", object_table(scn, object_names))
        files["scene_objects.json"] = {"meaning": "the obstacles ([objects]): name, kind, scenario key path, sizes, "
                                                  "and the object ids (objects.json) of their shapes"}
        rad_meaning = ("linear RGB radiance rendered by Mitsuba, renderer photometric scale: the Y of RGB is "
                       "luminance in cd/m^2")
        for k in range(2):
            write_exr(tmp / f"stereo/view{k}.exr", {"RGB": stereo.radiance[k]})
            files[f"stereo/view{k}.exr"] = {"meaning": f"stereo view {k} ({'first' if k == 0 else 'second'} "
                                            f"snapshot), {rad_meaning}", "channels": {"R,G,B": "cd/m^2 scale"}}
            channels, meanings = _truth_channels(stereo.views[k]), dict(_TRUTH_CHANNELS)
            if scn.haze.enabled:
                channels["visibility_m"] = view_visibility_m(scn.haze, hall_box_m(scn), stereo.poses[k].centre_m, np.where(
                    stereo.views[k].object_id[..., None] > 0, stereo.views[k].position_m, np.nan)).astype(np.float32)
                meanings.update(_VISIBILITY_CHANNEL)
            write_exr(tmp / f"stereo/view{k}_truth.exr", channels)
            files[f"stereo/view{k}_truth.exr"] = {"meaning": f"exact truth of stereo view {k}, sampled at pixel "
                                                  "centres (i + 0.5)", "channels": meanings}
        write_exr(tmp / "stereo/pair_truth.exr", {"disparity_px": stereo.disparity_px,
                                                   "vertical_disparity_px": stereo.vertical_disparity_px,
                                                   "visible_both": stereo.visible_both.astype(np.float32)})
        files["stereo/pair_truth.exr"] = {
            "meaning": "truth of the pair on the first view's pixel grid, from the true poses",
            "channels": {
                "disparity_px": "u1 - u2 of the surface point at the first view's pixel centre projected into the "
                                "second view [px]; = fx*B/Z for a pure translation B; NaN = nothing hit",
                "vertical_disparity_px": "v1 - v2 of the same point [px] (non-zero only with rotation)",
                "visible_both": f"1 where the point is inside the second image and not occluded there (z-depth "
                                f"agrees within max({OCCLUSION_ABS_M} m, {OCCLUSION_REL} Z)), else 0",
            }}
        spec = camera_spec(scn, "stereo_camera")
        write_json(tmp / "stereo/truth.json", {
            "intrinsics": {"K": spec.K.tolist(), "width_px": spec.width_px, "height_px": spec.height_px,
                           "fx_px": spec.fx_px, "pixel_pitch_um": spec.pixel_pitch_um,
                           "focal_length_mm": spec.focal_length_mm, "dist_coeffs": list(spec.distortion)},
            "poses": [_pose_json(p) for p in stereo.poses],
            "trolley_x_m": [p.trolley_x_m for p in stereo.crane_poses],
            "bridge_y_m": [p.bridge_y_m for p in stereo.crane_poses],
            "true_baseline_m": float(np.linalg.norm(stereo.poses[1].centre_m - stereo.poses[0].centre_m)),
            "rotation_rad": stereo.rotation_rad.tolist(),
            "encoder_counts": stereo.counts,
            "timestamps_s": stereo.timestamps_s,
            "render_seeds": stereo.render_seeds,
            "markers": stereo.markers,
        })
        files["stereo/truth.json"] = {"meaning": "poses (OpenCV x_cv = R X + t), encoder counts as the crane "
                                      "reports them, second-shot rotation [rad, camera frame], markers per view: "
                                      "range to the board centre [m], z-depth [m], corners in the camera frame [m] "
                                      "and in pixels (pixel centres at i + 0.5)"}
        for k, rad in enumerate(sway.radiance):
            write_exr(tmp / f"sway/frame_{k:04d}.exr", {"RGB": rad})
            files[f"sway/frame_{k:04d}.exr"] = {"meaning": f"sway camera frame {k}, {rad_meaning}"}
            write_exr(tmp / f"sway/frame_{k:04d}_truth.exr", _truth_channels(sway.views[k]))
            files[f"sway/frame_{k:04d}_truth.exr"] = {"meaning": f"exact truth of sway frame {k}",
                                                      "channels": _TRUTH_CHANNELS}
        write_json(tmp / "sway/truth.json", {"timestamps_s": sway.timestamps_s, "rope": sway.rope,
                                             "render_seeds": sway.render_seeds})
        files["sway/truth.json"] = {"meaning": "per frame: sway_x_deg (rope projected on the x-z plane from "
                                    "vertical, + toward +x), sway_y_deg, rope line in the image (pivot_px, "
                                    "end_px, image_angle_deg from the image vertical)"}
        for name, (dn, bits) in (camera_images or {}).items():
            import cv2
            ok, buf = cv2.imencode(".png", dn if dn.ndim == 2 else dn[..., ::-1])
            if not ok:
                raise DatasetError(f"cannot encode {name}")
            (tmp / name).write_bytes(buf.tobytes())
            files[name] = {"meaning": f"the image the camera delivers: integer DN, {bits}-bit ADC "
                           f"({'8-bit' if dn.dtype == np.uint8 else '16-bit'} PNG container), EMVA 1288 model "
                           "with the seeded noise of this render"}
        write_json(tmp / "manifest.json", {
            "format_version": FORMAT_VERSION,
            "scenario": scn.name,
            "seed": scn.seed,
            "backend": backend.info_dict(),
            "integrator": integrator,
            "conventions": {"world": "crane frame: x trolley travel, y bridge travel, z up, metres",
                            "camera": "OpenCV: x right, y down, z forward; pixel i spans [i, i+1)"},
            "files": files,
        })
    return out_dir
