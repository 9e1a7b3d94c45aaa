"""Trust: a module named only in a data file (sweep file, plan.json) is imported only when allowed
(before: a sweep file, even with --dry-run, or a results directory's plan.json made craneval
import any installed module and run its top-level code)."""
from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest

from harness.cli.main import main
from harness.experiment.trust import ENV_ALLOW, is_allowed, trust_policy

#: A module whose import leaves a mark: the proof that its top-level code ran.
PROBE = textwrap.dedent('''
    from pathlib import Path
    import os
    Path(os.environ["CRANEVAL_PROBE_MARK"]).write_text("imported")

    class Sensor:
        def __init__(self, calibration, mode="refined"):
            self.mode = mode

        def measure(self, frame):
            return 0.0
''')


@pytest.fixture
def probe(tmp_path, monkeypatch):
    """``probe_pkg.sway:Sensor`` importable from tmp_path; returns the mark file its import writes."""
    pkg = tmp_path / "lib" / "probe_pkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sway.py").write_text(PROBE)
    monkeypatch.syspath_prepend(str(tmp_path / "lib"))
    mark = tmp_path / "mark"
    monkeypatch.setenv("CRANEVAL_PROBE_MARK", str(mark))
    monkeypatch.delenv(ENV_ALLOW, raising=False)
    _forget_probe()
    yield mark
    _forget_probe()


def _forget_probe() -> None:
    """Drop the probe from sys.modules, so that each test's import runs its code again."""
    import sys
    for name in [n for n in sys.modules if n == "probe_pkg" or n.startswith("probe_pkg.")]:
        del sys.modules[name]


def _sweep_file(tmp_path: Path) -> Path:
    p = tmp_path / "s.toml"
    p.write_text('base = "paper-lab"\n[set]\n"modules.stereo" = "harness.benchmarks.engine:FakeStereo"\n'
                 '"modules.sway" = "probe_pkg.sway:Sensor"\n')
    return p


def test_a_sweep_file_cannot_make_craneval_import_a_module(tmp_path, probe, capsys):
    args = ["sweep", str(_sweep_file(tmp_path)), "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"),
            "--task-fn", "harness.benchmarks.engine:fake_task", "--workers", "1"]
    for extra in (["--dry-run"], []):
        assert main(args + extra) == 2
        err = capsys.readouterr().err
        assert "module 'probe_pkg.sway' is not allowed" in err and "--allow-module 'probe_pkg.*'" in err, err
        assert not probe.exists() and not (tmp_path / "out").exists()
    assert main(args + ["--dry-run", "--allow-module", "probe_pkg.*"]) == 0
    assert probe.read_text() == "imported"
    assert ENV_ALLOW not in __import__("os").environ  # the policy ends with the command


def test_naming_the_module_on_the_command_line_allows_it(tmp_path, probe, capsys):
    p = tmp_path / "s.toml"
    p.write_text('base = "paper-lab"\n[set]\n"modules.stereo" = "harness.benchmarks.engine:FakeStereo"\n')
    assert main(["sweep", str(p), "--out", str(tmp_path / "out"), "--dry-run",
                 "--module", "sway=probe_pkg.sway:Sensor"]) == 0
    assert probe.exists()


def test_a_plan_json_cannot_make_report_or_gate_import_a_module(tmp_path, probe, capsys):
    """A results directory made with allowed modules, then its plan.json edited to name another:
    ``craneval report`` and ``gate --from-results`` refuse before importing anything."""
    sweep = tmp_path / "ok.toml"
    sweep.write_text('base = "paper-lab"\n[set]\n"modules.stereo" = "harness.benchmarks.engine:FakeStereo"\n'
                     '"modules.sway" = "harness.benchmarks.engine:FakeSway"\n')
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--cache", str(tmp_path / "cache"), "--workers", "1",
                 "--task-fn", "harness.benchmarks.engine:fake_task"]) == 0
    plan = json.loads((out / "plan.json").read_text())
    plan["sweep"]["set"]["modules.sway"] = "probe_pkg.sway:Sensor"
    (out / "plan.json").write_text(json.dumps(plan))
    capsys.readouterr()
    assert main(["report", str(out), "--cache", str(tmp_path / "cache")]) == 2
    assert "module 'probe_pkg.sway' is not allowed" in capsys.readouterr().err
    baseline = tmp_path / "b.json"
    baseline.write_text("{}")
    assert main(["gate", "--baseline", str(baseline), "--from-results", str(out)]) == 2
    assert "module 'probe_pkg.sway' is not allowed" in capsys.readouterr().err
    assert not probe.exists()


def test_the_default_allow_list_is_craneval_s_own():
    with trust_policy([]):
        assert is_allowed("sensors.sway") and is_allowed("harness.testing.injected")
        assert is_allowed("harness.benchmarks.engine") and not is_allowed("os") and not is_allowed("harness.cli")
    with trust_policy(["mycompany.*"]):
        assert is_allowed("mycompany.sway.v2") and not is_allowed("mycompanyx.sway")
