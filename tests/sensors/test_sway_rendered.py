"""Refined sway accuracy on rendered frames: the paper-lab free sway within ±15°, sensed by the camera model.

One half period of a free sway from 15° (12 Hz, 13 frames over the 2.0 s period of the 1 m rope)
sweeps the angles through ±15° with their motion blur (2 sub-frames in the 4 ms exposure). The dim case re-senses the same
radiance at one tenth: light transport is linear in the lamps' output (tests/harness/
test_luxmeter.py checks it), so this is the scene at a tenth of the illuminance, same exposure.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.experiment.pipeline import evaluate_sway
from harness.experiment.spec import experiment_from_mapping
from harness.render.renders import Renders, render_experiment

#: Full-resolution renders of 13 frames (about 100 s of the fixture here): the fast tier leaves them out.
pytestmark = pytest.mark.slow

# The required bounds for refined mode on rendered frames.
RMS_DEG = 0.02
BIAS_DEG = 0.01
MAX_DEG = 0.06
DIM_RMS_DEG = 0.05

OVERRIDES = ["sway_sequence.initial_sway_x_deg=15.0", "sway_sequence.timing.n_frames=13",
             "sway_sequence.timing.frame_rate_hz=12.0", "sway_sequence.timing.blur_samples=2",
             "render.spp=32"]


@pytest.fixture(scope="module")
def sway_renders():
    exp = experiment_from_mapping({"preset": "paper-lab"}, overrides=OVERRIDES)
    return exp, render_experiment(exp)


def _mode(exp, mode):
    return dataclasses.replace(exp, modules=dataclasses.replace(exp.modules, sway_mode=mode))


def test_truth_covers_plus_minus_15_degrees(sway_renders):
    _, r = sway_renders
    t = np.asarray(r.truth["sway"]["sway_x_deg"])
    assert t.max() == pytest.approx(15.0, abs=0.01) and t.min() < -14.0


def test_refined_mode_default_light(sway_renders):
    exp, r = sway_renders
    m = evaluate_sway(_mode(exp, "refined"), r).metrics
    print({k: round(v, 5) for k, v in m.items()})
    assert m["sway.dropout_rate"] == 0.0
    assert m["sway.rmse_deg"] <= RMS_DEG
    assert abs(m["sway.bias_deg"]) <= BIAS_DEG
    assert m["sway.max_abs_deg"] <= MAX_DEG


def test_refined_mode_tenth_of_the_light(sway_renders):
    exp, r = sway_renders
    dim = Renders({**r.arrays, "sway/radiance": r.arrays["sway/radiance"] * np.float32(0.1)}, r.truth)
    m = evaluate_sway(_mode(exp, "refined"), dim).metrics
    print({k: round(v, 5) for k, v in m.items()})
    assert m["sway.dropout_rate"] == 0.0
    assert m["sway.rmse_deg"] <= DIM_RMS_DEG


def test_paper_mode_is_counted_not_hidden(sway_renders):
    """Paper mode on the same frames: its failures are counted (reason codes), never a crash."""
    exp, r = sway_renders
    out = evaluate_sway(_mode(exp, "paper"), r)
    print(out.metrics, out.counts)
    n = len(r.truth["sway"]["sway_x_deg"])
    assert out.counts["sway.dropouts"] == round(out.metrics["sway.dropout_rate"] * n)
    assert sum(v for k, v in out.counts.items() if k.startswith("sway.no_measurement.")) == out.counts["sway.dropouts"]
