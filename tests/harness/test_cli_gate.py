"""``craneval gate``: baseline with provenance, pass on the unchanged task, exit 1 on an injected
regression, not comparable when a condition changed, exit 2 and nothing written on usage errors.

The suites here run :class:`harness.testing.injected.FakeScores` (no rendering; hidden option
``--task-fn``), so the gate's command-line logic is tested in seconds; the gate's power on the real
modules is ``test_gate_power.py``.
"""
from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path

import pytest

from harness.cli.main import main
from harness.gate import suite as cli_gate
from harness.gate.baseline import FORMAT_VERSION, read_baseline

FAKE = "harness.testing.injected:fake_scores_task"
BIASED = "harness.testing.injected:biased_fake_scores_task"
SUITE = textwrap.dedent('''
    name = "mini-gate"
    base = "paper-lab"
    [set]
    "modules.stereo" = "harness.benchmarks.engine:FakeStereo"
    "modules.sway" = "harness.benchmarks.engine:FakeSway"
    "render.spp" = 4
    [sampler]
    seeds_per_point = 5
    [[axes]]
    key = "lighting.target_illuminance_lux"
    values = [100.0, 300.0]
''')


def _gate(tmp_path: Path, *extra, suite: str = SUITE, task_fn: str = FAKE) -> int:
    s = tmp_path / "suite.toml"
    if not s.exists() or s.read_text() != suite:
        s.write_text(suite)
    return main(["gate", "--baseline", str(tmp_path / "baseline.json"), "--suite", str(s),
                 "--cache", str(tmp_path / "cache"), "--workers", "1", "--task-fn", task_fn, *extra])


@pytest.fixture(scope="module")
def with_baseline(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gate")
    assert _gate(tmp, "--update-baseline") == 0
    return tmp


def test_update_baseline_writes_seeds_commit_and_versions(with_baseline):
    path = with_baseline / "baseline.json"
    data = json.loads(path.read_text())
    assert data["format_version"] == FORMAT_VERSION
    run = read_baseline(path)
    pv = run.provenance
    n = cli_gate.baseline_seed_count(5, 2)
    assert pv.seeds == tuple(range(cli_gate.BASELINE_SEED_OFFSET, cli_gate.BASELINE_SEED_OFFSET + n))
    assert n >= cli_gate.BASELINE_MIN_SEEDS
    assert pv.commit and "@" in pv.created_by and "mitsuba" in pv.modules["software"]
    assert pv.modules["sway"] == "harness.benchmarks.engine:FakeSway[refined]"
    assert set(run.samples) == {"lighting.target_illuminance_lux=100.0", "lighting.target_illuminance_lux=300.0"}
    for cond, metrics in run.samples.items():
        assert set(metrics) == set(cli_gate.GATE_METRICS)
        assert all(len(v) == n for v in metrics.values())
        assert pv.scenarios[cond]


def test_unchanged_passes_and_writes_markdown_and_junit(with_baseline, tmp_path, capsys):
    md, junit = tmp_path / "gate.md", tmp_path / "gate.xml"
    assert _gate(with_baseline, "--markdown", str(md), "--junit", str(junit), "--timing") == 0
    out = capsys.readouterr().out
    assert "## craneval gate: PASS" in out and "craneval gate: PASS" in out
    assert "sway.latency_median_ms: threshold" in md.read_text()  # same host: latency compared, relatively
    assert junit.read_text().startswith('<?xml version="1.0"')
    assert 'failures="0"' in junit.read_text()


def test_injected_bias_fails_with_exit_1(with_baseline, tmp_path, capsys):
    junit = tmp_path / "gate.xml"
    assert _gate(with_baseline, "--junit", str(junit), task_fn=BIASED) == 1
    out = capsys.readouterr().out
    assert "craneval gate: FAIL" in out and "**worse**" in out and "sway.bias_deg" in out
    assert '<failure type="worse"' in junit.read_text()


def test_from_results_judges_a_finished_sweep(with_baseline, tmp_path, capsys):
    out = tmp_path / "kept"
    assert _gate(with_baseline, "--out", str(out), task_fn=BIASED) == 1
    assert (out / "index.html").is_file()  # the kept suite has its sweep report
    capsys.readouterr()
    assert main(["gate", "--baseline", str(with_baseline / "baseline.json"), "--from-results", str(out)]) == 1
    text = capsys.readouterr().out
    assert "sway.bias_deg" in text
    assert "wall-clock metrics left out: sway.latency_median_ms (--timing" in text  # the default


def test_a_changed_condition_is_not_comparable_and_the_gate_does_not_pass(with_baseline, tmp_path, capsys):
    """Nothing compared is no pass: exit 2, the summary says 0 of N compared, and the
    JUnit report carries an error instead of an all-skipped (green) suite."""
    import xml.etree.ElementTree as ET
    changed = SUITE.replace('"render.spp" = 4', '"render.spp" = 8')
    junit = tmp_path / "nc.xml"
    assert _gate(with_baseline, "--markdown", str(with_baseline / "nc.md"), "--junit", str(junit),
                 suite=changed) == 2
    text = (with_baseline / "nc.md").read_text()
    n = 2 * len(cli_gate.GATE_METRICS)
    assert "not comparable" in text and "scenario of the condition changed" in text
    assert text.splitlines()[0] == "## craneval gate: NOT COMPARABLE"
    assert text.splitlines()[2] == f"compared 0 of {n} · {n} not comparable"
    out = capsys.readouterr().out
    assert f"craneval gate: NOT COMPARABLE (compared 0 of {n}: {n} not comparable;" in out
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite.get("errors") == "1" and int(suite.get("skipped")) == n
    error = suite.find("testcase/error")
    assert error is not None and f"compared 0 of {n}" in error.get("message")


def test_from_results_of_another_sweep_does_not_pass(with_baseline, tmp_path, capsys):
    other = SUITE.replace("values = [100.0, 300.0]", "values = [150.0, 200.0]")
    out = tmp_path / "other"
    assert _gate(with_baseline, "--out", str(out), suite=other) == 2
    capsys.readouterr()
    assert main(["gate", "--baseline", str(with_baseline / "baseline.json"), "--from-results", str(out)]) == 2
    text = capsys.readouterr().out
    assert re.search(r"craneval gate: NOT COMPARABLE \(compared 0 of [1-9][0-9]*: ", text)


def test_an_empty_baseline_does_not_pass(with_baseline, tmp_path, capsys):
    data = json.loads((with_baseline / "baseline.json").read_text())
    data["conditions"] = {}
    (tmp_path / "baseline.json").write_text(json.dumps(data))
    (tmp_path / "cache").symlink_to(with_baseline / "cache")
    assert _gate(tmp_path) == 2
    assert "NOT COMPARABLE (compared 0 of" in capsys.readouterr().out


def test_latency_only_against_a_baseline_from_this_host(with_baseline):
    base = read_baseline(with_baseline / "baseline.json")
    config, b, c, notes = cli_gate.gate_config_and_runs(base, base, host="another-host")
    assert "sway.latency_median_ms" not in next(iter(b.samples.values()))
    assert any("timed on" in n for n in notes) and not config.thresholds
    config, b, c, notes = cli_gate.gate_config_and_runs(base, base)
    assert config.thresholds["sway.latency_median_ms"] == pytest.approx(0.25, rel=0.05)  # 25 % of ~1 ms


USAGE = {
    "missing baseline": ([], "no baseline there; create one with --update-baseline"),
    "corrupt baseline": (["CORRUPT"], "corrupt baseline, not valid JSON"),
    "not a sweep": (["--from-results", "NOTSWEEP"], "not a sweep's output directory"),
    "junit is a directory": (["--junit", "DIR"], "is a directory; give a file name"),
    "bad suite": (["--suite", "MISSING"], "file not found"),
}


@pytest.mark.parametrize("case", list(USAGE))
def test_usage_errors_exit_2_without_a_traceback(tmp_path, capsys, case):
    extra, message = USAGE[case]
    baseline = tmp_path / "baseline.json"
    args = ["gate", "--baseline", str(baseline), "--cache", str(tmp_path / "cache"), "--task-fn", FAKE]
    if case != "missing baseline":
        baseline.write_text("{not json" if extra == ["CORRUPT"] else json.dumps(
            {"format_version": FORMAT_VERSION, "kind": "craneval-gate-baseline", "provenance": {}, "conditions": {}}))
    sub = {"NOTSWEEP": str(tmp_path), "DIR": str(tmp_path), "MISSING": str(tmp_path / "nope.toml")}
    args += [sub.get(x, x) for x in extra if x != "CORRUPT"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("craneval gate: error: ") and message in err and "Traceback" not in err
    assert not (tmp_path / "cache").exists()


def test_the_shipped_suite_is_valid_and_focused():
    sweep = cli_gate.load_suite(cli_gate.SUITE)
    assert sweep.spec.sampler.seeds_per_point == 5 and sweep.n_points == 4
    assert {t.seed for t in sweep.tasks} == set(range(5))
    base = cli_gate.load_suite(cli_gate.SUITE, baseline=True)
    assert {t.seed for t in base.tasks}.isdisjoint({t.seed for t in sweep.tasks})
    n_tests = sweep.n_points * len(cli_gate.GATE_METRICS)
    from harness.gate.comparison import min_baseline_seeds
    assert base.spec.sampler.seeds_per_point >= min_baseline_seeds(5, n_tests)
    # the same conditions, by the gate's names and hashes
    ids = lambda s: {(cli_gate.condition_id(t.params), cli_gate.condition_hash(t.experiment)) for t in s.tasks}  # noqa: E731
    assert ids(sweep) == ids(base)


def test_committed_baseline_matches_the_shipped_suite():
    """reports/baseline.json holds every condition of gate.toml with the suite's hashes."""
    path = Path(__file__).resolve().parents[2] / "reports" / "baseline.json"
    run = read_baseline(path)
    sweep = cli_gate.load_suite(cli_gate.SUITE)
    want = {cli_gate.condition_id(t.params): cli_gate.condition_hash(t.experiment) for t in sweep.tasks}
    assert run.provenance.scenarios == want, "gate.toml, the scene or the render code changed: run craneval gate --update-baseline"
    assert len(run.provenance.seeds) >= cli_gate.BASELINE_MIN_SEEDS
    assert set(run.provenance.seeds).isdisjoint(range(sweep.spec.sampler.seeds_per_point))


def test_help_lists_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["gate", "--help"])
    text = capsys.readouterr().out
    assert "exit codes:" in text and "not everything was compared" in text and "compared k of n" in text
