"""The hall library: every preset loads, validates and is documented; camera models, marker targets,
tilted mounts and the stereo axis behave as documented; paper-lab keeps its values."""
from __future__ import annotations

import hashlib
import json
import re

import numpy as np
import pytest

from scenes import encoders
from scenes.camera import project
from scenes.feasibility import disparity_levels
from scenes.hall import object_names, scene_dict
from scenes.rig import camera_pose, marker_geometry, reference_pose, stereo_crane_poses
from scenes.scenario import PRESET_DIR, camera_model_names, load_preset, preset_names
from scenes.spec import to_dict

#: sha256 of paper-lab's resolved values (geometry, cameras, markers, lamps, stereo) as of the any-crane requirements,
#: with only the lux meter point moved: recomputed here from to_dict, so a changed value fails.
PAPER_LAB_VALUES = {"hall.size_m": [6.0, 10.0, 4.0], "crane.runway_height_m": 2.75, "stereo.baseline_m": 0.029924,
                    "stereo.min_mapping_depth_m": 1.1, "lighting.target_point_m": [2.2, 5.6, 0.0],
                    "stereo_camera.camera.width_px": 640, "markers.square_m": 0.027}


def _get(d: dict, key: str):
    for k in key.split("."):
        d = d[k]
    return d


@pytest.mark.parametrize("name", preset_names())
def test_preset_loads(name):
    assert load_preset(name).name == name


@pytest.mark.parametrize("name", ["industrial-bay", "coil-store"])
def test_hall_library_tables_are_documented(name):
    text = (PRESET_DIR / f"{name}.toml").read_text()
    # Every table of a preset opens with a comment saying where its numbers come from.
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if re.match(r"^\[[a-z_.]+\]$", line) and not any(line.startswith(p) for p in (
                "[stereo_camera.", "[sway_camera.", "[stereo_sensor.", "[sway_sensor", "[render]", "[objects.procedural.")):
            assert lines[i - 1].startswith("#"), f"{name}: {line} has no comment above it"


def test_industrial_bay_is_the_issues_hall():
    scn = load_preset("industrial-bay")
    assert scn.hall.size_m[:2] == (20.0, 40.0) and scn.crane.runway_height_m == 9.0
    cam = camera_pose(scn, "stereo_camera", reference_pose(scn))
    assert cam.centre_m[2] == pytest.approx(8.5)
    assert 0.1 <= scn.markers.square_m <= 0.2
    assert all(4.0 <= g.range_m <= 9.0 for g in marker_geometry(scn))
    assert scn.stereo_camera.camera.width_px == 1920 and scn.stereo_camera.camera.pixel_pitch_um == 5.86
    assert scn.lighting.target_illuminance_lux == 300.0 and scn.lighting.cct_k == 5000.0


def test_paper_lab_keeps_its_values_and_shapes():
    d = to_dict(load_preset("paper-lab"))
    for key, want in PAPER_LAB_VALUES.items():
        assert _get(d, key) == want, key
    names = object_names(load_preset("paper-lab"))
    assert not any(n.startswith("obj_") for n in names) and names[0] == "floor" and names[-1] == "payload"


def test_coil_store_is_industrial_bay_plus_goods():
    bay, store = to_dict(load_preset("industrial-bay")), to_dict(load_preset("coil-store"))
    assert {k for k in bay if bay[k] != store[k]} == {"name", "objects"}
    from scenes.placement import scene_objects
    kinds = {o.kind for o in scene_objects(load_preset("coil-store"))}
    assert kinds == {"container", "rack", "coil", "pallet", "box", "cylinder"}  # seeded + placed in view


def test_camera_model_sets_sensor_and_intrinsics_and_own_keys_win():
    assert {"xci-v3", "imx174-gs"} <= set(camera_model_names())
    scn = load_preset("paper-lab", overrides=["stereo_camera.model=imx174-gs"])
    cam = scn.stereo_camera.camera
    assert (cam.width_px, cam.height_px, cam.pixel_pitch_um, cam.focal_length_mm) == (1920, 1200, 5.86, 8.0)
    scn = load_preset("industrial-bay")  # model imx174-gs, its own 12 mm lens
    assert scn.stereo_camera.camera.focal_length_mm == 12.0
    from harness.experiment.spec import experiment_from_mapping
    exp = experiment_from_mapping({"preset": "industrial-bay"})
    assert exp.stereo_sensor.width_px == 1920 and exp.stereo_sensor.pitch_um == 5.86
    assert exp.stereo_sensor.bit_depth == 12 and exp.sway_sensor.model == "xci-v3-ccd"


def test_unknown_camera_model_lists_the_known():
    from scenes.errors import ScenarioError
    with pytest.raises(ScenarioError, match="stereo_camera.model: unknown camera model 'nope'; known models: imx174-gs"):
        load_preset("paper-lab", overrides=["stereo_camera.model=nope"])


def test_marker_targets_as_fractions_or_hall_positions_give_the_same_boards():
    base = load_preset("paper-lab")
    g0 = marker_geometry(base)
    fr = ", ".join(f"{{range_m = {m.range_m!r}, image_target_frac = [{m.image_target_px[0] / 640!r}, "
                   f"{m.image_target_px[1] / 480!r}]}}" for m in base.markers.markers)
    g1 = marker_geometry(load_preset("paper-lab", overrides=[f"markers.markers=[{fr}]"]))
    ct = ", ".join("{centre_m = [%r, %r, %r]}" % tuple(float(c) for c in g.centre_m) for g in g0)
    g2 = marker_geometry(load_preset("paper-lab", overrides=[f"markers.markers=[{ct}]"]))
    for a, b, c in zip(g0, g1, g2):
        assert np.abs(a.corners_m - b.corners_m).max() < 1e-12 and np.abs(a.corners_m - c.corners_m).max() < 1e-12
        assert abs(a.range_m - c.range_m) < 1e-12
    # Fractions hold when the camera changes: the board centre stays at the same share of the image.
    scn = load_preset("paper-lab", overrides=[f"markers.markers=[{fr}]", "stereo_camera.model=imx174-gs",
                                              "stereo.min_mapping_depth_m=1.0"])
    pose = camera_pose(scn, "stereo_camera", reference_pose(scn))
    uv = project(scn.stereo_camera.camera, pose, marker_geometry(scn)[0].centre_m)
    assert uv == pytest.approx([115.0 / 640 * 1920, 125.0 / 480 * 1200], abs=1e-9)


def test_tilted_mount_turns_the_camera_about_its_own_axes():
    scn = load_preset("industrial-bay", overrides=["stereo_camera.tilt_deg=[10.0, 0.0, 0.0]"])
    R0 = camera_pose(load_preset("industrial-bay"), "stereo_camera", reference_pose(scn)).R_world_from_cv
    R = camera_pose(scn, "stereo_camera", reference_pose(scn)).R_world_from_cv
    assert R[:, 0] == pytest.approx(R0[:, 0])                     # about image x: x stays
    assert np.degrees(np.arccos(R[:, 2] @ R0[:, 2])) == pytest.approx(10.0)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_stereo_along_the_bridge_moves_only_the_bridge():
    scn = load_preset("industrial-bay", overrides=["stereo.axis=bridge", "stereo_camera.image_down=[1.0, 0.0, 0.0]"])
    p1, p2 = stereo_crane_poses(scn)
    assert p1.trolley_x_m == p2.trolley_x_m and p2.bridge_y_m - p1.bridge_y_m == pytest.approx(0.25)


@pytest.mark.parametrize("axis", ["trolley", "bridge"])
def test_encoder_jitter_only_on_the_moving_axis(axis):
    """A standing drive's count is constant (the any-crane requirements: jitter on the standing bridge tilted the
    baseline by up to 6 deg); the moving axis jitters."""
    scn = load_preset("paper-lab", overrides=["encoders.count_noise_sigma=3.0"])
    rng = np.random.default_rng(5)
    got = [encoders.counts(3.0, 5.0, 1.0, spec=scn.encoders, rng=rng, moving=(axis,)) for _ in range(20)]
    still = "bridge" if axis == "trolley" else "trolley"
    assert len({c[still] for c in got}) == 1 and len({c["hoist"] for c in got}) == 1
    assert len({c[axis] for c in got}) > 3


def test_disparity_levels_follow_the_mapping_depth():
    assert disparity_levels(load_preset("paper-lab")) == 32          # the paper's 32 levels
    assert disparity_levels(load_preset("industrial-bay")) == 160    # ceil(2047.8 * 0.25 / 3.5 / 16) * 16


def test_paper_lab_scene_dict_is_unchanged():
    """The scene paper-lab renders is byte-identical to before the any-crane requirements (digest of the dict, with
    arrays by their bytes); only the lux meter's point, outside the dict, moved."""
    h = hashlib.sha256()

    def walk(d):
        if isinstance(d, dict):
            for k in sorted(d):
                h.update(repr(k).encode())
                walk(d[k])
        elif isinstance(d, np.ndarray):
            h.update(f"{d.dtype}{d.shape}".encode())
            h.update(np.ascontiguousarray(d).tobytes())
        elif isinstance(d, (list, tuple)):
            h.update(b"[")
            for v in d:
                walk(v)
            h.update(b"]")
        else:
            h.update(repr(d).encode())
    scn = load_preset("paper-lab")
    walk(scene_dict(scn, reference_pose(scn)))
    assert h.hexdigest()[:16] == "8fb478af2f62199e"
    assert json.dumps(object_names(scn))
