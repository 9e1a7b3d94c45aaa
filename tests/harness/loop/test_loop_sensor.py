"""The refined sway module in the closed loop, on exact synthetic frames (tests/harness/loop/synth_loop.py).

Scheme (the requirement "≥ 99 % of 100 randomised moves"): rendering 100 moves x ~370 frames in Mitsuba
takes hours on 2 shared cores, so the 100 moves run the refined module on frames of the exact
synthetic rope renderer (rope_synth, an oracle of the rendered image: exact pixel integral of the
blurred rope, EMVA-style noise), drawn for the loop's current sway angle at every 20 Hz frame,
with the module's latency fixed at exposure/2 + 20 ms (above its measured ~2-10 ms, so the test
does not depend on the machine's load and repeats bit for bit). The rendered sensor itself is
tested on few frames and one short move in test_loop_rendered.py.

Randomised per move (seeded): rope 0.75-1.3 m (the dynamics and the Froude-scaled spec; the
camera geometry is the lab's), travel 1.5-3 rope lengths either way (shorter ones do not reach
full speed at the longer ropes: not the spec's move), light level 0.4-1.5 x, the wall texture.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import synth_loop as sl

from harness.experiment.spec import experiment_from_mapping
from harness.loop.move import run_move
from harness.loop.run import run_loop, with_latency
from harness.loop.spec import loop_spec_for

#: Required: share of randomised moves that must meet the spec with our refined sensor in the loop.
MIN_PASS_SHARE = 0.99
N_MOVES = 100
#: Fixed latency of the module in these tests [s] (module docstring).
LATENCY_S = 0.002 + 0.020
#: "Visibly fails": residual sway above this many bands.
VISIBLE_FAILURE_BANDS = 10.0


def _move(i: int):
    """Move ``i`` of the randomised set: (experiment, synthetic scene)."""
    rng = np.random.default_rng([16, i])
    rope = float(rng.uniform(0.75, 1.3))
    distance = float(rng.choice([-1.0, 1.0]) * rng.uniform(1.5, 3.0) * rope)
    exp = experiment_from_mapping({"preset": "paper-lab", "seed": i, "rope": {"length_m": rope},
                                   "loop": {"distance_m": distance, "sensor": "truth"}})
    scene = sl.rs.RopeScene(illuminance=float(rng.uniform(0.4, 1.5)), wall_seed=int(rng.integers(0, 1000)))
    return exp, scene


def _run(i: int, latency_s: float = LATENCY_S, wrap=None):
    exp, scene = _move(i)
    sensor = sl.synth_sensor(scene, seed=i, latency_s=latency_s)
    return run_move(exp, module_sensor=sensor if wrap is None else _Wrapped(sensor, wrap)), sensor


class _Wrapped:
    """A module sensor seen through a run.py wrapper, keeping its records."""

    def __init__(self, sensor, wrap):
        self.records = sensor.records
        self._call = wrap(sensor)

    def __call__(self, state, t_s):
        return self._call(state, t_s)


def test_drawing_only_the_roi_reads_the_same_as_full_frames():
    assert sl.roi_only_is_equivalent([-6.0, -2.5, 0.0, 1.3, 4.0], sl.rs.RopeScene())


def test_synthetic_readings_match_the_loop_s_sway_angle():
    run, sensor = _run(0)
    err = np.array([r.reading_deg - r.sway_true_deg for r in sensor.records])
    assert np.isfinite(err).all(), "a frame gave no measurement"
    assert np.sqrt(np.mean(err ** 2)) < 0.05 and np.abs(err).max() < 0.2
    # the readings swing with the load: not a constant that happens to be small
    assert np.ptp([r.sway_true_deg for r in sensor.records]) > 5.0


@pytest.mark.slow
def test_refined_sensor_meets_the_spec_in_99_percent_of_100_randomised_moves():
    """~7 s per move on 2 shared cores at load 6-10 (697 s for the 100 when measured)."""
    passed, worst = [], []
    for i in range(N_MOVES):
        run, _ = _run(i)
        passed.append(run.scores.passed)
        worst.append(run.scores.residual_sway_mm / (1e3 * run.scores.spec.band_m))
    share = float(np.mean(passed))
    assert share >= MIN_PASS_SHARE, (share, [i for i, p in enumerate(passed) if not p])
    # and not by a hair: the median move ends far inside its band
    assert np.median(worst) < 0.5


def test_200_ms_of_unknown_latency_visibly_fails_where_the_sensor_passes():
    """Stamped on arrival, 200 ms more than the module's own latency: the stop goes unstable."""
    for i in range(3):
        good, _ = _run(i)
        late, _ = _run(i, wrap=lambda s: with_latency(s, 0.2, stamped_at="arrival"))
        band_mm = 1e3 * good.scores.spec.band_m
        assert good.scores.passed
        assert not late.scores.passed and late.scores.residual_sway_mm > VISIBLE_FAILURE_BANDS * band_mm, \
            (i, late.scores.residual_sway_mm, band_mm)


def test_the_same_seed_gives_the_same_trajectory_bit_for_bit():
    a, _ = _run(5)
    b, _ = _run(5)
    c, _ = _run(6)
    for name in ("trolley_x_m", "command_m_s", "sway_x_deg", "estimate_sway_x_deg", "reading_sway_x_deg"):
        assert np.array_equal(getattr(a.result, name), getattr(b.result, name)), name
    assert not np.array_equal(a.result.reading_sway_x_deg[:50], c.result.reading_sway_x_deg[:50])


def test_measured_latency_is_exposure_half_plus_measure_time():
    exp, scene = _move(1)
    sensor = sl.synth_sensor(scene, seed=1, latency_s=-1.0)
    run_loop(replace(loop_spec_for(exp.scenario, exp.loop), duration_s=1.0), sensor)
    lat = np.array([r.latency_s for r in sensor.records])
    meas = np.array([r.measure_s for r in sensor.records])
    np.testing.assert_allclose(lat, 0.002 + meas, rtol=0, atol=1e-12)
    assert (meas > 0).all()
