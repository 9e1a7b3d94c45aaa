"""Sweep files: expansion by each sampler, seeds, stable task ids, and validation of everything at once."""
from __future__ import annotations

import numpy as np
import pytest

from harness.sweep.spec import MAX_TASKS, load_sweep, set_path, spec_hash, sweep_from_mapping
from harness.sweep.samplers import AxisSpec, SamplerSpec, lhs_points, random_points
from scenes.errors import ScenarioError

FAKE = {"modules.stereo": "harness.benchmarks.engine:FakeStereo",
        "modules.sway": "harness.benchmarks.engine:FakeSway"}


def _sweep(axes=(), sampler=None, set_=None, **kw):
    data = {"base": "paper-lab", "set": {**FAKE, **(set_ or {})}, "axes": list(axes)}
    if sampler is not None:
        data["sampler"] = sampler
    data.update(kw)
    return sweep_from_mapping(data)


def _problems(data) -> list[str]:
    with pytest.raises(ScenarioError) as e:
        sweep_from_mapping(data)
    return e.value.problems


# -- expansion ---------------------------------------------------------------------------------

def test_grid_is_the_product_last_axis_fastest_with_values_set():
    s = _sweep([{"key": "stereo_sensor.read_noise_e", "values": [2.0, 12.0]},
                {"key": "render.spp", "values": [4, 8, 16]}], set_={"render.max_depth": 2})
    assert [t.params for t in s.tasks] == [
        (("stereo_sensor.read_noise_e", a), ("render.spp", b)) for a in (2.0, 12.0) for b in (4, 8, 16)]
    for t in s.tasks:
        assert t.experiment.stereo_sensor.read_noise_e == t.params_dict["stereo_sensor.read_noise_e"]
        assert t.experiment.scenario.render.spp == t.params_dict["render.spp"]
        assert t.experiment.scenario.render.max_depth == 2
    assert len({t.task_id for t in s.tasks}) == 6


def test_range_axis_grid_linear_log_and_integer():
    s = _sweep([{"key": "render.spp", "range": [4, 64], "steps": 3, "log": True, "integer": True}])
    assert [t.params_dict["render.spp"] for t in s.tasks] == [4, 16, 64]
    s = _sweep([{"key": "stereo_sensor.read_noise_e", "range": [0.0, 10.0], "steps": 5}])
    assert [t.params_dict["stereo_sensor.read_noise_e"] for t in s.tasks] == [0.0, 2.5, 5.0, 7.5, 10.0]


def test_seeds_per_point_runs_each_point_with_consecutive_seeds():
    s = _sweep([{"key": "render.spp", "values": [4, 8]}], sampler={"seeds_per_point": 3}, set_={"seed": 10})
    assert [(t.point, t.replicate, t.seed) for t in s.tasks] == [
        (0, 0, 10), (0, 1, 11), (0, 2, 12), (1, 0, 10), (1, 1, 11), (1, 2, 12)]
    assert all(t.experiment.scenario.seed == t.seed for t in s.tasks)


def test_task_id_is_the_resolved_spec_not_how_it_was_written():
    """20 and 20.0 are the same float key; nested and dotted [set] are the same; the name is a label."""
    a = _sweep([{"key": "stereo_sensor.read_noise_e", "values": [20]}], set_={"render.spp": 4})
    b = sweep_from_mapping({"base": "paper-lab", "name": "other", "set": {"render": {"spp": 4}, **FAKE},
                            "axes": [{"key": "stereo_sensor.read_noise_e", "values": [20.0]}]})
    assert a.tasks[0].task_id == b.tasks[0].task_id
    assert a.tasks[0].spec_hash == spec_hash(b.tasks[0].experiment)
    c = _sweep([{"key": "stereo_sensor.read_noise_e", "values": [21.0]}], set_={"render.spp": 4})
    assert c.tasks[0].task_id != a.tasks[0].task_id
    # A sensor-only change keeps the render key: the cache will re-use the renders.
    assert c.tasks[0].render_key == a.tasks[0].render_key


def test_array_entries_are_addressed_by_index():
    s = _sweep([{"key": "lighting.lamps.1.cct_k", "values": [3000.0, 5000.0]}])
    assert [t.experiment.scenario.lighting.lamps[1].cct_k for t in s.tasks] == [3000.0, 5000.0]
    assert s.tasks[0].experiment.scenario.lighting.lamps[0].cct_k == 4000.0  # the preset's, untouched


def test_random_and_lhs_are_seeded_and_recorded():
    axes = [{"key": "stereo_sensor.read_noise_e", "range": [1.0, 30.0]}, {"key": "render.spp", "values": [4, 8, 16]}]
    for kind in ("random", "lhs"):
        a = _sweep(axes, sampler={"kind": kind, "n": 7, "seed": 5})
        b = _sweep(axes, sampler={"kind": kind, "n": 7, "seed": 5})
        c = _sweep(axes, sampler={"kind": kind, "n": 7, "seed": 6})
        assert [t.task_id for t in a.tasks] == [t.task_id for t in b.tasks]
        assert [t.task_id for t in a.tasks] != [t.task_id for t in c.tasks]
        assert a.plan()["sweep"]["sampler"]["seed"] == 5
        for t in a.tasks:
            assert 1.0 <= t.params_dict["stereo_sensor.read_noise_e"] <= 30.0


def test_adding_an_axis_leaves_the_other_axes_draws_alone():
    """Each axis draws from its own stream (seed, sampler, key)."""
    one = (AxisSpec(key="a.x", range=(0.0, 1.0)),)
    two = one + (AxisSpec(key="b.y", range=(5.0, 6.0)),)
    spec = SamplerSpec(kind="random", n=5, seed=1)
    assert [p[0] for p in random_points(one, spec)] == [p[0] for p in random_points(two, spec)]


def test_lhs_puts_one_draw_in_each_stratum_of_every_axis():
    """McKay et al. (1979): n strata per axis, each hit exactly once."""
    n = 11
    axes = (AxisSpec(key="a.x", range=(0.0, 1.0)), AxisSpec(key="b.y", range=(10.0, 20.0)))
    pts = np.array(lhs_points(axes, SamplerSpec(kind="lhs", n=n, seed=3)))
    assert sorted(np.floor(pts[:, 0] * n).astype(int)) == list(range(n))
    assert sorted(np.floor((pts[:, 1] - 10.0) / 10.0 * n).astype(int)) == list(range(n))


def test_integer_random_axis_hits_every_integer_in_range():
    axes = (AxisSpec(key="a.x", range=(1, 4), integer=True),)
    vals = [p[0] for p in random_points(axes, SamplerSpec(kind="random", n=400, seed=0))]
    assert set(vals) == {1, 2, 3, 4}
    assert all(isinstance(v, int) for v in vals)


def test_identical_points_run_once():
    s = _sweep([{"key": "render.spp", "values": [4, 8]}], sampler={"kind": "random", "n": 12, "seed": 0})
    assert len(s.tasks) == 2 and s.n_duplicates == 10 and s.n_points == 12


def test_overrides_join_set_and_conflict_with_axes():
    s = sweep_from_mapping({"base": "paper-lab", "set": FAKE, "axes": [{"key": "render.spp", "values": [4]}]},
                           overrides=["render.max_depth=2"])
    assert s.tasks[0].experiment.scenario.render.max_depth == 2
    with pytest.raises(ScenarioError, match="both swept and fixed"):
        sweep_from_mapping({"base": "paper-lab", "axes": [{"key": "render.spp", "values": [4]}]},
                           overrides=["render.spp=2"])


def test_base_path_is_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "exp.toml").write_text('preset = "paper-lab"\n[render]\nspp = 3\n')
    (tmp_path / "s.toml").write_text('base = "exp.toml"\n[[axes]]\nkey = "render.max_depth"\nvalues = [2, 3]\n')
    s = load_sweep(tmp_path / "s.toml")
    assert s.spec.name == "s"
    assert [t.experiment.scenario.render.spp for t in s.tasks] == [3, 3]


def test_set_path_reports_bad_array_addresses():
    data = {"a": [{"x": 1}]}
    set_path(data, "a.0.x", 2)
    assert data == {"a": [{"x": 2}]}
    with pytest.raises(ValueError, match="has 1 entries"):
        set_path(data, "a.3.x", 2)
    with pytest.raises(ValueError, match="address an entry by its index"):
        set_path(data, "a.x", 2)


# -- validation ----------------------------------------------------------------------------------

def test_every_structural_problem_at_once():
    problems = _problems({
        "base": "paper-lab", "extra": 1,
        "sampler": {"kind": "grdi", "seeds": 2},
        "axes": [{"key": "render.spp"}, {"key": "render.max_depth", "range": [2, 4]}, {"values": [1]},
                 {"key": "x.y", "values": [1], "steps": 3}]})
    text = "\n".join(problems)
    for expected in ("extra: unknown key", "sampler.kind: 'grdi' is not a sampler", "sampler.seeds: unknown key",
                     "axes[0] (render.spp): give exactly one of values", "axes[2].key: missing",
                     "axes[3] (x.y).steps: only for a range axis"):
        assert expected in text, (expected, text)


def test_grid_range_needs_steps_and_random_needs_n():
    assert any("steps: missing" in p for p in _problems(
        {"base": "paper-lab", "axes": [{"key": "render.spp", "range": [1, 4]}]}))
    assert any("sampler.n: missing" in p for p in _problems(
        {"base": "paper-lab", "sampler": {"kind": "lhs"}, "axes": [{"key": "render.spp", "range": [1, 4]}]}))


def test_a_bad_axis_value_is_reported_once_with_its_axis_and_key():
    """One bad value in a 2 x 3 grid: one message naming axes[1], not one per grid point."""
    problems = _problems({"base": "paper-lab", "set": {"render.sppp": 3},
                          "axes": [{"key": "stereo_sensor.read_noise_e", "values": [1.0, 2.0]},
                                   {"key": "render.spp", "values": [4, 0, "many"]},
                                   {"key": "haze.visiblity_m", "values": [10.0]}]})
    assert len(problems) == 4, problems
    assert problems[0].startswith("base 'paper-lab' with [set]: render.sppp: unknown key (did you mean 'spp'?)")
    assert problems[1].startswith("axes[1] (render.spp) value 0: render.spp: 0 is out of range")
    assert problems[2].startswith("axes[1] (render.spp) value 'many': render.spp: got str")
    assert problems[3].startswith("axes[2] (haze.visiblity_m) value 10.0: haze.visiblity_m: unknown key")


def test_combinations_that_fail_are_named_by_point():
    """Each width is valid alone; only mixed camera/sensor widths break the cross-field check.
    (704 px, not 320: a 320 px image would put paper-lab's marker targets outside it, which the
    feasibility checks refuse on their own since the any-crane requirements.)"""
    problems = _problems({"base": "paper-lab", "axes": [
        {"key": "stereo_camera.camera.width_px", "values": [640, 704]},
        {"key": "stereo_sensor.width_px", "values": [640, 704]}]})
    assert len(problems) == 2
    assert problems[0].startswith("point 1 (stereo_camera.camera.width_px=640, stereo_sensor.width_px=704, seed=0)")
    assert "does not match" in problems[0]


def test_too_many_tasks_is_refused_before_sampling():
    problems = _problems({"base": "paper-lab", "sampler": {"kind": "random", "n": MAX_TASKS, "seeds_per_point": 2},
                          "axes": [{"key": "render.spp", "values": [4]}]})
    assert any("more than" in p for p in problems)


def test_missing_and_unknown_bases(tmp_path):
    assert _problems({"base": "paper-lob"})[0].startswith("base: 'paper-lob' is neither a preset (did you mean 'paper-lab'?)")
    assert "file not found" in _problems({"base": str(tmp_path / "nope.toml")})[0]
    assert _problems({})[0].startswith("base: missing")


def test_bad_toml_and_missing_sweep_file(tmp_path):
    (tmp_path / "bad.toml").write_text("base = 'paper-lab'\n[[axes]\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_sweep(tmp_path / "bad.toml")
    with pytest.raises(ScenarioError, match="file not found"):
        load_sweep(tmp_path / "none.toml")


#: What refusing an oversized sweep may cost: it is arithmetic on the axes, before any value exists.
REFUSE_WITHIN_S = 1.0
REFUSE_WITHIN_BYTES = 20 * 2**20


@pytest.mark.parametrize("axes, sampler, named", [
    ([{"key": "render.spp", "range": [4, 64], "steps": 10**9}], None, "axes[0] (render.spp): 1000000000 steps"),
    ([{"key": "stereo_sensor.read_noise_e", "range": [1.0, 30.0], "steps": 100_000}],
     {"seeds_per_point": 10_000}, "x 10000 seeds = 1000000000 tasks"),
    ([{"key": "render.spp", "range": [4, 64], "integer": True}], {"kind": "random", "n": 10**9},
     "1000000000 points (sampler.n)"),
])
def test_an_oversized_sweep_is_refused_at_once_without_memory(axes, sampler, named):
    """Before: steps = 1e9 grew past 3 GB in 16 s, 100 000 steps x 10 000 seeds validated for
    minutes: the task count is arithmetic on the axes and must come before any value is made."""
    import time
    import tracemalloc
    data = {"base": "paper-lab", "set": dict(FAKE), "axes": axes}
    if sampler is not None:
        data["sampler"] = sampler
    tracemalloc.start()
    t0 = time.perf_counter()
    problems = _problems(data)
    elapsed_s = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert elapsed_s < REFUSE_WITHIN_S and peak < REFUSE_WITHIN_BYTES, (elapsed_s, peak)
    text = "\n".join(problems)
    assert named in text and f"more than the limit of {MAX_TASKS}" in text, text
