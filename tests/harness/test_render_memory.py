"""Renders too big for the machine are refused before rendering, with the estimate and the limit
(a 16384 x 16384 camera just tried to allocate; with resolution_scale 4 Dr.Jit failed
after 16 s with "invalid size")."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

from harness.cli.main import main
from harness.experiment.spec import load_experiment
from harness.render import memory
from scenes.errors import ScenarioError

PRESET = Path(__file__).resolve().parents[2] / "scenes/presets/paper-lab.toml"
#: A preset whose markers are placed by image fractions, so that a bigger sensor (same field of
#: view: the pitch shrinks with the pixel count) is still a feasible scene and only its size is refused.
BAY = Path(__file__).resolve().parents[2] / "scenes/presets/industrial-bay.toml"
#: A laptop's free memory, so that the refusal does not depend on this machine's [bytes].
LAPTOP_BYTES = 16 * 2**30
#: How long a refusal may take: arithmetic on the scenario, no scene load [s].
REFUSAL_S = 2.0


def _huge(width_px: int = 16384, scale: float = 1.0, square: bool = False) -> list[str]:
    """industrial-bay's 1920x1200, 5.86 um stereo camera as ``width_px`` wide, the same width on the
    sensor (``square``: as many rows as columns, a taller view)."""
    height_px, pitch_um = (width_px if square else width_px * 1200 // 1920), 5.86 * 1920 / width_px
    return [f"stereo_camera.camera.width_px={width_px}", f"stereo_camera.camera.height_px={height_px}",
            f"stereo_camera.camera.pixel_pitch_um={pitch_um}", f"stereo_sensor.width_px={width_px}",
            f"stereo_sensor.height_px={height_px}", f"stereo_sensor.pitch_um={pitch_um}",
            f"render.resolution_scale={scale}"]


@pytest.fixture
def no_render(monkeypatch):
    import harness.render.hall

    def reached(*a, **k):
        raise AssertionError("rendering started")
    monkeypatch.setattr(harness.render.hall, "HallRenderer", reached)


def test_a_16384_square_camera_is_refused_fast_with_the_estimate(tmp_path, capsys, monkeypatch, no_render):
    monkeypatch.setattr(memory, "available_memory_bytes", lambda: LAPTOP_BYTES)
    t0 = time.perf_counter()
    rc = main(["render", str(BAY), "--out", str(tmp_path / "o"), *sum((["-s", o] for o in _huge()), [])])
    elapsed_s = time.perf_counter() - t0
    err = capsys.readouterr().err
    need = memory.render_memory_bytes(load_experiment(BAY, overrides=_huge()).scenario)
    assert rc == 2 and elapsed_s < REFUSAL_S
    assert f"at least {need / 2**30:.1f} GiB" in err and "16.0 GiB of memory available" in err
    assert "stereo_camera 16384x10240 px" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_beyond_drjits_wavefront_is_refused_whatever_the_memory(capsys, tmp_path, monkeypatch, no_render):
    monkeypatch.setattr(memory, "available_memory_bytes", lambda: 2**60)
    rc = main(["render", str(BAY), "--out", str(tmp_path / "o"),
               *sum((["-s", o] for o in _huge(scale=4.0, square=True)), [])])
    err = capsys.readouterr().err
    assert rc == 2 and "65536x65536 px" in err and "2^32 - 1" in err


def test_the_estimate_grows_with_the_pixels_and_not_with_spp():
    small = load_experiment(PRESET).scenario
    big = load_experiment(PRESET, overrides=["render.resolution_scale=2"]).scenario
    many = load_experiment(PRESET, overrides=["render.spp=4096"]).scenario
    assert memory.render_memory_bytes(big) == 4 * memory.render_memory_bytes(small)
    assert memory.render_memory_bytes(many) == memory.render_memory_bytes(small)


def test_the_presets_and_the_shipped_plans_are_accepted_on_this_machine():
    from harness.gate.suite import SUITE, load_suite
    from harness.paper.plan import plan_experiments, plan_named
    scenarios = [load_experiment(PRESET).scenario]
    for name in ("quick", "default"):
        stereo, sway, _ = plan_experiments(plan_named(name), [])
        scenarios += [e.scenario for e in stereo.values()] + [sway.scenario]
    scenarios += [t.experiment.scenario for t in load_suite(SUITE).tasks]
    memory.check_renderable(scenarios)  # raises on a refusal


def test_available_memory_is_read_and_plausible():
    import os
    have = memory.available_memory_bytes()
    phys = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    assert have is not None and 0 < have <= phys


def test_check_renderable_lists_every_refused_scenario():
    ok = load_experiment(PRESET).scenario
    huge = load_experiment(BAY, overrides=_huge(scale=4.0, square=True)).scenario
    with pytest.raises(ScenarioError) as exc:
        memory.check_renderable([ok, huge, huge], memory=False)
    assert len(exc.value.problems) == 1 and "Dr.Jit" in exc.value.problems[0]
