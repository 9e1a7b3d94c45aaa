"""Each sweep task checks its render noise against its cameras: flagged in its results and the report.

A hazy task at 4 spp (render noise far above a third of the camera's noise) is flagged; the same
task in clear air at 1024 spp is not (at this 80 x 60 size the stereo view measured 0.38 at 256 spp,
0.12 at 1024). Both run through the executor's task (``run_task`` with the default task and a
render cache), so the flag is what a sweep records.
"""
from __future__ import annotations

import math

import pytest

from harness.experiment.spec import experiment_from_mapping, render_key
from harness.io.cache import RenderCache
from harness.render.adequacy import MAX_RENDER_TO_SENSOR_NOISE, task_scores
from harness.report.sweep_page import _adequacy_banner
from harness.sweep.executor import run_task
from harness.sweep.spec import Task

#: An 80 x 60 render: the same lens on 8x bigger pixels (64x the area) would saturate the cameras,
#: so the exposures are 1/64 of paper-lab's (same photons per pixel, same camera noise).
TINY = ["render.resolution_scale=0.125", "sway_sequence.timing.n_frames=2", "sway_sequence.timing.blur_samples=1",
        f"stereo_sensor.exposure_s={0.01 / 64}", f"sway_sensor.exposure_s={0.004 / 64}"]


def _run(tmp_path, overrides, name):
    exp = experiment_from_mapping({"preset": "paper-lab"}, overrides=TINY + overrides)
    task = Task(task_id=name, spec_hash=name, render_key=render_key(exp), point=0, replicate=0, seed=0,
                params=(), experiment=exp)
    res = run_task(task, cache=RenderCache(tmp_path / "cache"))
    assert res.status == "ok", res.error
    return res


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("adequacy")
    hazy = _run(tmp, ["render.spp=4", "haze.enabled=true", "haze.visibility_m=20.0"], "hazy-4spp")
    clear = _run(tmp, ["render.spp=1024"], "clear-1024spp")
    return hazy, clear


def test_hazy_low_spp_task_is_flagged_and_clear_one_is_not(results):
    hazy, clear = results
    assert hazy.counts["render.inadequate"] == 1
    assert hazy.metrics["render.noise_ratio"] > MAX_RENDER_TO_SENSOR_NOISE
    assert clear.counts["render.inadequate"] == 0
    assert clear.metrics["render.noise_ratio"] <= MAX_RENDER_TO_SENSOR_NOISE
    for r in results:  # the worst camera decides
        assert r.metrics["render.noise_ratio"] == max(r.metrics["render.noise_ratio_stereo"],
                                                      r.metrics["render.noise_ratio_sway"])


def test_report_header_warns_only_when_a_task_is_flagged(results):
    hazy, clear = results
    rows = [{"task_id": r.task_id, "status": "ok", **{f"metric.{k}": v for k, v in r.metrics.items()},
             **{f"count.{k}": v for k, v in r.counts.items()}} for r in results]
    banner = "".join(_adequacy_banner(rows))
    assert "Render noise too high in 1 of 2 tasks" in banner and "hazy-4spp" in banner
    assert "clear-1024spp" not in banner
    assert _adequacy_banner(rows[1:]) == []


def test_renders_cached_before_assessment_give_no_flag():
    metrics, counts = task_scores(None)
    assert math.isnan(metrics["render.noise_ratio"]) and counts == {}


def test_a_camera_with_nothing_to_assess_is_counted_not_fatal():
    adequacy = {"stereo": {"noise_ratio": None, "reason": "no pixel"}, "sway": {"noise_ratio": 0.5},
                "noise_ratio": 0.5, "inadequate": 1}
    metrics, counts = task_scores(adequacy)
    assert math.isnan(metrics["render.noise_ratio_stereo"]) and metrics["render.noise_ratio"] == 0.5
    assert counts == {"render.inadequate": 1, "render.unassessed": 1}
