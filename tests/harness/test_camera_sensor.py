"""The EMVA 1288 camera simulator (harness/camera_sensor.py) against the model it implements."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from scenes.constants import REC709_LUMINANCE_WEIGHTS

from harness.camera.sensor import (
    LUMINOUS_EFFICACY_FREQUENCY_HZ,
    PLANCK_J_S,
    SPEED_OF_LIGHT_M_S,
    AutoExposureSpec,
    CameraSensor,
    CameraSensorSpec,
    LensSpec,
    camera_preset,
    dark_current_e_per_s,
    dark_electrons,
    dark_mean_dn,
    imx273_cmos,
    temporal_noise_dn,
    xci_v3_ccd,
)

#: Closed-form optics and unit conversions are exact up to round-off.
EXACT_REL_TOL = 1e-12
#: Mean DN against a straight line through the origin in exposure (EMVA linearity), relative.
#: The noise of a 64×64 mean is ~1e-4 of the signal; the model itself is exactly linear.
LINEARITY_REL_TOL = 2e-3
#: Predicted temporal noise σy against the pair-difference estimate on 128×128 pixels
#: (relative standard error of σ from 16384 differences ≈ 0.55 %).
NOISE_REL_TOL = 0.03
#: Auto-exposure meets its target in the noise-free expectation [DN].
AE_TARGET_TOL_DN = 0.01


def _small(spec_fn=imx273_cmos, n=64, **kw) -> CameraSensorSpec:
    return spec_fn(width_px=n, height_px=n, **kw)


def _flat(spec: CameraSensorSpec, value: float) -> np.ndarray:
    return np.full(spec.shape, float(value))


# -- optics: the camera equation ---------------------------------------------------------------

def test_camera_equation_gives_the_hand_computed_photon_count():
    """100 cd/m², f/2, τ = 1, 5 µm, 10 ms: E = π·100/16 lx → /683 W/m² → ·A·t/(h·540 THz) photons."""
    spec = CameraSensorSpec(width_px=4, height_px=4, pitch_um=5.0,
                            lens=LensSpec(f_number=2.0, transmittance=1.0, cos4_falloff=False))
    mu_p = CameraSensor(spec).photons(_flat(spec, 100.0), exposure_s=0.01)
    e_w_m2 = math.pi * 100.0 / (4 * 2.0**2) / 683.0
    expected = e_w_m2 * (5e-6) ** 2 * 0.01 / (PLANCK_J_S * LUMINOUS_EFFICACY_FREQUENCY_HZ)
    assert expected == pytest.approx(20087.0, rel=1e-4)  # the number worked out on paper
    np.testing.assert_allclose(mu_p, expected, rtol=EXACT_REL_TOL)


def test_luminance_and_radiance_inputs_agree_at_555_nm():
    """683 cd/m² of 540 THz light is 1 W/(m²·sr): both input units give the same photons."""
    lam_nm = SPEED_OF_LIGHT_M_S / LUMINOUS_EFFICACY_FREQUENCY_HZ * 1e9  # 555.016 nm
    spec = _small(xci_v3_ccd, 8, wavelength_nm=lam_nm)
    cam = CameraSensor(spec)
    np.testing.assert_allclose(cam.photons(_flat(spec, 683.0)),
                               cam.photons(_flat(spec, 1.0), input_unit="W/(m2 sr)"), rtol=EXACT_REL_TOL)
    with pytest.raises(ValueError, match="cd/m2"):
        cam.photons(_flat(spec, 1.0), input_unit="lux")


def test_cos4_falloff_follows_the_field_angle():
    """Relative illumination cos⁴θ with tan θ = r / fx, from an off-centre principal point."""
    lens = LensSpec(focal_length_mm=4.0, principal_point_px=(20.0, 10.0))
    spec = _small(xci_v3_ccd, 32, lens=lens)
    ri = CameraSensor(spec).relative_illumination
    fx = 4.0e3 / spec.pitch_um
    for (row, col) in [(0, 0), (31, 31), (10, 20), (5, 30)]:
        r = math.hypot(col + 0.5 - 20.0, row + 0.5 - 10.0)
        assert ri[row, col] == pytest.approx(math.cos(math.atan(r / fx)) ** 4, rel=EXACT_REL_TOL)
    off = CameraSensor(dataclasses.replace(spec, lens=dataclasses.replace(lens, cos4_falloff=False)))
    assert np.all(off.relative_illumination == 1.0)


def test_rgb_input_for_mono_uses_luminance_and_colour_uses_per_channel_qe():
    """A mono camera sees Y = 0.2127 R + 0.7152 G + 0.0722 B; an RGB camera each channel's QE."""
    spec = _small(xci_v3_ccd, 16)
    cam = CameraSensor(spec)
    rgb = np.random.default_rng(1).uniform(0, 50, spec.shape + (3,))
    y = rgb @ np.array(REC709_LUMINANCE_WEIGHTS)
    np.testing.assert_allclose(cam.photons(rgb), cam.photons(y), rtol=EXACT_REL_TOL)

    cspec = _small(xci_v3_ccd, 16, colour="rgb", prnu_percent=0.0, dsnu_e=0.0, dark_current_e_per_s=0.0)
    ccam = CameraSensor(cspec)
    signal = ccam.expected_dn(_flat(cspec, 20.0)) - cspec.black_level_dn
    ratio = signal[..., :] / signal[..., 1:2]
    qe = np.array(cspec.quantum_efficiency_rgb)
    np.testing.assert_allclose(ratio, np.broadcast_to(qe / qe[1], ratio.shape), rtol=1e-9)
    cap = ccam.capture(_flat(cspec, 20.0), seed=3)
    assert cap.image_dn.shape == (16, 16, 3) and cap.image_dn.dtype == np.uint8
    with pytest.raises(ValueError, match="linear RGB"):
        ccam.capture(np.full((16, 16), 20.0), seed=0)


def test_wrong_shape_or_nan_images_are_refused():
    spec = _small(xci_v3_ccd, 16)
    cam = CameraSensor(spec)
    with pytest.raises(ValueError, match="width_px"):
        cam.capture(np.ones((15, 16)), seed=0)
    bad = np.ones((16, 16))
    bad[3, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        cam.capture(bad, seed=0)
    with pytest.raises(ValueError, match="mu_p"):
        cam.expose(-1.0, seed=0)


# -- electronics -------------------------------------------------------------------------------

@pytest.mark.parametrize("spec_fn,bits,dtype", [(xci_v3_ccd, 8, np.uint8), (imx273_cmos, 12, np.uint16)])
def test_presets_deliver_integer_images_in_their_adc_range(spec_fn, bits, dtype):
    spec = _small(spec_fn, 32)
    cap = CameraSensor(spec).capture(_flat(spec, 1e4), seed=0)  # far beyond saturation
    assert cap.image_dn.dtype == dtype and cap.bit_depth == bits
    assert cap.image_dn.max() <= 2**bits - 1
    assert cap.exposure_s == spec.exposure_s and not cap.auto_exposed
    ten = CameraSensor(_small(spec_fn, 8, bit_depth=10)).capture(np.zeros((8, 8)), seed=0)
    assert ten.image_dn.dtype == np.uint16


def test_mean_dn_is_linear_in_exposure_up_to_saturation():
    """EMVA linear model: μy - μy.dark = K η μp ∝ t below saturation; flat at K·full well above it."""
    spec = _small(imx273_cmos, 64)
    cam = CameraSensor(spec)
    image = _flat(spec, 190.0)  # cd/m²; the full well fills at 9.9 ms
    exposures = np.linspace(0.0005, 0.016, 14)
    means = np.array([cam.capture(image, seed=i, exposure_s=t).image_dn.mean() - dark_mean_dn(spec, t)
                      for i, t in enumerate(exposures)])
    sat_signal_dn = spec.gain_dn_per_e * spec.full_well_e
    linear = means < 0.9 * sat_signal_dn
    assert linear.sum() >= 6 and (~linear).sum() >= 3
    slope = np.dot(exposures[linear], means[linear]) / np.dot(exposures[linear], exposures[linear])
    assert np.max(np.abs(means[linear] / (slope * exposures[linear]) - 1.0)) < LINEARITY_REL_TOL
    # The slope is the model's: K η μp per second at the image centre (PRNU averages to 1).
    mu_p_rate = cam.photons(image, exposure_s=1.0)
    expected_slope = spec.gain_dn_per_e * spec.quantum_efficiency * float(np.mean(mu_p_rate))
    assert slope == pytest.approx(expected_slope, rel=LINEARITY_REL_TOL)
    # Beyond saturation the mean sits at the full well (the well clips, PRNU notwithstanding).
    np.testing.assert_allclose(means[exposures > 0.0125], sat_signal_dn, atol=1.0)


def test_temporal_noise_prediction_matches_the_simulated_noise():
    """σy² = K²σd² + σq² + K(μy - μy.dark) (EMVA 1288) against var(A - B)/2 of two frames."""
    spec = _small(imx273_cmos, 128)
    cam = CameraSensor(spec)
    for i, mu_p in enumerate([0.0, 40.0, 800.0, 12_000.0]):
        a = cam.expose(mu_p, seed=2 * i).astype(float)
        b = cam.expose(mu_p, seed=2 * i + 1).astype(float)
        measured = math.sqrt(0.5 * np.var(a - b))
        predicted = float(temporal_noise_dn(spec, 0.5 * (a.mean() + b.mean())))
        assert measured == pytest.approx(predicted, rel=NOISE_REL_TOL), mu_p


def test_dark_current_doubles_with_the_doubling_temperature():
    """I_d(T) = I_d(T_ref)·2^((T - T_ref)/T_d); a 1 s dark frame shows K·I_d·t above black."""
    spec = _small(imx273_cmos, 64, dark_current_e_per_s=200.0, temperature_c=25.0 + 2 * 6.5)
    assert dark_current_e_per_s(spec) == pytest.approx(800.0, rel=EXACT_REL_TOL)
    cam = CameraSensor(spec)
    dark = cam.expose(0.0, seed=0, exposure_s=1.0).astype(float)
    assert dark.mean() - spec.black_level_dn == pytest.approx(spec.gain_dn_per_e * 800.0, rel=0.01)
    assert dark_electrons(spec, 0.5) == pytest.approx(400.0)


# -- randomness --------------------------------------------------------------------------------

def test_a_seed_gives_the_same_noise_twice_and_different_seeds_differ():
    spec = _small(xci_v3_ccd, 64)
    image = _flat(spec, 30.0)
    a = CameraSensor(spec).capture(image, seed=11).image_dn
    b = CameraSensor(spec).capture(image, seed=11).image_dn
    c = CameraSensor(spec).capture(image, seed=12).image_dn
    assert np.array_equal(a, b)
    assert np.mean(a != c) > 0.5


def test_fixed_patterns_belong_to_the_camera_serial_not_to_the_frame_seed():
    """DSNU/PRNU are drawn from serial_seed in their own stream; averaging frames reveals them."""
    spec = _small(imx273_cmos, 64, dsnu_e=20.0, prnu_percent=3.0, serial_seed=7)
    cam, twin = CameraSensor(spec), CameraSensor(spec)
    other = CameraSensor(dataclasses.replace(spec, serial_seed=8))
    assert np.array_equal(cam.dsnu_e, twin.dsnu_e) and np.array_equal(cam.prnu_gain, twin.prnu_gain)
    assert np.corrcoef(cam.dsnu_e.ravel(), other.dsnu_e.ravel())[0, 1] < 0.1
    # The pattern stream is not the frame stream, even when the two seeds are equal.
    frame_stream = np.random.default_rng(7).standard_normal(cam.dsnu_e.shape)
    assert not np.allclose(cam.dsnu_e / spec.dsnu_e, frame_stream)

    def mean_dark(c, seeds):
        return np.mean([c.expose(0.0, seed=s).astype(float) for s in seeds], axis=0)

    dark_a, dark_b = mean_dark(cam, range(16)), mean_dark(cam, range(100, 116))
    assert np.corrcoef(dark_a.ravel(), dark_b.ravel())[0, 1] > 0.95
    assert np.corrcoef(dark_a.ravel(), cam.dsnu_e.ravel())[0, 1] > 0.95
    assert abs(np.corrcoef(dark_a.ravel(), mean_dark(other, range(16)).ravel())[0, 1]) < 0.1
    bright = np.mean([cam.expose(8000.0, seed=s).astype(float) for s in range(8)], axis=0)
    assert np.corrcoef(bright.ravel(), cam.prnu_gain.ravel())[0, 1] > 0.9


# -- auto-exposure -----------------------------------------------------------------------------

def test_auto_exposure_meets_its_target_and_clamps():
    ae = AutoExposureSpec(target_mean_dn=120.0, min_exposure_s=1e-4, max_exposure_s=0.03)
    spec = _small(xci_v3_ccd, 64, auto_exposure=ae)
    cam = CameraSensor(spec)
    scene = np.random.default_rng(0).uniform(5.0, 60.0, spec.shape)  # a textured scene, cd/m²
    t = cam.auto_exposure_s(scene)
    assert ae.min_exposure_s < t < ae.max_exposure_s
    sl = (slice(None, None, 4),) * 2  # the controller meters a 4×4-subsampled grid
    assert cam.expected_dn(scene, exposure_s=t)[sl].mean() == pytest.approx(120.0, abs=AE_TARGET_TOL_DN)
    cap = cam.capture(scene, seed=5)
    assert cap.auto_exposed and cap.exposure_s == t
    assert cap.image_dn.mean() == pytest.approx(120.0, abs=1.0)
    assert cam.capture(scene, seed=6).exposure_s == t  # deterministic, noise-independent
    assert cam.capture(scene, seed=5, exposure_s=0.002).exposure_s == 0.002  # explicit wins
    assert cam.auto_exposure_s(scene * 1e-4) == ae.max_exposure_s  # too dark: longest
    assert cam.auto_exposure_s(scene * 1e4) == ae.min_exposure_s  # too bright: shortest


# -- specs -------------------------------------------------------------------------------------

def test_spec_cross_field_checks_name_the_fields():
    with pytest.raises(ValueError, match="quantum_efficiency_rgb"):
        CameraSensorSpec(quantum_efficiency_rgb=(0.3, 0.4))
    with pytest.raises(ValueError, match="black_level_dn"):
        CameraSensorSpec(bit_depth=8, black_level_dn=300.0)
    with pytest.raises(ValueError, match="target_mean_dn"):
        CameraSensorSpec(auto_exposure=AutoExposureSpec(target_mean_dn=400.0))
    with pytest.raises(ValueError, match="min_exposure_s"):
        AutoExposureSpec(min_exposure_s=0.1, max_exposure_s=0.01)
    with pytest.raises(ValueError, match="xci-v3-ccd"):
        camera_preset("xci-v4")


def test_every_spec_field_has_a_default_and_metadata():
    """The scenario validator reads defaults and metadata; every field needs both."""
    for cls in (CameraSensorSpec, LensSpec, AutoExposureSpec):
        for f in dataclasses.fields(cls):
            assert f.default is not dataclasses.MISSING, (cls.__name__, f.name)
            assert "doc" in f.metadata, (cls.__name__, f.name)
    assert camera_preset("imx273-cmos", width_px=64).width_px == 64
    assert xci_v3_ccd().fx_px == pytest.approx(1081.081, abs=1e-3)  # mitsuba.md's example
