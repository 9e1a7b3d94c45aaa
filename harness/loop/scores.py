"""What an anti-sway move did to the crane, scored as acceptance tests state it.

The default specification is a port crane's: "at 10 m of rope, the load stops within ±50 mm in
less than 5 s after the trolley is brought to a halt from full speed". Sway here is the hook's
horizontal distance from below the suspension point (the load's swing, not its positioning
error, which is scored separately).

Definitions (on a :class:`harness.loop.run.LoopResult`, sampled at the control ticks):

* halt time: the first tick, after the trolley has reached 95 % of full speed, at which its speed
  is ≤ 1 % of full speed ("brought to a halt from full speed");
* ``residual_sway_mm``: the largest sway from ``within_s`` after the halt to the end of the run;
* ``settle_time_s``: from the halt until the sway enters the band ±``band_m`` for good (0 when it
  never leaves it after the halt; ``inf`` when it is still outside at the end);
* ``peak_sway_deg`` / ``peak_sway_mm``: the largest sway angle from the vertical / hook sway up to
  the halt (during the move);
* ``move_time_s``: from the trolley's start (speed first > 1 % of full speed) to the halt;
* ``position_error_mm``: the trolley's x at the end of the run minus the target B (start + travel);
* passed: ``settle_time_s <= within_s`` (equivalently residual within the band).

Scaling to another crane (:meth:`SwaySpec.scaled_to`): by Froude similarity (the lab crane is a
geometric model, equal v²/(g l)) lengths scale with the rope-length ratio k and times with sqrt(k);
at 1 m of rope the default becomes ±5 mm within 1.58 s. :meth:`scenes.crane_dynamics.
CraneDynamicsSpec.froude_scaled` scales the crane the same way, so a controller that meets the
spec on one meets it on the other up to what does not scale (sensor rate, control period).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

__all__ = ["SwaySpec", "LoopScores", "halt_time_s", "score_loop"]

#: Fractions of full speed that define "at full speed" and "halted".
FULL_SPEED_FRACTION = 0.95
HALT_FRACTION = 0.01


@dataclass(frozen=True)
class SwaySpec:
    """Acceptance band: sway within ±``band_m`` [m] at most ``within_s`` [s] after the halt, at ``rope_length_m``."""

    band_m: float = 0.05
    within_s: float = 5.0
    rope_length_m: float = 10.0

    def __post_init__(self) -> None:
        for name in ("band_m", "within_s", "rope_length_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"SwaySpec.{name} = {value!r}; expected a finite value > 0")

    def scaled_to(self, rope_length_m: float) -> SwaySpec:
        """The Froude-similar spec at ``rope_length_m``: band × k, time × sqrt(k), k the length ratio."""
        k = rope_length_m / self.rope_length_m
        return replace(self, band_m=self.band_m * k, within_s=self.within_s * math.sqrt(k),
                       rope_length_m=rope_length_m)


@dataclass(frozen=True)
class LoopScores:
    """The scores of one move (module docstring) and the spec they were judged against."""

    halt_s: float
    residual_sway_mm: float
    settle_time_s: float
    peak_sway_deg: float
    peak_sway_mm: float
    move_time_s: float
    position_error_mm: float
    spec: SwaySpec

    @property
    def passed(self) -> bool:
        return self.settle_time_s <= self.spec.within_s


def halt_time_s(time_s: np.ndarray, velocity_m_s: np.ndarray, full_speed_m_s: float) -> float:
    """The first time after reaching full speed that the trolley is halted (module docstring)."""
    speed = np.abs(np.asarray(velocity_m_s))
    fast = np.nonzero(speed >= FULL_SPEED_FRACTION * full_speed_m_s)[0]
    if fast.size == 0:
        raise ValueError(f"the trolley never reached {FULL_SPEED_FRACTION:.0%} of full speed "
                         f"({full_speed_m_s:g} m/s); peak {speed.max():.4g} m/s: not a full-speed move")
    slow = np.nonzero(speed[fast[0]:] <= HALT_FRACTION * full_speed_m_s)[0]
    if slow.size == 0:
        raise ValueError("the trolley never halted after reaching full speed; run the loop longer")
    return float(time_s[fast[0] + slow[0]])


def score_loop(result, spec: SwaySpec | None = None) -> LoopScores:
    """Score a :class:`harness.loop.run.LoopResult`; ``spec`` defaults to the port-crane spec scaled
    to the result's rope length."""
    crane = result.spec.crane
    spec = SwaySpec().scaled_to(crane.rope_length_m) if spec is None else spec
    t, sway = result.time_s, result.sway_m
    halt = halt_time_s(t, result.trolley_velocity_m_s, crane.trolley.max_speed_m_s)
    period = 2.0 * math.pi * math.sqrt(crane.rope_length_m / crane.gravity_m_s2)
    if t[-1] < halt + spec.within_s + period:
        raise ValueError(f"the run ends at {t[-1]:.3g} s, less than within_s + one pendulum period "
                         f"({spec.within_s + period:.3g} s) after the halt at {halt:.3g} s; run longer")
    after = t >= halt
    outside = np.nonzero(after & (sway > spec.band_m))[0]
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == t.size - 1:
        settle = math.inf
    else:
        settle = float(t[outside[-1] + 1] - halt)
    during = ~after
    # The loop does not hoist: the angle from the vertical is asin(sway / l).
    angle = np.degrees(np.arcsin(np.clip(sway / crane.rope_length_m, -1.0, 1.0)))
    started = np.nonzero(np.abs(result.trolley_velocity_m_s) > HALT_FRACTION * crane.trolley.max_speed_m_s)[0][0]
    return LoopScores(
        halt_s=halt,
        residual_sway_mm=1e3 * float(np.max(sway[t >= halt + spec.within_s])),
        settle_time_s=settle,
        peak_sway_deg=float(np.max(angle[during])),
        peak_sway_mm=1e3 * float(np.max(sway[during])),
        move_time_s=float(halt - t[started]),
        position_error_mm=1e3 * float(result.trolley_x_m[-1] - result.target_m),
        spec=spec)
