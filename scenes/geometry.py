"""4x4 transforms and the Mitsuba shape dicts the hall is made of (boxes, rectangles, cylinders).

Mitsuba's ``cube`` spans [-1, 1]^3, its ``rectangle`` [-1, 1]^2 in the local xy plane with the
normal along +z, its ``cylinder`` runs from the origin to (0, 0, 1) with radius 1.
"""
from __future__ import annotations

import numpy as np


def translate(v) -> np.ndarray:
    M = np.eye(4)
    M[:3, 3] = v
    return M


def scale(v) -> np.ndarray:
    return np.diag([*np.broadcast_to(np.asarray(v, float), 3), 1.0])


def rotation(R3) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = R3
    return M


def rot_from_to(a, b) -> np.ndarray:
    """3x3 rotation taking unit direction ``a`` to ``b`` (the short way; a != -b)."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1 + 1e-12:
        raise ValueError("rot_from_to: opposite directions are ambiguous")
    Vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + Vx + Vx @ Vx / (1 + c)


def rot_down_to(d) -> np.ndarray:
    """3x3 rotation taking local +z to direction ``d`` when ``d`` points roughly down (a rope)."""
    flip = np.diag([1.0, -1.0, -1.0])  # +z -> -z, a half turn about x
    return rot_from_to([0, 0, -1], d) @ flip


def box(centre, size, bsdf: dict, R3=None) -> dict:
    M = translate(centre) @ (rotation(R3) if R3 is not None else np.eye(4)) @ scale(np.asarray(size) / 2)
    return {"type": "cube", "to_world": M, "bsdf": bsdf}


def rectangle(centre, size_uv, normal, bsdf: dict, u_axis=None) -> dict:
    """A rectangle of ``size_uv`` (along local x, y) facing ``normal``; local x along ``u_axis``."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    if u_axis is None:
        R = rot_from_to([0, 0, 1], n) if n[2] > -1 + 1e-9 else np.diag([1.0, -1.0, -1.0])
    else:
        ux = np.asarray(u_axis, float)
        ux = ux - n * (ux @ n)
        ux /= np.linalg.norm(ux)
        R = np.column_stack([ux, np.cross(n, ux), n])
    M = translate(centre) @ rotation(R) @ scale([size_uv[0] / 2, size_uv[1] / 2, 1.0])
    return {"type": "rectangle", "to_world": M, "bsdf": bsdf}


def cylinder_to_world(start, direction, length_m: float, radius_m: float) -> np.ndarray:
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    return translate(start) @ rotation(rot_down_to(d)) @ scale([radius_m, radius_m, length_m])


def diffuse(reflectance) -> dict:
    if isinstance(reflectance, dict):
        return {"type": "diffuse", "reflectance": reflectance}
    r = np.broadcast_to(np.asarray(reflectance, float), 3)
    return {"type": "diffuse", "reflectance": {"type": "rgb", "value": r.tolist()}}
