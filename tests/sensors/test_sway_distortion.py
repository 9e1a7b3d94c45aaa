"""The sway sensor on a distorting lens: with ``dist_coeffs`` in its calibration it undistorts the ROI
and reads the angle the pinhole frame gives; without them the bent rope reads off."""
from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest
from rope_synth import PAPER_LAB_PIVOT_PX, RopeScene, at, render

from scenes import lens
from sensors.common import Frame
from sensors.sway import RopeSwaySensor, SwayCalibration

F_PX = 1081.081
DIST = (-0.25, 0.08, 0.001, -0.0015, 0.0)      # OpenCV k1, k2, p1, p2, k3 (a wide-angle barrel lens)
SWAY_DEG = 15.0
CAL = SwayCalibration(roi_rows=(200, 320), pivot_px=PAPER_LAB_PIVOT_PX)
CAL_LENS = replace(CAL, intrinsics_px=(F_PX, F_PX, 320.0, 240.0), dist_coeffs=DIST)
#: The ROI is resampled (bilinear) twice here (distorting, undistorting): the reading may move
#: against the pinhole frame's by up to twice the module's own stated 1 sigma (measured: refined
#: 1e-4 deg at sigma 0.006 deg, paper 0.049 deg at sigma 0.041 deg).
RESAMPLED_TOL_SIGMA = 2.0
#: What ignoring the lens costs at 15 deg (measured: refined 0.17 deg, paper 0.41 deg).
IGNORED_LENS_MIN_ERROR_DEG = 0.1


def _distorted(frame: Frame) -> Frame:
    """The pinhole frame seen through DIST: each distorted pixel centre samples its undistorted point."""
    h, w = frame.image.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64) + 0.5
    x, y = lens.undistort((u - 320.0) / F_PX, (v - 240.0) / F_PX, DIST)
    mx, my = (x * F_PX + 320.0 - 0.5).astype(np.float32), (y * F_PX + 240.0 - 0.5).astype(np.float32)
    img = cv2.remap(frame.image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return Frame(img, timestamp_s=frame.timestamp_s, bit_depth=frame.bit_depth)


@pytest.mark.parametrize("mode", ["refined", "paper"])
def test_the_calibrated_lens_gives_the_pinhole_reading(mode):
    pinhole = render(at(RopeScene(noise=False), SWAY_DEG))
    ref = RopeSwaySensor(CAL, mode).measure(pinhole)
    bent = _distorted(pinhole)
    got = RopeSwaySensor(CAL_LENS, mode).measure(bent)
    ignored = RopeSwaySensor(CAL, mode).measure(bent)
    assert ref and got
    assert abs(got.sway_deg - ref.sway_deg) < RESAMPLED_TOL_SIGMA * ref.sigma_deg
    assert not ignored or abs(ignored.sway_deg - ref.sway_deg) > IGNORED_LENS_MIN_ERROR_DEG


def test_distortion_without_intrinsics_is_refused():
    with pytest.raises(Exception, match="intrinsics_px"):
        replace(CAL, dist_coeffs=DIST)
