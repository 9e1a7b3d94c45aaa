"""The regression gate (harness.gate.comparison): its statistics, its power and false alarms, its files.

Power and false alarms are shown on synthetic suites: each metric's per-seed values are normal
around a level with seed noise σ = threshold / ``NOISE_RATIO`` (thresholds from the registry), and
regressions are shifts in the metric's worse direction. The injected shifts are the regressions the
gate must catch, at twice the registry's default thresholds: sway bias +0.1°, marker range +1 %,
10 % more dropouts, latency +50 % of 20 ms. Every draw is seeded. Run this file as a script to print
the measured false-alarm rates and power (``.venv/bin/python tests/harness/test_gate.py``).
"""
from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.stats import mannwhitneyu

from harness import gate as G
from harness.metrics import get_metric, metric_versions, split_metric_name

#: Seed noise in units of the metric's threshold: threshold = NOISE_RATIO σ.
NOISE_RATIO = 3.0
#: The injected regressions, in units of the metric's threshold, and where they go.
INJECTED = {"sway.bias_deg": 2.0, "marker.range_error_mean_pct": 2.0, "sway.dropout_rate": 2.0,
            "sway.latency_median_ms": 2.0}
#: Ten metrics of every better-direction kind; a condition holds all ten.
SUITE_METRICS = ("sway.rmse_deg", "sway.bias_deg", "sway.dropout_rate", "sway.latency_median_ms",
                 "marker.range_error_mean_pct", "marker.coverage_1sigma", "marker.rms_rel_error_pct",
                 "depth.delta1", "disparity.bad_2px_pct[all]", "heightmap.rmse_m")
#: 10 conditions x 10 metrics = 100 comparisons: exact Mann-Whitney reaches α/m with 5 vs 10 seeds.
MW_CONDITIONS = 10
#: 20 conditions = 200 comparisons: beyond Mann-Whitney's floor with 5 vs 10, the bootstrap runs.
BOOT_CONDITIONS = 20
N_BASELINE, N_FRESH, N_FRESH_NULL = 10, 5, 10
#: Random repetitions of the null (unchanged) comparison, and of the power checks.
NULL_REPS = 200
POWER_DRAWS = 10
ALPHA = 0.05
#: Binomial slack on a family-wise rate measured over NULL_REPS repetitions (about 2 standard errors).
FWER_SLACK = 0.03
#: Monte-Carlo bootstrap vs the exact law: 200 000 resamples give a standard error below 0.0011.
MC_TOL = 0.005


def _level(metric: str) -> float:
    """A plausible baseline level: 0 for signed errors, well inside the range otherwise."""
    m = get_metric(metric)
    return {"zero": 0.0, "higher": 0.7, "lower": 10 * m.threshold}[m.better]


def _draw(rng, metric: str, n: int, shift_thresholds: float = 0.0, noise_ratio: float = NOISE_RATIO):
    m = get_metric(metric)
    sigma = m.threshold / noise_ratio
    sign = -1.0 if m.better == "higher" else 1.0          # the worse direction
    return (_level(metric) + sign * shift_thresholds * m.threshold + rng.normal(0.0, sigma, n)).tolist()


def _run(rng, n_conditions: int, n_seeds: int, shifts=None, noise_ratio: float = NOISE_RATIO,
         metrics=SUITE_METRICS) -> G.RunSamples:
    """A synthetic run; ``shifts`` maps (condition, metric) to a regression in threshold units."""
    shifts = shifts or {}
    samples = {f"c{i:02d}": {name: _draw(rng, name, n_seeds, shifts.get((f"c{i:02d}", name), 0.0), noise_ratio)
                             for name in metrics}
               for i in range(n_conditions)}
    return G.RunSamples(samples=samples, no_measurement={c: G.NoMeasurementCount(0, n_seeds) for c in samples},
                        provenance=G.Provenance(modules={"stereo": "sensors.stereo:Sensor[refined]",
                                                         "sway": "sensors.sway:Sensor[refined]"},
                                                scenarios={c: f"hash-{c}" for c in samples},
                                                seeds=tuple(range(n_seeds))))


def _false_alarm_rate(n_conditions, n_fresh, reps=NULL_REPS, noise_ratio=NOISE_RATIO, config=None, seed=0):
    fails = 0
    for r in range(reps):
        rng = np.random.default_rng([seed, r])
        base, cand = _run(rng, n_conditions, N_BASELINE, noise_ratio=noise_ratio), \
            _run(rng, n_conditions, n_fresh, noise_ratio=noise_ratio)
        fails += G.compare(base, cand, config=config).exit_code
    return fails / reps


def _power(n_conditions, shift, draws=POWER_DRAWS, noise_ratio=NOISE_RATIO, seed=1):
    """Share of injected comparisons marked worse, and share of draws whose verdict is fail."""
    caught = total = verdicts = 0
    for r in range(draws):
        rng = np.random.default_rng([seed, r])
        shifts = {("c00", name): shift for name in INJECTED}
        base = _run(rng, n_conditions, N_BASELINE, noise_ratio=noise_ratio)
        cand = _run(rng, n_conditions, N_FRESH, shifts, noise_ratio=noise_ratio)
        res = G.compare(base, cand)
        worse = {(c.condition_id, c.metric) for c in res.comparisons if c.status == "worse"}
        caught += len(worse & set(shifts))
        total += len(shifts)
        verdicts += res.exit_code
    return caught / total, verdicts / draws


# ---------------------------------------------------------------------------------------------
# statistics


def test_mann_whitney_floor():
    """1 / C(n_c + n_b, n_c): 1/252 for 5 vs 5, 1/3003 for 5 vs 10 — and scipy's exact test reaches it."""
    assert G.mannwhitney_floor(5, 5) == pytest.approx(1 / 252)
    assert G.mannwhitney_floor(5, 10) == pytest.approx(1 / 3003)
    p = mannwhitneyu(np.arange(10, 15), np.arange(10), alternative="greater", method="exact").pvalue
    assert p == pytest.approx(1 / 3003)


def test_min_baseline_seeds():
    """C(15, 5) = 3003 >= 150 / 0.05 (m = 150 fits 10 baseline seeds), C(18, 5) = 8568 >= 8000 (m = 400)."""
    assert G.min_baseline_seeds(5, 150) == 10
    assert G.min_baseline_seeds(5, 151) == 11
    assert G.min_baseline_seeds(5, 400) == 13
    assert G.min_baseline_seeds(5, 12) == 5                # 5 vs 5: 252 >= 12 / 0.05 = 240
    assert G.min_baseline_seeds(5, 13) == 6                # 260 > 252: 5 vs 5 handles m <= 12 only


def test_holm_hand_example():
    """p = .01, .04, .03, .005: sorted × (4, 3, 2, 1) = .02, .03, .06, .04 -> running max .02 .03 .06 .06."""
    assert G.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert G.holm([]).size == 0


@pytest.mark.parametrize("n_c, n_b", [(5, 10), (6, 9), (4, 4), (10, 10), (3, 7)])
def test_exact_bootstrap_matches_monte_carlo(n_c, n_b):
    """The exact law equals the limit of resampling: 200 000 seeded resamples agree within MC_TOL."""
    rng = np.random.default_rng([n_c, n_b])
    c, b = rng.normal(0.5, 1.0, n_c), rng.normal(0.0, 1.0, n_b)
    ic, ib = rng.integers(0, n_c, (200_000, n_c)), rng.integers(0, n_b, (200_000, n_b))
    mc = np.mean(np.median(c[ic], axis=1) - np.median(b[ib], axis=1) <= 0)
    assert G.bootstrap_p_worse(c, b) == pytest.approx(mc, abs=MC_TOL)


def test_bootstrap_extremes():
    assert G.bootstrap_p_worse([5, 6, 7], [1, 2, 3, 4]) == 0.0       # no resample pair can cross
    assert G.bootstrap_p_worse([1, 1, 1], [1, 1, 1]) == 1.0          # equal: median shift <= 0 always
    assert G.bootstrap_p_worse([1, 2, 3], [5, 6, 7]) == 1.0


# ---------------------------------------------------------------------------------------------
# power and false alarms (the crux: a gate that can fail, and one that does not fail on noise)


def test_design_picks_mann_whitney_when_it_can_reach_the_level():
    rng = np.random.default_rng(3)
    small = G.compare(_run(rng, MW_CONDITIONS, N_BASELINE), _run(rng, MW_CONDITIONS, N_FRESH))
    big = G.compare(_run(rng, BOOT_CONDITIONS, N_BASELINE), _run(rng, BOOT_CONDITIONS, N_FRESH))
    assert {c.test for c in small.comparisons if c.test} == {"mannwhitney"} and small.n_tests == 100
    assert {c.test for c in big.comparisons if c.test} == {"bootstrap"} and big.n_tests == 200
    assert any(">= 11 seeds" in n for n in big.notes)                  # what would restore the exact test


@pytest.mark.parametrize("n_conditions", [MW_CONDITIONS, BOOT_CONDITIONS])
def test_injected_regressions_are_caught_every_time(n_conditions):
    """The regressions the gate must catch, at 2 thresholds over 5 fresh seeds: every one marked
    worse, every draw."""
    caught, verdict = _power(n_conditions, 2.0)
    assert caught == 1.0 and verdict == 1.0


@pytest.mark.parametrize("metric", list(INJECTED))
def test_each_regression_alone_fails_the_gate(metric):
    """One regression at a time in a 100-comparison suite: exit 1, and the failing row is that one."""
    for r in range(POWER_DRAWS):
        rng = np.random.default_rng([2, r])
        res = G.compare(_run(rng, MW_CONDITIONS, N_BASELINE),
                        _run(rng, MW_CONDITIONS, N_FRESH, {("c03", metric): INJECTED[metric]}))
        assert res.exit_code == 1
        assert [(c.condition_id, c.metric) for c in res.failures] == [("c03", metric)]


def test_unchanged_runs_never_fail_over_ten_fresh_seeds():
    """200 repetitions, 100 comparisons each, 10 fresh vs 10 baseline seeds: no false alarm."""
    assert _false_alarm_rate(MW_CONDITIONS, N_FRESH_NULL) == 0.0


def test_unchanged_runs_do_not_fail_in_the_bootstrap_regime():
    """5 fresh seeds, 200 comparisons (the bootstrap runs): thresholds at 3 seed σ keep it quiet."""
    assert _false_alarm_rate(BOOT_CONDITIONS, N_FRESH, reps=NULL_REPS // 4, seed=9) == 0.0


def test_holm_holds_the_family_wise_level_without_thresholds():
    """Significance alone (every threshold 0): the share of suites with any false 'worse' stays near α.

    The exact test guarantees <= α; 200 repetitions resolve it to about ±0.03 (binomial, 2σ).
    """
    zero = G.GateConfig(thresholds={split_metric_name(n)[0]: 0.0 for n in SUITE_METRICS})
    rate = _false_alarm_rate(MW_CONDITIONS, N_FRESH_NULL, config=zero, reps=NULL_REPS)
    assert rate <= ALPHA + FWER_SLACK


def test_noise_within_the_threshold_is_flagged():
    """Thresholds at half a seed σ are named in the notes (below two σ, noise can pass them)."""
    rng = np.random.default_rng(4)
    res = G.compare(_run(rng, 1, N_BASELINE, noise_ratio=0.5), _run(rng, 1, N_FRESH, noise_ratio=0.5))
    assert all(c.threshold_within_noise for c in res.comparisons if c.test)
    assert any("within 2 seed σ" in n for n in res.notes)


# ---------------------------------------------------------------------------------------------
# statuses


def _tiny(values_b, values_c, metric="sway.rmse_deg", **prov):
    pb = G.Provenance(modules={"sway": "m"}, scenarios={"c": "h"}, **prov)
    return (G.RunSamples({"c": {metric: values_b}}, {"c": G.NoMeasurementCount(0, len(values_b))}, pb),
            G.RunSamples({"c": {metric: values_c}}, {"c": G.NoMeasurementCount(0, len(values_c))},
                         G.Provenance(modules={"sway": "m"}, scenarios={"c": "h"})))


def _status(res, metric="sway.rmse_deg"):
    return next(c for c in res.comparisons if c.metric == metric)


def test_worse_better_and_within_threshold():
    base = [0.10, 0.11, 0.12, 0.13, 0.14, 0.15, 0.16, 0.17, 0.18, 0.19]
    worse = G.compare(*_tiny(base, [0.30, 0.31, 0.32, 0.33, 0.34]))
    assert _status(worse).status == "worse" and worse.exit_code == 1
    assert _status(worse).delta_worse == pytest.approx(0.32 - 0.145)
    better = G.compare(*_tiny([v + 0.2 for v in base], [0.10, 0.11, 0.12, 0.13, 0.14]))
    assert _status(better).status == "better" and better.exit_code == 0
    # significantly worse, but by 0.03° < the 0.05° threshold
    small = G.compare(*_tiny(base, [0.171, 0.172, 0.175, 0.18, 0.19]))
    c = _status(small)
    assert c.status == "not significant" and "within the threshold" in c.reason


def test_higher_is_better_and_zero_directions():
    base = [0.68, 0.7, 0.69, 0.71, 0.7, 0.72, 0.69, 0.7, 0.71, 0.68]
    res = G.compare(*_tiny(base, [0.4, 0.41, 0.42, 0.39, 0.4], metric="depth.delta1"))
    assert _status(res, "depth.delta1").status == "worse"
    # a bias moving from ~0 to -0.2° is worse (|x| grows), though the value went down
    bias = [0.01, -0.01, 0.0, 0.02, -0.02, 0.01, 0.0, -0.01, 0.01, 0.0]
    res = G.compare(*_tiny(bias, [-0.2, -0.21, -0.19, -0.2, -0.22], metric="sway.bias_deg"))
    assert _status(res, "sway.bias_deg").status == "worse"


def test_newly_failing_from_counts_and_from_missing_values():
    b, c = _tiny([0.1] * 10, [0.1] * 5)
    c = G.RunSamples(c.samples, {"c": G.NoMeasurementCount(2, 5)}, c.provenance)
    res = G.compare(b, c)
    nm = _status(res, G.NO_MEASUREMENT)
    assert nm.status == "newly failing" and res.exit_code == 1
    res = G.compare(*_tiny([0.1] * 10, [0.1, 0.1, 0.1, float("nan"), None]))
    assert _status(res).status == "newly failing"


@pytest.mark.parametrize("change, reason", [
    (dict(metric_versions={**metric_versions(), "sway.rmse_deg": 2}), "definition version"),
    (dict(modules={"sway": "other:Sensor"}), "sway module changed"),
    (dict(scenarios={"c": "other-hash"}), "scenario"),
])
def test_not_comparable_when_provenance_changes(change, reason):
    b, c = _tiny([0.1] * 10, [0.9] * 5)
    pv = G.Provenance(**{**dict(modules={"sway": "m"}, scenarios={"c": "h"}), **change})
    res = G.compare(G.RunSamples(b.samples, b.no_measurement, pv), c)
    row = _status(res)
    # nothing else to compare: the gate does not pass on it, it says "not comparable"
    assert row.status == "not comparable" and reason in row.reason and res.exit_code == 2
    assert res.verdict == "NOT COMPARABLE" and res.compared_text.startswith("compared ")


def test_only_a_complete_comparison_passes():
    """0: everything compared and nothing worse; 2: something (or everything) not comparable, or no
    comparison at all; 1 wins over 2. A metric without a value on either side is not measured and
    does not count against the suite."""
    b, c = _tiny([0.1] * 10, [0.1] * 5)
    assert G.compare(b, c).exit_code == 0
    c.samples["c"]["sway.max_abs_deg"] = [0.1] * 5          # not in the baseline
    res = G.compare(b, c)
    assert res.exit_code == 2 and res.n_compared == res.n_judgeable - 1
    empty = G.RunSamples({}, {}, b.provenance)
    assert G.compare(empty, empty).exit_code == 2 and G.compare(empty, empty).compared_text == "compared 0 of 0"
    b2, c2 = _tiny([0.1] * 10, [0.1] * 5)
    b2.samples["c"]["sway.p95_abs_deg"] = [None] * 10
    c2.samples["c"]["sway.p95_abs_deg"] = [math.nan] * 5
    res = G.compare(b2, c2)
    assert _status(res, "sway.p95_abs_deg").status == "not measured" and res.exit_code == 0
    assert _mixed_result().exit_code == 1                  # worse, though one metric is not comparable


def test_not_comparable_when_too_few_or_missing_or_unknown():
    res = G.compare(*_tiny([0.1] * 10, [0.9, 0.9]))
    assert _status(res).status == "not comparable" and "too few" in _status(res).reason
    b, c = _tiny([0.1] * 10, [0.1] * 5)
    c.samples["c"]["sway.max_abs_deg"] = [0.1] * 5
    c.samples["c"]["sway.made_up"] = [0.1] * 5
    res = G.compare(b, c)
    assert _status(res, "sway.max_abs_deg").reason == "not in the baseline"
    assert "not in this craneval's metric registry" in _status(res, "sway.made_up").reason


def test_threshold_overrides_and_bad_config():
    b, c = _tiny([0.10, 0.11, 0.12, 0.13, 0.14, 0.15, 0.16, 0.17, 0.18, 0.19], [0.30, 0.31, 0.32, 0.33, 0.34])
    assert _status(G.compare(b, c, config=G.GateConfig(thresholds={"sway.rmse_deg": 0.5}))).status == "not significant"
    with pytest.raises(G.GateInputError, match="unknown metric"):
        G.GateConfig(thresholds={"sway.nope": 1.0})
    with pytest.raises(G.GateInputError, match="test must be one of"):
        G.GateConfig(test="t-test")
    with pytest.raises(G.GateInputError, match="not a number"):
        G.compare(G.RunSamples({"c": {"sway.rmse_deg": ["x"]}}), c)


# ---------------------------------------------------------------------------------------------
# baseline file, Markdown, JUnit


def test_baseline_round_trip(tmp_path):
    rng = np.random.default_rng(5)
    run = _run(rng, 2, N_BASELINE)
    run.samples["c00"]["sway.rmse_deg"][3] = float("nan")
    run = G.RunSamples(run.samples, run.no_measurement, G.Provenance.now(
        modules=run.provenance.modules, scenarios=run.provenance.scenarios, seeds=tuple(range(10)), commit="abc123"))
    path = tmp_path / "reports" / "baseline.json"
    G.write_baseline(path, run)
    data = json.loads(path.read_text())                 # strict JSON: NaN written as null
    assert data["format_version"] == G.FORMAT_VERSION and data["conditions"]["c00"]["metrics"]["sway.rmse_deg"][3] is None
    back = G.read_baseline(path)
    assert back.provenance == run.provenance
    assert back.no_measurement == run.no_measurement
    np.testing.assert_array_equal(back.samples["c00"]["sway.rmse_deg"], run.samples["c00"]["sway.rmse_deg"])
    assert G.compare(back, run).exit_code == 0
    assert [p.name for p in path.parent.iterdir()] == ["baseline.json"]   # no temporary file left


@pytest.mark.parametrize("text, message", [
    ("{not json", "not valid JSON"),
    ('{"format_version": 99, "kind": "craneval-gate-baseline"}', "format_version 99 is not supported"),
    ('{"format_version": 1, "kind": "something"}', "not a craneval baseline"),
    ("[]", "not a craneval baseline"),
    ('{"format_version": 1, "kind": "craneval-gate-baseline", "provenance": {}, "conditions": '
     '{"c": {"metrics": {"m": [1, "x"]}, "no_measurement": {"count": 3, "total": 1}}}, "extra": 1}', "3 problems"),
    ('{"format_version": 1, "kind": "craneval-gate-baseline", "provenance": {}, '
     '"conditions": {"c": {"metrics": {"m": [NaN]}}}}', "null"),
])
def test_corrupt_or_unknown_baselines_are_clear_errors(tmp_path, text, message):
    path = tmp_path / "b.json"
    path.write_text(text)
    with pytest.raises(G.BaselineError, match=message):
        G.read_baseline(path)


def test_missing_baseline(tmp_path):
    with pytest.raises(G.BaselineError, match="--update-baseline"):
        G.read_baseline(tmp_path / "none.json")


def _mixed_result():
    rng = np.random.default_rng(6)
    base = _run(rng, 2, N_BASELINE)
    cand = _run(rng, 2, N_FRESH, {("c00", "sway.bias_deg"): 3.0})
    cand.samples["c01"]["weird|name<&>\x01"] = [1.0] * 5
    cand = G.RunSamples(cand.samples, {**cand.no_measurement, "c01": G.NoMeasurementCount(3, 5)}, cand.provenance)
    return G.compare(base, cand)


def test_markdown_summary():
    res = _mixed_result()
    md = G.render_markdown(res)
    assert md.startswith("## craneval gate: FAIL")
    table = [line for line in md.splitlines() if line.startswith("| ")]
    header_cells = table[0].count(" | ")
    assert all(line.count(" | ") == header_cells for line in table)      # pipes in names are escaped
    assert table[1].startswith("| **worse**") or table[1].startswith("| **newly failing**")
    assert len(table) - 1 == len(res.comparisons)
    assert len([line for line in G.render_markdown(res, all_rows=False).splitlines() if line.startswith("| ")]) < len(table)


def test_junit_is_well_formed_with_one_case_per_comparison(tmp_path):
    res = _mixed_result()
    path = tmp_path / "gate.xml"
    G.write_junit(path, res)
    root = ET.parse(path).getroot()                        # raises on malformed XML
    suite = root.find("testsuite")
    cases = suite.findall("testcase")
    # one per comparison, plus the suite's "comparable" case: the oddly named metric is not comparable
    assert len(cases) == len(res.comparisons) + 1 == int(suite.get("tests"))
    assert [c.get("name") for c in cases if c.find("error") is not None] == ["comparable"]
    assert suite.get("errors") == "1"
    failures = [c for c in cases if c.find("failure") is not None]
    assert len(failures) == len(res.failures) == int(suite.get("failures")) == 2
    assert {f.find("failure").get("type") for f in failures} == {"worse", "newly failing"}
    skipped = [c for c in cases if c.find("skipped") is not None]
    assert len(skipped) == res.counts["not comparable"] >= 1       # the unknown, oddly named metric
    assert any(c.get("name") == "weird|name<&>?" for c in cases)


def test_exit_code_is_the_verdict():
    rng = np.random.default_rng(7)
    assert G.compare(_run(rng, 2, N_BASELINE), _run(rng, 2, N_FRESH)).exit_code == 0
    assert _mixed_result().exit_code == 1


# ---------------------------------------------------------------------------------------------


def measure() -> None:
    """Print the gate's measured false-alarm rates and power (the figures quoted in the report)."""
    print(f"synthetic suites: {len(SUITE_METRICS)} metrics per condition, baseline {N_BASELINE} seeds, "
          f"alpha {ALPHA}, {NULL_REPS} null repetitions")
    for ratio in (NOISE_RATIO, 2.5, 2.0):
        for n_cond, n_fresh in ((MW_CONDITIONS, 10), (MW_CONDITIONS, 5), (BOOT_CONDITIONS, 10), (BOOT_CONDITIONS, 5)):
            rate = _false_alarm_rate(n_cond, n_fresh, noise_ratio=ratio, seed=100)
            print(f"null  threshold={ratio:g} sigma  m={n_cond * len(SUITE_METRICS):3d}  fresh={n_fresh:2d}  "
                  f"suites failing: {rate:.3f}")
    zero = G.GateConfig(thresholds={split_metric_name(n)[0]: 0.0 for n in SUITE_METRICS})
    for n_cond, n_fresh in ((MW_CONDITIONS, 10), (MW_CONDITIONS, 5), (BOOT_CONDITIONS, 5)):
        rate = _false_alarm_rate(n_cond, n_fresh, config=zero, seed=200)
        print(f"null  thresholds=0 (significance only)  m={n_cond * len(SUITE_METRICS)}  fresh={n_fresh}  "
              f"suites failing: {rate:.3f}")
    for ratio in (NOISE_RATIO, 2.5):
        for n_cond in (MW_CONDITIONS, BOOT_CONDITIONS):
            for shift in (1.25, 1.5, 2.0, 3.0):
                caught, verdict = _power(n_cond, shift, draws=50, noise_ratio=ratio, seed=300)
                print(f"power threshold={ratio:g} sigma  m={n_cond * len(SUITE_METRICS)}  fresh=5  "
                      f"shift={shift:g} thresholds  caught {caught:.3f}  gate failed {verdict:.2f}")


if __name__ == "__main__":
    measure()


def test_a_run_of_other_render_code_is_not_comparable_and_says_why():
    import dataclasses
    rng = np.random.default_rng(11)
    base = _run(rng, 2, 10)
    base = dataclasses.replace(base, provenance=dataclasses.replace(base.provenance, render_code="a" * 32))
    cand = _run(rng, 2, 5)
    cand = dataclasses.replace(cand, provenance=dataclasses.replace(
        cand.provenance, render_code="b" * 32, scenarios={c: f"other-{c}" for c in cand.samples}))
    res = G.compare(base, cand)
    assert {c.status for c in res.comparisons} == {"not comparable"}
    assert all("render code changed" in c.reason for c in res.comparisons)
