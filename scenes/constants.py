"""Physical and colorimetric constants of the scene description: one home, so that two copies
cannot drift apart. ``sensors/common.py`` holds the production code's own copy (sensors import
nothing of ours); ``tests/test_constants.py`` checks that the two agree."""
from __future__ import annotations

#: ITU-R BT.709 luminance weights of linear RGB (the Y row of the linear-sRGB -> XYZ matrix, as
#: the standard rounds it): ``Y = 0.2126 R + 0.7152 G + 0.0722 B``.
REC709_LUMINANCE_WEIGHTS: tuple[float, float, float] = (0.2126, 0.7152, 0.0722)
#: Standard acceleration of gravity [m/s²] (CGPM 1901, ISO 80000-3).
STANDARD_GRAVITY_M_S2: float = 9.80665

__all__ = ["REC709_LUMINANCE_WEIGHTS", "STANDARD_GRAVITY_M_S2"]
