"""Shared fixtures: small renders of the paper-lab scenario, made once per session."""
from __future__ import annotations

import pytest

from scenes.scenario import load_preset

#: Small images keep the suite fast; exact checks run at full resolution where cheap.
SMALL_SCALE = 0.25


@pytest.fixture(scope="session")
def paper_lab():
    return load_preset("paper-lab")


@pytest.fixture(scope="session")
def paper_lab_small():
    return load_preset("paper-lab", overrides=[f"render.resolution_scale={SMALL_SCALE}", "render.spp=8"])
