"""``craneval render`` and ``doctor`` from a user's side: errors exit 2 and write nothing."""
from __future__ import annotations

import json
import subprocess
import sys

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


@pytest.mark.parametrize("delay_s", [1.0, 2.5, 4.0])
def test_killed_render_never_leaves_a_half_written_dataset(tmp_path, delay_s):
    """SIGKILL at several moments: the output is either absent or complete, never partial."""
    import time
    out = tmp_path / "ds"
    p = subprocess.Popen([sys.executable, "-m", "harness.cli.main", "render", "scenes/presets/paper-lab.toml",
                          "--out", str(out), *TINY], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(delay_s)
    p.kill()
    p.wait()
    if out.exists():
        manifest = json.loads((out / "manifest.json").read_text())
        assert all((out / name).is_file() for name in manifest["files"])


def test_doctor_reports_the_backend(capsys):
    assert main(["doctor"]) == 0
    text = capsys.readouterr().out
    assert "backend" in text and "mitsuba        3.9.1" in text
