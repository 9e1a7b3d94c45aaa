"""The retroreflector BSDF against the retroreflection formula, and the down-looking view's light.

Expected values: ``I = R_A E_perp A`` (CIE 54.2's definition of the coefficient of
retroreflection), so the radiance seen from the source's direction is ``L = R_A E_perp / cos(theta)``
with ``E_perp = I_src / d^2`` for a point-like source at distance ``d``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.experiment.spec import experiment_from_mapping, render_relevant
from harness.render import retroreflector
from harness.render.adapter import load_scene, render
from harness.render.downlook import DownlookRenderer
from scenes.camera import CameraPose, CameraSpec, mitsuba_sensor, rotation_look

#: The required bound on the rendered target's radiance against the formula.
RADIANCE_RTOL = 0.03
R_A = 250.0           # cd lx^-1 m^-2 (= sr^-1 in any band)
LAMP_W_SR = 2.0


def _retro_scene(theta_deg: float, lamp_offset_m: float, *, dist_m: float = 3.0):
    """A 0.5 m retroreflective disc at the origin, normal +z; camera at ``dist_m`` seen at ``theta``
    from the normal; a spot lamp ``lamp_offset_m`` beside the lens, aimed like the camera."""
    retroreflector.register()
    th = math.radians(theta_deg)
    view = np.array([0.0, math.sin(th), math.cos(th)])         # target -> camera
    pose = CameraPose(view * dist_m, rotation_look(-view, [0.0, -math.cos(th), math.sin(th)]))
    lamp = np.eye(4)
    lamp[:3, :3] = pose.R_world_from_cv
    lamp[:3, 3] = pose.centre_m + pose.R_world_from_cv[:, 0] * lamp_offset_m
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 2},
         "cam": mitsuba_sensor(CameraSpec(width_px=16, height_px=16, focal_length_mm=50.0), pose, spp=4),
         "disc": {"type": "disk", "to_world": np.diag([0.5, 0.5, 1.0, 1.0]),
                  "bsdf": {"type": "retroreflector", "coefficient": R_A, "lobe_half_angle_deg": 1.5,
                           "max_entrance_deg": 40.0}},
         "lamp": {"type": "spot", "to_world": lamp, "cutoff_angle": 30.0, "beam_width": 20.0,
                  "intensity": {"type": "rgb", "value": [LAMP_W_SR] * 3}}}
    return load_scene(d), dist_m


@pytest.mark.parametrize("theta_deg", [0.0, 30.0])
def test_rendered_target_radiance_matches_the_retroreflection_formula(theta_deg):
    """Centre pixels (the disc's centre, at distance d) against R_A E_perp / cos(theta)."""
    scene, dist_m = _retro_scene(theta_deg, 0.01)
    img = render(scene, spp=4, seed=0)
    measured = float(img[6:10, 6:10].mean())
    expected = R_A * LAMP_W_SR / dist_m ** 2 / math.cos(math.radians(theta_deg))
    assert measured == pytest.approx(expected, rel=RADIANCE_RTOL)


def test_a_lamp_outside_the_retro_lobe_returns_nothing():
    """0.2 m beside the lens at 3 m is a 3.8 deg observation angle, beyond the 1.5 deg lobe."""
    scene, _ = _retro_scene(0.0, 0.2)
    assert float(render(scene, spp=4, seed=0).max()) == 0.0


TINY = ["downlook.enabled=true", "render.resolution_scale=0.125", "render.spp=4"]


@pytest.fixture(scope="module")
def dark_hall():
    from scenes.scenario import load_preset
    return load_preset("paper-lab", overrides=TINY)


def test_zero_ambient_light_leaves_only_what_the_illuminator_lights(dark_hall):
    """Band leak 0 and the lamp off: black to the last pixel; the lamp on: the target is the brightest
    thing by far (retroreflection vs diffuse floor); a band leak with the lamp off lights the hall
    (so the first check can fail)."""
    from scenes.scenario import load_preset
    off = DownlookRenderer(load_preset("paper-lab", overrides=[*TINY, "downlook.illuminator.enabled=false"]))
    assert float(off.radiance(spp=4, seed=0).max()) == 0.0
    on = DownlookRenderer(dark_hall).radiance(spp=4, seed=0).mean(axis=2)
    assert on.max() > 100.0 and np.median(on) < 1e-3 * on.max() and np.median(on) > 0.0
    leak = DownlookRenderer(load_preset("paper-lab", overrides=[
        *TINY, "downlook.illuminator.enabled=false", "downlook.ambient_in_band_w_per_lm=1e-3"]))
    assert float(np.median(leak.radiance(spp=4, seed=0))) > 0.0


def test_the_rig_does_not_change_the_render_cache_key():
    """Existing hall renders stay valid: the rig's keys are not in their content address."""
    off = experiment_from_mapping({"preset": "paper-lab"})
    on = experiment_from_mapping({"preset": "paper-lab", "downlook": {"enabled": True}})
    assert render_relevant(off) == render_relevant(on)
