"""Scenario validation: every problem reported at once, with key paths; nothing built on error."""
from __future__ import annotations

import pytest

from scenes.errors import ScenarioError
from scenes.scenario import (
    load_preset,
    load_scenario,
    parse_override,
    scenario_from_mapping,
)


def test_preset_loads_with_paper_values():
    """Values from the paper (shared/notes/paper.md): 640x480, 7.4 um, f = 8 mm, K = 32.35 px m."""
    s = load_preset("paper-lab")
    cam = s.stereo_camera.camera
    assert (cam.width_px, cam.height_px) == (640, 480)
    assert cam.fx_px == pytest.approx(1081.081, abs=1e-3)
    assert s.stereo.baseline_m * cam.fx_px == pytest.approx(32.35, abs=0.01)
    assert [m.range_m for m in s.markers.markers] == [2.456, 2.209, 1.953, 1.713, 1.453, 1.267]
    assert s.markers.square_m == 0.027
    assert s.encoders.trolley_m_per_count == 3.14e-4


def test_every_problem_is_reported_at_once():
    bad = {"preset": "paper-lab", "render": {"spp": -1, "bogus": 2}, "hall": {"size_m": [1, 2]},
           "crane": {"trolley_x_m": "a"}, "markers": {"markers": [{"range_m": -1, "image_target_px": [1, 2]}]},
           "unknown_section": {}}
    with pytest.raises(ScenarioError) as e:
        scenario_from_mapping(bad)
    paths = [p.split(":")[0] for p in e.value.problems]
    assert sorted(paths) == sorted(["unknown_section", "hall.size_m", "crane.trolley_x_m",
                                    "markers.markers[0].range_m", "render.bogus", "render.spp"])
    msg = str(e.value)
    assert "known keys of render: max_depth, resolution_scale, spp" in msg
    assert "expected >= 1" in msg


def test_unknown_key_suggests_the_close_one():
    with pytest.raises(ScenarioError, match=r"render.sp: unknown key \(did you mean 'spp'\?\)"):
        scenario_from_mapping({"preset": "paper-lab", "render": {"sp": 3}})


def test_wrong_type_bool_is_not_a_number():
    with pytest.raises(ScenarioError, match="render.spp: got bool True; expected an integer"):
        scenario_from_mapping({"preset": "paper-lab", "render": {"spp": True}})


def test_cross_field_check_names_the_field():
    with pytest.raises(ScenarioError, match="principal_point_px"):
        scenario_from_mapping({"preset": "paper-lab",
                               "stereo_camera": {"camera": {"principal_point_px": [900.0, 10.0]}}})


def test_missing_required_key_without_preset():
    with pytest.raises(ScenarioError, match="hall: missing"):
        scenario_from_mapping({"name": "x"})


def test_unknown_preset_lists_known(tmp_path):
    with pytest.raises(ScenarioError, match="known presets: coil-store, industrial-bay, paper-lab"):
        scenario_from_mapping({"preset": "nope"})


def test_bad_toml_and_missing_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("preset = \n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(f)
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "none.toml")


def test_overrides_parse_toml_values():
    assert parse_override("haze.visibility_m=20") == (["haze", "visibility_m"], 20)
    assert parse_override("name=foo") == (["name"], "foo")
    assert parse_override("a.b=[1, 2]") == (["a", "b"], [1, 2])
    s = load_preset("paper-lab", overrides=["render.spp=16", "stereo.rotation_mrad=[0.0, 1.0, 0.0]"])
    assert s.render.spp == 16 and s.stereo.rotation_mrad == (0.0, 1.0, 0.0)
    with pytest.raises(ScenarioError, match="KEY=VALUE"):
        parse_override("render.spp")
