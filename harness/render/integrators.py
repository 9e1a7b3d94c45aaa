"""A path tracer for the clear-air hall: Lambertian surfaces, lamps chosen by resampling.

Mitsuba's ``path`` integrator is general: at every vertex it samples one emitter uniformly, traces
a BSDF ray to weigh emitter hits by MIS, and runs its vertices in a loop with Russian roulette.
The hall needs less. Every surface is ``diffuse`` and the lamps are few, so at each vertex this
integrator

* estimates the lamps' direct light by resampling them (:func:`harness.render.lamp_sampling.resample_lamps`:
  every emitter's own direction sample evaluated without tracing, the unshadowed contribution's
  luminance as the resampling target, ``K`` picks by systematic resampling, one shadow ray each;
  each pick's estimate ``f_j V_j * sum(w) / (K w_j)`` is an unbiased estimate of the sum over all
  lamps of ``f_i V_i``);
* continues by cosine sampling (the exact importance of a Lambertian BSDF; throughput x albedo).

Light reaches a vertex only by next-event estimation; emission found by a bounce ray is not
added again (it was counted by the estimate at the vertex before), so no MIS is needed and the
estimator is unbiased for any emitter type. What it changes against ``path`` is the noise and
the cost: uniform emitter selection leaves "which lamp" noise on every pixel lit by several lamps;
here a pixel's lamps are weighted by what they give it, and only visibility remains random.
The vertices are unrolled (``max_depth`` <= :data:`MAX_DEPTH`), so the kernel has no loop.

:func:`for_scene` decides whether a loaded scene qualifies (a plain ``path`` integrator, every
BSDF ``diffuse``, no medium); a hazy scene may qualify for :mod:`harness.render.volumetric`'s
HazePath; otherwise the scene's own integrator renders it.
"""
from __future__ import annotations

from harness.render import backend, lamp_sampling, volumetric

#: Deepest path this integrator unrolls (3 = one bounce of indirect light); deeper uses ``path``.
MAX_DEPTH = 4

#: Lamps picked (shadow rays traced) at the first vertex; deeper vertices pick one. Measured on the
#: paper-lab stereo view at 64 spp: 1 pick leaves render noise at 0.44 of the camera's temporal
#: noise, 2 picks 0.27, every lamp (6 shadow rays) 0.06 at 1.5x the time of 2 picks.
FIRST_VERTEX_PICKS = 2

_CLASSES: dict[str, type] = {}


def _diffuse_path_class():
    """The integrator class for the current Mitsuba variant (it subclasses the variant's type)."""
    mi = backend.mitsuba()
    dr = backend.drjit()
    variant = mi.variant()
    if variant in _CLASSES:
        return _CLASSES[variant]

    class DiffusePath(mi.SamplingIntegrator):
        def __init__(self, scene, max_depth: int, first_picks: int = FIRST_VERTEX_PICKS):
            super().__init__(mi.Properties())
            self.max_depth = int(max_depth)
            self.first_picks = int(first_picks)
            self.delta = [mi.has_flag(em.flags(), mi.EmitterFlags.Delta) for em in scene.emitters()]

        def sample(self, scene, sampler, ray, medium=None, active=True):
            emitters = scene.emitters()
            si = scene.ray_intersect(ray, active)
            hit = si.is_valid()
            # Emitters seen directly: area lamps, and the sky where the ray leaves the hall.
            L = dr.select(hit, si.emitter(scene, active & hit).eval(si, active & hit), 0.0)
            env = scene.environment()
            if env is not None:
                L += dr.select(hit, 0.0, env.eval(si, active & ~hit))
            beta = mi.Spectrum(1.0)
            act = active & hit
            for depth in range(1, self.max_depth):
                act &= mi.Frame3f.cos_theta(si.wi) > 0  # ``diffuse`` is black from behind
                albedo = si.bsdf(ray).eval_diffuse_reflectance(si, act)
                picks = self.first_picks if depth == 1 else 1
                for pick in lamp_sampling.resample_lamps(scene, sampler, si, emitters, self.delta, picks, act):
                    L += beta * albedo * dr.inv_pi * pick.estimate
                if depth + 1 >= self.max_depth:
                    break
                wo = si.sh_frame.to_world(mi.warp.square_to_cosine_hemisphere(sampler.next_2d(act)))
                beta *= albedo  # cosine sampling of a Lambertian BSDF: weight = albedo
                ray = si.spawn_ray(wo)
                si = scene.ray_intersect(ray, act)
                act &= si.is_valid()
            return L, active, []

        def aov_names(self):
            return []

        def to_string(self):
            return f"DiffusePath[max_depth={self.max_depth}, first_picks={self.first_picks}]"

    _CLASSES[variant] = DiffusePath
    return DiffusePath


def qualifies(scene, integrator_dict: dict) -> str | None:
    """Why ``scene`` cannot use :class:`DiffusePath` (None: it can)."""
    keys = set(integrator_dict) - {"type", "max_depth", "rr_depth"}
    if integrator_dict.get("type") != "path" or keys:
        return f"integrator {integrator_dict.get('type')!r} with {sorted(keys)} is not a plain path tracer"
    depth = int(integrator_dict.get("max_depth", -1))
    if not 1 <= depth <= MAX_DEPTH:
        return f"max_depth {depth} is outside 1..{MAX_DEPTH}"
    for shape in scene.shapes():
        if not str(shape.bsdf()).startswith("SmoothDiffuse"):
            return f"shape {shape.id()!r} has a non-diffuse BSDF"
        if shape.interior_medium() is not None or shape.exterior_medium() is not None:
            return f"shape {shape.id()!r} bounds a medium"
    for sensor in scene.sensors():
        if sensor.get_medium() is not None:
            return "a sensor sits in a medium"
    return None


def for_scene(scene, integrator_dict: dict):
    """:class:`DiffusePath` for a qualifying clear scene, :class:`harness.render.volumetric.HazePath`
    for a qualifying hazy one, else None (render with the scene's own)."""
    if qualifies(scene, integrator_dict) is None:
        return _diffuse_path_class()(scene, int(integrator_dict["max_depth"]))
    return volumetric.for_scene(scene, integrator_dict)
