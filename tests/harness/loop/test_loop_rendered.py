"""The rendered sway sensor in the loop (harness/loop/rendered.py): Mitsuba frames of the loop's
current state, the EMVA camera model, the refined module. Few frames (one render ~0.2-0.6 s at
1 spp here); the 100 randomised moves run on exact synthetic frames (test_loop_sensor.py).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from harness.experiment.spec import experiment_from_mapping
from harness.loop.rendered import rendered_sensor
from harness.loop.run import run_loop
from harness.loop.spec import loop_spec_for
from scenes.crane_dynamics import initial_crane_state

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def lab():
    from harness.render.hall import HallRenderer
    exp = experiment_from_mapping({"preset": "paper-lab", "loop": {"distance_m": 3.0, "latency_s": 0.022}})
    return exp, HallRenderer(exp.scenario)


def test_readings_have_the_loop_s_sign_and_axis(lab):
    """The module's reading of a rendered state is the loop's sway_x_deg (+ toward +x), wherever the
    trolley is along its travel; a sway about y alone reads as no sway about x."""
    exp, renderer = lab
    sensor = rendered_sensor(exp, exp.loop, renderer=renderer)
    crane = loop_spec_for(exp.scenario, exp.loop).crane
    cases = [(0.0, 4.0, 0.0), (0.0, -4.0, 0.0), (1.5, 2.0, 0.0), (3.0, -1.0, 0.0), (1.0, 0.0, 3.0)]
    for x, sx, sy in cases:
        state = replace(initial_crane_state(crane, sway_x_deg=sx, sway_y_deg=sy), trolley_x_m=x)
        r = sensor(state, 0.05 * len(sensor.records))
        assert r is not None, sensor.records[-1].reason
        assert r.sway_x_deg == pytest.approx(state.sway_x_deg, abs=0.1), (x, sx, sy, r.sway_x_deg)


def test_a_rendered_move_repeats_bit_for_bit_with_a_fixed_latency(lab):
    exp, renderer = lab
    short = replace(exp, loop=replace(exp.loop, duration_s=1.5))
    runs = []
    for _ in range(2):
        sensor = rendered_sensor(short, short.loop, renderer=renderer)
        runs.append((run_loop(loop_spec_for(short.scenario, short.loop), sensor), sensor))
    (a, sa), (b, sb) = runs
    assert np.ptp(a.sway_x_deg) > 2.0, "the move must swing the load"
    assert [r.reading_deg for r in sa.records] == [r.reading_deg for r in sb.records]
    for name in ("trolley_x_m", "command_m_s", "sway_x_deg", "estimate_sway_x_deg", "reading_sway_x_deg"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
