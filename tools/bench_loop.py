"""Overhead of the closed loop without rendering: a 20 s move, sensor at 20 Hz.

Times, as medians of repeated runs in one process: the whole loop (dynamics, controller, hand-over
with the truth sensor), the dynamics alone (the same number of ``step_crane`` calls), the LQR
controller alone (readings 200 ms late, so every one is replayed over 20 ticks), and, as an
in-process reference, ``simulate_pendulum`` over the same 20 s at the same step. The overhead is
also given as a share of the budget for the rendered run (400 frames in 180 s).

    .venv/bin/python tools/bench_loop.py [--repeats 7] [--controller lqr]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.loop.control import LqrAntiSway
from harness.loop.run import LoopSpec, SwayReading, run_loop, truth_sensor
from scenes.crane_dynamics import CraneDynamicsSpec, initial_crane_state, step_crane
from scenes.motion import TrapezoidalMoveSpec
from scenes.pendulum import PendulumSpec, simulate_pendulum

#: Budget: a 20 s move with the sensor at 20 Hz (400 rendered frames) in at most 3 minutes.
RENDERED_BUDGET_S = 180.0
DURATION_S = 20.0


def _median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--controller", default="lqr")
    args = ap.parse_args()
    crane = CraneDynamicsSpec().froude_scaled(1.0, step_s=1e-3)
    spec = LoopSpec(crane=crane, distance_m=3.0, controller=args.controller, duration_s=DURATION_S)
    n_ticks = round(DURATION_S / spec.control_period_s) + 1
    n_steps = n_ticks * round(spec.control_period_s / crane.step_s)

    def dynamics():
        s = initial_crane_state(crane)
        for k in range(n_steps):
            s = step_crane(crane, s, 0.6 if k < n_steps // 3 else 0.0)

    def controller():
        c = LqrAntiSway(3.0, crane.rope_length_m, crane.trolley, spec.control_period_s, spec.sensor_period_s)
        for k in range(n_ticks):
            t = k * spec.control_period_s
            c.command_m_s(t, 0.0, 0.0, (SwayReading(t - 0.2, 0.1),) if k % 5 == 0 and t > 0.2 else ())

    pend = PendulumSpec(length_m=1.0, trolley_moves=(TrapezoidalMoveSpec(3.0, 0.63, 0.5),), max_step_s=crane.step_s)
    loop_s = _median_s(lambda: run_loop(spec, truth_sensor()), args.repeats)
    dyn_s = _median_s(dynamics, args.repeats)
    ctl_s = _median_s(controller, args.repeats)
    ref_s = _median_s(lambda: simulate_pendulum(pend, [DURATION_S]), args.repeats)
    print(f"20 s move, controller {args.controller}, {n_ticks} control ticks, {n_steps} dynamics steps "
          f"({crane.step_s * 1e3:g} ms), {n_ticks // 5} sensor frames; medians of {args.repeats}")
    print(f"  whole loop       {loop_s:8.3f} s  = {loop_s / n_ticks * 1e6:7.1f} us per tick, "
          f"{loop_s / n_steps * 1e6:6.2f} us per dynamics step")
    print(f"  dynamics alone   {dyn_s:8.3f} s  = {dyn_s / n_steps * 1e6:6.2f} us per step")
    print(f"  LQR controller alone (readings 200 ms late, replayed) {ctl_s:.3f} s = "
          f"{ctl_s / n_ticks * 1e6:6.1f} us per tick (design included)")
    print(f"  reference simulate_pendulum 20 s: {ref_s:.3f} s; loop / reference = {loop_s / ref_s:.2f}")
    print(f"  loop overhead share of the rendered run's budget ({RENDERED_BUDGET_S:g} s): "
          f"{loop_s / RENDERED_BUDGET_S:.2%}")


if __name__ == "__main__":
    main()
