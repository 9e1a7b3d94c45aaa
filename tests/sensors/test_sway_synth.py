"""The drawn rope frames are what they claim: exact coverage, the right angle, the right light.

Every accuracy figure in test_sway_refined.py rests on these frames, so their geometry is checked
against brute-force supersampling (128 x 128 points per pixel), independent of the closed forms.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from rope_synth import (
    PAPER_LAB_PIVOT_PX,
    Rope,
    RopeScene,
    band_coverage,
    band_response,
    radiance,
    render,
)
from scipy.special import ndtr

SUPERSAMPLE = 128
#: closed form vs a 128 x 128 midpoint rule, which itself is only good to ~1/128 on an edge pixel
COVERAGE_TOL = 1 / 128
BLURRED_TOL = 1e-5


def _brute(d, half, nu, nv, blur):
    o = (np.arange(SUPERSAMPLE) + 0.5) / SUPERSAMPLE - 0.5
    off = (o[:, None] * nu + o[None, :] * nv).ravel()
    ds = d[:, None] + off
    if blur == 0:
        return (np.abs(ds) <= half).mean(axis=1)
    return (ndtr((half - ds) / blur) - ndtr((-half - ds) / blur)).mean(axis=1)


@pytest.mark.parametrize("deg", [0.0, 0.7, 5.0, 15.0, 44.0])
def test_band_coverage_is_the_exact_area(deg):
    t = math.radians(deg)
    nu, nv = math.cos(t), -math.sin(t)
    d = np.linspace(-8, 8, 161)
    assert np.abs(band_coverage(d, 5.4, nu, nv) - _brute(d, 5.4, nu, nv, 0)).max() < COVERAGE_TOL


@pytest.mark.parametrize("deg", [0.0, 3.0, 14.0])
def test_blurred_band_closed_form_matches_supersampling(deg):
    t = math.radians(deg)
    nu, nv = math.cos(t), -math.sin(t)
    d = np.linspace(-9, 9, 73)
    got = band_response(d, 5.4, nu, nv, blur_px=0.6)
    assert np.abs(got - _brute(d, 5.4, nu, nv, 0.6)).max() < BLURRED_TOL


def test_drawn_rope_lies_on_the_line_through_the_pivot():
    """The darkness centroid of each row of a noise-free, flat-wall frame sits on the rope's axis."""
    deg = 7.3
    img = radiance(RopeScene(rope=Rope(deg), wall_texture=0.0, vignetting=0.0, noise=False))
    rows = np.arange(200, 320)
    dark = 0.65 - img[rows]
    u = np.arange(img.shape[1]) + 0.5
    centroid = (dark * u).sum(axis=1) / dark.sum(axis=1)
    expected = PAPER_LAB_PIVOT_PX[0] + (rows + 0.5 - PAPER_LAB_PIVOT_PX[1]) * math.tan(math.radians(deg))
    assert np.abs(centroid - expected).max() < 1e-3


def test_light_levels_and_bit_depth():
    """Default wall ~65 % of full scale, one tenth of it at illuminance 0.1; 12-bit frames in uint16."""
    f8 = render(RopeScene(rope=None, vignetting=0.0, wall_texture=0.0))
    f12 = render(RopeScene(rope=None, vignetting=0.0, wall_texture=0.0, bit_depth=12, illuminance=0.1))
    assert abs(f8.image.mean() / 255 - 0.65) < 0.01
    assert f12.image.dtype == np.uint16 and f12.bit_depth == 12
    assert abs(f12.image.mean() / 4095 - 0.065) < 0.002


def test_render_is_deterministic_per_seed():
    a, b = render(RopeScene(seed=4)), render(RopeScene(seed=4))
    c = render(RopeScene(seed=5))
    assert np.array_equal(a.image, b.image) and not np.array_equal(a.image, c.image)
