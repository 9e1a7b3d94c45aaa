"""The down-looking view's cheaper integrator: exact where it is chosen, not chosen elsewhere."""
from __future__ import annotations

import numpy as np
import pytest

from harness.render import backend
from harness.render.adapter import render
from harness.render.downlook import DownlookRenderer
from scenes.rig import reference_pose
from scenes.scenario import load_preset

RIG = ["downlook.enabled=true", "render.resolution_scale=0.25"]


@pytest.mark.parametrize("preset, extra, direct", [
    ("paper-lab", [], True),                                                 # the lamp at the lens alone
    ("industrial-bay", ["downlook.ambient_in_band_w_per_lm=1e-6"], True),    # + 18 spot LEDs leaking in
    ("paper-lab", ["downlook.ambient_in_band_w_per_lm=1e-6", "lighting.daylight.enabled=true"], False),  # sky
    ("paper-lab", ["render.max_depth=3"], False),                            # interreflection asked for
    ("paper-lab", ["haze.enabled=true", "haze.visibility_m=30.0"], False),   # a medium: volpath
])
def test_direct_light_only_where_it_is_exact(preset, extra, direct):
    r = DownlookRenderer(load_preset(preset, overrides=RIG + extra))
    chosen = r.integrator is not None and r.integrator.class_name() == "DirectIntegrator"
    assert chosen is direct


def test_direct_equals_path_at_depth_2_on_the_lamp_lit_view():
    """The same expectation as Mitsuba's path at depth 2 (the scene's own integrator): the target's
    summed radiance and the floor's median, at 64 spp of a swung pose."""
    scn = load_preset("paper-lab", overrides=RIG)
    r = DownlookRenderer(scn, reference_pose(scn).moved(sway_x_deg=4.0, sway_y_deg=-3.0))
    assert r.integrator is not None and r.integrator.class_name() == "DirectIntegrator"
    fast = r.radiance(spp=64, seed=3)
    path = render(r.scene, spp=64, seed=3, integrator=backend.mitsuba().load_dict({"type": "path", "max_depth": 2}))
    target = path > 0.1 * path.max()
    assert target.sum() > 100
    assert fast[target].sum() == pytest.approx(path[target].sum(), rel=1e-4)
    assert float(np.median(fast)) == pytest.approx(float(np.median(path)), rel=1e-3)


@pytest.mark.xfail(strict=True, reason="render noise in the 2-axis reading is 1.66x the camera's at 16 spp "
                                       "(160x120, multijitter; 5.7x at 4 spp, 0.93x at 64) vs the bound 1/3: "
                                       "about 200-500 spp would meet it, far beyond 0.3 s a frame")
def test_the_2_axis_reading_is_camera_limited_at_the_rendered_tests_spp():
    """Judged by the sensor's reading (render-seed change vs camera-noise change: sway2d.sensor_adequacy),
    16 spp should leave render noise at most a third of the camera's. The per-pixel check asks for 1 spp
    on this view (its median sees only the noise-free plateau), where the disc has no edge ring and
    the sensor reads nothing."""
    from harness.experiment.sway2d import sensor_adequacy
    from harness.render.adequacy import MAX_RENDER_TO_SENSOR_NOISE
    scn = load_preset("paper-lab", overrides=RIG)
    assert sensor_adequacy(scn, spp=16)["ratio"] <= MAX_RENDER_TO_SENSOR_NOISE


def test_the_sensor_level_check_holds_the_camera_noise_between_the_two_renders(monkeypatch):
    """Two renders that differ only in the image's top 16 rows, far from the target, carry no render
    noise into the reading: the check must find a ratio near 0, not the camera noise's own (~1),
    which it finds when each render gets its own capture with the same seed (the Poisson draws take
    a varying count of random numbers where the means differ, so the two frames' noise falls out of
    step there and later pixels get fresh shot, dark and read noise: measured 0.94 here)."""
    from harness.experiment.sway2d import sensor_adequacy
    render_seeded = DownlookRenderer.radiance

    def top_row_apart(self, *, spp: int, seed: int):
        img = render_seeded(self, spp=spp, seed=0)
        img[:16] *= 1.0 + (seed * 0.6180339887) % 1.0
        return img

    monkeypatch.setattr(DownlookRenderer, "radiance", top_row_apart)
    r = sensor_adequacy(load_preset("paper-lab", overrides=RIG), spp=16, n_poses=4)
    assert r["poses"] == 4 and r["camera_rms_deg"] > 0
    assert r["ratio"] < 0.01


def test_craneval_adequacy_assesses_the_rig_view(capsys):
    from harness.cli.main import main
    from scenes.scenario import PRESET_DIR
    assert main(["adequacy", str(PRESET_DIR / "paper-lab.toml"), "-s", "downlook.enabled=true",
                 "-s", "render.resolution_scale=0.25", "--spp", "1"]) == 0
    rows = {line.split()[0]: line.split() for line in capsys.readouterr().out.splitlines() if line.strip()}
    assert {"stereo", "sway", "downlook"} <= set(rows) and rows["downlook"][1] == "1"


def test_the_lamp_at_the_lens_gets_half_the_emitter_picks_where_the_hall_light_leaks_in():
    """Industrial-bay, 18 high-bay LEDs leaking into the band: weighted, the target's plateau carries
    several times less render noise at 16 spp than with Mitsuba's uniform pick (1 in 19), at the same
    mean (measured: 7.5 % vs 51 % of the plateau)."""
    from harness.render import retroreflector
    from harness.render.adapter import load_scene
    from harness.render.downlook import downlook_scene_dict
    retroreflector.register()
    scn = load_preset("industrial-bay", overrides=RIG + ["downlook.ambient_in_band_w_per_lm=1e-6"])
    d = downlook_scene_dict(scn, reference_pose(scn).moved(sway_x_deg=3.0, sway_y_deg=2.0), spp=16)
    assert d["downlook_illuminator"]["sampling_weight"] == 18.0
    uniform = {**d, "downlook_illuminator": {k: v for k, v in d["downlook_illuminator"].items()
                                             if k != "sampling_weight"}}
    ref = render(load_scene(d), spp=256, seed=99)
    plateau = ref > 0.5 * ref.max()
    assert plateau.sum() > 60
    noise, mean = {}, {}
    for name, dd in (("weighted", d), ("uniform", uniform)):
        scene = load_scene(dd)
        a, b = render(scene, spp=16, seed=1), render(scene, spp=16, seed=2)
        noise[name] = float(np.std((a - b)[plateau]) / np.sqrt(2) / ref[plateau].mean())
        mean[name] = float(a[plateau].mean() / ref[plateau].mean())
    assert noise["weighted"] < noise["uniform"] / 3
    assert mean["weighted"] == pytest.approx(1.0, abs=3 * noise["weighted"] / np.sqrt(plateau.sum()))
