"""``MotionStereo``: the production motion-stereo sensor (refined mode) and the paper's method.

Refined pipeline, one pair:

1. check the frames (sizes, DN inside the bit depth, black / saturated / constant); baseline
   direction and length from the encoder counts, along one crane axis (a stationary axis's count
   flicker is not motion: :func:`.baseline.encoder_translation`);
2. track corners across the pair and fit the relative rotation (:mod:`.rectify`);
3. rectify the second image (and the first only if the baseline is not along its rows or the lens
   distorts), so that matches lie on the same row;
4. dense disparity on the rectified pair (:mod:`.dense`);
5. find the checkerboards in both original images, refine their corners, carry the corners into
   the rectified frame analytically (no resampling blur) and pair boards across the views; fit
   each axis-aligned board's columns with a model of its (possibly saturated) pixels
   (:func:`.markers.fit_columns`) for its disparity and square size;
6. read the levelling staff's band edges in both original images and carry them into the
   rectified frame; fuse encoders, rotation fit, staff and the boards' known squares
   (:mod:`.baseline`): references at different depths separate the baseline from the offset
   that the rotation fit leaves; counts that the references contradict are rejected
   (``baseline_inconsistent``, :func:`.baseline.fuse`);
7. range the markers from their disparities, each with the baseline fitted without its own size
   reading, with propagated uncertainty; turn the dense disparity into depth on the first image's
   grid.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from sensors.common import Frame, NoMeasurement, SensorInputError, check_dn_range
from sensors.stereo import dense as dense_mod
from sensors.stereo import floor as floor_mod
from sensors.stereo import markers as markers_mod
from sensors.stereo import paper as paper_mod
from sensors.stereo import rectify as rect_mod
from sensors.stereo.baseline import ScaleReading, camera_centre_crane_m, encoder_translation, fuse
from sensors.stereo.markers import lattice_anisotropy, lattice_steps
from sensors.stereo.occlusion import occluded_band
from sensors.stereo.contract import MarkerRange, StereoCalibration, StereoResult
from sensors.stereo.dense import DenseMatcherSpec
from sensors.stereo.staff import find_staff_rows, staff_edges, staff_from_edges

#: Reason codes of the NoMeasurement values this sensor returns (stable: harnesses count them).
REASONS = {
    "size_mismatch": "the two frames (or a frame and the calibration) differ in size",
    "frame_black": "a frame is (nearly) black",
    "frame_saturated": "most of a frame is at the saturation level",
    "frame_constant": "a frame has no contrast",
    "baseline_zero": "trolley and bridge counts did not change between the shots",
    "baseline_inconsistent": "the encoder counts contradict the images (both axes moved, or the counts disagree "
                             "with the image references and too few references agree to overrule them)",
    "too_few_features": "too few features tracked across the pair to estimate the rotation",
    "marker_not_in_second_view": "a marker found in the first image has no partner in the second",
    "marker_not_in_first_view": "a marker found in the second image has no partner in the first (refined mode "
                                "looks in the second image only where a first-view board can be)",
    "marker_incomplete": "a cluster of checkerboard corners that is not a complete board",
    "marker_mismatch": "a paired board's corners do not line up on the rectified rows",
    "staff_not_found": "no levelling staff in the image rows",
    "staff_ambiguous": "the staff's band edges disagree about its disparity",
    "staff_inconsistent": "the staff and the encoders disagree beyond their uncertainties",
    "staff_not_along_baseline": "the baseline does not run along the staff",
}

#: A frame is black when its 99th percentile is below this share of the saturation level.
BLACK_P99_SHARE = 0.02
#: A frame is saturated when this share of its pixels sits at the saturation level.
SATURATED_SHARE = 0.5
#: A frame is constant when its standard deviation is below this many DN (8-bit scale).
CONSTANT_STD_DN = 0.5
#: Vertical tolerance for pairing a board across rectified views [px].
PAIR_ROW_TOL_PX = 3.0
#: In paper mode (no rectification) the rows can be off by the rotation: wider tolerance [px].
PAIR_ROW_TOL_PAPER_PX = 6.0
#: Margin beyond a board's predicted second-view box, on top of one square [px].
SECOND_VIEW_MARGIN_PX = 6.0
#: Largest per-corner row residual of a paired board in refined mode [px].
CORNER_ROW_TOL_PX = 1.0
#: Floor on a marker's mean corner-disparity sigma [px] (sub-pixel corners are not better).
MARKER_DISPARITY_SIGMA_FLOOR_PX = 0.01
#: Floor on a board's relative square-size sigma (its lattice fit is not better than this).
MARKER_SCALE_SIGMA_FLOOR = 5e-4
#: A board is a size reference only if its column and row steps agree (and are square) to this
#: share: a board tilted by 10 degrees shortens one of them by 1.5 %.
BOARD_ANISOTROPY_MAX = 0.015
#: Floor on the column fit's board-centre sigma per view [px]: the fit's own sigma counts only the
#: pixel noise; where the whites saturate, edges at some pixel phases carry no position. Measured on
#: 24 rendered paper-lab pairs at 16 spp (12 of them rotated): 0.006 to 0.017 px rms per view; with
#: this floor the marker z-scores have an rms of 0.8 and 99 % lie inside 2 sigma (0.010 gives 0.9
#: and 97 %, 0.008 gives 1.0 and 94 %).
COLUMN_FIT_SIGMA_FLOOR_PX = 0.012
#: The column fit's board disparity is used while the corners' agrees with it within this many
#: combined standard errors (measured: at most 1.3 on paper-lab and the nine-board layout's clean
#: boards, 3.5 for a board whose margin touches the staff).
COLUMN_FIT_CONSISTENCY = 3.0
#: 1-sigma disparity precision assumed for the dense map in refined mode [px] (the Motorcycle A50
#: of 0.12 px is a median absolute error, i.e. about 0.18 px sigma; synthetic floors do better).
DENSE_SIGMA_PX = 0.15
#: Rows beyond the staff's core rows that take its disparity in the dense map (its outer rows
#: mix staff and floor, which lie 6 mm apart: 0.02 px of disparity).
STAFF_DENSE_MARGIN_ROWS = 2
#: Dense profile of the refined mode (see :data:`sensors.stereo.dense.PROFILES`): the real-time one.
DEFAULT_DENSE_PROFILE = "fast"
#: The floor gate of the dense map: a disparity short of the floor's by more than 1 px, or this many
#: sigmas of the fitted offset where that is more, is a mismatch.
FLOOR_GATE_SIGMAS = 3.0
#: A rotation fit whose offset the floor contradicts by more than this many sigmas is replaced by the
#: crane's rotation tolerance (the calibration's ``rotation_sigma_rad``) in the baseline fusion.
ROTATION_CONTRADICTED_SIGMAS = 5.0
#: The staff is read from row profiles of the original images: it may cross at most this many rows
#: from one image edge to the other (a 2 mrad roll tilts it by 1.3 px over 640 columns) [px].
STAFF_MAX_TILT_PX = 4.0


def _frame_stats(img: np.ndarray, saturation_dn: int) -> tuple[float, float, float]:
    """99th percentile, share at saturation and standard deviation of a frame, in one pass.

    Integer frames go through a histogram (``bincount``): far cheaper than sorting for a
    percentile; float (colour-averaged) frames fall back to NumPy. The histogram is as long as the
    largest DN: the caller has checked the values against the bit depth (:func:`check_dn_range`).
    """
    if np.issubdtype(img.dtype, np.integer) and img.size:
        h = np.bincount(img.ravel(), minlength=int(saturation_dn) + 1).astype(np.float64)
        v = np.arange(h.size, dtype=np.float64)
        n = h.sum()
        c = np.cumsum(h)
        p99 = float(np.searchsorted(c, 0.99 * n))
        mean = float(h @ v) / n
        std = float(np.sqrt(max(float(h @ (v * v)) / n - mean * mean, 0.0)))
        return p99, float(h[int(saturation_dn):].sum() / n), std
    g = np.asarray(img, np.float32)
    return float(np.percentile(g, 99)), float(np.mean(g >= saturation_dn)), float(g.std())


@dataclass(frozen=True)
class _Prepared:
    g1: np.ndarray
    g2: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    t_cam: np.ndarray
    encoder_b: float
    encoder_sigma: float
    saturation_dn: float = 255.0


@dataclass(frozen=True)
class _PairedBoard:
    """A board seen in both views: corners, rectified corners and its measured disparity.

    ``disparity_px`` holds one rectified disparity per corner (before the offset correction);
    when the column fit worked (``fitted``) their mean is the fit's, otherwise the corners'.
    ``step_px`` is the square's size in the rectified views (mean of both) with its sigma.
    """

    index: int
    corners1: np.ndarray
    c1r: np.ndarray
    c2r: np.ndarray
    disparity_px: np.ndarray
    sigma_disparity_px: float
    step_px: float
    sigma_step_px: float
    fitted: bool


class MotionStereo:
    """Motion stereo from two frames and their encoder counts (implements ``StereoSensor``).

    ``mode`` is ``"refined"`` (this module's method) or ``"paper"`` (the paper's, for comparison);
    ``dense`` overrides the dense matcher settings (default: the calibration's disparity range);
    ``compute_dense=False`` skips the dense map (markers and baseline only; the maps are all NaN).
    """

    def __init__(self, cal: StereoCalibration, mode: str = "refined", *, dense: DenseMatcherSpec | None = None,
                 compute_dense: bool = True) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown motion-stereo mode {mode!r}; valid: {', '.join(MODES)}")
        if not isinstance(cal, StereoCalibration):
            raise TypeError(f"cal must be a StereoCalibration, got {type(cal).__name__}")
        self.cal = cal
        self.mode = mode
        lo, hi = cal.disparity_range_px
        self.dense_spec = dense or DenseMatcherSpec(min_disparity_px=int(lo), num_disparities=int(hi - lo),
                                                    profile=DEFAULT_DENSE_PROFILE)
        self.compute_dense = compute_dense

    # ------------------------------------------------------------------ input checks
    def _prepare(self, first: Frame, second: Frame) -> _Prepared | NoMeasurement:
        for name, f in (("first", first), ("second", second)):
            if not isinstance(f, Frame):
                raise SensorInputError(f"{name} must be a sensors.common.Frame, got {type(f).__name__}")
            if f.counts is None:
                raise SensorInputError(f"{name} frame has no encoder counts; motion stereo needs them")
        cal = self.cal
        s1, s2 = first.image.shape[:2], second.image.shape[:2]
        if s1 != s2:
            return NoMeasurement("size_mismatch", f"first frame is {s1[1]}x{s1[0]}, second {s2[1]}x{s2[0]}")
        if s1 != (cal.height_px, cal.width_px):
            return NoMeasurement("size_mismatch",
                                 f"frames are {s1[1]}x{s1[0]}, the calibration is {cal.width_px}x{cal.height_px}")
        grays = []
        for name, f in (("first", first), ("second", second)):
            check_dn_range(f.image, f.bit_depth, f"{name} frame")
            g = f.gray()
            sat = f.saturation_dn
            p99, share, std = _frame_stats(f.image if f.image.ndim == 2 else g, sat)
            if p99 < BLACK_P99_SHARE * sat:
                return NoMeasurement("frame_black", f"{name} frame: 99th percentile {p99:.1f} DN of {sat}")
            if share >= SATURATED_SHARE:
                return NoMeasurement("frame_saturated", f"{name} frame: {share:.0%} of pixels at {sat} DN")
            if std * 255.0 / sat < CONSTANT_STD_DN:
                return NoMeasurement("frame_constant", f"{name} frame: standard deviation {std:.3f} DN")
            grays.append((g, sat))
        moved = encoder_translation(cal, first.counts, second.counts)
        if isinstance(moved, NoMeasurement):
            return moved
        t_crane, sigma = moved
        b = float(np.linalg.norm(t_crane))
        if b == 0.0:
            return NoMeasurement("baseline_zero",
                                 f"counts {first.counts} and {second.counts} give no trolley or bridge movement")
        (g1, sat1), (g2, sat2) = grays
        u1, u2 = dense_mod.to_uint8(first.image if first.image.ndim == 2 else g1.astype(np.uint16), sat1), \
            dense_mod.to_uint8(second.image if second.image.ndim == 2 else g2.astype(np.uint16), sat2)
        if u1.dtype != np.uint8:
            u1 = u1.astype(np.uint8)
        if u2.dtype != np.uint8:
            u2 = u2.astype(np.uint8)
        return _Prepared(g1, g2, u1, u2, cal.R @ t_crane, b, sigma, float(min(sat1, sat2)))

    def measure(self, first: Frame, second: Frame) -> StereoResult | NoMeasurement:
        """Measure one pair; see :class:`sensors.stereo.StereoSensor`."""
        t0 = time.perf_counter()
        prep = self._prepare(first, second)
        if isinstance(prep, NoMeasurement):
            return prep
        timings = {"check": (time.perf_counter() - t0) * 1e3}
        centre = tuple(float(v) for v in camera_centre_crane_m(self.cal, first.counts))
        out = MODES[self.mode](self, prep, timings, centre)
        if isinstance(out, StereoResult):
            out.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
        return out

    # ------------------------------------------------------------------ refined
    def _refined(self, prep: _Prepared, timings: dict, centre) -> StereoResult | NoMeasurement:
        cal = self.cal
        t_dir = prep.t_cam / prep.encoder_b
        clock = time.perf_counter()

        def lap(name: str) -> None:
            nonlocal clock
            now = time.perf_counter()
            timings[name] = (now - clock) * 1e3
            clock = now

        lo, hi = cal.disparity_range_px
        guess = -0.5 * (lo + hi) * np.array([t_dir[0], t_dir[1]]) / max(np.hypot(t_dir[0], t_dir[1]), 1e-9)
        p1, p2 = rect_mod.track(prep.u1, prep.u2, guess)
        rot = rect_mod.estimate_rotation(p1, p2, cal, t_dir)
        if isinstance(rot, NoMeasurement):
            return rot
        R = rect_mod.rodrigues(rot.rotation_rad)
        rect = rect_mod.rectification(cal, R, t_dir)
        first_r_u8 = prep.u1 if rect.first_identity else rect_mod.warp(prep.u1, cal, rect.R_rect)
        second_r_u8 = rect_mod.warp(prep.u2, cal, rect.R_second)
        lap("rectify")

        if self.compute_dense:
            disp_r = dense_mod.match(first_r_u8, second_r_u8, self.dense_spec)
        else:
            disp_r = np.full(first_r_u8.shape, np.nan, np.float32)
        lap("dense")

        matched, missing = self._pair_boards(prep, rect, subpixel=True)
        paired = self._measure_pairs(prep, rect, matched)
        lap("markers_detect")

        # residual horizontal offset from the rotation about the rectified vertical axis
        cov_rect = rect.R_rect @ rot.cov @ rect.R_rect.T
        sigma_eps = float(cal.fx_px * np.sqrt(max(cov_rect[1, 1], 1e-18)))
        floor = self._floor(disp_r, rect, prep.encoder_b, sigma_eps)
        # the staff's period ambiguity is resolved about the disparity predicted with the floor's offset
        staff, staff_ref = self._staff(prep, rect, R, float(floor.coef_px[0]) if floor else 0.0)
        refs = [staff_ref] if staff_ref is not None else []
        refs += [r for r in (self._board_reference(b) for b in paired) if r is not None]
        if floor:
            refs.append(floor.as_reference(cal))
            # On a bare floor the rotation fit is degenerate and can miss by many of its own
            # sigmas; where the calibrated floor contradicts it, only the crane's tolerance stands.
            if abs(floor.coef_px[0]) > ROTATION_CONTRADICTED_SIGMAS * float(np.hypot(sigma_eps, np.sqrt(floor.cov[0, 0]))):
                sigma_eps = max(sigma_eps, cal.fx_px * cal.rotation_sigma_rad)
        fit = fuse(encoder_baseline_m=prep.encoder_b, encoder_sigma_m=prep.encoder_sigma, sigma_eps_px=sigma_eps,
                   references=refs, staff=staff, translation_cam_m=prep.t_cam)
        if isinstance(fit, NoMeasurement):
            return fit
        if self.compute_dense and "staff" in fit.estimate.references and rect.first_identity:
            # A periodic pattern along the baseline is ambiguous for any matcher (SGBM can lock a
            # few band periods off, 15 px on the drawn staff); the staff's own lattice reading is not.
            lo, hi = staff.rows
            c0, c1 = staff.columns
            r0, r1 = max(lo - STAFF_DENSE_MARGIN_ROWS, 0), min(hi + STAFF_DENSE_MARGIN_ROWS + 1, disp_r.shape[0])
            disp_r[r0:r1, max(int(np.floor(c0)), 0):int(np.ceil(c1)) + 1] = np.float32(staff.disparity_px)
        lap("baseline")

        ranges = [self._range_refined(b, fit, rect) for b in paired]
        lap("markers_range")

        if self.compute_dense:
            disp_r[occluded_band(disp_r)] = np.nan  # what the second shot could not see: unknown
        disparity, depth, depth_sigma = self._depth_refined(disp_r, fit, rect, floor)
        lap("depth")
        # the offset eps is a rotation about the rectified y axis that the features could not pin
        # down (the floor's x y and y terms stay out: the features pin wx far better, and on
        # rendered pairs those terms carry more than a rotation)
        w = rot.rotation_rad + rect.R_rect.T @ np.array([0.0, -fit.eps_px / cal.fx_px, 0.0])
        # and the fusion pins that component down far better than the features did
        cov_w = cov_rect.copy()
        cov_w[1, :] = cov_w[:, 1] = 0.0
        cov_w[1, 1] = float(fit.cov[1, 1]) / cal.fx_px ** 2
        sig = np.sqrt(np.clip(np.diag(rect.R_rect.T @ cov_w @ rect.R_rect), 0, None))
        return StereoResult(mode="refined", baseline=fit.estimate, rotation_rad=tuple(float(v) for v in w),
                            markers=tuple(ranges), missing_markers=tuple(missing), disparity_px=disparity,
                            depth_m=depth, depth_sigma_m=depth_sigma, timings_ms=timings,
                            camera_centre_crane_m=centre, rotation_sigma_rad=tuple(float(v) for v in sig),
                            n_features=rot.n_matches)

    def _staff(self, prep: _Prepared, rect, R: np.ndarray, offset_px: float = 0.0):
        """Read the levelling staff: band edges found in each original image, carried analytically.

        The edges are located on each image's own pixel grid and only their coordinates are moved
        into the rectified frame (as the marker corners are): resampling the image first would bias
        them (see :func:`sensors.stereo.staff.staff_from_edges`). The band period leaves the staff's
        disparity ambiguous by whole periods; the reading is taken nearest the encoders' disparity
        plus ``offset_px``, the disparity offset that the floor measured (0 without a floor). A
        rotation fit that misses by more than half a period (4.8 px per band pair at 8.5 m and a
        1024 px focal length, against a crane tolerance of 3 mrad = 3 px) would otherwise lock the
        staff a period off, and the staff, the most precise reference, would overrule the floor.
        """
        cal = self.cal
        if cal.staff_graduation_m is None:
            return None, None
        reading, edges = self._read_staff(prep, rect, R, offset_px)
        if isinstance(reading, NoMeasurement):
            return reading, None
        x = (np.concatenate(edges[0]) - (cal.cx_px - 0.5)) / cal.fx_px
        return reading, ScaleReading("staff", cal.staff_graduation_m, reading.period_px, reading.ratio,
                                     reading.sigma_ratio, gain=float(np.mean(1.0 + x * x)))

    def _read_staff(self, prep: _Prepared, rect, R: np.ndarray, offset_px: float):
        cal = self.cal
        # the staff lies along crane x; it helps only if the baseline runs along it, and then it
        # lies along the rectified rows
        staff_dir = rect.R_rect @ cal.R @ np.array([1.0, 0.0, 0.0])
        if abs(staff_dir[0]) < 0.999:
            return NoMeasurement("staff_not_along_baseline",
                                 f"the staff's direction in the rectified image is {np.round(staff_dir, 3).tolist()}"), None
        floor_z = float(cal.camera_origin_crane_m[2])
        p_pred = cal.fx_px * cal.staff_graduation_m / floor_z
        d_pred = prep.encoder_b * p_pred / cal.staff_graduation_m + offset_px
        edges, band = [], None
        for img, R_cam, R_param in ((prep.g1, np.eye(3), None if rect.first_identity else rect.R_rect),
                                    (prep.g2, R, rect.R_second)):
            # in each original image the staff must run along the rows (to within a pixel or so
            # across the image); the row band is shrunk by the tilt so that it stays on the staff
            d = R_cam @ cal.R @ np.array([1.0, 0.0, 0.0])
            slope = abs(d[1] / d[0]) if abs(d[0]) > 1e-9 else np.inf
            tilt_px = slope * cal.width_px
            if tilt_px > STAFF_MAX_TILT_PX:
                return NoMeasurement("staff_not_along_baseline",
                                     f"the staff crosses {tilt_px:.1f} image rows from edge to edge (at most "
                                     f"{STAFF_MAX_TILT_PX:g}); its edges cannot be read from row profiles"), None
            rows = find_staff_rows(img, p_pred)
            if isinstance(rows, NoMeasurement):
                return rows, None
            lo, hi = rows
            shrink = int(np.ceil(0.5 * tilt_px))
            if hi - lo - 2 * shrink >= 2:
                lo, hi = lo + shrink, hi - shrink
            band = band or (lo, hi)
            v_mid = 0.5 * (lo + hi)
            carried = []
            for u in staff_edges(img[lo:hi + 1], p_pred):
                if R_param is None or u.size == 0:
                    carried.append(u)
                else:
                    pts = np.column_stack([u, np.full(u.size, v_mid)])
                    carried.append(rect_mod.to_rectified(pts, cal, R_param)[:, 0])
            edges.append(tuple(carried))
        return staff_from_edges(edges[0], edges[1], predicted_period_px=p_pred, predicted_disparity_px=d_pred,
                                rows=band), edges

    def _measure_pairs(self, prep: _Prepared, rect, matched) -> list[_PairedBoard]:
        """Disparity and square size of each paired board: from the column fit where it applies.

        The column fit (:func:`sensors.stereo.markers.fit_columns`) models the saturated white
        squares; the corners stay for the rows, the rays and for boards it cannot fit.
        """
        cal = self.cal
        cols, rows = cal.inner_corners
        items = []
        for _, c1o, c2o, _, _ in matched:
            items += [(prep.g1, markers_mod.Board(c1o, 0.0)), (prep.g2, markers_mod.Board(c2o, 0.0))]
        fits = markers_mod.fit_columns(items, cal.inner_corners, prep.saturation_dn) if items else []
        # the fitted board centres (at each board's middle row), carried into the rectified frame
        # in one call per view
        both = [n for n in range(len(matched)) if fits[2 * n] is not None and fits[2 * n + 1] is not None]
        p1 = np.array([[fits[2 * n].centre_x_px, matched[n][1][:, 1].mean()] for n in both]).reshape(-1, 2)
        p2 = np.array([[fits[2 * n + 1].centre_x_px, matched[n][2][:, 1].mean()] for n in both]).reshape(-1, 2)
        if both:
            p1r = p1 if rect.first_identity else rect_mod.to_rectified(p1, cal, rect.R_rect)
            p2r = rect_mod.to_rectified(p2, cal, rect.R_second)
        fitted_d = {n: float(p1r[k, 0] - p2r[k, 0]) for k, n in enumerate(both)}
        if both and cal.has_distortion:
            # The column step is measured on the original (distorted) grid: the lens scales a square
            # there by its local magnification (k1 = -0.25 at the paper-lab corners: ~7 %), so each
            # fit's step is carried into the rectified frame like its centre.
            for k, n in enumerate(both):
                for j, (p, R_param) in enumerate(((p1[k], None if rect.first_identity else rect.R_rect),
                                                  (p2[k], rect.R_second))):
                    f = fits[2 * n + j]
                    m = _rectified_magnification(p, f.step_px, cal, R_param)
                    fits[2 * n + j] = replace(f, step_px=f.step_px * m, sigma_step_px=f.sigma_step_px * m)
        out = []
        for n, (i, c1o, c2o, c1r, c2r) in enumerate(matched):
            d = c1r[:, 0] - c2r[:, 0]
            f1, f2 = fits[2 * n], fits[2 * n + 1]
            sig_corners = max(float(d.std(ddof=1)) / np.sqrt(cols), MARKER_DISPARITY_SIGMA_FLOOR_PX)
            sig_fit = float(np.hypot(max(f1.sigma_centre_px, COLUMN_FIT_SIGMA_FLOOR_PX),
                                     max(f2.sigma_centre_px, COLUMN_FIT_SIGMA_FLOOR_PX))) if n in fitted_d else np.inf
            # Two readings of one disparity: a fit that the corners contradict was spoiled by
            # structure beside the board (a staff's stripes under its margin), so the corners stand.
            if n in fitted_d and abs(fitted_d[n] - float(d.mean())) <= \
                    COLUMN_FIT_CONSISTENCY * float(np.hypot(sig_fit, sig_corners)):
                d = d - d.mean() + fitted_d[n]
                sig_d = sig_fit
                step = 0.5 * (f1.step_px + f2.step_px)
                sig_step = float(np.sqrt(0.5 * (f1.sigma_step_px ** 2 + f2.sigma_step_px ** 2)))
                fitted = True
            else:
                lat = [lattice_steps(c, cols, rows) for c in (c1r, c2r)]
                sig_d = sig_corners
                step = 0.5 * (lat[0].scale_px + lat[1].scale_px)
                # the two views' lattice errors are largely common (same rows, same pixel phase)
                sig_step = float(np.sqrt(0.5 * (lat[0].sigma_px ** 2 + lat[1].sigma_px ** 2)))
                fitted = False
            if max(lattice_anisotropy(c, cols, rows) for c in (c1r, c2r)) > BOARD_ANISOTROPY_MAX:
                sig_step = np.inf  # not fronto-parallel: no size reference
            out.append(_PairedBoard(i, c1o, c1r, c2r, d, sig_d, step, max(sig_step, MARKER_SCALE_SIGMA_FLOOR * step),
                                    fitted))
        return out

    def _board_reference(self, b: _PairedBoard) -> ScaleReading | None:
        """A paired board as a reference of known size: its square in pixels and its disparity.

        Only for a board that faces the camera: its corner lattice must be a similarity (equal
        column and row steps, square angles) to within :data:`BOARD_ANISOTROPY_MAX` in both views;
        a tilted board's square shrinks along the tilt and would read a wrong depth.
        """
        cal = self.cal
        if not np.isfinite(b.sigma_step_px):
            return None
        q = b.step_px
        ratio = float(b.disparity_px.mean()) / q
        sigma_ratio = float(np.hypot(b.sigma_disparity_px / q, ratio * b.sigma_step_px / q))
        x = (b.c1r[:, 0] - (cal.cx_px - 0.5)) / cal.fx_px
        return ScaleReading(f"marker {b.index}", cal.marker_square_m, q, ratio, sigma_ratio,
                            gain=float(np.mean(1.0 + x * x)))

    def _second_view_regions(self, boards, rect) -> np.ndarray:
        """Where each first-view board can be in the second image: its rectified box shifted over
        the searched disparities (plus the pairing tolerances), carried back into the second image
        and widened by a square; only there are candidates kept (the other candidates, mostly floor
        texture, cost time and pair with nothing)."""
        cal = self.cal
        lo, hi = cal.disparity_range_px
        out = []
        for b in boards:
            c = b.corners if rect.first_identity else rect_mod.to_rectified(b.corners, cal, rect.R_rect)
            (x0, y0), (x1, y1) = c.min(axis=0), c.max(axis=0)
            m = b.spacing_px + SECOND_VIEW_MARGIN_PX
            box = np.array([[x0 - hi - 2, y0 - PAIR_ROW_TOL_PX], [x1 - lo + 2, y0 - PAIR_ROW_TOL_PX],
                            [x0 - hi - 2, y1 + PAIR_ROW_TOL_PX], [x1 - lo + 2, y1 + PAIR_ROW_TOL_PX]])
            q = rect_mod.from_rectified(box, cal, rect.R_second)
            out.append([q[:, 0].min() - m, q[:, 1].min() - m, q[:, 0].max() + m, q[:, 1].max() + m])
        return np.array(out).reshape(-1, 4)

    def _pair_boards(self, prep: _Prepared, rect, *, subpixel: bool):
        """Boards in both views, paired; returns ([(index, c1_orig, c1_rect, c2_rect)], [NoMeasurement])."""
        cal = self.cal
        inner = cal.inner_corners
        b1, part1 = markers_mod.detect_boards(prep.g1, inner, subpixel=subpixel)
        b2, part2 = markers_mod.detect_boards(prep.g2, inner, subpixel=subpixel,
                                              regions=None if rect is None else self._second_view_regions(b1, rect))
        missing: list[NoMeasurement] = []
        if b1:
            centres = np.array([b.centre for b in b1])
            heights = np.array([b.spacing_px * (inner[1] + 1) for b in b1])
            b1 = [b1[i] for i in markers_mod.reading_order(centres, heights)]
        if rect is None:
            to_r1 = to_r2 = (lambda c: c)
            row_tol = PAIR_ROW_TOL_PAPER_PX
        else:
            to_r1 = (lambda c: c) if rect.first_identity else (lambda c: rect_mod.to_rectified(c, cal, rect.R_rect))
            to_r2 = lambda c: rect_mod.to_rectified(c, cal, rect.R_second)  # noqa: E731
            row_tol = PAIR_ROW_TOL_PX
        # all boards of a view carried in one call
        r1 = np.split(to_r1(np.concatenate([b.corners for b in b1])), len(b1)) if b1 else []
        r2 = np.split(to_r2(np.concatenate([b.corners for b in b2])), len(b2)) if b2 else []
        lo, hi = cal.disparity_range_px
        used = set()
        matched = []
        means2 = [c2.mean(axis=0) for c2 in r2]
        for i, (b, c1) in enumerate(zip(b1, r1)):
            m1 = c1.mean(axis=0)
            best, best_dv = None, np.inf
            for j, (bb, m2) in enumerate(zip(b2, means2)):
                if j in used:
                    continue
                dv, du = abs(m1[1] - m2[1]), m1[0] - m2[0]
                if dv < row_tol and lo - 2 <= du <= hi + 2 and abs(bb.spacing_px / b.spacing_px - 1) < 0.2 and dv < best_dv:
                    best, best_dv = j, dv
            u, v = (b.centre + 0.5)
            if best is None:
                missing.append(NoMeasurement("marker_not_in_second_view",
                                             f"marker {i} at ({u:.1f}, {v:.1f}) px in the first image has no partner"))
                continue
            c2 = r2[best]
            if rect is not None and np.max(np.abs(c1[:, 1] - c2[:, 1])) > CORNER_ROW_TOL_PX:
                missing.append(NoMeasurement("marker_mismatch",
                                             f"marker {i} at ({u:.1f}, {v:.1f}) px: corner rows differ by up to "
                                             f"{np.max(np.abs(c1[:, 1] - c2[:, 1])):.2f} px after rectification"))
                used.add(best)
                continue
            used.add(best)
            matched.append((i, b.corners, b2[best].corners, c1, c2))
        for j, bb in enumerate(b2):
            if j not in used:
                u, v = bb.centre + 0.5
                missing.append(NoMeasurement("marker_not_in_first_view",
                                             f"a marker at ({u:.1f}, {v:.1f}) px in the second image has no partner"))
        for name, parts in (("first", part1), ("second", part2)):
            for pb in parts:
                u, v = pb.centre + 0.5
                missing.append(NoMeasurement("marker_incomplete",
                                             f"{pb.n_corners} checkerboard corners near ({u:.1f}, {v:.1f}) px in the "
                                             f"{name} image do not make a complete board"))
        return matched, missing

    def _range_refined(self, b: _PairedBoard, fit, rect) -> MarkerRange:
        """Range one board with the baseline fitted without its own size reading (independent errors)."""
        cal = self.cal
        B, eps, cov = fit.without(f"marker {b.index}")
        Kinv = np.linalg.inv(cal.K)
        rays = (Kinv @ np.vstack([b.c1r.T, np.ones(len(b.c1r))])).T
        gain = 1.0 + rays[:, 0] ** 2
        d = b.disparity_px - eps * gain
        z_r = cal.fx_px * B / d
        X = (rays * z_r[:, None]) @ rect.R_rect  # rows of R_rect^T X_rect: first-camera axes
        c = X.mean(axis=0)
        r = float(np.linalg.norm(c))
        dm = float(d.mean())
        # r is proportional to B / (d_raw - gain eps): dr/dB = r / B, dr/deps = r gain / d
        J = np.array([r / B, r * float(gain.mean()) / dm])
        var_shared = float(J @ cov @ J)
        sig_disp = r / dm * b.sigma_disparity_px
        sigma = float(np.sqrt(var_shared + sig_disp ** 2))
        u, v = b.corners1.mean(axis=0) + 0.5
        return MarkerRange(index=b.index, centre_px=(float(u), float(v)), range_m=r, z_m=float(c[2]), sigma_m=sigma,
                           sigma_baseline_m=float(np.sqrt(var_shared)), sigma_disparity_m=float(sig_disp),
                           disparity_px=dm, corners_px=b.corners1 + 0.5)

    def _floor(self, disp_r: np.ndarray, rect, baseline_m: float, sigma_eps_px: float):
        """The floor read from the rectified dense disparity (:mod:`.floor`); a falsy value without
        a dense map or a floor in view."""
        if not self.compute_dense:
            return NoMeasurement("floor_not_found", "no dense map computed")
        return floor_mod.read_floor(disp_r, self.cal, rect.R_rect, baseline_m, sigma_eps_px)

    def _floor_disparity_scale(self, shape) -> np.ndarray:
        """Per pixel of the first image: the floor's disparity divided by ``f B`` [1/m].

        A ray with z = 1 loses ``-(R^T ray)_z`` of crane height per unit of z-depth (1 everywhere for
        a camera looking straight down), so it meets the floor at ``z = h / drop`` and the floor's
        disparity there is ``f B drop / h`` (``h`` the camera's height above the floor).
        """
        cal = self.cal
        key = (shape, cal)
        if getattr(self, "_floor_key", None) != key:
            x = (np.arange(shape[1], dtype=np.float32) + np.float32(0.5 - cal.cx_px)) / np.float32(cal.fx_px)
            y = (np.arange(shape[0], dtype=np.float32) + np.float32(0.5 - cal.cy_px)) / np.float32(cal.fy_px)
            # crane z of a camera-axes vector v is R[:, 2] . v (X_crane = R^T X_cam)
            a, b, c = (np.float32(-v) for v in (cal.R[0, 2], cal.R[1, 2], cal.R[2, 2]))
            drop = a * x[None, :] + b * y[:, None] + c
            self._floor_scale = (np.maximum(drop, 0.0) / np.float32(cal.camera_origin_crane_m[2])).astype(np.float32)
            self._floor_key = key
        return self._floor_scale

    def _depth_refined(self, disp_r: np.ndarray, fit, rect, floor):
        """Disparity, z-depth and its sigma on the first image's grid, all float32.

        The offset ``eps (1 + x^2)`` of the fit comes off every disparity, and where the floor was
        read (``floor``) its ``x y`` and ``y`` terms too. Every scalar is cast to float32 first: a
        NumPy float64 scalar (the covariance entries) would silently promote each full-image
        temporary to float64.
        """
        cal = self.cal
        f32 = np.float32
        B = fit.estimate.baseline_m
        fB = cal.fx_px * B
        x = (np.arange(disp_r.shape[1], dtype=np.float32) - f32(cal.cx_px - 0.5)) / f32(cal.fx_px)
        gain = (f32(1.0) + x * x)[None, :]
        d_r = disp_r - f32(fit.eps_px) * gain
        if floor:
            y = ((np.arange(disp_r.shape[0], dtype=np.float32) - f32(cal.cy_px - 0.5)) / f32(cal.fy_px))[:, None]
            d_r -= (f32(floor.coef_px[1]) * x[None, :] + f32(floor.coef_px[2])) * y
        # Nothing lies below the floor: a disparity short of the floor's by more than a pixel (or
        # 3 sigma of the offset, if larger) is a mismatch (SGBM's 0 px would be a point at infinity).
        gate_px = f32(max(1.0, FLOOR_GATE_SIGMAS * float(np.sqrt(max(fit.cov[1, 1], 0.0)))))
        if rect.first_identity:
            with np.errstate(invalid="ignore"):
                d_r[~(d_r > self._floor_disparity_scale(d_r.shape) * f32(fB) - gate_px)] = np.nan
        else:
            d_r[~(d_r > 0)] = np.nan
        with np.errstate(divide="ignore", invalid="ignore"):
            z_r = f32(fB) / d_r
        if rect.first_identity:
            disparity, depth, gain1 = d_r, z_r, gain
        else:
            disparity, _ = rect_mod.to_first_grid(d_r, cal, rect)
            z_r1, factor = rect_mod.to_first_grid(z_r, cal, rect)
            depth = z_r1 * factor
            gain1 = rect_mod.to_first_grid(np.broadcast_to(gain, disp_r.shape).astype(np.float32), cal, rect)[0]
            # beyond the floor by more than the gate: f B / depth < f B s - g, i.e. depth (s - g / fB) > 1
            with np.errstate(invalid="ignore"):
                depth[depth * (self._floor_disparity_scale(depth.shape) - gate_px / f32(fB)) > f32(1.0)] = np.nan
            disparity[~np.isfinite(depth)] = np.nan
        # eq. (2) at the dense matcher's precision, plus the shared baseline / offset part, with
        # depth = f B / (d - g eps): d depth / dB = depth / B, d depth / d eps = g depth^2 / (f B):
        # var = z^2 (z^2 (s^2 / fB^2 + g^2 c11 / fB^2) + z (2 g c01 / (fB B)) + c00 / B^2)
        c00, c11, c01 = (float(v) for v in (fit.cov[0, 0], fit.cov[1, 1], fit.cov[0, 1]))
        a = (f32(DENSE_SIGMA_PX ** 2 / fB ** 2) + gain1 * gain1 * f32(c11 / fB ** 2)).astype(np.float32)
        b = (gain1 * f32(2.0 * c01 / (fB * B))).astype(np.float32)
        t = depth * a
        t += b
        t *= depth
        t += f32(c00 / B ** 2)
        np.maximum(t, f32(0.0), out=t)
        sigma = np.sqrt(t)
        sigma *= depth
        return disparity.astype(np.float32, copy=False), depth.astype(np.float32, copy=False), sigma

    # ------------------------------------------------------------------ paper
    def _paper(self, prep: _Prepared, timings: dict, centre) -> StereoResult:
        cal = self.cal
        B = prep.encoder_b
        clock = time.perf_counter()
        if self.compute_dense:
            spec = DenseMatcherSpec(min_disparity_px=self.dense_spec.min_disparity_px,
                                    num_disparities=self.dense_spec.num_disparities, profile="fast",
                                    smooth_window_px=0)
            disp = np.round(dense_mod.match(prep.u1, prep.u2, spec)).astype(np.float32)
        else:
            disp = np.full(prep.u1.shape, np.nan, np.float32)
        now = time.perf_counter()
        timings["dense"] = (now - clock) * 1e3
        clock = now
        matched, missing = self._pair_boards(prep, None, subpixel=False)
        ranges = []
        for i, c1, _, _, c2 in matched:
            d = float(np.round(np.mean(c1[:, 0] - c2[:, 0])))
            if d <= 0:
                missing.append(NoMeasurement("marker_mismatch", f"marker {i}: whole-pixel disparity {d:.0f}"))
                continue
            r = float(paper_mod.range_eq1_m(B, cal.fx_px, d))
            s = float(paper_mod.sigma_eq2_m(r, B, cal.fx_px))
            u, v = c1.mean(axis=0) + 0.5
            ranges.append(MarkerRange(index=i, centre_px=(float(u), float(v)), range_m=r, z_m=r, sigma_m=s,
                                      sigma_baseline_m=0.0, sigma_disparity_m=s, disparity_px=d, corners_px=c1 + 0.5))
        now = time.perf_counter()
        timings["markers"] = (now - clock) * 1e3
        depth = paper_mod.range_eq1_m(B, cal.fx_px, disp).astype(np.float32)
        sigma = paper_mod.sigma_eq2_m(depth, B, cal.fx_px).astype(np.float32)
        disp = np.where(disp > 0, disp, np.nan).astype(np.float32)
        from sensors.stereo.contract import BaselineEstimate
        be = BaselineEstimate(baseline_m=B, sigma_m=prep.encoder_sigma, source="encoders", encoder_baseline_m=B,
                              encoder_sigma_m=prep.encoder_sigma,
                              translation_cam_m=tuple(float(v) for v in prep.t_cam))
        timings["depth"] = (time.perf_counter() - now) * 1e3
        return StereoResult(mode="paper", baseline=be, rotation_rad=None, markers=tuple(ranges),
                            missing_markers=tuple(missing), disparity_px=disp, depth_m=depth, depth_sigma_m=sigma,
                            timings_ms=timings, camera_centre_crane_m=centre)


#: Mode name -> pipeline.
MODES = {"refined": MotionStereo._refined, "paper": MotionStereo._paper}


def _rectified_magnification(p_px: np.ndarray, step_px: float, cal: StereoCalibration, R_param) -> float:
    """How much the rectification (undistortion, rotation) stretches a row step ``step_px`` at the
    original-image point ``p_px`` (array coordinates): rectified length / original length."""
    ends = np.array([[p_px[0] - 0.5 * step_px, p_px[1]], [p_px[0] + 0.5 * step_px, p_px[1]]])
    r = rect_mod.to_rectified(ends, cal, np.eye(3) if R_param is None else R_param)
    return float(np.hypot(*(r[1] - r[0])) / step_px)
