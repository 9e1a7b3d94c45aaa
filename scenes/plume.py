"""Dust plumes: a heterogeneous haze on a grid, and the visibility truth along any ray through it.

A plume rises from a source point (a grinder, a sand hopper). At height ``h = z - z0`` above the
source its horizontal cross-section is Gaussian with standard deviation
``s(h) = spread_m + spread_growth * h``, and the extinction it carries through a horizontal plane,
``Q(h) = ∫ σt dA`` [1/m · m² = m], falls with height as ``rate_m * exp(-h / scale_height_m)``
(the dust settles and mixes out). So::

    σt_plume(x, y, z) = Q(h) / (2π s(h)²) · exp(-r² / (2 s(h)²)),   r = horizontal distance to the source

and 0 below the source. The hall's haze is the background σt (``scenes.haze``) plus every plume,
sampled at the centres of a regular grid over a box (Mitsuba's ``gridvolume`` convention:
values at cell centres, trilinear between them, index order z, y, x). Visibility along a ray
follows Koschmieder with the ray's mean extinction: ``V = ln(1/ε) · L / τ`` for a ray of length L
and optical depth τ (the visibility a uniform haze with the same transmittance would have).

Nothing here imports Mitsuba: the builders return arrays and plain dicts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# scenes.haze imports PlumeSpec from here (HazeSpec.plumes): import it inside the functions.


@dataclass(frozen=True)
class PlumeSpec:
    """One dust plume.

    =================  ====  =====  ==========================================================
    field              unit  range  meaning
    =================  ====  =====  ==========================================================
    ``source_m``       m     -      source point (x, y, z) in hall coordinates
    ``rate_m``         m     >= 0   extinction carried through the plane at the source, ∫ σt dA
    ``spread_m``       m     > 0    horizontal standard deviation at the source
    ``spread_growth``  1     >= 0   growth of that standard deviation per metre of rise
    ``scale_height_m`` m     > 0    rise over which the carried extinction falls by e
    =================  ====  =====  ==========================================================
    """

    source_m: tuple[float, float, float] = field(metadata={"unit": "m", "doc": "source point (x, y, z) in hall coordinates"})
    rate_m: float = field(metadata={"unit": "m", "doc": "extinction carried through the plane at the source (integral of sigma_t dA)"})
    spread_m: float = field(default=0.5, metadata={"unit": "m", "doc": "horizontal standard deviation at the source"})
    spread_growth: float = field(default=0.2, metadata={"unit": "1", "doc": "growth of that standard deviation per metre of rise"})
    scale_height_m: float = field(default=3.0, metadata={"unit": "m", "doc": "rise over which the carried extinction falls by e"})

    def __post_init__(self) -> None:
        src = tuple(self.source_m)
        if len(src) != 3 or not all(isinstance(c, (int, float)) and math.isfinite(c) for c in src):
            raise ValueError(f"PlumeSpec.source_m must be three finite numbers [m], got {self.source_m!r}")
        for name, ok in (("rate_m", self.rate_m >= 0), ("spread_m", self.spread_m > 0),
                         ("spread_growth", self.spread_growth >= 0), ("scale_height_m", self.scale_height_m > 0)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and ok):
                raise ValueError(f"PlumeSpec.{name} out of range (see the field table), got {v!r}")


def plume_sigma_t_per_m(plume: PlumeSpec, points_m: np.ndarray) -> np.ndarray:
    """σt [1/m] of one plume at ``points_m`` (..., 3)."""
    p = np.asarray(points_m, float)
    x0, y0, z0 = plume.source_m
    h = p[..., 2] - z0
    above = h >= 0.0
    h = np.maximum(h, 0.0)
    s = plume.spread_m + plume.spread_growth * h
    q = plume.rate_m * np.exp(-h / plume.scale_height_m)
    r2 = (p[..., 0] - x0) ** 2 + (p[..., 1] - y0) ** 2
    return np.where(above, q / (2.0 * np.pi * s**2) * np.exp(-r2 / (2.0 * s**2)), 0.0)


@dataclass(frozen=True)
class HazeGrid:
    """σt [1/m] at the centres of ``shape`` (nz, ny, nx) cells filling the box [lo_m, hi_m]."""

    sigma_t_per_m: np.ndarray
    lo_m: np.ndarray
    hi_m: np.ndarray

    def to_world(self) -> np.ndarray:
        """The 4x4 map of the unit cube onto the box (Mitsuba's ``gridvolume`` ``to_world``)."""
        m = np.diag([*(self.hi_m - self.lo_m), 1.0])
        m[:3, 3] = self.lo_m
        return m

    def sample(self, points_m: np.ndarray) -> np.ndarray:
        """Trilinear σt at ``points_m`` (N, 3) as Mitsuba samples it (cell centres, clamped edges)."""
        g = self.sigma_t_per_m
        n = np.array(g.shape[::-1], float)  # nx, ny, nz
        u = (np.asarray(points_m, float) - self.lo_m) / (self.hi_m - self.lo_m) * n - 0.5
        inside = np.all((u >= -0.5) & (u <= n - 0.5), axis=-1)
        u = np.clip(u, 0.0, n - 1.0)
        i0 = np.minimum(np.floor(u).astype(int), (n - 2).clip(0).astype(int))
        f = u - i0
        out = np.zeros(len(u))
        for dz in (0, 1):
            for dy in (0, 1):
                for dx in (0, 1):
                    w = ((f[:, 0] if dx else 1 - f[:, 0]) * (f[:, 1] if dy else 1 - f[:, 1])
                         * (f[:, 2] if dz else 1 - f[:, 2]))
                    iz = np.minimum(i0[:, 2] + dz, g.shape[0] - 1)
                    iy = np.minimum(i0[:, 1] + dy, g.shape[1] - 1)
                    ix = np.minimum(i0[:, 0] + dx, g.shape[2] - 1)
                    out += w * g[iz, iy, ix]
        return np.where(inside, out, 0.0)


def haze_grid(spec, plumes: tuple[PlumeSpec, ...], lo_m, hi_m, shape: tuple[int, int, int]) -> HazeGrid:
    """The background haze of ``spec`` (its σt, or 0 when disabled) plus ``plumes``, on a grid."""
    lo, hi = np.asarray(lo_m, float), np.asarray(hi_m, float)
    if lo.shape != (3,) or hi.shape != (3,) or np.any(hi <= lo):
        raise ValueError(f"the grid box needs lo_m < hi_m in x, y and z, got {lo_m!r}, {hi_m!r}")
    if len(shape) != 3 or min(shape) < 2:
        raise ValueError(f"shape must be (nz, ny, nx) with at least 2 cells each, got {shape!r}")
    nz, ny, nx = shape
    axes = [lo[k] + (np.arange(n) + 0.5) / n * (hi[k] - lo[k]) for k, n in enumerate((nx, ny, nz))]
    z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
    pts = np.stack([x, y, z], axis=-1)
    sigma = np.full(shape, spec.sigma_t_per_m if spec.enabled else 0.0)
    for p in plumes:
        sigma += plume_sigma_t_per_m(p, pts)
    return HazeGrid(sigma.astype(np.float32), lo, hi)


def medium_dict(spec, grid: HazeGrid) -> dict:
    """The grid as a Mitsuba ``heterogeneous`` medium (``gridvolume`` from an array: the harness's
    adapter converts ``{"type": "gridvolume", "data": ndarray}``), with the haze's albedo and phase."""
    return {"type": "heterogeneous", "albedo": float(spec.albedo), "phase": {"type": "hg", "g": float(spec.g)},
            "sigma_t": {"type": "gridvolume", "data": grid.sigma_t_per_m[..., None], "to_world": grid.to_world()},
            "scale": 1.0, "sample_emitters": True}


def optical_depth(grid: HazeGrid, origins_m: np.ndarray, ends_m: np.ndarray, *, step_m: float = 0.05) -> np.ndarray:
    """τ = ∫ σt ds along each segment origin -> end (N, 3), by the midpoint rule at ``step_m``."""
    o, e = np.asarray(origins_m, float), np.asarray(ends_m, float)
    length = np.linalg.norm(e - o, axis=-1)
    n = max(1, int(np.ceil(length.max() / step_m))) if len(length) else 1
    t = (np.arange(n) + 0.5) / n
    pts = o[:, None, :] + t[None, :, None] * (e - o)[:, None, :]
    sig = grid.sample(pts.reshape(-1, 3)).reshape(len(o), n)
    return sig.mean(axis=1) * length


def ray_visibility_m(tau: np.ndarray, length_m: np.ndarray, *, convention: str = "wmo-5%") -> np.ndarray:
    """Visibility [m] along rays of optical depth ``tau`` and length ``length_m``: ln(1/ε) L / τ
    (inf where τ = 0: clear air)."""
    from scenes.haze import _threshold
    tau, length = np.asarray(tau, float), np.asarray(length_m, float)
    with np.errstate(divide="ignore"):
        return np.where(tau > 0, math.log(1.0 / _threshold(convention)) * length / np.where(tau > 0, tau, 1.0), np.inf)


def view_visibility_m(spec, bounds_m, centre_m, points_m: np.ndarray, *, chunk: int = 20000) -> np.ndarray:
    """Visibility [m] along each camera ray, from ``centre_m`` to the surface point it sees
    (``points_m`` (H, W, 3), NaN = nothing hit, which gives NaN): :func:`ray_visibility_m` of the
    ray's optical depth through the haze of ``spec`` (HazeSpec) over ``bounds_m``; the background
    visibility everywhere without plumes, inf in clear air. Rays are marched at half a grid cell."""
    pts = np.asarray(points_m, float)
    hit = np.all(np.isfinite(pts), axis=-1)
    out = np.full(pts.shape[:-1], np.nan)
    if not spec.enabled and not spec.plumes:
        out[hit] = np.inf
        return out
    if not spec.plumes:
        out[hit] = spec.visibility_m
        return out
    lo, hi = bounds_m
    grid = haze_grid(spec, spec.plumes, lo, hi, grid_shape(lo, hi, spec.grid_cell_m))
    ends = pts[hit]
    origins = np.broadcast_to(np.asarray(centre_m, float), ends.shape)
    vis = np.empty(len(ends))
    for a in range(0, len(ends), chunk):
        o, e = origins[a:a + chunk], ends[a:a + chunk]
        tau = optical_depth(grid, o, e, step_m=spec.grid_cell_m / 2)
        vis[a:a + chunk] = ray_visibility_m(tau, np.linalg.norm(e - o, axis=-1), convention=spec.convention)
    out[hit] = vis
    return out


def grid_shape(lo_m, hi_m, cell_m: float) -> tuple[int, int, int]:
    """(nz, ny, nx) of cells about ``cell_m`` wide filling the box (at least 2 per axis)."""
    n = np.maximum(2, np.ceil((np.asarray(hi_m, float) - np.asarray(lo_m, float)) / cell_m).astype(int))
    return int(n[2]), int(n[1]), int(n[0])


__all__ = ["PlumeSpec", "HazeGrid", "plume_sigma_t_per_m", "haze_grid", "grid_shape", "medium_dict", "optical_depth",
           "ray_visibility_m", "view_visibility_m"]
