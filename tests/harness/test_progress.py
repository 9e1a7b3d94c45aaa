"""Progress off a terminal (CI logs, ``| tee``): plain lines at a modest rate, with n/N, elapsed and ETA
(tqdm was switched off there, so a sweep, the gate and the report phase printed nothing)."""
from __future__ import annotations

import io
import re
import textwrap

from harness.cli.main import main
from harness.progress import PLAIN_EVERY_S, Progress

FAKE_TASK = "harness.benchmarks.engine:fake_task"
SWEEP = 'base = "paper-lab"\n' + textwrap.dedent('''
    [set]
    "modules.stereo" = "harness.benchmarks.engine:FakeStereo"
    "modules.sway" = "harness.benchmarks.engine:FakeSway"
    [sampler]
    seeds_per_point = 10
    [[axes]]
    key = "stereo_sensor.read_noise_e"
    values = [2.0, 12.0]
''')


class _Clock:
    """A clock the test moves: ``t`` [s]."""

    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_a_line_per_tenth_of_the_work_with_elapsed_and_eta():
    out = io.StringIO()
    clock = _Clock()
    with Progress(20, "craneval sweep s", file=out, clock=clock) as bar:
        for _ in range(20):
            clock.t += 1.0
            bar.update(1, failed=0)
    lines = out.getvalue().splitlines()
    assert len(lines) == 11  # the start, then every 2 of 20 tasks
    assert lines[0] == "craneval sweep s: 0/20 tasks (0 %), elapsed 0s"
    assert lines[5] == "craneval sweep s: 10/20 tasks (50 %), failed 0, elapsed 10s, ETA 10s"
    assert lines[-1].startswith("craneval sweep s: 20/20 tasks (100 %)") and "ETA" not in lines[-1]


def test_slow_steps_print_at_least_every_30_s_and_a_resume_counts_only_its_own_rate():
    out = io.StringIO()
    clock = _Clock()
    bar = Progress(1000, "x", initial=500, file=out, clock=clock)
    for _ in range(4):
        clock.t += PLAIN_EVERY_S / 2 + 0.1
        bar.update(1)
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 + 2  # the start, then every second step (each 15.1 s apart)
    assert lines[-1] == "x: 504/1000 tasks (50 %), elapsed 1m00s, ETA 2h04m"  # 4 x 15.1 s; 496 left at 15.1 s


def test_a_terminal_gets_the_bar_not_lines():
    out = io.StringIO()
    with Progress(3, "x", file=out, terminal=True) as bar:
        bar.update(3)
    assert "\r" in out.getvalue() and "tasks (" not in out.getvalue()


def test_sweep_and_its_report_print_progress_lines_off_a_terminal(tmp_path, capsys):
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP)
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o"), "--task-fn", FAKE_TASK,
                 "--cache", str(tmp_path / "cache"), "--workers", "1"]) == 0
    err = capsys.readouterr().err
    assert re.search(r"^craneval sweep s: 10/20 tasks \(50 %\), failed 0, renders \d+, elapsed \S+, ETA \S+$",
                     err, re.M), err
    assert re.search(r"^craneval report \(setup\): 9/9 steps \(100 %\), elapsed \S+$", err, re.M), err
    assert main(["report", str(tmp_path / "o"), "--cache", str(tmp_path / "cache")]) == 0
    assert "craneval report (gallery): " in capsys.readouterr().err
