"""The metric registry: every entry is complete, every result's names resolve, unknown names fail."""
from __future__ import annotations

import numpy as np
import pytest

import harness.metrics as M

#: Words of which a definition must name at least one, so that its source is stated.
SOURCES = ("Middlebury", "ETH3D", "KITTI", "Eigen", "paper", "metrics.md", "share", "mean", "RMSE", "max",
           "markers", "acceptance test")


@pytest.mark.parametrize("name", M.metric_names())
def test_every_entry_is_complete(name):
    m = M.METRICS[name]
    assert m.name == name
    assert m.unit in {"m", "mm", "%", "px", "deg", "ms", "s", "1", "count"}
    assert m.better in M.BETTER_DIRECTIONS
    assert m.threshold > 0, "a zero threshold makes the gate fail on any significant wiggle"
    assert m.definition and any(s in m.definition for s in SOURCES)
    assert m.module in {"stereo", "sway", "sway2d"}
    assert m.version >= 1


def test_units_match_the_name_suffixes():
    suffix_unit = {"_m": "m", "_mm": "mm", "_pct": "%", "_px": "px", "_deg": "deg", "_ms": "ms", "_s": "s"}
    for name, m in M.METRICS.items():
        for suffix, unit in suffix_unit.items():
            if name.endswith(suffix):
                assert m.unit == unit, name


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(M.UnknownMetricError) as e:
        M.get_metric("sway.rmse_rad")
    assert "sway.rmse_deg" in str(e.value) and "disparity.bad_2px_pct" in str(e.value)
    with pytest.raises(M.UnknownMetricError, match="takes no"):
        M.get_metric("sway.rmse_deg[3]")


def test_qualified_names_resolve_to_their_base():
    assert M.get_metric("disparity.bad_0.5px_pct[nonocc]").name == "disparity.bad_0.5px_pct"
    assert M.get_metric("marker.range_error_m[marker-3]").qualifier == "marker id"
    assert M.split_metric_name("a.b[c]") == ("a.b", "c")
    assert M.split_metric_name("a.b") == ("a.b", None)


def test_every_result_name_is_registered():
    """Each family's ``as_metrics()`` emits only names the registry knows (so the gate can judge them)."""
    rng = np.random.default_rng(7)
    gt = rng.uniform(5, 30, (12, 16))
    t = np.arange(200) / 50.0
    sway = np.sin(2 * np.pi * 0.5 * t)
    results = [
        M.marker_range_errors([2.0, 3.0], [2.1, np.nan], sigma_m=[0.1, 0.1]),
        M.score_disparity(gt, gt + rng.normal(0, 1, gt.shape), nonocc=gt > 10),
        M.depth_errors(gt, gt * 1.01),
        M.heightmap_errors(gt, gt + 0.01),
        M.score_map(gt, gt + 0.01, np.full(gt.shape, 0.01), seen=gt > 0, step_cells=gt > 25, cell_m=0.05,
                    threshold_m=20.0),
        M.score_sway(t, sway, np.roll(sway, 1), latency_ms=np.full(t.size, 20.0), frequency_hz=0.5),
        M.loop_metrics(_one_move_scores()),
        M.score_sway2d(sway, -sway, sway + 0.01, -sway, rope_length_true_m=np.full(t.size, 5.0),
                       rope_length_est_m=np.full(t.size, 5.01), latency_ms=np.full(t.size, 1.0)),
    ]
    seen = set()
    for r in results:
        for name, value in r.as_metrics().items():
            seen.add(M.get_metric(name).name)
            assert isinstance(value, float), name
    assert seen == set(M.METRICS), set(M.METRICS) - seen


def _one_move_scores():
    from harness.loop.run import LoopSpec, run_loop
    from harness.loop.scores import score_loop
    from scenes.crane_dynamics import CraneDynamicsSpec
    crane = CraneDynamicsSpec().froude_scaled(1.0, step_s=2e-3)
    return score_loop(run_loop(LoopSpec(crane=crane, distance_m=3.0, controller="zv")))


def test_loop_metrics_carry_the_move_s_scores():
    s = _one_move_scores()
    m = M.loop_metrics(s).as_metrics()
    assert m["loop.residual_sway_mm"] == s.residual_sway_mm and m["loop.settle_time_s"] == s.settle_time_s
    assert m["loop.passed"] == (1.0 if s.passed else 0.0) and m["loop.move_time_s"] == s.move_time_s
    assert M.get_metric("loop.passed").better == "higher" and M.get_metric("loop.residual_sway_mm").unit == "mm"


#: Metrics whose definition changed since they were added, with their version.
CHANGED_DEFINITIONS = {n: 2 for n in ("map.height_rmse_m", "map.height_p95_m", "map.height_max_abs_m", "map.coverage",
                                      "map.outlier_share", "map.coverage_2sigma", "map.obstacle_recall",
                                      "map.obstacle_precision", "map.free_space_false_alarm")}


def test_metric_versions_cover_the_registry():
    assert M.metric_versions() == {n: CHANGED_DEFINITIONS.get(n, 1) for n in M.METRICS}


def test_one_headline_list_for_the_gate_and_the_report():
    from harness.gate.suite import GATE_METRICS
    from harness.metrics import HEADLINE_METRICS, METRICS
    from harness.report.sweep_data import TOLERANCES
    assert GATE_METRICS == HEADLINE_METRICS
    assert list(TOLERANCES) and set(TOLERANCES) == set(HEADLINE_METRICS)
    assert all(m.split("[")[0] in METRICS for m in HEADLINE_METRICS)
