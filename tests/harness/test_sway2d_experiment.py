"""The 2-axis rig in experiments: the side camera's cross-axis figure against the paper's formula,
the design exposure against a render, and a sweep task that scores the 2-axis sensor."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from harness.experiment import sway2d
from harness.render.downlook import PLATEAU_SHARE, nir_camera
from harness.render.sequence import frame_truth
from scenes.rig import reference_pose
from scenes.scenario import load_preset


@pytest.mark.parametrize("sway_x_deg, sway_y_deg", [(5.0, -10.0), (5.0, 10.0), (2.0, 3.0), (-4.0, 5.0)])
def test_side_cross_axis_is_the_papers_formula_in_paper_lab(sway_x_deg, sway_y_deg):
    """tan φ = tan θx / (1 + 0.75 tan θy) in the paper-lab geometry, so the cross-axis part is φ - θx."""
    scn = load_preset("paper-lab")
    pose = reference_pose(scn).moved(sway_x_deg=sway_x_deg, sway_y_deg=sway_y_deg, rope_length_m=scn.rope.length_m)
    t = frame_truth(scn, pose)
    got = sway2d.side_cross_axis_deg(scn, {k: [v] for k, v in t.items()})[0]
    tx, ty = math.radians(sway_x_deg), math.radians(sway_y_deg)
    want = math.degrees(math.atan(math.tan(tx) / (1 + 0.75 * math.tan(ty)))) - sway_x_deg
    assert got == pytest.approx(want, abs=1e-9)
    assert abs(got) > 0.05                      # a real effect at these angles, not a zero that passes


@pytest.mark.parametrize("rope_m", [1.0, 2.5])
def test_design_exposure_puts_the_rendered_plateau_near_its_share(rope_m):
    """The exposure from R_A I / d^2 (no render) against the rendered target's brightest pixels."""
    from harness.camera.sensor import CameraSensor
    from harness.render.downlook import DownlookRenderer
    scn = load_preset("paper-lab", overrides=["downlook.enabled=true", "render.resolution_scale=0.25",
                                              f"rope.length_m={rope_m}"])
    cam = nir_camera(scn)
    img = DownlookRenderer(scn).radiance(spp=4, seed=0)
    dn = CameraSensor(cam.spec).expected_dn(img, input_unit="W/(m2 sr)")
    plateau = float(np.percentile(dn, 99.9))
    share = (plateau - cam.spec.black_level_dn) / (cam.spec.saturation_dn - cam.spec.black_level_dn)
    # the lamp's vignetting-free on-axis figure; cos^4 and the 1/cos(observation) term move it a little
    assert share == pytest.approx(PLATEAU_SHARE, rel=0.1)


def test_the_render_side_nir_camera_is_the_experiments():
    """The render needs the rig camera's exposure but may not import the sensors, so the camera's
    values live twice: they must stay equal."""
    from harness.experiment.downlook import downlook_camera_sensor_spec
    from harness.render.downlook import nir_camera_spec
    for scale in (1.0, 0.25):
        scn = load_preset("paper-lab", overrides=["downlook.enabled=true", f"render.resolution_scale={scale}"])
        assert nir_camera_spec(scn) == downlook_camera_sensor_spec(scn)


def test_a_sweep_task_scores_the_2_axis_sensor(tmp_path):
    """The shipped sway2d sweep resolves (2 rope lengths x 3 y starts x 2 seeds) and one of its
    tasks, shrunk (4 frames, 4 spp, 320x240 stereo), fills the sway2d columns beside the side sensor's."""
    import copy

    from harness.io.cache import RenderCache
    from harness.sweep.executor import InlineExecutor, default_task, run_sweep
    from harness.sweep.results import ResultsStore
    from harness.sweep.spec import load_sweep, sweep_from_mapping
    from scenes import scenario
    path = Path(__file__).resolve().parents[2] / "scenes" / "sweeps" / "sway2d.toml"
    shipped = load_sweep(path)
    assert len(shipped.tasks) == 12 and all(t.experiment.scenario.downlook.enabled for t in shipped.tasks)
    data = copy.deepcopy(scenario._read_toml(path))
    data["set"].update({"render.spp": 4, "sway_sequence.timing.n_frames": 4, "render.resolution_scale": 0.5})
    data["sampler"]["seeds_per_point"] = 1
    data["axes"] = [{"key": "sway_sequence.initial_sway_y_deg", "values": [3.0]}]
    sweep = sweep_from_mapping(data, source=str(path), base_dir=path.parent, name="sway2d-tiny")
    run_sweep(sweep, tmp_path / "out", executor=InlineExecutor(), cache=RenderCache(tmp_path / "cache"),
              task_fn=default_task)
    (row,) = ResultsStore(tmp_path / "out").rows()
    assert row["status"] == "ok", row["error"]
    assert row["metric.sway2d.dropout_rate"] == 0.0
    for k in ("rmse_x_deg", "rmse_y_deg", "rope_length_rmse_m"):
        assert math.isfinite(row[f"metric.sway2d.{k}"]), k
    assert max(row["metric.sway2d.rmse_x_deg"], row["metric.sway2d.rmse_y_deg"]) < 0.05   # the 0.057 deg class
    assert "metric.sway.rmse_deg" in row


def test_the_gate_suite_gates_the_2_axis_sensor_with_its_metrics():
    """The rig is on in every gate task (the sway stays in the side camera's plane: a sway in y spreads
    the side sensor's bias over the seeds until an injected +0.1 deg passes, see scenes/sweeps/gate.toml;
    the 2-axis sensor's y reading is gated against the true 0)."""
    from harness.gate.suite import GATE_METRICS, SUITE, load_suite, module_identities
    sweep = load_suite(SUITE)
    for t in sweep.tasks:
        scn = t.experiment.scenario
        assert scn.downlook.enabled
        cam = scn.downlook.camera.camera
        assert cam.width_px * cam.height_px <= 160 * 120, "the gate runs in CI: keep the rig's frames tiny"
    assert {"sway2d.rmse_x_deg", "sway2d.rmse_y_deg", "sway2d.bias_x_deg", "sway2d.bias_y_deg",
            "sway2d.dropout_rate"} <= set(GATE_METRICS)
    assert module_identities(sweep.tasks)["sway2d"] == f"{sway2d.SENSOR}[nominal]"
