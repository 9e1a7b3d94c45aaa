"""What every production sensor shares: the frame a camera delivers and the "no measurement" value."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: ITU-R BT.709 luminance weights of linear RGB (``Y = 0.2126 R + 0.7152 G + 0.0722 B``); the same
#: values as ``scenes.constants`` (sensors import nothing of ours; a test checks they agree).
REC709_LUMINANCE_WEIGHTS: tuple[float, float, float] = (0.2126, 0.7152, 0.0722)
#: Standard acceleration of gravity [m/s²].
STANDARD_GRAVITY_M_S2: float = 9.80665


class SensorInputError(ValueError):
    """A caller handed the sensor something no camera or crane delivers (wrong type, shape, dtype).

    Conditions of the scene (a black frame, a rope out of view) are *not* errors: they give a
    :class:`NoMeasurement`.
    """


def check_dn_range(image: np.ndarray, bit_depth: int, what: str = "frame") -> None:
    """Raise :class:`SensorInputError` unless every DN of ``image`` lies in ``[0, 2**bit_depth - 1]``.

    A value outside is no camera's (a wrong bit depth, a signed or corrupted buffer); code that
    indexes or histograms by DN would otherwise fail far from the cause or allocate by the value.
    Free for a dtype whose whole range fits (uint8 at 8 bits, uint16 at 16): no pass over the pixels.
    """
    sat = (1 << bit_depth) - 1
    info = np.iinfo(image.dtype)
    if info.min >= 0 and info.max <= sat:
        return
    lo, hi = int(image.min()), int(image.max())
    if lo < 0 or hi > sat:
        bad = lo if lo < 0 else hi
        raise SensorInputError(f"{what} holds DN {bad}, outside the {bit_depth}-bit range 0..{sat} "
                               f"(its values span {lo}..{hi}); check the frame's bit_depth and dtype")


@dataclass(frozen=True)
class NoMeasurement:
    """A falsy result that says why there is no measurement.

    ``reason`` is a short stable code (``"frame_black"``, ``"rope_not_found"``...) that a harness can
    count; ``detail`` is one human sentence with the numbers behind it.
    """

    reason: str
    detail: str = ""

    def __bool__(self) -> bool:
        return False


@dataclass(frozen=True)
class EncoderCounts:
    """Incremental encoder counts as the crane's drives report them (integers, no unit)."""

    trolley: int
    bridge: int
    hoist: int

    def __post_init__(self) -> None:
        for name in ("trolley", "bridge", "hoist"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise SensorInputError(f"EncoderCounts.{name} must be an integer count, got {v!r}")


@dataclass(frozen=True)
class Frame:
    """One image as the camera delivers it.

    ``image`` is an integer DN array, (H, W) monochrome or (H, W, 3) colour in RGB order;
    ``bit_depth`` is the ADC depth (8, 10, 12, 14, 16), so that ``2**bit_depth - 1`` is the saturation
    level (the values are not checked here, which would cost a pass over every frame: a sensor
    checks the pixels it reads with :func:`check_dn_range`); ``timestamp_s`` is the middle of the exposure on the crane's clock; ``counts`` are the
    encoder counts latched with the exposure (None for cameras that have none, e.g. the sway camera).
    """

    image: np.ndarray
    timestamp_s: float
    bit_depth: int = 8
    counts: EncoderCounts | None = None

    def __post_init__(self) -> None:
        img = self.image
        if not isinstance(img, np.ndarray):
            raise SensorInputError(f"Frame.image must be a numpy array, got {type(img).__name__}")
        if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
            raise SensorInputError(
                f"Frame.image must be (H, W) or (H, W, 3), got shape {img.shape}")
        if img.size == 0:
            raise SensorInputError(f"Frame.image is empty (shape {img.shape})")
        if not np.issubdtype(img.dtype, np.integer):
            raise SensorInputError(
                f"Frame.image must hold integer DN as a camera delivers them, got dtype {img.dtype}")
        if self.bit_depth not in (8, 10, 12, 14, 16):
            raise SensorInputError(f"Frame.bit_depth must be one of 8, 10, 12, 14, 16, got {self.bit_depth!r}")
        if not np.isfinite(self.timestamp_s):
            raise SensorInputError(f"Frame.timestamp_s must be finite, got {self.timestamp_s!r}")

    @property
    def saturation_dn(self) -> int:
        return (1 << self.bit_depth) - 1

    def gray(self) -> np.ndarray:
        """The image as float32 DN, colour averaged to luminance-like gray (Rec. 709 weights)."""
        img = self.image
        if img.ndim == 3:
            wr, wg, wb = (np.float32(w) for w in REC709_LUMINANCE_WEIGHTS)
            return (img[..., 0] * wr + img[..., 1] * wg + img[..., 2] * wb).astype(np.float32)
        return img.astype(np.float32)
