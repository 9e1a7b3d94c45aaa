"""``craneval map``: a tiny quick run writes every output; bad plans fail before any work."""
from __future__ import annotations

import json

import numpy as np

from harness.cli.main import main
from harness.metrics import get_metric

TINY = """preset = "paper-lab"
[stereo]
baseline_m = 0.15
[render]
resolution_scale = 0.5
[map]
cell_m = 0.05
x_range_m = [1.4, 3.2]
y_range_m = [1.8, 3.2]
stops = [[1.9, 1.6], [2.5, 1.6]]
[[objects.boxes]]
name = "crate"
position_m = [2.4, 2.5, 0.0]
size_m = [0.3, 0.3, 0.2]
"""


def test_quick_map_writes_maps_truth_summary_and_page(tmp_path, capsys):
    toml = tmp_path / "m.toml"
    toml.write_text(TINY)
    out = tmp_path / "out"
    assert main(["map", str(toml), "--out", str(out), "--quick"]) == 0
    for name in ("height.npy", "sigma.npy", "n_obs.npy", "height.png", "height.png.json", "height.ply",
                 "truth.npy", "seen.npy", "obstacles.npy", "map.png", "truth.png", "error.png", "coverage.png",
                 "summary.json", "index.html"):
        assert (out / name).is_file(), name
    s = json.loads((out / "summary.json").read_text())
    for k in s["metrics"]:
        get_metric(k)  # every name is in the registry
    assert len(s["pairs"]) + len(s["no_measurement"]) == 2
    truth = np.load(out / "truth.npy")
    assert np.nanmax(truth) == np.float32(0.2) or abs(float(np.nanmax(truth)) - 0.2) < 1e-5
    page = (out / "index.html").read_text()
    for name in ("map", "truth", "error", "coverage"):  # the page shows each image, and each is a real PNG
        assert f'src="{name}.png"' in page
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (out / f"{name}.png").stat().st_size > 5000
    assert s["true_obstacles"] == ["crate"] and s["objects"][0]["name"] == "crate"
    seen = np.load(out / "seen.npy")
    assert seen.any() and s["scan"]["seen_cells"] == int(seen.sum()) and s["metrics"]["map.unseen_known_share"] <= 0.01
    assert "craneval map: wrote" in capsys.readouterr().out


def test_unknown_plan_key_is_a_usage_error_and_writes_nothing(tmp_path, capsys):
    toml = tmp_path / "m.toml"
    toml.write_text(TINY.replace("cell_m = 0.05", "cell_m = 0.05\nraster = 3"))
    out = tmp_path / "out"
    assert main(["map", str(toml), "--out", str(out), "--quick"]) == 2
    assert "raster" in capsys.readouterr().err and not out.exists()
