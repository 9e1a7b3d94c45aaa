"""Mains flicker: the closed-form exposure mean against brute-force integration, and what frames see."""
from __future__ import annotations

import math

import numpy as np
import pytest

from scenes.flicker import FlickerSpec, exposure_mean, waveform

#: The closed form and a 200 001-point trapezoid rule agree to rounding; 1e-9 leaves room for it.
INTEGRAL_TOL = 1e-9
#: Two exposures a quarter period apart must differ by at least this much (relative intensity).
MIN_QUARTER_PERIOD_DIFFERENCE = 0.05


def brute_force_mean(spec: FlickerSpec, t0: float, t1: float, *, phase_offset_deg: float = 0.0) -> float:
    """Mean of the waveform over [t0, t1] by the trapezoid rule on 200 001 samples."""
    t = np.linspace(t0, t1, 200_001)
    return float(np.trapezoid(waveform(spec, t, phase_offset_deg=phase_offset_deg), t) / (t1 - t0))


@pytest.mark.parametrize("m, f, phase, t0, t1", [
    (0.3, 100.0, 0.0, 0.0, 0.002),        # 2 ms exposure at 50 Hz mains
    (0.5, 120.0, 37.0, 0.0131, 0.0211),   # 8 ms exposure, arbitrary start, 60 Hz mains
    (1.0, 100.0, -90.0, 0.5, 0.5333),     # over three periods plus a third
    (0.1, 100.0, 10.0, 1.0, 1.0000005),   # a 0.5 us flash: close to the instantaneous value
])
def test_exposure_mean_equals_numerical_integral(m, f, phase, t0, t1):
    """Expected value: the definition, mean of 1 + m cos(2 pi f t + phi) over the window, integrated numerically."""
    spec = FlickerSpec(modulation_depth=m, frequency_hz=f, phase_deg=phase)
    assert exposure_mean(spec, t0, t1) == pytest.approx(brute_force_mean(spec, t0, t1), abs=INTEGRAL_TOL)


def test_lamp_phase_offset_equals_shifted_spec_phase():
    """A lamp's offset adds to the spec phase: both routes must give the same integral."""
    a = FlickerSpec(modulation_depth=0.4, phase_deg=30.0)
    b = FlickerSpec(modulation_depth=0.4, phase_deg=270.0)
    assert exposure_mean(a, 0.001, 0.004, phase_offset_deg=240.0) == pytest.approx(
        exposure_mean(b, 0.001, 0.004), abs=INTEGRAL_TOL)
    assert exposure_mean(a, 0.001, 0.004, phase_offset_deg=240.0) == pytest.approx(
        brute_force_mean(a, 0.001, 0.004, phase_offset_deg=240.0), abs=INTEGRAL_TOL)


def test_whole_periods_and_zero_length_window():
    """Whole periods average to the rated output (1); a zero-length window is the instantaneous value."""
    spec = FlickerSpec(modulation_depth=0.6, frequency_hz=100.0, phase_deg=12.0)
    assert exposure_mean(spec, 0.0037, 0.0037 + 3 * spec.period_s) == pytest.approx(1.0, abs=1e-12)
    assert exposure_mean(spec, 0.0042, 0.0042) == pytest.approx(waveform(spec, 0.0042), abs=1e-15)


def test_exposures_a_quarter_period_apart_see_different_light():
    """Two 1 ms exposures 2.5 ms apart at 100 Hz, m = 0.3, starting at the peak: analytically
    1 + 0.3 cos(pi/10) sinc(0.1) = 1.2806 and 1 - 0.3 sin(pi/10) sinc(0.1) = 0.9079."""
    spec = FlickerSpec(modulation_depth=0.3, frequency_hz=100.0)
    quarter = spec.period_s / 4
    first = exposure_mean(spec, 0.0, 0.001)
    second = exposure_mean(spec, quarter, quarter + 0.001)
    sinc = math.sin(math.pi * 0.1) / (math.pi * 0.1)
    assert first == pytest.approx(1 + 0.3 * math.cos(math.pi / 10) * sinc, abs=1e-12)
    assert second == pytest.approx(1 - 0.3 * math.sin(math.pi / 10) * sinc, abs=1e-12)
    assert abs(first - second) > MIN_QUARTER_PERIOD_DIFFERENCE


def test_arrays_broadcast_over_frames():
    """A sequence passes all frames' windows at once; each element equals the scalar call."""
    spec = FlickerSpec(modulation_depth=0.25, frequency_hz=120.0, phase_deg=5.0)
    t0 = np.arange(10) / 16.0  # 16 Hz frames, as the paper's sway camera
    means = exposure_mean(spec, t0, t0 + 0.004)
    assert means.shape == (10,)
    assert means == pytest.approx([exposure_mean(spec, a, a + 0.004) for a in t0], abs=1e-15)


def test_no_flicker_is_steady():
    assert exposure_mean(FlickerSpec(), 0.0123, 0.0156) == 1.0


@pytest.mark.parametrize("kwargs, field_name", [
    (dict(modulation_depth=1.2), "modulation_depth"),
    (dict(modulation_depth=-0.1), "modulation_depth"),
    (dict(frequency_hz=0.0), "frequency_hz"),
    (dict(frequency_hz=float("nan")), "frequency_hz"),
])
def test_bad_values_name_the_field(kwargs, field_name):
    with pytest.raises(ValueError, match=f"FlickerSpec.{field_name}"):
        FlickerSpec(**kwargs)


def test_reversed_window_is_an_error():
    with pytest.raises(ValueError, match="t1_s >= t0_s"):
        exposure_mean(FlickerSpec(modulation_depth=0.1), 0.002, 0.001)
