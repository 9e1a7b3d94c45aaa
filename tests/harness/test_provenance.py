"""Provenance: the code digest that keys the render cache and the gate, and reading old results."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from harness import provenance as P
from harness.experiment.spec import experiment_from_mapping, render_key
from harness.report.figures import code_series
from harness.sweep.results import RESULTS_FORMAT, ResultsStore, upgrade_plan


def _tree(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)


def test_the_closure_follows_lazy_imports_and_stops_at_the_project(tmp_path):
    _tree(tmp_path, {
        "harness/__init__.py": "",
        "harness/render/__init__.py": "",
        "harness/render/entry.py": "import numpy\nfrom scenes.hall import build\n"
                                   "def f():\n    from harness.render import deep\n",
        "harness/render/deep.py": "x = 1\n",
        "harness/render/unused.py": "y = 2\n",
        "scenes/__init__.py": "",
        "scenes/hall.py": "def build(): pass\n",
    })
    closure = P.import_closure(["harness.render.entry"], root=tmp_path)
    assert sorted(closure) == ["harness", "harness.render", "harness.render.deep", "harness.render.entry",
                               "scenes", "scenes.hall"]
    before = P.source_digest(closure)
    (tmp_path / "harness/render/unused.py").write_text("y = 3\n")  # outside the closure: same digest
    assert P.source_digest(P.import_closure(["harness.render.entry"], root=tmp_path)) == before
    (tmp_path / "harness/render/deep.py").write_text("x = 2\n")  # a lazily imported module changed
    assert P.source_digest(P.import_closure(["harness.render.entry"], root=tmp_path)) != before


def test_the_render_closure_holds_the_renderer_and_the_scene_not_the_sensors():
    closure = P.import_closure(P.RENDER_ENTRY_POINTS)
    for must in ("harness.render.hall", "harness.render.integrators", "harness.render.truth",
                 "harness.render.luxmeter", "harness.render.capture", "harness.render.sequence",
                 "scenes.hall", "scenes.rig", "scenes.lighting", "scenes.haze", "scenes.pendulum"):
        assert must in closure, must
    # sensing happens after the cache: the modules under test and the metrics are not render code (the
    # camera model is: each task's render-adequacy check, cached with the renders, uses its noise)
    assert not [m for m in closure if m.startswith(("sensors", "harness.metrics", "harness.gate", "harness.sweep"))]


def test_render_key_follows_the_render_code(monkeypatch):
    exp = experiment_from_mapping({"preset": "paper-lab"})
    key = render_key(exp)
    monkeypatch.setattr(P, "render_code_digest", lambda: "0" * 32)
    assert render_key(exp) != key


def test_a_format_1_results_directory_is_upgraded_not_dropped(tmp_path):
    plan = {"format": 1, "sweep": {"name": "old"}, "tasks": [], "created_at": "2026-01-01T00:00:00"}
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    store = ResultsStore.open(tmp_path)
    assert store.plan["format"] == RESULTS_FORMAT == 2
    assert store.plan["code"] == {"render_code": "", "metric_versions": {}}
    assert store.plan["upgraded_from"] == 1
    assert upgrade_plan({"format": 2, "x": 1}) == {"format": 2, "x": 1}
    (tmp_path / "plan.json").write_text(json.dumps({**plan, "format": 7}))
    with pytest.raises(Exception, match="format 7"):
        ResultsStore.open(tmp_path)


class _Run:
    def __init__(self, root, render_code, metric_versions=None):
        self.root = Path(root)
        self.plan = {"code": {"render_code": render_code, "metric_versions": metric_versions or {"a": 1}}}


def test_the_trend_breaks_where_the_code_differs():
    runs = [_Run("r1", "aaa"), _Run("r2", "aaa"), _Run("r3", "bbb"), _Run("r4", "bbb", {"a": 2}),
            _Run("r5", ""), _Run("r6", "")]
    # same code joins; a new digest, new metric versions and each unrecorded run start a series
    assert code_series(runs) == [0, 0, 1, 2, 3, 4]


def test_a_resume_under_other_render_code_is_refused(tmp_path):
    from harness.benchmarks.engine import FAKE_MODULES
    from harness.errors import UsageError
    from harness.io.cache import RenderCache
    from harness.sweep.executor import InlineExecutor, run_sweep
    from harness.sweep.spec import sweep_from_mapping
    from harness.testing.injected import fake_scores_task

    sweep = sweep_from_mapping({"name": "code", "base": "paper-lab", "set": dict(FAKE_MODULES),
                                "axes": [{"key": "lighting.target_illuminance_lux", "values": [100.0, 300.0]}]})
    out = tmp_path / "run"
    kw = dict(executor=InlineExecutor(), cache=RenderCache(tmp_path / "cache"), task_fn=fake_scores_task)
    run_sweep(sweep, out, **kw)
    plan = json.loads((out / "plan.json").read_text())
    assert plan["code"]["render_code"] == P.render_code_digest()
    run_sweep(sweep, out, resume=True, **kw)  # same code: resumes (nothing left to run)
    plan["code"]["render_code"] = "f" * 32
    (out / "plan.json").write_text(json.dumps(plan))
    with pytest.raises(UsageError, match="other render code"):
        run_sweep(sweep, out, resume=True, **kw)
