"""Rope images drawn in code, with a known angle, for the sway sensor's unit tests.

The scene mimics the sway camera of ``scenes/presets/paper-lab.toml``: 640x480, f = 1081 px,
looking along +y at the rope from 0.8 m with the pivot 0.6 m above the optical axis, so the pivot
sits at ``(320, 240 - 1081*0.6/0.8) = (320, -570.8)`` px and the 8 mm rope is 10.8 px wide.

How a frame is made (all radiance in units of the full-scale signal at the default exposure):

* a lit, textured painted wall: smooth value noise (seeded, fixed per ``wall_seed``) times a mild
  cos^4-like vignetting, optionally a column (another vertical edge) of different brightness;
* the rope: a straight band of width ``rope_width_px`` through the pivot at image angle
  ``sway_deg``, blurred by the lens (Gaussian ``psf_sigma_px``) *before* the pixel integrates it,
  as optics do: with ``pixel_filter="box"`` each pixel is the area integral of the blurred band
  (exact analytic coverage when the blur is 0: the CDF of a uniform square projected on the band
  normal, a piecewise quadratic; otherwise the same in closed form with the blurred edge); with
  ``"gaussian"`` the pixel is the point sample of the band blurred by the lens and a Gaussian
  reconstruction filter (Mitsuba's default film filter, sigma 0.5 px) together, erf in closed form.
  Blurring after sampling instead would be wrong in a way that matters here: it keeps every pixel
  linear in the edge's sub-pixel phase, which flatters some sub-pixel estimators;
* optional cylinder shading / specular stripe across the rope, a second rope, dust specks
  (supersampled discs), a glare blob, a column edge;
* the wall and the extras get the same lens blur (discrete), then an EMVA 1288-style sensor
  (shared/notes/metrics.md): electrons =
  illuminance x radiance x full well, shot noise (Gaussian with variance = mean, accurate above a
  few electrons), read noise, clip at the full well, gain to DN, black level, rounding.

Pixel centres are at ``i + 0.5`` (the sensor's and ``scenes/camera.py``'s convention).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import cv2
import numpy as np
from scipy.special import ndtr

from sensors.common import Frame

#: Pivot and width of the paper-lab sway camera (module docstring).
PAPER_LAB_PIVOT_PX = (320.0, 240.0 - 1081.081 * 0.6 / 0.8)
PAPER_LAB_ROPE_WIDTH_PX = 1081.081 * 0.008 / 0.8


@dataclass(frozen=True)
class Rope:
    """A straight rope through ``pivot_px`` at image angle ``sway_deg`` (atan2(du, dv) going down)."""

    sway_deg: float
    pivot_px: tuple[float, float] = PAPER_LAB_PIVOT_PX
    width_px: float = PAPER_LAB_ROPE_WIDTH_PX
    level: float = 0.10             # rope radiance [full scale at default exposure]
    highlight: float = 0.0          # peak extra radiance of a specular stripe along the rope
    highlight_offset: float = 0.25  # stripe centre, as a fraction of the half width from the axis
    end_v_px: float | None = None   # the rope ends (hook) at this row; None = below the image


@dataclass(frozen=True)
class RopeScene:
    """Everything that decides one synthetic frame; change fields, never code, to make a case."""

    rope: Rope | None = field(default_factory=lambda: Rope(0.0))
    width_px: int = 640
    height_px: int = 480
    wall_level: float = 0.65        # mean wall radiance [full scale]
    wall_texture: float = 0.04      # relative std of the wall texture
    wall_texture_px: float = 2.5    # texture correlation length [px]
    wall_seed: int = 3
    vignetting: float = 0.15        # relative fall-off at the image corners
    column: tuple[float, float, float] | None = None   # (u_left, u_right, brightness factor)
    second_rope: Rope | None = None
    dust_specks: int = 0
    dust_near_rope: int = 0         # of those, how many sit on the rope's edges
    glare: tuple[float, float, float, float] | None = None  # (u, v, sigma_px, peak radiance)
    psf_sigma_px: float = 0.6       # lens blur (Gaussian) [px]
    pixel_filter: str = "box"       # "box" (area integral) or "gaussian" (Mitsuba-style film filter)
    filter_sigma_px: float = 0.5    # sigma of the "gaussian" pixel filter [px]
    illuminance: float = 1.0        # 0.1 = one tenth of the default light, same exposure
    full_well_e: float = 10_000.0
    read_noise_e: float = 8.0
    bit_depth: int = 8
    black_level_dn: float = 0.0
    colour: bool = False
    noise: bool = True
    seed: int = 0


def band_coverage(d: np.ndarray, half_width: float, nu: float, nv: float) -> np.ndarray:
    """Exact share of each unit pixel inside ``|n . (x - x0)| <= half_width``; ``d`` = n . (centre - x0).

    ``n = (nu, nv)`` is the band's unit normal. The projection of a uniform unit square on ``n`` is
    the sum of two uniforms of widths |nu| and |nv|; its CDF is a trapezoid integral.
    """
    a, b = max(abs(nu), abs(nv)), min(abs(nu), abs(nv))
    return _cdf(half_width - d, a, b) - _cdf(-half_width - d, a, b)


def band_response(d: np.ndarray, half_width: float, nu: float, nv: float, *, blur_px: float,
                  pixel_filter: str = "box", filter_sigma_px: float = 0.5) -> np.ndarray:
    """What each pixel sees of a band ``|n . x| <= half_width`` blurred by a Gaussian lens (module docstring).

    Box pixel, blurred band: the pixel's footprint projected on the band normal is the sum of two
    uniforms (widths |nu|, |nv|), so the response is the blurred step convolved with both, in closed
    form through the first and second antiderivatives of the normal CDF.
    """
    if pixel_filter == "gaussian":
        s = math.hypot(blur_px, filter_sigma_px)
        return ndtr((half_width - d) / s) - ndtr((-half_width - d) / s)
    if pixel_filter != "box":
        raise ValueError(f"pixel_filter {pixel_filter!r}: use 'box' or 'gaussian'")
    if blur_px <= 0:
        return band_coverage(d, half_width, nu, nv)
    a, b = max(abs(nu), abs(nv)), min(abs(nu), abs(nv))
    d = np.asarray(d, np.float64)
    return _boxed_step(half_width - d, a, b, blur_px) - _boxed_step(-half_width - d, a, b, blur_px)


def _phi1(y):   # antiderivative of the normal CDF
    return y * ndtr(y) + np.exp(-0.5 * y * y) / math.sqrt(2 * math.pi)


def _phi2(y):   # second antiderivative of the normal CDF
    return 0.5 * ((y * y + 1) * ndtr(y) + y * np.exp(-0.5 * y * y) / math.sqrt(2 * math.pi))


def _boxed_step(x: np.ndarray, a: float, b: float, s: float) -> np.ndarray:
    """Step ``ndtr(x/s)`` convolved with uniforms of widths ``a`` and ``b`` (b may be 0)."""
    if b < 1e-4:  # the O(b^2) error is far below a DN
        return s / a * (_phi1((x + a / 2) / s) - _phi1((x - a / 2) / s))
    h1, h2 = (a + b) / 2, (a - b) / 2
    return s * s / (a * b) * (_phi2((x + h1) / s) - _phi2((x + h2) / s) - _phi2((x - h2) / s) + _phi2((x - h1) / s))


def _cdf(t: np.ndarray, a: float, b: float) -> np.ndarray:
    s = np.abs(t)
    lo, hi = (a - b) / 2, (a + b) / 2
    if b < 1e-9:
        g = np.minimum(s, a / 2) / a
    else:
        ramp = lo / a + ((hi * (s - lo)) - (s * s - lo * lo) / 2) / (a * b)
        g = np.where(s <= lo, s / a, np.where(s >= hi, 0.5, ramp))
    return 0.5 + np.sign(t) * g


@lru_cache(maxsize=8)
def _wall(seed: int, h: int, w: int, corr_px: float) -> np.ndarray:
    rng = np.random.default_rng([seed, 11])
    n = rng.standard_normal((h, w)).astype(np.float32)
    n = cv2.GaussianBlur(n, (0, 0), corr_px)
    # a little broad mottling on top of the fine grain, as on a painted wall
    coarse = cv2.resize(rng.standard_normal((h // 40 + 2, w // 40 + 2)).astype(np.float32), (w, h),
                        interpolation=cv2.INTER_CUBIC)
    n = n / n.std() + 0.5 * coarse / coarse.std()
    n = (n - n.mean()) / n.std()
    n.setflags(write=False)
    return n


def _rope_over(rope: Rope, scene: RopeScene, base: np.ndarray) -> np.ndarray:
    """``base`` (already blurred) with the rope composited over it, the rope's edges blurred in the continuum.

    Only a window of columns around the rope in each row is touched (the rest has zero coverage).
    """
    h, w = base.shape
    t = math.radians(rope.sway_deg)
    du, dv = math.sin(t), math.cos(t)
    nu, nv = dv, -du                       # unit normal of the rope axis
    up, vp = rope.pivot_px
    half = rope.width_px / 2
    k = int(math.ceil((half + 4 * max(scene.psf_sigma_px, scene.filter_sigma_px) + 2) / max(abs(nu), 0.2)))
    v = np.arange(h, dtype=np.float64) + 0.5
    axis_u = up + (v - vp) * du / dv
    cols = np.floor(axis_u).astype(np.intp)[:, None] + np.arange(-k, k + 1)[None, :]
    inside = (cols >= 0) & (cols < w)
    rows = np.broadcast_to(np.arange(h)[:, None], cols.shape)[inside]
    cols = cols[inside]
    d = (cols + 0.5 - up) * nu + (rows + 0.5 - vp) * nv    # signed distance of pixel centres from the axis
    cov = band_response(d, half, nu, nv, blur_px=scene.psf_sigma_px, pixel_filter=scene.pixel_filter,
                        filter_sigma_px=scene.filter_sigma_px)
    if rope.end_v_px is not None:
        cov = cov * np.clip(rope.end_v_px - rows, 0.0, 1.0)
    r = np.full(cov.shape, rope.level)
    if rope.highlight:
        # a smooth stripe (sigma 0.18 half widths, over 1 px), so sampling it at the centres is fine
        x = d / half - rope.highlight_offset
        r = r + rope.highlight * np.exp(-0.5 * (x / 0.18) ** 2)
    out = np.array(base, dtype=np.float32)
    out[rows, cols] = out[rows, cols] * (1 - cov) + r * cov
    return out


@lru_cache(maxsize=16)
def _grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.mgrid[0:h, 0:w].astype(np.float32) + np.float32(0.5)
    u.setflags(write=False)
    v.setflags(write=False)
    return u, v


@lru_cache(maxsize=16)
def _blurred_wall(h: int, w: int, level: float, vignetting: float, texture: float, texture_px: float,
                  seed: int, column, psf: float) -> np.ndarray:
    """The lit wall (and column) through the lens; the same for every frame of a sweep, so cached."""
    u, v = _grid(h, w)
    rr = ((u - w / 2) ** 2 + (v - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    img = level * (1 - vignetting * rr) * (1 + texture * _wall(seed, h, w, texture_px))
    if column is not None:
        ul, ur, k = column
        cov = np.clip(u + 0.5 - ul, 0, 1) - np.clip(u + 0.5 - ur, 0, 1)
        img = img * (1 + (k - 1) * cov)
    img = img.astype(np.float32)
    if psf > 0:
        img = cv2.GaussianBlur(img, (0, 0), psf, borderType=cv2.BORDER_REPLICATE)
    img.setflags(write=False)
    return img


def radiance(scene: RopeScene) -> np.ndarray:
    """Noise-free radiance image [full scale at the default exposure] as the lens and pixels deliver it."""
    h, w = scene.height_px, scene.width_px
    img = _blurred_wall(h, w, scene.wall_level, scene.vignetting, scene.wall_texture, scene.wall_texture_px,
                        scene.wall_seed, scene.column, scene.psf_sigma_px)
    for rope in (scene.rope, scene.second_rope):
        if rope is not None:
            img = _rope_over(rope, scene, img)
    rng = np.random.default_rng([scene.seed, 5])
    if scene.dust_specks:
        img = _dust(np.array(img, dtype=np.float32), scene, rng)
    if scene.glare is not None:
        u, v = _grid(h, w)
        gu, gv, gs, peak = scene.glare
        img = img + peak * np.exp(-0.5 * ((u - gu) ** 2 + (v - gv) ** 2) / gs ** 2)
    return np.array(img, dtype=np.float32)


def _dust(img: np.ndarray, scene: RopeScene, rng: np.random.Generator) -> np.ndarray:
    h, w = img.shape
    ss = 4
    for i in range(scene.dust_specks):
        radius = rng.uniform(0.8, 2.5)
        if i < scene.dust_near_rope and scene.rope is not None:
            vc = rng.uniform(0, h)
            t = math.radians(scene.rope.sway_deg)
            side = rng.choice([-1.0, 1.0])
            uc = scene.rope.pivot_px[0] + (vc - scene.rope.pivot_px[1]) * math.tan(t) \
                + side * scene.rope.width_px / 2 / math.cos(t) + rng.uniform(-1.5, 1.5)
        else:
            uc, vc = rng.uniform(0, w), rng.uniform(0, h)
        r0, r1 = max(0, int(vc - radius) - 1), min(h, int(vc + radius) + 2)
        c0, c1 = max(0, int(uc - radius) - 1), min(w, int(uc + radius) + 2)
        if r0 >= r1 or c0 >= c1:
            continue
        sv, su = np.mgrid[r0 * ss:r1 * ss, c0 * ss:c1 * ss].astype(np.float32)
        inside = ((su + 0.5) / ss - uc) ** 2 + ((sv + 0.5) / ss - vc) ** 2 <= radius ** 2
        cov = inside.reshape(r1 - r0, ss, c1 - c0, ss).mean(axis=(1, 3))
        img[r0:r1, c0:c1] *= 1 - 0.85 * cov
    return img


def render(scene: RopeScene, *, timestamp_s: float = 0.0) -> Frame:
    """One camera frame of ``scene`` (the module docstring says how)."""
    img = radiance(scene)
    e = np.maximum(img, 0) * np.float32(scene.illuminance * scene.full_well_e)
    if scene.noise:
        rng = np.random.default_rng([scene.seed, 7])
        # shot (variance = mean) and read noise are independent Gaussians: one draw with both variances
        e = e + np.sqrt(e + np.float32(scene.read_noise_e ** 2)) * rng.standard_normal(e.shape, dtype=np.float32)
    e = np.clip(e, 0, scene.full_well_e)
    full = (1 << scene.bit_depth) - 1
    dn = e * np.float32((full - scene.black_level_dn) / scene.full_well_e) + np.float32(scene.black_level_dn)
    dtype = np.uint8 if scene.bit_depth == 8 else np.uint16
    dn = np.clip(np.rint(dn), 0, full).astype(dtype)
    if scene.colour:
        # a grey wall and rope look the same in all three channels, up to a white balance tint
        dn = np.stack([dn, dn, dn], axis=-1)
    return Frame(dn, timestamp_s=timestamp_s, bit_depth=scene.bit_depth)


def at(scene: RopeScene, sway_deg: float, **rope_changes) -> RopeScene:
    """``scene`` with its rope moved to ``sway_deg`` (and other rope fields changed)."""
    rope = scene.rope or Rope(sway_deg)
    return replace(scene, rope=replace(rope, sway_deg=sway_deg, **rope_changes))
