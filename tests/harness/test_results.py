"""Results store: per-task records, the Parquet table with provenance, CSV export, the summary."""
from __future__ import annotations

import csv
import math

import pyarrow.parquet as pq
import pytest

from harness.errors import DatasetError, UsageError
from harness.sweep.results import RESULTS_FORMAT, ResultsStore, TaskResult, summary


def _plan(n=3):
    return {"format": RESULTS_FORMAT, "sweep": {"name": "t"}, "n_duplicates": 0,
            "tasks": [{"task_id": f"{i:016x}", "spec_hash": f"{i:064x}", "render_key": f"{i % 2:032x}",
                       "point": i, "replicate": 0, "seed": 100 + i,
                       "params": {"render.spp": 4 * (i + 1), "modules.stereo": "a:B", "shape": [i, 1]}}
                      for i in range(n)]}


PROV = {"executor": "local", "git_commit": "abc", "git_dirty": False}


def _ok(i, **metrics):
    return TaskResult(task_id=f"{i:016x}", status="ok", attempts=1,
                      metrics={"m.err_m": 0.1 * i, "m.none": math.nan, **metrics}, counts={"c.drop": i},
                      timings_ms={"t.total": 5.0}, wall_ms=12.0, renders=1, cache_misses=1,
                      versions={"craneval": "0.1.0", "mitsuba": "3.9.1", "drjit": "1.5.0", "opencv": "4.9"},
                      worker="h:1", details={"series": [1.0, math.nan]})


def _failed(i):
    return TaskResult(task_id=f"{i:016x}", status="failed", attempts=2, error="RuntimeError: boom (at x.py:1 in f)")


def test_create_refuses_an_existing_directory_and_open_checks_it(tmp_path):
    ResultsStore.create(tmp_path / "out", _plan())
    with pytest.raises(UsageError, match="already exists; pass --resume"):
        ResultsStore.create(tmp_path / "out", _plan())
    (tmp_path / "other").mkdir()
    with pytest.raises(DatasetError, match="not a sweep's output directory"):
        ResultsStore.open(tmp_path / "other")
    with pytest.raises(UsageError, match="no such directory"):
        ResultsStore.open(tmp_path / "nope")


def test_rows_come_in_plan_order_whatever_the_completion_order(tmp_path):
    store = ResultsStore.create(tmp_path / "out", _plan())
    store.write(_ok(2), provenance=PROV)
    store.write(_failed(1), provenance=PROV)
    store.write(_ok(0), provenance=PROV)
    assert [r["task_id"] for r in store.rows()] == [f"{i:016x}" for i in range(3)]
    assert store.completed() == {f"{0:016x}": "ok", f"{1:016x}": "failed", f"{2:016x}": "ok"}


def test_parquet_table_keeps_nan_null_provenance_and_format(tmp_path):
    """NaN = the module gave no measurement; null = the task failed and has no score at all."""
    store = ResultsStore.create(tmp_path / "out", _plan())
    store.write(_ok(0), provenance=PROV)
    store.write(_failed(1), provenance=PROV)
    store.compile()
    t = pq.read_table(store.parquet_path)
    meta = t.schema.metadata
    assert meta[b"craneval.results_format"] == str(RESULTS_FORMAT).encode()
    assert meta[b"craneval.n_planned"] == b"3"
    rows = t.to_pylist()
    assert [r["status"] for r in rows] == ["ok", "failed"]
    assert math.isnan(rows[0]["metric.m.none"]) and rows[0]["metric.m.err_m"] == 0.0
    assert rows[1]["metric.m.err_m"] is None and rows[1]["error"].startswith("RuntimeError: boom")
    assert rows[0]["param.render.spp"] == 4 and rows[0]["param.shape"] == [0, 1]
    for col in ("task_id", "spec_hash", "seed", "craneval_version", "mitsuba_version", "drjit_version",
                "opencv_version", "git_commit", "backend", "wall_ms", "renders", "executor", "attempts"):
        assert col in t.column_names, col
    assert rows[0]["mitsuba_version"] == "3.9.1" and rows[0]["git_commit"] == "abc"
    assert t.column_names[:7] == ["task_id", "spec_hash", "render_key", "sweep", "point", "replicate", "seed"]
    # Details stay in the task file (series are too long for a table).
    assert "details" not in " ".join(t.column_names)
    assert store.read(f"{0:016x}")["details"]["series"][0] == 1.0


def test_csv_export_flattens_lists(tmp_path):
    store = ResultsStore.create(tmp_path / "out", _plan())
    store.write(_ok(0), provenance=PROV)
    store.write(_ok(1), provenance=PROV)
    assert store.to_csv(tmp_path / "r.csv") == 2
    rows = list(csv.DictReader((tmp_path / "r.csv").open()))
    assert rows[1]["param.shape"] == "[1, 1]" and float(rows[1]["metric.m.err_m"]) == pytest.approx(0.1)


def test_summary_counts_statistics_and_failures(tmp_path):
    store = ResultsStore.create(tmp_path / "out", _plan())
    store.write(_ok(0), provenance=PROV)
    store.write(_ok(2), provenance=PROV)
    store.write(_failed(1), provenance=PROV)
    text = summary(store.root)
    assert "tasks 3: 2 ok, 1 failed, 0 not run" in text
    assert "renders 2, cache hits 0" in text
    line = next(l for l in text.splitlines() if l.startswith("m.err_m"))
    assert line.split()[1:4] == ["2", "0", "0.1"]  # n, nan, mean of 0.0 and 0.2
    assert "0000000000000001 (render.spp=8, modules.stereo='a:B', shape=[1, 1], seed=101), 2 attempts: RuntimeError" in text
    by = summary(store.root, by="render.spp")
    assert sum(l.startswith("m.err_m") for l in by.splitlines()) == 2
    with pytest.raises(UsageError, match="not a swept key"):
        summary(store.root, by="render.sp")


def test_stale_temporaries_of_a_killed_writer_are_removed(tmp_path):
    store = ResultsStore.create(tmp_path / "out", _plan())
    (store.tasks_dir / f".{0:016x}.json.x1y2.tmp").write_text('{"half')
    assert store.completed() == {}
    assert store.remove_stale_temporaries() == 1


def test_details_that_json_cannot_hold_do_not_cost_the_scores(tmp_path):
    store = ResultsStore.create(tmp_path / "out", _plan())
    result = _ok(0)
    result.details = {"module": object()}
    store.write(result, provenance=PROV)
    rec = store.read(f"{0:016x}")
    assert rec["metrics"]["m.err_m"] == 0.0 and "not JSON-serialisable" in rec["details"]["unrecorded"]
