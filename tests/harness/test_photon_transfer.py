"""The EMVA 1288 photon-transfer analysis (harness/photon_transfer.py) on the simulated camera.

A simulated camera must reproduce its own parameters through the standard's method
(``shared/notes/metrics.md``). The expected values are the parameters set in the spec.
"""
from __future__ import annotations

import numpy as np
import pytest

from harness.camera.photon_transfer import (
    PhotonTransferFailure,
    analyse_photon_transfer,
    simulate_flat_fields,
    snr_emva,
)
from harness.camera.sensor import (
    QUANTISATION_VARIANCE_DN2,
    CameraSensor,
    dark_noise_e,
    imx273_cmos,
    xci_v3_ccd,
)

#: Required: photon transfer recovers K within 2 %. Over 30 seeds the 128×128, 14-level series
#: below gives a spread of 0.5 % (largest error 1.0 %), so 2 % is a 4σ bound.
GAIN_REL_TOL = 0.02
#: Required: the dark noise within 5 % (spread over 30 seeds: 0.5 %).
DARK_NOISE_REL_TOL = 0.05
#: Required: SNR at three signal levels within 3 % of the EMVA formula.
SNR_REL_TOL = 0.03
#: QE from R / K inherits the error of K.
QE_REL_TOL = 0.02
FLAT_PX = 128


def _levels(spec):
    """Ten levels up to 66 % of saturation (the fit range ends at 70 %) and four beyond."""
    mu_p_sat = spec.full_well_e / spec.quantum_efficiency
    return np.r_[np.linspace(0.04, 0.66, 10), 0.8, 0.95, 1.05, 1.2] * mu_p_sat


@pytest.fixture(scope="module")
def cmos():
    spec = imx273_cmos(width_px=FLAT_PX, height_px=FLAT_PX)
    cam = CameraSensor(spec)
    series = simulate_flat_fields(cam, _levels(spec), seed=2024)
    result = analyse_photon_transfer(series, quantisation_variance_dn2=QUANTISATION_VARIANCE_DN2)
    return spec, cam, series, result


def test_photon_transfer_recovers_the_gain(cmos):
    spec, _, _, res = cmos
    assert res
    assert res.gain_dn_per_e == pytest.approx(spec.gain_dn_per_e, rel=GAIN_REL_TOL)
    assert res.gain_rel_stderr < GAIN_REL_TOL / 2
    assert res.fit_levels.sum() == 10


def test_photon_transfer_recovers_the_dark_noise_and_qe(cmos):
    """σd = sqrt(σ_read² + μd) at the exposure used: read noise plus dark-current shot noise."""
    spec, _, _, res = cmos
    assert not res.dark_noise_is_upper_limit
    assert res.dark_noise_e == pytest.approx(dark_noise_e(spec), rel=DARK_NOISE_REL_TOL)
    assert res.quantum_efficiency == pytest.approx(spec.quantum_efficiency, rel=QE_REL_TOL)
    # Saturation (maximum variance) is the last level below the full well, 0.95·μp.sat: at
    # 1.05·μp.sat the clipped well keeps only read noise.
    assert res.saturation_index == 11
    assert res.saturation_capacity_e == pytest.approx(0.95 * spec.full_well_e, rel=GAIN_REL_TOL)


def test_snr_at_three_levels_matches_the_emva_formula(cmos):
    """SNR = η μp / sqrt(σd² + σq²/K² + η μp) with the spec's η, σd, K and the simulator's σq²."""
    spec, cam, _, _ = cmos
    levels = np.array([40.0, 1500.0, 12000.0])  # read-noise, mid and shot-noise dominated
    series = simulate_flat_fields(cam, levels, seed=99)
    measured = (series.mean_dn - series.dark_mean_dn) / np.sqrt(series.temporal_var_dn2)
    expected = snr_emva(levels, quantum_efficiency=spec.quantum_efficiency, dark_noise_e=dark_noise_e(spec),
                        gain_dn_per_e=spec.gain_dn_per_e, quantisation_variance_dn2=QUANTISATION_VARIANCE_DN2)
    np.testing.assert_allclose(measured, expected, rtol=SNR_REL_TOL)
    assert expected[0] < 6.0 < expected[2]  # the three levels span the SNR curve


def test_fitted_snr_model_follows_the_measured_curve(cmos):
    """The SNR model from the fitted parameters tracks the measurements up to saturation."""
    _, _, _, res = cmos
    below = slice(0, res.saturation_index)
    np.testing.assert_allclose(res.snr[below], res.snr_model[below], rtol=SNR_REL_TOL)


def test_8bit_ccd_dark_noise_is_quantisation_limited():
    """At K = 0.0125 DN/e⁻ the read noise is 0.15 DN: the standard can give only an upper limit."""
    spec = xci_v3_ccd(width_px=64, height_px=64)
    series = simulate_flat_fields(CameraSensor(spec), _levels(spec), seed=5)
    res = analyse_photon_transfer(series, quantisation_variance_dn2=QUANTISATION_VARIANCE_DN2)
    assert res and res.dark_noise_is_upper_limit
    assert res.dark_noise_e > dark_noise_e(spec)


def test_too_few_linear_levels_is_a_falsy_result_with_a_reason():
    spec = imx273_cmos(width_px=32, height_px=32)
    series = simulate_flat_fields(CameraSensor(spec), [20_000.0, 30_000.0], seed=1)  # all saturated
    res = analyse_photon_transfer(series)
    assert isinstance(res, PhotonTransferFailure) and not res
    assert res.reason == "too_few_linear_levels" and "levels" in res.detail


def test_flat_field_series_is_reproducible_and_shaped():
    spec = imx273_cmos(width_px=16, height_px=16)
    cam = CameraSensor(spec)
    a = simulate_flat_fields(cam, [100.0, 200.0], seed=3)
    b = simulate_flat_fields(cam, [100.0, 200.0], seed=3)
    assert np.array_equal(a.temporal_var_dn2, b.temporal_var_dn2) and a.n_pixels == 256
    assert a.exposure_s.shape == (2,) and np.all(a.exposure_s == spec.exposure_s)
    with pytest.raises(ValueError, match="1-D"):
        simulate_flat_fields(cam, [[1.0, 2.0]], seed=0)
