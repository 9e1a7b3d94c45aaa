"""The literal command of the any-crane requirement: ``craneval evaluate
scenes/presets/industrial-bay.toml --quick --out DIR`` finishes (the real quick plan, no overrides)
and writes a summary.json holding every key the README documents, with every marker found.
(test_evaluate.py checks the same keys on a reduced plan, fast.) Its wall time is the speed
benchmark's figure (bound 2 min on a quiet 2-core machine; printed, not asserted: the shared
machine's speed drifts up to 4x)."""
from __future__ import annotations

import time

import pytest

from harness.cli.main import main
from tests.harness.test_evaluate import ROOT, _missing_keys, _strict_json, documented_keys

pytestmark = pytest.mark.slow


def test_evaluate_quick_on_the_industrial_bay(tmp_path):
    out = tmp_path / "bay"
    t0 = time.perf_counter()
    assert main(["evaluate", str(ROOT / "scenes/presets/industrial-bay.toml"), "--quick", "--out", str(out)]) == 0
    print(f"evaluate --quick industrial-bay: {time.perf_counter() - t0:.1f} s")
    s = _strict_json(out / "summary.json")
    # the preset's down-looking rig is off: its section is null (its keys are test_evaluate.py's rig test)
    assert s["sway2d"] is None
    assert not _missing_keys(s, [k for k in documented_keys() if not k.startswith("sway2d.")])
    assert (out / "index.html").is_file()
    assert s["stereo"]["markers"]["found_share"] == 1.0
