"""The rope sway sensor's contract: what a reading holds, why there is none, and the typed interface.

Anything that turns camera frames into sway angles can be scored by the harness if it implements
:class:`SwaySensor`: ``measure(frame)`` returns a :class:`SwayReading` or a falsy
:class:`~sensors.common.NoMeasurement` whose ``reason`` is one of :data:`REASONS`.

Sign convention (crane world: x along the trolley travel, z up). The sway camera looks along +y
with image right = +x and image down = -z. ``sway_deg > 0`` means the payload is displaced toward
+x, i.e. the rope's lower part lies to the image right of its suspension point. In the image this
is ``atan2(du, dv)`` of the rope direction going down, corrected by the calibration (roll, plane
mapping, zero; :mod:`sensors.sway.calibration`).

Pixel coordinates: pixel ``i`` spans ``[i, i + 1)`` so its centre is at ``i + 0.5`` (the same
convention as ``scenes/camera.py``); ``u`` runs right along a row, ``v`` down along a column.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from sensors.common import Frame, NoMeasurement

#: Reason codes of a :class:`~sensors.common.NoMeasurement` from a sway sensor, with their meaning.
#: The order is part of the hand-over wire format (:mod:`sensors.handover`): append, never reorder.
REASONS: dict[str, str] = {
    "frame_black": "the region of interest holds no usable light (below the dark floor)",
    "frame_saturated": "the region of interest is clipped at full scale, the rope is invisible",
    "rope_not_found": "no rope-like dark bar spans enough rows of the region of interest",
    "two_candidate_lines": "more than one line qualifies as the rope; refusing to guess",
    "rope_leaves_roi": "the rope line crosses the side of the region of interest",
    "rope_off_pivot": "the only rope-like line does not pass through the calibrated pivot",
    "fit_uncertain": "a line was found but its angle is too uncertain to report",
}

#: Step names in ``SwayReading.timings_ms``, in pipeline order (the paper's Tab. 3 steps 2-6;
#: step 1, acquisition, happens before ``measure`` and is the caller's to time).
STEPS: tuple[str, ...] = ("roi", "threshold", "edges", "geometry", "temporal", "handover")


@dataclass(frozen=True)
class ImageLine:
    """The fitted rope centre line in image pixels: a point on it and its unit direction going down.

    ``u_px, v_px`` is the line's point on the middle row of the region of interest; ``du, dv`` is
    the unit direction with ``dv > 0``. ``image_angle_deg`` is ``atan2(du, dv)`` before any
    calibration (the raw angle against the image vertical).
    """

    u_px: float
    v_px: float
    du: float
    dv: float

    @property
    def image_angle_deg(self) -> float:
        import math
        return math.degrees(math.atan2(self.du, self.dv))

    def u_at(self, v_px: float) -> float:
        """Column where the line crosses row coordinate ``v_px``."""
        return self.u_px + (v_px - self.v_px) * self.du / self.dv


@dataclass(frozen=True)
class SwayReading:
    """One sway measurement from one frame.

    ========================  =======  ==========================================================
    field                     unit     meaning
    ========================  =======  ==========================================================
    sway_deg                  deg      this frame's sway angle (calibrated; never filtered)
    confidence                0..1     from the fit residuals and the share of rows used
    sigma_deg                 deg      standard error of ``sway_deg`` from the fit residuals
    timestamp_s               s        the frame's timestamp (middle of exposure)
    timings_ms                ms       time per step (:data:`STEPS`, those that ran) and "total"
    line                      px       the fitted rope centre line (:class:`ImageLine`)
    image_angle_deg           deg      ``atan2(du, dv)`` of the line, before calibration
    rate_deg_s                deg/s    angular rate from the temporal filter, None if it is off
    filtered_deg              deg      the temporal filter's angle, None if it is off
    width_px                  px       median apparent rope width (refined; paper: None)
    rows_used                 -        ROI rows whose rope position entered the fit
    rows_total                -        ROI rows
    pivot_miss_px             px       how far the free line passes beside the pivot (u at v_pivot)
    pivot_used                -        whether the pivot constrained the fitted angle
    mode                      -        "refined", "paper" or a user's own name
    ========================  =======  ==========================================================
    """

    sway_deg: float
    confidence: float
    sigma_deg: float
    timestamp_s: float
    timings_ms: dict[str, float]
    line: ImageLine
    image_angle_deg: float
    rate_deg_s: float | None = None
    filtered_deg: float | None = None
    width_px: float | None = None
    rows_used: int = 0
    rows_total: int = 0
    pivot_miss_px: float | None = None
    pivot_used: bool = False
    mode: str = ""
    extra: dict = field(default_factory=dict)

    def __bool__(self) -> bool:
        return True


SwayResult = SwayReading | NoMeasurement


@runtime_checkable
class SwaySensor(Protocol):
    """What the harness needs from a sway sensor; a user's own sensor implements this to be scored.

    ``measure`` takes one :class:`~sensors.common.Frame` (integer DN, mono or RGB, any bit depth)
    and returns a :class:`SwayReading`, or a falsy :class:`~sensors.common.NoMeasurement` whose
    ``reason`` is a key of :data:`REASONS` when the scene gives no trustworthy angle. It raises
    :class:`~sensors.common.SensorInputError` only for input no camera delivers (wrong type,
    shape, dtype, a DN outside the frame's bit depth, a frame smaller than the configured region of
    interest). It never sees ground
    truth. ``mode`` names the method for reports.
    """

    mode: str

    def measure(self, frame: Frame) -> SwayResult: ...


@runtime_checkable
class Publisher(Protocol):
    """Where a sensor hands each result to the controller (:mod:`sensors.handover` has two)."""

    def publish(self, result: SwayResult) -> None: ...
