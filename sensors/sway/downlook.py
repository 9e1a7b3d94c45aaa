"""The two-axis sway sensor: a camera at the rope's suspension point looks down at a target on the hook.

Contract
--------
Frames: monochrome integer DN (H, W) of exactly the calibrated size, ``bit_depth`` no deeper than
the dtype; anything else raises :class:`~sensors.common.SensorInputError`. The sensor sees only
the image, its timestamp, the optional hoist encoder count and its :class:`DownlookCalibration`.

Target pattern (:class:`TargetPattern`, part of the calibration): a retroreflective disc of radius
``radius_m`` centred on the rope's axis, perpendicular to the rope, and a smaller marker disc of
radius ``marker_radius_m`` whose centre lies ``marker_offset_m`` from the main centre along the
target's +x axis, with a dark gap between them. The main disc gives the sub-pixel position and the
apparent size (range), the marker the hook's rotation. Pixels: ``i`` spans ``[i, i + 1)``, centre
``i + 0.5`` (as :mod:`sensors.sway.contract`).

Frames and angles (trolley frame: x along the trolley travel, y along the bridge, z up; the camera's
optical centre is the origin). ``cam_to_trolley`` rotates OpenCV camera vectors (X right, Y down,
Z optical axis) into the trolley frame; ``pivot_m`` is the suspension point. The rope runs from the
pivot to the target's centre ``d``; ``sway_x_deg = atan2(d_x, -d_z)`` (the rope projected on the
x-z plane, from the downward vertical, + toward +x), ``sway_y_deg`` likewise in y-z: the dataset's
convention. ``rope_length_m = |d|`` (pivot to target centre). ``hook_rotation_deg``: the angle of
the marker about the rope, measured in the swing frame (the target frame at rest carried along by
the smallest rotation from the downward vertical to the rope), from +x toward +y.

Method, per frame (all vectorised; the search is a window around the predicted position, the whole
frame at 1/4 scale only when there is no track; while tracking, every 16th pixel of the frame is
looked at for a second target):

1. Segmentation of the window at half the peak's height over its border's level (the peak: the
   brightest pixel, or the brightest 3x3 patch's floor where that pixel is an isolated spike);
   the largest component is the disc, a small one at the pattern's offset the marker; a second large one is
   ``two_targets``; a disc touching the image edge is ``occluded``.
2. Coverage weights ``c = (I - b(x)) / (T - b(x))`` (``T`` the disc's plateau), exact for an opaque
   uniform disc, with ``I`` and ``b`` multiplied by the calibration's flat-field gain (the lens'
   fall-off would tilt the plateau and pull the centroid toward the image centre: 0.013 deg on
   rendered frames), on the disc dilated by 2 px (partial pixels count), in undistorted normalised
   coordinates (per-pixel map and area element when there is distortion, so no centroid bias
   from the lens): the centroid and second moments. The background ``b`` is a plane fitted to the
   window's border plus, on the disc's rim, a per-direction correction from an annulus just
   outside it (a textured floor is not a plane). The edge pixels must lie on the moments' ellipse
   (``occluded`` otherwise: something in front of the disc) and be sharp (``target_lost``
   otherwise: a bright smooth patch of floor is not the target); where a pixel's noise hides
   whether its coverage is partial (a noisy plateau) the edge pixels are told on 3x3 means.
3. Perspective: the disc faces the camera (it hangs along the rope that starts at the camera), so
   its image is the section of a right circular cone of half-angle ``alpha`` by the image plane,
   whose centre is NOT the image of the disc's centre: with ``theta`` the angle of the cone's axis
   from the optical axis, the section's centre lies at ``sin(theta) cos(theta) / D`` and its semi-axes
   are ``sin(alpha) cos(alpha) / D`` (radial) and ``sin(alpha) / sqrt(D)``, ``D = cos^2 alpha -
   sin^2 theta`` (0.06 deg at 2 m and 10 deg if ignored). The measured centre and minor axis give
   ``theta`` and ``alpha`` (:func:`axis_from_section`); ``tan(alpha) = R / range``.
4. Rope length from the range (or the hoist encoder when calibrated), the rope vector, the angles;
   sigma per axis from the centroid's noise (per-pixel noise estimated on the background and the
   disc's plateau) through the geometry's Jacobian; rates from the previous reading.
"""
from __future__ import annotations

import math
from time import perf_counter_ns

import numpy as np

from sensors.common import Frame, NoMeasurement, SensorInputError
from sensors.sway.downlook_contract import (REASONS_2D, STEPS_2D, DownlookCalibration, DownlookParams,
                                            DownlookReading, TargetPattern)
from sensors.sway.downlook_geometry import Blob, hook_rotation_deg, solve_pose
from sensors.sway.downlook_image import Analysis, Maps
from sensors.sway.downlook_search import full_search, second_target, window

__all__ = ["DownlookCalibration", "DownlookParams", "DownlookReading", "DownlookSwaySensor", "REASONS_2D",
           "STEPS_2D", "TargetPattern"]

DownlookResult = DownlookReading | NoMeasurement


class DownlookSwaySensor:
    """The 2-axis sway sensor a crane would run on its down-looking camera (module docstring).

    ``measure(frame)`` returns a :class:`DownlookReading` or a falsy NoMeasurement whose reason is
    a key of :data:`REASONS_2D`. It tracks the target between calls (search window around the
    predicted position; the whole frame when there is no track), so: one sensor per camera stream,
    frames in time order; :meth:`reset` forgets the track and the previous reading.
    """

    mode = "downlook"

    def __init__(self, calibration: DownlookCalibration, params: DownlookParams = DownlookParams()) -> None:
        if not isinstance(calibration, DownlookCalibration):
            raise SensorInputError(f"calibration must be a DownlookCalibration, got {type(calibration).__name__}")
        self.calibration, self.params = calibration, params
        self._maps = Maps(calibration)
        self._analysis: dict[int, Analysis] = {}
        self.reset()

    def reset(self) -> None:
        self._track: tuple[float, float, float, float, float, float] | None = None   # u, v, du/dt, dv/dt, half, t
        self._prev: DownlookReading | None = None

    def _check(self, frame: Frame) -> None:
        if not isinstance(frame, Frame):
            raise SensorInputError(f"measure() takes a sensors.common.Frame, got {type(frame).__name__}")
        img, cal = frame.image, self.calibration
        if img.ndim != 2:
            raise SensorInputError(f"the down-looking sway camera is monochrome: expected an (H, W) image, "
                                   f"got shape {img.shape}")
        if img.shape != (cal.height_px, cal.width_px):
            raise SensorInputError(f"frame is {img.shape[1]}x{img.shape[0]} px, the calibration is for "
                                   f"{cal.width_px}x{cal.height_px}")
        if img.dtype.kind != "u" or img.dtype.itemsize * 8 < frame.bit_depth:
            raise SensorInputError(f"a {frame.bit_depth}-bit frame needs unsigned integers of at least that many "
                                   f"bits, got dtype {img.dtype}")

    def measure(self, frame: Frame) -> DownlookResult:
        """Sway in two axes from one frame: a :class:`DownlookReading` or a NoMeasurement with its reason."""
        t0 = perf_counter_ns()
        self._check(frame)
        sat = float(frame.saturation_dn)
        analysis = self._analysis.get(frame.bit_depth)
        if analysis is None:
            analysis = self._analysis[frame.bit_depth] = Analysis(self.calibration, self.params, self._maps, sat)
        blob, search = None, "window"
        if self._track is not None:
            box = self._predicted(frame.timestamp_s)
            blob = self._in_window(frame, analysis, box)
            if isinstance(blob, NoMeasurement) and blob.reason != "target_lost":
                self.reset()
                return blob
            if isinstance(blob, Blob):
                other = second_target(frame.image, blob, self.calibration.black_level_dn, self.params, box)
                if other is not None:
                    self.reset()
                    return other
        if not isinstance(blob, Blob):
            search = "full"
            blob = self._locate(frame, analysis, sat)
            if not isinstance(blob, Blob):
                self.reset()
                return blob
        t1 = perf_counter_ns()
        reading = self._reading(frame, blob, search, t0, t1)
        self._update_track(reading)
        return reading

    def locate(self, frame: Frame) -> Blob | NoMeasurement:
        """The target's image in a whole-frame search (no track used or changed): for calibration."""
        self._check(frame)
        sat = float(frame.saturation_dn)
        return self._locate(frame, Analysis(self.calibration, self.params, self._maps, sat), sat)

    def _locate(self, frame: Frame, analysis: Analysis, sat: float) -> Blob | NoMeasurement:
        box = full_search(frame.image, self.calibration, self.params, sat)
        blob = box if isinstance(box, NoMeasurement) else self._in_window(frame, analysis, box)
        if isinstance(blob, str):
            return NoMeasurement("occluded", "the target's blob does not fit the window its 1/4-scale image predicts")
        return blob

    def _predicted(self, t_s: float) -> tuple[int, int, int, int]:
        u, v, du, dv, half, t = self._track
        dt = min(max(t_s - t, 0.0), self.params.max_rate_gap_s)
        cal = self.calibration
        return window(u + du * dt, v + dv * dt, half + 0.5 * math.hypot(du, dv) * dt, cal.width_px, cal.height_px)

    def _in_window(self, frame: Frame, analysis: Analysis, box) -> Blob | NoMeasurement | str:
        u0, v0, u1, v1 = box
        raw = frame.image[v0:v1, u0:u1]
        if raw.size == 0 or min(raw.shape) < 8:
            return NoMeasurement("target_lost", f"the search window {box} lies outside the image")
        if int(raw.max()) > frame.saturation_dn:
            raise SensorInputError(f"pixel values up to {int(raw.max())} DN exceed the {frame.bit_depth}-bit "
                                   f"range (max {frame.saturation_dn})")
        return analysis.run(raw, u0, v0)

    def _update_track(self, r: DownlookReading) -> None:
        du = dv = 0.0
        if self._track is not None:
            u, v, _du, _dv, _h, t = self._track
            dt = r.timestamp_s - t
            if 0 < dt <= self.params.max_rate_gap_s:
                du, dv = (r.centroid_px[0] - u) / dt, (r.centroid_px[1] - v) / dt
        pat = self.calibration.pattern
        half = r.radius_px * (pat.marker_offset_m + pat.marker_radius_m) / pat.radius_m + self.params.margin_px
        self._track = (r.centroid_px[0], r.centroid_px[1], du, dv, half, r.timestamp_s)
        self._prev = r

    def _length_m(self, frame: Frame) -> float | None:
        cal = self.calibration
        if cal.hoist_m_per_count is None or frame.counts is None:
            return None
        return cal.hoist_zero_m + cal.hoist_m_per_count * frame.counts.hoist

    def _reading(self, frame: Frame, b: Blob, search: str, t0: int, t1: int) -> DownlookReading:
        cal, p = self.calibration, self.params
        enc = self._length_m(frame)
        sx, sy, length, centre, rope = solve_pose(cal, b.xc, b.yc, b.minor2, enc)
        # the angles' Jacobian in the centroid (finite differences of the same geometry)
        h = 1e-7
        # (the tilt refinement is a tiny smooth offset: the Jacobian does without it)
        s0 = solve_pose(cal, b.xc, b.yc, b.minor2, enc, refine=False)
        jx = solve_pose(cal, b.xc + h, b.yc, b.minor2, enc, refine=False)
        jy = solve_pose(cal, b.xc, b.yc + h, b.minor2, enc, refine=False)
        jac = np.array([[jx[0] - s0[0], jy[0] - s0[0]], [jx[1] - s0[1], jy[1] - s0[1]]]) / h
        cov = jac @ b.cov_c @ jac.T
        sig_x, sig_y = math.sqrt(max(cov[0, 0], 0.0)), math.sqrt(max(cov[1, 1], 0.0))
        rot = hook_rotation_deg(cal, centre, rope, b.marker) if b.marker is not None else None
        rate_x = rate_y = None
        prev = self._prev
        if prev is not None and 0 < frame.timestamp_s - prev.timestamp_s <= p.max_rate_gap_s:
            dt = frame.timestamp_s - prev.timestamp_s
            rate_x, rate_y = (sx - prev.sway_x_deg) / dt, (sy - prev.sway_y_deg) / dt
        conf = 1.0 / (1.0 + (max(sig_x, sig_y) / p.confidence_ref_deg) ** 2)
        t2 = perf_counter_ns()
        timings = {"search_centroid": (t1 - t0) * 1e-6, "geometry": (t2 - t1) * 1e-6, "total": (t2 - t0) * 1e-6}
        return DownlookReading(sx, sy, length, "encoder" if enc is not None else "size", rot, rate_x, rate_y,
                               sig_x, sig_y, conf, frame.timestamp_s, b.centroid_px, b.radius_px, search, timings)
