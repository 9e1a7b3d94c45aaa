"""The retroreflective sheeting as a Mitsuba BSDF written in Python (plug-in ``retroreflector``).

Definition (road-sign photometry, CIE 54.2): the coefficient of retroreflection
``R_A = I / (E_perp A)`` [cd lx^-1 m^-2, i.e. sr^-1: the same number for radiometric units in any
band], with ``I`` the intensity returned toward the observer, ``E_perp`` the illuminance on a
plane perpendicular to the incident light at the target and ``A`` the target's area. The
radiance an observer at angle ``theta_v`` from the normal sees is then ``L = I / (A cos theta_v)
= R_A E_perp / cos theta_v``.

As a BSDF (Mitsuba radiance mode: ``si.wi`` toward the camera, ``wo`` toward the light): a point
light at distance ``d`` in direction ``wo`` gives ``L = f(wi, wo) cos(theta_o) I_src / d^2`` with
``E_perp = I_src / d^2``, so ``f cos(theta_o) = R_A / cos(theta_i)``: Mitsuba's ``eval`` (which
includes the cosine of ``wo``) returns ``R_A / cos(theta_i)`` inside the lobe, zero outside. The
lobe: observation angle ``angle(wi, wo) <= lobe_half_angle_deg`` and entrance angle
``theta_o <= max_entrance_deg``. Exact for a source inside the lobe (the illuminator beside the
lens); light from elsewhere (the hall) is found by cosine sampling of ``wo`` (unbiased, noisy: only
directions within the narrow lobe return anything). Grey: one value on every RGB channel.
"""
from __future__ import annotations

import math

from harness.render import backend

PLUGIN_NAME = "retroreflector"
_REGISTERED: set[str] = set()


def _retroreflector_class():
    mi = backend.mitsuba()
    dr = backend.drjit()

    class Retroreflector(mi.BSDF):
        """``eval = R_A / cos(theta_i)`` inside the retro lobe (module docstring)."""

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.coefficient = float(props["coefficient"])
            self.cos_lobe = math.cos(math.radians(float(props["lobe_half_angle_deg"])))
            self.cos_entrance = math.cos(math.radians(float(props["max_entrance_deg"])))
            flags = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
            self.m_components = [flags]
            self.m_flags = flags

        def _value(self, si, wo, active):
            cos_i = mi.Frame3f.cos_theta(si.wi)
            cos_o = mi.Frame3f.cos_theta(wo)
            inside = (active & (cos_i > 0) & (cos_o >= self.cos_entrance)
                      & (dr.dot(si.wi, wo) >= self.cos_lobe))
            return dr.select(inside, self.coefficient / dr.maximum(cos_i, 1e-6), 0.0)

        def sample(self, ctx, si, sample1, sample2, active):
            bs = mi.BSDFSample3f()
            bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
            bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.GlossyReflection)
            bs.sampled_component = mi.UInt32(0)
            ok = active & (bs.pdf > 0) & ctx.is_enabled(mi.BSDFFlags.GlossyReflection)
            value = dr.select(ok, self._value(si, bs.wo, ok) / dr.maximum(bs.pdf, 1e-12), 0.0)
            return bs, mi.Spectrum(value)

        def eval(self, ctx, si, wo, active):
            return mi.Spectrum(self._value(si, wo, active))

        def pdf(self, ctx, si, wo, active):
            ok = active & (mi.Frame3f.cos_theta(si.wi) > 0)
            return dr.select(ok, mi.warp.square_to_cosine_hemisphere_pdf(wo), 0.0)

        def eval_pdf(self, ctx, si, wo, active):
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def traverse(self, callback):
            pass

        def parameters_changed(self, keys):
            pass

        def to_string(self):
            return f"Retroreflector[R_A={self.coefficient} sr^-1]"

    return Retroreflector


def register() -> None:
    """Make ``{"type": "retroreflector", ...}`` loadable in the current variant (idempotent)."""
    mi = backend.mitsuba()
    variant = mi.variant()
    if variant in _REGISTERED:
        return
    cls = _retroreflector_class()
    mi.register_bsdf(PLUGIN_NAME, lambda props: cls(props))
    _REGISTERED.add(variant)
