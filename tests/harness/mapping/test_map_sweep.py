"""The nightly mapping sweep: its tasks are mapping runs at 30 lx and at 20 m visibility, and the
sweep's results and report carry the map.* metrics."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from harness.cli.main import main
from harness.metrics import get_metric
from harness.sweep.spec import load_sweep, sweep_from_mapping
from scenes.errors import ScenarioError

NIGHTLY_MAP = "scenes/sweeps/nightly-map.toml"


def test_the_nightly_mapping_sweep_maps_at_30_lux_and_20_m_visibility():
    sweep = load_sweep(NIGHTLY_MAP)
    assert sweep.spec.task == "map" and sweep.plan()["sweep"]["task"] == "map"
    conditions = {(t.params_dict["lighting.target_illuminance_lux"], t.experiment.scenario.haze.enabled,
                   t.experiment.scenario.haze.visibility_m if t.experiment.scenario.haze.enabled else None)
                  for t in sweep.tasks}
    assert {(30.0, False, None), (30.0, True, 20.0), (300.0, False, None)} <= conditions
    assert all(len(t.experiment.scenario.objects.boxes) >= 3 for t in sweep.tasks)  # the goods' scenario


def test_a_sweep_task_name_is_checked_and_plain_sweeps_keep_their_plan():
    with pytest.raises(ScenarioError, match="task: got 'mapping'"):
        sweep_from_mapping({"base": "paper-lab", "task": "mapping"})
    plain = sweep_from_mapping({"base": "paper-lab"})
    assert plain.spec.task == "default" and "task" not in plain.plan()["sweep"]


@pytest.mark.slow
def test_a_dark_hazy_mapping_task_reports_map_metrics_in_results_and_report(tmp_path):
    """One task at 30 lx in 20 m visibility, at a quarter resolution and 2 spp (about a minute)."""
    sweep = tmp_path / "m.toml"
    sweep.write_text(Path(NIGHTLY_MAP).read_text().replace('base = "../mapping/', f'base = "{Path("scenes/mapping").resolve()}/').replace(
        "values = [300.0, 30.0]", "values = [30.0]").replace(
        "values = [{ enabled = false }, { enabled = true, visibility_m = 20.0 }]",
        "values = [{ enabled = true, visibility_m = 20.0 }]").replace("seeds_per_point = 2", "seeds_per_point = 1"))
    out = tmp_path / "out"
    rc = main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--cache", str(tmp_path / "cache"),
               "-s", "render.resolution_scale=0.25", "-s", "render.spp=2"])
    assert rc == 0
    (rec,) = [json.loads(p.read_text()) for p in (out / "tasks").glob("*.json")]
    assert rec["status"] == "ok", rec.get("error")
    names = [k for k in rec["metrics"] if k.startswith("map.")]
    assert {"map.coverage", "map.height_rmse_m[all]", "map.unseen_known_share",
            "map.obstacle_recall[ge5cm_ge10cm]"} <= set(names)
    for k in names:
        get_metric(k)
    assert rec["counts"]["map.stops"] == 4
    from harness.sweep.results import read_table
    assert {f"metric.{k}" for k in names} <= set(read_table(out).column_names)
    page = (out / "index.html").read_text()  # the report plots every metric against each axis
    assert "every other metric against haze" in page and list((out / "report").glob("axis-1-haze-all.png"))
