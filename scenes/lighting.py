"""Hall lighting in photometric units: luminaires, daylight and flicker, as Mitsuba emitter dicts.

Photometric convention (measured in ``shared/notes/mitsuba.md``): in Mitsuba's RGB variants the
luminance Y of an emitter's linear-sRGB value (Y = 0.2126 R + 0.7152 G + 0.0722 B) reads as
cd/m² for area emitters and the sky, cd for point and spot intensities and lux for the sun's
irradiance. Every colour below is therefore a linear-sRGB triple with Y = 1 times a photometric
quantity.

From luminous flux Φ [lm] to what Mitsuba needs:

=========  ===========================================================  ========================
kind       Mitsuba plug-in and law                                      parameter
=========  ===========================================================  ========================
point      ``point``, isotropic: I = Φ / (4π)                           intensity [cd]
spot       ``spot``: I(θ) = I0 f(θ), Φ = I0 Ω_eff (see                  peak intensity I0 [cd]
           :func:`spot_effective_solid_angle_sr`)
area       one-sided Lambertian ``rectangle`` + ``area``: Φ = π L A,    luminance L [cd/m²]
           axial intensity I0 = L A = Φ / π
=========  ===========================================================  ========================

Colour: a correlated colour temperature becomes a chromaticity on the **Planckian** locus
(colour-science's ``sd_blackbody`` integrated against the CIE 1931 2° observer), then linear sRGB
through the plain XYZ -> sRGB matrix (Rec. 709 primaries, no chromatic adaptation). The daylight
sky uses the CIE daylight locus instead, since the D illuminants are what sky light is.

Nothing here imports Mitsuba: :func:`emitters` returns plain dicts that
:func:`harness.render.hall.load_scene` converts.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from scenes.constants import REC709_LUMINANCE_WEIGHTS
from scenes.flicker import FlickerSpec, _check_numbers, exposure_mean

#: Flux of a lamp that states neither flux nor intensity: a 150 W LED high-bay (about 20 klm).
DEFAULT_FLUX_LM = 20000.0
#: Rec. 709 luminance weights (:data:`scenes.constants.REC709_LUMINANCE_WEIGHTS`).
LUMINANCE_WEIGHTS = REC709_LUMINANCE_WEIGHTS
#: Key prefix of lamp emitters in a scene dict; the sun and sky use the keys below.
LAMP_KEY_PREFIX = "lamp_"
SUN_KEY = "sun"
SKY_KEY = "sky"

_KINDS = ("point", "spot", "area")
# sRGB (IEC 61966-2-1) XYZ -> linear RGB, as colour-science holds it; copied lazily below.
_XYZ_TO_SRGB: np.ndarray | None = None


# --------------------------------------------------------------------------------------------
# Colour
# --------------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=256)
def _xy(cct_k: float, locus: str) -> tuple[float, float]:
    import colour  # imported late: colour-science takes about a second to import

    if locus == "planckian":
        sd = colour.sd_blackbody(cct_k, colour.SpectralShape(360, 830, 1))
        cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
        with warnings.catch_warnings():  # colour warns about aligning shapes; harmless here
            warnings.simplefilter("ignore")
            xy = colour.XYZ_to_xy(colour.sd_to_XYZ(sd, cmfs))
    elif locus == "daylight":
        if not 4000.0 <= cct_k <= 25000.0:
            raise ValueError(f"the CIE daylight locus is defined for 4000-25000 K, got cct_k={cct_k}")
        xy = colour.temperature.CCT_to_xy_CIE_D(cct_k)
    else:
        raise ValueError(f"unknown locus {locus!r}; choose 'planckian' or 'daylight'")
    return float(xy[0]), float(xy[1])


def cct_to_xy(cct_k: float, *, locus: Literal["planckian", "daylight"] = "planckian") -> np.ndarray:
    """CIE 1931 xy of a correlated colour temperature on the Planckian (or CIE daylight) locus.

    =========  ====  ===============  ===============================================
    parameter  unit  range            meaning
    =========  ====  ===============  ===============================================
    cct_k      K     [1000, 25000]    colour temperature (daylight locus: 4000-25000)
    locus      -     planckian |      blackbody radiator (lamps) or CIE D series (sky)
                     daylight
    =========  ====  ===============  ===============================================
    """
    cct_k = float(cct_k)
    if not 1000.0 <= cct_k <= 25000.0:
        raise ValueError(f"cct_k must lie in [1000, 25000] K, got {cct_k}")
    return np.array(_xy(cct_k, locus))


def _xyz_to_srgb() -> np.ndarray:
    global _XYZ_TO_SRGB
    if _XYZ_TO_SRGB is None:
        import colour

        _XYZ_TO_SRGB = np.array(colour.models.RGB_COLOURSPACE_sRGB.matrix_XYZ_to_RGB, dtype=float)
    return _XYZ_TO_SRGB


def cct_to_linear_srgb(cct_k: float, *, locus: Literal["planckian", "daylight"] = "planckian") -> np.ndarray:
    """Linear-sRGB triple with luminance Y = 1 for a colour temperature; multiply by cd, cd/m² or lux.

    Below about 1900 K the Planckian locus leaves the sRGB gamut (blue turns negative, which a
    renderer cannot emit): the negative channel is clipped to 0 and Y renormalised to 1, with a
    warning, so the chromaticity there is only approximate.
    """
    x, y = cct_to_xy(cct_k, locus=locus)
    rgb = _xyz_to_srgb() @ np.array([x / y, 1.0, (1.0 - x - y) / y])
    if np.any(rgb < 0.0):
        warnings.warn(f"cct_k={cct_k} K lies outside the sRGB gamut; its negative channel is clipped",
                      RuntimeWarning, stacklevel=2)
        rgb = np.clip(rgb, 0.0, None)
    return rgb / luminance(rgb)


def luminance(rgb) -> float:
    """Y of a linear-sRGB triple (Rec. 709 weights); for an emitter value this is cd, cd/m² or lux."""
    return float(np.dot(LUMINANCE_WEIGHTS, np.asarray(rgb, float)[..., :3]))


def xy_of_linear_srgb(rgb) -> np.ndarray:
    """CIE 1931 xy of a linear-sRGB triple (for checking rendered colours)."""
    import colour

    XYZ = np.array(colour.models.RGB_COLOURSPACE_sRGB.matrix_RGB_to_XYZ, float) @ np.asarray(rgb, float)[:3]
    return XYZ[:2] / XYZ.sum()


# --------------------------------------------------------------------------------------------
# Specifications
# --------------------------------------------------------------------------------------------

def _vec3(owner: str, name: str, value, *, nonzero: bool = False) -> None:
    try:
        v = [float(c) for c in value]
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be three numbers (x, y, z), got {value!r}") from None
    if len(v) != 3 or not all(math.isfinite(c) for c in v):
        raise ValueError(f"{owner}.{name} must be three finite numbers (x, y, z), got {value!r}")
    if nonzero and math.hypot(*v) == 0.0:
        raise ValueError(f"{owner}.{name} must be a non-zero direction, got {value!r}")


@dataclass(frozen=True)
class Luminaire:
    """One hall lamp: where it hangs, how much light it gives, its colour and its state.

    =====================  =====  ===============  =============================================
    field                  unit   range            meaning
    =====================  =====  ===============  =============================================
    ``kind``               -      point|spot|area  isotropic bulb, high-bay reflector, LED panel
    ``name``               -      -                key suffix in the scene (default: its index)
    ``position_m``         m      -                lamp centre in hall coordinates (z up)
    ``aim``                -      non-zero         spot axis / panel normal (default: down)
    ``flux_lm``            lm     >= 0             rated luminous flux (or give intensity_cd)
    ``intensity_cd``       cd     >= 0             peak (axial) intensity, instead of flux_lm
    ``cct_k``              K      [1000, 25000]    correlated colour temperature (Planckian)
    ``cutoff_deg``         deg    (0, 90]          spot: half-angle where the light ends
    ``beam_deg``           deg    (0, cutoff)      spot: half-angle of the full-intensity core
    ``width_m``            m      > 0              area: panel size along its local x
    ``length_m``           m      > 0              area: panel size along its local y
    ``dimming``            1      [0, 1]           fraction of rated output (1 = full)
    ``failed``             -      -                a dead lamp: emits nothing, stays in the scene
    ``flicker_phase_deg``  deg    -                offset in the flicker waveform (three-phase
                                                   wiring: 0, 240, 120 for L1, L2, L3)
    =====================  =====  ===============  =============================================

    With neither ``flux_lm`` nor ``intensity_cd`` given, the lamp has :data:`DEFAULT_FLUX_LM`.
    """

    kind: Literal["point", "spot", "area"] = field(default="point", metadata={
        "doc": "luminaire type: isotropic point, spot with a cone, or one-sided Lambertian panel"})
    name: str = field(default="", metadata={
        "doc": "name used in the scene key lamp_<name>; empty = the lamp's index"})
    position_m: tuple[float, float, float] = field(default=(0.0, 0.0, 3.5), metadata={
        "unit": "m", "doc": "lamp centre in hall coordinates (z up)"})
    aim: tuple[float, float, float] = field(default=(0.0, 0.0, -1.0), metadata={
        "doc": "direction of the spot axis or the panel normal (normalised here); default straight down"})
    flux_lm: float | None = field(default=None, metadata={
        "unit": "lm", "range": (0.0, None), "doc": "rated luminous flux; give this or intensity_cd"})
    intensity_cd: float | None = field(default=None, metadata={
        "unit": "cd", "range": (0.0, None), "doc": "peak (axial) luminous intensity; give this or flux_lm"})
    cct_k: float = field(default=4000.0, metadata={
        "unit": "K", "range": (1000.0, 25000.0), "doc": "correlated colour temperature on the Planckian locus"})
    cutoff_deg: float = field(default=60.0, metadata={
        "unit": "deg", "gt": 0.0, "range": (None, 90.0), "doc": "spot only: cone half-angle beyond which it is dark"})
    beam_deg: float = field(default=45.0, metadata={
        "unit": "deg", "gt": 0.0, "range": (None, 90.0),
        "doc": "spot only: half-angle of full intensity; falls linearly in angle to 0 at cutoff_deg"})
    width_m: float = field(default=0.6, metadata={"unit": "m", "gt": 0.0, "doc": "area only: panel width (local x)"})
    length_m: float = field(default=0.6, metadata={"unit": "m", "gt": 0.0, "doc": "area only: panel length (local y)"})
    dimming: float = field(default=1.0, metadata={"unit": "1", "range": (0.0, 1.0),
                                                   "doc": "fraction of the rated output"})
    failed: bool = field(default=False, metadata={"doc": "dead lamp: emits nothing (kept so sequences can relight it)"})
    flicker_phase_deg: float = field(default=0.0, metadata={
        "unit": "deg", "doc": "phase offset of this lamp's flicker (three-phase: 0 / 240 / 120 for L1 / L2 / L3)"})

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ValueError(f"Luminaire.kind must be one of {', '.join(_KINDS)}; got {self.kind!r}")
        _check_numbers(self)
        if self.flux_lm is not None and self.intensity_cd is not None:
            raise ValueError("Luminaire.flux_lm and Luminaire.intensity_cd are both set; give one of them")
        if self.kind == "spot" and not self.beam_deg < self.cutoff_deg:
            raise ValueError(f"Luminaire.beam_deg ({self.beam_deg}) must be smaller than "
                             f"Luminaire.cutoff_deg ({self.cutoff_deg})")
        _vec3("Luminaire", "position_m", self.position_m)
        _vec3("Luminaire", "aim", self.aim, nonzero=True)


@dataclass(frozen=True)
class DaylightSpec:
    """Daylight through the hall's windows and skylights: the sun as a directional light plus sky.

    =========================  ====  =============  ===========================================
    field                      unit  range          meaning
    =========================  ====  =============  ===========================================
    ``enabled``                -     -              add sun and sky to the scene
    ``sun_elevation_deg``      deg   [0, 90]        sun height above the horizon
    ``sun_azimuth_deg``        deg   -              direction *to* the sun, from hall +x toward +y
    ``sun_illuminance_lux``    lx    >= 0           direct normal illuminance (clear: 60-100 klx)
    ``sky_illuminance_lux``    lx    >= 0           diffuse horizontal illuminance of the open sky
                                                    (overcast 5-20 klx, clear 10-25 klx)
    ``sun_cct_k``              K     [1000, 25000]  sun colour, Planckian (about 5800 K at noon)
    ``sky_cct_k``              K     [4000, 25000]  sky colour on the CIE daylight locus
    =========================  ====  =============  ===========================================

    The sky is a uniform ``constant`` emitter of luminance E_sky / π, which gives E_sky on an
    unobstructed horizontal plane. It shines from every direction, also from below the horizon, so
    the hall's floor and walls are what keep it out; only openings the hall builder cuts let it in.
    """

    enabled: bool = field(default=False, metadata={"doc": "add sun and sky light"})
    sun_elevation_deg: float = field(default=45.0, metadata={
        "unit": "deg", "range": (0.0, 90.0), "doc": "sun height above the horizon"})
    sun_azimuth_deg: float = field(default=180.0, metadata={
        "unit": "deg", "doc": "direction toward the sun, counter-clockwise from hall +x (seen from above)"})
    sun_illuminance_lux: float = field(default=80000.0, metadata={
        "unit": "lx", "range": (0.0, None), "doc": "illuminance on a plane facing the sun (direct beam only)"})
    sky_illuminance_lux: float = field(default=15000.0, metadata={
        "unit": "lx", "range": (0.0, None), "doc": "diffuse illuminance of the unobstructed sky on a horizontal plane"})
    sun_cct_k: float = field(default=5800.0, metadata={
        "unit": "K", "range": (1000.0, 25000.0), "doc": "colour temperature of the sun (Planckian locus)"})
    sky_cct_k: float = field(default=10000.0, metadata={
        "unit": "K", "range": (4000.0, 25000.0), "doc": "colour temperature of the sky (CIE daylight locus)"})

    def __post_init__(self) -> None:
        _check_numbers(self)

    @property
    def sun_direction(self) -> np.ndarray:
        """Unit vector along which sunlight travels (from the sun into the hall)."""
        el, az = math.radians(self.sun_elevation_deg), math.radians(self.sun_azimuth_deg)
        return -np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


@dataclass(frozen=True)
class LightingSpec:
    """All light in the hall: the lamps, a global dimmer, an optional illuminance target, daylight, flicker.

    ==========================  ====  =========  ==================================================
    field                       unit  range      meaning
    ==========================  ====  =========  ==================================================
    ``lamps``                   -     -          the luminaires
    ``dimming``                 1     [0, 1]     global dimmer on every lamp (not on daylight)
    ``cct_k``                   K     [1000,     if set, every lamp's colour temperature (it
                                      25000]     replaces each lamp's own ``cct_k``)
    ``target_illuminance_lux``  lx    > 0        if set, lamps are scaled so that a lux meter at
                                                 ``target_point_m`` reads this (daylight included)
    ``target_point_m``          m     -          P: the lux meter's position on the work plane
    ``target_normal``           -     non-zero   the work plane's normal at P (default: up)
    ``daylight``                -     -          sun and sky
    ``flicker``                 -     -          mains flicker of all lamps
    ==========================  ====  =========  ==================================================

    The target mode keeps every ratio between lamps (dimming, failures) and scales them together;
    :func:`harness.render.luxmeter.apply_target_illuminance` does it, since it needs a render.
    """

    lamps: tuple[Luminaire, ...] = field(default=(Luminaire(),), metadata={"doc": "the hall's luminaires"})
    dimming: float = field(default=1.0, metadata={"unit": "1", "range": (0.0, 1.0),
                                                   "doc": "global dimmer on all lamps"})
    cct_k: float | None = field(default=None, metadata={
        "unit": "K", "range": (1000.0, 25000.0),
        "doc": "if set, every lamp's colour temperature (replaces each lamp's own cct_k)"})
    target_illuminance_lux: float | None = field(default=None, metadata={
        "unit": "lx", "gt": 0.0, "doc": "E: scale the lamps so that the lux meter at target_point_m reads E"})
    target_point_m: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), metadata={
        "unit": "m", "doc": "P: where the lux meter lies on the work plane"})
    target_normal: tuple[float, float, float] = field(default=(0.0, 0.0, 1.0), metadata={
        "doc": "normal of the work plane at P (the lux meter faces this way)"})
    daylight: DaylightSpec = field(default=DaylightSpec(), metadata={"doc": "sun and sky"})
    flicker: FlickerSpec = field(default=FlickerSpec(), metadata={"doc": "mains flicker of the lamps"})

    def __post_init__(self) -> None:
        _check_numbers(self)
        if self.cct_k is not None:
            # One key for the hall's light colour (what a sweep turns): written into every lamp, so
            # everything downstream (emitters, manifest, cache key) sees one consistent spec.
            object.__setattr__(self, "lamps", tuple(dataclasses.replace(lamp, cct_k=self.cct_k)
                                                    for lamp in self.lamps))
        _vec3("LightingSpec", "target_point_m", self.target_point_m)
        _vec3("LightingSpec", "target_normal", self.target_normal, nonzero=True)
        keys = [lamp_key(lamp, i) for i, lamp in enumerate(self.lamps)]
        dupes = sorted({k for k in keys if keys.count(k) > 1})
        if dupes:
            raise ValueError(f"LightingSpec.lamps: two lamps share the scene key(s) {', '.join(dupes)}; "
                             "give them distinct names")


# --------------------------------------------------------------------------------------------
# Photometry
# --------------------------------------------------------------------------------------------

def spot_effective_solid_angle_sr(cutoff_deg: float, beam_deg: float) -> float:
    """Ω_eff [sr] with Φ = I0 Ω_eff for Mitsuba's ``spot``.

    Mitsuba 3's spot (``src/emitters/spot.cpp``, ``falloff_curve``) has I(θ) = I0 f(θ) with
    f = 1 for θ <= β, f = (α - θ) / (α - β) for β < θ < α (linear in the angle), 0 beyond α
    (β = beam_deg, α = cutoff_deg). Integrating over the sphere::

        Ω_eff = 2π ∫ f(θ) sin θ dθ = 2π [1 - (sin α - sin β) / (α - β)]

    which tends to 2π (1 - cos α), the hard-edged cone, as β -> α.
    """
    a, b = math.radians(cutoff_deg), math.radians(beam_deg)
    if not 0.0 < b < a <= math.pi:
        raise ValueError(f"need 0 < beam_deg < cutoff_deg <= 180, got beam_deg={beam_deg}, cutoff_deg={cutoff_deg}")
    return 2.0 * math.pi * (1.0 - (math.sin(a) - math.sin(b)) / (a - b))


def spot_falloff(theta_deg, cutoff_deg: float, beam_deg: float):
    """Mitsuba's spot falloff f(θ) in [0, 1] (see :func:`spot_effective_solid_angle_sr`)."""
    t = np.radians(np.asarray(theta_deg, float))
    a, b = math.radians(cutoff_deg), math.radians(beam_deg)
    f = np.where(t <= b, 1.0, np.where(t < a, (a - t) / (a - b), 0.0))
    return float(f) if f.ndim == 0 else f


def _lambertian_area_m2(lamp: Luminaire) -> float:
    return lamp.width_m * lamp.length_m


def flux_to_peak_intensity_cd(lamp: Luminaire, flux_lm: float) -> float:
    """Peak (axial) intensity [cd] that a lamp of this kind and shape has at flux ``flux_lm`` [lm]."""
    if lamp.kind == "point":
        return flux_lm / (4.0 * math.pi)
    if lamp.kind == "spot":
        return flux_lm / spot_effective_solid_angle_sr(lamp.cutoff_deg, lamp.beam_deg)
    return flux_lm / math.pi  # one-sided Lambertian panel: Φ = π I0


def rated_flux_lm(lamp: Luminaire) -> float:
    """The lamp's rated luminous flux [lm] (from ``flux_lm``, ``intensity_cd`` or the default)."""
    if lamp.flux_lm is not None:
        return float(lamp.flux_lm)
    if lamp.intensity_cd is None:
        return DEFAULT_FLUX_LM
    return lamp.intensity_cd / flux_to_peak_intensity_cd(lamp, 1.0)


def peak_intensity_cd(lamp: Luminaire) -> float:
    """The lamp's rated peak (axial) intensity [cd], before dimming."""
    if lamp.intensity_cd is not None:
        return float(lamp.intensity_cd)
    return flux_to_peak_intensity_cd(lamp, rated_flux_lm(lamp))


def panel_luminance_cd_m2(lamp: Luminaire) -> float:
    """Rated luminance [cd/m²] of an area lamp: L = Φ / (π A) = I0 / A."""
    if lamp.kind != "area":
        raise ValueError(f"panel_luminance_cd_m2 is for area lamps, this one is {lamp.kind!r}")
    return peak_intensity_cd(lamp) / _lambertian_area_m2(lamp)


# --------------------------------------------------------------------------------------------
# Mitsuba dicts
# --------------------------------------------------------------------------------------------

def lamp_key(lamp: Luminaire, index: int) -> str:
    """Scene-dict key of a lamp: ``lamp_<name>`` or ``lamp_<index:02d>``."""
    return LAMP_KEY_PREFIX + (lamp.name or f"{index:02d}")


def _frame(position, aim) -> np.ndarray:
    """Right-handed to_world whose local +z is ``aim``; local x is horizontal where it can be."""
    z = np.asarray(aim, float)
    z = z / np.linalg.norm(z)
    ref = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, np.asarray(position, float)
    return m


def lamp_multipliers(spec: LightingSpec, *, lamp_scale: float = 1.0,
                     exposure_s: tuple[float, float] | None = None) -> dict[str, float]:
    """Each lamp's factor on its rated output: scale x global and own dimming x failure x flicker.

    ``exposure_s = (t0, t1)`` [s] gives the flicker mean over that exposure window; ``None`` the
    time average (1). Sequences use this (via :func:`frame_parameters`) to relight each frame.
    """
    if not lamp_scale >= 0.0:
        raise ValueError(f"lamp_scale must be >= 0, got {lamp_scale!r}")
    out = {}
    for i, lamp in enumerate(spec.lamps):
        k = lamp_scale * spec.dimming * lamp.dimming * (0.0 if lamp.failed else 1.0)
        if exposure_s is not None and spec.flicker.modulation_depth > 0.0:
            k *= exposure_mean(spec.flicker, exposure_s[0], exposure_s[1], phase_offset_deg=lamp.flicker_phase_deg)
        out[lamp_key(lamp, i)] = k
    return out


def _rgb(value: np.ndarray) -> dict:
    return {"type": "rgb", "value": [float(c) for c in value]}


def _lamp_value(lamp: Luminaire) -> np.ndarray:
    """Rated RGB of the lamp's Mitsuba parameter: intensity [cd] or panel luminance [cd/m²]."""
    q = panel_luminance_cd_m2(lamp) if lamp.kind == "area" else peak_intensity_cd(lamp)
    return cct_to_linear_srgb(lamp.cct_k) * q


def lamp_emitter(lamp: Luminaire, *, multiplier: float = 1.0) -> dict:
    """One lamp as a Mitsuba dict (an area lamp is a ``rectangle`` shape carrying its emitter)."""
    value = _rgb(_lamp_value(lamp) * multiplier)
    if lamp.kind == "point":
        return {"type": "point", "position": [float(c) for c in lamp.position_m], "intensity": value}
    to_world = _frame(lamp.position_m, lamp.aim)
    if lamp.kind == "spot":
        return {"type": "spot", "to_world": to_world, "intensity": value,
                "cutoff_angle": float(lamp.cutoff_deg), "beam_width": float(lamp.beam_deg)}
    # Mitsuba's rectangle spans [-1, 1]^2 and emits toward its local +z only (one-sided panel).
    to_world = to_world @ np.diag([lamp.width_m / 2.0, lamp.length_m / 2.0, 1.0, 1.0])
    # A black diffuser so that the panel sends out exactly its emitted luminance, nothing reflected.
    return {"type": "rectangle", "to_world": to_world,
            "bsdf": {"type": "diffuse", "reflectance": _rgb(np.zeros(3))},
            "emitter": {"type": "area", "radiance": value}}


def daylight_emitters(day: DaylightSpec) -> dict[str, dict]:
    """Sun (``directional``, irradiance in lux) and sky (``constant``, luminance E_sky / π)."""
    if not day.enabled:
        return {}
    out: dict[str, dict] = {}
    if day.sun_illuminance_lux > 0.0:
        out[SUN_KEY] = {"type": "directional", "direction": [float(c) for c in day.sun_direction],
                        "irradiance": _rgb(cct_to_linear_srgb(day.sun_cct_k) * day.sun_illuminance_lux)}
    if day.sky_illuminance_lux > 0.0:
        out[SKY_KEY] = {"type": "constant",
                        "radiance": _rgb(cct_to_linear_srgb(day.sky_cct_k, locus="daylight")
                                         * day.sky_illuminance_lux / math.pi)}
    return out


def emitters(spec: LightingSpec, *, lamp_scale: float = 1.0,
             exposure_s: tuple[float, float] | None = None, daylight: bool = True) -> dict[str, dict]:
    """Every light of the spec as scene-dict entries ``{key: plugin dict}``, ready to merge.

    ============  ====  ======  ==========================================================
    parameter     unit  range   meaning
    ============  ====  ======  ==========================================================
    lamp_scale    1     >= 0    common factor on all lamps (what the target mode solves for)
    exposure_s    s     t0<=t1  exposure window for the flicker mean; None = time average
    daylight      -     -       include sun and sky (False: lamps only, for the lux meter)
    ============  ====  ======  ==========================================================

    Dead and fully dimmed lamps stay in the dict with zero output, so the scene's parameter list
    does not change when a sweep or a sequence turns a lamp off or on.
    """
    mult = lamp_multipliers(spec, lamp_scale=lamp_scale, exposure_s=exposure_s)
    out = {key: lamp_emitter(lamp, multiplier=mult[key])
           for key, lamp in zip(mult, spec.lamps)}
    if daylight:
        out.update(daylight_emitters(spec.daylight))
    return out


def emitter_keys(spec: LightingSpec) -> list[str]:
    """The scene-dict keys :func:`emitters` fills (lamps, then sun and sky where enabled)."""
    return list(emitters(spec).keys())


def frame_parameters(spec: LightingSpec, exposure_s: tuple[float, float] | None, *,
                     lamp_scale: float = 1.0) -> dict[str, list[float]]:
    """``mi.traverse`` keys and RGB values that relight a loaded scene for one frame's exposure.

    Point and spot lamps: ``<key>.intensity.value``; area lamps: ``<key>.emitter.radiance.value``.
    Setting these and calling ``params.update()`` reuses the compiled kernels (mitsuba.md).
    """
    mult = lamp_multipliers(spec, lamp_scale=lamp_scale, exposure_s=exposure_s)
    out = {}
    for (key, k), lamp in zip(mult.items(), spec.lamps):
        suffix = ".emitter.radiance.value" if lamp.kind == "area" else ".intensity.value"
        out[key + suffix] = [float(c) for c in _lamp_value(lamp) * k]
    return out


__all__ = [
    "DEFAULT_FLUX_LM", "LAMP_KEY_PREFIX", "SUN_KEY", "SKY_KEY", "LUMINANCE_WEIGHTS",
    "Luminaire", "DaylightSpec", "LightingSpec", "FlickerSpec",
    "cct_to_xy", "cct_to_linear_srgb", "luminance", "xy_of_linear_srgb",
    "spot_effective_solid_angle_sr", "spot_falloff", "flux_to_peak_intensity_cd", "rated_flux_lm",
    "peak_intensity_cd", "panel_luminance_cd_m2",
    "lamp_key", "lamp_multipliers", "lamp_emitter", "daylight_emitters", "emitters", "emitter_keys",
    "frame_parameters",
]
