"""Camera sensor simulation: rendered luminance or radiance in, the integer DN image a camera delivers out.

The EMVA 1288 release 4.0 linear camera model (``shared/notes/metrics.md``), per pixel:

1. Optics, the camera equation: sensor irradiance ``E = π L τ / (4 N²) · cos⁴θ`` from scene
   radiance (or luminance) L, f-number N, lens transmittance τ and the field angle θ of the pixel
   (``tan θ = r / f``, r the distance from the principal point; the fall-off is optional).
2. Photons in the exposure ``μp = A E t / (h ν)`` with pixel area A = pitch². Input can be
   *luminance* [cd/m²], what the RGB renderer's Y means (``shared/notes/mitsuba.md``): it is
   turned into radiance with the SI luminous efficacy, 683 lm/W at 540 THz (555.0 nm), i.e. read
   as monochromatic 555 nm light of the same luminance; or *radiance* [W/(m²·sr)] at the spec's
   effective wavelength ``wavelength_nm``. For a broadband scene, the quantum efficiency is then an
   *effective* QE for that light (fill factor included).
3. Electrons ``Poisson(η · PRNU · μp)``, dark electrons ``Poisson(μd)`` with
   ``μd = I_d(T) t``, ``I_d(T) = I_d(T_ref) · 2^((T - T_ref) / T_d)``.
4. The well holds at most ``full_well_e``: the charge is clipped there. Then the readout adds the
   dark offset pattern DSNU [e⁻] and read noise ``Normal(0, σ_read)``. (metrics.md lists the clip
   after the read noise; the well clips charge, and read noise arises after it, so saturated
   pixels still show read noise, as real ones do.)
5. ``× K`` [DN/e⁻], ``+ U(-½, ½)`` (quantisation noise), ``+ black level``, round and clip to
   ``[0, 2^bits - 1]``; uint8 for 8 bits, uint16 otherwise.

Colour cameras are modelled as three co-sited channels (no Bayer mosaic) with their own QE; each
linear-RGB channel of the render is read as the luminance-equivalent [cd/m²] of its band (a white
of luminance Y has R = G = B = Y in linear sRGB). A monochrome camera given an RGB image uses its
luminance Y (Rec. 709 weights, as Mitsuba's ``luminance()``).

Quantisation. The dither ``U(-½, ½)`` followed by rounding makes the mean exactly linear
(E[round(x + U)] = x), but each adds 1/12 DN²: a signal spread over more than about a DN carries
``QUANTISATION_VARIANCE_DN2 = 1/6`` in total, not the 1/12 of an ideal ADC. This is the EMVA
reference simulator's order (package ``emva1288``); everything here that predicts noise uses 1/6.

Randomness. A camera's fixed patterns (DSNU, PRNU) come from its ``serial_seed`` through their
own stream; each frame's temporal noise from the ``seed`` passed to :meth:`CameraSensor.expose`.
The same seeds give bit-identical images.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from scenes.constants import REC709_LUMINANCE_WEIGHTS

__all__ = [
    "LensSpec", "AutoExposureSpec", "CameraSensorSpec", "CameraSensor", "CameraCapture",
    "xci_v3_ccd", "imx273_cmos", "CAMERA_PRESETS", "camera_preset",
    "dark_current_e_per_s", "dark_electrons", "dark_noise_e", "dark_mean_dn", "temporal_noise_dn",
    "QUANTISATION_VARIANCE_DN2", "INPUT_UNITS", "PLANCK_J_S", "SPEED_OF_LIGHT_M_S",
    "LUMINOUS_EFFICACY_LM_PER_W", "LUMINOUS_EFFICACY_FREQUENCY_HZ", "LUMINANCE_WEIGHTS_RGB",
]

PLANCK_J_S = 6.62607015e-34
SPEED_OF_LIGHT_M_S = 299_792_458.0
#: K_cd: the luminous efficacy of monochromatic radiation of 540 THz (SI definition of the candela).
LUMINOUS_EFFICACY_LM_PER_W = 683.0
LUMINOUS_EFFICACY_FREQUENCY_HZ = 540e12
#: Rec. 709 / linear-sRGB luminance weights (Mitsuba's ``luminance()``).
LUMINANCE_WEIGHTS_RGB = REC709_LUMINANCE_WEIGHTS
#: Temporal quantisation variance of the simulated ADC [DN²]: the U(-½, ½) dither (1/12) plus the
#: rounding (1/12), for a signal whose noise spans at least about a DN (see the module docstring).
QUANTISATION_VARIANCE_DN2 = 1.0 / 6.0
#: The units :meth:`CameraSensor.photons` accepts for the input image.
INPUT_UNITS = ("cd/m2", "W/(m2 sr)")

# Stream identifier that keeps the fixed-pattern generator apart from any frame-noise seed.
_FIXED_PATTERN_STREAM = 0x5E7A1
# Auto-exposure meters every 4th pixel in each direction (as camera AE does, on a coarse grid).
_AE_SUBSAMPLE = 4
_AE_BISECTION_STEPS = 60


@dataclass(frozen=True)
class LensSpec:
    """The lens in front of the sensor: what turns scene radiance into sensor irradiance.

    ==================  ======  ==============================================================
    field               unit    meaning
    ==================  ======  ==============================================================
    f_number            1       N of the camera equation E = π L τ / (4 N²)
    transmittance       1       τ, lens transmittance
    focal_length_mm     mm      sets fx = f / pitch for the cos⁴ fall-off
    cos4_falloff        -       apply the natural cos⁴θ vignetting
    principal_point_px  px      (cx, cy) in pixel coordinates (pixel i spans [i, i+1));
                                None = the image centre (W/2, H/2)
    ==================  ======  ==============================================================
    """

    f_number: float = field(default=1.4, metadata={
        "range": (0.7, 32.0), "doc": "f-number N of the camera equation"})
    transmittance: float = field(default=0.9, metadata={
        "gt": 0.0, "range": (None, 1.0), "doc": "lens transmittance τ"})
    focal_length_mm: float = field(default=8.0, metadata={
        "unit": "mm", "gt": 0.0, "range": (None, 1000.0), "doc": "focal length (sets fx for cos⁴)"})
    cos4_falloff: bool = field(default=True, metadata={"doc": "apply cos⁴ fall-off with the field angle"})
    principal_point_px: tuple[float, float] | None = field(default=None, metadata={
        "unit": "px", "doc": "(cx, cy); None = image centre"})


@dataclass(frozen=True)
class AutoExposureSpec:
    """An auto-exposure controller: picks the exposure that gives a target mean DN, clamped.

    ==================  ======  ==============================================================
    field               unit    meaning
    ==================  ======  ==============================================================
    target_mean_dn      DN      mean grey value to reach (black level included)
    min_exposure_s      s       shortest exposure the camera allows
    max_exposure_s      s       longest exposure allowed (e.g. the frame period, or a blur limit)
    ==================  ======  ==============================================================

    The controller is the settled state of a camera's AE loop: it meters the noise-free expected
    image on a coarse grid and solves for the exposure by bisection, so it is deterministic and
    independent of the frame noise.
    """

    target_mean_dn: float = field(default=100.0, metadata={
        "unit": "DN", "gt": 0.0, "doc": "target mean grey value"})
    min_exposure_s: float = field(default=1e-5, metadata={
        "unit": "s", "range": (1e-6, 1.0), "doc": "shortest exposure"})
    max_exposure_s: float = field(default=0.05, metadata={
        "unit": "s", "range": (1e-6, 1.0), "doc": "longest exposure"})

    def __post_init__(self) -> None:
        if self.min_exposure_s > self.max_exposure_s:
            raise ValueError(f"min_exposure_s ({self.min_exposure_s:g} s) exceeds max_exposure_s "
                             f"({self.max_exposure_s:g} s); swap or widen them")


@dataclass(frozen=True)
class CameraSensorSpec:
    """A camera's sensor and electronics, in EMVA 1288 terms (defaults: the XCI-V3-like CCD).

    ========================  ======  ==========================================================
    field                     unit    meaning
    ========================  ======  ==========================================================
    model                     -       label for the manifest
    width_px, height_px       px      sensor resolution (the render must match)
    pitch_um                  µm      pixel pitch; pixel area A = pitch²
    colour                    -       "mono", or "rgb" (three co-sited channels, no mosaic)
    bit_depth                 bit     ADC depth: 8, 10 or 12
    exposure_s                s       exposure time (unless auto-exposure picks it)
    quantum_efficiency        1       η (mono), effective for the scene light
    quantum_efficiency_rgb    1       (η_R, η_G, η_B) for a colour camera
    wavelength_nm             nm      effective wavelength for radiance input [W/(m² sr)]
    full_well_e               e⁻      saturation capacity of the well
    read_noise_e              e⁻      temporal read noise σ (dark noise without dark current)
    dark_current_e_per_s      e⁻/s    dark current at dark_current_ref_c
    dark_current_ref_c        °C      reference temperature of the dark current
    dark_current_doubling_c   °C      temperature rise that doubles the dark current (T_d)
    temperature_c             °C      sensor temperature
    dsnu_e                    e⁻      rms of the dark offset pattern (DSNU)
    prnu_percent              %       rms of the gain pattern (PRNU)
    gain_dn_per_e             DN/e⁻   overall system gain K
    black_level_dn            DN      offset added before the ADC
    serial_seed               -       seeds this camera's fixed patterns (its "serial number")
    lens                      -       :class:`LensSpec`
    auto_exposure             -       :class:`AutoExposureSpec`, or None for a fixed exposure
    ========================  ======  ==========================================================
    """

    model: str = field(default="xci-v3-ccd", metadata={"doc": "label recorded in the manifest"})
    width_px: int = field(default=640, metadata={"unit": "px", "range": (1, 16384), "doc": "image width"})
    height_px: int = field(default=480, metadata={"unit": "px", "range": (1, 16384), "doc": "image height"})
    pitch_um: float = field(default=7.4, metadata={
        "unit": "um", "gt": 0.0, "range": (None, 50.0), "doc": "pixel pitch"})
    colour: Literal["mono", "rgb"] = field(default="mono", metadata={
        "doc": "mono, or rgb: three co-sited channels"})
    bit_depth: Literal[8, 10, 12] = field(default=8, metadata={"unit": "bit", "doc": "ADC depth"})
    exposure_s: float = field(default=0.01, metadata={
        "unit": "s", "range": (1e-6, 1.0), "doc": "exposure time"})
    quantum_efficiency: float = field(default=0.45, metadata={
        "gt": 0.0, "range": (None, 1.0), "doc": "quantum efficiency η (mono)"})
    quantum_efficiency_rgb: tuple[float, ...] = field(default=(0.30, 0.40, 0.25), metadata={
        "doc": "(η_R, η_G, η_B) of a colour camera"})
    wavelength_nm: float = field(default=555.0, metadata={
        "unit": "nm", "range": (200.0, 1200.0), "doc": "effective wavelength for radiance input"})
    full_well_e: float = field(default=20_000.0, metadata={
        "unit": "e-", "gt": 0.0, "range": (None, 1e7), "doc": "full-well capacity"})
    read_noise_e: float = field(default=12.0, metadata={
        "unit": "e-", "range": (0.0, 1e4), "doc": "temporal read noise σ"})
    dark_current_e_per_s: float = field(default=5.0, metadata={
        "unit": "e-/s", "range": (0.0, 1e7), "doc": "dark current at dark_current_ref_c"})
    dark_current_ref_c: float = field(default=25.0, metadata={
        "unit": "degC", "range": (-100.0, 150.0), "doc": "reference temperature of the dark current"})
    dark_current_doubling_c: float = field(default=7.0, metadata={
        "unit": "degC", "gt": 0.0, "range": (None, 50.0), "doc": "doubling temperature T_d"})
    temperature_c: float = field(default=25.0, metadata={
        "unit": "degC", "range": (-100.0, 150.0), "doc": "sensor temperature"})
    dsnu_e: float = field(default=2.0, metadata={
        "unit": "e-", "range": (0.0, 1e5), "doc": "rms dark signal non-uniformity"})
    prnu_percent: float = field(default=0.6, metadata={
        "unit": "%", "range": (0.0, 20.0), "doc": "rms photo response non-uniformity"})
    gain_dn_per_e: float = field(default=0.0125, metadata={
        "unit": "DN/e-", "gt": 0.0, "range": (None, 100.0), "doc": "overall system gain K"})
    black_level_dn: float = field(default=4.0, metadata={
        "unit": "DN", "range": (0.0, None), "doc": "offset added before the ADC"})
    serial_seed: int = field(default=0, metadata={
        "range": (0, 2**63 - 1), "doc": "seed of this camera's DSNU/PRNU patterns"})
    lens: LensSpec = field(default=LensSpec(), metadata={"doc": "the lens"})
    auto_exposure: AutoExposureSpec | None = field(default=None, metadata={
        "doc": "auto-exposure controller; None = fixed exposure_s"})

    def __post_init__(self) -> None:
        problems = []
        qe = self.quantum_efficiency_rgb
        if len(qe) != 3 or not all(0.0 < q <= 1.0 for q in qe):
            problems.append(f"quantum_efficiency_rgb must be three values in (0, 1], got {qe!r}")
        if self.black_level_dn >= self.saturation_dn:
            problems.append(f"black_level_dn ({self.black_level_dn:g}) must lie below the ADC maximum "
                            f"{self.saturation_dn} DN of bit_depth {self.bit_depth}")
        ae = self.auto_exposure
        if ae is not None and not (self.black_level_dn < ae.target_mean_dn < self.saturation_dn):
            problems.append(
                f"auto_exposure.target_mean_dn ({ae.target_mean_dn:g}) must lie between black_level_dn "
                f"({self.black_level_dn:g}) and the ADC maximum {self.saturation_dn} DN (bit_depth "
                f"{self.bit_depth})")
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def saturation_dn(self) -> int:
        """Largest code of the ADC [DN]."""
        return 2 ** int(self.bit_depth) - 1

    @property
    def pixel_area_m2(self) -> float:
        return (self.pitch_um * 1e-6) ** 2

    @property
    def fx_px(self) -> float:
        """Focal length in pixels, f / pitch (8 mm at 7.4 µm: 1081.08 px)."""
        return self.lens.focal_length_mm * 1e3 / self.pitch_um

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of the delivered image: (H, W) or (H, W, 3)."""
        hw = (int(self.height_px), int(self.width_px))
        return hw + (3,) if self.colour == "rgb" else hw


def xci_v3_ccd(**overrides) -> CameraSensorSpec:
    """An XCI-V3-like smart camera: the paper's monochrome 640×480 CCD with 8-bit output.

    Known from the paper and ``shared/notes/paper.md``: Sony XCI-V3, 640×480, monochrome, 8-bit
    images; pitch 7.4 µm (the XCI-V3 class, a 1/3" progressive-scan interline CCD of the ICX424
    kind), an 8 mm lens (fx = 1081 px). Everything else is an **assumption**, no EMVA datasheet of
    this camera being published; values are typical of ICX424-class CCD cameras:

    =======================  ==============  ==================================================
    parameter                value           reasoning
    =======================  ==============  ==================================================
    quantum_efficiency       0.45            ICX424AL peaks near 0.5-0.6 at 500 nm, less for
                                             white light; fill factor included
    full_well_e              20 000 e⁻       7.4 µm interline CCD pixels hold ~20-25 ke⁻
    read_noise_e             12 e⁻           CCD output amplifier at VGA video rates
    dark_current_e_per_s     5 e⁻/s at 25 °C interline CCD at room temperature
    dark_current_doubling_c  7 °C            the CCD rule of thumb (6-8 °C)
    dsnu_e, prnu_percent     2 e⁻, 0.6 %     CCDs have small fixed patterns
    gain_dn_per_e            0.0125 DN/e⁻    full well → 250 DN: the 8-bit range is used fully
    black_level_dn           4 DN            so that read noise is not clipped at 0 DN
    exposure_s               10 ms           within the paper's 4-12 ms acquisition step
    lens                     8 mm f/1.4,     a common C-mount lens; τ = 0.9; cos⁴ on
    =======================  ==============  ==================================================

    With K = 0.0125 DN/e⁻ the read noise is 0.15 DN: the dark image is quantisation-limited, as
    8-bit cameras are. The EMVA photon transfer then gives only an upper limit for the dark noise,
    and its K (fit through the origin) reads about 5 % high: the dark frames, all near one code,
    carry almost no quantisation variance while the bright ones carry 1/6 DN². That is the
    method's limit, not the simulator's. ``overrides`` replace fields (e.g. ``width_px=64``).
    """
    spec = CameraSensorSpec()
    return _replace(spec, overrides)


def imx273_cmos(**overrides) -> CameraSensorSpec:
    """A modern global-shutter CMOS camera of the Sony Pregius IMX273 class, 12-bit monochrome.

    IMX273: 1/2.9", 1440×1080, 3.45 µm pixels, global shutter. The EMVA figures below are
    **assumptions** typical of published EMVA 1288 reports for IMX273/IMX264 cameras (rounded):

    =======================  ==============  ==================================================
    parameter                value           reasoning
    =======================  ==============  ==================================================
    quantum_efficiency       0.65            Pregius mono peaks ~0.7 near 525 nm
    full_well_e              10 500 e⁻       3.45 µm Pregius saturation capacity ~10-11 ke⁻
    read_noise_e             2.4 e⁻          temporal dark noise ~2-2.5 e⁻
    dark_current_e_per_s     3 e⁻/s at 25 °C small; only long exposures see it
    dark_current_doubling_c  6.5 °C          typical for CMOS
    dsnu_e, prnu_percent     1 e⁻, 0.5 %     typical fixed patterns
    gain_dn_per_e            0.375 DN/e⁻     full well → 3938 DN above black (12-bit range)
    black_level_dn           64 DN           a common 12-bit pedestal
    exposure_s               5 ms
    lens                     8 mm f/2.0,     fov_x ≈ 34° on the 4.97 mm wide sensor, close to
                                             the paper camera's 33°; τ = 0.9; cos⁴ on
    =======================  ==============  ==================================================

    The full resolution costs 5× a VGA frame; ``overrides`` can set a centre ROI (``width_px``,
    ``height_px``; the field of view then narrows, as on the real camera).
    """
    spec = CameraSensorSpec(
        model="imx273-cmos", width_px=1440, height_px=1080, pitch_um=3.45, bit_depth=12,
        exposure_s=0.005, quantum_efficiency=0.65, quantum_efficiency_rgb=(0.45, 0.55, 0.40),
        full_well_e=10_500.0, read_noise_e=2.4, dark_current_e_per_s=3.0, dark_current_doubling_c=6.5,
        dsnu_e=1.0, prnu_percent=0.5, gain_dn_per_e=0.375, black_level_dn=64.0,
        lens=LensSpec(f_number=2.0, transmittance=0.9, focal_length_mm=8.0))
    return _replace(spec, overrides)


def _replace(spec: CameraSensorSpec, overrides: dict) -> CameraSensorSpec:
    return dataclasses.replace(spec, **overrides) if overrides else spec


#: name -> preset factory (plain registry; :func:`camera_preset` lists the names on a miss).
CAMERA_PRESETS = {"xci-v3-ccd": xci_v3_ccd, "imx273-cmos": imx273_cmos}


def camera_preset(name: str, **overrides) -> CameraSensorSpec:
    """The preset ``name`` (see :data:`CAMERA_PRESETS`) with ``overrides`` applied."""
    try:
        factory = CAMERA_PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown camera preset {name!r}; known: {', '.join(CAMERA_PRESETS)}") from None
    return factory(**overrides)


def dark_current_e_per_s(spec: CameraSensorSpec) -> float:
    """Dark current at the sensor temperature [e⁻/s]: doubles every ``dark_current_doubling_c``."""
    return spec.dark_current_e_per_s * 2.0 ** (
        (spec.temperature_c - spec.dark_current_ref_c) / spec.dark_current_doubling_c)


def dark_electrons(spec: CameraSensorSpec, exposure_s: float | None = None) -> float:
    """Mean dark electrons μd in one exposure [e⁻]."""
    t = spec.exposure_s if exposure_s is None else float(exposure_s)
    return dark_current_e_per_s(spec) * t


def dark_noise_e(spec: CameraSensorSpec, exposure_s: float | None = None) -> float:
    """EMVA temporal dark noise σd [e⁻]: read noise and dark-current shot noise, sqrt(σ_read² + μd)."""
    return math.sqrt(spec.read_noise_e**2 + dark_electrons(spec, exposure_s))


def dark_mean_dn(spec: CameraSensorSpec, exposure_s: float | None = None) -> float:
    """Mean dark signal μy.dark [DN] (black level plus dark current), before ADC clipping."""
    return spec.black_level_dn + spec.gain_dn_per_e * dark_electrons(spec, exposure_s)


def temporal_noise_dn(spec: CameraSensorSpec, mean_dn, *, exposure_s: float | None = None):
    """Expected temporal noise σy [DN] of a pixel whose mean grey value is ``mean_dn`` [DN].

    EMVA 1288: ``σy² = K² σd² + σq² + K (μy - μy.dark)`` with σd from :func:`dark_noise_e` and
    σq² = :data:`QUANTISATION_VARIANCE_DN2`. Valid between the dark level and saturation
    (clipping at the full well or the ADC range removes noise). Vectorised over ``mean_dn``.
    Compare render noise with it in DN ("render noise should stay below a third of this").
    """
    k = spec.gain_dn_per_e
    signal_dn = np.clip(np.asarray(mean_dn, dtype=float) - dark_mean_dn(spec, exposure_s), 0.0, None)
    var = k * k * dark_noise_e(spec, exposure_s) ** 2 + QUANTISATION_VARIANCE_DN2 + k * signal_dn
    return np.sqrt(var)


@dataclass(frozen=True, eq=False)
class CameraCapture:
    """One delivered frame and the settings it was taken with.

    ==============  ======  ================================================================
    attribute       unit    meaning
    ==============  ======  ================================================================
    image_dn        DN      (H, W) or (H, W, 3) uint8 (8-bit) / uint16 (10, 12-bit)
    exposure_s      s       exposure actually used (auto-exposure's choice if it was on)
    bit_depth       bit     ADC depth; saturation at 2**bit_depth - 1
    seed            -       the frame-noise seed
    serial_seed     -       the camera's fixed-pattern seed
    auto_exposed    -       whether auto-exposure chose exposure_s
    ==============  ======  ================================================================
    """

    image_dn: np.ndarray
    exposure_s: float
    bit_depth: int
    seed: int
    serial_seed: int
    auto_exposed: bool = False

    @property
    def saturation_dn(self) -> int:
        return 2 ** int(self.bit_depth) - 1


class CameraSensor:
    """One simulated camera: a :class:`CameraSensorSpec` with its fixed patterns drawn once.

    ===================  ==============================================================
    method               does
    ===================  ==============================================================
    photons(image)       mean photons per pixel μp from a luminance/radiance image
    expose(mu_p, seed)   the EMVA noise chain: μp → integer DN image
    capture(image, seed) both, with auto-exposure when the spec has it → CameraCapture
    expected_dn(image)   noise-free mean DN per pixel (fixed patterns and clipping included)
    auto_exposure_s      the exposure auto-exposure would choose for an image
    ===================  ==============================================================

    Attributes ``prnu_gain`` (1 + PRNU, relative) and ``dsnu_e`` [e⁻] hold the fixed patterns;
    ``relative_illumination`` the cos⁴ map (ones when off).
    """

    def __init__(self, spec: CameraSensorSpec):
        self.spec = spec
        shape = spec.shape
        ss = np.random.SeedSequence(spec.serial_seed, spawn_key=(_FIXED_PATTERN_STREAM,))
        rng = np.random.default_rng(ss)
        # A gain below zero is unphysical; at PRNU ≤ 20 % it never happens in practice.
        self.prnu_gain = np.clip(1.0 + spec.prnu_percent / 100.0 * rng.standard_normal(shape), 0.0, None)
        self.dsnu_e = spec.dsnu_e * rng.standard_normal(shape)
        self.relative_illumination = self._relative_illumination()
        self._qe = (np.asarray(spec.quantum_efficiency_rgb, dtype=float) if spec.colour == "rgb"
                    else float(spec.quantum_efficiency))
        # Sensor irradiance per unit scene radiance, per pixel (camera equation with fall-off).
        lens = spec.lens
        optics = math.pi * lens.transmittance / (4.0 * lens.f_number**2) * self.relative_illumination
        self._optics = optics[..., None] if spec.colour == "rgb" else optics

    def _relative_illumination(self) -> np.ndarray:
        s = self.spec
        h, w = int(s.height_px), int(s.width_px)
        if not s.lens.cos4_falloff:
            return np.ones((h, w))
        cx, cy = s.lens.principal_point_px if s.lens.principal_point_px is not None else (w / 2.0, h / 2.0)
        u = np.arange(w) + 0.5 - cx
        v = np.arange(h) + 0.5 - cy
        r2 = (u[None, :] ** 2 + v[:, None] ** 2) / s.fx_px**2  # tan²θ
        return 1.0 / (1.0 + r2) ** 2  # cos⁴θ = 1 / (1 + tan²θ)²

    # -- optics -----------------------------------------------------------------------------
    def _scene_image(self, image) -> np.ndarray:
        s = self.spec
        img = np.asarray(image, dtype=float)
        hw = (int(s.height_px), int(s.width_px))
        if img.ndim == 3 and img.shape[2] == 3 and s.colour == "mono":
            img = img @ np.asarray(LUMINANCE_WEIGHTS_RGB)
        if img.shape != s.shape:
            want = f"{hw} or {hw + (3,)}" if s.colour == "mono" else f"{hw + (3,)} (linear RGB)"
            raise ValueError(f"image of shape {img.shape} does not fit camera {s.model!r}: it needs {want}; "
                             "render at the camera's width_px x height_px")
        if not np.all(np.isfinite(img)):
            raise ValueError("image holds NaN or inf; the renderer output is broken")
        # Reconstruction filters with negative lobes leave tiny negative values: no light.
        return np.maximum(img, 0.0)

    def photons(self, image, *, exposure_s: float | None = None, input_unit: str = "cd/m2") -> np.ndarray:
        """Mean photons per pixel μp in the exposure, from a scene image.

        ===========  =============  ========================================================
        argument     unit           meaning
        ===========  =============  ========================================================
        image        input_unit     (H, W) or (H, W, 3) linear render; mono cameras take Y
        exposure_s   s              default: the spec's exposure
        input_unit   -              "cd/m2" (luminance; 683 lm/W at 555 nm) or
                                    "W/(m2 sr)" (radiance at the spec's wavelength_nm)
        ===========  =============  ========================================================
        """
        t = self.spec.exposure_s if exposure_s is None else float(exposure_s)
        return self._scene_image(image) * (self._optics * self._photons_per_joule_m2(input_unit) * t)

    def _photons_per_joule_m2(self, input_unit: str) -> float:
        """Photons per pixel per (W/m² · s) of sensor irradiance, or per (lx · s) for luminance."""
        a = self.spec.pixel_area_m2
        if input_unit == "cd/m2":
            return a / (LUMINOUS_EFFICACY_LM_PER_W * PLANCK_J_S * LUMINOUS_EFFICACY_FREQUENCY_HZ)
        if input_unit == "W/(m2 sr)":
            return a * self.spec.wavelength_nm * 1e-9 / (PLANCK_J_S * SPEED_OF_LIGHT_M_S)
        raise ValueError(f"unknown input_unit {input_unit!r}; known: {', '.join(INPUT_UNITS)}")

    # -- electronics ------------------------------------------------------------------------
    def expose(self, mu_p, *, seed: int, exposure_s: float | None = None) -> np.ndarray:
        """The EMVA 1288 noise chain: mean photons per pixel → the integer DN image.

        ``mu_p`` [photons] broadcasts to the sensor shape (a scalar gives a flat field, as in the
        EMVA measurement, which illuminates the bare sensor). ``exposure_s`` sets the dark current
        only (μp already holds the exposure). ``seed`` picks the temporal noise.
        """
        s = self.spec
        shape = s.shape
        t = s.exposure_s if exposure_s is None else float(exposure_s)
        mu_p = np.asarray(mu_p, dtype=float)
        if not np.all(np.isfinite(mu_p)) or np.any(mu_p < 0.0):
            raise ValueError("mu_p must be finite photon counts >= 0")
        rng = np.random.default_rng(seed)
        mu_e = np.broadcast_to(self._qe * self.prnu_gain * mu_p, shape)
        charge = rng.poisson(mu_e).astype(np.float64)
        mu_d = dark_electrons(s, t)
        if mu_d > 0.0:
            charge += rng.poisson(mu_d, size=shape)
        np.minimum(charge, s.full_well_e, out=charge)
        charge += self.dsnu_e
        if s.read_noise_e > 0.0:
            charge += s.read_noise_e * rng.standard_normal(shape)
        dn = charge * s.gain_dn_per_e
        dn += rng.uniform(-0.5, 0.5, size=shape)
        dn += s.black_level_dn
        np.rint(dn, out=dn)
        np.clip(dn, 0.0, s.saturation_dn, out=dn)
        return dn.astype(np.uint8 if s.bit_depth == 8 else np.uint16)

    def _expected_from_photons(self, mu_p, exposure_s: float, sl=(Ellipsis,)) -> np.ndarray:
        s = self.spec
        charge = self._qe * self.prnu_gain[sl] * mu_p + dark_electrons(s, exposure_s)
        np.minimum(charge, s.full_well_e, out=charge)
        dn = (charge + self.dsnu_e[sl]) * s.gain_dn_per_e + s.black_level_dn
        return np.clip(dn, 0.0, s.saturation_dn)

    def expected_dn(self, image, *, exposure_s: float | None = None, input_unit: str = "cd/m2") -> np.ndarray:
        """Noise-free mean DN per pixel [DN, float]: fixed patterns, full well and ADC range included.

        Linear in the image below saturation, so it also carries render noise into DN: the DN
        noise of a render is ``(expected_dn(render_a) - expected_dn(render_b)) / sqrt(2)``.
        """
        t = self.spec.exposure_s if exposure_s is None else float(exposure_s)
        return self._expected_from_photons(self.photons(image, exposure_s=t, input_unit=input_unit), t)

    def auto_exposure_s(self, image, *, input_unit: str = "cd/m2") -> float:
        """The exposure [s] at which the noise-free mean DN of ``image`` meets the AE target, clamped.

        Uses the spec's :class:`AutoExposureSpec` (its defaults if the spec has none). The mean DN
        rises monotonically with exposure, so bisection in log-exposure finds it; a scene too dark
        for ``max_exposure_s`` gets ``max_exposure_s``, one too bright ``min_exposure_s``.
        """
        ae = self.spec.auto_exposure or AutoExposureSpec()
        sl = (slice(None, None, _AE_SUBSAMPLE), slice(None, None, _AE_SUBSAMPLE))
        rate = self.photons(image, exposure_s=1.0, input_unit=input_unit)[sl]  # photons per second

        def mean_dn(t: float) -> float:
            return float(self._expected_from_photons(rate * t, t, sl).mean())

        lo, hi = math.log(ae.min_exposure_s), math.log(ae.max_exposure_s)
        if mean_dn(ae.max_exposure_s) <= ae.target_mean_dn:
            return ae.max_exposure_s
        if mean_dn(ae.min_exposure_s) >= ae.target_mean_dn:
            return ae.min_exposure_s
        for _ in range(_AE_BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            if mean_dn(math.exp(mid)) < ae.target_mean_dn:
                lo = mid
            else:
                hi = mid
        return math.exp(0.5 * (lo + hi))

    def capture(self, image, *, seed: int, exposure_s: float | None = None,
                input_unit: str = "cd/m2") -> CameraCapture:
        """Take one frame of a rendered ``image`` (see :meth:`photons` for its units).

        The exposure is ``exposure_s`` if given, else auto-exposure's choice if the spec has
        ``auto_exposure``, else the spec's ``exposure_s``.
        """
        auto = exposure_s is None and self.spec.auto_exposure is not None
        if auto:
            t = self.auto_exposure_s(image, input_unit=input_unit)
        else:
            t = self.spec.exposure_s if exposure_s is None else float(exposure_s)
        mu_p = self.photons(image, exposure_s=t, input_unit=input_unit)
        return CameraCapture(self.expose(mu_p, seed=seed, exposure_s=t), t, int(self.spec.bit_depth),
                             int(seed), int(self.spec.serial_seed), auto)
