"""Rendered dust haze against its laws: Beer-Lambert transmittance and Koschmieder contrast.

The haze enters each scene through :func:`scenes.haze.add_haze`, exactly as the hall builder uses it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.render import adapter as render
from harness.render import luxmeter
from scenes import haze as H

#: Required (relative): transmittance within 1 %, haze contrast within 3 %.
TRANSMITTANCE_TOL = 0.01
CONTRAST_TOL = 0.03

VISIBILITY_M = 30.0  # σt = 0.0999 / m: optical depth 1 at 10 m
FILM_PX = 32


def _orthographic(origin, forward, up, half_m: float) -> dict:
    f = np.asarray(forward, float) / np.linalg.norm(forward)
    u = np.asarray(up, float)
    left = np.cross(u, f)
    left /= np.linalg.norm(left)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, np.cross(f, left), f, origin
    return {"type": "orthographic", "to_world": m @ np.diag([half_m, half_m, 1.0, 1.0]),
            "sampler": {"type": "independent"},
            "film": {"type": "hdrfilm", "width": FILM_PX, "height": FILM_PX, "pixel_format": "rgb",
                     "rfilter": {"type": "box"}}}


def _panel(centre, normal, half_u: float, half_v: float, **extra) -> dict:
    n = np.asarray(normal, float)
    m = luxmeter._frame(np.asarray(centre, float), n / np.linalg.norm(n)) @ np.diag([half_u, half_v, 1.0, 1.0])
    return {"type": "rectangle", "to_world": m, **extra}


@pytest.mark.parametrize("convention, distance_m", [("wmo-5%", 10.0), ("koschmieder-2%", 10.0), ("wmo-5%", 20.0)])
def test_unscattered_transmittance_is_beer_lambert(convention, distance_m):
    """An emitting panel (L = 1) seen through the dust haze at distance d, with volpath max_depth = 1
    so only unscattered light arrives (mitsuba.md): the image is T = exp(-σt d), σt = ln(1/ε) / V."""
    spec = H.HazeSpec(enabled=True, visibility_m=VISIBILITY_M, albedo=0.9, g=0.7, convention=convention)
    scene = {"type": "scene", "integrator": {"type": "path"},
             "camera": _orthographic((0, 0, 0), (0, 1, 0), (0, 0, 1), 0.1),
             "panel": _panel((0, distance_m, 0), (0, -1, 0), 0.5, 0.5,
                             emitter={"type": "area", "radiance": 1.0})}
    img = render.render(render.load_scene(H.add_haze(scene, spec, max_depth=1)), spp=1024, seed=7)
    measured = float(img[..., 1].mean())
    expected = math.exp(-spec.sigma_t_per_m * distance_m)
    assert measured == pytest.approx(expected, rel=TRANSMITTANCE_TOL)


def koschmieder_contrast(distance_m: float, *, max_depth: int, spp: int, seed: int) -> float:
    """Apparent contrast of a black target against the horizon in a sunlit, horizontally uniform haze.

    The set-up, and why Koschmieder's law holds in it: the haze is a layer between a black floor
    (z = -1 m) and a null-BSDF boundary (z = +1 m) above which there is clear air and the sun
    (elevation 60°, shining from behind the camera). Everything is invariant under horizontal
    translation, so along the horizontal line of sight (z = 0) the in-scattered radiance per unit
    optical depth, J, is the same everywhere. The airlight of a path of length d is then
    J (1 - exp(-σt d)) and the horizon (an endless path) has luminance J. A black target (C0 = -1)
    at d shows J (1 - T): its contrast against the horizon is exactly -T = -exp(-σt d).
    What the target itself disturbs: it absorbs light that multiple scattering would have carried
    past it, so the airlight just in front of it is a little lower. With single scattering only
    (max_depth = 2) the sun beam that lights the sight line passes in front of the target
    (its shadow falls away from the camera) and nothing is disturbed.
    """
    spec = H.HazeSpec(enabled=True, visibility_m=VISIBILITY_M, albedo=0.9, g=0.7)
    half_view, half_target = 0.1, 0.05  # the target is taller than the view: every row has both
    scene = {"type": "scene", "integrator": {"type": "path"},
             "camera": _orthographic((0, 0, 0), (0, 1, 0), (0, 0, 1), half_view),
             "boundary": _panel((0, 0, 1.0), (0, 0, 1), 2000.0, 2000.0, bsdf={"type": "null"},
                                interior=H.medium_ref()),
             "floor": _panel((0, 0, -1.0), (0, 0, 1), 2000.0, 2000.0, bsdf={"type": "diffuse", "reflectance": 0.0}),
             # facing -y, the panel's local x is vertical: 0.8 m tall, 2 half_target wide
             "target": _panel((0, distance_m, 0), (0, -1, 0), 0.4, half_target,
                              bsdf={"type": "diffuse", "reflectance": 0.0}),
             "sun": {"type": "directional", "direction": [0.0, 0.5, -math.sqrt(0.75)], "irradiance": 1000.0}}
    img = render.render(render.load_scene(H.add_haze(scene, spec, max_depth=max_depth)), spp=spp, seed=seed)[..., 1]
    x = np.abs((np.arange(FILM_PX) + 0.5) / FILM_PX * 2 * half_view - half_view)
    target = img[:, x < 0.9 * half_target].mean()      # keep a margin from the edges, where
    horizon = img[:, x > 1.2 * half_target].mean()     # pixels mix target and horizon
    return float((target - horizon) / horizon)


@pytest.mark.parametrize("optical_depth", [0.5, 1.0, 2.0])
def test_black_target_contrast_follows_koschmieder_single_scattering(optical_depth):
    """Single scattering (max_depth = 2): C = -exp(-σt d) within 3 % (see koschmieder_contrast)."""
    d = optical_depth / H.sigma_t_per_m(VISIBILITY_M)
    c = koschmieder_contrast(d, max_depth=2, spp=1024, seed=11)
    assert c == pytest.approx(-math.exp(-optical_depth), rel=CONTRAST_TOL)


def test_black_target_contrast_follows_koschmieder_with_multiple_scattering():
    """The full dust haze (albedo 0.9, g 0.7, max_depth 8), where about half of the airlight is
    multiply scattered: the target's disturbance of that light (about 1 %, measured) stays inside 3 %."""
    d = 1.0 / H.sigma_t_per_m(VISIBILITY_M)
    c = koschmieder_contrast(d, max_depth=8, spp=1024, seed=12)
    assert c == pytest.approx(-math.exp(-1.0), rel=CONTRAST_TOL)
