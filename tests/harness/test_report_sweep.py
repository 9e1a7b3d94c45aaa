"""The sweep report: a well-formed page whose every image and link exists, the envelope where the
metric crosses its tolerance, t intervals, reproducible gallery cases, the trend over earlier runs.

The sweeps here run :class:`harness.testing.injected.FakeScores` (no rendering): its
``sway.rmse_deg`` is 0.15° below 40 lx or below 15 m visibility and 0.05° elsewhere, so the
envelope against the report's 0.1° tolerance is known by construction.
"""
from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import tomllib

from harness.cli.main import main
from harness.io.cache import RenderCache
from harness.report.envelope import envelope
from harness.report.sweep_data import SweepData, read_sweep, t_interval
from harness.report.sweep_page import ASSET_DIR, write_report
from harness.sweep.executor import InlineExecutor, run_sweep
from harness.sweep.spec import sweep_from_mapping
from harness.sweep.toml_writer import case_sweep_text
from harness.testing.injected import fake_scores_task

FAKE_MODULES = {"modules.stereo": "harness.benchmarks.engine:FakeStereo",
                "modules.sway": "harness.benchmarks.engine:FakeSway"}
LUX = [20.0, 50.0, 100.0, 200.0]
VISIBILITY = [5.0, 15.0, 50.0]
#: HTML elements without an end tag.
VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}


def _sweep_mapping(name="envelope", seeds=3):
    return {"name": name, "base": "paper-lab", "set": {**FAKE_MODULES, "haze.enabled": True},
            "sampler": {"seeds_per_point": seeds},
            "axes": [{"key": "lighting.target_illuminance_lux", "values": LUX},
                     {"key": "haze.visibility_m", "values": VISIBILITY}]}


def _run(out: Path, mapping: dict, task_fn=fake_scores_task) -> Path:
    sweep = sweep_from_mapping(mapping)
    run_sweep(sweep, out, executor=InlineExecutor(), cache=RenderCache(out.parent / "cache"), task_fn=task_fn)
    return out


class _Page(HTMLParser):
    """Collects what a page references and checks that every element is closed in order."""

    def __init__(self):
        super().__init__()
        self.stack: list[str] = []
        self.problems: list[str] = []
        self.srcs: list[str] = []
        self.hrefs: list[str] = []
        self.ids: set[str] = set()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.add(a["id"])
        if tag == "img":
            self.srcs.append(a.get("src", ""))
            if not a.get("alt"):
                self.problems.append(f"img {a.get('src')} without alt text")
        if tag == "a" and "href" in a:
            self.hrefs.append(a["href"])
        if tag not in VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.problems.append(f"</{tag}> closes {self.stack[-1] if self.stack else 'nothing'}")
            return
        self.stack.pop()


def check_page(path: Path) -> _Page:
    """Parse ``path``; fail on unbalanced tags or a reference to a file or anchor that is not there."""
    p = _Page()
    p.feed(path.read_text(encoding="utf-8"))
    p.close()
    assert not p.problems, p.problems
    assert not p.stack, f"unclosed: {p.stack}"
    for ref in p.srcs + p.hrefs:
        if ref.startswith("#"):
            assert ref[1:] in p.ids, f"anchor {ref} has no target"
        else:
            assert "://" not in ref, f"the page must be self-contained: {ref}"
            assert (path.parent / ref).is_file(), f"{ref} does not exist"
    return p


@pytest.fixture(scope="module")
def envelope_sweep(tmp_path_factory) -> Path:
    return _run(tmp_path_factory.mktemp("report") / "run", _sweep_mapping())


def test_envelope_is_where_the_metric_crosses_its_tolerance(envelope_sweep):
    """By construction (FakeScores) sway RMSE is 0.05° from 40 lx and 15 m up, 0.15° below either."""
    env = envelope(read_sweep(envelope_sweep), "sway.rmse_deg")
    assert env.text == "sway.rmse_deg ≤ 0.1 deg for target illuminance ≥ 50 lx and visibility ≥ 15 m"
    assert (env.inside, env.in_box, env.total) == (6, 6, 12)  # 3 illuminances x 2 visibilities
    assert envelope(read_sweep(envelope_sweep), "marker.rms_rel_error_pct").text == \
        "marker.rms_rel_error_pct ≤ 1 % everywhere in the sweep"


def test_envelope_of_a_metric_never_within_tolerance_says_so():
    rows = [{"status": "ok", "param.render.spp": spp, "metric.sway.rmse_deg": 0.5, "seed": s}
            for spp in (4, 16) for s in range(3)]
    from harness.report.sweep_data import Axis
    data = SweepData(Path("."), {}, rows, [Axis("render.spp", False, True, "")], ["sway.rmse_deg"])
    env = envelope(data, "sway.rmse_deg")
    assert env.text.startswith("sway.rmse_deg ≤ 0.1 deg nowhere in the sweep (0 of 2 conditions meet it")


def test_a_condition_with_a_missing_value_is_outside_the_envelope():
    """A mean over the seeds that did measure would hide the failures: no value = outside."""
    from harness.report.sweep_data import Axis
    rows = [{"status": "ok", "param.render.spp": spp, "seed": s,
             "metric.sway.rmse_deg": (float("nan") if (spp == 4 and s == 0) else 0.01)}
            for spp in (4, 8, 16) for s in range(3)]
    data = SweepData(Path("."), {}, rows, [Axis("render.spp", False, True, "")], ["sway.rmse_deg"])
    assert envelope(data, "sway.rmse_deg").text == "sway.rmse_deg ≤ 0.1 deg for spp ≥ 8"


def test_t_interval_by_hand():
    """[1, 2, 3, 4]: mean 2.5, s = 1.2910, t(0.975, 3) = 3.1824 -> half width 2.0543."""
    s = t_interval([1.0, 2.0, 3.0, 4.0, float("nan")])
    assert (s.n, s.n_nan) == (4, 1)
    assert s.mean == pytest.approx(2.5)
    assert s.hi - s.mean == pytest.approx(3.1824 * 1.2910 / 2, rel=1e-3)
    one = t_interval([7.0])
    assert one.mean == 7.0 and np.isnan(one.lo)


@pytest.mark.slow  # writes the page twice, gallery renders included
def test_page_is_well_formed_and_every_image_and_link_exists(envelope_sweep):
    page = write_report(envelope_sweep, cache=RenderCache(envelope_sweep.parent / "cache"))
    p = check_page(page)
    assert any(s.startswith(f"{ASSET_DIR}/axis-0-") for s in p.srcs)
    assert any(s.startswith(f"{ASSET_DIR}/heat-") for s in p.srcs)
    assert sum(s.startswith(f"{ASSET_DIR}/case-") for s in p.srcs) == 6  # one per condition that misses: 6
    text = page.read_text()
    assert "target illuminance ≥ 50 lx and visibility ≥ 15 m" in text
    assert "Student-t" in text and "craneval sweep " in text
    # rewriting replaces the assets, never leaves a half-written page
    write_report(envelope_sweep)
    check_page(page)
    assert not list(envelope_sweep.glob(".*partial*"))


def test_gallery_case_file_reproduces_its_task(envelope_sweep):
    data = read_sweep(envelope_sweep)
    row = next(r for r in data.rows if r["param.lighting.target_illuminance_lux"] == 20.0)
    text = case_sweep_text(data.plan, row)
    sweep = sweep_from_mapping(tomllib.loads(text))
    assert [t.task_id for t in sweep.tasks] == [row["task_id"]]


@pytest.mark.slow  # three sweeps, two pages
def test_trend_over_earlier_runs_of_the_same_sweep(tmp_path):
    _run(tmp_path / "nightly-1", _sweep_mapping(name="nightly", seeds=1))
    _run(tmp_path / "other", _sweep_mapping(name="other", seeds=1))
    later = _run(tmp_path / "nightly-2", _sweep_mapping(name="nightly", seeds=1))
    page = write_report(later)
    p = check_page(page)
    assert f"{ASSET_DIR}/trend.png" in p.srcs
    text = page.read_text()
    assert "nightly-1" in text and ">other<" not in text
    first = write_report(tmp_path / "nightly-1")
    assert f"{ASSET_DIR}/trend.png" not in check_page(first).srcs  # nothing earlier than the first


def test_failed_tasks_are_listed_and_the_page_survives_them(tmp_path):
    from harness.benchmarks.engine import FakeTask
    out = _run(tmp_path / "run", {"base": "paper-lab", "set": FAKE_MODULES,
                                  "axes": [{"key": "stereo_sensor.read_noise_e", "values": [2.0, 30.0]}]},
               task_fn=FakeTask(fail_if=("stereo_sensor.read_noise_e", 30.0)))
    page = write_report(out)
    check_page(page)
    text = page.read_text()
    assert 'id="failed"' in text and "fake failure" in text


@pytest.mark.slow  # writes the whole page again
def test_report_command(tmp_path, envelope_sweep, capsys):
    assert main(["report", str(envelope_sweep)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert main(["report", str(tmp_path)]) == 2
    assert "not a sweep's output directory" in capsys.readouterr().err


def test_sweep_command_writes_the_report(tmp_path, capsys):
    sweep = tmp_path / "s.toml"
    sweep.write_text('base = "paper-lab"\n[set]\n' + "".join(f'"{k}" = "{v}"\n' for k, v in FAKE_MODULES.items())
                     + '[[axes]]\nkey = "lighting.target_illuminance_lux"\nvalues = [20.0, 100.0]\n')
    rc = main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"),
               "--workers", "1", "--task-fn", "harness.testing.injected:fake_scores_task"])
    assert rc == 0
    assert "report in" in capsys.readouterr().out
    check_page(tmp_path / "out" / "index.html")
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert plan["task_fn"] == "harness.testing.injected:fake_scores_task"
