"""Per-marker range errors and uncertainty coverage (harness.metrics.stereo)."""
from __future__ import annotations

import numpy as np
import pytest

from harness.metrics import MetricInputError, marker_range_errors

#: Hand-computed values are exact up to float rounding.
EXACT = 1e-12

# the paper's Tab. 2 (shared/notes/paper.md): real range, estimate and its "±" per marker
PAPER_TRUE_M = [2.456, 2.209, 1.953, 1.713, 1.453, 1.267]
PAPER_EST_M = [2.489, 2.157, 1.903, 1.618, 1.348, 1.198]
PAPER_PM_M = [0.096, 0.072, 0.056, 0.041, 0.028, 0.022]


def test_paper_table_2():
    """The paper's per-marker errors (+1.3 ... -5.4 %), RMS 4.6 % and "3 of 6 outside the band"."""
    r = marker_range_errors(PAPER_TRUE_M, PAPER_EST_M, sigma_m=PAPER_PM_M)
    assert np.round(r.error_pct, 1).tolist() == [1.3, -2.4, -2.6, -5.5, -7.2, -5.4]
    assert np.round(r.error_m, 3).tolist() == [0.033, -0.052, -0.050, -0.095, -0.105, -0.069]
    assert round(r.rms_rel_error_pct, 1) == 4.6
    assert r.coverage_1sigma == 0.5
    assert r.inside_1sigma.tolist() == [True, True, True, False, False, False]


def test_hand_computed_small_example():
    """true 2, 4, 5 m; est 2.1, missing, 4.5 m; σ 0.15, 0.2, 0.3 m: errors +0.1 m (+5 %), -0.5 m (-10 %)."""
    r = marker_range_errors([2.0, 4.0, 5.0], [2.1, np.nan, 4.5], sigma_m=[0.15, 0.2, 0.3], marker_ids=["a", "b", "c"])
    assert r.missing_count == 1
    assert r.mean_error_m == pytest.approx(-0.2, abs=EXACT)
    assert r.mean_abs_error_m == pytest.approx(0.3, abs=EXACT)
    assert r.mean_error_pct == pytest.approx(-2.5, abs=EXACT)
    assert r.mean_abs_error_pct == pytest.approx(7.5, abs=EXACT)
    assert r.rms_rel_error_pct == pytest.approx(np.sqrt((25 + 100) / 2), abs=EXACT)
    assert r.max_abs_rel_error_pct == pytest.approx(10.0, abs=EXACT)
    assert r.coverage_1sigma == 0.5       # a inside ±0.15; c outside ±0.3
    assert r.coverage_2sigma == 1.0       # c inside ±0.6
    m = r.as_metrics()
    assert m["marker.range_error_m[a]"] == pytest.approx(0.1, abs=EXACT)
    assert m["marker.range_abs_error_pct[c]"] == pytest.approx(10.0, abs=EXACT)
    assert np.isnan(m["marker.range_error_m[b]"])
    assert m["marker.missing_count"] == 1.0


def test_no_sigma_and_nan_sigma():
    r = marker_range_errors([2.0, 3.0], [2.0, 3.0])
    assert np.isnan(r.coverage_1sigma)            # nothing stated: coverage undefined
    r = marker_range_errors([2.0, 3.0], [2.0, 3.0], sigma_m=[0.1, np.nan])
    assert r.coverage_1sigma == 0.5               # a measured marker without a band is not covered


def test_all_missing_gives_nan_aggregates():
    r = marker_range_errors([2.0, 3.0], [np.nan, np.nan], sigma_m=[0.1, 0.1])
    assert r.missing_count == 2
    assert np.isnan(r.rms_rel_error_pct) and np.isnan(r.coverage_1sigma) and np.isnan(r.mean_error_m)


@pytest.mark.parametrize("args, kwargs, name", [
    (([], []), {}, "range_true_m"),
    (([2.0], []), {}, "range_est_m"),
    (([2.0, 3.0], [2.0]), {}, "range_est_m"),
    (([2.0, 3.0], [2.0, 3.0]), {"sigma_m": [0.1]}, "sigma_m"),
    (([2.0, 3.0], [2.0, 3.0]), {"sigma_m": [0.1, -0.1]}, "sigma_m"),
    (([2.0, np.nan], [2.0, 3.0]), {}, "range_true_m"),
    (([2.0, 3.0], [2.0, np.inf]), {}, "range_est_m"),
    (([2.0, 3.0], [2.0, 3.0]), {"marker_ids": ["a", "a"]}, "marker_ids"),
    ((["x"], [2.0]), {}, "range_true_m"),
])
def test_bad_input_names_the_argument(args, kwargs, name):
    with pytest.raises(MetricInputError, match=name):
        marker_range_errors(*args, **kwargs)
