"""The 2-axis sway scores: per-axis errors, radial error, rope length, dropouts, bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest

import harness.metrics as M

TRUE_X = [1.0, 2.0, 3.0, 4.0]
TRUE_Y = [-1.0, 0.0, 1.0, 2.0]
LEN = [5.0, 5.0, 5.0, 5.0]


def test_per_axis_radial_and_rope_length_figures():
    ex = [1.01, 2.03, np.nan, 4.0]         # errors x: 0.01, 0.03, -, 0
    ey = [-1.0, 0.04, np.nan, 1.97]        # errors y: 0, 0.04, -, -0.03
    le = [5.002, 4.999, np.nan, 5.0]
    s = M.score_sway2d(TRUE_X, TRUE_Y, ex, ey, rope_length_true_m=LEN, rope_length_est_m=le,
                       latency_ms=[1.0, 2.0, 3.0, 4.0])
    m = s.as_metrics()
    ex_err, ey_err = np.array([0.01, 0.03, 0.0]), np.array([0.0, 0.04, -0.03])
    assert m["sway2d.rmse_x_deg"] == pytest.approx(math.sqrt(np.mean(ex_err ** 2)))
    assert m["sway2d.rmse_y_deg"] == pytest.approx(math.sqrt(np.mean(ey_err ** 2)))
    assert m["sway2d.bias_x_deg"] == pytest.approx(ex_err.mean())
    assert m["sway2d.bias_y_deg"] == pytest.approx(ey_err.mean())
    assert m["sway2d.max_abs_x_deg"] == pytest.approx(0.03) and m["sway2d.max_abs_y_deg"] == pytest.approx(0.04)
    assert m["sway2d.radial_max_deg"] == pytest.approx(0.05)              # hypot(0.03, 0.04)
    assert m["sway2d.radial_rmse_deg"] == pytest.approx(math.sqrt(np.mean(ex_err ** 2 + ey_err ** 2)))
    assert m["sway2d.rope_length_bias_m"] == pytest.approx(0.001 / 3)
    assert m["sway2d.rope_length_rmse_m"] == pytest.approx(math.sqrt((0.002 ** 2 + 0.001 ** 2) / 3))
    assert m["sway2d.dropout_rate"] == pytest.approx(0.25)
    assert m["sway2d.latency_median_ms"] == pytest.approx(2.5)
    assert set(m) <= set(M.METRICS), "every name is a registry entry"


def test_zero_confidence_is_a_dropout_in_both_axes():
    ex, ey = [1.0, 2.0, 3.5, 4.0], [-1.0, 0.0, 1.5, 2.0]       # frame 2 is 0.5 deg off, at confidence 0
    s = M.score_sway2d(TRUE_X, TRUE_Y, ex, ey, rope_length_true_m=LEN, rope_length_est_m=LEN,
                       confidence=[1.0, 0.9, 0.0, 1.0])
    assert s.x.dropout_rate == 0.25 and s.y.dropout_rate == 0.25
    assert s.x.max_abs_deg == 0.0 and s.radial_max_deg == 0.0


def test_nothing_measured_is_nan_with_every_frame_dropped():
    nan = [np.nan] * 4
    m = M.score_sway2d(TRUE_X, TRUE_Y, nan, nan, rope_length_true_m=LEN, rope_length_est_m=nan).as_metrics()
    assert m["sway2d.dropout_rate"] == 1.0
    assert all(math.isnan(m[k]) for k in ("sway2d.rmse_x_deg", "sway2d.rmse_y_deg", "sway2d.radial_rmse_deg",
                                          "sway2d.rope_length_rmse_m"))


def test_one_axis_missing_is_refused():
    with pytest.raises(M.MetricInputError, match="same frames"):
        M.score_sway2d(TRUE_X, TRUE_Y, [1.0, np.nan, 3.0, 4.0], TRUE_Y, rope_length_true_m=LEN, rope_length_est_m=LEN)


def test_mismatched_lengths_name_the_argument():
    with pytest.raises(M.MetricInputError, match="rope_length_est_m"):
        M.score_sway2d(TRUE_X, TRUE_Y, TRUE_X, TRUE_Y, rope_length_true_m=LEN, rope_length_est_m=LEN[:3])
