"""Sway series scores: errors, dropouts, latency, and the cross-correlation lag (harness.metrics.sway)."""
from __future__ import annotations

import numpy as np
import pytest

from harness.metrics import (
    MetricInputError,
    lag_by_xcorr,
    latency_stats,
    pendulum_frequency_hz,
    phase_lag_deg,
    score_sway,
    sway_errors,
)

#: Hand-computed values are exact up to float rounding.
EXACT = 1e-12
#: The lag must come back within this fraction of a frame period (noise and dropouts included).
LAG_TOL_SAMPLES = 0.05
#: paper.md quotes phase lags to the nearest degree (17°, 34°) and one decimal (4.5°).
PAPER_DEG_TOL, PAPER_TENTH_DEG_TOL = 0.5, 0.05
#: Lag of a noise-free 100 Hz series [ms], and the phase it implies [deg].
CLEAN_LAG_TOL_MS, CLEAN_PHASE_TOL_DEG = 0.5, 0.1
#: The paper's sway camera runs at about 16 Hz (Tab. 3); a faster sensor at 100 Hz.
FRAME_RATES_HZ = (16.0, 100.0)


def test_errors_hand_computed():
    """true 0, 1, 2, 3; measured 0.5, -, 1.5, 3.0: errors +0.5, -0.5, 0 over 3 of 4 frames."""
    e = sway_errors([0.0, 1.0, 2.0, 3.0], [0.5, np.nan, 1.5, 3.0])
    assert e.rmse_deg == pytest.approx(np.sqrt(0.5 / 3), abs=EXACT)
    assert e.bias_deg == pytest.approx(0.0, abs=EXACT)
    assert e.max_abs_deg == pytest.approx(0.5, abs=EXACT)
    assert e.p95_abs_deg == pytest.approx(0.5, abs=EXACT)     # sorted |err| 0, .5, .5 at position 1.9
    assert e.dropout_rate == 0.25 and (e.n_frames, e.n_measured) == (4, 3)


def test_nothing_measured():
    e = sway_errors([0.0, 1.0], [np.nan, np.nan])
    assert e.dropout_rate == 1.0 and np.isnan(e.rmse_deg) and np.isnan(e.bias_deg)


def test_latency_hand_computed():
    """[10, 20, 30, -, 40] ms: median 25; p99 at position 2.97 of 4 sorted values = 39.7."""
    s = latency_stats([10.0, 20.0, 30.0, np.nan, 40.0])
    assert s.median_ms == 25.0 and s.p99_ms == pytest.approx(39.7, abs=EXACT) and s.n == 4
    assert np.isnan(latency_stats([np.nan]).median_ms)
    with pytest.raises(MetricInputError, match="latency_ms"):
        latency_stats([-1.0])


def test_phase_lag_matches_the_paper_note():
    """paper.md: a 100 Hz sensor with 20 ms latency (+ half a frame of hold: 25 ms) costs ~4.5° at L = 1 m;
    the paper's loop (62.74 ms + half of it) about 17° at 1 m and 34° at 0.25 m."""
    assert phase_lag_deg(0.025, frequency_hz=pendulum_frequency_hz(1.0)) == pytest.approx(4.5, abs=PAPER_TENTH_DEG_TOL)
    loop = 0.06274 * 1.5
    assert phase_lag_deg(loop, frequency_hz=pendulum_frequency_hz(1.0)) == pytest.approx(17, abs=PAPER_DEG_TOL)
    assert phase_lag_deg(loop, frequency_hz=pendulum_frequency_hz(0.25)) == pytest.approx(34, abs=PAPER_DEG_TOL)
    with pytest.raises(MetricInputError, match="frequency_hz"):
        phase_lag_deg(0.1, frequency_hz=0.0)
    with pytest.raises(MetricInputError, match="rope_length_m"):
        pendulum_frequency_hz(-1.0)


def _pendulum(t, delay_s, rope_m=1.0):
    """A lightly damped free sway (3° amplitude) evaluated at ``t - delay``: an exact sub-frame delay."""
    f = pendulum_frequency_hz(rope_m)
    s = t - delay_s
    return 3.0 * np.exp(-0.02 * s) * np.sin(2 * np.pi * f * s + 0.3)


@pytest.mark.parametrize("rate_hz", FRAME_RATES_HZ)
@pytest.mark.parametrize("delay_frames", [0.0, 0.37, 1.5, 2.81, -0.6])
@pytest.mark.parametrize("rope_m", [1.0, 0.25])
def test_lag_recovers_a_known_sub_frame_delay(rate_hz, delay_frames, rope_m):
    """Truth sampled exactly at t - delay (no array shifting), with 0.02° noise and 5 % dropouts."""
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 12.0, 1.0 / rate_hz)
    delay = delay_frames / rate_hz
    measured = _pendulum(t, delay, rope_m) + rng.normal(0.0, 0.02, t.size)
    measured[rng.random(t.size) < 0.05] = np.nan
    lag = lag_by_xcorr(t, _pendulum(t, 0.0, rope_m), measured, max_lag_s=0.4)
    assert lag, lag
    assert lag.lag_samples == pytest.approx(delay_frames, abs=LAG_TOL_SAMPLES)
    assert lag.lag_ms == pytest.approx(1e3 * delay, abs=1e3 * LAG_TOL_SAMPLES / rate_hz)


def test_lag_of_a_pure_sinusoid():
    t = np.arange(0.0, 10.0, 0.01)
    lag = lag_by_xcorr(t, np.sin(2 * np.pi * 0.7 * t), np.sin(2 * np.pi * 0.7 * (t - 0.0234)))
    assert lag.lag_ms == pytest.approx(23.4, abs=LAG_TOL_SAMPLES * 10)


def test_lag_failures_are_falsy_with_a_reason():
    t = np.arange(0.0, 10.0, 1 / 16)
    truth = _pendulum(t, 0.0)
    far = lag_by_xcorr(t, truth, _pendulum(t, 0.4), max_lag_s=0.25)
    assert not far and far.reason == "peak_at_edge"
    noise = np.random.default_rng(3).normal(size=t.size)
    weak = lag_by_xcorr(t, truth, noise)
    assert not weak and weak.reason in {"weak_correlation", "peak_at_edge"}
    none = lag_by_xcorr(t, truth, np.full(t.size, np.nan))
    assert not none and none.reason == "no_overlap"


def test_lag_bad_input_names_the_argument():
    t = np.arange(0.0, 5.0, 0.1)
    jittered = t + np.r_[0.0, 0.02, np.zeros(t.size - 2)]
    with pytest.raises(MetricInputError, match="time_s"):
        lag_by_xcorr(jittered, np.sin(t), np.sin(t))
    with pytest.raises(MetricInputError, match="max_lag_s"):
        lag_by_xcorr(t, np.sin(t), np.sin(t), max_lag_s=0.1)
    with pytest.raises(MetricInputError, match="sway_est_deg"):
        lag_by_xcorr(t, np.sin(t), np.sin(t)[:-1])
    with pytest.raises(MetricInputError, match="sway_true_deg"):
        sway_errors([np.nan, 1.0], [0.0, 1.0])
    with pytest.raises(MetricInputError, match="sway_true_deg"):
        sway_errors([], [])


def test_score_sway_bundle():
    t = np.arange(0.0, 10.0, 0.01)
    f = pendulum_frequency_hz(1.0)
    truth = np.sin(2 * np.pi * f * t)
    s = score_sway(t, truth, np.sin(2 * np.pi * f * (t - 0.02)) + 0.1, latency_ms=np.full(t.size, 20.0),
                   frequency_hz=f)
    m = s.as_metrics()
    assert m["sway.lag_ms"] == pytest.approx(20.0, abs=CLEAN_LAG_TOL_MS)
    assert m["sway.phase_lag_deg"] == pytest.approx(360 * f * 0.02, abs=CLEAN_PHASE_TOL_DEG)
    assert m["sway.latency_median_ms"] == 20.0
    assert np.isnan(score_sway(t, truth, truth).as_metrics()["sway.phase_lag_deg"])   # no frequency given


def test_short_runs_score_without_a_lag():
    """One or two frames: errors and latency are defined, the lag is not (NaN, not an error)."""
    from harness.metrics import score_sway
    m = score_sway(np.array([0.0, 0.1]), np.array([1.0, 2.0]), np.array([1.0, 2.1]),
                   latency_ms=np.array([1.0, 1.0]), frequency_hz=0.5).as_metrics()
    assert m["sway.max_abs_deg"] == pytest.approx(0.1)
    assert np.isnan(m["sway.lag_ms"]) and np.isnan(m["sway.phase_lag_deg"])


def test_slow_cameras_get_a_lag_window_of_two_frames():
    """5 Hz frames with the default 0.25 s window: scored (window widened), not an exception."""
    from harness.metrics import score_sway
    t = np.arange(20) / 5.0
    truth = 10 * np.cos(2 * np.pi * 0.5 * t)
    m = score_sway(t, truth, truth, latency_ms=np.ones(20), frequency_hz=0.5).as_metrics()
    assert m["sway.rmse_deg"] == 0.0
    assert abs(m["sway.lag_ms"]) < 1.0


def test_black_sway_frames_are_scored_as_frame_black():
    """No light on the sway camera: every frame holds only the camera's black level (paper-lab's
    sway camera: 4 DN at 8 bit) plus read noise. The harness must hand the sensor that black level:
    before, it handed 0 and all frames were counted as ``rope_not_found``."""
    from harness.experiment.pipeline import evaluate_sway
    from harness.experiment.spec import experiment_from_mapping
    from harness.render.renders import Renders
    exp = experiment_from_mapping({"preset": "paper-lab"})
    assert exp.sway_sensor.black_level_dn > 0
    cam = exp.scenario.sway_camera.camera
    n = 3
    renders = Renders({"sway/radiance": np.zeros((n, cam.height_px, cam.width_px, 3), np.float32)},
                      {"sway": {"sway_x_deg": [0.0] * n, "timestamp_s": [0.1 * i for i in range(n)],
                                "rope_length_m": [1.0] * n}})
    out = evaluate_sway(exp, renders)
    assert out.counts == {"sway.dropouts": n, "sway.no_measurement.frame_black": n}


def test_a_reading_with_confidence_zero_is_not_a_measurement():
    """true 0, 1, 2, 3; readings 0.5 (conf 1), 9.0 (conf 0), 1.5 (conf 0.5), 3.0 (conf 1): the
    confidence-0 reading is the sensor's own "do not use", so the figures are those of
    test_errors_hand_computed (errors +0.5, -0.5, 0 over 3 of 4 frames), and the count says why."""
    e = sway_errors([0.0, 1.0, 2.0, 3.0], [0.5, 9.0, 1.5, 3.0], confidence=[1.0, 0.0, 0.5, 1.0])
    assert e.rmse_deg == pytest.approx(np.sqrt(0.5 / 3), abs=EXACT)
    assert e.max_abs_deg == pytest.approx(0.5, abs=EXACT)
    assert e.dropout_rate == 0.25 and (e.n_frames, e.n_measured, e.n_zero_confidence) == (4, 3, 1)
    assert sway_errors([0.0, 1.0], [0.5, np.nan]).n_zero_confidence == 0


def test_score_sway_drops_confidence_zero_readings_everywhere():
    """The lag and every error figure see a confidence-0 reading exactly as a dropout (NaN)."""
    t = np.arange(60) / 16.0
    true = 10.0 * np.sin(2 * np.pi * 0.5 * t)
    est = np.roll(true, 1)
    conf = np.ones_like(t)
    conf[::7] = 0.0
    est_wild = np.where(conf == 0, -50.0, est)
    a = score_sway(t, true, est_wild, confidence=conf, frequency_hz=0.5).as_metrics()
    b = score_sway(t, true, np.where(conf == 0, np.nan, est), frequency_hz=0.5).as_metrics()
    assert a == pytest.approx(b, nan_ok=True)


@pytest.mark.parametrize("confidence, message", [
    ([1.0, 0.5], "confidence"),                     # wrong length
    ([1.0, 1.5, 0.0], r"\[0, 1\]"),                 # above 1
    ([1.0, np.nan, 0.0], "confidence"),             # a reading without a confidence
])
def test_confidence_is_validated(confidence, message):
    with pytest.raises(MetricInputError, match=message):
        sway_errors([0.0, 1.0, 2.0], [0.0, 1.0, np.nan], confidence=confidence)
