"""Faulty parts for the harness's own robustness tests: a task function that fails some tasks, a
module whose ``measure`` never returns, a task function that never returns.

Name them like any module or task function, e.g. ``modules.sway =
"harness.testing.faults:HangingSway"`` or ``--task-fn harness.testing.faults:failing_fake_task``.
"""
from __future__ import annotations

import time

from harness.benchmarks.engine import FakeSway, FakeTask

__all__ = ["FAILING_NOISE_E", "failing_fake_task", "HangingSway", "hanging_task", "SLOW_TASK_S", "slow_fake_task"]

#: The ``stereo_sensor.read_noise_e`` [e-] for which :data:`failing_fake_task` always raises.
FAILING_NOISE_E = 12.0

#: Fails (raises, retried once) every task with read noise :data:`FAILING_NOISE_E`; the rest are ok.
failing_fake_task = FakeTask(fail_if=("stereo_sensor.read_noise_e", FAILING_NOISE_E))


def _forever() -> None:
    while True:  # a sleep in small steps, as a stuck computation would look from outside
        time.sleep(0.05)


class HangingSway(FakeSway):
    """A sway module whose ``measure`` never returns (a deadlock or an endless loop in a module)."""

    def measure(self, *args, **kwargs):
        _forever()


def hanging_task(exp, *, cache):
    """A task function that never returns."""
    _forever()


#: Seconds :func:`slow_fake_task` sleeps before the fake task's work.
SLOW_TASK_S = 0.4


def slow_fake_task(exp, *, cache):
    """The engine's fake task after :data:`SLOW_TASK_S` of sleep: a sweep that takes long enough to
    be interrupted in the middle."""
    from harness.benchmarks.engine import fake_task
    time.sleep(SLOW_TASK_S)
    return fake_task(exp, cache=cache)
