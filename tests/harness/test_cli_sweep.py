"""``craneval sweep`` / ``craneval results``: exit 2 and nothing written for bad input; SIGKILL + --resume
gives the rows of an uninterrupted run."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from harness.cli.main import main
from harness.sweep.results import ResultsStore

REPO = Path(__file__).resolve().parents[2]
FAKE_SET = textwrap.dedent('''
    [set]
    "modules.stereo" = "harness.benchmarks.engine:FakeStereo"
    "modules.sway" = "harness.benchmarks.engine:FakeSway"
''')
GOOD = 'base = "paper-lab"\n' + FAKE_SET + textwrap.dedent('''
    [sampler]
    seeds_per_point = 2
    [[axes]]
    key = "stereo_sensor.read_noise_e"
    values = [2.0, 12.0]
''')
#: How long the SIGKILL test waits for the first records before it gives up [s].
KILL_WAIT_S = 60.0
#: Columns that describe what a task computed (not when, where or how fast).
RESULT_PREFIXES = ("task_id", "spec_hash", "render_key", "point", "replicate", "seed", "param.", "status",
                   "attempts", "error", "metric.", "count.")


def _stable(rows):
    return [{k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()
             if k.startswith(RESULT_PREFIXES)} for r in rows]


def _write(tmp_path, text, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _sweep_args(tmp_path, sweep: Path, *extra) -> list[str]:
    return ["sweep", str(sweep), "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"),
            "--task-fn", "harness.benchmarks.engine:fake_task", *extra]


BAD = {
    "unknown key": ('base = "paper-lab"\n[set]\n"render.sppp" = 4\n', [],
                    "render.sppp: unknown key (did you mean 'spp'?)"),
    "wrong type": (GOOD.replace("values = [2.0, 12.0]", 'values = [2.0, "loud"]'), [],
                   "axes[0] (stereo_sensor.read_noise_e) value 'loud': stereo_sensor.read_noise_e: got str 'loud'; "
                   "expected a number"),
    "out of range": (GOOD.replace("values = [2.0, 12.0]", "values = [2.0, -3.0]"), [],
                     "stereo_sensor.read_noise_e: -3.0 e- is out of range"),
    "bad toml": ('base = "paper-lab"\n[[axes]\nkey = 1\n', [], "not valid TOML"),
    "unknown sampler": (GOOD.replace("seeds_per_point = 2", 'kind = "sobol"'), [],
                        "sampler.kind: 'sobol' is not a sampler; expected one of 'grid', 'random', 'lhs'"),
    "missing base file": ('base = "nowhere/exp.toml"\n', [], "base: file not found"),
    "unknown module in file": (GOOD.replace("engine:FakeSway", "engine:FakeSwy"), [],
                               "modules.sway = 'harness.benchmarks.engine:FakeSwy': harness.benchmarks.engine "
                               "has no attribute 'FakeSwy' (did you mean 'FakeSway'?)"),
    "unknown module on command line": (GOOD.replace(FAKE_SET, ""), ["--module", "sway=mycompany.sway:Sensor"],
                                       "cannot import 'mycompany.sway' (no module named 'mycompany')"),
    "bad -s override": (GOOD, ["-s", "render.spp=0"], "render.spp: 0 is out of range"),
    "bad workers": (GOOD, ["--workers", "0"], "--workers must be at least 1"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_malformed_input_exits_2_names_the_problem_and_writes_nothing(tmp_path, capsys, case):
    text, extra, message = BAD[case]
    rc = main(_sweep_args(tmp_path, _write(tmp_path, text), *extra))
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("craneval sweep: error: ")
    assert message in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


def test_missing_sweep_file_exits_2(tmp_path, capsys):
    assert main(_sweep_args(tmp_path, tmp_path / "absent.toml")) == 2
    assert "file not found" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_sweep_results_and_csv(tmp_path, capsys):
    sweep = _write(tmp_path, GOOD)
    assert main(_sweep_args(tmp_path, sweep, "--dry-run")) == 0
    assert "4 tasks" in capsys.readouterr().out and not (tmp_path / "out").exists()
    assert main(_sweep_args(tmp_path, sweep, "--workers", "1")) == 0
    out = capsys.readouterr().out
    assert "4 tasks: ran 4 (4 ok, 0 failed)" in out and "renders 2, cache hits 2" in out
    assert main(["results", str(tmp_path / "out"), "--csv", str(tmp_path / "r.csv")]) == 0
    text = capsys.readouterr().out
    assert "tasks 4: 4 ok, 0 failed, 0 not run" in text and "fake.mean_dn" in text
    assert len((tmp_path / "r.csv").read_text().splitlines()) == 5
    assert main(_sweep_args(tmp_path, sweep)) == 2  # exists, no --resume
    assert "pass --resume" in capsys.readouterr().err


def test_results_of_a_directory_that_is_not_a_sweep_exits_2(tmp_path, capsys):
    assert main(["results", str(tmp_path)]) == 2
    assert "not a sweep's output directory" in capsys.readouterr().err


def _cli(tmp_path, sweep, *extra, **kw):
    cmd = [sys.executable, "-m", "harness.cli.main", "sweep", str(sweep), "--out", str(tmp_path / "out"),
           "--cache", str(tmp_path / "cache"), "--task-fn", "harness.benchmarks.engine:slow_fake_task",
           "--workers", "2", *extra]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, **kw)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"  # an orphan that exited but was not reaped yet is gone for our purposes


@pytest.mark.slow  # three sweeps, two of them CLI processes
def test_sigkill_then_resume_equals_an_uninterrupted_run(tmp_path):
    """kill -9 the sweep after a few records; its orphaned workers exit; --resume keeps every record
    written before the kill untouched, runs only the rest, and the rows equal an uninterrupted run's."""
    from harness.benchmarks.engine import FakeTask
    from harness.io.cache import RenderCache
    from harness.sweep.executor import InlineExecutor, run_sweep
    from harness.sweep.spec import load_sweep
    text = 'base = "paper-lab"\n' + FAKE_SET + textwrap.dedent('''
        [sampler]
        seeds_per_point = 4
        [[axes]]
        key = "stereo_sensor.read_noise_e"
        values = [2.0, 12.0, 30.0]
    ''')
    sweep = _write(tmp_path, text)
    proc = _cli(tmp_path, sweep)
    tasks_dir = tmp_path / "out" / "tasks"
    try:
        deadline = time.monotonic() + KILL_WAIT_S
        while time.monotonic() < deadline:
            if tasks_dir.is_dir() and len(list(tasks_dir.glob("*.json"))) >= 3:
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.02)
        else:
            pytest.fail("the sweep wrote no records in time")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        before = {p.name: p.read_text() for p in tasks_dir.glob("*.json")}
        workers = {json.loads(t)["details"]["pid"] for t in before.values()}
        deadline = time.monotonic() + 10.0
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(_alive(pid) for pid in workers), "orphaned workers kept running"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert 3 <= len(before) < 12, "the kill came too late to test anything"
    assert not (tmp_path / "out" / "results.parquet").exists()
    resumed = _cli(tmp_path, sweep, "--resume")
    out, err = resumed.communicate(timeout=120)
    assert resumed.returncode == 0, err
    assert f"12 tasks, {len(before)} done before: ran {12 - len(before)} (" in out, out
    after = {p.name: p.read_text() for p in tasks_dir.glob("*.json")}
    assert {k: after[k] for k in before} == before  # nothing finished was run again
    # The uninterrupted reference: same sweep and task outputs, run in this process.
    run_sweep(load_sweep(sweep), tmp_path / "ref", executor=InlineExecutor(), cache=RenderCache(tmp_path / "c2"),
              task_fn=FakeTask())
    got, want = ResultsStore(tmp_path / "out").rows(), ResultsStore(tmp_path / "ref").rows()
    assert len(got) == 12 and len({r["task_id"] for r in got}) == 12
    assert _stable(got) == _stable(want)
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert [t["task_id"] for t in plan["tasks"]] == [r["task_id"] for r in got]


def test_a_sweep_with_failed_tasks_exits_1_and_its_report_says_so_at_the_top(tmp_path, capsys):
    """Failed tasks are recorded, the rest run, and the command exits 1 (before: it exited 0);
    the report's first lines carry a banner with the count."""
    sweep = _write(tmp_path, GOOD)
    args = ["sweep", str(sweep), "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"),
            "--workers", "1", "--task-fn", "harness.testing.faults:failing_fake_task"]
    assert main(args) == 1
    captured = capsys.readouterr()
    assert "4 tasks: ran 4 (2 ok, 2 failed)" in captured.out
    assert "craneval sweep: 2 of 4 tasks failed" in captured.err
    page = (tmp_path / "out" / "index.html").read_text()
    head = page[page.index("<h1>"):page.index("<nav>")]
    assert 'class="banner bad"' in head and "2 of 4 tasks failed" in head
    assert main(args + ["--resume"]) == 1   # still failed: the sweep has not succeeded
    assert "2 of 4 tasks failed" in capsys.readouterr().err


def test_a_scheduler_without_workers_exits_3_and_writes_nothing(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    sweep = _write(tmp_path, GOOD)
    with distributed.LocalCluster(n_workers=0, processes=True, dashboard_address=None, host="127.0.0.1",
                                  silence_logs=40) as cluster:
        rc = main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"),
                   "--task-fn", "harness.benchmarks.engine:fake_task", "--scheduler", cluster.scheduler_address,
                   "--worker-wait-s", "1"])
    err = capsys.readouterr().err
    assert rc == 3, err
    assert "no Dask worker joined within 1 s" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
