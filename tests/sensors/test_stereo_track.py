"""Corner tracking across a pair (sensors.stereo.rectify.track): a bright board in view must not hide
the floor's weaker texture from the corner detector."""
from __future__ import annotations

import cv2
import numpy as np

from sensors.stereo import rectify

#: The drawn pair's shift between the shots [px] (a floor disparity).
SHIFT_PX = 20
#: Weak floor texture: smooth random field of this standard deviation [DN] at this blur [px].
TEXTURE_DN, TEXTURE_BLUR_PX = 6.0, 1.5


def _pair(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A weakly textured floor with a saturated checkerboard, and the same shifted by SHIFT_PX."""
    rng = np.random.default_rng(seed)
    h, w = 600, 960 + SHIFT_PX
    field = cv2.GaussianBlur(rng.normal(0.0, 1.0, (h, w)), (0, 0), TEXTURE_BLUR_PX)
    img = 100.0 + TEXTURE_DN * field / field.std()
    yy, xx = np.mgrid[0:150, 0:150]
    img[40:190, 500:650] = np.where(((yy // 30) + (xx // 30)) % 2 == 0, 0.0, 255.0)  # the board
    first = img[:, :-SHIFT_PX]
    second = img[:, SHIFT_PX:]
    noisy = [np.clip(np.rint(a + rng.normal(0.0, 1.0, a.shape)), 0, 255).astype(np.uint8) for a in (first, second)]
    return noisy[0], noisy[1]


def test_a_bright_board_does_not_hide_the_floor_corners():
    """At 1 % of the board's corner strength the floor keeps fewer corners than the rotation fit
    needs (the old detector: none here, 36 on the board); the noise-scaled bar keeps 221."""
    first, second = _pair()
    p1, p2 = rectify.track(first, second, np.array([-float(SHIFT_PX), 0.0]))
    on_floor = ~((p1[:, 1] < 200) & (p1[:, 0] > 490) & (p1[:, 0] < 660))
    assert on_floor.sum() >= 3 * rectify.MIN_MATCHES, on_floor.sum()
    assert np.allclose(p1[:, 0] - p2[:, 0], SHIFT_PX, atol=0.25)


def test_without_a_bright_corner_the_bar_is_the_strongest_corners():
    first, _ = _pair()
    floor_only = np.ascontiguousarray(first[250:, :480])
    assert rectify.corner_quality(floor_only) == rectify.CORNER_QUALITY
    assert rectify.corner_quality(first) < rectify.CORNER_QUALITY
