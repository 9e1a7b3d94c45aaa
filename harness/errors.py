"""Harness errors; the base classes live in :mod:`scenes.errors` so that dependencies point one way."""
from __future__ import annotations

from scenes.errors import HarnessError, ScenarioError


class UsageError(HarnessError):
    """A command line that cannot be carried out (unknown name, missing file, bad flag value)."""


class RenderError(HarnessError):
    """The renderer could not be started or a render failed."""


class DatasetError(HarnessError):
    """A rendered dataset on disk is missing, incomplete or corrupt."""


class InfrastructureError(HarnessError):
    """The machinery the run needs went away or never came (no Dask worker joined, the scheduler
    was lost): not the fault of any task, so no task is recorded for it. The CLI exits 3."""

    exit_code = 3


class ContractError(HarnessError):
    """A module under test does not follow the sensor contract."""


__all__ = ["HarnessError", "ScenarioError", "UsageError", "RenderError", "DatasetError", "ContractError",
           "InfrastructureError"]
