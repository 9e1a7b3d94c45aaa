"""Checks of the command line's outputs and numbers, run before any work.

A command that renders for minutes and then finds that ``--out`` lies under a file, or that
``--cache-size-gib`` is NaN, has wasted those minutes and printed a traceback (exit 1, which this
CLI reserves for "regression"). These checks stat paths and parse numbers only; each raises
:class:`~harness.errors.UsageError` (exit 2) with the option, the path and what to do.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from harness.errors import UsageError


def _nearest_existing(path: Path) -> Path:
    """``path`` or its closest ancestor that exists (``/`` always does)."""
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_can_create_in(path: Path, option: str, shown: str) -> None:
    """Something can be created at ``path``: its nearest existing ancestor is a writable directory."""
    anc = _nearest_existing(path)
    if not anc.is_dir():
        raise UsageError(f"{option} {shown}: {anc} is a file, not a directory")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {shown}: cannot write in {anc} (permission denied)")


def _refuse_cwd_or_parent(path: Path, option: str, shown: str) -> None:
    cwd = Path.cwd().resolve()
    resolved = path.resolve()
    if resolved == cwd or resolved in cwd.parents:
        raise UsageError(f"{option} {shown} is the current directory or one of its parents, which a "
                         f"replacement would delete; give a new directory, e.g. {option} out/")


def writable_output_dir(path: str | Path, option: str = "--out", *, replaced: bool = False) -> Path:
    """Check that the directory ``path`` can be written (created, filled, or with ``replaced``
    built beside it and renamed into place); returns it as a :class:`Path`.

    ``replaced`` is for outputs that appear whole (:func:`harness.io.atomic.atomic_directory`):
    they are built in the parent, and the current directory or one of its parents cannot be one.
    """
    p = Path(path)
    shown = str(path)
    if replaced:
        _refuse_cwd_or_parent(p, option, shown)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{option} {shown} is a file, not a directory")
    if replaced:
        _check_can_create_in(p.resolve().parent, option, shown)
    _check_can_create_in(p, option, shown)
    return p


def fresh_output_dir(path: str | Path, *, force: bool) -> Path:
    """:func:`writable_output_dir` for an output that appears whole, refused before any work when it
    exists already and ``force`` was not given (the atomic writer would refuse it, minutes later)."""
    p = writable_output_dir(path, replaced=True)
    if p.exists() and not force:
        raise UsageError(f"{path} already exists; pass --force to replace it")
    return p


def add_output_options(p: argparse.ArgumentParser, *, quick_help: str | None = None,
                       set_help: str = "override a scenario key (repeatable)") -> None:
    """The options every command that renders into an output directory takes, with one wording:
    ``--out`` (required), ``--quick`` (when ``quick_help`` says what it does), ``--force``,
    ``-s/--set KEY=VALUE`` (repeatable) and ``--threads``."""
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (appears only when complete)")
    if quick_help is not None:
        p.add_argument("--quick", action="store_true", help=quick_help)
    p.add_argument("--force", action="store_true", help="replace an existing output directory")
    p.add_argument("-s", "--set", action="append", default=[], metavar="KEY=VALUE", help=set_help)
    p.add_argument("--threads", type=int, default=None, help="renderer threads (default: all cores)")


def command_line(name: str, *positional, args) -> str:
    """The command as a user would retype it, recorded with the output: ``craneval NAME POS... --out
    DIR [--quick] [--force] [-s KEY=VALUE ...]`` from the parsed ``args``."""
    flags = [f"--{f}" for f in ("quick", "force") if getattr(args, f, False)]
    return " ".join([f"craneval {name}", *map(str, positional), "--out", str(args.out), *flags]
                    + [f"-s {o}" for o in args.set])


def writable_output_file(path: str | Path, option: str) -> Path:
    """Check that the file ``path`` can be written (replaced if it exists); returns it as a :class:`Path`."""
    p = Path(path)
    shown = str(path)
    if p.is_dir():
        raise UsageError(f"{option} {shown} is a directory; give a file name")
    _check_can_create_in(p.resolve().parent, option, shown)
    if p.exists() and not os.access(p, os.W_OK):
        raise UsageError(f"{option} {shown}: cannot write the file (permission denied)")
    return p


def positive_finite_float(text: str) -> float:
    """argparse ``type=``: a finite number > 0 (NaN, inf, 0 and negatives exit 2 with the value)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


__all__ = ["add_output_options", "command_line", "fresh_output_dir", "positive_finite_float", "writable_output_dir",
           "writable_output_file"]
