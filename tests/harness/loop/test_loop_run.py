"""The closed loop without rendering (harness/loop/run.py), scored (harness/loop/scores.py).

Cranes: the default industrial crane at 10 m of rope (30 m move) and its Froude-scaled twin at the
paper-lab preset's rope length (3 m move at 1 m). Spec: ±50 mm within 5 s at 10 m, scaled.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from harness.loop.run import (LoopSpec, run_loop, truth_sensor, with_dropouts, with_latency, with_noise)
from harness.loop.scores import score_loop
from scenes.crane_dynamics import CraneDynamicsSpec
from scenes.scenario import load_preset

#: Required: the shaper alone leaves ≤ 1 % of the unshaped move's residual sway.
SHAPER_RESIDUAL_MAX = 0.01
#: "Visibly fails": the residual sway exceeds the band tenfold.
VISIBLE_FAILURE_BANDS = 10.0
#: A noisy sensor (0.05°) losing 30 % of its frames: mean residual over 4 seeds grows by more than
#: this factor (measured 1.5×: 0.65 → 0.97 mm at 1 m of rope).
DROPOUT_DEGRADATION_MIN = 1.2
NOISE_SIGMA_DEG = 0.05

INDUSTRIAL = CraneDynamicsSpec()


def _lab_crane() -> CraneDynamicsSpec:
    rope = load_preset("paper-lab").rope.length_m
    return INDUSTRIAL.froude_scaled(rope, step_s=1e-3)


def _lab_spec(**kw) -> LoopSpec:
    crane = _lab_crane()
    return LoopSpec(crane=crane, distance_m=30.0 * crane.rope_length_m / INDUSTRIAL.rope_length_m, **kw)


@pytest.mark.parametrize("which", ["lab", "industrial"])
def test_lqr_with_a_perfect_sensor_meets_the_default_spec(which):
    spec = _lab_spec() if which == "lab" else LoopSpec(crane=INDUSTRIAL, distance_m=30.0)
    s = score_loop(run_loop(spec))
    assert s.passed, s
    assert s.residual_sway_mm < 0.2 * s.spec.band_m * 1e3
    assert abs(s.position_error_mm) < 1.0
    # The move really is a full-speed one that swings the load (the spec is not met trivially).
    assert s.peak_sway_mm > 10 * s.spec.band_m * 1e3


def test_unmodelled_latency_of_200_ms_visibly_fails_on_the_lab_crane():
    """200 ms at 1 m of rope is 36° of phase at the pendulum frequency. Stamped at exposure the
    estimator predicts it away; stamped at arrival (unknown to the controller) the loop goes
    unstable, and so does a controller that holds the last reading."""
    perfect = score_loop(run_loop(_lab_spec()))
    known = score_loop(run_loop(_lab_spec(), with_latency(truth_sensor(), 0.2)))
    unknown = score_loop(run_loop(_lab_spec(), with_latency(truth_sensor(), 0.2, stamped_at="arrival")))
    held = score_loop(run_loop(_lab_spec(between_readings="hold"), with_latency(truth_sensor(), 0.2)))
    band_mm = perfect.spec.band_m * 1e3
    assert known.passed and known.residual_sway_mm < perfect.residual_sway_mm + 0.1
    for s in (unknown, held):
        assert not s.passed
        assert s.residual_sway_mm > VISIBLE_FAILURE_BANDS * band_mm


def test_a_controller_told_to_ignore_stamps_equals_a_sensor_that_stamps_on_arrival():
    spec = _lab_spec(duration_s=8.0)
    ignoring = run_loop(replace(spec, compensate_latency=False), with_latency(truth_sensor(), 0.2))
    arrival = run_loop(spec, with_latency(truth_sensor(), 0.2, stamped_at="arrival"))
    assert np.array_equal(ignoring.command_m_s, arrival.command_m_s)
    assert np.ptp(ignoring.command_m_s) > 0.5


def test_dropping_30_percent_of_a_noisy_sensor_s_frames_degrades_the_stop():
    """With model prediction a perfect sensor loses nothing by dropping frames; a noisy one does."""
    def mean_residual(drop):
        out = []
        for seed in range(4):
            sensor = with_dropouts(with_noise(truth_sensor(), NOISE_SIGMA_DEG, seed), drop, 100 + seed)
            s = score_loop(run_loop(_lab_spec(), sensor))
            assert s.passed
            out.append(s.residual_sway_mm)
        return float(np.mean(out))

    assert mean_residual(0.3) > DROPOUT_DEGRADATION_MIN * mean_residual(0.0)
    perfect = score_loop(run_loop(_lab_spec()))
    dropped = score_loop(run_loop(_lab_spec(), with_dropouts(truth_sensor(), 0.3, 7)))
    assert dropped.residual_sway_mm == pytest.approx(perfect.residual_sway_mm, abs=0.05)


def test_input_shapers_alone_cancel_the_residual_sway_of_the_unshaped_stop():
    runs = {c: score_loop(run_loop(LoopSpec(crane=INDUSTRIAL, distance_m=30.0, controller=c)))
            for c in ("none", "zv", "zvd")}
    none = runs["none"]
    assert not none.passed and none.residual_sway_mm > 1000.0
    period = 2 * math.pi * math.sqrt(10.0 / INDUSTRIAL.gravity_m_s2)
    for name, delay in (("zv", period / 2), ("zvd", period)):
        s = runs[name]
        assert s.passed and s.residual_sway_mm <= SHAPER_RESIDUAL_MAX * none.residual_sway_mm
        assert s.peak_sway_mm < none.peak_sway_mm
        assert none.move_time_s < s.move_time_s <= none.move_time_s + delay + 0.05
        assert abs(s.position_error_mm) < 1.0


def test_same_seeds_give_bit_identical_loops():
    def run():
        return run_loop(_lab_spec(), with_dropouts(with_noise(truth_sensor(0.05), 0.1, 3), 0.3, 4))
    a, b = run(), run()
    for name in ("time_s", "trolley_x_m", "command_m_s", "sway_x_deg", "estimate_sway_x_deg", "reading_sway_x_deg"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_readings_reach_the_controller_after_their_latency():
    spec = _lab_spec(duration_s=4.0)
    r = run_loop(spec, with_latency(truth_sensor(), 0.2))
    assert r.frames == math.ceil((round(4.0 / 0.01) + 1) / 5)
    np.testing.assert_allclose(r.reading_arrival_s - r.reading_timestamp_s, 0.2, atol=1e-9)
    # The truth sensor saw the state at its exposure tick.
    ticks = np.round(r.reading_timestamp_s / spec.control_period_s).astype(int)
    np.testing.assert_array_equal(r.reading_sway_x_deg, r.sway_x_deg[ticks])
    assert r.reading_arrival_s[-1] <= r.time_s[-1] + 1e-9


def test_bad_loop_specs_fail_with_the_value_named():
    with pytest.raises(ValueError, match="controller"):
        LoopSpec(controller="pid")
    with pytest.raises(ValueError, match="sensor_period_s"):
        LoopSpec(sensor_period_s=0.025)
    with pytest.raises(ValueError, match="distance_m"):
        LoopSpec(distance_m=0.0)
    with pytest.raises(ValueError, match="stamped_at"):
        with_latency(truth_sensor(), 0.1, stamped_at="later")
