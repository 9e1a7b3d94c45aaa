"""Every random draw comes from the scenario seed and a fixed purpose tag: reproducible, independent."""
from __future__ import annotations

import zlib

import numpy as np


def _tag(purpose: str) -> int:
    return zlib.crc32(purpose.encode())


def rng(seed: int, purpose: str, *extra: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), _tag(purpose), *map(int, extra)])


def render_seed(seed: int, purpose: str, *extra: int) -> int:
    """A 31-bit render seed for ``mi.render`` (Mitsuba takes an unsigned 32-bit seed)."""
    ss = np.random.SeedSequence([int(seed), _tag(purpose), *map(int, extra)])
    return int(ss.generate_state(1)[0] & 0x7FFFFFFF)
