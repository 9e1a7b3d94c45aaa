"""The README's table of ``results.parquet``'s columns is generated from the code and up to date
(the columns and their units were undocumented)."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from harness.metrics import METRICS
from harness.sweep.columns import BEGIN, END, FIXED_COLUMNS, columns_markdown
from harness.sweep.results import flat_row

ROOT = Path(__file__).resolve().parents[2]


def test_the_readme_holds_the_generated_table():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert BEGIN in text and END in text
    assert text.split(BEGIN, 1)[1].split(END, 1)[0].strip() == columns_markdown().strip()
    proc = subprocess.run([sys.executable, "tools/readme_tables.py", "--check"], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_every_registry_metric_has_a_row_with_its_unit():
    table = columns_markdown()
    for m in METRICS.values():
        row = next(line for line in table.splitlines() if line.startswith(f"| `metric.{m.name}"))
        assert f"| {m.unit} |" in row


def test_every_fixed_column_of_a_row_is_documented():
    entry = {"task_id": "t", "spec_hash": "h", "render_key": "k", "point": 0, "replicate": 0, "seed": 0,
             "params": {"render.spp": 4}}
    rec = {"status": "ok", "attempts": 1, "metrics": {"sway.rmse_deg": 0.1}, "counts": {"frames": 3},
           "timings_ms": {"engine.renders": 1.0}}
    documented = {c for c, *_ in FIXED_COLUMNS}
    for col in flat_row(entry, rec, sweep="s"):
        pattern = re.sub(r"^(param|count|time_ms)\..*", r"\1.<" + ("key" if col.startswith("param.") else "name")
                         + ">", col)
        assert col.startswith("metric.") or pattern in documented, col
    assert len(documented) == len(FIXED_COLUMNS)
