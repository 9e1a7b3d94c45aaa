"""``craneval evaluate`` end to end at a tiny scale: any scenario, any number of markers, the keys
that README "summary.json (craneval evaluate)" documents, strict JSON, an atomic directory."""
from __future__ import annotations

import csv
import json
import re
from dataclasses import replace
from pathlib import Path

import pytest

from harness.cli.main import main
from harness.evaluate import plan
from harness.metrics import METRICS

ROOT = Path(__file__).resolve().parents[2]
#: Tiny: 2 pairs, 3 sway frames, 0.2 resolution, 1 spp (the modules mostly find nothing; the keys
#: must hold whatever was measured).
TINY = ["-s", "render.resolution_scale=0.2", "-s", "render.spp=1", "-s", "sway_sequence.timing.n_frames=3"]
TINY_PLAN = replace(plan.PLANS["quick"], stereo_pairs=2)

TWO_MARKERS = """preset = "paper-lab"
[markers]
square_m = 0.04
squares = [4, 3]
pedestal_m = [0.2, 0.2]
markers = [{range_m = 2.0, image_target_px = [200.0, 240.0]}, {range_m = 2.4, image_target_px = [450.0, 300.0]}]
"""


def _run(tmp: Path, scenario: Path, name: str) -> Path:
    out = tmp / name
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(plan.PLANS, "quick", TINY_PLAN)
        rc = main(["evaluate", str(scenario), "--quick", "--out", str(out), *TINY])
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def paper_lab_run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("evaluate"), ROOT / "scenes/presets/paper-lab.toml", "paper-lab")


@pytest.fixture(scope="module")
def two_marker_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("evaluate2")
    scn = tmp / "two.toml"
    scn.write_text(TWO_MARKERS)
    return _run(tmp, scn, "two")


def _strict_json(path: Path) -> dict:
    def refuse(name):
        raise ValueError(f"{path.name} holds {name}, which is not JSON")
    return json.loads(path.read_text(), parse_constant=refuse)


def documented_keys() -> list[str]:
    """Every key path of the README's evaluate table (first column, comma lists expanded)."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## `summary.json` (`craneval evaluate`)", 1)[1].split("\n## ", 1)[0]
    keys = []
    for line in section.splitlines():
        if not line.startswith("| `"):
            continue
        names = re.findall(r"`([^`]+)`", line.split("|")[1])
        prefix = names[0].rsplit(".", 1)[0] + "." if "." in names[0] else ""
        keys += [names[0]] + [n if "." in n else prefix + n for n in names[1:]]
    return keys


def _lookup(obj, path: str):
    for part in path.split("."):
        if part.endswith("[]"):
            obj = obj[part[:-2]]
            assert isinstance(obj, list) and obj, path
            obj = obj[0]
        else:
            obj = obj[part]
    return obj


def _missing_keys(s: dict, keys: list[str]) -> list[str]:
    missing = []
    for k in keys:
        try:
            _lookup(s, k)
        except (KeyError, TypeError, IndexError):
            missing.append(k)
    return missing


def test_summary_has_every_documented_key(paper_lab_run):
    s = _strict_json(paper_lab_run / "summary.json")
    keys = documented_keys()
    assert len(keys) > 40
    # without the down-looking rig its section is null (its keys: test_the_rig_reports_the_2_axis_sensor...)
    assert s["sway2d"] is None and s["timing"]["sway2d_stage_s"] is None
    assert not _missing_keys(s, [k for k in keys if not k.startswith("sway2d.")])
    # and every top-level key is documented
    assert set(s) <= {k.split(".")[0].removesuffix("[]") for k in keys}


#: The rig on, one pair, 6 frames of the plan's 2-axis free sway (5 deg x, 3 deg y) at a quarter of
#: the quick plan's half resolution (the rig's camera 80x60, the side camera 80x60), 4 spp.
RIG = ["-s", "downlook.enabled=true", "-s", "render.resolution_scale=0.25", "-s", "render.spp=4",
       "-s", "sway_sequence.timing.n_frames=6"]


@pytest.fixture(scope="module")
def rig_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("evaluate_rig") / "rig"
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(plan.PLANS, "quick", replace(plan.PLANS["quick"], stereo_pairs=1))
        assert main(["evaluate", str(ROOT / "scenes/presets/paper-lab.toml"), "--quick", "--out", str(out), *RIG]) == 0
    return out


def test_the_rig_reports_the_2_axis_sensor_beside_the_side_camera(rig_run):
    s = _strict_json(rig_run / "summary.json")
    assert not _missing_keys(s, documented_keys())
    d = s["sway2d"]
    assert d["frames"] == 6 and s["sway"]["frames"] == 6
    # the plan's free sway is a 2-axis one where the rig is on
    assert d["true_sway_x_range_deg"][1] == pytest.approx(5.0) and d["true_sway_y_range_deg"][1] == pytest.approx(3.0)
    assert s["sway"]["true_sway_y_range_deg"][1] == pytest.approx(3.0)
    assert d["dropouts"] == 0, d["no_measurement"]
    assert set(d["metrics"]) == {k for k in METRICS if k.startswith("sway2d.")}
    # why the rig exists: theta_y alone moves the side camera's rope by more than 5x the 2-axis sensor's error
    m = d["metrics"]
    assert max(m["sway2d.rmse_x_deg"], m["sway2d.rmse_y_deg"]) < d["side_camera"]["cross_axis_max_abs_deg"] / 5
    page = (rig_run / "index.html").read_text()
    assert 'src="sway2d.png"' in page and 'src="inputs/downlook/frame_0000_dn.png"' in page
    with open(rig_run / "sway2d_series.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and all(r["sway_x_est_deg"] for r in rows)


def test_summary_counts_and_provenance(paper_lab_run):
    s = _strict_json(paper_lab_run / "summary.json")
    assert s["format_version"] == 1 and s["kind"] == "craneval evaluate"
    assert s["scenario"]["markers"] == 6 and len(s["stereo"]["pairs"]) == 2
    assert [c["seed"] for c in s["provenance"]["stereo_conditions"]] == [0, 1]
    assert s["sway"]["frames"] == 3 and 0 <= s["sway"]["dropouts"] <= 3
    assert s["provenance"]["software"]["mitsuba"] and s["provenance"]["started_at"]
    # the tiny render is scaled 0.2: exposures shrink by 0.04 so DN levels stay the full-resolution ones
    assert s["provenance"]["stereo_conditions"][0]["exposure_s"] == pytest.approx(0.04 * 0.01)   # paper-lab: 10 ms
    missing = [n for n in s["files"] if not (paper_lab_run / n).is_file()]
    assert not missing and (paper_lab_run / "index.html").is_file()
    page = (paper_lab_run / "index.html").read_text()
    assert all(f'src="{n}"' in page for n in ("marker_errors.png", "sway.png", "inputs/stereo/pair_00_view0_dn.png"))


def test_any_number_of_markers(two_marker_run):
    s = _strict_json(two_marker_run / "summary.json")
    assert s["scenario"]["markers"] == 2 and s["stereo"]["markers"]["markers"] == 2
    assert [m["id"] for m in s["stereo"]["per_marker"]] == [1, 2]
    with open(two_marker_run / "stereo_markers.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted((r["pair"], r["marker"]) for r in rows) == [("0", "1"), ("0", "2"), ("1", "1"), ("1", "2")]


@pytest.mark.parametrize("preset", ["industrial-bay", "coil-store"])
def test_other_halls_evaluate_with_the_documented_keys(preset, tmp_path):
    path = ROOT / f"scenes/presets/{preset}.toml"
    if not path.is_file():
        pytest.skip(f"{preset} preset not on this branch yet")
    out = _run(tmp_path, path, preset)
    s = _strict_json(out / "summary.json")
    assert not _missing_keys(s, [k for k in documented_keys() if not k.startswith("sway2d.")])
    assert s["scenario"]["name"] == preset or s["scenario"]["file"].endswith(f"{preset}.toml")


def test_a_bad_scenario_key_exits_2_and_writes_nothing(tmp_path, capsys):
    scn = tmp_path / "bad.toml"
    scn.write_text('preset = "paper-lab"\n[render]\nspp = 0\n')
    out = tmp_path / "out"
    assert main(["evaluate", str(scn), "--quick", "--out", str(out)]) == 2
    assert "render.spp" in capsys.readouterr().err and not out.exists()
