"""Incremental encoders: what the crane's drives report instead of true positions.

An incremental encoder counts whole increments from its homing zero: the count is
``floor(travelled / resolution)``, so the position it implies is low by up to one count. Wheel slip
loses a fraction of the travel; electrical jitter adds a few counts (both off by default).
"""
from __future__ import annotations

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


def counts(trolley_x_m: float, bridge_y_m: float, hoist_m: float, *, spec: EncoderSpec,
           rng: np.random.Generator | None = None) -> dict[str, int]:
    return {"trolley": count(trolley_x_m, spec.trolley_m_per_count, spec=spec, rng=rng),
            "bridge": count(bridge_y_m, spec.bridge_m_per_count, spec=spec, rng=rng),
            "hoist": count(hoist_m, spec.hoist_m_per_count, spec=spec, rng=rng)}
