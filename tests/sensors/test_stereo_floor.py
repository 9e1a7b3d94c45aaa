"""The floor as a reference of known range (sensors.stereo.floor) and what it does in the sensor.

Expected values: the drawn floor lies at the calibrated camera height (exact geometry of
``tests/sensors/stereo_synth.py``), so a rectified pair's floor disparity is ``f B / h`` and the
sensor's floor depth must be ``h`` whatever rotation the second shot had.
"""
from __future__ import annotations

import numpy as np
import pytest

from sensors.common import NoMeasurement
from sensors.stereo import MotionStereo
from sensors.stereo.floor import FloorReading, read_floor
from tests.sensors import stereo_synth as S

#: A mapping baseline (5x the paper's): the floor's disparity is then about 56 px.
MAP_BASELINE_M = 0.15
#: Coefficients [px] recovered from exact synthetic disparities to this.
COEF_TOL_PX = 0.01
#: The sensor's median floor depth off the calibrated height by at most this share (0.3 %: 9 mm at
#: 2.9 m; the sensor without the floor reference: 0.5 % at wy = 2 mrad on this drawn floor, 7 to 14 %
#: on rendered paper-lab pairs at 300 lx, where the texture is poorer).
FLOOR_DEPTH_TOL = 3e-3


def _cal():
    return S.calibration(disparity_range_px=(0, 96), staff_graduation_m=None)


def _floor_disparity(cal, coef, box=True):
    """Rectified disparity of the floor plus an offset on the basis, a raised block, and holes."""
    v, u = np.mgrid[0:cal.height_px, 0:cal.width_px]
    x = (u + 0.5 - cal.cx_px) / cal.fx_px
    y = (v + 0.5 - cal.cy_px) / cal.fy_px
    h = cal.camera_origin_crane_m[2]
    d = cal.fx_px * MAP_BASELINE_M / h + coef[0] * (1 + x * x) + coef[1] * x * y + coef[2] * y
    if box:  # a 0.25 m block of 159 x 159 px: its disparity is 9 % larger
        blk = (u > 100) & (u < 260) & (v > 100) & (v < 260)
        d = np.where(blk, cal.fx_px * MAP_BASELINE_M / (h - 0.25) + coef[0] * (1 + x * x), d)
    d = d.astype(np.float32)
    d[::7, ::5] = np.nan
    return d


@pytest.mark.parametrize("coef", [(0.0, 0.0, 0.0), (4.5, -0.8, 0.3), (-2.0, 0.5, -0.6)])
def test_the_floor_offset_is_recovered_beside_a_block(coef):
    cal = _cal()
    r = read_floor(_floor_disparity(cal, coef), cal, np.eye(3), MAP_BASELINE_M, sigma_offset_px=0.2)
    assert isinstance(r, FloorReading), r
    assert np.allclose(r.coef_px, coef, atol=COEF_TOL_PX), r.coef_px
    assert abs(r.share - (1.0 - 159 * 159 / (cal.width_px * cal.height_px))) < 0.01  # the block is not floor


def test_an_offset_beyond_the_fits_sigma_is_found_within_the_cranes_tolerance():
    """A degenerate rotation fit can miss by many of its own sigmas (9.8 mrad at a stated 1.6 mrad on
    a rendered pair): the search spans the calibration's rotation tolerance (3 mrad: 4 x 3.2 px)."""
    cal = _cal()
    r = read_floor(_floor_disparity(cal, (10.0, 0.0, 0.0)), cal, np.eye(3), MAP_BASELINE_M, sigma_offset_px=1.7)
    assert isinstance(r, FloorReading) and abs(r.coef_px[0] - 10.0) < COEF_TOL_PX, r


def test_no_floor_in_view_is_a_no_measurement():
    cal = _cal()
    d = np.full((cal.height_px, cal.width_px), np.float32(200.0))  # everything far above the floor
    r = read_floor(d, cal, np.eye(3), MAP_BASELINE_M, sigma_offset_px=0.2)
    assert isinstance(r, NoMeasurement) and r.reason == "floor_not_found"
    r = read_floor(np.full_like(d, np.nan), cal, np.eye(3), MAP_BASELINE_M, sigma_offset_px=0.2)
    assert isinstance(r, NoMeasurement) and r.reason == "floor_not_found"


@pytest.mark.parametrize("wy_mrad", [-2.0, 0.0, 2.0])
def test_bare_floor_depth_is_the_calibrated_height_whatever_the_rotation(wy_mrad):
    """A bare floor (no boards, no staff): the rotation fit alone cannot separate wy from the baseline."""
    cal = _cal()
    scene = S.Scene(marker_centres_m=(), staff=False)
    p = S.draw_pair(scene=scene, baseline_m=MAP_BASELINE_M, rotation_rad=(0.0, wy_mrad * 1e-3, 0.0), cal=cal)
    r = MotionStereo(cal).measure(p.first, p.second)
    assert r, r
    z = float(np.nanmedian(r.depth_m))
    assert abs(z / cal.camera_origin_crane_m[2] - 1.0) < FLOOR_DEPTH_TOL, z
    assert "floor" in r.baseline.references


#: A rotation fit that misses the turn about the image's vertical axis by this much at a small stated
#: sigma (a rendered coil-store pair with 201 corners: 4.1 mrad at 0.7 mrad): 4.3 px of offset here,
#: more than half the drawn staff's band-pair period (7.5 px).
MISSED_WY_RAD = 4e-3


def test_the_staff_follows_the_floor_when_the_rotation_fit_misses_by_more_than_half_its_period(monkeypatch):
    """The staff's whole-period ambiguity is resolved about the floor's offset: resolved about the
    encoders' disparity alone it locks a period off, and, the most precise reference, it overrules
    the floor (the old sensor kept the staff alone and ranged the floor 11.5 % short)."""
    from sensors.stereo import rectify

    fit = rectify.estimate_rotation

    def missed(*args, **kwargs):
        r = fit(*args, **kwargs)
        return rectify.RotationEstimate(r.rotation_rad + np.array([0.0, MISSED_WY_RAD, 0.0]), r.cov, r.n_matches, r.rms_px)

    monkeypatch.setattr(rectify, "estimate_rotation", missed)
    cal = S.calibration(disparity_range_px=(0, 96))
    p = S.draw_pair(scene=S.Scene(marker_centres_m=(), staff=True), baseline_m=MAP_BASELINE_M, cal=cal)
    r = MotionStereo(cal).measure(p.first, p.second)
    assert r, r
    assert {"staff", "floor"} <= set(r.baseline.references), r.baseline
    z = float(np.nanmedian(r.depth_m))
    assert abs(z / cal.camera_origin_crane_m[2] - 1.0) < FLOOR_DEPTH_TOL, z
