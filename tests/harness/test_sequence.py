"""Sway sequences: the rendered rope follows the simulated pendulum, lights flicker per exposure."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.render.hall import HallRenderer
from harness.render.sequence import (
    crane_pose_at,
    plan,
    render_sway_sequence,
    set_crane_pose,
)
from scenes.flicker import FlickerSpec
from scenes.scenario import load_preset

#: Required: the rope angle in the rendered frame within 0.01 deg of the simulated angle.
ROPE_ANGLE_TOL_DEG = 0.01


def _rope_angle_from_truth_pass(renderer: HallRenderer) -> float:
    """Angle of the rope's pixels (exact pass, object ids) from the image vertical, by a line fit
    through the rope's centre on every row: independent of the analytic projection."""
    _, oid = renderer.truth("sway_camera")
    rope = oid == renderer.object_names.index("rope") + 1
    rows = np.nonzero(rope.sum(axis=1) >= 3)[0]
    u = np.arange(rope.shape[1]) + 0.5
    centre = np.array([(u * rope[r]).sum() / rope[r].sum() for r in rows])
    slope = np.polyfit(rows + 0.5, centre, 1)[0]
    return float(np.degrees(np.arctan(slope)))


@pytest.mark.parametrize("sway_deg", [-12.0, 3.5, 14.0])
def test_rendered_rope_angle_matches_simulation(paper_lab, sway_deg):
    """The sway camera's image plane is parallel to the x-z sway plane (preset), so the rope's
    image angle equals the simulated sway angle."""
    scn = load_preset("paper-lab", overrides=[f"sway_sequence.initial_sway_x_deg={sway_deg}",
                                              "sway_sequence.timing.n_frames=3"])
    r = HallRenderer(scn)
    sched, _, mid = plan(scn, exposure_s=0.004)
    for i in range(3):
        pose = crane_pose_at(mid, i)
        set_crane_pose(r, scn, pose)
        assert _rope_angle_from_truth_pass(r) == pytest.approx(pose.sway_x_deg, abs=ROPE_ANGLE_TOL_DEG)


def test_sequence_truth_and_flicker(paper_lab_small):
    """Frames a quarter flicker period apart see different light; truth is per mid-exposure."""
    lighting = dataclasses.replace(paper_lab_small.lighting,
                                   flicker=FlickerSpec(modulation_depth=0.5, frequency_hz=100.0))
    seq_spec = dataclasses.replace(paper_lab_small.sway_sequence, initial_sway_x_deg=5.0,
                                   timing=dataclasses.replace(paper_lab_small.sway_sequence.timing,
                                                              n_frames=3, frame_rate_hz=400.0))
    scn = dataclasses.replace(paper_lab_small, lighting=lighting, sway_sequence=seq_spec)
    r = HallRenderer(scn)
    seq = render_sway_sequence(scn, r, exposure_s=0.0005)
    assert seq.radiance.shape[0] == 3
    # Frame i exposes from i/400 s for 0.5 ms; its timestamp is the middle of the exposure.
    assert seq.truth["timestamp_s"] == pytest.approx([0.00025, 0.00275, 0.00525])
    means = seq.radiance.mean(axis=(1, 2, 3))
    # 400 fps against 100 Hz flicker: successive frames a quarter period apart, each lit by
    # 1 + 0.5 cos(2π·100·t) at its mid-exposure (the 0.5 ms window barely averages it).
    expect = 1 + 0.5 * np.cos(2 * np.pi * 100 * np.array(seq.truth["timestamp_s"]))
    assert means / means.mean() == pytest.approx(expect / expect.mean(), rel=0.03)
    assert seq.truth["sway_x_deg"][0] == pytest.approx(5.0, abs=0.01)
