"""A path tracer for the hazy hall: :mod:`integrators`' DiffusePath inside a homogeneous medium.

The haze (``scenes.haze``) is one homogeneous medium hanging on the sensors: every ray runs in
it, and light decays by the analytic transmittance ``T(d) = exp(-σt d)``. Mitsuba's ``volpath``
samples one emitter uniformly at each vertex and finds the in-scattered glow of the lamps by
free-flight sampling alone, which rarely lands near a lamp. Along each ray segment (camera ray or
bounce, ending at the surface it hits, or at infinity), this integrator

* picks a lamp with probability proportional to what it could give the segment: its luminous
  intensity toward the segment's closest point, times the equiangular integral ``∫ dt / r²``
  of the segment against the lamp, times the transmittance to that point; mixed with a uniform
  share :data:`UNIFORM_LAMP_SHARE`, so every lamp keeps a probability > 0 (no bias where the
  weight is a poor guess, e.g. a spot cone that misses the closest point);
* estimates the single-scattered light of that lamp along the segment with two distance samples,
  an equiangular one toward the lamp's anchor (Kulla & Fajardo 2012, "Importance sampling
  techniques for path tracing in participating media") and the free-flight one
  (pdf ``σt exp(-σt t)``), combined by the balance heuristic (each sample's estimate is
  ``f(t) / (p_ea(t) + p_ff(t))``); each traces a shadow ray with the lamp's transmittance;
* at the surface the segment ends on, does DiffusePath's next-event estimation (lamp resampling
  by the unshadowed contribution, now including the transmittance to the lamp) weighted by the
  segment's transmittance ``T(t_s)``: an expected value, not a random survival;
* continues the path from the free-flight sample: a scattering event before the surface
  (throughput ``T σs / p_ff``, then a direction from the medium's own phase function, isotropic
  or Henyey-Greenstein) or, with probability ``T(t_s)``, the surface (cosine bounce).

Light reaches a vertex only by next-event estimation (emission is added only where the camera
sees an area lamp directly, times ``T``), so the estimator needs no MIS against phase or BSDF
sampling and is unbiased for every finite emitter and the sun. The sun: Mitsuba's direction
sample puts it at twice the scene's bounding-sphere radius (``ds.dist``, finite) and ``volpath``
attenuates it by ``exp(-σt ds.dist)``; so does this integrator, with free-flight distance samples
only (the sun has no anchor for equiangular sampling). A sky (``constant``, ``envmap``) in an
unbounded haze has no agreed value among Mitsuba's own integrators (see :func:`qualifies`): such a
scene stays with ``volpath``.

Path length follows ``volpath``'s ``max_depth``: a medium or surface vertex counts one, and the
vertex number ``k`` does next-event estimation iff ``k < max_depth`` (1 = unscattered light only).
Russian roulette from vertex :data:`RR_VERTEX` on: survive with ``q = min(max(β), 0.95)``
(q > 0 wherever β > 0) and divide β by ``q``; the expected throughput is unchanged, so the bias
is exactly zero. Vertices are unrolled (``max_depth`` <= :data:`MAX_DEPTH`).

Measured (paper-lab stereo view, 160x120 with exposures scaled by the pixel area, 20 m visibility,
one process; ``harness.benchmarks.render.haze_at_equal_noise``), time at equal render noise (the
adequacy ratio at its bound 1/3) against the clear view by DiffusePath: at max_depth 2 (single
scattering, the clear view's depth) HazePath 2.2x, volpath 1184x; at max_depth 8 (``add_haze``'s
default) HazePath 2460x, volpath 8967x. The multiply scattered light (the image's mean radiance
rises from 34 to 85 cd/m² between depth 2 and 8 at 80x60) carries nearly all the noise; three lamp
picks per segment, and MIS with directions sampled around the lamps, did not reduce it (tried).

:func:`qualifies` says whether a loaded scene fits (a ``volpath`` integrator, every BSDF
``diffuse``, one homogeneous medium on every sensor, no shape bounding a medium); otherwise
``integrators.for_scene`` leaves the scene to its own integrator.
"""
from __future__ import annotations

from harness.render import backend

#: Deepest path unrolled; ``scenes.haze.DEFAULT_MAX_DEPTH`` (8) fits.
MAX_DEPTH = 8
#: First vertex from which Russian roulette may end a path.
RR_VERTEX = 4
#: Lamps picked (shadow rays) at the first surface vertex, as in DiffusePath.
FIRST_SURFACE_PICKS = 2
#: Share of the lamp-pick probability spread uniformly over the lamps (keeps every p > 0).
UNIFORM_LAMP_SHARE = 0.1
#: Smallest distance [m] of a lamp's anchor from a ray line used by equiangular sampling.
_MIN_LINE_DISTANCE_M = 1e-4
#: Stand-in [m] for an endless segment's end where a finite number is needed (lamp weights).
_FAR_M = 1e6

_CLASSES: dict[str, type] = {}


def _equiangular(t0, D, t_end):
    """(θa, θb) of the segment [0, t_end] seen from a point at line distance D, foot at t0."""
    dr = backend.drjit()
    return dr.atan2(-t0, D), dr.atan2(t_end - t0, D)


def _haze_path_class():
    """The integrator class for the current Mitsuba variant.

    Longer than 80 lines for a reason: the class must be defined after the variant is set (its base
    class and types come from the variant's module), so its methods live inside this factory; each
    method is short."""
    mi = backend.mitsuba()
    dr = backend.drjit()
    variant = mi.variant()
    if variant in _CLASSES:
        return _CLASSES[variant]

    class HazePath(mi.SamplingIntegrator):
        def __init__(self, scene, max_depth: int, first_picks: int = FIRST_SURFACE_PICKS):
            super().__init__(mi.Properties())
            self.max_depth = int(max_depth)
            self.first_picks = int(first_picks)
            self.medium = scene.sensors()[0].get_medium()
            self.lamps = list(enumerate(scene.emitters()))
            self.delta = [mi.has_flag(em.flags(), mi.EmitterFlags.Delta) for _, em in self.lamps]
            self.infinite = [mi.has_flag(em.flags(), mi.EmitterFlags.Infinite) for _, em in self.lamps]
            # Equiangular anchors: any fixed point keeps the estimator unbiased; the lamp's centre
            # makes it efficient (lamps that move later only lose efficiency). Sun and sky have
            # none: only the free-flight sample sees them.
            self.anchors = [mi.ScalarPoint3f(0.0) if inf else em.bbox().center()
                            for (_, em), inf in zip(self.lamps, self.infinite)]
            if self.lamps:
                self.ptrs = dr.gather(mi.EmitterPtr, scene.emitters_dr(), mi.UInt32([i for i, _ in self.lamps]))
                self.anchor_arr = mi.Point3f(*[[float(a[k]) for a in self.anchors] for k in range(3)])
                self.infinite_arr = mi.Bool(self.infinite)

        # -- medium helpers -------------------------------------------------------------------
        def _mei(self, ray, t, active):
            mei = dr.zeros(mi.MediumInteraction3f)
            mei.t = t
            mei.p = ray(t)
            mei.wi = -ray.d
            mei.sh_frame = mi.Frame3f(mei.wi)
            mei.time = ray.time
            mei.wavelengths = ray.wavelengths
            mei.medium = mi.MediumPtr(self.medium)
            return mei

        def _lamp_pick(self, ray, t_s, sigma_t0, u, active):
            """Index (into self.lamps), probability, anchor and its line geometry of one pick."""
            t_end = dr.minimum(t_s, _FAR_M)
            weights = []
            for (_, em), c, inf in zip(self.lamps, self.anchors, self.infinite):
                t0 = dr.dot(mi.Point3f(c) - ray.o, ray.d)
                D = dr.maximum(dr.norm(ray(t0) - mi.Point3f(c)), _MIN_LINE_DISTANCE_M)
                ta, tb = _equiangular(t0, D, t_end)
                ref = dr.zeros(mi.Interaction3f)
                ref.p = ray(dr.clip(t0, 0.0, t_end))
                ref.time, ref.wavelengths = ray.time, ray.wavelengths
                if inf:  # irradiance times ∫ T dt over the segment, times the path to the sky
                    ref.p = ray.o
                    ds, w = em.sample_direction(ref, mi.Point2f(0.5), active)
                    weight = dr.maximum(mi.luminance(w), 0.0) * dr.exp(-sigma_t0 * ds.dist) \
                        * (1.0 - dr.exp(-sigma_t0 * t_end)) / sigma_t0
                else:
                    ds, w = em.sample_direction(ref, mi.Point2f(0.5), active)
                    weight = dr.maximum(mi.luminance(w), 0.0) * dr.square(ds.dist) * (tb - ta) / D \
                        * dr.exp(-sigma_t0 * (dr.clip(t0, 0.0, t_end) + D))
                weights.append(dr.select(ds.pdf > 0, weight, 0.0))
            total = sum(weights[1:], weights[0])
            n = len(weights)
            share = dr.select(total > 0, UNIFORM_LAMP_SHARE, 1.0)
            probs = [(1.0 - share) * dr.select(total > 0, w / total, 0.0) + share / n for w in weights]
            idx, p_idx, cum = mi.UInt32(n - 1), probs[-1], mi.Float(0.0)
            chosen = mi.Bool(False)
            for k, p in enumerate(probs[:-1]):
                cum += p
                take = ~chosen & (u < cum)
                idx = dr.select(take, k, idx)
                p_idx = dr.select(take, p, p_idx)
                chosen |= take
            return idx, p_idx

        def _medium_nee(self, scene, sampler, ray, t_s, t_ff, sigma_s, sigma_t, phase, ctx, active):
            """Single-scattered light of one picked lamp along the segment (equiangular + free flight)."""
            st0 = sigma_t[0]
            idx, p_lamp = self._lamp_pick(ray, t_s, st0, sampler.next_1d(active), active)
            em = dr.gather(mi.EmitterPtr, self.ptrs, idx, active)
            c = dr.gather(mi.Point3f, self.anchor_arr, idx, active)
            inf = dr.gather(mi.Bool, self.infinite_arr, idx, active)
            t0 = dr.dot(c - ray.o, ray.d)
            D = dr.maximum(dr.norm(ray(t0) - c), _MIN_LINE_DISTANCE_M)
            ta, tb = _equiangular(t0, D, t_s)
            t_ea = t0 + D * dr.tan(dr.lerp(ta, tb, sampler.next_1d(active)))
            t_ea = dr.clip(t_ea, 0.0, dr.minimum(t_s, _FAR_M))
            L = mi.Spectrum(0.0)
            for t, ok in ((t_ea, active & ~inf & (tb > ta)), (t_ff, active & (t_ff < t_s))):
                mei = self._mei(ray, t, ok)
                ds, w = em.sample_direction(mei, sampler.next_2d(ok), ok)
                ok &= ds.pdf > 0
                f_p, _ = phase.eval_pdf(ctx, mei, ds.d, ok)
                visible = ~scene.ray_test(mei.spawn_ray_to(ds.p), ok)
                p_ea = dr.select(inf, 0.0, D / ((tb - ta) * (dr.square(D) + dr.square(t - t0))))
                p_ff = st0 * dr.exp(-st0 * t)
                f = dr.exp(-sigma_t * (t + ds.dist)) * sigma_s * f_p * w
                L += dr.select(ok & visible, f / (p_lamp * (p_ea + p_ff)), 0.0)
            return L

        def _surface_nee(self, scene, sampler, si, ray, sigma_t, picks, act):
            """DiffusePath's lamp resampling at a surface, with the lamps' transmittance."""
            contrib, points, weights = [], [], []
            total = mi.Float(0.0)
            n = si.sh_frame.n
            for (_, em), delta in zip(self.lamps, self.delta):
                u2 = mi.Point2f(0.5) if delta else sampler.next_2d(act)
                ds, w = em.sample_direction(si, u2, act)
                cos_o = dr.dot(n, ds.d)
                c = w * dr.maximum(cos_o, 0.0) * dr.exp(-sigma_t * ds.dist)
                p = dr.select(act & (ds.pdf > 0) & (cos_o > 0), dr.maximum(mi.luminance(c), 0.0), 0.0)
                contrib.append(c)
                points.append(ds.p)
                weights.append(p)
                total += p
            L = mi.Spectrum(0.0)
            u0 = sampler.next_1d(act)
            for k in range(picks):
                target = (u0 + k) / picks * total
                cum, c_j, p_j, x_j = mi.Float(0.0), mi.Spectrum(0.0), mi.Float(1.0), mi.Point3f(0.0)
                chosen = mi.Bool(False)
                for c, x, p in zip(contrib, points, weights):
                    cum += p
                    take = ~chosen & (target < cum) & (p > 0)
                    c_j, p_j, x_j = dr.select(take, c, c_j), dr.select(take, p, p_j), dr.select(take, x, x_j)
                    chosen |= take
                chosen &= act
                visible = ~scene.ray_test(si.spawn_ray_to(x_j), chosen)
                L += dr.select(chosen & visible, c_j * (total / (picks * p_j)), 0.0)
            return L * dr.inv_pi

        def sample(self, scene, sampler, ray, medium=None, active=True):
            ray = mi.Ray3f(ray)
            phase = self.medium.phase_function()
            ctx = mi.PhaseFunctionContext(sampler)
            sigma_s, _, sigma_t = self.medium.get_scattering_coefficients(
                self._mei(ray, mi.Float(0.0), active), active)
            st0 = sigma_t[0]
            beta = mi.Spectrum(1.0)
            act = mi.Bool(active)
            L = mi.Spectrum(0.0)
            for vertex in range(1, self.max_depth + 1):
                si = scene.ray_intersect(ray, act)
                hit = act & si.is_valid()
                t_s = dr.select(hit, si.t, dr.inf)
                if vertex == 1:  # area lamps the camera sees, through the haze
                    Le = si.emitter(scene, hit).eval(si, hit)
                    L += dr.select(hit, dr.exp(-sigma_t * si.t) * Le, 0.0)
                if vertex == self.max_depth or not self.lamps:
                    break
                front = hit & (mi.Frame3f.cos_theta(si.wi) > 0)  # ``diffuse`` is black from behind
                albedo = si.bsdf(ray).eval_diffuse_reflectance(si, front)
                t_ff = -dr.log(1.0 - sampler.next_1d(act)) / st0
                L += beta * self._medium_nee(scene, sampler, ray, t_s, t_ff, sigma_s, sigma_t, phase, ctx, act)
                picks = self.first_picks if vertex == 1 else 1
                L += beta * dr.exp(-sigma_t * t_s) * albedo * \
                    self._surface_nee(scene, sampler, si, ray, sigma_t, picks, front)
                if vertex + 1 >= self.max_depth:
                    break
                in_medium = act & (t_ff < t_s)
                mei = self._mei(ray, t_ff, in_medium)
                wo_m, w_phase, _ = phase.sample(ctx, mei, sampler.next_1d(act), sampler.next_2d(act), in_medium)
                wo_s = si.sh_frame.to_world(mi.warp.square_to_cosine_hemisphere(sampler.next_2d(act)))
                ff_weight = dr.exp(-sigma_t * t_ff) * sigma_s / (st0 * dr.exp(-st0 * t_ff))
                beta *= dr.select(in_medium, ff_weight * w_phase, albedo)
                act &= in_medium | front
                ray = dr.select(in_medium, mei.spawn_ray(wo_m), si.spawn_ray(wo_s))
                if vertex + 1 >= RR_VERTEX:
                    q = dr.minimum(dr.max(beta), 0.95)
                    act &= sampler.next_1d(act) < q
                    beta /= dr.select(act, q, 1.0)
            return L, active, []

        def aov_names(self):
            return []

        def to_string(self):
            return f"HazePath[max_depth={self.max_depth}, first_picks={self.first_picks}]"

    _CLASSES[variant] = HazePath
    return HazePath


def qualifies(scene, integrator_dict: dict) -> str | None:
    """Why ``scene`` cannot use :class:`HazePath` (None: it can)."""
    mi = backend.mitsuba()
    keys = set(integrator_dict) - {"type", "max_depth", "rr_depth"}
    if integrator_dict.get("type") != "volpath" or keys:
        return f"integrator {integrator_dict.get('type')!r} with {sorted(keys)} is not a plain volpath"
    depth = int(integrator_dict.get("max_depth", -1))
    if not 1 <= depth <= MAX_DEPTH:
        return f"max_depth {depth} is outside 1..{MAX_DEPTH}"
    for shape in scene.shapes():
        if not str(shape.bsdf()).startswith("SmoothDiffuse"):
            return f"shape {shape.id()!r} has a non-diffuse BSDF"
        if shape.interior_medium() is not None or shape.exterior_medium() is not None:
            return f"shape {shape.id()!r} bounds a medium"
    media = [s.get_medium() for s in scene.sensors()]
    if not media or any(m is None for m in media):
        return "a sensor is not in a medium"
    if any(m is not media[0] for m in media[1:]):
        return "the sensors sit in different media"
    for em in scene.emitters():
        if mi.has_flag(em.flags(), mi.EmitterFlags.Infinite) and not mi.has_flag(em.flags(), mi.EmitterFlags.Delta):
            # A sky "at twice the bounding-sphere radius" inside an endless haze is no defined
            # radiance: on one scene volpath gave 0.0042, prbvolpath 0.077 and volpath without
            # emitter sampling 0.0007. With no reference to agree with, volpath keeps it.
            return f"emitter {em.class_name()} is a sky inside an unbounded haze"
    if not media[0].is_homogeneous():
        return f"the medium {media[0].class_name()} is not homogeneous"
    return None


def for_scene(scene, integrator_dict: dict):
    """:class:`HazePath` for a qualifying scene, else None."""
    if qualifies(scene, integrator_dict) is not None:
        return None
    return _haze_path_class()(scene, int(integrator_dict["max_depth"]))
