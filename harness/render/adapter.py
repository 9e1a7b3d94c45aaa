"""The Mitsuba adapter: plain scene dicts into Mitsuba scenes, and rendering them.

``scenes/`` builds plain Python dicts in Mitsuba's dictionary format with two conventions that keep
it free of Mitsuba imports:

* a 4x4 ``numpy`` array anywhere (``to_world`` keys) is a transform, converted to
  ``mi.ScalarTransform4f``;
* ``{"type": "bitmap", "data": ndarray, ...}`` is a texture from an array (H x W or H x W x C,
  linear values), converted to ``mi.Bitmap``;
* ``{"type": "gridvolume", "data": ndarray, ...}`` is a volume from an array (nz x ny x nx [x C],
  values at cell centres, ``scenes.plume``), converted to ``mi.VolumeGrid``.
"""
from __future__ import annotations

import gc

import numpy as np

from harness.errors import RenderError
from harness.render import backend

_QUAD_PLY = """ply
format ascii 1.0
element vertex 4
property float x
property float y
property float z
property float u
property float v
element face 2
property list uchar int vertex_indices
end_header
-1 -1 0 0 0
1 -1 0 1 0
1 1 0 1 1
-1 1 0 0 1
3 0 1 2
3 0 2 3
"""


def _quad_ply() -> str:
    """Path of a unit quad mesh ([-1, 1]^2, normal +z, uv like Mitsuba's rectangle), written once."""
    import os
    from pathlib import Path

    from harness.io.atomic import write_bytes
    root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "craneval"
    path = root / "unit-quad-v1.ply"
    if not path.exists() or path.read_text() != _QUAD_PLY:
        write_bytes(path, _QUAD_PLY.encode())
    return str(path)


def to_mitsuba_dict(d):
    """Recursively convert the plain-dict conventions above to Mitsuba objects.

    Rectangles become two-triangle meshes with the same transform and uv: Mitsuba traces meshes
    faster than its analytic rectangle (measured here: about 20 % of a hall frame).
    """
    mi = backend.mitsuba()
    if isinstance(d, dict):
        if d.get("type") == "rectangle":
            return to_mitsuba_dict({**d, "type": "ply", "filename": _quad_ply()})
        if d.get("type") == "bitmap" and "data" in d:
            data = np.ascontiguousarray(d["data"], dtype=np.float32)
            out = {k: to_mitsuba_dict(v) for k, v in d.items() if k != "data"}
            out["bitmap"] = mi.Bitmap(data)
            out.setdefault("raw", True)  # our arrays are linear already: no sRGB decoding
            return out
        if d.get("type") == "gridvolume" and isinstance(d.get("data"), np.ndarray):
            data = np.ascontiguousarray(d["data"], dtype=np.float32)
            if data.ndim == 3:
                data = data[..., None]
            out = {k: to_mitsuba_dict(v) for k, v in d.items() if k != "data"}
            out["grid"] = mi.VolumeGrid(data)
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


def stratified_spp(spp: int) -> int:
    """The sample count the multijitter sampler really takes: the next square (it stratifies on
    an n x n grid and would otherwise round up to some a x b of its own, with a log warning)."""
    n = int(np.ceil(np.sqrt(max(1, int(spp)))))
    return n * n


def render(scene, *, spp: int, seed: int, sensor: int = 0, integrator=None) -> np.ndarray:
    """Render one view at ``stratified_spp(spp)`` samples; the film as float32 (H, W, C).

    ``integrator`` None renders with the scene's own; pass :func:`harness.render.integrators.for_scene`'s
    choice to use the hall's faster, less noisy one where the scene qualifies.
    """
    mi = backend.mitsuba()
    dr = backend.drjit()
    img = mi.render(scene, spp=stratified_spp(spp), seed=int(seed), sensor=int(sensor),
                    integrator=integrator)
    out = np.array(img, dtype=np.float32)
    dr.sync_thread()
    return out


def release(scene) -> None:
    """Free a scene so that the next load does not force a recompile (measured: mitsuba.md)."""
    del scene
    gc.collect()


class ShapeMover:
    """Moves a loaded scene's shapes by parameter updates (no rebuild, no recompile): analytic shapes
    through ``to_world``, meshes (cubes bake their transform into the vertices) by re-transforming
    their vertices from the pose they were loaded in. ``scene_dict`` is the dict the scene was loaded
    from, ``params`` its ``mi.traverse``."""

    def __init__(self, scene_dict: dict, params):
        self.params = params
        self._initial_to_world = {k: np.asarray(v["to_world"]) for k, v in scene_dict.items()
                                  if isinstance(v, dict) and v.get("type") == "cube"}
        self._local_vertices: dict[str, np.ndarray] = {}

    def move(self, transforms: dict[str, np.ndarray]) -> None:
        """Set each named shape's to-world transform (4x4) and update the scene once."""
        mi = backend.mitsuba()
        for name, M in transforms.items():
            M = np.asarray(M, float)
            key = f"{name}.to_world"
            if key in self.params:
                self.params[key] = mi.Transform4f(M.tolist())
                continue
            vkey = f"{name}.vertex_positions"
            if vkey not in self.params:
                raise RenderError(f"shape {name!r} cannot be moved: no to_world or vertex_positions parameter")
            if name not in self._local_vertices:
                v = np.array(self.params[vkey], dtype=np.float64).reshape(-1, 3)
                M0inv = np.linalg.inv(self._initial_to_world[name])
                self._local_vertices[name] = v @ M0inv[:3, :3].T + M0inv[:3, 3]
            vl = self._local_vertices[name]
            self.params[vkey] = mi.Float((vl @ M[:3, :3].T + M[:3, 3]).astype(np.float32).ravel())
        self.params.update()
