"""The 2-axis sensor's flat field: the lens' relative illumination fitted from a flat-field frame and
applied to the target's pixels (sensors.sway.downlook_calibration.fit_flat_field)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sensors.common import Frame, SensorInputError
from sensors.sway import DownlookCalibration, fit_flat_field

CAL = DownlookCalibration(fx=300.0, fy=300.0, cx=160.0, cy=120.0, width_px=320, height_px=240, black_level_dn=64.0)


def _cos4(cal: DownlookCalibration) -> np.ndarray:
    u = (np.arange(cal.width_px) + 0.5 - cal.cx) / cal.fx
    v = (np.arange(cal.height_px) + 0.5 - cal.cy) / cal.fy
    return 1.0 / (1.0 + u[None, :] ** 2 + v[:, None] ** 2) ** 2


def _flat(level_dn: float, seed: int = 3) -> Frame:
    """A uniform radiance through a cos^4 lens, 12 bit, shot noise at 0.2 DN/e and 2 DN read noise."""
    rng = np.random.default_rng(seed)
    e = rng.poisson(level_dn / 0.2 * _cos4(CAL))
    dn = CAL.black_level_dn + 0.2 * e + 2.0 * rng.standard_normal(e.shape)
    return Frame(np.clip(np.rint(dn), 0, 4095).astype(np.uint16), 0.0, bit_depth=12)


def test_fitted_relative_illumination_is_the_lens_fall_off():
    coef = fit_flat_field(_flat(2000.0), CAL)
    gain = replace(CAL, flat_field_gain=coef).flat_field_gain_map()
    assert coef[0] == 1.0
    assert np.abs(gain * _cos4(CAL) - 1.0).max() < 5e-4      # 0.4-0.6 % per-pixel noise, 76800 pixels


def test_no_flat_field_is_no_gain():
    assert CAL.flat_field_gain_map() is None


def test_bad_flat_fields_raise():
    with pytest.raises(SensorInputError, match="well above black"):
        fit_flat_field(_flat(20.0), CAL)
    with pytest.raises(SensorInputError, match="calibration is for"):
        fit_flat_field(Frame(np.zeros((10, 10), np.uint16), 0.0, bit_depth=12), CAL)
    with pytest.raises(SensorInputError, match="g_0 = 1"):
        replace(CAL, flat_field_gain=(0.9, -1.0))
    with pytest.raises(SensorInputError, match="stay positive"):
        replace(CAL, flat_field_gain=(1.0, -10.0)).flat_field_gain_map()
