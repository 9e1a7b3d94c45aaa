"""Which modules craneval may import because a data file names them: a trust decision.

A sweep file, an experiment TOML or a results directory's ``plan.json`` names the modules under
test by import path; importing one runs its top-level code. So the command line imports a module
named in data only when it is allowed: craneval's own (:data:`DEFAULT_ALLOWED_MODULES`), a module
named on the command line itself (``--module ROLE=PATH``), or one matching an ``--allow-module
PATTERN`` (``fnmatch`` on the dotted module path, e.g. ``mycompany.*``).

The policy is carried in the environment (:data:`ENV_ALLOW`) so that local worker processes,
spawned by the command, check the same list. Without a policy (library use: a Python caller has
already chosen what to import) nothing is refused.
"""
from __future__ import annotations

import fnmatch
import os
from contextlib import contextmanager
from typing import Iterable

from harness.errors import UsageError

#: Module patterns always allowed: craneval's own sensors, test fakes and benchmark modules.
DEFAULT_ALLOWED_MODULES: tuple[str, ...] = ("sensors.*", "harness.testing.*", "harness.benchmarks.*")
#: Environment variable holding the policy: the extra patterns, separated by commas (set = enforced).
ENV_ALLOW = "CRANEVAL_ALLOW_MODULES"


class UntrustedModuleError(UsageError):
    """A data file names a module that is not allowed (the command line exits 2)."""


def module_of(path: str) -> str:
    """The module part of ``package.module:Factory`` (the whole text when there is no colon)."""
    return str(path).partition(":")[0].strip()


def enforced() -> bool:
    return ENV_ALLOW in os.environ


def allowed_patterns() -> tuple[str, ...]:
    extra = [p for p in os.environ.get(ENV_ALLOW, "").split(",") if p]
    return DEFAULT_ALLOWED_MODULES + tuple(extra)


def is_allowed(module: str) -> bool:
    return any(fnmatch.fnmatchcase(module, p) for p in allowed_patterns())


def _hint(module: str) -> str:
    top = module.split(".")[0]
    pattern = f"{top}.*" if "." in module else module
    return (f"craneval imports modules named in data files only when allowed: pass --allow-module "
            f"'{pattern}' (or --allow-module '{module}'), or name it with --module; allowed now: "
            + ", ".join(allowed_patterns()))


def check_trusted(path: str, *, where: str) -> None:
    """Refuse (:class:`UntrustedModuleError`) to import the module of ``path`` under a policy that
    does not allow it; ``where`` says which data named it."""
    module = module_of(path)
    if enforced() and not is_allowed(module):
        raise UntrustedModuleError(f"{where}: module {module!r} is not allowed; {_hint(module)}")


def check_all_trusted(named: Iterable[tuple[str, str]]) -> None:
    """Check every ``(where, path)`` at once; one error lists every module that is not allowed."""
    if not enforced():
        return
    bad: dict[str, str] = {}
    for where, path in named:
        module = module_of(path)
        if not is_allowed(module):
            bad.setdefault(module, where)
    if not bad:
        return
    first = next(iter(bad))
    listing = "; ".join(f"module {m!r} is not allowed (named by {where})" for m, where in bad.items())
    raise UntrustedModuleError(f"{listing}; {_hint(first)}")


def add_allow_option(parser) -> None:
    """The ``--allow-module PATTERN`` option (repeatable) on a subcommand's parser."""
    parser.add_argument("--allow-module", action="append", default=[], metavar="PATTERN",
                        help="import modules under test named in data files (sweep, experiment or plan.json) "
                             "whose dotted path matches PATTERN (fnmatch, e.g. 'mycompany.*'; repeatable); "
                             "allowed always: " + ", ".join(DEFAULT_ALLOWED_MODULES))


@contextmanager
def trust_policy(patterns: Iterable[str]):
    """Enforce the allow-list (the defaults plus ``patterns``) while the block runs, in this
    process and in the processes it spawns; restores the environment afterwards."""
    patterns = [p.strip() for p in patterns if p and p.strip()]
    bad = [p for p in patterns if "," in p]
    if bad:
        raise UsageError(f"--allow-module {bad[0]!r}: one pattern per option, without commas")
    before = os.environ.get(ENV_ALLOW)
    os.environ[ENV_ALLOW] = ",".join(([before] if before else []) + patterns)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(ENV_ALLOW, None)
        else:
            os.environ[ENV_ALLOW] = before


__all__ = ["DEFAULT_ALLOWED_MODULES", "ENV_ALLOW", "UntrustedModuleError", "module_of", "enforced",
           "allowed_patterns", "is_allowed", "check_trusted", "check_all_trusted", "trust_policy",
           "add_allow_option"]
