"""The EMVA 1288 photon-transfer analysis: a camera's gain, dark noise, QE and SNR from flat fields.

Release 4.0 linear method: at each illumination level take two flat-field frames A, B and two dark
frames; the temporal variance comes from their difference, which cancels the fixed patterns::

    μy  = mean(A + B) / 2,    σy² = var(A - B) / 2         (and the same for the dark pair)

* gain K: slope of ``σy² - σy.dark²`` against ``μy - μy.dark`` through the origin, fitted from the
  first level up to 70 % of saturation; saturation is the level of maximum temporal variance;
* responsivity R: slope of ``μy - μy.dark`` against μp over the same range; QE ``η = R / K``;
* dark noise: ``σd = sqrt(σy.dark² - σq²) / K`` at the shortest exposure; below 0.24 DN² the
  dark variance is quantisation-limited and is replaced by 0.24 DN², making σd an upper limit
  (the rule of the EMVA reference implementation, package ``emva1288``);
* SNR: measured ``(μy - μy.dark) / σy``, and the model ``η μp / sqrt(σd² + σq²/K² + η μp)``.

σq² is 1/12 DN² for an ideal ADC (the standard's value, the default here); the simulator in
:mod:`harness.camera.sensor` adds a dither as well and carries 1/6 DN²
(:data:`harness.camera.sensor.QUANTISATION_VARIANCE_DN2`): pass that when analysing it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.camera.sensor import CameraSensor

__all__ = ["FlatFieldSeries", "PhotonTransferResult", "PhotonTransferFailure", "simulate_flat_fields",
           "analyse_photon_transfer", "snr_emva", "EMVA_QUANTISATION_VARIANCE_DN2",
           "EMVA_MIN_DARK_VARIANCE_DN2", "EMVA_LINEAR_FRACTION"]

#: σq² of an ideal rounding ADC [DN²], as EMVA 1288 uses it.
EMVA_QUANTISATION_VARIANCE_DN2 = 1.0 / 12.0
#: Dark variance below which the dark noise is quantisation-limited [DN²] (emva1288 package).
EMVA_MIN_DARK_VARIANCE_DN2 = 0.24
#: Upper end of the fit range for K and R, as a share of the saturation signal (EMVA 1288 R4).
EMVA_LINEAR_FRACTION = 0.7


@dataclass(frozen=True, eq=False)
class FlatFieldSeries:
    """Photon-transfer measurements, one entry per illumination level (arrays of shape (L,)).

    ======================  =========  =========================================================
    attribute               unit       meaning
    ======================  =========  =========================================================
    mu_p                    photons    mean photons per pixel in the exposure
    exposure_s              s          exposure time of the level
    mean_dn                 DN         μy, mean of the bright pair
    temporal_var_dn2        DN²        σy², half the variance of the pair's difference
    dark_mean_dn            DN         μy.dark
    dark_temporal_var_dn2   DN²        σy.dark²
    n_pixels                1          pixels per frame
    ======================  =========  =========================================================
    """

    mu_p: np.ndarray
    exposure_s: np.ndarray
    mean_dn: np.ndarray
    temporal_var_dn2: np.ndarray
    dark_mean_dn: np.ndarray
    dark_temporal_var_dn2: np.ndarray
    n_pixels: int


@dataclass(frozen=True, eq=False)
class PhotonTransferResult:
    """What the photon-transfer analysis measured (truthy; compare :class:`PhotonTransferFailure`).

    ===========================  =========  =================================================
    attribute                    unit       meaning
    ===========================  =========  =================================================
    gain_dn_per_e                DN/e⁻      K
    gain_rel_stderr              1          standard error of K from the fit residuals, relative
    responsivity_dn_per_photon   DN/p       R
    quantum_efficiency           1          η = R / K
    dark_noise_e                 e⁻         σd at the shortest exposure
    dark_noise_dn                DN         K σd
    dark_noise_is_upper_limit    -          dark variance was quantisation-limited (< 0.24 DN²)
    saturation_index             -          level of maximum temporal variance
    saturation_capacity_e        e⁻         (μy.sat - μy.dark) / K
    fit_levels                   -          bool (L,): the levels used for K and R
    snr                          1          measured SNR per level
    snr_model                    1          EMVA SNR from the fitted K, η, σd at each μp
    quantisation_variance_dn2    DN²        σq² used
    ===========================  =========  =================================================
    """

    gain_dn_per_e: float
    gain_rel_stderr: float
    responsivity_dn_per_photon: float
    quantum_efficiency: float
    dark_noise_e: float
    dark_noise_dn: float
    dark_noise_is_upper_limit: bool
    saturation_index: int
    saturation_capacity_e: float
    fit_levels: np.ndarray
    snr: np.ndarray
    snr_model: np.ndarray
    quantisation_variance_dn2: float

    def __bool__(self) -> bool:
        return True


@dataclass(frozen=True)
class PhotonTransferFailure:
    """No result: ``reason`` is a stable code, ``detail`` one sentence with the numbers."""

    reason: str
    detail: str = ""

    def __bool__(self) -> bool:
        return False


def snr_emva(mu_p, *, quantum_efficiency: float, dark_noise_e: float, gain_dn_per_e: float,
             quantisation_variance_dn2: float = EMVA_QUANTISATION_VARIANCE_DN2):
    """EMVA 1288 SNR of the linear model: ``η μp / sqrt(σd² + σq²/K² + η μp)`` (vectorised in μp).

    ==========================  =======  =====================================
    argument                    unit     meaning
    ==========================  =======  =====================================
    mu_p                        photons  mean photons per pixel
    quantum_efficiency          1        η
    dark_noise_e                e⁻       σd (read noise and dark shot noise)
    gain_dn_per_e               DN/e⁻    K
    quantisation_variance_dn2   DN²      σq²
    ==========================  =======  =====================================
    """
    mu_e = quantum_efficiency * np.asarray(mu_p, dtype=float)
    return mu_e / np.sqrt(dark_noise_e**2 + quantisation_variance_dn2 / gain_dn_per_e**2 + mu_e)


def simulate_flat_fields(sensor: CameraSensor, mu_p, *, exposure_s=None, seed: int = 0) -> FlatFieldSeries:
    """Take the EMVA flat-field and dark pairs on a simulated camera at each photon level.

    ==========  =======  ================================================================
    argument    unit     meaning
    ==========  =======  ================================================================
    sensor               the camera (its whole sensor is illuminated uniformly)
    mu_p        photons  mean photons per pixel per level, shape (L,)
    exposure_s  s        scalar or (L,); default the spec's (levels then vary irradiance,
                         EMVA's preferred way, and the dark current stays constant)
    seed                 seeds all 4 L frames (each frame its own derived seed)
    ==========  =======  ================================================================
    """
    levels = np.atleast_1d(np.asarray(mu_p, dtype=float))
    if levels.ndim != 1:
        raise ValueError(f"mu_p must be a 1-D array of levels, got shape {levels.shape}")
    t = sensor.spec.exposure_s if exposure_s is None else exposure_s
    exp = np.broadcast_to(np.asarray(t, dtype=float), levels.shape).copy()
    frame_seeds = np.random.SeedSequence(seed).generate_state(4 * levels.size, dtype=np.uint64)
    out = np.empty((4, levels.size))
    for i, (mp, te) in enumerate(zip(levels, exp)):
        a, b, da, db = (sensor.expose(m, seed=int(frame_seeds[4 * i + j]), exposure_s=te).astype(np.float64)
                        for j, m in enumerate((mp, mp, 0.0, 0.0)))
        out[:, i] = (0.5 * (a.mean() + b.mean()), 0.5 * np.var(a - b),
                     0.5 * (da.mean() + db.mean()), 0.5 * np.var(da - db))
    n = int(np.prod(sensor.spec.shape))
    return FlatFieldSeries(levels, exp, out[0], out[1], out[2], out[3], n)


def analyse_photon_transfer(series: FlatFieldSeries, *,
                            quantisation_variance_dn2: float = EMVA_QUANTISATION_VARIANCE_DN2,
                            linear_fraction: float = EMVA_LINEAR_FRACTION,
                            min_fit_levels: int = 3) -> PhotonTransferResult | PhotonTransferFailure:
    """Gain K, responsivity, QE, dark noise and SNR from a :class:`FlatFieldSeries` (EMVA 1288 R4).

    Returns a :class:`PhotonTransferFailure` (falsy) when fewer than ``min_fit_levels`` levels
    lie in the linear range or the fitted gain is not positive.
    """
    signal = series.mean_dn - series.dark_mean_dn
    var = series.temporal_var_dn2 - series.dark_temporal_var_dn2
    sat = int(np.argmax(series.temporal_var_dn2))
    fit = (signal > 0.0) & (signal <= linear_fraction * signal[sat]) & (np.arange(signal.size) <= sat)
    n_fit = int(fit.sum())
    if n_fit < min_fit_levels:
        return PhotonTransferFailure(
            "too_few_linear_levels",
            f"{n_fit} of {signal.size} levels lie between 0 and {linear_fraction:.0%} of the saturation "
            f"signal ({signal[sat]:.4g} DN at level {sat}); need {min_fit_levels}: add darker levels")
    x, y = signal[fit], var[fit]
    k = float(np.dot(x, y) / np.dot(x, x))
    if not k > 0.0:
        return PhotonTransferFailure("gain_not_positive", f"fitted K = {k:.4g} DN/e-")
    resid = y - k * x
    k_se = math.sqrt(float(np.dot(resid, resid)) / max(n_fit - 1, 1) / float(np.dot(x, x))) / k
    mp = series.mu_p[fit]
    r = float(np.dot(mp, x) / np.dot(mp, mp))

    shortest = series.exposure_s == series.exposure_s.min()
    dark_var = float(series.dark_temporal_var_dn2[shortest].mean())
    upper = dark_var < EMVA_MIN_DARK_VARIANCE_DN2
    dark_var = max(dark_var, EMVA_MIN_DARK_VARIANCE_DN2) if upper else dark_var
    dark_dn = math.sqrt(max(dark_var - quantisation_variance_dn2, 0.0))
    qe = r / k
    with np.errstate(divide="ignore", invalid="ignore"):
        snr = np.where(series.temporal_var_dn2 > 0.0, signal / np.sqrt(series.temporal_var_dn2), 0.0)
    model = snr_emva(series.mu_p, quantum_efficiency=qe, dark_noise_e=dark_dn / k, gain_dn_per_e=k,
                     quantisation_variance_dn2=quantisation_variance_dn2)
    return PhotonTransferResult(
        gain_dn_per_e=k, gain_rel_stderr=k_se, responsivity_dn_per_photon=r, quantum_efficiency=qe,
        dark_noise_e=dark_dn / k, dark_noise_dn=dark_dn, dark_noise_is_upper_limit=bool(upper),
        saturation_index=sat, saturation_capacity_e=float(signal[sat] / k), fit_levels=fit,
        snr=snr, snr_model=model, quantisation_variance_dn2=float(quantisation_variance_dn2))
