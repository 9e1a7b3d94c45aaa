"""Reading a user's OBJ or PLY mesh (vertices and triangles), to check it before Mitsuba loads it.

The feasibility checks need: the file exists, parses, has vertices and faces whose indices are in
range, where the vertices lie, and the triangles themselves (a camera inside a closed mesh, a mesh
between the camera and a marker). OBJ: ``v x y z`` and ``f`` lines (``i``, ``i/t``, ``i/t/n``,
``i//n``, negative = relative), polygons fanned into triangles. PLY: ``ascii`` or
``binary_little_endian``/``binary_big_endian``, a ``vertex`` element whose first three properties
are x, y, z, then a ``face`` element whose first property is the index list (how Mitsuba and every
exporter write it); elements after the faces are ignored.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


class MeshFileError(ValueError):
    """A mesh file that cannot be used (missing, unreadable, not OBJ/PLY, no vertices or faces)."""


@dataclass(frozen=True, eq=False)
class MeshData:
    """A mesh in file units: ``vertices`` (n, 3) float and ``triangles`` (m, 3) vertex indices."""

    vertices: np.ndarray
    triangles: np.ndarray


def read_mesh(path: str) -> MeshData:
    """The file's vertices and triangles; raises MeshFileError saying what is wrong.

    Cached by path, modification time and size: the checks and the scene builder ask several
    times, and a file rewritten in between is read again."""
    p = Path(path)
    if not p.is_file():
        raise MeshFileError(f"mesh file not found: {path}")
    st = p.stat()
    return _read_mesh(str(p), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=16)
def _read_mesh(path: str, mtime_ns: int, size: int) -> MeshData:
    p = Path(path)
    try:
        v, f = _obj_mesh(p) if p.suffix.lower() == ".obj" else _ply_mesh(p)
    except OSError as exc:
        raise MeshFileError(f"cannot read mesh file {path}: {exc.strerror}") from None
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise MeshFileError(f"mesh file {path} has no vertices (or non-finite ones)")
    if f.size == 0:
        raise MeshFileError(f"mesh file {path} has no faces")
    if f.min() < 0 or f.max() >= len(v):
        raise MeshFileError(f"mesh file {path}: a face refers to vertex {int(f.max() if f.max() >= len(v) else f.min())}"
                            f" (0-based); the file has {len(v)} vertices")
    v.setflags(write=False)
    f.setflags(write=False)
    return MeshData(v, f)


def vertex_bounds(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the file's vertices in file units; raises MeshFileError saying what is wrong."""
    v = read_mesh(path).vertices
    return v.min(axis=0), v.max(axis=0)


def _fan(polygons: list[list[int]]) -> np.ndarray:
    """Triangles (m, 3) of polygons given as vertex index lists (a fan from each first vertex)."""
    tris = [(poly[0], poly[k], poly[k + 1]) for poly in polygons for k in range(1, len(poly) - 1)]
    return np.array(tris, np.int64).reshape(-1, 3)


def _obj_mesh(p: Path) -> tuple[np.ndarray, np.ndarray]:
    rows, polygons = [], []
    for line in p.read_text(errors="replace").splitlines():
        if line.startswith("v "):
            try:
                rows.append([float(x) for x in line.split()[1:4]])
            except ValueError:
                raise MeshFileError(f"{p}: bad vertex line {line!r}") from None
        elif line.startswith("f "):
            try:
                idx = [int(t.split("/", 1)[0]) for t in line.split()[1:]]
            except ValueError:
                raise MeshFileError(f"{p}: bad face line {line!r}") from None
            if len(idx) < 3 or 0 in idx:
                raise MeshFileError(f"{p}: bad face line {line!r} (OBJ indices start at 1, at least 3 per face)")
            # OBJ counts from 1; a negative index counts back from the vertices read so far.
            polygons.append([i - 1 if i > 0 else len(rows) + i for i in idx])
    return np.array(rows, float).reshape(-1, 3), _fan(polygons)


def _ply_header(p: Path, data: bytes):
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise MeshFileError(f"{p}: not a PLY file (no 'ply' magic or 'end_header')")
    header = data[:end].decode("ascii", errors="replace").splitlines()
    body = data[data.index(b"\n", end) + 1:]
    fmt, elements = None, []   # elements: [name, count, [(prop, type or (count type, index type))]]
    for line in header:
        w = line.split()
        if w[:1] == ["format"]:
            fmt = w[1]
        elif w[:1] == ["element"]:
            elements.append([w[1], int(w[2]), []])
        elif w[:1] == ["property"] and elements:
            t = (_PLY_TYPES.get(w[2], "i4"), _PLY_TYPES.get(w[3], "i4")) if w[1] == "list" else _PLY_TYPES.get(w[1], "f4")
            elements[-1][2].append((w[-1], t))
    names = [e[0] for e in elements]
    if names[:1] != ["vertex"] or names[1:2] != ["face"]:
        raise MeshFileError(f"{p}: expected a vertex element, then a face element; found {names}")
    vprops, fprops = elements[0][2], elements[1][2]
    if [name for name, _ in vprops[:3]] != ["x", "y", "z"] or any(isinstance(t, tuple) for _, t in vprops):
        raise MeshFileError(f"{p}: the vertex element must start with x, y, z properties (and hold no lists)")
    if not fprops or not isinstance(fprops[0][1], tuple):
        raise MeshFileError(f"{p}: the face element must start with the vertex index list")
    return fmt, body, elements[0][1], vprops, elements[1][1], fprops


def _ply_mesh(p: Path) -> tuple[np.ndarray, np.ndarray]:
    fmt, body, n, vprops, m, fprops = _ply_header(p, p.read_bytes())
    if fmt == "ascii":
        lines = body.decode("ascii", errors="replace").splitlines()
        if len(lines) < n + m:
            raise MeshFileError(f"{p}: file ends before its {n} vertices and {m} faces")
        v = np.array([[float(x) for x in ln.split()[:3]] for ln in lines[:n]], float).reshape(-1, 3)
        polygons = []
        for ln in lines[n:n + m]:
            w = ln.split()
            polygons.append([int(x) for x in w[1:1 + int(w[0])]])
        return v, _fan(polygons)
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    if order is None:
        raise MeshFileError(f"{p}: unknown PLY format {fmt!r}")
    dt = np.dtype([(name, order + t) for name, t in vprops])
    if len(body) < n * dt.itemsize:
        raise MeshFileError(f"{p}: file ends before its {n} vertices")
    rec = np.frombuffer(body, dtype=dt, count=n)
    v = np.column_stack([rec["x"], rec["y"], rec["z"]]).astype(float)
    return v, _ply_binary_faces(p, body[n * dt.itemsize:], order, m, fprops)


def _ply_binary_faces(p: Path, body: bytes, order: str, m: int, fprops) -> np.ndarray:
    """Binary faces: one vectorised read when every face is a triangle with no other property (the
    common case), else face by face."""
    count_t, index_t = (np.dtype(order + t) for t in fprops[0][1])
    if len(fprops) == 1 and len(body) >= count_t.itemsize:
        dt = np.dtype([("n", count_t), ("i", index_t, 3)])
        if len(body) >= m * dt.itemsize:
            rec = np.frombuffer(body, dtype=dt, count=m)
            if np.all(rec["n"] == 3):
                return rec["i"].astype(np.int64)
    polygons, pos = [], 0
    others = [np.dtype(order + t) if not isinstance(t, tuple) else None for _, t in fprops[1:]]
    if any(o is None for o in others):
        raise MeshFileError(f"{p}: a face element with more than one list property")
    for _ in range(m):
        if pos + count_t.itemsize > len(body):
            raise MeshFileError(f"{p}: file ends before its {m} faces")
        k = int(np.frombuffer(body, count_t, 1, pos)[0])
        pos += count_t.itemsize
        if pos + k * index_t.itemsize > len(body):
            raise MeshFileError(f"{p}: file ends before its {m} faces")
        polygons.append(np.frombuffer(body, index_t, k, pos).tolist())
        pos += k * index_t.itemsize + sum(o.itemsize for o in others)
    return _fan(polygons)
