"""Next-event estimation at a Lambertian surface vertex by lamp resampling, shared by the hall's
integrators (:mod:`harness.render.integrators`' DiffusePath, :mod:`harness.render.volumetric`'s
HazePath).

Every emitter's own direction sample (``Emitter.sample_direction``: exact for point, spot and
directional lamps, one shape or sphere sample for area lamps and the sun) is evaluated without
tracing; the unshadowed contribution's luminance (times an optional attenuation, the haze's
transmittance to the lamp) is the target of resampled importance sampling (Talbot, Cline & Egbert
2005, "Importance resampling for global illumination"). ``picks`` of them are drawn by systematic
resampling (one uniform number, ``picks`` evenly spaced points on the candidates' cumulative
weight), and one shadow ray is traced per pick. Each pick's estimate ``c_j sum(w) / (picks w_j)``
is an unbiased estimate of the sum over all lamps of ``c_i V_i`` (``c``: the lamp's radiance sample
times the cosine at the surface times the attenuation; ``V``: visibility), for any positive
target: the picks only decide where the shadow rays go.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

from harness.render import backend


class LampPick(NamedTuple):
    """One resampled lamp: ``estimate`` (its share of ``sum c_i V_i``, zero where not ``visible``),
    ``visible`` (picked and its shadow ray clear), ``direction`` and ``distance_m`` to its sample."""
    estimate: object
    visible: object
    direction: object
    distance_m: object


def resample_lamps(scene, sampler, si, emitters, delta, picks: int, active,
                   attenuation: Callable | None = None) -> list[LampPick]:
    """The ``picks`` resampled lamps at the surface interaction ``si`` (module docstring).

    ``emitters`` and ``delta`` (whether each is a delta lamp, whose sample spends no sampler
    dimension) are parallel lists; ``attenuation(distance_m)`` multiplies each lamp's contribution
    (its target and its estimate) before resampling. Sampler dimensions: one 2D number per
    non-delta lamp, then one 1D number; the BSDF (``albedo / π``) is the caller's."""
    mi = backend.mitsuba()
    dr = backend.drjit()
    n = si.sh_frame.n
    cand, total = [], mi.Float(0.0)
    for em, is_delta in zip(emitters, delta):
        u2 = mi.Point2f(0.5) if is_delta else sampler.next_2d(active)
        ds, w = em.sample_direction(si, u2, active)
        cos_o = dr.dot(n, ds.d)
        c = w * dr.maximum(cos_o, 0.0)
        if attenuation is not None:
            c = c * attenuation(ds.dist)
        p = dr.select(active & (ds.pdf > 0) & (cos_o > 0), dr.maximum(mi.luminance(c), 0.0), 0.0)
        cand.append((c, ds.p, ds.d, ds.dist, p))
        total += p
    out = []
    u0 = sampler.next_1d(active)
    for k in range(picks):
        target = (u0 + k) / picks * total
        cum, chosen = mi.Float(0.0), mi.Bool(False)
        c_j, x_j, d_j, dist_j, p_j = mi.Spectrum(0.0), mi.Point3f(0.0), mi.Vector3f(0.0), mi.Float(0.0), mi.Float(1.0)
        for c, x, d, dist, p in cand:
            cum += p
            take = ~chosen & (target < cum) & (p > 0)
            c_j, x_j, d_j = dr.select(take, c, c_j), dr.select(take, x, x_j), dr.select(take, d, d_j)
            dist_j, p_j = dr.select(take, dist, dist_j), dr.select(take, p, p_j)
            chosen |= take
        chosen &= active
        visible = chosen & ~scene.ray_test(si.spawn_ray_to(x_j), chosen)
        out.append(LampPick(dr.select(visible, c_j * (total / (picks * p_j)), 0.0), visible, d_j, dist_j))
    return out
