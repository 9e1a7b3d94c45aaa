"""``craneval loop``, the [loop] section, the sweep task and the sensitivity study (truth sensor: no renders)."""
from __future__ import annotations

import csv
import json
import math
import typing

import pytest

from harness.cli.main import main
from harness.experiment.spec import experiment_from_mapping
from harness.loop.run import CONTROLLERS
from harness.loop.spec import LoopSection, loop_spec_for, sway_spec_for
from harness.metrics import get_metric
from harness.sweep.spec import spec_hash

LAB = 'preset = "paper-lab"\n[loop]\nsensor = "truth"\ndistance_m = 3.0\n'


def _write(tmp_path, text=LAB):
    p = tmp_path / "lab.toml"
    p.write_text(text)
    return p


def test_loop_writes_summary_csv_plots_and_page(tmp_path):
    out = tmp_path / "out"
    assert main(["loop", str(_write(tmp_path)), "--out", str(out), "--quick"]) == 0
    data = json.loads((out / "summary.json").read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert set(data["runs"]) == {"sensor", "perfect", "shaper"}
    assert data["passed"] is True and data["acceptance"]["band_mm"] == pytest.approx(5.0)
    for m in data["runs"]["sensor"]["metrics"]:
        get_metric(m)
    with open(out / "trajectory.csv") as f:
        rows = list(csv.DictReader(f))
    ticks = [r for r in rows if r["run"] == "sensor"]
    assert len(ticks) == len(rows) // 3 and float(ticks[-1]["trolley_x_m"]) == pytest.approx(3.0, abs=1e-3)
    with open(out / "readings.csv") as f:
        readings = [r for r in csv.DictReader(f) if r["run"] == "sensor"]
    # the truth sensor: each reading is the truth at its stamp
    assert all(float(r["reading_sway_x_deg"]) == float(r["true_sway_x_deg"]) for r in readings)
    page = (out / "index.html").read_text()
    for png in ("position.png", "sway.png", "readings.png"):
        assert (out / png).stat().st_size > 1000 and png in page
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")], "a partial directory was left"


def test_loop_fails_cleanly_on_bad_input(tmp_path, capsys):
    bad = _write(tmp_path, LAB + "distanse_m = 2.0\n")
    assert main(["loop", str(bad), "--out", str(tmp_path / "o1"), "--quick"]) == 2
    assert "loop.distanse_m: unknown key (did you mean 'distance_m'?)" in capsys.readouterr().err
    good = _write(tmp_path)
    assert main(["loop", str(good), "--out", str(tmp_path / "o2"), "--quick", "-s", "loop.distance_m=7.0"]) == 2
    assert "leaves the hall" in capsys.readouterr().err
    (tmp_path / "o3").mkdir()
    assert main(["loop", str(good), "--out", str(tmp_path / "o3"), "--quick"]) == 2
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o2").exists()


def test_loop_section_is_validated_and_leaves_other_experiments_hashes_alone():
    plain = experiment_from_mapping({"preset": "paper-lab"})
    assert plain.loop is None and "loop" not in plain.to_dict()
    moved = experiment_from_mapping({"preset": "paper-lab", "loop": {"distance_m": 2.0}})
    assert moved.to_dict()["loop"]["distance_m"] == 2.0 and spec_hash(moved) != spec_hash(plain)
    assert set(typing.get_args(typing.get_type_hints(LoopSection)["controller"])) == set(CONTROLLERS)
    with pytest.raises(Exception, match="loop: latency_s = -0.5; expected -1"):
        experiment_from_mapping({"preset": "paper-lab", "loop": {"latency_s": -0.5}})
    spec = sway_spec_for(LoopSection(), 1.0)
    assert spec.band_m == pytest.approx(0.005) and spec.within_s == pytest.approx(5.0 / math.sqrt(10.0))
    assert loop_spec_for(moved.scenario, moved.loop).crane.rope_length_m == moved.scenario.rope.length_m


def test_the_sweep_task_scores_a_move_with_registered_metrics():
    from harness.loop.task import loop_task
    exp = experiment_from_mapping({"preset": "paper-lab", "loop": {"sensor": "truth"}})
    out = loop_task(exp, cache=None)
    assert out.metrics["loop.passed"] == 1.0 and loop_task.uses_renderer
    assert {get_metric(m).family for m in out.metrics} == {"loop"}


def test_the_loop_sweep_file_expands_to_randomised_moves():
    from harness.sweep.spec import load_sweep
    sweep = load_sweep("scenes/sweeps/loop.toml")
    moves = {(t.experiment.loop.distance_m, t.experiment.scenario.rope.length_m) for t in sweep.tasks}
    assert len(moves) == len(sweep.tasks) == 20
    assert {t.experiment.loop.sensor for t in sweep.tasks} == {"rendered"}


def test_sensitivity_finds_the_latency_boundary_of_the_lab_crane():
    """Unknown latency: the largest passing level passes, a level one tolerance above fails, and
    200 ms (test_loop_run.py's visible failure) is beyond it; a known latency of 200 ms passes."""
    from harness.loop.run import run_loop, truth_sensor, with_latency
    from harness.loop.scores import score_loop
    from harness.loop.sensitivity import ERRORS, largest_passing
    exp = experiment_from_mapping({"preset": "paper-lab", "loop": {"sensor": "truth"}})
    spec, acc = loop_spec_for(exp.scenario, exp.loop), sway_spec_for(exp.loop, 1.0)
    tol = largest_passing(spec, acc, "latency_unknown_s")
    assert not tol.at_least and 0.05 < tol.largest_passing < 0.2
    assert tol.first_failing - tol.largest_passing <= ERRORS["latency_unknown_s"][2]
    late = score_loop(run_loop(spec, with_latency(truth_sensor(), tol.first_failing, stamped_at="arrival")), acc)
    assert not late.passed
    assert score_loop(run_loop(spec, with_latency(truth_sensor(), 0.2)), acc).passed


def test_a_sweep_of_loop_tasks_reports_the_share_of_moves_that_meet_the_spec(tmp_path):
    """Two moves through the sweep engine (inline, truth sensor): each record holds the loop
    metrics, and the mean of loop.passed over the rows is the share that met the spec."""
    from harness.io.cache import RenderCache
    from harness.loop.task import loop_task
    from harness.sweep.executor import InlineExecutor, run_sweep
    from harness.sweep.results import ResultsStore
    from harness.sweep.spec import load_sweep
    f = tmp_path / "sw.toml"
    f.write_text('name = "loop-truth"\nbase = "paper-lab"\n[set]\n"loop.sensor" = "truth"\n'
                 '"loop.latency_known" = false\n[sampler]\nkind = "grid"\n'
                 '[[axes]]\nkey = "loop.distance_m"\nvalues = [2.0, 3.0]\n'
                 '[[axes]]\nkey = "loop.added_latency_s"\nvalues = [0.0, 0.3]\n')
    run_sweep(load_sweep(f), tmp_path / "out", executor=InlineExecutor(), cache=RenderCache(tmp_path / "c"),
              task_fn=loop_task)
    rows = ResultsStore(tmp_path / "out").rows()
    assert len(rows) == 4
    by_latency = {}
    for r in rows:
        by_latency.setdefault(r["param.loop.added_latency_s"], []).append(r["metric.loop.passed"])
    # the perfect sensor passes both moves; 300 ms unknown to the controller fails both
    assert by_latency == {0.0: [1.0, 1.0], 0.3: [0.0, 0.0]}
    share = sum(r["metric.loop.passed"] for r in rows) / len(rows)
    assert share == 0.5
