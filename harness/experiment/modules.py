"""Modules under test, loaded by import path ``package.module:Factory`` and checked against the
sensor contract when they are loaded, so that a typo fails before a sweep starts, not in task 1.

A factory is called as ``Factory(calibration, mode=mode)`` and must return an object with a
callable ``measure``: ``measure(first, second)`` for a stereo module, ``measure(frame)`` for a sway
module (:mod:`sensors.stereo.contract`, :mod:`sensors.sway.contract`). What can be checked
without a calibration is checked at load: the module imports, the attribute exists and is
callable, it accepts ``(calibration, mode=...)``, and a class factory defines ``measure`` taking
the right number of frames. :func:`build_module` checks the built object.

The command line names modules as ``ROLE=PATH`` (``--module sway=mycompany.sway:Sensor``), which
is the experiment key ``modules.ROLE``. Under the command line's trust policy
(:mod:`harness.experiment.trust`) a module named only in a data file is imported only when allowed.
"""
from __future__ import annotations

import difflib
import importlib
import inspect
from typing import Callable, Iterable

from harness.errors import ContractError
from harness.experiment.spec import ModulesSpec
from harness.experiment.trust import check_all_trusted, check_trusted

#: role -> number of frames its ``measure`` takes.
ROLES: dict[str, int] = {"stereo": 2, "sway": 1}


def _where(role: str, path: str) -> str:
    return f"modules.{role} = {path!r}"


def load_factory(path: str, *, role: str) -> Callable:
    """Import ``package.module:Factory`` (``Factory`` may be dotted: ``Outer.create``) and check it.

    Raises ContractError saying what is wrong and what is there instead.
    """
    if role not in ROLES:
        raise ContractError(f"unknown module role {role!r}; roles: {', '.join(ROLES)}")
    where = _where(role, path)
    mod_name, sep, attr = path.partition(":") if isinstance(path, str) else ("", "", "")
    if not sep or not mod_name or not attr:
        raise ContractError(f"{where}: not an import path 'package.module:Factory'")
    check_trusted(path, where=where)  # importing runs the module's code: only what is allowed
    try:
        mod = importlib.import_module(mod_name)
    except ModuleNotFoundError as exc:
        missing = f" (no module named {exc.name!r})" if exc.name and exc.name != mod_name else ""
        raise ContractError(f"{where}: cannot import {mod_name!r}{missing}; is it installed and on "
                            f"the Python path?") from None
    except Exception as exc:  # the user's module failed while importing: say so, not our traceback
        raise ContractError(f"{where}: importing {mod_name!r} raised {type(exc).__name__}: {exc}") from None
    obj = mod
    for i, part in enumerate(attr.split(".")):
        if not hasattr(obj, part):
            owner = ".".join([mod_name] + attr.split(".")[:i]) if i else mod_name
            names = [n for n in dir(obj) if not n.startswith("_")]
            close = difflib.get_close_matches(part, names, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ContractError(f"{where}: {owner} has no attribute {part!r}{hint}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ContractError(f"{where}: is a {type(obj).__name__}, not a callable factory")
    _check_signature(obj, role, where)
    if inspect.isclass(obj):
        _check_measure(getattr(obj, "measure", None), role, where, bound=False)
    return obj


def _check_signature(factory, role: str, where: str) -> None:
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):  # builtins without a signature: checked when built
        return
    try:
        sig.bind(object(), mode="refined")
    except TypeError as exc:
        raise ContractError(f"{where}: cannot be called as Factory(calibration, mode=...) ({exc})") from None


def _check_measure(measure, role: str, where: str, *, bound: bool) -> None:
    if measure is None:
        raise ContractError(f"{where}: the {role} module has no measure method")
    if not callable(measure):
        raise ContractError(f"{where}: measure is a {type(measure).__name__}, not a method")
    n = ROLES[role]
    try:
        sig = inspect.signature(measure)
    except (TypeError, ValueError):
        return
    args = ([] if bound else [object()]) + [object()] * n
    try:
        sig.bind(*args)
    except TypeError:
        frames = "first, second" if n == 2 else "frame"
        raise ContractError(f"{where}: measure{sig} cannot be called as measure({frames}) "
                            f"(the {role} contract)") from None


def build_module(path: str, calibration, *, mode: str, role: str):
    """The module under test built from its factory, checked for a callable ``measure``."""
    factory = load_factory(path, role=role)
    where = _where(role, path)
    try:
        module = factory(calibration, mode=mode)
    except ContractError:
        raise
    except Exception as exc:  # a factory that rejects the calibration or mode: the user's to fix
        raise ContractError(f"{where}: Factory(calibration, mode={mode!r}) raised "
                            f"{type(exc).__name__}: {exc}") from None
    _check_measure(getattr(module, "measure", None), role, where, bound=True)
    return module


def module_paths(modules: ModulesSpec) -> dict[str, str]:
    """role -> import path of an experiment's modules under test."""
    return {role: getattr(modules, role) for role in ROLES if hasattr(modules, role)}


def check_modules(specs: Iterable[ModulesSpec]) -> dict[tuple[str, str], Callable]:
    """Load every distinct (role, path) once; ContractError lists every module that fails.
    Under a trust policy, every module that is not allowed is refused first, before any import."""
    named = list(dict.fromkeys((role, path) for spec in specs for role, path in module_paths(spec).items()))
    check_all_trusted((_where(role, path), path) for role, path in named)
    factories: dict[tuple[str, str], Callable] = {}
    problems: list[str] = []
    for role, path in named:
        try:
            factories[(role, path)] = load_factory(path, role=role)
        except ContractError as exc:
            problems.append(str(exc))
    if problems:
        raise ContractError(problems[0] if len(problems) == 1 else
                            f"{len(problems)} modules under test fail the contract:\n  " + "\n  ".join(problems))
    return factories


def parse_module_option(text: str) -> str:
    """``ROLE=package.module:Factory`` (the command line's ``--module``) as the override
    ``modules.ROLE="..."``; a bad role is a ContractError naming the roles."""
    role, sep, path = text.partition("=")
    role = role.strip()
    if not sep or role not in ROLES or not path.strip():
        raise ContractError(f"--module {text!r}: expected ROLE=package.module:Factory with ROLE one of "
                            + ", ".join(ROLES))
    return f'modules.{role}="{path.strip()}"'


__all__ = ["ROLES", "load_factory", "build_module", "check_modules", "module_paths", "parse_module_option"]
