"""Closed-loop anti-sway scores: what a sway sensor does to the crane it serves.

The definitions are :func:`harness.loop.scores.score_loop`'s (one move of the trolley from full
speed to a halt, the hook's sway after it judged against a Froude-scaled acceptance band); this
module names them for the registry. ``loop.passed`` is 1 or 0 per move, so its mean over a sweep's
moves is the share of moves that meet the spec. A move that never settles has
``loop.settle_time_s = inf`` (never inside the band for good before the run ends), not NaN: it
was measured, and it failed. The sweep report drops non-finite values from its means, so a
never-settling move leaves the settle-time mean and shows in ``loop.passed``; read the share there.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["LoopMetrics", "loop_metrics"]


@dataclass(frozen=True)
class LoopMetrics:
    """The registry's view of one move's :class:`harness.loop.scores.LoopScores`."""

    residual_sway_mm: float
    settle_time_s: float
    peak_sway_deg: float
    move_time_s: float
    position_error_mm: float
    passed: bool

    def as_metrics(self) -> dict[str, float]:
        return {"loop.residual_sway_mm": float(self.residual_sway_mm),
                "loop.settle_time_s": float(self.settle_time_s),
                "loop.peak_sway_deg": float(self.peak_sway_deg),
                "loop.move_time_s": float(self.move_time_s),
                "loop.position_error_mm": float(self.position_error_mm),
                "loop.passed": 1.0 if self.passed else 0.0}


def loop_metrics(scores) -> LoopMetrics:
    """The registry metrics of a :class:`harness.loop.scores.LoopScores`."""
    return LoopMetrics(scores.residual_sway_mm, scores.settle_time_s, scores.peak_sway_deg, scores.move_time_s,
                       scores.position_error_mm, bool(scores.passed))
