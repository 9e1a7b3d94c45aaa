"""Gate power on the real modules: injected regressions fail the gate every time, unchanged modules never.

The condition is the gate suite's nominal one (``scenes/sweeps/gate.toml``, steady light, level
rail). Each seed is rendered once into a render cache and re-evaluated by the unchanged modules
and by each wrapped module of :mod:`harness.testing.injected` (sway bias +0.1°, marker range
+1 %, +10 % sway dropouts, sway latency +50 %). The baseline is the unchanged modules on
:data:`BASELINE_SEEDS`; the candidates run on fresh seeds (disjoint from the baseline's) in two
windows of 5 (:data:`WINDOWS`) and, for the unchanged modules, on all 10 together. Every
candidate is judged the way ``craneval gate`` judges (:func:`harness.cli_gate.judge`: the gate's
metrics, Holm over them, the registry thresholds, the latency's threshold relative to the
baseline). Baseline and fresh seeds are evaluated in alternation, so that a change of the
machine's load during the test reaches both sides of the wall-clock latency comparison, and every
timed evaluation of a render follows an untimed one (warm caches for all).

Expected values come from the injections themselves: each is far beyond its metric's threshold
(0.1° vs 0.05°; 1 % vs 0.5 %; 10 percentage points vs 5; 50 % vs a 25 % latency tolerance) and
far beyond the seed-to-seed spread measured on this condition (sway bias ±0.01°, marker mean
error ±0.1 %, no dropouts).
"""
from __future__ import annotations

import dataclasses
import sys

import pytest

from harness import cli_gate
from harness.cache import RenderCache
from harness.experiment import experiment_from_mapping, render_key
from harness.pipeline import Outcome, evaluate_stereo, evaluate_sway, render_experiment
from harness.testing.injected import INJECTED
from scenes.scenario import _read_toml

#: Baseline seeds, as many as the committed baseline's: exact Mann-Whitney reaches Holm's α/m for
#: this suite's comparisons with 5 fresh seeds from 6 on (min_baseline_seeds(5, 12)); 10 leave room
#: for a few close pairs in the wall-clock latency, whose seed-to-seed spread follows the load.
BASELINE_SEEDS = tuple(range(1000, 1000 + cli_gate.BASELINE_MIN_SEEDS))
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
    """The gate suite's fixed keys over its base, without its axes: the suite's nominal condition."""
    data = _read_toml(cli_gate.SUITE)
    mapping = {"preset": data["base"]}
    return mapping, [f"{k}={_toml(v)}" for k, v in data.get("set", {}).items() if k != "seed"]


def _toml(v) -> str:
    from harness.report_sweep import _toml_value
    return _toml_value(v)


def _with_module(exp, role: str, path: str):
    return dataclasses.replace(exp, modules=dataclasses.replace(exp.modules, **{role: path}))


@pytest.fixture(scope="module")
def power_runs(tmp_path_factory):
    """seed -> {variant: Outcome}, for the unchanged modules and every injection (fresh seeds only)."""
    mapping, overrides = _nominal_mapping()
    cache = RenderCache(tmp_path_factory.mktemp("renders"), max_bytes=None)
    order = [s for pair in zip(BASELINE_SEEDS, FRESH_SEEDS) for s in pair]
    order += [s for s in BASELINE_SEEDS + FRESH_SEEDS if s not in order]
    out: dict[int, dict[str, Outcome]] = {}
    exps = {}
    for seed in order:
        exp = experiment_from_mapping(mapping, overrides=overrides + [f"seed={seed}"])
        exps[seed] = exp
        renders = cache.get_or_render(render_key(exp), lambda: render_experiment(exp))
        # a first pass over the frames warms the caches, so that every timed pass (the baseline's,
        # the unchanged candidate's, the injected ones') runs warm: otherwise the injections, timed
        # second, would look faster than they are
        evaluate_sway(exp, renders)
        st, sw = evaluate_stereo(exp, renders), evaluate_sway(exp, renders)
        out[seed] = {"unchanged": (st, sw)}
        if seed in FRESH_SEEDS:
            for name, (role, path) in INJECTED.items():
                changed = _with_module(exp, role, path)
                if role == "stereo":  # the other module's part is the unchanged one's
                    out[seed][name] = (evaluate_stereo(changed, renders), sw)
                else:
                    out[seed][name] = (st, evaluate_sway(changed, renders))
    assert cache.stats.renders == len(order), "each seed is rendered once"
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
        assert result.exit_code == 0, result.to_markdown(all_rows=False)


#: Open (issue 7): the wall-clock latency of a ~0.6 ms sway frame varies between seeds and with
#: the machine's load by as much as the injected +50 %, so 5 fresh seeds against 8 baseline seeds
#: do not always reach Holm's corrected level (measured: one of the two windows passes at load
#: 1.5-5, with a sleep and with a CPU-proportional spin alike). Not strict: when it is caught, fine.
_LATENCY_OPEN = pytest.mark.xfail(reason="gate power on +50 % sway latency is not yet reliable on a shared "
                                         "machine (issue 7 note)", strict=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", [pytest.param(n, marks=_LATENCY_OPEN) if n == "sway latency +50 %" else n
                                  for n in INJECTED])
def test_each_injected_regression_fails_every_time(power_runs, name):
    exps, outs = power_runs
    baseline = _run(exps, outs, BASELINE_SEEDS, "unchanged")
    role = INJECTED[name][0]
    other = "stereo" if role == "sway" else "sway"
    for seeds in WINDOWS:
        result = cli_gate.judge(baseline, _run(exps, outs, seeds, name))
        print(f"{name}, fresh seeds {seeds[0]}..{seeds[-1]}: {_summary(result)}", file=sys.stderr)
        assert result.exit_code == 1, result.to_markdown(all_rows=False)
        failing = {c.metric for c in result.failures}
        assert EXPECTED[name] in failing, result.to_markdown(all_rows=False)
        # the other module's metrics are the unchanged ones' values: they must not move
        assert not {m for m in failing if m.startswith(FAMILY[other])}, failing
