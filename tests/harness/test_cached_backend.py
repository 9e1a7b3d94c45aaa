"""A row scored from cached renders names the backend that rendered them (it said
``backend = "none"``, the state of the process that only read the cache)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
#: Seconds for one tiny render plus Mitsuba's start, with room for a busy machine.
SUBPROCESS_TIMEOUT_S = 600
TASK = """
import json, sys
from harness.experiment.spec import experiment_from_mapping
from harness.io.cache import RenderCache
from harness.sweep.executor import default_task, run_task
from harness.experiment.spec import render_key
from harness.sweep.spec import Task, spec_hash
exp = experiment_from_mapping({"preset": "paper-lab", "render": {"resolution_scale": 0.1, "spp": 2},
                               "sway_sequence": {"timing": {"n_frames": 3}}})
from harness.render import backend
h = spec_hash(exp)
res = run_task(Task(task_id=h[:16], spec_hash=h, render_key=render_key(exp), point=0, replicate=0, seed=0,
                    params=(), experiment=exp),
               cache=RenderCache(sys.argv[1]), task_fn=default_task)
print(json.dumps({"status": res.status, "error": res.error, "backend": res.backend, "renders": res.renders,
                  "hits": res.cache_hits, "variant": backend._STATE.get("variant")}))
"""


def _run(cache: Path) -> dict:
    proc = subprocess.run([sys.executable, "-c", TASK, str(cache)], cwd=REPO, capture_output=True, text=True,
                          timeout=SUBPROCESS_TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_cache_hit_reports_the_backend_that_rendered_the_entry(tmp_path):
    first = _run(tmp_path / "cache")   # renders (its own process starts the renderer)
    second = _run(tmp_path / "cache")  # a fresh process that only reads the cache
    assert first["status"] == "ok" and first["renders"] == 1 and first["variant"]
    assert second["status"] == "ok" and second["renders"] == 0 and second["hits"] == 1
    assert second["variant"] is None  # it never started the renderer ...
    assert second["backend"] == first["backend"] == first["variant"]  # ... and still names the one that rendered
