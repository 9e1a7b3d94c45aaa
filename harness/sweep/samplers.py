"""The sweep's axes and samplers: an axis over a dotted key (values or a range), and the grid,
random and Latin-hypercube designs that turn the axes into points."""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from harness.seeds import rng


@dataclass(frozen=True, kw_only=True)
class AxisSpec:
    """One swept key: an explicit list of values, or a range [lo, hi] (inclusive)."""

    key: str
    values: tuple | None = None
    range: tuple[float, float] | None = None
    steps: int | None = None       # grid points on a range axis
    log: bool = False              # geometric spacing / log-uniform draws
    integer: bool = False          # round drawn or spaced values to integers

    @property
    def path(self) -> list[str]:
        return self.key.split(".")


@dataclass(frozen=True, kw_only=True)
class SamplerSpec:
    """How points are drawn from the axes, and how many scenario seeds each point runs with."""

    kind: str = "grid"
    n: int | None = None
    seed: int = 0
    seeds_per_point: int = 1


def range_values_grid(axis: AxisSpec) -> list:
    lo, hi = axis.range
    vals = np.geomspace(lo, hi, axis.steps) if axis.log else np.linspace(lo, hi, axis.steps)
    if axis.integer:
        out: list = []
        for v in vals:  # rounding may merge neighbours: keep the first
            iv = int(round(float(v)))
            if iv not in out:
                out.append(iv)
        return out
    return [float(v) for v in vals]


def from_unit(axis: AxisSpec, u: np.ndarray) -> list:
    """Map draws u in [0, 1) onto an axis: an index into its values, or a point of its range."""
    if axis.values is not None:
        idx = np.minimum((u * len(axis.values)).astype(int), len(axis.values) - 1)
        return [axis.values[i] for i in idx]
    lo, hi = axis.range
    if axis.log:
        x = np.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
        return [int(round(float(v))) for v in x] if axis.integer else [float(v) for v in x]
    if axis.integer:
        # Every integer lo..hi equally likely (rounding would give the ends half a share).
        ilo, ihi = math.ceil(lo), math.floor(hi)
        return [int(min(ilo + math.floor(v * (ihi - ilo + 1)), ihi)) for v in u]
    return [float(v) for v in lo + u * (hi - lo)]


def grid_points(axes: tuple[AxisSpec, ...], sampler: SamplerSpec) -> list[tuple]:
    """Every combination, the last axis varying fastest."""
    lists = [list(a.values) if a.values is not None else range_values_grid(a) for a in axes]
    return list(itertools.product(*lists))


def random_points(axes: tuple[AxisSpec, ...], sampler: SamplerSpec) -> list[tuple]:
    """n independent uniform (or log-uniform) draws; each axis draws from its own stream, keyed by
    its key, so adding an axis leaves the other axes' values unchanged."""
    cols = [from_unit(a, rng(sampler.seed, f"sweep.random:{a.key}").random(sampler.n)) for a in axes]
    return list(zip(*cols)) if axes else [()] * sampler.n


def lhs_points(axes: tuple[AxisSpec, ...], sampler: SamplerSpec) -> list[tuple]:
    """Latin hypercube (McKay, Beckman & Conover 1979): each axis split into n equal strata, one
    draw per stratum, strata shuffled independently per axis (own stream per axis key)."""
    n = sampler.n
    cols = []
    for a in axes:
        g = rng(sampler.seed, f"sweep.lhs:{a.key}")
        u = (g.permutation(n) + g.random(n)) / n
        cols.append(from_unit(a, u))
    return list(zip(*cols)) if axes else [()] * n

#: Sampler registry: kind -> function(axes, sampler) -> points.
SAMPLERS: dict[str, Callable[[tuple[AxisSpec, ...], SamplerSpec], list[tuple]]] = {
    "grid": grid_points, "random": random_points, "lhs": lhs_points,
}
