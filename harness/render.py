"""Turning plain scene dicts into Mitsuba scenes, and rendering them.

``scenes/`` builds plain Python dicts in Mitsuba's dictionary format with two conventions that keep
it free of Mitsuba imports:

* a 4x4 ``numpy`` array anywhere (``to_world`` keys) is a transform, converted to
  ``mi.ScalarTransform4f``;
* ``{"type": "bitmap", "data": ndarray, ...}`` is a texture from an array (H x W or H x W x C,
  linear values), converted to ``mi.Bitmap``.
"""
from __future__ import annotations

import gc

import numpy as np

from harness import backend
from harness.errors import RenderError


def to_mitsuba_dict(d):
    """Recursively convert the plain-dict conventions above to Mitsuba objects."""
    mi = backend.mitsuba()
    if isinstance(d, dict):
        if d.get("type") == "bitmap" and "data" in d:
            data = np.ascontiguousarray(d["data"], dtype=np.float32)
            out = {k: to_mitsuba_dict(v) for k, v in d.items() if k != "data"}
            out["bitmap"] = mi.Bitmap(data)
            out.setdefault("raw", True)  # our arrays are linear already: no sRGB decoding
            return out
        return {k: to_mitsuba_dict(v) for k, v in d.items()}
    if isinstance(d, np.ndarray) and d.shape == (4, 4):
        return mi.ScalarTransform4f(d.astype(np.float64).tolist())
    if isinstance(d, np.ndarray):
        return d.tolist()
    if isinstance(d, (list, tuple)):
        return [to_mitsuba_dict(v) for v in d]
    return d


def load_scene(d: dict):
    """``mi.load_dict`` with ``optimize=False``, so shapes keep their ids and parameters."""
    mi = backend.mitsuba()
    try:
        return mi.load_dict(to_mitsuba_dict(d), optimize=False)
    except Exception as exc:  # Mitsuba raises plain RuntimeError with a long message
        raise RenderError(f"Mitsuba could not load the scene: {str(exc).splitlines()[0]}") from exc


def render(scene, *, spp: int, seed: int, sensor: int = 0) -> np.ndarray:
    """Render one view; returns the film as a float32 numpy array (H, W, C)."""
    mi = backend.mitsuba()
    dr = backend.drjit()
    img = mi.render(scene, spp=int(spp), seed=int(seed), sensor=int(sensor))
    out = np.array(img, dtype=np.float32)
    dr.sync_thread()
    return out


def release(scene) -> None:
    """Free a scene so that the next load does not force a recompile (measured: mitsuba.md)."""
    del scene
    gc.collect()


