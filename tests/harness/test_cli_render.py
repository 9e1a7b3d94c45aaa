"""``craneval render`` and ``doctor`` from a user's side: errors exit 2 and write nothing."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from harness.cli.main import main

TINY = ["-s", "render.resolution_scale=0.1", "-s", "render.spp=4"]


def test_bad_scenario_exits_2_listing_every_problem_and_writes_nothing(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text('preset = "paper-lab"\n[render]\nspp = 0\nbogus = 1\n[haze]\nvisibility_m = -5.0\n')
    out = tmp_path / "out"
    assert main(["render", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "render.spp" in err and "render.bogus" in err and "haze.visibility_m" in err
    assert not out.exists() and list(tmp_path.iterdir()) == [f]


def test_bad_override_and_missing_file_exit_2(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["render", "scenes/presets/paper-lab.toml", "--out", str(out), "-s", "render.spp"]) == 2
    assert main(["render", str(tmp_path / "none.toml"), "--out", str(out)]) == 2
    assert "file not found" in capsys.readouterr().err
    assert not out.exists()


def test_render_writes_the_documented_layout(tmp_path):
    out = tmp_path / "ds"
    assert main(["render", "scenes/presets/paper-lab.toml", "--out", str(out), *TINY]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    for name in manifest["files"]:
        assert (out / name).is_file(), name
    assert manifest["integrator"].startswith("DiffusePath[max_depth=2")  # clear air, the default depth
    listed = set(manifest["files"]) | {"manifest.json"}
    on_disk = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()}
    assert on_disk == listed
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "temporary directory left behind"
    # A second run without --force refuses and leaves the first intact.
    stamp = (out / "manifest.json").stat().st_mtime_ns
    assert main(["render", "scenes/presets/paper-lab.toml", "--out", str(out), *TINY]) == 2
    assert (out / "manifest.json").stat().st_mtime_ns == stamp


#: A ``craneval render`` that parks itself at one stage of writing the dataset and says so in a file,
#: so that the test kills it there, not at a moment a sleep guessed.
_PAUSED_RENDER = """
import sys, time
from pathlib import Path
import harness.io.dataset as dataset
from harness.cli.main import main

stage, marker = sys.argv[1], Path(sys.argv[2])
name, when = {"before writing": ("write_dataset", lambda *a, **k: True),
              "first EXR": ("write_exr", lambda *a, **k: True),
              "manifest": ("write_json", lambda path, data: Path(path).name == "manifest.json")}[stage]
original = getattr(dataset, name)

def paused(*a, **k):
    if when(*a, **k):
        marker.write_text(stage)
        time.sleep(600)  # parked until the test kills it
    return original(*a, **k)

setattr(dataset, name, paused)
sys.exit(main(sys.argv[3:]))
"""
#: How long the kill test waits for the render to reach its stage.
KILL_TEST_DEADLINE_S = 300.0


@pytest.mark.parametrize("stage", [pytest.param("before writing", marks=pytest.mark.slow),
                                   pytest.param("first EXR", marks=pytest.mark.slow), "manifest"])
def test_killed_render_never_leaves_a_half_written_dataset(tmp_path, stage):
    """SIGKILL before and while the dataset is written: the output directory is absent, and what was
    written lies under the temporary name (proof that the kill came mid-write, not after the end)."""
    out, marker = tmp_path / "ds", tmp_path / "paused"
    p = subprocess.Popen([sys.executable, "-c", _PAUSED_RENDER, stage, str(marker), "render",
                          "scenes/presets/paper-lab.toml", "--out", str(out), *TINY],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + KILL_TEST_DEADLINE_S
        while not marker.exists():
            assert p.poll() is None, f"the render exited ({p.returncode}) before reaching {stage!r}"
            assert time.monotonic() < end, f"the render did not reach {stage!r} in {KILL_TEST_DEADLINE_S} s"
            time.sleep(0.05)
        p.kill()
        p.wait(KILL_TEST_DEADLINE_S)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == -signal.SIGKILL and marker.read_text() == stage
    assert not out.exists()
    partial = [d for d in tmp_path.iterdir() if d.name.startswith(".ds.partial-")]
    if stage == "before writing":
        assert partial == []
        return
    assert len(partial) == 1
    written = {str(f.relative_to(partial[0])) for f in partial[0].rglob("*") if f.is_file()}
    exrs = {f for f in written if f.endswith(".exr")}
    if stage == "first EXR":
        assert {"scenario.json", "objects.json"} <= written and not exrs
    else:
        assert {"stereo/view0.exr", "stereo/pair_truth.exr", "sway/frame_0000.exr"} <= exrs
        assert "manifest.json" not in written


def test_doctor_reports_the_backend(capsys):
    assert main(["doctor"]) == 0
    text = capsys.readouterr().out
    assert "backend" in text and "mitsuba        3.9.1" in text
