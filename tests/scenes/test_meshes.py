"""User meshes: OBJ and PLY read as the files are written, and the inside and segment tests on them.

Expected values come from the closed forms of the shapes (a unit cube, a sphere of radius 1).
"""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from scenes.mesh_solid import mesh_solid
from scenes.meshes import MeshFileError, read_mesh

#: A cube [0, 1]^3 as six quads wound counter-clockwise seen from outside (normals out).
CUBE_V = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
CUBE_QUADS = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]


def cube_obj(quads=CUBE_QUADS, flip=False) -> str:
    lines = [f"v {x} {y} {z}" for x, y, z in CUBE_V]
    lines += ["f " + " ".join(f"{i + 1}/1/1" for i in (q[::-1] if flip else q)) for q in quads]
    return "\n".join(["# cube", "vt 0 0", "vn 0 0 1", *lines]) + "\n"


def uv_sphere(n_lon: int, n_lat: int) -> tuple[np.ndarray, np.ndarray]:
    """A closed unit sphere, 2 n_lon (n_lat - 1) triangles wound outward."""
    th = np.linspace(0, math.pi, n_lat + 1)[1:-1]
    ph = np.linspace(0, 2 * math.pi, n_lon, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    V = np.vstack([[0, 0, 1], np.column_stack([np.sin(T).ravel() * np.cos(P).ravel(),
                                               np.sin(T).ravel() * np.sin(P).ravel(), np.cos(T).ravel()]), [0, 0, -1]])
    ring = lambda i, j: 1 + i * n_lon + (j % n_lon)  # noqa: E731
    F = [[0, ring(0, j), ring(0, j + 1)] for j in range(n_lon)]
    for i in range(n_lat - 2):
        for j in range(n_lon):
            F += [[ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)], [ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]]
    F += [[len(V) - 1, ring(n_lat - 2, j + 1), ring(n_lat - 2, j)] for j in range(n_lon)]
    return V, np.array(F)


def binary_ply(V, F) -> bytes:
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(V)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n")
    body = np.asarray(V, "<f4").tobytes()
    rec = np.zeros(len(F), np.dtype([("n", "u1"), ("i", "<i4", 3)]))
    rec["n"], rec["i"] = 3, F
    return head.encode() + body + rec.tobytes()


def test_obj_quads_slashes_and_negative_indices(tmp_path):
    p = tmp_path / "c.obj"
    p.write_text(cube_obj())
    m = read_mesh(str(p))
    assert m.vertices.shape == (8, 3) and m.triangles.shape == (12, 3)
    p2 = tmp_path / "rel.obj"
    p2.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n")
    assert read_mesh(str(p2)).triangles.tolist() == [[0, 1, 2]]


def test_binary_ply_and_ascii_ply_agree(tmp_path):
    V, F = uv_sphere(12, 6)
    (tmp_path / "b.ply").write_bytes(binary_ply(V, F))
    rows = "".join(f"{x} {y} {z}\n" for x, y, z in V.astype("f4")) + "".join(f"3 {a} {b} {c}\n" for a, b, c in F)
    (tmp_path / "a.ply").write_text(f"ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty float x\n"
                                    f"property float y\nproperty float z\nelement face {len(F)}\n"
                                    f"property list uchar int vertex_indices\nend_header\n{rows}")
    a, b = read_mesh(str(tmp_path / "a.ply")), read_mesh(str(tmp_path / "b.ply"))
    assert np.array_equal(a.triangles, F) and np.array_equal(b.triangles, F)
    assert np.allclose(a.vertices, b.vertices, atol=1e-6)


def test_binary_ply_quads_with_a_face_property(tmp_path):
    """Faces with 4 indices and a trailing per-face byte are read face by face and fanned."""
    head = ("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
            "property float z\nelement face 1\nproperty list uchar int vertex_indices\nproperty uchar flag\n"
            "end_header\n").encode()
    body = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], "<f4").tobytes()
    body += struct.pack("<B4iB", 4, 0, 1, 2, 3, 7)
    (tmp_path / "q.ply").write_bytes(head + body)
    assert read_mesh(str(tmp_path / "q.ply")).triangles.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_bad_faces_are_refused_by_what_is_wrong(tmp_path):
    p = tmp_path / "bad.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(MeshFileError, match="refers to vertex 8 .* has 3 vertices"):
        read_mesh(str(p))
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(MeshFileError, match="no faces"):
        read_mesh(str(p))


def test_inside_closed_outside_open_and_inward_rooms(tmp_path):
    """Closed outward cube: its centre is inside; the same cube without its top has no inside;
    wound inward (a room seen from within) its interior is free air; wound inconsistently, parity decides."""
    M = np.eye(4)
    M[:3, 3] = (2.0, 3.0, 0.0)
    def solid(text):
        p = tmp_path / f"m{abs(hash(text))}.obj"
        p.write_text(text)
        m = read_mesh(str(p))
        return mesh_solid("m", m.vertices, m.triangles, M)
    pts = [(2.5, 3.5, 0.5), (2.5, 3.5, 1.5), (1.9, 3.5, 0.5)]
    closed = solid(cube_obj())
    assert closed.topology == "closed" and closed.contains(pts).tolist() == [True, False, False]
    assert closed.winding_number(pts[0]) == pytest.approx(1.0, abs=1e-12)
    open_box = solid(cube_obj(CUBE_QUADS[:1] + CUBE_QUADS[2:]))
    assert open_box.topology == "open" and not open_box.contains(pts).any()
    room = solid(cube_obj(flip=True))
    assert room.topology == "closed" and not room.contains(pts).any()
    mixed = solid(cube_obj(CUBE_QUADS[:3] + [q[::-1] for q in CUBE_QUADS[3:]]))
    assert mixed.topology == "closed_unoriented" and mixed.contains(pts).tolist() == [True, False, False]


def test_split_vertices_at_the_edges_still_close_the_cube():
    """A cube exported with its own 4 vertices per face (24, as for per-face normals) is closed."""
    V = np.array(CUBE_V, float)[np.array(CUBE_QUADS).ravel()]
    F = np.array([[4 * k, 4 * k + 1, 4 * k + 2] for k in range(6)] + [[4 * k, 4 * k + 2, 4 * k + 3] for k in range(6)])
    m = mesh_solid("split", V, F, np.eye(4))
    assert len(V) == 24 and m.topology == "closed"
    assert m.contains([(0.5, 0.5, 0.5), (1.5, 0.5, 0.5)]).tolist() == [True, False]


def test_segments_against_a_100k_triangle_sphere():
    """A unit sphere of 101 760 triangles at (5, 5, 2): a segment hits it iff it passes the centre
    closer than the radius (the facets lie within 1 - cos(pi/160) = 2e-4 of it); the winding
    number is 1 at the centre, 0 outside."""
    V, F = uv_sphere(320, 160)
    M = np.eye(4)
    M[:3, 3] = (5.0, 5.0, 2.0)
    m = mesh_solid("ball", V, F, M)
    assert len(F) == 101_760 and m.topology == "closed"
    assert m.contains([(5.0, 5.0, 2.0), (5.0, 5.0, 3.01), (5.6, 5.6, 2.3)]).tolist() == [True, False, True]
    rng = np.random.default_rng(12)
    A, B = rng.uniform(0, 10, (40, 3)), rng.uniform(3.5, 6.5, (40, 3)) - (0.0, 0.0, 3.0)
    d = B - A
    t = np.clip(np.einsum("ij,ij->i", (5.0, 5.0, 2.0) - A, d) / np.einsum("ij,ij->i", d, d), 0, 1)
    dist = np.linalg.norm(A + t[:, None] * d - (5.0, 5.0, 2.0), axis=1)
    clear = (dist < 1.0 - 1e-3) | (dist > 1.0 + 1e-3)
    assert clear.all() and 5 <= (dist < 1.0).sum() <= 35
    assert np.array_equal(m.segment_hits(A, B), dist < 1.0)
    # A segment ending on the surface does not cross it.
    assert not m.segment_hits([(5.0, 5.0, 5.0)], [(5.0, 5.0, 3.0)]).any()


def test_a_rewritten_file_is_read_again(tmp_path):
    """The cache key holds modification time and size (here the size changes: a coarse file-system
    clock may give both writes one mtime)."""
    p = tmp_path / "m.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert read_mesh(str(p)).vertices[:, 0].max() == 1.0
    p.write_text("v 0 0 0\nv 2.5 0 0\nv 0 1 0\nf 1 2 3\n")
    assert read_mesh(str(p)).vertices[:, 0].max() == 2.5
