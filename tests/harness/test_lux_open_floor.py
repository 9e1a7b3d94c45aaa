"""The illuminance target means what a person with a lux meter reads on open floor.

Before, paper-lab's meter point lay in two marker pedestals' shadow (80.6 lx per lamp unit against
182 lx unshadowed), so moving a marker changed the hall's brightness (-16 % in one layout) and a
tilted camera layout failed with "no lamp lights the target point". Now the feasibility checks keep
the point unshadowed (tests/scenes/test_feasibility.py), and on every preset the meter reads the
analytic direct sum of the lamps that ``lamps_reaching`` says reach it; the lamp scale does not
move with the markers or the camera.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.render.luxmeter import read_illuminance, solve_lamp_scale
from scenes.feasibility import lamps_reaching
from scenes.hall import scene_dict
from scenes.lighting import peak_intensity_cd, spot_falloff
from scenes.rig import reference_pose
from scenes.scenario import load_preset, preset_names

#: Meter against the analytic sum, relative. Measured 3.0e-4 (paper-lab) and 0.7e-4 (the bays):
#: systematic, beyond the meter's Monte Carlo stderr (0.0067 lx of 179 lx); one lamp of six shadowed
#: is ~17 %.
METER_REL_TOL = 1e-3
#: Relative change of the lamp scale allowed when only markers or cameras move (a shadow: -16 %;
#: measured: none).
SCALE_REL_TOL = 1e-3


def direct_lux(scn) -> float:
    """E = sum over the lit lamps of I(theta) cos(incidence) / r^2 (point and spot lamps)."""
    lt = scn.lighting
    P = np.asarray(lt.target_point_m, float)
    n = np.asarray(lt.target_normal, float) / np.linalg.norm(lt.target_normal)
    total = 0.0
    for i in lamps_reaching(scn)["lit"]:
        lamp = lt.lamps[i]
        assert lamp.kind in ("point", "spot")
        v = np.asarray(lamp.position_m, float) - P
        r = float(np.linalg.norm(v))
        aim = np.asarray(lamp.aim, float) / np.linalg.norm(lamp.aim)
        off_axis = math.degrees(math.acos(np.clip(-(v / r) @ aim, -1.0, 1.0)))
        f = spot_falloff(off_axis, lamp.cutoff_deg, lamp.beam_deg) if lamp.kind == "spot" else 1.0
        total += peak_intensity_cd(lamp) * lamp.dimming * f * float(v @ n) / r ** 3
    return total


@pytest.mark.parametrize("name", preset_names())
def test_the_meter_reads_the_analytic_sum_of_the_lamps_that_reach_it(name):
    """Measured: 178.82 vs 178.77 lx per lamp unit on paper-lab, 246.69 vs 246.67 lx on the bays."""
    scn = load_preset(name)
    lt = scn.lighting
    reach = lamps_reaching(scn)
    assert reach["lit"] and not reach["shadowed"]
    scene = scene_dict(scn, reference_pose(scn))
    meter = read_illuminance(scene, point_m=lt.target_point_m, normal=lt.target_normal)
    assert solve_lamp_scale(scene, lt).lamps_lux == pytest.approx(meter.illuminance_lux, rel=1e-12)
    assert meter.illuminance_lux == pytest.approx(direct_lux(scn), rel=METER_REL_TOL)


@pytest.mark.parametrize("overrides", [
    ["markers.markers=[{range_m = 1.3, image_target_px = [100.0, 100.0]}, "
     "{range_m = 1.8, image_target_px = [500.0, 380.0]}]"],
    ["stereo_camera.tilt_deg=[6.0, 3.0, 0.0]"],
], ids=["other-markers", "tilted-camera"])
def test_the_lamp_scale_does_not_move_with_markers_or_a_tilted_camera(overrides):
    def scale(ov):
        scn = load_preset("paper-lab", overrides=ov)
        return solve_lamp_scale(scene_dict(scn, reference_pose(scn)), scn.lighting).lamp_scale
    assert scale(overrides) == pytest.approx(scale([]), rel=SCALE_REL_TOL)


def test_the_stereo_truth_says_which_lamps_reach_the_meter_and_the_scale_used():
    from harness.experiment.spec import experiment_from_mapping
    from harness.render.capture import capture_stereo
    from harness.render.hall import HallRenderer
    from harness.render.renders import stereo_renders
    exp = experiment_from_mapping({"preset": "paper-lab"}, overrides=["render.resolution_scale=0.1", "render.spp=1"])
    r = HallRenderer(exp.scenario)
    truth = stereo_renders(exp, r, capture_stereo(exp.scenario, r)).truth["lighting"]
    scn = exp.scenario
    assert truth["lamps_reaching_target"] == lamps_reaching(scn)["lit"] == list(range(len(scn.lighting.lamps)))
    assert truth["lamp_scale"] == pytest.approx(
        solve_lamp_scale(scene_dict(scn, reference_pose(scn)), scn.lighting).lamp_scale, rel=1e-12)
