"""The production rope sway sensor: one frame in, one calibrated sway angle (or the reason for none) out.

``RopeSwaySensor(cal, mode="refined")`` runs the refined pipeline (:mod:`sensors.sway.refined`),
``mode="paper"`` the published one (:mod:`sensors.sway.paper`); both cut the same ROI, go through
the same calibration chain (:mod:`sensors.sway.calibration`) and report the time of each step
(the paper's Tab. 3 steps 2-6; acquisition is the caller's). An optional temporal filter
(:mod:`sensors.sway.temporal`) adds angle and rate, and an optional publisher
(:mod:`sensors.handover`) hands every result to the controller process.
"""
from __future__ import annotations

import math
from dataclasses import replace
from time import perf_counter_ns
from typing import Callable

import cv2
import numpy as np

from sensors.common import REC709_LUMINANCE_WEIGHTS, Frame, NoMeasurement, SensorInputError, check_dn_range
from sensors.sway.calibration import SwayCalibration
from sensors.sway.contract import ImageLine, Publisher, SwayReading, SwayResult
from sensors.sway.paper import PaperParams, binarise, find_edges, measure_line, run_widths
from sensors.sway.refined import (RefinedDetector, RefinedParams, RoiGeometry, frame_checks,
                                  robust_line, with_pivot)
from sensors.sway.temporal import PendulumKalman, TemporalConfig

_REC709 = np.array(REC709_LUMINANCE_WEIGHTS, np.float32)
#: The smallest per-pixel noise [DN] the refined thresholds assume: quantisation alone gives 0.29 DN.
_NOISE_FLOOR_DN = 0.3


class _Clock:
    """Step timer: ``mark(name)`` books the time since the previous mark under ``name`` [ms]."""

    __slots__ = ("t0", "t", "ms")

    def __init__(self) -> None:
        self.t0 = self.t = perf_counter_ns()
        self.ms: dict[str, float] = {}

    def mark(self, name: str) -> None:
        now = perf_counter_ns()
        self.ms[name] = (now - self.t) * 1e-6
        self.t = now

    def total(self) -> None:
        self.ms["total"] = (perf_counter_ns() - self.t0) * 1e-6


class RopeSwaySensor:
    """The sway sensor a crane would run; implements :class:`~sensors.sway.contract.SwaySensor`.

    ``mode`` is a key of :data:`METHODS`. ``temporal`` switches on the pendulum filter (readings
    then carry ``rate_deg_s`` and ``filtered_deg``); ``publisher`` receives every result.
    Not thread-safe: one sensor per camera stream (the filter and caches are per instance).
    """

    def __init__(self, calibration: SwayCalibration, mode: str = "refined", *,
                 refined: RefinedParams = RefinedParams(), paper: PaperParams = PaperParams(),
                 temporal: TemporalConfig | None = None, publisher: Publisher | None = None) -> None:
        if not isinstance(calibration, SwayCalibration):
            raise SensorInputError(f"calibration must be a SwayCalibration, got {type(calibration).__name__}")
        if mode not in METHODS:
            raise SensorInputError(f"unknown sway mode {mode!r}; known: {', '.join(METHODS)}")
        self.calibration, self.mode = calibration, mode
        self.refined_params, self.paper_params = refined, paper
        self.temporal_config, self.publisher = temporal, publisher
        self.filter = PendulumKalman(temporal) if temporal is not None else None
        self._detector = RefinedDetector(calibration, refined)
        self._geo: RoiGeometry | None = None
        self._undistort_key: tuple | None = None
        self._undistort_maps: tuple[np.ndarray, np.ndarray] | None = None
        self._run: Callable = METHODS[mode].__get__(self)

    def with_calibration(self, calibration: SwayCalibration) -> "RopeSwaySensor":
        """The same sensor settings on another calibration (a fresh filter, no publisher)."""
        return RopeSwaySensor(calibration, self.mode, refined=self.refined_params, paper=self.paper_params,
                              temporal=self.temporal_config)

    # -- the frame ---------------------------------------------------------------------------------

    def _geometry(self, h: int, w: int) -> RoiGeometry:
        g = self._geo
        if g is None or g.shape != (h, w):
            g = self._geo = RoiGeometry(self.calibration, h, w, self.refined_params.search_px)
        return g

    def measure(self, frame: Frame) -> SwayResult:
        """Sway from one frame: a :class:`SwayReading` or a falsy NoMeasurement with its reason."""
        clock = _Clock()
        if not isinstance(frame, Frame):
            raise SensorInputError(f"measure() takes a sensors.common.Frame, got {type(frame).__name__}")
        img = frame.image
        geo = self._geometry(img.shape[0], img.shape[1])
        if self.calibration.has_distortion:
            raw = self._undistorted_roi(img, geo)
        else:
            raw = img[geo.top:geo.bottom, geo.left:geo.right]
        check_dn_range(raw, frame.bit_depth, "the frame's region of interest")
        roi = raw.astype(np.float32) if raw.ndim == 2 else (raw @ _REC709).astype(np.float32)
        sat = float(frame.saturation_dn)
        if self.calibration.polarity == "bright":
            roi = np.float32(sat) - roi
        clock.mark("roi")
        result = self._run(frame, raw, roi, geo, sat, clock)
        if result and self.filter is not None:
            est = self.filter.update(frame.timestamp_s, result.sway_deg, result.sigma_deg)
            clock.mark("temporal")
            result = replace(result, rate_deg_s=est.rate_deg_s, filtered_deg=est.angle_deg,
                             extra={**result.extra, "filter_restarted": est.restarted})
        if self.publisher is not None:
            self.publisher.publish(result)
            clock.mark("handover")
        clock.total()
        return result

    def _undistorted_roi(self, img: np.ndarray, geo: RoiGeometry) -> np.ndarray:
        """The ROI of the undistorted (pinhole) image, resampled from the frame (bilinear): only
        the ROI's pixels are remapped, from wherever the lens put them."""
        key = (img.shape[0], img.shape[1], geo.top, geo.bottom, geo.left, geo.right)
        if self._undistort_key != key:
            cal = self.calibration
            fx, fy, cx, cy = cal.intrinsics_px
            K = np.array([[fx, 0.0, cx - 0.5], [0.0, fy, cy - 0.5], [0.0, 0.0, 1.0]])  # OpenCV: centres at i
            mx, my = cv2.initUndistortRectifyMap(K, np.asarray(cal.dist_coeffs, float), None, K,
                                                 (img.shape[1], img.shape[0]), cv2.CV_32FC1)
            self._undistort_maps = (np.ascontiguousarray(mx[geo.top:geo.bottom, geo.left:geo.right]),
                                    np.ascontiguousarray(my[geo.top:geo.bottom, geo.left:geo.right]))
            self._undistort_key = key
        mx, my = self._undistort_maps
        return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def _reading(self, frame: Frame, geo: RoiGeometry, a: float, b: float, v_mid: float, sigma_b: float,
                 rows_used: int, clock: _Clock, **kw) -> SwayReading:
        n = math.hypot(b, 1.0)
        du, dv = b / n, 1.0 / n
        cal = self.calibration
        sway = cal.sway_from_direction_deg(du, dv)
        # the mapping's local gain turns the slope's standard error into degrees of sway
        eps = max(1e-6, sigma_b)
        gain = abs(cal.sway_from_direction_deg(b + eps, 1.0) - cal.sway_from_direction_deg(b - eps, 1.0)) / (2 * eps)
        sigma_deg = gain * sigma_b
        share = rows_used / geo.n_rows
        conf = share / (1.0 + (sigma_deg / self.refined_params.confidence_ref_deg) ** 2)
        return SwayReading(sway_deg=sway, confidence=float(min(1.0, conf)), sigma_deg=sigma_deg,
                           timestamp_s=frame.timestamp_s, timings_ms=clock.ms,
                           line=ImageLine(a, v_mid, du, dv), image_angle_deg=math.degrees(math.atan2(du, dv)),
                           rows_used=rows_used, rows_total=geo.n_rows, mode=self.mode, **kw)

    # -- refined -----------------------------------------------------------------------------------

    def _measure_refined(self, frame: Frame, raw, roi, geo: RoiGeometry, sat: float, clock: _Clock) -> SwayResult:
        p, cal, det = self.refined_params, self.calibration, self._detector
        bad = frame_checks(raw, sat, cal.black_level_dn, p, bright=cal.polarity == "bright")
        if bad is not None:
            return bad
        g, sigma_g, noise_dn = det.gradient(roi)
        noise_dn = max(noise_dn, _NOISE_FLOOR_DN)
        sigma_g = max(sigma_g, noise_dn * math.sqrt(12.0))
        thr = p.detect_snr * sigma_g
        clock.mark("threshold")

        score, gp = det.bar_score(g, geo)
        cands = det.candidates(score, thr, geo)
        lines, leaving, off_pivot = [], [], []
        margin = geo.w_hi / 2 + 3
        for phi, votes in cands:
            u_top = geo.u_p + geo.lever[0] * math.tan(phi)
            u_bot = geo.u_p + geo.lever[-1] * math.tan(phi)
            if min(u_top, u_bot) < geo.left + 2 or max(u_top, u_bot) + geo.w_hi > geo.right - 2:
                leaving.append(phi)
                continue
            c = det.coarse_line(score, gp, thr, phi, geo)
            if c is None:
                continue
            fit, width = c
            ends = (fit.a + fit.b * (geo.v[0] - fit.v_mid), fit.a + fit.b * (geo.v[-1] - fit.v_mid))
            if min(ends) - margin < geo.left or max(ends) + margin > geo.right:
                leaving.append(phi)
                continue
            miss = geo.u_p - (fit.a + fit.b * (geo.v_p - fit.v_mid))
            if cal.pivot_tolerance_px is not None and abs(miss) > cal.pivot_tolerance_px:
                off_pivot.append((miss, fit))
                continue
            # the same bar found twice (two Hough peaks of one rope) is one candidate
            if any(abs(fit.a - f.a) < width for f, _ in lines):
                continue
            lines.append((fit, width))
        if not lines:
            clock.mark("edges")
            return self._why_not(raw, sat, geo, cands, leaving, off_pivot)
        if len(lines) > 1:
            clock.mark("edges")
            angles = ", ".join(f"{math.degrees(math.atan(f.b)):+.2f}" for f, _ in lines)
            return NoMeasurement("two_candidate_lines",
                                 f"{len(lines)} rope-like lines pass the pivot test, image angles {angles} deg")
        fit0, width0 = lines[0]
        u, wid, ok, contamination = det.subpixel_edges(roi, fit0, width0, noise_dn, geo)
        clock.mark("edges")

        min_rows = p.min_row_share * geo.n_rows
        if ok.sum() < min_rows:
            return NoMeasurement("rope_not_found", f"both rope edges found in only {int(ok.sum())} of "
                                 f"{geo.n_rows} rows")
        v_ok, u_ok = geo.v[ok], u[ok]
        fit = robust_line(v_ok, u_ok, v_mid=geo.v_mid, floor_px=0.02)
        if fit is None or fit.n_used < min_rows:
            return NoMeasurement("rope_not_found", f"the rope centre is straight in only "
                                 f"{0 if fit is None else fit.n_used} of {geo.n_rows} rows")
        dx = geo.v_p - fit.v_mid
        miss = geo.u_p - (fit.a + fit.b * dx)
        # The free slope's error in the gate: the fit's, and the systematic tilt that its residuals
        # cannot show (over the pivot's lever arm it is what the miss scatters by at high resolution).
        span_px = float(v_ok[fit.inliers].max() - v_ok[fit.inliers].min())
        sigma_b_gate = math.hypot(fit.sigma_b, p.slope_floor_px / max(span_px, 1.0))
        sigma_miss = math.hypot(fit.sigma_a, dx * sigma_b_gate)
        if cal.pivot_tolerance_px is not None and abs(miss) > cal.pivot_tolerance_px:
            return NoMeasurement("rope_off_pivot", f"the rope line passes {miss:+.1f} px beside the pivot "
                                 f"(tolerance {cal.pivot_tolerance_px} px)")
        a, b, sigma_b, used = fit.a, fit.b, fit.sigma_b, False
        sp = cal.pivot_sigma_px
        contam = float(np.median(contamination[ok][fit.inliers]))
        # The pivot sharpens the angle only while it agrees with the data: a pivot that the free
        # line misses by more than the combined errors would bias it, and so would a centre line
        # shifted sideways by structure along the edges; then the free line stands.
        if sp is not None and abs(miss) <= p.pivot_gate * math.hypot(sigma_miss, sp) \
                and contam <= p.max_contamination:
            inl = fit.inliers
            a, b, sigma_b = with_pivot(v_ok[inl], u_ok[inl], fit, geo.u_p, geo.v_p, sp)
            used = True
        elif sp is not None:
            # Two answers disagree (the free line, the line through the pivot) and this frame
            # cannot tell which is wrong: report the free line, with the disagreement as part of
            # its uncertainty, so that a doubtful angle never comes with high confidence.
            b_pivot = (fit.a - geo.u_p) / (fit.v_mid - geo.v_p)
            sigma_b = math.hypot(sigma_b, b - b_pivot)
        reading = self._reading(frame, geo, a, b, fit.v_mid, sigma_b, fit.n_used, clock,
                                width_px=float(np.median(wid[ok][fit.inliers])), pivot_miss_px=float(miss),
                                pivot_used=used, extra={"residual_px": fit.scale_px, "noise_dn": noise_dn,
                                                          "edge_contamination": contam})
        clock.mark("geometry")
        if reading.sigma_deg > p.max_sigma_deg:
            return NoMeasurement("fit_uncertain", f"angle standard error {reading.sigma_deg:.3f} deg exceeds "
                                 f"{p.max_sigma_deg} deg (residual {fit.scale_px:.2f} px over {fit.n_used} rows)")
        return reading

    def _why_not(self, raw, sat, geo, cands, leaving, off_pivot) -> NoMeasurement:
        """The most specific reason when no candidate line survived."""
        clipped = np.count_nonzero(raw >= sat) / raw.size if raw.ndim == 2 else \
            np.count_nonzero((raw >= sat).any(axis=-1)) / (raw.shape[0] * raw.shape[1])
        if off_pivot:
            miss, _ = min(off_pivot, key=lambda m: abs(m[0]))
            return NoMeasurement("rope_off_pivot", f"the nearest rope-like line passes {miss:+.1f} px beside the "
                                 f"pivot (tolerance {self.calibration.pivot_tolerance_px} px)")
        if leaving:
            return NoMeasurement("rope_leaves_roi", "the rope line crosses the side of the ROI "
                                 f"(columns {geo.left}..{geo.right})")
        if clipped > 0.5:
            return NoMeasurement("frame_saturated", f"no rope found and {100 * clipped:.0f} % of the ROI is clipped")
        return NoMeasurement("rope_not_found", f"{len(cands)} bar candidates, none spans "
                             f"{self.refined_params.min_row_share:.0%} of the {geo.n_rows} ROI rows")

    # -- paper -------------------------------------------------------------------------------------

    def _measure_paper(self, frame: Frame, raw, roi, geo: RoiGeometry, sat: float, clock: _Clock) -> SwayResult:
        p, cal = self.paper_params, self.calibration
        black = cal.black_level_dn if cal.polarity == "dark" else 0.0
        binary = binarise(roi, black + p.threshold * (sat - black))
        clock.mark("threshold")
        col, found = find_edges(binary)
        clock.mark("edges")
        n = int(found.sum())
        if n < max(3, p.min_row_share * geo.n_rows):
            return NoMeasurement("rope_not_found", f"a bright-to-dark transition in only {n} of {geo.n_rows} rows")
        width = self._paper_rope_width(binary, found)
        if isinstance(width, NoMeasurement):
            return width
        v = geo.v[found]
        a, b, vm, rms = measure_line(v, geo.left + col[found])
        x = v - vm
        sxx = float((x * x).sum())
        if sxx <= 0:
            return NoMeasurement("rope_not_found", "edge rows do not span the ROI")
        if rms > p.max_residual_px:
            return NoMeasurement("rope_not_found", f"the edge points scatter {rms:.1f} px rms about their line "
                                 f"(a rope's whole-pixel edges: at most {p.max_residual_px} px)")
        # the line is the rope's left edge: its centre lies half a width to the right
        miss = geo.u_p - (a + 0.5 * width + b * (geo.v_p - vm))
        if cal.pivot_tolerance_px is not None and abs(miss) > cal.pivot_tolerance_px:
            return NoMeasurement("rope_off_pivot", f"the edge line's rope passes {miss:+.1f} px beside the pivot "
                                 f"(tolerance {cal.pivot_tolerance_px} px)")
        # whole-pixel edges carry at least the quantisation error of 1/sqrt(12) px
        sigma_b = max(rms, 1 / math.sqrt(12)) / math.sqrt(sxx)
        reading = self._reading(frame, geo, a, b, vm, sigma_b, n, clock, pivot_miss_px=float(miss),
                                extra={"residual_px": rms})
        clock.mark("geometry")
        return reading

    def _paper_rope_width(self, binary: np.ndarray, found: np.ndarray) -> float | NoMeasurement:
        """Median width [px] of the dark runs the paper's edges start, or why they are not one rope."""
        p, (w_lo, w_hi) = self.paper_params, self.calibration.rope_width_px
        widths, n_wide = run_widths(binary, (w_lo, w_hi))
        w = float(np.median(widths[found]))
        if not w_lo <= w <= w_hi:
            return NoMeasurement("rope_not_found", f"the dark run after the edge is {w:.1f} px wide (median over "
                                 f"{int(found.sum())} rows); the rope is {w_lo:g} to {w_hi:g} px")
        two = float(np.mean(n_wide[found] >= 2))
        if two > p.max_two_run_share:
            return NoMeasurement("two_candidate_lines", f"{two:.0%} of the edge rows hold two or more rope-wide dark "
                                 f"runs (at most {p.max_two_run_share:.0%})")
        return w


#: mode -> pipeline; the sensor's ``mode`` must be one of these keys.
METHODS: dict[str, Callable] = {
    "refined": RopeSwaySensor._measure_refined,
    "paper": RopeSwaySensor._measure_paper,
}
