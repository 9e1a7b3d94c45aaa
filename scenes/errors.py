"""The error hierarchy. Caught only at the command line, which prints one line and exits 2."""
from __future__ import annotations


class HarnessError(Exception):
    """Base of every error craneval raises on purpose (bad input, not a bug)."""


class ScenarioError(HarnessError):
    """A scenario or sweep that cannot be used; ``problems`` lists every bad key path at once."""

    def __init__(self, problems: list[str] | str, *, source: str | None = None):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        self.source = source
        where = f"{source}: " if source else ""
        if len(self.problems) == 1:
            msg = where + self.problems[0]
        else:
            msg = where + f"{len(self.problems)} problems:\n  " + "\n  ".join(self.problems)
        super().__init__(msg)
