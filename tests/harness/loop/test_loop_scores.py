"""Scores of a move (harness/loop/scores.py) on hand-made trajectories with known answers."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from harness.loop.run import LoopSpec
from harness.loop.scores import SwaySpec, halt_time_s, score_loop
from scenes.crane_dynamics import CraneDynamicsSpec


def _result(sway_m, velocity_m_s, t, final_x_m=30.0):
    spec = LoopSpec(crane=CraneDynamicsSpec(), distance_m=30.0)
    return SimpleNamespace(spec=spec, time_s=t, sway_m=sway_m, trolley_velocity_m_s=velocity_m_s,
                           trolley_x_m=np.full_like(t, final_x_m), target_m=30.0)


def _move(dt=0.01, t_end=40.0):
    """Trolley: starts at 1 s, full speed (2 m/s) 3-9 s, halted from 11 s on."""
    t = np.arange(0.0, t_end + dt / 2, dt)
    v = np.interp(t, [0.0, 1.0, 3.0, 9.0, 11.0, t_end], [0.0, 0.0, 2.0, 2.0, 0.0, 0.0])
    return t, v


def test_scores_of_a_known_trajectory():
    t, v = _move()
    sway = np.where(t < 11.0, 0.4 * np.sin(t) ** 2, np.where(t < 13.0, 0.2, 0.03))
    s = score_loop(_result(sway, v, t, final_x_m=30.012))
    # Braking at 1 m/s², halted (v ≤ 1 % of 2 m/s) at 11 - 0.02 = 10.98 s.
    assert s.halt_s == pytest.approx(10.98, abs=1e-9)
    assert s.settle_time_s == pytest.approx(13.0 - 10.98, abs=1e-9)
    assert s.residual_sway_mm == pytest.approx(30.0)
    assert s.peak_sway_mm == pytest.approx(400.0, rel=1e-3)
    assert s.peak_sway_deg == pytest.approx(math.degrees(math.asin(0.4 / 10.0)), rel=1e-3)
    # Started when v > 0.02 m/s: the tick after 1.02 s (v = 0.02 there, up to rounding).
    assert s.move_time_s == pytest.approx(10.98 - 1.02, abs=0.0101)
    assert s.position_error_mm == pytest.approx(12.0)
    assert s.passed
    strict = score_loop(_result(sway, v, t), SwaySpec(band_m=0.02))
    assert strict.settle_time_s == math.inf and not strict.passed


def test_settle_time_is_zero_when_the_sway_never_leaves_the_band_after_the_halt():
    t, v = _move()
    s = score_loop(_result(np.where(t < 10.0, 0.3, 0.01), v, t))
    assert s.settle_time_s == 0.0 and s.passed


def test_default_spec_scales_by_froude_to_the_lab_crane():
    """Lengths × k, times × sqrt(k): at 1 m of rope ±5 mm within 5/sqrt(10) = 1.581 s."""
    lab = SwaySpec().scaled_to(1.0)
    assert lab.band_m == pytest.approx(0.005) and lab.within_s == pytest.approx(1.5811388, rel=1e-7)
    t, v = _move()
    assert score_loop(_result(np.zeros_like(t), v, t)).spec == SwaySpec()  # crane at 10 m: unscaled


def test_unscorable_runs_fail_with_a_reason():
    t, v = _move()
    with pytest.raises(ValueError, match="never reached"):
        halt_time_s(t, 0.5 * v, 2.0)
    with pytest.raises(ValueError, match="never halted"):
        halt_time_s(t, np.maximum(v, 1.0), 2.0)
    t_short, v_short = _move(t_end=14.0)
    with pytest.raises(ValueError, match="run longer"):
        score_loop(_result(np.zeros_like(t_short), v_short, t_short))
    with pytest.raises(ValueError, match="band_m"):
        SwaySpec(band_m=-1.0)
