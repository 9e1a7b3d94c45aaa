"""Usage errors exit 2 with one message, before any work: unreadable input files, outputs
that cannot be written, bad numeric flags, a scheduler address that is not Dask, a cache that is a file.

Each command's work is replaced by a function that fails the test if it is reached, so "before any
work" is checked, not assumed.
"""
from __future__ import annotations

import os
import socket
import textwrap
import threading
import time
from pathlib import Path

import pytest

from harness.cli.main import main
from harness.errors import UsageError
from harness.io.atomic import atomic_directory

PRESET = str(Path(__file__).resolve().parents[2] / "scenes/presets/paper-lab.toml")
FAKE_TASK = "harness.benchmarks.engine:fake_task"
SWEEP = 'base = "paper-lab"\n' + textwrap.dedent('''
    [set]
    "modules.stereo" = "harness.benchmarks.engine:FakeStereo"
    "modules.sway" = "harness.benchmarks.engine:FakeSway"
    [sampler]
    seeds_per_point = 1
    [[axes]]
    key = "stereo_sensor.read_noise_e"
    values = [2.0, 12.0]
''')
#: Bytes that are not UTF-8 (a stray binary file given as a scenario).
BINARY = b"\x89PNG\r\n\x1a\n\xff\xfe\x00\x00binary"
#: The longest a refusal may take: the checks read files and stat paths, nothing more [s].
FAST_S = 10.0


def _rc(argv: list[str]) -> int:
    """``main``'s exit status, whether it returns it or argparse exits."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


@pytest.fixture
def no_work(monkeypatch):
    """Make rendering, sweeping and the gate's suite fail the test if any of them is reached."""
    def reached(*a, **k):
        raise AssertionError("the command started its work before checking its arguments")
    import harness.cli.gate
    import harness.render.hall
    import harness.sweep.executor
    monkeypatch.setattr(harness.render.hall, "HallRenderer", reached)
    monkeypatch.setattr(harness.sweep.executor, "run_sweep", reached)
    monkeypatch.setattr(harness.cli.gate, "run_suite", reached)
    import harness.cli.paper
    monkeypatch.setattr(harness.cli.paper, "run_paper", reached)


@pytest.fixture
def a_file(tmp_path) -> Path:
    f = tmp_path / "plain-file"
    f.write_text("not a directory\n")
    return f


@pytest.mark.parametrize("command", ["render", "sweep", "gate", "adequacy"])
def test_a_binary_input_file_exits_2_naming_the_file(tmp_path, capsys, command, no_work):
    bad = tmp_path / "binary.toml"
    bad.write_bytes(BINARY)
    argv = {"render": ["render", str(bad), "--out", str(tmp_path / "o")],
            "adequacy": ["adequacy", str(bad)],
            "sweep": ["sweep", str(bad), "--out", str(tmp_path / "o"), "--task-fn", FAKE_TASK],
            "gate": ["gate", "--baseline", str(tmp_path / "b.json"), "--suite", str(bad), "--update-baseline"]}
    assert _rc(argv[command]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "UTF-8" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def _out_cases(tmp_path: Path, under_file: Path) -> dict[str, list[str]]:
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP)
    target = str(under_file / "x")
    gate = ["gate", "--baseline", str(tmp_path / "b.json"), "--suite", str(sweep), "--task-fn", FAKE_TASK,
            "--cache", str(tmp_path / "cache")]
    return {
        "render --out": ["render", PRESET, "--out", target],
        "paper --out": ["paper", "--out", target, "--quick"],
        "sweep --out": ["sweep", str(sweep), "--out", target, "--task-fn", FAKE_TASK,
                        "--cache", str(tmp_path / "cache")],
        "gate --out": gate + ["--update-baseline", "--out", target],
        "gate --update-baseline": ["gate", "--baseline", target, "--suite", str(sweep), "--task-fn", FAKE_TASK,
                                   "--update-baseline"],
        "gate --junit": gate + ["--junit", target],
        "gate --markdown": gate + ["--markdown", target],
        "sweep --cache": ["sweep", str(sweep), "--out", str(tmp_path / "o"), "--task-fn", FAKE_TASK,
                          "--cache", str(under_file)],
        "gate --cache": ["gate", "--baseline", str(tmp_path / "b.json"), "--suite", str(sweep),
                         "--update-baseline", "--cache", str(under_file)],
    }


@pytest.mark.parametrize("case", ["render --out", "paper --out", "sweep --out", "gate --out",
                                  "gate --update-baseline", "gate --junit", "gate --markdown",
                                  "sweep --cache", "gate --cache"])
def test_an_output_under_a_file_exits_2_before_any_work(tmp_path, capsys, a_file, no_work, case):
    if case.startswith("gate --junit") or case.startswith("gate --markdown"):
        (tmp_path / "b.json").write_text("{}")  # never read: the outputs are checked first
    t0 = time.perf_counter()
    assert _rc(_out_cases(tmp_path, a_file)[case]) == 2
    assert time.perf_counter() - t0 < FAST_S
    err = capsys.readouterr().err
    option = "--baseline" if case == "gate --update-baseline" else case.split()[1]
    assert option in err and str(a_file) in err and "not a directory" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_results_csv_under_a_file_exits_2_before_printing(tmp_path, capsys, a_file):
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP)
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o"), "--task-fn", FAKE_TASK,
                 "--cache", str(tmp_path / "cache"), "--workers", "1"]) == 0
    capsys.readouterr()
    assert _rc(["results", str(tmp_path / "o"), "--csv", str(a_file / "rows.csv")]) == 2
    cap = capsys.readouterr()
    assert "--csv" in cap.err and str(a_file) in cap.err and cap.out == ""


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere: permissions cannot be tested")
def test_an_unwritable_out_exits_2(tmp_path, capsys, no_work):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    assert _rc(["render", PRESET, "--out", str(locked / "x")]) == 2
    assert "cannot write" in capsys.readouterr().err


@pytest.mark.parametrize("where", [".", "..", "cwd", "parent"])
def test_render_into_the_current_directory_or_a_parent_is_refused(tmp_path, capsys, monkeypatch, no_work,
                                                                  where):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    out = {".": ".", "..": "..", "cwd": str(work), "parent": str(tmp_path)}[where]
    assert _rc(["render", PRESET, "--out", out, "--force"]) == 2
    assert "current directory" in capsys.readouterr().err
    assert not [p for p in tmp_path.rglob("*partial*")]


def test_atomic_directory_refuses_the_cwd_and_never_leaves_a_partial_directory(tmp_path, monkeypatch):
    """The writer's own defence, below the command line: `.` cannot be renamed away."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(UsageError, match="current directory"):
        with atomic_directory(".", overwrite=True) as tmp:
            (tmp / "f").write_text("x")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["nan", "inf", "-1", "0"])
def test_cache_size_must_be_a_finite_positive_number(tmp_path, capsys, value, no_work):
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP)
    assert _rc(["sweep", str(sweep), "--out", str(tmp_path / "o"), "--task-fn", FAKE_TASK,
                "--cache-size-gib", value]) == 2
    err = capsys.readouterr().err
    assert "--cache-size-gib" in err and value in err and "Traceback" not in err


class _GarbageServer:
    """A TCP service on 127.0.0.1 that answers every connection with bytes that are not Dask's."""

    def __init__(self):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.sock.settimeout(0.2)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        conns = []
        while not self.stop.is_set():
            try:
                c, _ = self.sock.accept()
            except OSError:
                continue
            conns.append(c)
            try:
                c.sendall(b"SSH-2.0-OpenSSH_9.6\r\n" + b"\xff" * 64)
            except OSError:
                pass
        for c in conns:
            c.close()
        self.sock.close()

    def close(self):
        self.stop.set()
        self.thread.join(5)


def test_a_scheduler_address_that_is_not_dask_exits_2_quickly(tmp_path, capsys):
    pytest.importorskip("distributed")
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP)
    server = _GarbageServer()
    try:
        t0 = time.perf_counter()
        rc = _rc(["sweep", str(sweep), "--out", str(tmp_path / "o"), "--task-fn", FAKE_TASK,
                  "--cache", str(tmp_path / "cache"), "--scheduler", f"tcp://127.0.0.1:{server.port}"])
        elapsed_s = time.perf_counter() - t0
    finally:
        server.close()
    err = capsys.readouterr().err
    assert rc in (2, 3), err
    assert f"127.0.0.1:{server.port}" in err and "not a Dask scheduler" in err and "Traceback" not in err
    assert elapsed_s < 45.0
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["render", "paper", "evaluate", "map", "loop"])
def test_an_existing_out_without_force_exits_2_before_any_work(tmp_path, capsys, monkeypatch, no_work, command):
    """Every command that writes an output directory whole refuses one that exists, before it renders."""
    import harness.cli.evaluate
    import harness.mapping.run
    import harness.loop.move
    def reached(*a, **k):
        raise AssertionError("the command started its work before checking --out")
    monkeypatch.setattr(harness.cli.evaluate, "run_evaluate", reached)
    monkeypatch.setattr(harness.mapping.run, "run_map", reached)
    monkeypatch.setattr(harness.loop.move, "run_move", reached)
    out = tmp_path / "o"
    out.mkdir()
    (out / "kept.txt").write_text("a user's earlier result\n")
    scenario = {"paper": [], "map": ["scenes/mapping/paper-lab-objects.toml"]}.get(command, [PRESET])
    assert _rc([command, *scenario, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out} already exists; pass --force" in err and "Traceback" not in err
    assert (out / "kept.txt").read_text() == "a user's earlier result\n"
