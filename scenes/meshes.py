"""Reading the vertex bounds of a user's OBJ or PLY mesh, to check it before Mitsuba loads it.

Only what the feasibility checks need: the file exists, parses, has vertices, and where they lie.
OBJ: ``v x y z`` lines. PLY: ``ascii`` or ``binary_little_endian``/``binary_big_endian`` with a
``vertex`` element whose first three properties are x, y, z (how Mitsuba and every exporter write it).
"""
from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


class MeshFileError(ValueError):
    """A mesh file that cannot be used (missing, unreadable, not OBJ/PLY, no vertices)."""


@functools.lru_cache(maxsize=64)
def vertex_bounds(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the file's vertices in file units; raises MeshFileError saying what is wrong."""
    p = Path(path)
    if not p.is_file():
        raise MeshFileError(f"mesh file not found: {path}")
    try:
        v = _obj_vertices(p) if p.suffix.lower() == ".obj" else _ply_vertices(p)
    except OSError as exc:
        raise MeshFileError(f"cannot read mesh file {path}: {exc.strerror}") from None
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise MeshFileError(f"mesh file {path} has no vertices (or non-finite ones)")
    return v.min(axis=0), v.max(axis=0)


def _obj_vertices(p: Path) -> np.ndarray:
    rows = []
    for line in p.read_text(errors="replace").splitlines():
        if line.startswith("v "):
            parts = line.split()
            try:
                rows.append([float(x) for x in parts[1:4]])
            except ValueError:
                raise MeshFileError(f"{p}: bad vertex line {line!r}") from None
    return np.array(rows, float).reshape(-1, 3)


def _ply_vertices(p: Path) -> np.ndarray:
    data = p.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise MeshFileError(f"{p}: not a PLY file (no 'ply' magic or 'end_header')")
    header = data[:end].decode("ascii", errors="replace").splitlines()
    body = data[data.index(b"\n", end) + 1:]
    fmt, n, props = None, 0, []
    element = None
    for line in header:
        w = line.split()
        if w[:1] == ["format"]:
            fmt = w[1]
        elif w[:1] == ["element"]:
            element = w[1]
            if element == "vertex":
                n = int(w[2])
            elif n == 0:
                raise MeshFileError(f"{p}: the vertex element must come first")
        elif w[:1] == ["property"] and element == "vertex":
            if w[1] == "list":
                raise MeshFileError(f"{p}: list property in the vertex element")
            props.append((w[2], _PLY_TYPES.get(w[1], "f4")))
    if [name for name, _ in props[:3]] != ["x", "y", "z"]:
        raise MeshFileError(f"{p}: the vertex element must start with x, y, z properties")
    if fmt == "ascii":
        lines = body.decode("ascii", errors="replace").splitlines()[:n]
        return np.array([[float(x) for x in ln.split()[:3]] for ln in lines], float).reshape(-1, 3)
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    if order is None:
        raise MeshFileError(f"{p}: unknown PLY format {fmt!r}")
    dt = np.dtype([(name, order + t) for name, t in props])
    if len(body) < n * dt.itemsize:
        raise MeshFileError(f"{p}: file ends before its {n} vertices")
    rec = np.frombuffer(body, dtype=dt, count=n)
    return np.column_stack([rec["x"], rec["y"], rec["z"]]).astype(float)
