"""Rendering through a distorting lens (harness.render.distortion): edges bend as OpenCV's model says,
the calibration straightens them, and the truth sits at the distorted pixel centres."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from harness.experiment.calibration import stereo_calibration
from harness.render import distortion
from harness.render.adapter import load_scene
from harness.render.hall import HallRenderer
from scenes.camera import CameraPose, CameraSpec, project
from scenes.rig import camera_spec
from scenes.scenario import load_preset

#: Required: a rendered straight edge follows the model within 0.05 px (and straightens to it).
EDGE_TOL_PX = 0.05
#: The truth pass reprojects onto the distorted pixel centres (float32 rays: ~1e-4 px).
TRUTH_TOL_PX = 0.01
#: A barrel lens with tangential terms (OpenCV order k1, k2, p1, p2, k3).
DIST = [-0.3, 0.1, 0.004, -0.006, 0.0]
EDGE_Z_M = 1.5     # the occluder's edge, in front of the camera
EDGE_X = 0.2       # its normalized image x (where a pinhole would see it)
EDGE_SPP = 64
#: cv2 corners in a rendered image against the truth (test_truth's bound for the pinhole).
OPENCV_CORNER_TOL_PX = 0.15


def _lens_scenario(scale: float):
    return load_preset("paper-lab", overrides=[f"render.resolution_scale={scale}", "render.spp=4",
                                               f"stereo_camera.camera.distortion={DIST}"])


def _edge_scene():
    """A camera at the origin looking along +z (world = OpenCV camera frame): an emitting wall at
    z = 2 m (radiance 1) and a black sheet at z = 1.5 m covering x < EDGE_X * 1.5 m."""
    facing = np.diag([1.0, -1.0, -1.0, 1.0])          # rectangle normal +z -> -z (towards the camera)

    def rect(cx, sx, z):
        return np.diag([sx, 10.0, 1.0, 1.0]) @ facing + np.array([[0, 0, 0, cx], [0, 0, 0, 0], [0, 0, 0, z],
                                                                    [0, 0, 0, 0]])
    return load_scene({
        "type": "scene", "integrator": {"type": "path", "max_depth": 2},
        "wall": {"type": "rectangle", "to_world": rect(0.0, 10.0, 2.0),
                 "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 1.0}}},
        "sheet": {"type": "rectangle", "to_world": rect(EDGE_X * EDGE_Z_M - 5.0, 5.0, EDGE_Z_M),
                  "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}}},
    })


@pytest.fixture(scope="module")
def edge():
    """(spec, measured edge u per row (pixel-centre convention), the model's u per row)."""
    spec = camera_spec(_lens_scenario(0.25), "stereo_camera")
    pose = CameraPose(np.zeros(3), np.eye(3))
    img = distortion.render(_edge_scene(), None, spec, pose, spp=EDGE_SPP, seed=3)[..., 0]
    # Each pixel is its bright area share: the edge lies at W minus the row's bright sum.
    measured = spec.width_px - img.sum(axis=1)
    # The model: OpenCV projects the 3D edge line densely; interpolate its u at each row centre.
    y = np.linspace(-1.2, 1.2, 20001) * EDGE_Z_M
    line = np.column_stack([np.full_like(y, EDGE_X * EDGE_Z_M), y, np.full_like(y, EDGE_Z_M)])
    K = spec.K.copy()
    px, _ = cv2.projectPoints(line.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.array(DIST, float))
    px = px.reshape(-1, 2)
    rows = np.arange(spec.height_px) + 0.5
    return spec, measured, np.interp(rows, px[:, 1], px[:, 0]), img


def test_rendered_straight_edge_follows_the_distortion_model(edge):
    spec, measured, model, img = edge
    assert img.min() == 0.0 and img.max() == pytest.approx(1.0)
    assert np.abs(measured - model).max() < EDGE_TOL_PX
    # The lens moves and bends the edge by pixels (a pinhole's edge is the straight u = cx + fx * EDGE_X).
    assert np.abs(measured - (spec.cx_px + spec.fx_px * EDGE_X)).max() > 1.5
    assert np.ptp(model) > 0.5


def test_undistorting_with_the_calibration_straightens_the_edge(edge):
    spec, measured, _, _ = edge
    cal = stereo_calibration(_lens_scenario(0.25))
    assert cal.has_distortion and cal.dist_coeffs == tuple(DIST)
    rows = np.arange(spec.height_px) + 0.5
    pts = np.column_stack([measured, rows]) - 0.5        # OpenCV's array convention (cal.K)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    und = cv2.undistortPoints(pts.reshape(-1, 1, 2), cal.K, np.asarray(cal.dist_coeffs), None, cal.K,
                              criteria=crit).reshape(-1, 2) + 0.5
    # Straight, and where the pinhole would see it.
    assert np.abs(und[:, 0] - (spec.cx_px + spec.fx_px * EDGE_X)).max() < EDGE_TOL_PX
    assert np.ptp(measured) > 0.5


def test_passes_of_rows_join_without_a_seam(edge, monkeypatch):
    """A render split into passes of 7 rows: the first pass is the one-pass render's rows bit for bit,
    and the edge still holds across every pass boundary."""
    spec, _, model, one_pass = edge
    n = 64
    monkeypatch.setattr(distortion, "MAX_SAMPLES_PER_PASS", 7 * spec.width_px * n)
    img = distortion.render(_edge_scene(), None, spec, CameraPose(np.zeros(3), np.eye(3)), spp=n, seed=3)[..., 0]
    assert np.array_equal(img[:7], one_pass[:7])
    assert np.abs(spec.width_px - img.sum(axis=1) - model).max() < EDGE_TOL_PX


@pytest.fixture(scope="module")
def lens_renderer():
    scn = _lens_scenario(0.1)
    return scn, HallRenderer(scn)


def test_truth_lies_at_the_distorted_pixel_centres(lens_renderer):
    scn, r = lens_renderer
    spec = camera_spec(scn, "stereo_camera")
    pos, oid = r.truth("stereo_camera")
    hit = oid > 0
    assert hit.mean() > 0.99
    R, t = r.camera_pose("stereo_camera").Rt()
    K = spec.K.copy()
    px, _ = cv2.projectPoints(pos[hit].reshape(-1, 1, 3), cv2.Rodrigues(R)[0], t, K,
                              np.asarray(spec.distortion, float))
    v, u = np.nonzero(hit)
    err = np.abs(px.reshape(-1, 2) - np.column_stack([u + 0.5, v + 0.5]))
    assert err.max() < TRUTH_TOL_PX
    # The pinhole projection of the same points is pixels away from those centres.
    pin, _ = cv2.projectPoints(pos[hit].reshape(-1, 1, 3), cv2.Rodrigues(R)[0], t, K, None)
    assert np.abs(pin.reshape(-1, 2) - np.column_stack([u + 0.5, v + 0.5])).max() > 1.0


def test_ray_generator_agrees_with_mitsubas_pinhole_at_zero_distortion(lens_renderer):
    """With the coefficients zeroed, our rays are the perspective sensor's: same truth, same light."""
    scn, r = lens_renderer
    spec = camera_spec(scn, "sway_camera")       # a pinhole camera of the same renderer
    assert not spec.has_distortion
    pose = r.camera_pose("sway_camera")
    pos_ref, oid_ref = r.truth("sway_camera")
    pos, rid = distortion.truth(r.scene, spec, pose)
    assert np.array_equal(r._object_ids(rid), oid_ref)
    hit = oid_ref > 0
    assert np.abs(pos[hit] - pos_ref[hit]).max() < 1e-4
    ours = distortion.render(r.scene, r.integrator, spec, pose, spp=64, seed=5)
    ref = r.radiance("sway_camera", spp=64, seed=5)
    assert ours.mean() == pytest.approx(ref.mean(), rel=0.02)


@pytest.mark.slow  # full resolution, 64 spp
def test_opencv_finds_the_distorted_render_corners_where_truth_says():
    """The paper-lab markers through a barrel lens: cv2 corners in the rendered image against the
    truth's distorted corner pixels, under the one quiet downlight of test_truth's pinhole check
    (which reaches 0.08-0.12 px there; measured here through the lens: 0.08-0.12 px too)."""
    import dataclasses

    from harness.render.truth import marker_truth
    from scenes.lighting import LightingSpec, Luminaire
    from scenes.rig import marker_geometry
    scn = load_preset("paper-lab", overrides=[f"stereo_camera.camera.distortion={DIST}"])
    lamp = Luminaire(kind="spot", position_m=(3.0, 5.9, 3.9), intensity_cd=2500.0, cutoff_deg=75.0, beam_deg=55.0)
    scn = dataclasses.replace(scn, lighting=LightingSpec(lamps=(lamp,)),
                              render=dataclasses.replace(scn.render, max_depth=2))
    r = HallRenderer(scn)
    img = r.radiance("stereo_camera", spp=64, seed=3).mean(axis=2)
    img8 = np.clip(img / np.percentile(img, 99.5) * 230, 0, 255).astype(np.uint8)
    spec = camera_spec(scn, "stereo_camera")
    pinhole = CameraSpec(spec.focal_length_mm, spec.pixel_pitch_um, spec.width_px, spec.height_px)
    nx, ny = scn.markers.squares
    moved = []
    for m in marker_truth(marker_geometry(scn), spec, r.camera_pose("stereo_camera")):
        truth = np.array(m["corners_px"])
        (u0, v0), (u1, v1) = np.maximum(truth.min(0) - 40, 0).astype(int), (truth.max(0) + 40).astype(int)
        crop = img8[v0:v1, u0:u1]
        ok, corners = cv2.findChessboardCorners(crop, (nx - 1, ny - 1))
        assert ok, f"marker {m['id']} not found"
        corners = cv2.cornerSubPix(crop, corners, (5, 5), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4))
        found = corners.reshape(-1, 2) + [u0 + 0.5, v0 + 0.5]
        err = np.linalg.norm(found[:, None, :] - truth[None, :, :], axis=2).min(axis=1)
        assert err.max() < OPENCV_CORNER_TOL_PX, (m["id"], err.max())
        # where a pinhole would put the same corners (the outer boards: pixels away)
        pin = project(pinhole, r.camera_pose("stereo_camera"), marker_geometry(scn)[m["id"] - 1].corners_m)
        moved.append(np.linalg.norm(found[:, None, :] - pin[None, :, :], axis=2).min(axis=1).max())
    assert max(moved) > 1.0   # the lens really is in the image


#: The refined stereo module through the barrel lens, paper-lab seeds 0 and 1 (measured: RMS 0.23 %,
#: max 0.46 %; pinhole 0.064 % / 0.13 %). Before the column fit's step was carried into the rectified
#: frame the lens read 2.3 % RMS, 3.4 % max: the square's size was taken on the distorted grid.
LENS_MARKER_MAX_ERROR_PCT = 0.6


@pytest.mark.slow  # full-resolution pair
def test_stereo_module_ranges_markers_through_the_lens():
    from harness.experiment.pipeline import evaluate_stereo
    from harness.experiment.spec import experiment_from_mapping
    from harness.render.capture import capture_stereo
    from harness.render.renders import stereo_renders
    exp = experiment_from_mapping({"preset": "paper-lab"}, overrides=[
        "render.spp=16", "seed=1", "stereo_camera.camera.distortion=[-0.25, 0.08, 0.001, -0.0015, 0.0]"])
    r = HallRenderer(exp.scenario)
    cap = capture_stereo(exp.scenario, r, exposure_s=exp.stereo_sensor.exposure_s)
    out = evaluate_stereo(exp, stereo_renders(exp, r, cap))
    errs = [abs(m["error_pct"]) for m in out.details["markers"] if "error_pct" in m]
    assert len(errs) == len(exp.scenario.markers.markers)
    assert max(errs) < LENS_MARKER_MAX_ERROR_PCT


def test_render_dataset_states_the_lens(tmp_path):
    """``craneval render``'s truth.json gives the coefficients the images were rendered with (it
    used to state zeros whatever the lens)."""
    import json

    from harness.cli.main import main
    out = tmp_path / "ds"
    assert main(["render", "scenes/presets/paper-lab.toml", "--out", str(out), "-s", "render.resolution_scale=0.1",
                 "-s", "render.spp=1", "-s", f"stereo_camera.camera.distortion={DIST}"]) == 0
    truth = json.loads((out / "stereo/truth.json").read_text())
    assert truth["intrinsics"]["dist_coeffs"] == DIST
