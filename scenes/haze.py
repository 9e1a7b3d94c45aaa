"""Dust haze in the hall: visibility to extinction, and the homogeneous medium that renders it.

Koschmieder's law: a target of inherent contrast C0 seen through a homogeneous, uniformly lit
atmosphere at distance d has apparent contrast C = C0 exp(-σt d) against the horizon. The
visibility (meteorological optical range) is the distance at which a black target (C0 = -1) falls
to the contrast threshold ε::

    V = ln(1 / ε) / σt

The threshold is a convention, chosen here in ONE place (:data:`CONTRAST_THRESHOLDS`,
:func:`sigma_t_per_m`):

======================  =====  ============  ============================================
convention              ε      V             source
======================  =====  ============  ============================================
``"wmo-5%"`` (default)  0.05   2.996 / σt    WMO (CIMO guide): meteorological optical range
``"koschmieder-2%"``    0.02   3.912 / σt    Koschmieder (1924), the older visual range
======================  =====  ============  ============================================

Dust in industrial halls scatters strongly forward (Henyey-Greenstein g 0.6-0.8) with a single
scattering albedo of 0.8-0.95 (``shared/notes/metrics.md``). The haze is grey: the same σt in R, G
and B. The medium hangs on the **sensor** (the camera stands inside the hall, so its rays start in
the haze) and is rendered as a ``volpath`` scene (by ``harness.render.volumetric``'s HazePath
where it qualifies), so that lamps inside the haze glow
(``shared/notes/mitsuba.md``).

Nothing here imports Mitsuba: the builders return plain dicts.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Literal

from scenes.flicker import _check_numbers
from scenes.plume import PlumeSpec

#: Contrast threshold ε of each visibility convention.
CONTRAST_THRESHOLDS: dict[str, float] = {"wmo-5%": 0.05, "koschmieder-2%": 0.02}
DEFAULT_CONVENTION = "wmo-5%"
#: Scene-dict key of the haze medium; sensors and any medium boundary refer to it by this id.
MEDIUM_ID = "haze"
#: volpath depth: enough for the multiply scattered glow, not so deep that it costs (mitsuba.md).
DEFAULT_MAX_DEPTH = 8
#: Plug-in types that are sensors (they get the medium).
SENSOR_TYPES = frozenset({"perspective", "thinlens", "orthographic", "radiancemeter",
                          "irradiancemeter", "distant", "batch"})
_HAZE_INTEGRATORS = ("path", "volpath")


def _threshold(convention: str) -> float:
    try:
        return CONTRAST_THRESHOLDS[convention]
    except KeyError:
        raise ValueError(f"unknown visibility convention {convention!r}; "
                         f"choose one of {', '.join(CONTRAST_THRESHOLDS)}") from None


def sigma_t_per_m(visibility_m: float, *, convention: str = DEFAULT_CONVENTION) -> float:
    """Extinction coefficient σt [1/m] that gives visibility ``visibility_m`` [m]: ln(1/ε) / V.

    ============  ====  =====  ===========================================
    parameter     unit  range  meaning
    ============  ====  =====  ===========================================
    visibility_m  m     > 0    meteorological optical range V
    convention    -     -      key of :data:`CONTRAST_THRESHOLDS` (ε)
    ============  ====  =====  ===========================================
    """
    if not (isinstance(visibility_m, (int, float)) and math.isfinite(visibility_m) and visibility_m > 0.0):
        raise ValueError(f"visibility_m must be a finite number > 0 m, got {visibility_m!r}")
    return math.log(1.0 / _threshold(convention)) / float(visibility_m)


def visibility_m(sigma_t_per_m: float, *, convention: str = DEFAULT_CONVENTION) -> float:
    """Visibility [m] of a haze with extinction ``sigma_t_per_m`` [1/m]; the inverse of :func:`sigma_t_per_m`."""
    if not (isinstance(sigma_t_per_m, (int, float)) and math.isfinite(sigma_t_per_m) and sigma_t_per_m > 0.0):
        raise ValueError(f"sigma_t_per_m must be a finite number > 0 1/m, got {sigma_t_per_m!r}")
    return math.log(1.0 / _threshold(convention)) / float(sigma_t_per_m)


def koschmieder_contrast(distance_m: float, *, sigma_t_per_m: float, inherent_contrast: float = -1.0) -> float:
    """Apparent contrast C = C0 exp(-σt d) of a target at ``distance_m`` [m] against the horizon."""
    return inherent_contrast * math.exp(-sigma_t_per_m * distance_m)


@dataclass(frozen=True)
class HazeSpec:
    """Homogeneous dust haze filling the hall.

    ================  ====  ===========  ===================================================
    field             unit  range        meaning
    ================  ====  ===========  ===================================================
    ``enabled``       -     -            render with haze (volpath) or clear air (path)
    ``visibility_m``  m     > 0          meteorological optical range V
    ``albedo``        1     [0, 1]       single scattering albedo σs / σt (dust 0.8-0.95)
    ``g``             1     (-1, 1)      Henyey-Greenstein asymmetry (dust 0.6-0.8, forward)
    ``convention``    -     wmo-5% |     contrast threshold that defines V
                            koschmieder-2%
    ``plumes``        -     -            dust plumes on top of the background (``scenes.plume``);
                                         any makes the haze a grid volume
    ``grid_cell_m``   m     > 0          cell size of that grid
    ================  ====  ===========  ===================================================
    """

    enabled: bool = field(default=False, metadata={"doc": "fill the hall with dust haze"})
    visibility_m: float = field(default=50.0, metadata={
        "unit": "m", "gt": 0.0, "doc": "meteorological optical range V (distance where a black target fades to ε)"})
    albedo: float = field(default=0.9, metadata={
        "unit": "1", "range": (0.0, 1.0), "doc": "single scattering albedo sigma_s / sigma_t of the dust"})
    g: float = field(default=0.7, metadata={
        "unit": "1", "range": (-1.0, 1.0), "doc": "Henyey-Greenstein asymmetry parameter, open interval (-1, 1); dust scatters forward"})
    convention: Literal["wmo-5%", "koschmieder-2%"] = field(default=DEFAULT_CONVENTION, metadata={
        "doc": "contrast threshold of the visibility: 5 % (WMO) or 2 % (Koschmieder)"})
    plumes: tuple[PlumeSpec, ...] = field(default=(), metadata={
        "doc": "dust plumes added to the background haze (a grid volume; see scenes.plume)"})
    grid_cell_m: float = field(default=0.25, metadata={
        "unit": "m", "gt": 0.0, "doc": "cell size of the grid that carries the plumes"})

    def __post_init__(self) -> None:
        _check_numbers(self)
        if not -1.0 < self.g < 1.0:
            # |g| = 1 is a delta phase function, which Mitsuba's hg cannot sample.
            raise ValueError(f"HazeSpec.g must lie in the open interval (-1, 1), got {self.g!r}")
        if self.convention not in CONTRAST_THRESHOLDS:
            raise ValueError(f"HazeSpec.convention must be one of {', '.join(CONTRAST_THRESHOLDS)}, "
                             f"got {self.convention!r}")

    @property
    def sigma_t_per_m(self) -> float:
        """Extinction coefficient σt [1/m] from the visibility and its convention."""
        return sigma_t_per_m(self.visibility_m, convention=self.convention)


def medium_dict(spec: HazeSpec) -> dict:
    """The haze as a Mitsuba ``homogeneous`` medium with an ``hg`` phase function (scene units: m)."""
    return {"type": "homogeneous", "sigma_t": spec.sigma_t_per_m, "albedo": float(spec.albedo),
            "phase": {"type": "hg", "g": float(spec.g)}, "sample_emitters": True}


def medium_ref() -> dict:
    """A reference to the scene's haze medium, for sensors and medium boundaries (``interior``)."""
    return {"type": "ref", "id": MEDIUM_ID}


def add_haze(scene: dict, spec: HazeSpec, *, max_depth: int = DEFAULT_MAX_DEPTH, bounds_m=None) -> dict:
    """A copy of ``scene`` with the haze in it: medium at :data:`MEDIUM_ID`, on every sensor, volpath.

    ==========  ====  =====  ================================================================
    parameter   unit  range  meaning
    ==========  ====  =====  ================================================================
    scene       -     -      a plain scene dict (``harness.render.hall.load_scene`` format)
    spec        -     -      the haze; ``enabled=False`` returns an unchanged copy
    max_depth   -     >= 1   volpath path length (1 = unscattered light only)
    bounds_m    m     -      (lo, hi) corners of the box a plume grid fills (needed with plumes;
                             outside it the haze has no extinction)
    ==========  ====  =====  ================================================================

    One medium object is shared by all sensors (by reference), so a sweep or sequence changes it
    in one place (``haze.sigma_t.value.value`` in ``mi.traverse``). A ``path`` integrator becomes
    ``volpath`` keeping its ``rr_depth`` and ``hide_emitters``; any other integrator (an AOV pass)
    is an error, because ground truth must not see haze.
    """
    if not isinstance(max_depth, int) or max_depth < 1:
        raise ValueError(f"max_depth must be an integer >= 1, got {max_depth!r}")
    out = copy.copy(scene)  # shallow: the entries we change are replaced, not mutated
    if not spec.enabled:
        return out
    if MEDIUM_ID in out:
        raise ValueError(f"the scene already has an entry {MEDIUM_ID!r}; add_haze needs that key for the medium")
    old = out.get("integrator", {"type": "path"})
    if old.get("type") not in _HAZE_INTEGRATORS:
        raise ValueError(f"add_haze switches a path integrator to volpath; this scene's integrator is "
                         f"{old.get('type')!r}")
    integrator = {"type": "volpath", "max_depth": int(max_depth)}
    for key in ("rr_depth", "hide_emitters"):
        if key in old:
            integrator[key] = old[key]
    out["integrator"] = integrator
    if spec.plumes:
        if bounds_m is None:
            raise ValueError("a haze with plumes needs bounds_m (the box its grid fills, e.g. the hall)")
        from scenes import plume
        lo, hi = bounds_m
        out[MEDIUM_ID] = plume.medium_dict(spec, plume.haze_grid(spec, spec.plumes, lo, hi,
                                                                   plume.grid_shape(lo, hi, spec.grid_cell_m)))
    else:
        out[MEDIUM_ID] = medium_dict(spec)
    sensors = [k for k, v in out.items() if isinstance(v, dict) and v.get("type") in SENSOR_TYPES]
    if not sensors:
        raise ValueError("add_haze found no sensor in the scene; the haze hangs on the sensors, so "
                         "add them before the haze")
    for key in sensors:
        sensor = dict(out[key])
        if "medium" in sensor and sensor["medium"] != medium_ref():
            raise ValueError(f"sensor {key!r} already has a medium; add_haze would replace it")
        sensor["medium"] = medium_ref()
        out[key] = sensor
    return out


__all__ = ["CONTRAST_THRESHOLDS", "DEFAULT_CONVENTION", "MEDIUM_ID", "DEFAULT_MAX_DEPTH", "HazeSpec", "PlumeSpec",
           "sigma_t_per_m", "visibility_m", "koschmieder_contrast", "medium_dict", "medium_ref", "add_haze"]
