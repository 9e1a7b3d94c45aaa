"""Experiments: one-pass validation of scene and non-scene sections; what the render key covers."""
from __future__ import annotations

import pytest

from harness.experiment.spec import experiment_from_mapping, render_key
from scenes.errors import ScenarioError


def _key(*overrides):
    return render_key(experiment_from_mapping({"preset": "paper-lab"}, overrides=list(overrides)))


def test_camera_electronics_and_modules_do_not_change_the_render_key():
    base = _key()
    assert _key("stereo_sensor.read_noise_e=3.0") == base
    assert _key("modules.stereo_mode=paper") == base
    # No flicker and one sub-frame: exposure only scales photons.
    assert _key("sway_sensor.exposure_s=0.002", "stereo_sensor.exposure_s=0.02") == base


def test_exposure_changes_the_key_where_it_changes_the_render():
    blur = ["sway_sequence.timing.blur_samples=3"]
    assert _key(*blur, "sway_sensor.exposure_s=0.002") != _key(*blur)
    flicker = ["lighting.flicker.modulation_depth=0.3"]
    assert _key(*flicker, "stereo_sensor.exposure_s=0.02") != _key(*flicker)


def test_scene_changes_change_the_key():
    assert _key("haze.enabled=true") != _key()
    assert _key("seed=1") != _key()


def test_scene_and_extra_problems_are_reported_together():
    with pytest.raises(ScenarioError) as e:
        experiment_from_mapping({"preset": "paper-lab", "render": {"spp": 0}, "stereo_sensor": {"bit_depth": 9},
                                 "modules": {"sway": "nocolon"}, "bogus": 1})
    text = str(e.value)
    for part in ("render.spp", "stereo_sensor.bit_depth", "modules.sway", "bogus: unknown key"):
        assert part in text
