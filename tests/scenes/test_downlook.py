"""The down-looking 2-axis rig's section: validation, defaults that leave the hall alone, geometry."""
from __future__ import annotations

import math

import numpy as np
import pytest

from scenes import downlook
from scenes.errors import ScenarioError
from scenes.hall import scene_dict
from scenes.rig import reference_pose, rope_direction, rope_pivot
from scenes.scenario import load_preset

ON = ["downlook.enabled=true"]


def test_the_rig_is_off_by_default_and_leaves_the_hall_scene_unchanged(paper_lab):
    """The hall's scene dict (what the stereo and side sway cameras render) is the same with the
    rig on: the rig renders in its own scene (harness.render.downlook)."""
    assert paper_lab.downlook.enabled is False
    on = load_preset("paper-lab", overrides=ON)
    a, b = scene_dict(paper_lab, reference_pose(paper_lab)), scene_dict(on, reference_pose(on))
    assert list(a) == list(b)
    assert repr(a) == repr(b)


def test_unknown_and_out_of_range_keys_are_all_reported():
    with pytest.raises(ScenarioError) as exc:
        load_preset("paper-lab", overrides=["downlook.camera.bogus=1", "downlook.illuminator.beam_deg=-1",
                                            "downlook.target.colour=2"])
    text = str(exc.value)
    assert "downlook.camera.bogus: unknown key" in text and "offset_m" in text
    assert "downlook.illuminator.beam_deg" in text
    assert "downlook.target.colour: unknown key" in text


@pytest.mark.parametrize("override, words", [
    ("downlook.target.retro_coefficient_cd_lx_m2=2000", "returns"),      # more light out than in
    ("downlook.target.marker_offset_m=0.07", "dark gap"),
    ("downlook.illuminator.cutoff_deg=10", "beam_deg"),
])
def test_physically_impossible_targets_and_lamps_are_errors(override, words):
    with pytest.raises(ScenarioError, match=words):
        load_preset("paper-lab", overrides=[*ON, override])


def test_lobe_albedo_is_the_integral_of_the_lobe():
    """R_A Omega / cos(entrance): Omega = 2 pi (1 - cos a) (the cone's solid angle)."""
    assert downlook.lobe_albedo(100.0, 2.0, 0.0) == pytest.approx(100 * 2 * math.pi * (1 - math.cos(math.radians(2))))
    assert downlook.lobe_albedo(100.0, 2.0, 60.0) == pytest.approx(2 * downlook.lobe_albedo(100.0, 2.0, 0.0))


def test_camera_looks_down_from_the_suspension_point(paper_lab):
    scn = load_preset("paper-lab", overrides=[*ON, "downlook.camera.offset_m=[0.1, -0.05, -0.02]"])
    pivot = rope_pivot(scn, reference_pose(scn))
    cam = downlook.camera_pose(scn.downlook, pivot)
    np.testing.assert_allclose(cam.centre_m, pivot + [0.1, -0.05, -0.02])
    np.testing.assert_allclose(cam.R_world_from_cv, np.diag([1.0, -1.0, -1.0]))
    tilted = downlook.camera_pose(load_preset("paper-lab", overrides=[*ON, "downlook.camera.tilt_deg=[2, 0, 0]"]).downlook,
                                  pivot)
    # a tilt about the image x turns the optical axis by exactly that angle
    assert math.degrees(math.acos(-tilted.R_world_from_cv[2, 2])) == pytest.approx(2.0)


@pytest.mark.parametrize("sx, sy", [(0.0, 0.0), (7.0, -4.0)])
def test_target_sits_on_the_rope_axis_facing_up_it(paper_lab, sx, sy):
    scn = load_preset("paper-lab", overrides=ON)
    t = scn.downlook.target
    pivot = rope_pivot(scn, reference_pose(scn))
    d = rope_direction(sx, sy)
    M = downlook.target_transforms(scn.downlook, pivot, d, 1.0)
    c = M["downlook_target"][:3, 3]
    np.testing.assert_allclose(c, pivot + d * (1.0 - t.standoff_m))
    normal = M["downlook_target"][:3, 2]
    np.testing.assert_allclose(normal, -d, atol=1e-12)                     # faces the pivot
    np.testing.assert_allclose(np.linalg.norm(M["downlook_target"][:3, 0]), t.radius_m)
    m = M["downlook_marker"][:3, 3] - c
    assert np.linalg.norm(m) == pytest.approx(t.marker_offset_m)
    assert abs(m @ d) < 1e-12                                              # in the disc's plane
    if sx == sy == 0.0:
        np.testing.assert_allclose(m / t.marker_offset_m, [1.0, 0.0, 0.0], atol=1e-12)  # target +x = world +x


def test_illuminator_is_a_spot_beside_the_lens_along_the_optical_axis(paper_lab):
    scn = load_preset("paper-lab", overrides=ON)
    cam = downlook.camera_pose(scn.downlook, rope_pivot(scn, reference_pose(scn)))
    em = downlook.illuminator_emitter(scn.downlook, cam)
    np.testing.assert_allclose(em["to_world"][:3, 3], cam.centre_m + np.asarray(scn.downlook.illuminator.offset_m))
    np.testing.assert_allclose(em["to_world"][:3, 2], [0.0, 0.0, -1.0])
    assert em["intensity"]["value"] == [1.0] * 3
    off = load_preset("paper-lab", overrides=[*ON, "downlook.illuminator.enabled=false"])
    assert downlook.illuminator_emitter(off.downlook, cam)["intensity"]["value"] == [0.0] * 3


@pytest.mark.parametrize("overrides, words", [
    # 5 cm beside the lens at 1 m: 2.9 deg observation angle, beyond the 1.5 deg lobe (a black target)
    (["downlook.illuminator.offset_m=[0.05, 0, 0]"], r"observation angle of 2\.\d\d deg"),
    # a 25 deg sway takes the target out of the 33 deg-wide view and the lamp's 20 deg core
    (["sway_sequence.initial_sway_x_deg=25"], "leaves the 640x480 image"),
    (["sway_sequence.initial_sway_x_deg=25"], "off the beam axis"),
])
def test_a_rig_that_cannot_see_its_target_is_infeasible(overrides, words):
    with pytest.raises(ScenarioError, match=words):
        load_preset("paper-lab", overrides=[*ON, *overrides])


def test_the_default_rig_sees_its_target_over_an_8_deg_sway_at_the_paper_lab_1_m_rope():
    load_preset("paper-lab", overrides=[*ON, "sway_sequence.initial_sway_x_deg=8"])


def test_band_reflectance_replaces_the_visible_one_keeping_the_texture(paper_lab):
    scn = load_preset("paper-lab", overrides=[*ON, "downlook.nir_reflectance.floor=0.5",
                                              "downlook.nir_reflectance.hook=0.2"])
    d = scene_dict(scn, reference_pose(scn))
    out = downlook.band_materials(scn.downlook.nir_reflectance, d)
    floor = out["mat_floor"]["reflectance"]["data"]
    assert floor.mean() == pytest.approx(0.5, rel=1e-6)
    np.testing.assert_allclose(floor[..., 0], floor[..., 2])                # grey in the band
    vis = np.asarray(d["mat_floor"]["reflectance"]["data"]).mean(axis=2)
    np.testing.assert_allclose(floor[..., 0] / 0.5, vis / vis.mean(), rtol=1e-6)  # same pattern
    assert out["mat_hook"]["reflectance"]["value"] == [0.2] * 3
    assert out["mat_wall"] is d["mat_wall"]                                 # not given: visible
