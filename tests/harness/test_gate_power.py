"""Gate power on the real modules: injected regressions fail the gate every time, unchanged modules never.

The condition is the gate suite's nominal one (``scenes/sweeps/gate.toml``, steady light, level
rail). Each seed is rendered once into a render cache and re-evaluated by the unchanged modules
and by each wrapped module of :mod:`harness.testing.injected` (sway bias +0.1°, marker range
+1 %, +10 % sway dropouts, sway latency +50 %). The baseline is the unchanged modules on
:data:`BASELINE_SEEDS`; the candidates run on fresh seeds (disjoint from the baseline's) in two
windows of 5 (:data:`WINDOWS`) and, for the unchanged modules, on all 10 together. Every
candidate is judged the way ``craneval gate`` judges (:func:`harness.gate.suite.judge`: the gate's
metrics, Holm over them, the registry thresholds, the latency's threshold relative to the
baseline). Baseline and fresh seeds are evaluated in alternation, so that a change of the
machine's load during the test reaches both sides of the wall-clock latency comparison.

Latency is measured as a benchmark measures a deterministic computation: every sway evaluation
(baseline, unchanged candidate, injected) is repeated in :data:`LATENCY_PASSES` rounds over all
seeds, and the pass with the smallest median latency counts; its other scores are the same in
every pass. This machine's speed drifts over seconds: with unchanged code and data the fastest
frame of a 20-frame pass moved between 0.50 and 0.87 ms, and a single pass per seed then spreads
the seeds as far as the injected +50 % (one window in two missed it, with a sleep and with a spin).

Expected values come from the injections themselves: each is far beyond its metric's threshold
(0.1° vs 0.05°; 1 % vs 0.5 %; 10 percentage points vs 5; 50 % vs a 25 % latency tolerance) and
far beyond the seed-to-seed spread measured on this condition (sway bias ±0.01°, marker mean
error ±0.1 %, no dropouts).
"""
from __future__ import annotations

import dataclasses
import sys

import pytest

from harness.experiment.pipeline import Outcome, evaluate_stereo, evaluate_sway
from harness.experiment.spec import experiment_from_mapping, render_key
from harness.gate import render_markdown
from harness.gate import suite as cli_gate
from harness.io.cache import RenderCache
from harness.render.renders import render_experiment
from harness.testing.injected import INJECTED
from scenes.scenario import _read_toml

#: Baseline seeds, as many as the committed baseline's: exact Mann-Whitney reaches Holm's α/m for
#: this suite's comparisons with 5 fresh seeds from 6 on (min_baseline_seeds(5, 12)); 10 leave room
#: for a few close pairs in the wall-clock latency, whose seed-to-seed spread follows the load.
BASELINE_SEEDS = tuple(range(1000, 1000 + cli_gate.BASELINE_MIN_SEEDS))
#: Timed passes (rounds over all seeds) per sway evaluation; the fastest counts.
LATENCY_PASSES = 3
#: Fresh seeds, and the windows of 5 that each make one gate run.
FRESH_SEEDS = tuple(range(10))
WINDOWS = (FRESH_SEEDS[:5], FRESH_SEEDS[5:])
#: What each injection must show up in (besides, possibly, other metrics of the same module).
EXPECTED = {
    "sway bias +0.1 deg": "sway.bias_deg",
    "marker range +1 %": "marker.range_error_mean_pct",
    "sway dropouts +10 %": "sway.dropout_rate",
    "sway latency +50 %": "sway.latency_median_ms",
}
#: Metric family prefixes each module produces (an injection into one must not fail the other).
FAMILY = {"sway": ("sway.",), "stereo": ("marker.", "disparity.", "depth.", "heightmap.")}


def _nominal_mapping() -> tuple[dict, list[str]]:
    """The gate suite's fixed keys over its base, without its axes: the suite's nominal condition,
    without the down-looking rig (the injections are into the stereo and side sway modules; the
    rig's render would only add time)."""
    data = _read_toml(cli_gate.SUITE)
    mapping = {"preset": data["base"]}
    return mapping, [f"{k}={_toml(v)}" for k, v in data.get("set", {}).items()
                     if k != "seed" and not k.startswith("downlook.")]


def _toml(v) -> str:
    from harness.sweep.toml_writer import toml_value
    return toml_value(v)


def _with_module(exp, role: str, path: str):
    return dataclasses.replace(exp, modules=dataclasses.replace(exp.modules, **{role: path}))


@pytest.fixture(scope="module")
def power_runs(tmp_path_factory):
    """seed -> {variant: (stereo Outcome, sway Outcome)}, for the unchanged modules and every
    injection (fresh seeds only)."""
    mapping, overrides = _nominal_mapping()
    cache = RenderCache(tmp_path_factory.mktemp("renders"), max_bytes=None)
    order = [s for pair in zip(BASELINE_SEEDS, FRESH_SEEDS) for s in pair]
    order += [s for s in BASELINE_SEEDS + FRESH_SEEDS if s not in order]
    exps = {seed: experiment_from_mapping(mapping, overrides=overrides + [f"seed={seed}"]) for seed in order}
    stereo: dict[tuple[int, str], Outcome] = {}
    sway: dict[tuple[int, str], list[Outcome]] = {}
    for rnd in range(LATENCY_PASSES):
        # the passes are whole rounds over every seed, so that they meet the machine at different moments
        for seed in order:
            exp = exps[seed]
            renders = cache.get_or_render(render_key(exp), lambda: render_experiment(exp))
            variants = {"unchanged": exp}
            if seed in FRESH_SEEDS:
                variants.update({name: _with_module(exp, role, path) for name, (role, path) in INJECTED.items()})
            for name, e in variants.items():
                role = INJECTED[name][0] if name in INJECTED else None
                if rnd == 0 and role != "sway":
                    stereo[seed, name] = evaluate_stereo(e, renders)
                if role != "stereo":
                    sway.setdefault((seed, name), []).append(evaluate_sway(e, renders))
    assert cache.stats.renders == len(order), "each seed is rendered once"
    out: dict[int, dict[str, tuple[Outcome, Outcome]]] = {}
    for seed in order:
        for name in ["unchanged", *(INJECTED if seed in FRESH_SEEDS else ())]:
            role = INJECTED[name][0] if name in INJECTED else None
            passes = sway[seed, "unchanged" if role == "stereo" else name]
            assert len({p.metrics["sway.dropout_rate"] for p in passes}) == 1, "scores must not depend on the pass"
            fastest = min(passes, key=lambda p: p.metrics["sway.latency_median_ms"])
            out.setdefault(seed, {})[name] = (stereo[seed, "unchanged" if role == "sway" else name], fastest)
    return exps, out


def _run(exps, outs, seeds, variant: str):
    """The gate's view of ``variant`` on ``seeds``: one condition, the unchanged modules' identity
    (an injection stands for a code change inside the same module, which is what the gate judges)."""
    records = []
    for s in seeds:
        st, sw = outs[s][variant]
        o = Outcome({**st.metrics, **sw.metrics}, {**st.counts, **sw.counts})
        records.append(cli_gate.GateRecord("nominal", cli_gate.condition_hash(exps[s]), s, True, o.metrics,
                                           o.counts))
    modules = {"stereo": "sensors.stereo:MotionStereo[refined]", "sway": "sensors.sway:RopeSwaySensor[refined]"}
    return cli_gate.samples_from_records(records, modules=modules, commit="test")


def _summary(result) -> str:
    fails = ", ".join(f"{c.metric} ({c.reason})" for c in result.failures) or "none"
    return f"exit {result.exit_code}; failing: {fails}"


@pytest.mark.slow
def test_unchanged_modules_never_fail_over_10_fresh_seeds(power_runs):
    exps, outs = power_runs
    baseline = _run(exps, outs, BASELINE_SEEDS, "unchanged")
    for seeds in (*WINDOWS, FRESH_SEEDS):
        result = cli_gate.judge(baseline, _run(exps, outs, seeds, "unchanged"))
        print(f"unchanged, fresh seeds {seeds[0]}..{seeds[-1]} vs baseline {BASELINE_SEEDS[0]}..{BASELINE_SEEDS[-1]}: "
              f"{_summary(result)}", file=sys.stderr)
        assert result.n_tests >= 10, result.notes
        assert "sway.latency_median_ms" in {c.metric for c in result.comparisons}
        assert result.exit_code == 0, render_markdown(result, all_rows=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(INJECTED))
def test_each_injected_regression_fails_every_time(power_runs, name):
    exps, outs = power_runs
    baseline = _run(exps, outs, BASELINE_SEEDS, "unchanged")
    role = INJECTED[name][0]
    other = "stereo" if role == "sway" else "sway"
    for seeds in WINDOWS:
        result = cli_gate.judge(baseline, _run(exps, outs, seeds, name))
        print(f"{name}, fresh seeds {seeds[0]}..{seeds[-1]}: {_summary(result)}", file=sys.stderr)
        assert result.exit_code == 1, render_markdown(result, all_rows=False)
        failing = {c.metric for c in result.failures}
        assert EXPECTED[name] in failing, render_markdown(result, all_rows=False)
        # the other module's metrics are the unchanged ones' values: they must not move
        assert not {m for m in failing if m.startswith(FAMILY[other])}, failing
