"""A path tracer for the hazy hall: :mod:`integrators`' DiffusePath inside the haze.

The haze (``scenes.haze``) is one medium hanging on the sensors: every ray runs in it. In a
homogeneous haze light decays by the analytic transmittance ``T(d) = exp(-σt d)``; in a grid (dust
plumes, ``scenes.plume``) ``T`` is estimated without bias by ratio tracking and free-flight
distances are drawn by delta tracking (tentative collisions at the grid's majorant rate; Novák et
al. 2014, "Residual ratio tracking for estimating attenuation in participating media"); the grid
ends at its box, as in Mitsuba. Mitsuba's ``volpath`` samples one emitter uniformly at each vertex
and finds the in-scattered glow of the lamps by free-flight sampling alone, which rarely lands near
a lamp. Along each ray segment (camera ray or bounce, ending at the surface it hits, or at
infinity), this integrator

* tabulates, per lamp, the in-scattered light along the segment at the centres of
  :data:`ANGLE_BINS` bins of the equiangular angle (lamp intensity toward the point, phase
  function, transmittances; no visibility): their sum is the lamp's pick weight, mixed with a
  uniform share :data:`UNIFORM_LAMP_SHARE` so every lamp keeps a probability > 0; the bins, mixed
  with :data:`UNIFORM_BIN_SHARE`, are a piecewise-constant density in angle. (A weight from the
  segment's closest point alone missed a spot's cone where the segment passes the lamp sideways:
  such lamps got p = 0.017 for light they did give, the fireflies that carried 94 % of the
  multiply scattered light's variance.)
* estimates the single-scattered light of that lamp along the segment with two distance samples,
  the tabulated equiangular one (Kulla & Fajardo 2012, "Importance sampling techniques for path
  tracing in participating media") and the free-flight one (density ``σt(t) T(t)``), combined by
  the balance heuristic; each traces a shadow ray with the lamp's transmittance. In a grid the
  free flight's density is not known in closed form: it cancels its own ``T`` exactly, and the
  MIS weights use ``σt(t) exp(-σ̂ t)`` for it (:meth:`HazePath._sigma_hat`; weights summing to
  one keep it unbiased);
* at the surface the segment ends on, does DiffusePath's next-event estimation (lamp resampling
  by the unshadowed contribution, including the transmittance to the lamp) weighted by the
  segment's transmittance ``T(t_s)`` (homogeneous: its expected value; grid: the free flight's
  survival to the surface, 0 or 1);
* continues the path from the free-flight sample: a scattering event before the surface
  (throughput ``σs / σt``, then a direction from the medium's own phase function, isotropic or
  Henyey-Greenstein) or, with probability ``T(t_s)``, the surface (cosine bounce).

Light reaches a vertex only by next-event estimation (emission is added only where the camera
sees an area lamp directly, times ``T``), so the estimator needs no MIS against phase or BSDF
sampling and is unbiased for every finite emitter and the sun. The sun: Mitsuba's direction
sample puts it at twice the scene's bounding-sphere radius (``ds.dist``, finite) and ``volpath``
attenuates it by ``T`` over that distance; so does this integrator, with free-flight distance
samples only (the sun has no anchor for equiangular sampling). A sky (``constant``, ``envmap``) in
an unbounded haze has no agreed value among Mitsuba's own integrators (see :func:`qualifies`):
such a scene stays with ``volpath``.

Path length follows ``volpath``'s ``max_depth``: a medium or surface vertex counts one, and the
vertex number ``k`` does next-event estimation iff ``k < max_depth`` (1 = unscattered light only).
Russian roulette from vertex :data:`RR_VERTEX` on: survive with ``q = min(max(β), 0.95)``
(q > 0 wherever β > 0) and divide β by ``q``; the expected throughput is unchanged, so the bias
is exactly zero. From vertex 4 it added 57 % to the variance at max_depth 8 (adequacy ratio 10.2
without, 12.8 at 16 spp, 80x60) for 26 % less CPU time; from vertex 6 the ratio is 11.0 and the
equal-noise cost 0.84x vertex 4's (bench pricing, 160x120, one run: 2470x the clear view against
2900x by wall time, 3000x against 3550x by CPU time). The camera's vertex is unrolled, the others
run in one symbolic loop (unrolled, a depth-8 kernel took 60 s to compile in a homogeneous haze,
280 s in a grid); ``max_depth`` <= :data:`MAX_DEPTH`.

Measured (paper-lab stereo view, exposures scaled by the pixel area, max_depth 8, one process, load
2-3 on 2 cores). At equal render noise (``harness.benchmarks.render.haze_at_equal_noise``, 160x120,
20 m; Russian roulette from vertex 4): HazePath 2320x the clear view's time, volpath 17100x (before
the per-lamp table: 2460x and 8970x in another run); at max_depth 2 (single scattering) HazePath
meets the bound at 2.2x. Where the variance is (80x60, per-vertex contributions as differences of
same-seed renders at max_depth k and k+1): vertex 1 (single scattering + direct light) is 0.27 of
the image's median per-pixel noise at 16 spp; vertex 2 alone 2.6, and the deeper ones add 1.6, 1.2,
0.9, ...: the multiply scattered light's direction integral (which lamp cones a phase-sampled
segment crosses) is the noise, with a per-sample relative deviation about 1 in the body of its
distribution. The fireflies were the closest-point lamp pick (top 0.1 % of samples: 94 % of vertex
2's variance); the table cut vertex 2's per-sample deviation from 95 to 39 and the mean per-pixel
variance at max_depth 8 from 2518 to 310, but the median per-pixel deviation only from 7.3 to 6.7
(the adequacy ratio is a median: 13.0 -> 12.7 at 16 spp); each frame costs 1.4x. At the sweeps'
fixed 16 spp (160x120, 30 m) a frame costs 10.0x the clear one, volpath's 11.6x. Capping the
surface bounces at the clear view's one leaves the median deviation at 4.4 of 6.1 (tried).

Which term it is (80x60, 16 spp, green channel, per-pixel variance from seeds 1 and 2): at max_depth
2 / 3 / 8 the image mean is 15.0 / 24.9 / 36.7 and the mean per-pixel variance 0.48 / 48 / 149, so
vertices >= 2 carry 59 % of the light and over 99 % of the variance. By where the light's last
scattering is (the other estimate removed): in the medium 14.4 of the 36.7 with variance 170
(median |a - b| 4.5); at a surface 22.4 with variance 7.3 (median 2.3). At max_depth 2 the medium's
single scattering is 1.1 of 15.0 (variance 0.004). No lamp dominates: each lit alone gives 3.5-9.7
of the mean and variance 9-53. So the term is the next segment's in-scattered light at vertices
>= 2, and it is the segment's own randomness: repeating its lamp pick and distance samples 4 times
(depth 3) left its variance at 50 against 40, and 16 angle bins at 44. Tried and rejected, all
unbiased (the z-test at depth 3 passed): directions drawn toward a lamp (θ uniform in a 0.5 rad
cone, mixed 50 % or 25 % with the phase / cosine lobe) cut the mean variance 48 -> 14 at depth 3
but raised the median, 1433x -> 1902x / 1587x the clear view at equal noise; the point and spot
lamps' light at vertices >= 2 estimated from the lamp's side (a ray from the lamp, the scattering
point on it by equiangular sampling toward the vertex, the vertex's first 1 m left to the segment)
raised the depth-8 median 5.5 -> 6.2 and the variance 149 -> 231; one angle bin at vertices >= 2
saved 10 % of the time and brought the fireflies back (variance 2122); one distance sample
(equiangular alone) at vertices >= 2 saved no time.

:func:`qualifies` says whether a loaded scene fits (a ``volpath`` integrator, every BSDF
``diffuse``, one homogeneous or grey grid medium on every sensor, no shape bounding a medium);
otherwise ``integrators.for_scene`` leaves the scene to its own integrator.
"""
from __future__ import annotations

from harness.render import backend, lamp_sampling

#: Deepest path unrolled; ``scenes.haze.DEFAULT_MAX_DEPTH`` (8) fits.
MAX_DEPTH = 8
#: First vertex from which Russian roulette may end a path.
RR_VERTEX = 6
#: Lamps picked (shadow rays) at the first surface vertex, as in DiffusePath.
FIRST_SURFACE_PICKS = 2
#: Share of the lamp-pick probability spread uniformly over the lamps (keeps every p > 0).
UNIFORM_LAMP_SHARE = 0.1
#: Angular bins per lamp of the distance sampler along a segment (tabulated equiangular sampling).
ANGLE_BINS = 4
#: Share of a lamp's bin probability spread uniformly over its bins (keeps every p > 0).
UNIFORM_BIN_SHARE = 0.2
#: Points, span [m] and majorant share of the free-flight rate on a segment through a grid medium.
SIGMA_HAT_POINTS = 4
SIGMA_HAT_SPAN_M = 10.0
SIGMA_HAT_FLOOR = 0.05
#: Smallest distance [m] of a lamp's anchor from a ray line used by equiangular sampling.
_MIN_LINE_DISTANCE_M = 1e-4
#: Stand-in [m] for an endless segment's end where a finite number is needed (lamp weights).
_FAR_M = 1e6

_CLASSES: dict[str, type] = {}


def _equiangular(t0, D, t_end):
    """(θa, θb) of the segment [0, t_end] seen from a point at line distance D, foot at t0."""
    dr = backend.drjit()
    return dr.atan2(-t0, D), dr.atan2(t_end - t0, D)


def _any(masks):
    """Lane-wise OR of several masks."""
    out = masks[0]
    for m in masks[1:]:
        out = out | m
    return out


def _select_row(take, a, b):
    """``a`` where ``take``, else ``b``, for two :meth:`HazePath._segment_table` rows."""
    dr = backend.drjit()
    return tuple([dr.select(take, x, y) for x, y in zip(xa, xb)] if isinstance(xa, list)
                 else dr.select(take, xa, xb) for xa, xb in zip(a, b))


def _sample_bins(bins, ta, tb, u):
    """An angle in [θa, θb] from the piecewise-constant density with bin probabilities ``bins``."""
    dr = backend.drjit()
    n = len(bins)
    index, start, width, cum, chosen = 0.0 * u + (n - 1), 0.0 * u, bins[-1], 0.0 * u, u < 0.0
    for i, p in enumerate(bins[:-1]):
        take = ~chosen & (u < cum + p)
        index, start, width = dr.select(take, i, index), dr.select(take, cum, start), dr.select(take, p, width)
        chosen |= take
        cum = cum + p
    start = dr.select(chosen, start, cum)
    return dr.lerp(ta, tb, (index + dr.clip((u - start) / width, 0.0, 1.0)) / n)


def _bins_pdf(bins, ta, tb, theta):
    """Density in θ of :func:`_sample_bins` at ``theta`` (in [θa, θb])."""
    dr = backend.drjit()
    k = dr.clip((theta - ta) / (tb - ta) * len(bins), 0.0, len(bins) - 0.5)
    p = bins[0]
    for i, b in enumerate(bins[1:], start=1):
        p = dr.select(k >= i, b, p)
    return p * len(bins) / (tb - ta)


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
            self.homogeneous = bool(self.medium.is_homogeneous())
            # Ratio tracking's majorant: Mitsuba's grid medium has one for the whole grid.
            self.majorant = None if self.homogeneous else \
                float(self.medium.get_majorant(dr.zeros(mi.MediumInteraction3f))[0][0])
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

        def _coefficients(self, p, active, in_box=False):
            """(σs, σt) at the points ``p`` (``in_box``: known to lie inside a grid's box)."""
            mei = dr.zeros(mi.MediumInteraction3f)
            mei.p = p
            mei.medium = mi.MediumPtr(self.medium)
            sigma_s, _, sigma_t = self.medium.get_scattering_coefficients(mei, active)
            if not (self.homogeneous or in_box):  # a grid clamps at its edges; Mitsuba's haze ends at its box
                box, t_in, t_out = self.medium.intersect_aabb(mi.Ray3f(p, mi.Vector3f(0.0, 0.0, 1.0)))
                inside = box & (t_in <= 0.0) & (t_out >= 0.0)
                sigma_s, sigma_t = dr.select(inside, sigma_s, 0.0), dr.select(inside, sigma_t, 0.0)
            return sigma_s, sigma_t

        def _transmittances(self, sampler, legs, coeffs):
            """Transmittance along each leg ``(ray, dist, active)`` over [0, dist]: ``exp(-σt dist)``
            in a homogeneous haze; in a grid an unbiased ratio-tracking estimate inside its box
            (tentative collisions at the majorant's rate, each multiplying by ``1 - σt/σ̄``; grey:
            channel 0), all legs in one loop (one loop per leg made a depth-8 kernel's compile
            several times longer)."""
            if self.homogeneous:
                return [dr.exp(-coeffs[1] * dist) for _, dist, _ in legs]
            maj, state, ends = self.majorant, [sampler], []
            for ray, dist, active in legs:
                inside, t_in, t_out = self.medium.intersect_aabb(ray)
                ends.append(dr.minimum(dist, t_out))
                state += [dr.maximum(t_in, 0.0), mi.Float(1.0), active & inside & (ends[-1] > 0)]

            def cond(sampler, *legs_state):
                return _any(legs_state[2::3])

            def body(sampler, *legs_state):
                out = [sampler]
                for (ray, _, _), end, (t, tr, act) in zip(legs, ends, zip(*[iter(legs_state)] * 3)):
                    t = t - dr.log(1.0 - sampler.next_1d(act)) / maj
                    act = act & (t < end)
                    _, sigma_t = self._coefficients(ray(t), act, in_box=True)
                    tr = dr.select(act, tr * (1.0 - sigma_t[0] / maj), tr)
                    out += [t, tr, act & (tr > 0)]
                return tuple(out)
            final = dr.while_loop(state=tuple(state), cond=cond, body=body)
            return [mi.Spectrum(tr) for tr in final[2::3]]

        def _attenuated(self, sampler, terms, coeffs):
            """The sum of the terms' values, each times the transmittance along each of its legs."""
            trs = iter(self._transmittances(sampler, [leg for _, legs in terms for leg in legs], coeffs))
            L = mi.Spectrum(0.0)
            for value, legs in terms:
                for _ in legs:
                    value = value * next(trs)
                L += value
            return L

        def _free_flight(self, sampler, ray, t_s, coeffs, active):
            """A distance with density ``σt(t) T(t)`` before the surface at ``t_s`` (inf: none):
            exponential in a homogeneous haze, delta tracking at the majorant's rate in a grid."""
            if self.homogeneous:
                return -dr.log(1.0 - sampler.next_1d(active)) / coeffs[1][0]
            inside, t_in, t_out = self.medium.intersect_aabb(ray)
            t_end = dr.minimum(t_s, t_out)
            maj = self.majorant

            def body(t, done, act, sampler):
                t = t - dr.log(1.0 - sampler.next_1d(act)) / maj
                act = act & (t < t_end)
                _, sigma_t = self._coefficients(ray(t), act, in_box=True)
                real = act & (sampler.next_1d(act) * maj < sigma_t[0])
                return t, done | real, act & ~real, sampler
            state = (dr.maximum(t_in, 0.0), mi.Bool(False), active & inside & (t_end > 0), sampler)
            t, done, _, _ = dr.while_loop(state=state, cond=lambda t, done, act, s: act, body=body)
            return dr.select(done, t, dr.inf)

        def _sigma_hat(self, ray, t_s, coeffs, active):
            """Rate [1/m] of the exponential that stands in for the free flight's density where it
            is not known in closed form (a grid: MIS weights and lamp picks only, so any positive
            rate fixed before sampling keeps the estimator unbiased): σt in a homogeneous haze; in a
            grid, the mean σt at :data:`SIGMA_HAT_POINTS` points over the segment's first
            :data:`SIGMA_HAT_SPAN_M`, at least :data:`SIGMA_HAT_FLOOR` of the majorant."""
            if self.homogeneous:
                return coeffs[1][0]
            span = dr.minimum(t_s, SIGMA_HAT_SPAN_M)
            total = mi.Float(0.0)
            for i in range(SIGMA_HAT_POINTS):
                total += self._coefficients(ray(span * (i + 0.5) / SIGMA_HAT_POINTS), active)[1][0]
            return dr.maximum(total / SIGMA_HAT_POINTS, SIGMA_HAT_FLOOR * self.majorant)

        def _segment_table(self, ray, t_s, sigma_t0, phase, ctx, active):
            """Per lamp: its line geometry (t0, D, θa, θb), angular-bin probabilities and pick weight.

            A finite lamp's in-scattered light along the segment is ``(1/D) ∫ g(θ) dθ`` over the
            equiangular angle θ, with ``g = T(t) f_p I(ω) T(r) r²/r²`` (the ``1/r²`` cancels against
            ``dt/dθ``); ``g`` is evaluated at the centres of :data:`ANGLE_BINS` bins (lamp sample,
            phase function, both transmittances; no visibility). Its mean times ``(θb - θa)/D`` is
            the lamp's pick weight; the bins' shares (mixed with :data:`UNIFORM_BIN_SHARE`) are the
            distance sampler's piecewise-constant density in θ. A sky or sun: irradiance times
            ``∫ T dt`` over the segment, times the path to the sky; no bins."""
            t_end = dr.minimum(t_s, _FAR_M)
            rows = []
            for (_, em), c, inf in zip(self.lamps, self.anchors, self.infinite):
                c = mi.Point3f(c)
                t0 = dr.dot(c - ray.o, ray.d)
                D = dr.maximum(dr.norm(ray(t0) - c), _MIN_LINE_DISTANCE_M)
                ta, tb = _equiangular(t0, D, t_end)
                if inf:
                    ds, w = em.sample_direction(self._mei(ray, mi.Float(0.0), active), mi.Point2f(0.5), active)
                    weight = dr.select(ds.pdf > 0, dr.maximum(mi.luminance(w), 0.0), 0.0) \
                        * dr.exp(-sigma_t0 * ds.dist) * (1.0 - dr.exp(-sigma_t0 * t_end)) / sigma_t0
                    rows.append((t0, D, ta, tb, [mi.Float(1.0)] * ANGLE_BINS, weight))
                    continue
                g = []
                for i in range(ANGLE_BINS):
                    t = dr.clip(t0 + D * dr.tan(dr.lerp(ta, tb, (i + 0.5) / ANGLE_BINS)), 0.0, t_end)
                    mei = self._mei(ray, t, active)
                    ds, w = em.sample_direction(mei, mi.Point2f(0.5), active)
                    _, f_p = phase.eval_pdf(ctx, mei, ds.d, active)  # its pdf: a Float, ∝ its value
                    gi = dr.maximum(mi.luminance(w), 0.0) * f_p * dr.exp(-sigma_t0 * (t + ds.dist)) \
                        * dr.squared_norm(mei.p - c)
                    g.append(dr.select(ds.pdf > 0, gi, 0.0))
                total = sum(g[1:], g[0])
                share = dr.select(total > 0, UNIFORM_BIN_SHARE, 1.0)
                bins = [(1.0 - share) * dr.select(total > 0, gi / total, 0.0) + share / ANGLE_BINS for gi in g]
                rows.append((t0, D, ta, tb, bins, (tb - ta) / D * total / ANGLE_BINS))
            return rows

        def _lamp_pick(self, rows, u):
            """One lamp by its pick weight (mixed with :data:`UNIFORM_LAMP_SHARE`): (index, its
            probability, its table row)."""
            weights = [row[-1] for row in rows]
            total = sum(weights[1:], weights[0])
            n = len(weights)
            share = dr.select(total > 0, UNIFORM_LAMP_SHARE, 1.0)
            probs = [(1.0 - share) * dr.select(total > 0, w / total, 0.0) + share / n for w in weights]
            idx, p_idx, row = mi.UInt32(n - 1), probs[-1], rows[-1]
            cum, chosen = mi.Float(0.0), mi.Bool(False)
            for k, p in enumerate(probs[:-1]):
                cum += p
                take = ~chosen & (u < cum)
                idx, p_idx = dr.select(take, k, idx), dr.select(take, p, p_idx)
                row = _select_row(take, rows[k], row)
                chosen |= take
            return idx, p_idx, row

        def _medium_nee(self, scene, sampler, ray, t_s, t_ff, sig_hat, coeffs, phase, ctx, active):
            """Single-scattered light of one picked lamp along the segment: a tabulated equiangular
            sample and the free-flight one (``t_ff``), balance heuristic; as terms ``(value, legs)``
            whose light is ``value`` times the transmittance along each leg. The free flight's density
            ``σt T`` cancels its own transmittance exactly; in a grid its weight uses
            ``σt(t) exp(-sig_hat t)`` in place of ``T`` (the same function at both samples)."""
            rows = self._segment_table(ray, t_s, sig_hat, phase, ctx, active)
            idx, p_lamp, (t0, D, ta, tb, bins, _) = self._lamp_pick(rows, sampler.next_1d(active))
            em = dr.gather(mi.EmitterPtr, self.ptrs, idx, active)
            inf = dr.gather(mi.Bool, self.infinite_arr, idx, active)
            t_ea = _sample_bins(bins, ta, tb, sampler.next_1d(active))
            t_ea = dr.clip(t0 + D * dr.tan(t_ea), 0.0, dr.minimum(t_s, _FAR_M))
            terms = []
            for t, ok, is_ff in ((t_ea, active & ~inf & (tb > ta), False), (t_ff, active & (t_ff < t_s), True)):
                mei = self._mei(ray, t, ok)
                ds, w = em.sample_direction(mei, sampler.next_2d(ok), ok)
                ok &= ds.pdf > 0
                f_p, _ = phase.eval_pdf(ctx, mei, ds.d, ok)
                ok &= ~scene.ray_test(mei.spawn_ray_to(ds.p), ok)
                sigma_s, sigma_t = coeffs if self.homogeneous else self._coefficients(mei.p, ok)
                p_ff = sigma_t[0] * dr.exp(-sig_hat * t)
                p_ea = dr.select(inf | ~(tb > ta), 0.0, _bins_pdf(bins, ta, tb, dr.atan2(t - t0, D))
                                 * D / (dr.square(D) + dr.square(t - t0)))
                legs = [(mi.Ray3f(mei.p, ds.d), ds.dist, ok)]
                if is_ff:
                    lead = dr.select(sigma_t[0] > 0, p_ff / sigma_t[0], 0.0)
                else:
                    lead, legs = mi.Float(1.0), legs + [(ray, t, ok)]
                terms.append((dr.select(ok, lead * sigma_s * f_p * w / (p_lamp * (p_ea + p_ff)), 0.0), legs))
            return terms

        def _surface_nee(self, scene, sampler, si, sig_hat, coeffs, picks, act):
            """DiffusePath's lamp resampling at a surface (:func:`lamp_sampling.resample_lamps`),
            with the lamps' transmittance (in a grid: resampled with ``exp(-sig_hat d)``, then that
            replaced by a ratio-tracking estimate); as :meth:`_medium_nee`'s terms."""
            rate = coeffs[1] if self.homogeneous else sig_hat
            picked = lamp_sampling.resample_lamps(scene, sampler, si, [em for _, em in self.lamps], self.delta,
                                                  picks, act, attenuation=lambda dist: dr.exp(-rate * dist))
            terms = []
            for pick in picked:
                value, legs = pick.estimate * dr.inv_pi, []
                if not self.homogeneous:
                    value = value / dr.exp(-sig_hat * pick.distance_m)
                    legs = [(mi.Ray3f(si.p, pick.direction), pick.distance_m, pick.visible)]
                terms.append((value, legs))
            return terms

        def sample(self, scene, sampler, ray, medium=None, active=True):
            ctx = mi.PhaseFunctionContext(sampler)
            coeffs = self._coefficients(ray.o, active)  # the haze's (σs, σt) where it is homogeneous
            L, ray, beta, act = self._vertex(scene, sampler, ctx, coeffs, mi.Ray3f(ray), mi.Spectrum(1.0),
                                             mi.Bool(active), 1)
            if self.max_depth > 2 and self.lamps:  # vertices 2 .. max_depth - 1 in one symbolic loop

                def body(ray, beta, act, L, k, sampler):
                    dL, ray, beta, act = self._vertex(scene, sampler, ctx, coeffs, ray, beta, act, k)
                    return ray, beta, act, L + dL, k + 1, sampler
                state = (ray, beta, act, L, mi.UInt32(2), sampler)
                L = dr.while_loop(state=state, cond=lambda ray, beta, act, L, k, s: act & (k < self.max_depth),
                                  body=body)[3]
            return L, active, []

        def _vertex(self, scene, sampler, ctx, coeffs, ray, beta, act, k):
            """Vertex ``k`` (1: the camera's, unrolled; else a loop counter): the light its segment
            and surface give, and (next ray, β, active) of the path."""
            first = isinstance(k, int)
            phase = self.medium.phase_function()
            si = scene.ray_intersect(ray, act)
            hit = act & si.is_valid()
            t_s = dr.select(hit, si.t, dr.inf)
            t_ff = self._free_flight(sampler, ray, t_s, coeffs, act)
            in_medium = act & (t_ff < t_s)
            # The light that crosses the segment to its surface: times T(t_s) in a homogeneous
            # haze (its expected value); in a grid where the free flight reached the surface.
            tr_s = dr.exp(-coeffs[1] * t_s) if self.homogeneous else dr.select(in_medium, 0.0, 1.0)
            L = mi.Spectrum(0.0)
            if first:  # area lamps the camera sees, through the haze
                L += dr.select(hit, tr_s * si.emitter(scene, hit).eval(si, hit), 0.0)
                if self.max_depth == 1 or not self.lamps:
                    return L, ray, beta, act & False
            front = hit & (mi.Frame3f.cos_theta(si.wi) > 0)  # ``diffuse`` is black from behind
            albedo = si.bsdf(ray).eval_diffuse_reflectance(si, front)
            sig_hat = self._sigma_hat(ray, t_s, coeffs, act)
            terms = [(beta * v, legs) for v, legs in
                     self._medium_nee(scene, sampler, ray, t_s, t_ff, sig_hat, coeffs, phase, ctx, act)]
            terms += [(beta * tr_s * albedo * v, legs) for v, legs in
                      self._surface_nee(scene, sampler, si, sig_hat, coeffs, self.first_picks if first else 1, front)]
            L += self._attenuated(sampler, terms, coeffs)
            if first and self.max_depth == 2:
                return L, ray, beta, act & False
            mei = self._mei(ray, t_ff, in_medium)
            wo_m, w_phase, _ = phase.sample(ctx, mei, sampler.next_1d(act), sampler.next_2d(act), in_medium)
            wo_s = si.sh_frame.to_world(mi.warp.square_to_cosine_hemisphere(sampler.next_2d(act)))
            sigma_s, sigma_t = coeffs if self.homogeneous else self._coefficients(mei.p, in_medium)
            # A scattering event (weight σs/σt: the free flight's density is σt T) or the surface.
            w_medium = dr.select(sigma_t > 0, sigma_s / sigma_t, 0.0) * w_phase
            beta = beta * dr.select(in_medium, w_medium, albedo)
            act = act & (in_medium | front) & (k + 1 < self.max_depth)
            ray = dr.select(in_medium, mei.spawn_ray(wo_m), si.spawn_ray(wo_s))
            if not first or RR_VERTEX <= 2:
                rr = act & (k + 1 >= RR_VERTEX)
                q = dr.minimum(dr.max(beta), 0.95)
                act &= ~rr | (sampler.next_1d(act) < q)
                beta = dr.select(rr & act, beta / q, beta)
            return L, ray, beta, act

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
        if media[0].class_name() != "HeterogeneousMedium":
            return f"the medium {media[0].class_name()} is neither homogeneous nor a grid"
        grid = mi.traverse(media[0]).get("sigma_t.data")
        if grid is None or grid.shape[-1] != 1:
            return "the grid medium's extinction is not one grey channel (ratio tracking follows one)"
    return None


def for_scene(scene, integrator_dict: dict):
    """:class:`HazePath` for a qualifying scene, else None."""
    if qualifies(scene, integrator_dict) is not None:
        return None
    return _haze_path_class()(scene, int(integrator_dict["max_depth"]))
