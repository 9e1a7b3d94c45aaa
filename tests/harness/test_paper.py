"""``craneval paper`` end to end at a tiny scale, and the statistics behind its tables.

The run renders at resolution scale 0.2 with 1 spp, so the modules mostly find nothing: that is
the point for the summary checks, which must hold (finite, in their units) whatever was measured.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from harness.cli.main import main
from harness.errors import UsageError
from harness.paper import plan, stats

#: Small enough for CI (seconds), big enough to exercise both rails, several pairs and frames.
TINY_PLAN = replace(plan.PLANS["quick"], name="tiny", stereo_pairs=2, stereo_spp=1, stereo_resolution_scale=0.2,
                    sway_frames=3, sway_spp=1, sway_resolution_scale=0.2, timing_frames=20)
#: Units the summary promises, as plausibility bounds: ranges in metres inside the hall, rates in [0, 1].
HALL_DIAGONAL_M = 12.5
#: An RMSE of an angle series cannot exceed this many degrees (sway is limited to +-60 deg).
MAX_SWAY_ERROR_DEG = 120.0
#: Agreement with values computed by hand in the unit tests below.
TOL = 1e-12

#: Wall-clock time [s since the epoch] just before and after the module's run (``run_dir``).
RUN_TIMES: dict[str, float] = {}
#: ``started_at`` has whole seconds; the command's own start is a few ms after the fixture's [s].
STARTED_AT_SLACK_S = 1.5

_VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper") / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(plan.PLANS, "quick", TINY_PLAN)
        RUN_TIMES["before"] = time.time()
        rc = main(["paper", "--out", str(out), "--quick"])
        RUN_TIMES["after"] = time.time()
    assert rc == 0
    return out


def test_provenance_says_when_the_run_started_and_with_which_software(run_dir):
    """``started_at`` used to be the end time, and the versions of OpenCV, NumPy and craneval were missing."""
    from datetime import datetime
    pv = _strict_json(run_dir / "summary.json")["provenance"]
    started = datetime.strptime(pv["started_at"], "%Y-%m-%dT%H:%M:%S%z").timestamp()
    assert RUN_TIMES["before"] - STARTED_AT_SLACK_S <= started <= RUN_TIMES["before"] + STARTED_AT_SLACK_S
    assert started + pv["wall_s"] <= RUN_TIMES["after"] + STARTED_AT_SLACK_S
    from harness.provenance import software_versions
    assert pv["software"] == software_versions()
    assert all(pv["software"][k] for k in ("craneval", "opencv", "numpy", "mitsuba", "drjit", "python"))


def _strict_json(path: Path) -> dict:
    def refuse(name):
        raise ValueError(f"{path.name} holds {name}, which is not finite JSON")
    return json.loads(path.read_text(), parse_constant=refuse)


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def test_summary_has_the_documented_keys_with_finite_values_in_their_units(run_dir):
    """The keys of README "summary.json", for both modes, finite and physically plausible."""
    s = _strict_json(run_dir / "summary.json")
    for mode in ("paper", "refined"):
        for table in (s["stereo"][mode], s["stereo"][mode]["rotated"]):
            assert [m["id"] for m in table["markers"]] == [1, 2, 3, 4, 5, 6]
            for m in table["markers"]:
                for key in ("range_true_m", "range_paper_m", "range_est_m", "uncertainty_m"):
                    assert _finite(m[key]), (mode, m["id"], key, m[key])
                    assert 0.0 <= m[key] <= HALL_DIAGONAL_M, (mode, m["id"], key, m[key])
                assert m["range_paper_m"] == next(p.range_est_m for p in plan.PAPER_TAB2 if p.id == m["id"])
                assert 0 <= m["pairs_found"] <= m["pairs"] == TINY_PLAN.stereo_pairs
            assert _finite(table["rms_rel_pct"]) and table["rms_rel_pct"] >= 0
        sw = s["sway"][mode]
        for key in ("rmse_deg", "bias_deg", "max_abs_deg", "dropout_rate"):
            assert _finite(sw[key]), (mode, key, sw[key])
        assert 0.0 <= sw["dropout_rate"] <= 1.0
        assert 0.0 <= sw["rmse_deg"] <= MAX_SWAY_ERROR_DEG and abs(sw["bias_deg"]) <= sw["max_abs_deg"] + TOL
        assert sw["frames"] == TINY_PLAN.sway_frames
        assert sw["frames_measured"] == round((1 - sw["dropout_rate"]) * sw["frames"])
        if sw["frames_measured"] < sw["frames"]:  # every dropout is counted with its reason
            assert sum(sw["failures"].values()) == sw["frames"] - sw["frames_measured"]
        tm = s["timing"][mode]
        for key in ("sway_ms_per_frame_median", "stereo_ms_per_pair_median"):
            assert _finite(tm[key]) and tm[key] > 0, (mode, key, tm[key])
        assert tm["sway_ms_per_frame"]["n"] == TINY_PLAN.timing_frames
    prov = s["provenance"]
    assert prov["backend"]["variant"] and prov["git"]["commit"]
    assert [c["seed"] for c in prov["stereo_conditions"]] == [0, 1, 0, 1]
    assert all(any(o.startswith("seed=") for o in c["overrides"]) for c in prov["stereo_conditions"])


def test_summary_lists_only_files_that_exist(run_dir):
    s = _strict_json(run_dir / "summary.json")
    missing = [name for name in s["files"] if not (run_dir / name).is_file()]
    assert not missing
    assert any(n.endswith(".exr") for n in s["files"]) and any(n.endswith("_dn.png") for n in s["files"])


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.stack, self.problems, self.refs = [], [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.refs.append(a.get("src"))
        if tag == "a" and not (a.get("href") or "").startswith(("#", "http:", "https:")):
            self.refs.append(a.get("href"))
        if tag not in _VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.problems.append(f"</{tag}> closes <{self.stack[-1] if self.stack else 'nothing'}>")
        else:
            self.stack.pop()


def test_index_html_is_well_formed_and_every_reference_exists(run_dir):
    page = _Page()
    page.feed((run_dir / "index.html").read_text(encoding="utf-8"))
    page.close()
    assert not page.problems and not page.stack, (page.problems, page.stack)
    assert page.refs, "the page references its figures and inputs"
    missing = [r for r in page.refs if not r or not (run_dir / r).is_file()]
    assert not missing
    assert {"fig4_uncertainty.png", "fig7_sway.png", "summary.json"} <= set(page.refs)


def test_a_second_run_without_force_exits_2_and_keeps_the_first(run_dir, capsys):
    before = {p.relative_to(run_dir): p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}
    assert main(["paper", "--out", str(run_dir), "--quick"]) == 2
    assert "--force" in capsys.readouterr().err
    after = {p.relative_to(run_dir): p.read_bytes() for p in run_dir.rglob("*") if p.is_file()}
    assert after == before
    assert not [p for p in run_dir.parent.iterdir() if p.name.startswith(f".{run_dir.name}.")]


@pytest.mark.slow  # a second run of the paper job
def test_force_replaces_the_directory(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "stale.txt").write_text("from an earlier run")
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(plan.PLANS, "quick", replace(TINY_PLAN, stereo_pairs=1, sway_frames=1))
        assert main(["paper", "--out", str(out), "--quick", "--force"]) == 0
    assert not (out / "stale.txt").exists() and (out / "index.html").is_file()


# --- the statistics ------------------------------------------------------------------------------

def test_sway_statistics_over_measured_frames():
    """Hand-computed: errors +0.1 and -0.1 deg on the two measured frames, one of three dropped."""
    s = stats.sway_statistics([1.0, 2.0, 3.0], [1.1, np.nan, 2.9])
    assert s["rmse_deg"] == pytest.approx(0.1, abs=TOL) and s["bias_deg"] == pytest.approx(0.0, abs=TOL)
    assert s["max_abs_deg"] == pytest.approx(0.1, abs=TOL)
    assert s["dropout_rate"] == pytest.approx(1 / 3) and s["frames_measured"] == 2


def test_sway_statistics_when_nothing_was_measured_are_those_of_a_zero_reading():
    """The documented convention: a silent sensor scores like reading 0 deg, never like a perfect one."""
    s = stats.sway_statistics([3.0, -4.0], [np.nan, np.nan])
    assert s["rmse_deg"] == pytest.approx(math.sqrt(12.5), abs=TOL)
    assert s["bias_deg"] == pytest.approx(0.5, abs=TOL) and s["max_abs_deg"] == pytest.approx(4.0, abs=TOL)
    assert s["dropout_rate"] == 1.0 and s["frames_measured"] == 0
    assert all(math.isfinite(s[k]) for k in ("rmse_deg", "bias_deg", "max_abs_deg", "p95_abs_deg"))


def _pair(i, est):
    truth = {m.id: m.range_real_m for m in plan.PAPER_TAB2}
    return stats.PairResult("level", i, i, 0.0, [0.0, 0.0, 0.0], truth, {"paper": est, "refined": est},
                            {"paper": None, "refined": None}, {"paper": 1.0, "refined": 1.0})


def test_marker_rows_mean_spread_and_missing_markers():
    """Marker 1 at +1 % and +3 % over two pairs (mean +2 %, sd sqrt(2) %); marker 2 never found."""
    r1 = plan.PAPER_TAB2[0].range_real_m
    pairs = [_pair(0, {1: (r1 * 1.01, 0.03)}), _pair(1, {1: (r1 * 1.03, 0.05)})]
    rows = {r["id"]: r for r in stats.marker_rows(pairs, "paper")}
    assert rows[1]["error_pct"] == pytest.approx(2.0) and rows[1]["error_sd_pct"] == pytest.approx(math.sqrt(2))
    assert rows[1]["range_est_m"] == pytest.approx(r1 * 1.02) and rows[1]["uncertainty_m"] == pytest.approx(0.04)
    # +1 % of 2.456 m = 0.025 m lies inside its 0.03 m, +3 % = 0.074 m outside its 0.05 m
    assert rows[1]["inside_uncertainty_share"] == pytest.approx(0.5)
    missing = rows[2]
    assert missing["pairs_found"] == 0 and missing["range_est_m"] == 0.0 and missing["error_pct"] == -100.0
    assert missing["uncertainty_m"] == pytest.approx(plan.PAPER_TAB2[1].range_real_m)


def test_uncertainty_model_recovers_a_known_band():
    """sigma^2 = (a r)^2 + (sigma_d r^2 / K)^2 with a = 0.1 %, sigma_d = 0.05 px, K = 32.35 px m."""
    r = np.array([m.range_real_m for m in plan.PAPER_TAB2])
    k = plan.PAPER_K_PX_M
    sigma = np.sqrt((1e-3 * r) ** 2 + (0.05 * r ** 2 / k) ** 2)
    m = stats.fit_uncertainty_model(r, sigma, k)
    assert m["baseline_rel"] == pytest.approx(1e-3, rel=1e-6)
    assert m["disparity_sigma_px"] == pytest.approx(0.05, rel=1e-6)


def test_plan_validation_names_the_field():
    with pytest.raises(UsageError, match="stereo_pairs"):
        replace(TINY_PLAN, stereo_pairs=0)
    with pytest.raises(UsageError, match="known: default, quick"):
        plan.plan_named("nightly")
