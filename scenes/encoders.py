"""Incremental encoders: what the crane's drives report instead of true positions.

An incremental encoder counts whole increments from its homing zero: the count is
``floor(travelled / resolution)``, so the position it implies is low by up to one count. Wheel slip
loses a fraction of the travel; electrical jitter adds a few counts (both off by default).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from scenes.scenario import EncoderSpec


def count(position_m: float, m_per_count: float, *, spec: EncoderSpec, rng: np.random.Generator | None = None) -> int:
    """The count latched at a true position [m] measured from the homing zero."""
    travelled = position_m * (1.0 - spec.slip_fraction)
    c = math.floor(travelled / m_per_count + 1e-9)
    if spec.count_noise_sigma > 0:
        if rng is None:
            raise ValueError("encoder count noise needs a seeded random generator")
        c += int(round(rng.normal(0.0, spec.count_noise_sigma)))
    return c


AXES = ("trolley", "bridge", "hoist")


def counts(trolley_x_m: float, bridge_y_m: float, hoist_m: float, *, spec: EncoderSpec,
           rng: np.random.Generator | None = None, moving: tuple[str, ...] = AXES) -> dict[str, int]:
    """The three counts; count jitter only on the ``moving`` axes (a drive at rest reports a
    constant count: its encoder sits still between two code edges)."""
    unknown = set(moving) - set(AXES)
    if unknown:
        raise ValueError(f"moving axes {sorted(unknown)} unknown; expected some of {', '.join(AXES)}")
    still = dataclasses.replace(spec, count_noise_sigma=0.0)
    pos = {"trolley": (trolley_x_m, spec.trolley_m_per_count), "bridge": (bridge_y_m, spec.bridge_m_per_count),
           "hoist": (hoist_m, spec.hoist_m_per_count)}
    return {a: count(x, res, spec=spec if a in moving else still, rng=rng) for a, (x, res) in pos.items()}
