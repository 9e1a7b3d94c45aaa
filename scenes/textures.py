"""Procedural surface textures drawn from a seed (nothing can be downloaded): concrete, paint.

Each returns a linear-reflectance image (H, W, 3) float32 in [0, 1]; the builders wrap it in a
``{"type": "bitmap", "data": ...}`` texture.
"""
from __future__ import annotations

import cv2
import numpy as np


def _fractal_noise(rng: np.random.Generator, size: int, octaves: int, persistence: float) -> np.ndarray:
    """Zero-mean, unit-variance multi-octave value noise, tileable (wrap-around upsampling)."""
    out = np.zeros((size, size), np.float32)
    amp = 1.0
    for o in range(octaves):
        n = max(2, size >> (octaves - 1 - o))
        base = rng.standard_normal((n, n)).astype(np.float32)
        # Pad by wrapping before the cubic resize so the tile has no seam.
        pad = np.pad(base, 2, mode="wrap")
        f = size / n
        up = cv2.resize(pad, (round((n + 4) * f), round((n + 4) * f)), interpolation=cv2.INTER_CUBIC)
        o0 = round(2 * f)
        out += amp * up[o0:o0 + size, o0:o0 + size]
        amp *= persistence
    out -= out.mean()
    return out / (out.std() + 1e-12)


def concrete(seed: int, *, albedo: float, contrast: float, size: int = 1024) -> np.ndarray:
    """Grey concrete: broad mottling plus fine grain and sparse pores."""
    rng = np.random.default_rng([seed, 1])
    n = 0.6 * _fractal_noise(rng, size, 8, 0.65) + 0.4 * rng.standard_normal((size, size)).astype(np.float32)
    pores = rng.random((size, size)) < 0.004
    img = albedo * (1.0 + contrast * 0.5 * n)
    img[pores] *= 0.45
    img = np.clip(img, 0.02, 0.98)
    return np.repeat(img[..., None], 3, axis=2).astype(np.float32)


def paint(seed: int, *, colour, contrast: float, size: int = 256) -> np.ndarray:
    """Painted steel or wall: the colour with soft mottling and a few scuffs."""
    rng = np.random.default_rng([seed, 2])
    n = _fractal_noise(rng, size, 6, 0.55)
    shade = 1.0 + contrast * 0.25 * n
    img = np.asarray(colour, np.float32)[None, None, :] * shade[..., None]
    return np.clip(img, 0.0, 0.98).astype(np.float32)


def checkerboard(squares: tuple[int, int], margin_squares: float, *, black: float, white: float,
                 texels_per_square: int = 8) -> np.ndarray:
    """A checkerboard with a white margin; row 0 is the board's top (v = 0) edge."""
    m = round(margin_squares * texels_per_square)
    nx, ny = squares
    ix = np.arange(nx * texels_per_square) // texels_per_square
    iy = np.arange(ny * texels_per_square) // texels_per_square
    pattern = ((ix[None, :] + iy[:, None]) % 2 == 0)
    img = np.full((ny * texels_per_square + 2 * m, nx * texels_per_square + 2 * m), white, np.float32)
    img[m:m + pattern.shape[0], m:m + pattern.shape[1]] = np.where(pattern, black, white)
    return np.repeat(img[..., None], 3, axis=2)


def staff_bands(n_bands: int, *, black: float, white: float) -> np.ndarray:
    """Alternating black/white graduation bands along u, one texel each (nearest filtering)."""
    row = np.where(np.arange(n_bands) % 2 == 0, black, white).astype(np.float32)
    img = np.repeat(row[None, :], 2, axis=0)
    return np.repeat(img[..., None], 3, axis=2)
