"""Physically impossible scenarios are refused before rendering, each with its key path.

Every case below rendered (or failed late, unrelated) before the checks existed; each test states
the scenario a user wrote and the key path the refusal must name.
"""
from __future__ import annotations

import pytest

from harness.cli.main import main
from scenes.errors import ScenarioError
from scenes.feasibility import feasibility_problems, lamps_reaching
from scenes.scenario import load_preset, load_scenario, scenario_from_mapping
from tests.scenes.test_meshes import CUBE_QUADS, cube_obj


def refused(preset: str, *overrides: str) -> list[str]:
    with pytest.raises(ScenarioError) as exc:
        load_preset(preset, overrides=list(overrides))
    return exc.value.problems


def _one(problems: list[str], key: str) -> str:
    hits = [p for p in problems if p.startswith(key + ":")]
    assert hits, f"no problem at {key}: {problems}"
    return hits[0]


def test_every_preset_is_feasible():
    for name in ("paper-lab", "industrial-bay", "coil-store"):
        assert feasibility_problems(load_preset(name)) == []


def test_rope_longer_than_the_hook_height_puts_the_payload_under_the_floor():
    # paper-lab: trolley bottom at 2.95 m, hook 0.10 + payload 0.25 below the rope's end.
    msg = _one(refused("paper-lab", "rope.length_m=2.7"), "rope.length_m")
    assert "below the floor" in msg and "at most 2.600 m of rope" in msg
    load_preset("paper-lab", overrides=["rope.length_m=2.55"])


def test_hoisting_down_in_the_sway_sequence_counts_the_longest_rope():
    """The still pose fits (1 m); the sequence lowers the hook by 1.7 m, under the floor."""
    move = "{distance_m = 1.7, max_speed_m_s = 0.5, max_accel_m_s2 = 0.5, start_s = 0.0}"
    msg = _one(refused("paper-lab", f"sway_sequence.hoist_moves=[{move}]", "sway_sequence.timing.n_frames=80"),
               "rope.length_m")
    assert "rope length of 2.700 m" in msg


def test_a_wide_payload_at_a_large_sway_reaches_lower_than_hanging_straight():
    """A 3 m wide payload on 2.2 m of rope clears the floor hanging straight (bottom at 0.35 m), but
    swinging at 30 deg its lower corner dips to -0.05 m (2.95 - 2.45 cos 30 - 0.15 cos 30 - 1.5 sin 30)."""
    # The lux meter moves out of the big payload's shadow (that check is not this test's).
    base = ["rope.length_m=2.2", "rope.payload_m=[3.0, 0.3, 0.3]", "lighting.target_point_m=[1.0, 9.0, 0.0]"]
    load_preset("paper-lab", overrides=base)
    msg = _one(refused("paper-lab", *base, "sway_sequence.initial_sway_x_deg=30.0"), "rope.length_m")
    assert "sway of 30.00 deg" in msg


def test_marker_at_4_m_range_under_a_2_85_m_camera_is_below_the_floor():
    msg = _one(refused("paper-lab", "markers.markers=[{range_m = 4.0, image_target_px = [320.0, 240.0]}]"),
               "markers.markers[0]")
    assert "below the floor" in msg


def test_marker_target_pixel_outside_the_image():
    msg = _one(refused("paper-lab", "markers.markers=[{range_m = 2.0, image_target_px = [700.0, 240.0]}]"),
               "markers.markers[0].image_target_px")
    assert "outside the 640x480 image" in msg


def test_marker_corners_must_stay_in_the_second_view():
    """A 0.5 m baseline moves marker 3 (near the right edge) out of the second view."""
    msg = _one(refused("paper-lab", "stereo.baseline_m=0.5", "stereo.min_mapping_depth_m=0.5"), "markers.markers[0]")
    assert "stereo shot 2" in msg


def test_marker_outside_the_hall():
    msg = _one(refused("paper-lab", "markers.markers=[{centre_m = [3.0, 5.9, 5.0]}]"), "markers.markers[0].centre_m")
    assert "behind the stereo camera" in msg
    # 0.9 m squares: the 6.3 m wide boards are wider than the 6 m hall.
    problems = refused("paper-lab", "markers.square_m=0.9")
    assert any(p.startswith("markers.markers[") and "leaves the hall" in p for p in problems), problems


def test_staff_outside_the_hall():
    msg = _one(refused("paper-lab", "staff.centre_m=[5.5, 5.4]"), "staff.centre_m")
    assert "outside the hall floor" in msg


def test_sway_camera_offset_inside_a_girder_of_a_larger_crane():
    """paper-lab's sway camera offset (0, -0.8, -0.6) in the industrial bay sits in girder 0."""
    msg = _one(refused("industrial-bay", "sway_camera.offset_m=[0.0, -0.8, -0.6]"), "sway_camera.offset_m")
    assert "inside girder_0" in msg


def test_camera_inside_an_object_and_outside_the_hall():
    box = "{name = 'crate', position_m = [3.0, 5.9, 2.5], size_m = [0.5, 0.5, 0.5]}"
    msg = _one(refused("paper-lab", f"objects.boxes=[{box}]"), "stereo_camera.offset_m")
    assert "inside crate" in msg
    msg = _one(refused("paper-lab", "stereo_camera.offset_m=[0.0, 0.9, 2.0]"), "stereo_camera.offset_m")
    assert "outside the hall" in msg


def test_object_outside_the_hall():
    box = "{name = 'crate', position_m = [5.9, 1.0, 0.0], size_m = [0.5, 0.5, 0.5]}"
    msg = _one(refused("paper-lab", f"objects.boxes=[{box}]"), "objects.boxes[0]")
    assert "outside the hall" in msg
    cyl = "{name = 'coil', position_m = [1.0, 1.0, 0.0], radius_m = 0.5, length_m = 3.0, axis = 'y'}"
    msg = _one(refused("paper-lab", f"objects.cylinders=[{cyl}]"), "objects.cylinders[0]")
    assert "outside the hall" in msg


def test_negative_sizes_are_refused():
    """Negative box sizes rendered with exit 0 before; now every size is > 0 by its key."""
    problems = refused("paper-lab", "rope.payload_m=[-0.3, 0.3, 0.25]", "crane.girder_m=[0.12, 0.0]",
                       "objects.boxes=[{name = 'b', position_m = [1.0, 1.0, 0.0], size_m = [-1.0, 1.0, 1.0]}]")
    for key in ("rope.payload_m[0]", "crane.girder_m[1]", "objects.boxes[0].size_m[0]"):
        assert "out of range; expected > 0.0" in _one(problems, key)


def test_degenerate_camera_frames():
    """A zero direction failed late with a Mitsuba PLY error; now it is refused by its key."""
    _one(refused("paper-lab", "stereo_camera.forward=[0.0, 0.0, 0.0]"), "stereo_camera.forward")
    msg = _one(refused("paper-lab", "sway_camera.image_down=[0.0, 1.0, -1.0]"), "sway_camera.image_down")
    assert "at 45 deg" in msg and "perpendicular" in msg


def test_disparities_outside_the_matchers_search():
    """paper-lab's markers sit at 1.2-2.5 m depth (13-26 px); a search down to 4 m has 16 levels."""
    problems = [p for p in refused("paper-lab", "stereo.min_mapping_depth_m=4.0")
                if p.startswith("stereo.min_mapping_depth_m:")]
    # 1081 px x 0.0299 m / z >= 16 px for z <= 2.02 m: markers 3-6, not 1 (2.4 m) and 2 (2.2 m).
    assert [p.split()[2] for p in problems] == ["3", "4", "5", "6"]
    assert all("[0, 16)" in p for p in problems)


def test_lux_meter_point_in_a_pedestals_shadow():
    """paper-lab's old meter point (3.0, 5.9, 0) lies in the shadow of pedestals 4 and 5."""
    msg = _one(refused("paper-lab", "lighting.target_point_m=[3.0, 5.9, 0.0]"), "lighting.target_point_m")
    assert "lamp 0 by pedestal_5" in msg and "lamp 3 by pedestal_4" in msg
    assert lamps_reaching(load_preset("paper-lab"))["lit"] == [0, 1, 2, 3, 4, 5]


def test_mesh_file_missing_and_relative_to_the_scenario(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "crate.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n")
    f = tmp_path / "sub" / "s.toml"
    f.write_text('preset = "paper-lab"\n[[objects.meshes]]\nname = "crate"\npath = "crate.obj"\n'
                 'position_m = [0.5, 0.5, 0.0]\nscale = [0.4, 0.4, 0.4]\n')
    scn = load_scenario(f)
    assert scn.objects.meshes[0].path == str((tmp_path / "sub" / "crate.obj").resolve())
    f.write_text(f.read_text().replace("crate.obj", "nowhere.obj"))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f)
    assert "mesh file not found" in _one(exc.value.problems, "objects.meshes[0].path")


def test_goods_that_do_not_fit_say_how_many_did():
    msg = _one(refused("coil-store", "objects.procedural.coils.count=400"), "objects.procedural.coils.count")
    assert "of 400 fit in region_m" in msg


def test_object_names_are_unique():
    box = "{name = 'coil_1', position_m = [1.0, 1.0, 0.0], size_m = [0.5, 0.5, 0.5]}"
    _one(refused("coil-store", f"objects.boxes=[{box}]"), "objects.procedural.coils")


def test_all_problems_at_once_and_cli_exits_2_writing_nothing(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text('preset = "paper-lab"\n[rope]\nlength_m = 3.0\n[staff]\ncentre_m = [5.5, 5.4]\n')
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f)
    assert {p.split(":")[0] for p in exc.value.problems} >= {"rope.length_m", "staff.centre_m"}
    out = tmp_path / "out"
    assert main(["render", str(f), "--out", str(out)]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert "rope.length_m" in err and "staff.centre_m" in err


def test_checks_can_be_reached_from_a_mapping():
    with pytest.raises(ScenarioError, match="rope.length_m"):
        scenario_from_mapping({"preset": "paper-lab", "rope": {"length_m": 3.0}})


def _mesh_scenario(tmp_path, name: str, mesh_text: str, *, position_m, scale) -> list[str]:
    """The problems of paper-lab with one OBJ mesh object (empty list: feasible)."""
    (tmp_path / f"{name}.obj").write_text(mesh_text)
    f = tmp_path / f"{name}.toml"
    f.write_text(f'preset = "paper-lab"\n[[objects.meshes]]\nname = "{name}"\npath = "{name}.obj"\n'
                 f'position_m = {list(position_m)}\nscale = {list(scale)}\n')
    try:
        load_scenario(f)
    except ScenarioError as exc:
        return exc.problems
    return []


def test_camera_inside_a_closed_mesh(tmp_path):
    """A 0.4 m closed cube around paper-lab's stereo camera (3.0, 5.9, 2.9) at both shots; the same
    cube open at the top, or wound inward (a room around the camera), has no inside to be in."""
    where = {"position_m": (2.8, 5.7, 2.7), "scale": (0.4, 0.4, 0.4)}
    msg = _one(_mesh_scenario(tmp_path, "hood", cube_obj(), **where), "stereo_camera.offset_m")
    assert "(stereo shot 1) lies inside hood" in msg
    for name, text in (("open_hood", cube_obj(CUBE_QUADS[:1] + CUBE_QUADS[2:])), ("room", cube_obj(flip=True))):
        problems = _mesh_scenario(tmp_path, name, text, **where)
        assert not [p for p in problems if p.startswith("stereo_camera.offset_m")], problems
        # Either still stands between the camera and the boards: a surface hides what is behind it.
        assert f"object '{name}' hides markers.markers[0]" in _one(problems, "objects.meshes[0]")


def test_a_listed_box_hiding_a_marker_from_the_stereo_camera():
    """A 0.1 m box halfway between the camera (3.0, 5.9, 2.9) and marker 1's centre
    (2.545, 6.155, 0.500): on that sight line at both shots, clear of marker 2's (y 5.83 there)."""
    box = "{name = 'crate', position_m = [2.77, 6.03, 1.65], size_m = [0.1, 0.1, 0.1]}"
    msg = _one(refused("paper-lab", f"objects.boxes=[{box}]"), "objects.boxes[0]")
    assert "object 'crate' hides markers.markers[0] from the stereo camera (stereo shot 1, 2)" in msg
    cyl = "{name = 'pole', position_m = [2.77, 6.03, 0.0], radius_m = 0.05, length_m = 2.0}"
    msg = _one(refused("paper-lab", f"objects.cylinders=[{cyl}]"), "objects.cylinders[0]")
    assert "object 'pole' hides markers.markers[0]" in msg


def test_a_mesh_plate_hiding_a_marker_and_the_lux_meter(tmp_path):
    """An open 0.1 m plate in front of marker 1; a 0.3 m plate halfway between the lux meter
    (2.2, 5.6, 0) and lamp 0 (1.5, 2.5, 3.8), i.e. around (1.85, 4.05, 1.9)."""
    plate = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n"
    msg = _one(_mesh_scenario(tmp_path, "plate", plate, position_m=(2.72, 5.98, 1.7), scale=(0.1, 0.1, 1.0)),
               "objects.meshes[0]")
    assert "object 'plate' hides markers.markers[0] from the stereo camera" in msg
    problems = _mesh_scenario(tmp_path, "shade", plate, position_m=(1.7, 3.9, 1.9), scale=(0.3, 0.3, 1.0))
    assert "lamp 0 by shade" in _one(problems, "lighting.target_point_m")


def test_an_object_hiding_the_rope_from_the_sway_camera():
    """A 0.1 m box halfway between the sway camera (3.0, 4.2, 2.35) and the rope (x 3, y 5)."""
    box = "{name = 'crate', position_m = [3.0, 4.6, 2.3], size_m = [0.1, 0.1, 0.1]}"
    msg = _one(refused("paper-lab", f"objects.boxes=[{box}]"), "objects.boxes[0]")
    assert "object 'crate' hides the rope from the sway camera" in msg


def test_the_own_hall_geometry_example_loads_and_its_columns_have_insides():
    """scenes/examples/own-hall: 14 columns and a plinth from one OBJ in millimetres; feasible as
    shipped, and a stereo camera moved into the column at (0.65, 21.0), 8.0 m up, is refused by name."""
    from pathlib import Path
    f = Path(__file__).resolve().parents[2] / "scenes" / "examples" / "own-hall" / "hall.toml"
    scn = load_scenario(f)
    assert scn.objects.meshes[0].path == str(f.parent / "steelwork-mm.obj")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f, overrides=["stereo_camera.offset_m=[-9.35, 1.0, -2.0]"])
    assert "lies inside steelwork" in _one(exc.value.problems, "stereo_camera.offset_m")


def test_a_board_with_one_row_of_inner_corners_is_refused_before_rendering(tmp_path, capsys):
    """markers.squares = [4, 2] passed validation and ended in a traceback (exit 1) after the first
    stereo render, when the stereo calibration refused it; now it is a scenario error, exit 2."""
    assert "expected >= 3" in _one(refused("paper-lab", "markers.squares=[4, 2]"), "markers.squares[1]")
    load_preset("paper-lab", overrides=["markers.squares=[3, 3]"])
    out = tmp_path / "out"
    assert main(["paper", "--quick", "--out", str(out), "-s", "markers.squares=[4, 2]"]) == 2
    assert not out.exists() and "markers.squares[1]: 2 is out of range" in capsys.readouterr().err
