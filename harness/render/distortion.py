"""Rendering through a distorting lens: every ray goes through the exact inverse of the lens model.

Mitsuba's ``perspective`` sensor is a pinhole. A camera with ``distortion`` is rendered here by
generating its rays directly (no resampling of a pinhole image, so no interpolation blur and no
approximation anywhere):

* radiance: each sample is a uniformly stratified position inside a *distorted* pixel
  (``multijitter``, like the pinhole sensor), undistorted on the device with
  :func:`scenes.lens.undistort` (Newton, float32) and traced by the scene's integrator
  (``SamplingIntegrator.sample``); a pixel is the mean of its samples — what a box-filtered film
  gives the pinhole sensor;
* truth: one ray per distorted pixel *centre*, undistorted in float64, intersected with
  ``scene.ray_intersect``; position and shape as the pinhole truth pass's ``aov`` gives them.

Rays start on the near-clip plane like Mitsuba's perspective sensor (``near_clip_m`` along the
optical axis).
"""
from __future__ import annotations

import numpy as np

from harness.render import backend
from harness.render.adapter import stratified_spp
from scenes import lens
from scenes.camera import CameraPose, CameraSpec

#: Where rays start, along the optical axis [m]: ``scenes.camera.mitsuba_sensor``'s default.
NEAR_CLIP_M = 0.01
#: Samples traced at once (one pass) by :func:`render`: bounds the memory of a pass at any resolution.
MAX_SAMPLES_PER_PASS = 1 << 22


def _world_rays(mi, pose: CameraPose, x, y):
    """``mi.Ray3f`` through undistorted normalized coordinates (x, y) (Dr.Jit or numpy arrays)."""
    dr = backend.drjit()
    if isinstance(x, np.ndarray):
        x, y = mi.Float(x.astype(np.float32)), mi.Float(y.astype(np.float32))
    R = np.asarray(pose.R_world_from_cv, float)
    inv_norm = dr.rsqrt(x * x + y * y + 1.0)
    d = mi.Vector3f(*[(float(R[i, 0]) * x + float(R[i, 1]) * y + float(R[i, 2])) * inv_norm for i in range(3)])
    o = mi.Point3f(*(float(c) for c in pose.centre_m)) + d * (NEAR_CLIP_M / inv_norm)
    return mi.Ray3f(o, d)


def render(scene, integrator, spec: CameraSpec, pose: CameraPose, *, spp: int, seed: int, medium=None) -> np.ndarray:
    """Linear radiance (H, W, C) float32 through the distorted lens, ``stratified_spp(spp)`` per pixel;
    ``medium`` is the one the camera sits in (haze), None in clear air.

    Rendered in passes of whole pixel rows with at most :data:`MAX_SAMPLES_PER_PASS` samples, so
    memory stays bounded whatever the resolution; pass ``k > 0`` seeds its sampler from
    ``(seed, k)`` (distinct random sequences per pass, deterministic)."""
    mi = backend.mitsuba()
    n = stratified_spp(spp)
    W, H = spec.width_px, spec.height_px
    integrator = integrator if integrator is not None else scene.integrator()
    rows = max(1, MAX_SAMPLES_PER_PASS // (W * n))
    out = np.empty((H, W, 3), np.float32)
    for k, r0 in enumerate(range(0, H, rows)):
        r1 = min(H, r0 + rows)
        pass_seed = int(seed) if k == 0 else int(np.random.SeedSequence([int(seed), k]).generate_state(1)[0])
        out[r0:r1] = _render_rows(mi, scene, integrator, spec, pose, n, r0, r1, pass_seed, medium)
    return out


def _render_rows(mi, scene, integrator, spec: CameraSpec, pose: CameraPose, n: int, r0: int, r1: int,
                 seed: int, medium) -> np.ndarray:
    """Pixel rows ``[r0, r1)``: ``n`` stratified samples per pixel, averaged (a box-filtered film)."""
    dr = backend.drjit()
    W = spec.width_px
    size = (r1 - r0) * W * n
    sampler = mi.load_dict({"type": "multijitter", "sample_count": n})
    sampler.set_samples_per_wavefront(n)   # as mi.render does: stratify within each pixel, not across the film
    sampler.seed(seed, size)
    pixel = dr.arange(mi.UInt32, size) // n      # the sensor's order: a pixel's samples are adjacent
    jitter = sampler.next_2d()
    u = mi.Float(pixel % W) + jitter.x
    v = mi.Float(pixel // W + dr.opaque(mi.UInt32, r0)) + jitter.y   # opaque: one kernel for every pass
    x, y = lens.undistort((u - spec.cx_px) / spec.fx_px, (v - spec.cy_px) / spec.fx_px, spec.distortion)
    ray = _world_rays(mi, pose, x, y)
    L, _, _ = integrator.sample(scene, sampler, ray, medium, True)
    dr.eval(L)   # one kernel for all channels (converting them one by one would trace it three times)
    rgb = np.stack([np.array(L[i], dtype=np.float32) for i in range(3)], axis=-1)
    dr.sync_thread()
    return rgb.reshape(-1, n, 3).mean(axis=1, dtype=np.float64).reshape(r1 - r0, W, 3)


def pixel_centre_rays(spec: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted normalized (x, y) (H, W) float64 of every distorted pixel centre (i + 0.5)."""
    v, u = np.mgrid[0:spec.height_px, 0:spec.width_px].astype(np.float64) + 0.5
    return lens.undistort((u - spec.cx_px) / spec.fx_px, (v - spec.cy_px) / spec.fx_px, spec.distortion)


def truth(scene, spec: CameraSpec, pose: CameraPose) -> tuple[np.ndarray, np.ndarray]:
    """(world position [m] (H, W, 3) float64, shape registry id (H, W) int64; 0 = nothing hit) at
    the distorted pixel centres."""
    mi = backend.mitsuba()
    dr = backend.drjit()
    x, y = pixel_centre_rays(spec)
    si = scene.ray_intersect(_world_rays(mi, pose, x.ravel(), y.ravel()))
    dr.eval(si.p, si.shape)
    hit = np.array(si.is_valid(), dtype=bool)
    pos = np.stack([np.array(si.p[i], dtype=np.float64) for i in range(3)], axis=-1)
    rid = np.array(dr.reinterpret_array(mi.UInt32, si.shape), dtype=np.int64)
    dr.sync_thread()
    pos[~hit] = 0.0
    rid[~hit] = 0
    shape = (spec.height_px, spec.width_px)
    return pos.reshape(*shape, 3), rid.reshape(shape)
