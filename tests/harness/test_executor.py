"""Executors: one task function run locally (process pool), inline, or on Dask, with the same results;
retries, failures and worker crashes recorded; renders re-used when only sensing or scoring changes."""
from __future__ import annotations

import importlib.util
import math

import pytest

from harness.benchmarks.engine import FAKE_MODULES, FakeRenders, FakeTask
from harness.errors import ContractError, RenderError, UsageError
from harness.io.cache import RenderCache
from harness.sweep.executor import (
    InlineExecutor,
    LocalExecutor,
    run_sweep,
    run_task,
    schedule_order,
)
from harness.sweep.results import ResultsStore
from harness.sweep.spec import sweep_from_mapping
from scenes.errors import ScenarioError

#: Columns that describe what a task computed (not when, where or how fast).
RESULT_PREFIXES = ("task_id", "spec_hash", "render_key", "point", "replicate", "seed", "param.", "status",
                   "attempts", "error", "metric.", "count.")


def stable(rows: list[dict]) -> list[dict]:
    return [{k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()
             if k.startswith(RESULT_PREFIXES)} for r in rows]


def _sweep(values=(2.0, 12.0, 30.0), seeds=2, **set_):
    return sweep_from_mapping({"base": "paper-lab", "set": {**FAKE_MODULES, **set_},
                               "sampler": {"seeds_per_point": seeds},
                               "axes": [{"key": "stereo_sensor.read_noise_e", "values": list(values)}]})


def _cache(tmp_path, name="cache"):
    return RenderCache(tmp_path / name, renders_type=FakeRenders)


def test_run_task_scores_retries_once_and_records_failures(tmp_path):
    task = _sweep(values=(2.0,), seeds=1).tasks[0]
    cache = _cache(tmp_path)
    ok = run_task(task, cache=cache, task_fn=FakeTask())
    assert ok.status == "ok" and ok.attempts == 1 and ok.renders == 1 and ok.cache_misses == 1
    assert math.isnan(ok.metrics["fake.no_measurement"]) and ok.counts == {"fake.pixels": 1024}
    assert ok.versions["mitsuba"] and ok.worker and ok.started_at <= ok.finished_at
    failed = run_task(task, cache=cache, task_fn=FakeTask(fail_if=("stereo_sensor.read_noise_e", 2.0)))
    assert failed.status == "failed" and failed.attempts == 2 and failed.metrics == {}
    assert failed.error.startswith("RuntimeError: fake failure for stereo_sensor.read_noise_e=2.0 (at engine.py:")
    assert "Traceback" in failed.details["traceback"]
    (tmp_path / "flaky").mkdir()
    flaky = run_task(task, cache=cache, task_fn=FakeTask(flaky_dir=str(tmp_path / "flaky")))
    assert flaky.status == "ok" and flaky.attempts == 2 and flaky.cache_hits == 1 and flaky.renders == 0
    assert flaky.metrics == ok.metrics


def test_workers_times_threads_is_the_cores():
    assert LocalExecutor(cores=2).workers == 2 and LocalExecutor(cores=2).threads_per_worker == 1
    assert LocalExecutor(1, cores=2).threads_per_worker == 2
    assert LocalExecutor(3, cores=16).threads_per_worker == 5
    with pytest.raises(UsageError, match="at least 1"):
        LocalExecutor(0)


def test_local_pool_records_a_failing_task_and_completes_the_rest(tmp_path):
    """2 of 6 tasks always raise; every task's first attempt raises once (flaky): the flaky ones
    pass on the retry, the failing ones are recorded after two attempts, the sweep finishes."""
    (tmp_path / "flaky").mkdir()
    fn = FakeTask(fail_if=("stereo_sensor.read_noise_e", 30.0), flaky_dir=str(tmp_path / "flaky"))
    sweep = _sweep()
    report = run_sweep(sweep, tmp_path / "out", executor=LocalExecutor(2, cores=2), cache=_cache(tmp_path), task_fn=fn)
    assert (report.n_ok, report.n_failed, report.n_run) == (4, 2, 6)
    rows = ResultsStore(tmp_path / "out").rows()
    assert [r["status"] for r in rows] == ["ok", "ok", "ok", "ok", "failed", "failed"]
    assert all(r["attempts"] == 2 for r in rows)
    assert all(r["error"].startswith("RuntimeError: fake failure") for r in rows[4:])
    store = ResultsStore(tmp_path / "out")
    recs = [store.read(t.task_id) for t in sweep.tasks[:4]]
    assert {r["details"]["renderer_threads"] for r in recs} == {"1"}  # 2 workers x 1 thread = 2 cores
    assert len({r["details"]["pid"] for r in recs}) >= 1
    assert (tmp_path / "out" / "results.parquet").is_file()


def test_a_worker_crash_is_recorded_and_the_rest_complete(tmp_path):
    """A task that kills its worker (as a segfault would) fails after two crashes; the others run."""
    fn = FakeTask(crash_if=("stereo_sensor.read_noise_e", 12.0))
    report = run_sweep(_sweep(seeds=1), tmp_path / "out", executor=LocalExecutor(1), cache=_cache(tmp_path),
                       task_fn=fn)
    rows = ResultsStore(tmp_path / "out").rows()
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert rows[1]["error"].startswith("worker process died")
    assert report.n_failed == 1


class RendererTask(FakeTask):
    """A fake task that asks the workers to start the renderer (which the test makes impossible)."""

    uses_renderer = True


def test_workers_that_cannot_start_stop_the_sweep_instead_of_failing_every_task(tmp_path, monkeypatch):
    monkeypatch.setenv("CRANEVAL_VARIANT", "no_such_variant")  # the workers' initialiser raises
    with pytest.raises(RenderError, match="die while starting"):
        run_sweep(_sweep(), tmp_path / "out", executor=LocalExecutor(2), cache=_cache(tmp_path),
                  task_fn=RendererTask())
    assert ResultsStore(tmp_path / "out").completed() == {}


def test_a_rescore_with_every_render_cached_starts_no_renderer(tmp_path, monkeypatch):
    """Same impossible renderer as above, but nothing to render: the workers never start it."""
    cache = _cache(tmp_path)
    run_sweep(_sweep(seeds=1), tmp_path / "a", executor=InlineExecutor(), cache=cache, task_fn=FakeTask())
    monkeypatch.setenv("CRANEVAL_VARIANT", "no_such_variant")
    report = run_sweep(_sweep(seeds=1, **{"modules.stereo": "harness.benchmarks.engine:FakeStereoV2"}),
                       tmp_path / "b", executor=LocalExecutor(2), cache=cache, task_fn=RendererTask())
    assert (report.n_ok, report.renders) == (3, 0)


@pytest.mark.slow  # three sweeps in a process pool
def test_sensor_and_module_changes_reuse_the_renders(tmp_path):
    """Renders depend on the scenario only: a new read noise or a new module under test re-senses
    and re-scores the cached renders (0 renders, counted in the workers), and the scores change."""
    cache = _cache(tmp_path)
    fn = FakeTask(render_units=5)
    first = run_sweep(_sweep(values=(2.0,)), tmp_path / "a", executor=LocalExecutor(2), cache=cache, task_fn=fn)
    assert first.renders == 2 and first.cache_hits == 0
    noise = run_sweep(_sweep(values=(7.0,)), tmp_path / "b", executor=LocalExecutor(2), cache=cache, task_fn=fn)
    module = run_sweep(_sweep(values=(2.0,), **{"modules.stereo": "harness.benchmarks.engine:FakeStereoV2"}),
                       tmp_path / "c", executor=LocalExecutor(2), cache=cache, task_fn=fn)
    for r in (noise, module):
        assert (r.renders, r.cache_hits, r.n_ok) == (0, 2, 2)
    rows = {k: ResultsStore(tmp_path / k).rows() for k in "abc"}
    assert rows["a"][0]["render_key"] == rows["b"][0]["render_key"] == rows["c"][0]["render_key"]
    assert rows["a"][0]["metric.fake.mean_dn"] != rows["b"][0]["metric.fake.mean_dn"]
    assert rows["c"][0]["metric.fake.stereo"] == pytest.approx(2 * rows["a"][0]["metric.fake.stereo"])
    # A render-relevant change does render.
    spp = run_sweep(_sweep(values=(2.0,), **{"render.spp": 3}), tmp_path / "d", executor=InlineExecutor(),
                    cache=cache, task_fn=fn)
    assert spp.renders == 2


def test_inline_and_local_pool_agree(tmp_path):
    fn = FakeTask()
    run_sweep(_sweep(), tmp_path / "pool", executor=LocalExecutor(2), cache=_cache(tmp_path, "c1"), task_fn=fn)
    run_sweep(_sweep(), tmp_path / "inline", executor=InlineExecutor(), cache=_cache(tmp_path, "c2"), task_fn=fn)
    assert stable(ResultsStore(tmp_path / "pool").rows()) == stable(ResultsStore(tmp_path / "inline").rows())


def test_nothing_is_written_when_modules_fail_or_the_task_fn_cannot_travel(tmp_path):
    bad = _sweep(**{"modules.sway": "harness.benchmarks.engine:FakeSwy"})
    with pytest.raises(ContractError, match="did you mean 'FakeSway'"):
        run_sweep(bad, tmp_path / "out", executor=InlineExecutor(), cache=_cache(tmp_path), task_fn=FakeTask())
    with pytest.raises(UsageError, match="cannot be sent to workers"):
        run_sweep(_sweep(), tmp_path / "out", executor=InlineExecutor(), cache=_cache(tmp_path),
                  task_fn=lambda exp, *, cache: None)
    assert not (tmp_path / "out").exists()


def test_resume_checks_it_is_the_same_sweep(tmp_path):
    cache, fn = _cache(tmp_path), FakeTask()
    run_sweep(_sweep(), tmp_path / "out", executor=InlineExecutor(), cache=cache, task_fn=fn)
    with pytest.raises(UsageError, match="already exists; pass --resume"):
        run_sweep(_sweep(), tmp_path / "out", executor=InlineExecutor(), cache=cache, task_fn=fn)
    with pytest.raises(UsageError, match="holds a different sweep"):
        run_sweep(_sweep(values=(1.0,)), tmp_path / "out", executor=InlineExecutor(), cache=cache, task_fn=fn,
                  resume=True)
    again = run_sweep(_sweep(), tmp_path / "out", executor=InlineExecutor(), cache=cache, task_fn=fn, resume=True)
    assert (again.n_run, again.n_already_done) == (0, 6)


def test_retry_failed_reruns_only_failed_tasks(tmp_path):
    cache = _cache(tmp_path)
    run_sweep(_sweep(), tmp_path / "out", executor=InlineExecutor(), cache=cache,
              task_fn=FakeTask(fail_if=("stereo_sensor.read_noise_e", 30.0)))
    # (a new task function is a different run; the same one with the failure fixed is the use case)
    plan_fn = ResultsStore(tmp_path / "out").plan["task_fn"]
    assert plan_fn == "harness.benchmarks.engine:FakeTask"
    r = run_sweep(_sweep(), tmp_path / "out", executor=InlineExecutor(), cache=cache, task_fn=FakeTask(),
                  resume=True, retry_failed=True)
    assert (r.n_already_done, r.n_run, r.n_ok) == (4, 2, 2)


def test_schedule_order_renders_distinct_scenes_first():
    s = _sweep(values=(1.0, 2.0), seeds=2)  # render keys: seed 0, seed 1, seed 0, seed 1
    order = schedule_order(s.tasks)
    assert [t.render_key for t in order[:2]] == [s.tasks[0].render_key, s.tasks[1].render_key]
    assert sorted(t.task_id for t in order) == sorted(t.task_id for t in s.tasks)


@pytest.mark.slow  # starts a Dask cluster
def test_dask_and_local_give_identical_results(tmp_path):
    """The same sweep through the local pool and a local Dask cluster (2 worker processes)."""
    distributed = pytest.importorskip("distributed")
    from harness.sweep.dask_executor import DaskExecutor
    fn = FakeTask(fail_if=("stereo_sensor.read_noise_e", 30.0))
    run_sweep(_sweep(), tmp_path / "local", executor=LocalExecutor(2), cache=_cache(tmp_path, "c1"), task_fn=fn)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None,
                                  silence_logs=40) as cluster:
        report = run_sweep(_sweep(), tmp_path / "dask", executor=DaskExecutor(cluster.scheduler_address),
                           cache=_cache(tmp_path, "c2"), task_fn=fn)
    assert (report.n_ok, report.n_failed) == (4, 2)
    local, dask = ResultsStore(tmp_path / "local").rows(), ResultsStore(tmp_path / "dask").rows()
    assert stable(dask) == stable(local)
    assert {r["executor"] for r in dask} == {"dask"} and {r["executor"] for r in local} == {"local"}


def test_unreachable_scheduler_is_a_usage_error_before_anything_is_written(tmp_path):
    pytest.importorskip("distributed")
    from harness.sweep.dask_executor import DaskExecutor
    with pytest.raises(UsageError, match="cannot reach the Dask scheduler"):
        run_sweep(_sweep(), tmp_path / "out", executor=DaskExecutor("tcp://127.0.0.1:9", connect_timeout_s=1),
                  cache=_cache(tmp_path), task_fn=FakeTask())
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(importlib.util.find_spec("harness.experiment.pipeline") is None,
                    reason="harness.experiment.pipeline (render_experiment, evaluate) is not in this checkout yet")
def test_end_to_end_with_the_real_pipeline(tmp_path):
    """A tiny real sweep: Mitsuba renders once, the second task (new read noise) re-uses it.
    (3 sway frames: the sway lag metric needs at least 3.)"""
    sweep = sweep_from_mapping({"base": "paper-lab",
                                "set": {"render.resolution_scale": 0.1, "render.spp": 2,
                                        "sway_sequence.timing.n_frames": 3},
                                "axes": [{"key": "stereo_sensor.read_noise_e", "values": [2.0, 20.0]}]})
    report = run_sweep(sweep, tmp_path / "out", executor=LocalExecutor(1), cache=RenderCache(tmp_path / "cache"))
    rows = ResultsStore(tmp_path / "out").rows()
    assert [r["status"] for r in rows] == ["ok", "ok"], [r["error"] for r in rows]
    assert (report.renders, report.cache_hits) == (1, 1)
    assert rows[0]["backend"] != "none" and rows[0]["mitsuba_version"]
    assert any(k.startswith("metric.sway.") for k in rows[0]) and any(k.startswith("metric.stereo.") for k in rows[0])



#: The task timeout in the hang tests [s]: short, and long enough for a spawned worker to start.
HANG_TIMEOUT_S = 3.0


def _hanging_sweep(**top):
    """Four tasks; the two with :class:`harness.testing.faults.HangingSway` never return."""
    return sweep_from_mapping({
        "base": "paper-lab", "set": {"modules.stereo": FAKE_MODULES["modules.stereo"]}, **top,
        "axes": [{"key": "modules.sway", "values": [FAKE_MODULES["modules.sway"], "harness.testing.faults:HangingSway"]},
                 {"key": "stereo_sensor.read_noise_e", "values": [2.0, 30.0]}]})


def test_a_task_that_never_returns_times_out_and_the_sweep_goes_on(tmp_path):
    """Before: a module whose measure() never returns hung the sweep forever. Now the worker
    running it is replaced after the timeout, the task is recorded as failed with the reason, and
    the other tasks finish normally."""
    import time
    sweep = _hanging_sweep(task_timeout_s=HANG_TIMEOUT_S)
    assert sweep.spec.task_timeout_s == HANG_TIMEOUT_S
    t0 = time.perf_counter()
    report = run_sweep(sweep, tmp_path / "out", executor=LocalExecutor(2, cores=2), cache=_cache(tmp_path),
                       task_fn=FakeTask())
    elapsed_s = time.perf_counter() - t0
    rows = ResultsStore(tmp_path / "out").rows()
    hung = [r for r in rows if r["param.modules.sway"].endswith("HangingSway")]
    assert len(rows) == 4 and len(hung) == 2
    assert [r["status"] for r in hung] == ["failed", "failed"]
    assert all(r["error"] == f"timed out after {HANG_TIMEOUT_S:g} s" for r in hung), hung
    assert [r["status"] for r in rows if r not in hung] == ["ok", "ok"]
    assert (report.n_ok, report.n_failed) == (2, 2)
    assert elapsed_s < 60, elapsed_s


def test_task_timeout_is_a_checked_sweep_key_with_a_default():
    from harness.sweep.spec import DEFAULT_TASK_TIMEOUT_S
    assert _sweep().spec.task_timeout_s == DEFAULT_TASK_TIMEOUT_S == 1800
    assert _sweep().plan()["sweep"]["task_timeout_s"] == DEFAULT_TASK_TIMEOUT_S
    for bad in (0, -1.0, float("inf"), "10", True):
        with pytest.raises(ScenarioError, match="task_timeout_s: got"):
            _hanging_sweep(task_timeout_s=bad)


def test_the_command_line_overrides_the_timeout(tmp_path, capsys):
    from harness.cli.main import main
    sweep = tmp_path / "hang.toml"
    sweep.write_text('base = "paper-lab"\n[set]\n"modules.stereo" = "harness.benchmarks.engine:FakeStereo"\n'
                     '"modules.sway" = "harness.testing.faults:HangingSway"\n')
    rc = main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"),
               "--workers", "1", "--task-fn", "harness.benchmarks.engine:fake_task",
               "--task-timeout-s", f"{HANG_TIMEOUT_S:g}"])
    assert rc == 1
    (row,) = ResultsStore(tmp_path / "out").rows()
    assert row["error"] == f"timed out after {HANG_TIMEOUT_S:g} s"
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o2"), "--task-timeout-s", "0"]) == 2
    assert "--task-timeout-s must be a positive number of seconds" in capsys.readouterr().err


def _local_cluster(n_workers: int, **kw):
    distributed = pytest.importorskip("distributed")
    return distributed.LocalCluster(n_workers=n_workers, processes=True, threads_per_worker=1,
                                    dashboard_address=None, host="127.0.0.1", silence_logs=40, **kw)


def test_a_scheduler_without_workers_is_an_infrastructure_error_before_anything_is_written(tmp_path):
    """Before: --scheduler at a scheduler with no workers hung silently. Now it waits the
    bounded time and says why (InfrastructureError: the command line exits 3)."""
    import time

    from harness.errors import InfrastructureError
    from harness.sweep.dask_executor import DaskExecutor
    with _local_cluster(0) as cluster:
        t0 = time.perf_counter()
        with pytest.raises(InfrastructureError, match="no Dask worker joined within 1 s"):
            run_sweep(_sweep(), tmp_path / "out", executor=DaskExecutor(cluster.scheduler_address, worker_wait_s=1.0),
                      cache=_cache(tmp_path), task_fn=FakeTask())
        assert time.perf_counter() - t0 < 15
    assert not (tmp_path / "out").exists()
    assert InfrastructureError("x").exit_code == 3


def test_a_lost_scheduler_leaves_unfinished_tasks_missing_for_resume(tmp_path):
    """Before: a scheduler lost mid-sweep recorded 36 tasks as failed ('scheduler-connection-
    lost') and exited 0; --resume then ran nothing. Now the sweep stops with InfrastructureError,
    every record it wrote is a real result, and --resume runs exactly the rest."""
    from harness.errors import InfrastructureError
    from harness.sweep.dask_executor import DaskExecutor
    from harness.testing.faults import slow_fake_task
    sweep = _sweep(values=(2.0, 5.0, 12.0, 20.0, 30.0), seeds=2)
    cluster = _local_cluster(1)
    seen = []

    def progress(result, done, total):
        if result is not None:
            seen.append(result)
            if len(seen) == 2:
                cluster.close()  # the scheduler goes, with the sweep half done
    try:
        with pytest.raises(InfrastructureError, match="lost the Dask scheduler"):
            run_sweep(sweep, tmp_path / "out", executor=DaskExecutor(cluster.scheduler_address),
                      cache=_cache(tmp_path), task_fn=slow_fake_task, progress=progress)
    finally:
        cluster.close()
    done = ResultsStore(tmp_path / "out").completed()
    assert 2 <= len(done) < len(sweep.tasks) and set(done.values()) == {"ok"}
    report = run_sweep(sweep, tmp_path / "out", executor=LocalExecutor(1), cache=_cache(tmp_path),
                       task_fn=slow_fake_task, resume=True)
    assert report.n_run == len(sweep.tasks) - len(done) and report.n_failed == 0


@pytest.mark.slow  # about 25 s: the stuck worker is ended and its nanny starts a fresh one, twice
def test_a_dask_task_past_its_timeout_is_failed_and_the_sweep_goes_on(tmp_path):
    from harness.sweep.dask_executor import DaskExecutor
    with _local_cluster(1) as cluster:
        report = run_sweep(_hanging_sweep(task_timeout_s=HANG_TIMEOUT_S), tmp_path / "out",
                           executor=DaskExecutor(cluster.scheduler_address), cache=_cache(tmp_path),
                           task_fn=FakeTask())
    rows = ResultsStore(tmp_path / "out").rows()
    assert (report.n_ok, report.n_failed) == (2, 2)
    assert sorted(r["error"] for r in rows if r["status"] == "failed") == [f"timed out after {HANG_TIMEOUT_S:g} s"] * 2
