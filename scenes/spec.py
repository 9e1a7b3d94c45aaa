"""Validated specifications: nested mappings (TOML) into frozen dataclasses, every problem at once.

A specification is a frozen dataclass whose fields carry their unit, range and documentation as
metadata::

    exposure_s: float = field(default=0.004, metadata={"unit": "s", "range": (1e-6, 1.0),
                                                       "doc": "exposure time"})

Supported field types: ``float``, ``int``, ``bool``, ``str``, ``Literal[...]``, ``tuple[float, ...]``,
fixed-length tuples, nested frozen dataclasses, ``tuple[Dataclass, ...]`` (TOML arrays of tables)
and ``X | None``. ``"range"`` is inclusive ``(lo, hi)`` with ``None`` for an open side; ``"gt"`` is
an exclusive lower bound. Cross-field checks live in ``__post_init__`` and raise ``ValueError``.

:func:`build` walks the whole mapping before it gives up, so a user sees every unknown key, wrong
type and out-of-range value of a file in one run, each with its key path and what is allowed.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import types
import typing
from typing import Any, Literal, get_args, get_origin

from scenes.errors import ScenarioError

_MISSING = dataclasses.MISSING


def _type_name(tp) -> str:
    origin = get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) if a is not type(None) else "absent" for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0]).removeprefix('a ').removeprefix('an ')}s"
        return f"a list of {len(args)} ({', '.join(_type_name(a) for a in args)})"
    if dataclasses.is_dataclass(tp):
        return f"a table ({tp.__name__})"
    return getattr(tp, "__name__", str(tp))


def _check_range(value, meta: dict, path: str, problems: list[str]) -> None:
    lo, hi = meta.get("range", (None, None))
    gt = meta.get("gt")
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    if isinstance(value, float) and not math.isfinite(value):
        problems.append(f"{path}: {value!r} is not a finite number")
        return
    if (lo is not None and value < lo) or (hi is not None and value > hi) or (gt is not None and value <= gt):
        parts = []
        if gt is not None:
            parts.append(f"> {gt}")
        if lo is not None:
            parts.append(f">= {lo}")
        if hi is not None:
            parts.append(f"<= {hi}")
        problems.append(f"{path}: {value!r}{unit} is out of range; expected {' and '.join(parts)}{unit}")


def _convert(tp, value, path: str, meta: dict, problems: list[str]):
    """Convert one value to ``tp``; append problems and return None when it cannot."""
    origin = get_origin(tp)
    n_before = len(problems)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if value is None and len(args) < len(get_args(tp)):
            return None
        for a in args:
            trial: list[str] = []
            out = _convert(a, value, path, meta, trial)
            if not trial:
                return out
        if len(args) == 1:
            return _convert(args[0], value, path, meta, problems)
        problems.append(f"{path}: got {value!r}; expected {_type_name(tp)}")
        return None
    if origin is Literal:
        allowed = get_args(tp)
        if value in allowed and type(value) in {type(a) for a in allowed}:
            return value
        problems.append(f"{path}: {value!r} is not allowed; expected one of "
                        + ", ".join(repr(a) for a in allowed))
        return None
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            _check_range(value, meta, path, problems)
            return value if len(problems) == n_before else None
    elif tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = float(value)
            _check_range(value, meta, path, problems)
            return value if len(problems) == n_before else None
    elif tp is str:
        if isinstance(value, str):
            return value
    elif origin is tuple:
        args = get_args(tp)
        if isinstance(value, (list, tuple)):
            if len(args) == 2 and args[1] is Ellipsis:
                items = [_convert(args[0], v, f"{path}[{i}]", meta, problems) for i, v in enumerate(value)]
            elif len(value) != len(args):
                problems.append(f"{path}: got {len(value)} values; expected {_type_name(tp)}")
                return None
            else:
                items = [_convert(a, v, f"{path}[{i}]", meta, problems) for i, (a, v) in enumerate(zip(args, value))]
            return tuple(items) if len(problems) == n_before else None
    elif dataclasses.is_dataclass(tp):
        if isinstance(value, dict):
            return _build(tp, value, path + ".", problems)
        if isinstance(value, tp):
            return value
    else:  # pragma: no cover - a spec author used an unsupported annotation
        raise TypeError(f"{path}: unsupported field type {tp!r}")
    problems.append(f"{path}: got {type(value).__name__} {value!r}; expected {_type_name(tp)}")
    return None


@functools.lru_cache(maxsize=None)
def _hints(cls) -> dict:
    # get_type_hints re-evaluates every annotation string: ~5 ms per scenario without the cache.
    return typing.get_type_hints(cls, include_extras=False)


def _build(cls, data: dict, prefix: str, problems: list[str]):
    hints = _hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in data if k not in fields]
    for k in unknown:
        close = difflib.get_close_matches(k, fields, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        problems.append(f"{prefix}{k}: unknown key{hint}; known keys of {prefix.rstrip('.') or 'the top level'}: "
                        + ", ".join(sorted(fields)))
    kwargs = {}
    n_before = len(problems)
    for name, f in fields.items():
        path = f"{prefix}{name}"
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], path, dict(f.metadata), problems)
        elif f.default is _MISSING and f.default_factory is _MISSING:
            problems.append(f"{path}: missing; expected {_type_name(hints[name])}")
    if len(problems) != n_before or unknown:
        return None
    try:
        return cls(**kwargs)
    except ValueError as exc:
        problems.append(f"{prefix.rstrip('.') or cls.__name__}: {exc}")
        return None


def build(cls, data: dict, *, source: str | None = None, prefix: str = ""):
    """Build specification ``cls`` from a nested mapping, or raise ScenarioError listing every problem."""
    problems: list[str] = []
    if not isinstance(data, dict):
        raise ScenarioError(f"{prefix or 'specification'}: expected a table, got {type(data).__name__}",
                            source=source)
    obj = _build(cls, data, prefix, problems)
    if problems:
        raise ScenarioError(problems, source=source)
    return obj


def to_dict(obj) -> Any:
    """A specification as plain JSON/TOML-ready data (tuples become lists)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def describe(cls, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """(key path, type, unit, doc) for every leaf of a specification class: for docs and errors."""
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            rows.extend(describe(tp, f"{prefix}{f.name}."))
        else:
            rows.append((prefix + f.name, _type_name(tp), f.metadata.get("unit", ""), f.metadata.get("doc", "")))
    return rows


def param(default=_MISSING, *, unit: str | None = None, range: tuple | None = None, gt=None,
          doc: str = "", default_factory=_MISSING):
    """A specification field with its metadata (shorthand for ``dataclasses.field``)."""
    meta: dict = {"doc": doc}
    if unit:
        meta["unit"] = unit
    if range is not None:
        meta["range"] = range
    if gt is not None:
        meta["gt"] = gt
    if default is not _MISSING and dataclasses.is_dataclass(default):
        value = default
        return dataclasses.field(default_factory=lambda: value, metadata=meta)
    if default_factory is not _MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)
