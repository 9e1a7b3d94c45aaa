"""Workspace mapping: many motion-stereo pairs fused, one at a time, into a height and obstacle map.

Grid: crane axes (x = trolley, y = bridge, z = up, floor at z = 0); cell ``[j, i]`` covers
x in ``[x0_m + i cell_m, x0_m + (i + 1) cell_m)`` and likewise y (as :class:`.workspace.HeightMap`).

Per pair (:meth:`MapFusion.add_pair`): every ``stride``-th valid depth pixel is placed in the crane
frame from the first camera's centre (encoder counts) and orientation (calibration; the depth lies
on the first image's grid, so the self-rectification's rotation of the second shot is already in
it); isolated mismatches go first (3x3 median test against the pixel's own depth sigma); each cell
the pair sees with at least ``min_points`` points, and at least ``min_fill`` of the pixels a surface
there would fill, gets the pair's *cell median* (robust to outlier disparities inside the cell) and
a 1-sigma.

Floor datum (``floor_datum``, on by default): a residual rotation about the camera's y axis shifts
every disparity alike, and on a mostly flat floor the pair's own rotation fit cannot tell it from
the baseline (rendered paper-lab pairs at a 0.15 m baseline: offsets of -2 to +10 px). The
production sensor takes it out itself (the floor as a reference of known range,
:mod:`.floor`: its datum offsets are then hundredths of a pixel); for a sensor that does not, the
floor at z = 0 (the calibrated camera height) is the range reference here: the offset that puts the
pair's floor points at 0 is taken out of every disparity (:func:`floor_datum`), and the pair's sigma
comes from its floor scatter. Where no floor is in view the pair keeps the sensor's own depth and
sigma, and only the overlap check guards it.

Consistency between overlapping pairs: in the cells that the map already knows, the pair's
heights are compared with the map's. A pair is rejected, with the reason in its :class:`PairReport`,
when (a) its median height offset exceeds ``k_sigma`` of the combined sigma (a wrong baseline
scale), or (b) the map agrees much better with the pair shifted by whole cells (a wrong encoder
count: slip). "Agrees" is the mean squared residual in combined sigmas, each cell's truncated at
``k_sigma^2`` (a share beyond k sigma counts a handful of cells on a mostly bare floor, where one
cell more or less picks the shift). On rendered pairs of the cluttered paper-lab floor (seeds
0-2) a healthy pair's best shift fits at most 1.06x better than zero shift at full resolution and
1.40x at half, a 0.15 m slip 4.0-5.7x and 1.54-2.06x: ``shift_gain`` 1.5 sits between (thin at
half resolution, where a 3-cell slip over a mostly bare floor shows in few cells). The shifts are searched along x, then
along y at the best x (a slip is one encoder's). The first pair, or a pair without enough overlap, is accepted unchecked and says so.

Bounded memory: per cell a ring buffer of the last ``reservoir`` accepted pair medians, their
sigmas and how far off the cell each pair's camera stood; a pair count and the largest accepted
median. The map height is the median of the ``nadir_pairs`` entries whose cameras stood nearest
above the cell (the most overhead views: an oblique view sees side faces, and a surface it matches
wrongly lands displaced by the height error times its slant; on the rendered cluttered window,
seeds 0-2, the most overhead pair alone gives 32/65/56 mm RMSE where the median of all gives
37/67/58 mm, and its p95 is lower too), its sigma combines the pairs' own sigmas with their scatter and the local relief
(:attr:`MapFusion.sigma_m`). Cells that no pair saw are unknown (NaN, ``valid`` False): never guessed.

Relief: a cell's truth is the height at its centre, and beside a step that is one side's or the
other's, whichever the edge leaves there; where an edge runs can be told no better than the matcher
localises depth edges (on rendered pairs of uniform goods on a textured floor, a few pixels to
several cells). The stated sigma therefore adds ``relief_share`` of the fused height range over
the cell and its 8 neighbours. The overlap check leaves it out: it would absorb a shifted pair's
misplaced edges, which are what shows a slip.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from sensors.stereo.contract import StereoCalibration, StereoResult

#: Height quantum of the per-pair sort key [m] (0.1 mm, far below any disparity's resolution).
_KEY_QUANTUM_M = 1e-4
#: Bits of the sort key that hold the height (2^24 quanta = 1.6 km of height range).
_KEY_HEIGHT_BITS = 24
#: Robust sigma of a normal sample from its interquartile range.
_IQR_TO_SIGMA = 1.0 / 1.349
#: Robust sigma of a normal sample from its median absolute deviation.
_MAD_TO_SIGMA = 1.4826
#: Reason codes of rejected (or unchecked) pairs.
PAIR_REASONS = {
    "no_overlap": "too few cells shared with the map to check the pair (accepted unchecked)",
    "height_inconsistent": "the pair's heights are offset from the map's beyond k sigma (baseline scale?)",
    "pose_inconsistent": "the map agrees better with the pair shifted by whole cells (encoder slip?)",
    "outside_grid": "no point of the pair falls on the grid",
}


@dataclass(frozen=True)
class MapGrid:
    """Origin [m] of cell (0, 0)'s corner, cell size [m] and cell counts along x (nx) and y (ny)."""

    x0_m: float
    y0_m: float
    cell_m: float
    nx: int
    ny: int

    def __post_init__(self) -> None:
        if not (np.isfinite(self.cell_m) and self.cell_m > 0):
            raise ValueError(f"MapGrid: cell_m must be a positive size in m, got {self.cell_m!r}")
        if not (np.isfinite(self.x0_m) and np.isfinite(self.y0_m)):
            raise ValueError(f"MapGrid: x0_m, y0_m must be finite, got {self.x0_m!r}, {self.y0_m!r}")
        for name in ("nx", "ny"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and 1 <= v <= 20_000):
                raise ValueError(f"MapGrid: {name} must be an integer in [1, 20000] cells, got {v!r}")

    @classmethod
    def covering(cls, x_range_m: tuple[float, float], y_range_m: tuple[float, float], cell_m: float) -> "MapGrid":
        """The grid of ``cell_m`` cells that starts at the ranges' low ends and covers them."""
        (xa, xb), (ya, yb) = x_range_m, y_range_m
        if not (xb > xa and yb > ya):
            raise ValueError(f"MapGrid.covering: ranges must be (low, high), got {x_range_m!r}, {y_range_m!r}")
        return cls(float(xa), float(ya), float(cell_m), int(np.ceil((xb - xa) / cell_m - 1e-9)),
                   int(np.ceil((yb - ya) / cell_m - 1e-9)))

    def centres_m(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre x (nx,) and y (ny,) [m]."""
        return (self.x0_m + (np.arange(self.nx) + 0.5) * self.cell_m,
                self.y0_m + (np.arange(self.ny) + 0.5) * self.cell_m)


@dataclass(frozen=True)
class FusionConfig:
    """How pairs are fused (see the module docstring).

    ==========================  ==========================================================  ======
    field                       meaning                                                     unit
    ==========================  ==========================================================  ======
    ``stride``                  use every stride-th depth pixel along rows and columns      px
    ``min_points``              points a pair needs in a cell to give it a height           1
    ``min_fill``                share of the pixels a surface at the cell's median height   1
                                would project to that the cell must hold (stray far or
                                near mismatches scatter thinly: they fill no cell)
    ``speckle_k``               a pixel whose depth is off its 3x3 median by more than     1
                                this many of its own depth sigmas is a mismatch (dropped)
    ``reservoir``               pair medians kept per cell (ring buffer)                    1
    ``sigma_floor_m``           least 1-sigma of one pair's cell height                     m
    ``k_sigma``                 consistency bound on a residual, in combined sigmas          1
    ``min_overlap_cells``       overlap cells needed to check a pair                        1
    ``max_shift_cells``         largest horizontal slip searched, each way                  cells
    ``shift_gain``              misfit at zero shift over the best shift's that counts as   1
                                slip (module docstring)
    ``floor_datum``             take the floor (z = 0, the calibrated camera height) as     -
                                the pair's range reference (:func:`floor_datum`)
    ``min_floor_share``         least share of a pair's points on the floor for the datum   1
    ``pixel_correlation``       pixels per independent disparity (the matcher's window      1
                                correlates neighbours; divides the points of a cell)
    ``relief_share``            share of the local relief (height range over the cell and   1
                                its neighbours) added to a cell's sigma (module docstring)
    ``nadir_pairs``             the map height is the median of this many of a cell's pairs,  1
                                those whose cameras stood nearest above it
    ==========================  ==========================================================  ======
    """

    stride: int = 2
    min_points: int = 4
    min_fill: float = 0.25
    speckle_k: float = 4.0
    reservoir: int = 8
    sigma_floor_m: float = 0.002
    k_sigma: float = 4.0
    min_overlap_cells: int = 50
    max_shift_cells: int = 3
    shift_gain: float = 1.5
    floor_datum: bool = True
    min_floor_share: float = 0.05
    pixel_correlation: float = 4.0
    relief_share: float = 0.25
    nadir_pairs: int = 1

    def __post_init__(self) -> None:
        problems = []
        for name in ("stride", "min_points", "reservoir", "min_overlap_cells", "nadir_pairs"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                problems.append(f"{name} must be an integer >= 1, got {v!r}")
        if not (isinstance(self.max_shift_cells, (int, np.integer)) and self.max_shift_cells >= 0):
            problems.append(f"max_shift_cells must be an integer >= 0, got {self.max_shift_cells!r}")
        for name in ("sigma_floor_m", "k_sigma", "shift_gain", "min_fill", "speckle_k", "min_floor_share", "pixel_correlation"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                problems.append(f"{name} must be positive, got {v!r}")
        if not (np.isfinite(self.relief_share) and self.relief_share >= 0):
            problems.append(f"relief_share must be >= 0, got {self.relief_share!r}")
        if problems:
            raise ValueError("FusionConfig: " + "; ".join(problems))


@dataclass(frozen=True)
class PairReport:
    """What one pair did to the map. ``accepted`` False: its heights were not fused; ``reason`` (a
    key of :data:`PAIR_REASONS`) says why, or, accepted, why it went unchecked (None: checked, fine).
    ``offset_m`` is the median height residual against the map, ``disagreement`` the share of
    overlap cells beyond k sigma at zero shift, ``best_shift_cells`` (dx, dy) the shift that agrees best
    and ``best_disagreement`` its share; ``misfit`` and ``best_misfit`` the truncated mean squared
    residual [sigma^2] at zero and at the best shift (module docstring);
    ``datum_offset_px`` the floor datum's disparity offset at the image centre (its (1 + x^2) term; NaN: not applied, ``datum_reason`` says why:
    ``"off"``, ``"no_floor"`` or ``"no_disparity"``) and ``floor_share`` the share of the pair's points on the floor."""

    pair_id: int
    accepted: bool
    reason: str | None
    n_cells: int
    n_overlap: int
    offset_m: float = float("nan")
    disagreement: float = float("nan")
    best_shift_cells: tuple[int, int] = (0, 0)
    best_disagreement: float = float("nan")
    misfit: float = float("nan")
    best_misfit: float = float("nan")
    datum_offset_px: float = float("nan")
    floor_share: float = float("nan")
    datum_reason: str | None = None


@dataclass(frozen=True)
class PairCells:
    """One pair's cell heights: flat cell indices, median height [m], 1-sigma [m], point counts;
    the floor datum's disparity offset [px] and floor share (NaN: not applied; ``datum_reason``)."""

    cell: np.ndarray
    height_m: np.ndarray
    sigma_m: np.ndarray
    n_points: np.ndarray
    datum_offset_px: float = float("nan")
    floor_share: float = float("nan")
    datum_reason: str | None = None


#: Height histogram bin of the floor search [m], and the least half-width of its window [m].
_FLOOR_BIN_M = 0.01
_FLOOR_WINDOW_MIN_M = 0.1
#: The floor is the lowest histogram peak holding at least this share of the highest one.
_FLOOR_PEAK_SHARE = 0.5
#: At most this many floor points go into the datum's least-squares fit (evenly picked).
_FLOOR_FIT_POINTS = 8000
#: Every this-many-th point estimates the floor band's spread.
_SPREAD_STEP = 8


def floor_datum(h_m: np.ndarray, z_m: np.ndarray, ray_z: np.ndarray, disp_px: np.ndarray, basis: np.ndarray,
                c_z_m: float, sigma_m: float, min_share: float) -> tuple[np.ndarray, float, str | None, float]:
    """Disparity-offset coefficients [px] that put this pair's floor at z = 0, its floor share, why
    not (None: applied), and the half-width [m] of the height band taken as floor.

    A residual rotation (wx, wy, wz) of the second shot adds the rotational part of the horizontal
    flow to every disparity, ``f (-wy (1 + x^2) + wx x y + wz y)`` in normalised image coordinates;
    on a mostly flat floor the pair's own rotation fit cannot tell its wy part from the baseline
    (:mod:`.sensor`'s offset ``eps (1 + x^2)``). ``basis`` (3, N) holds (1 + x^2, x y, y) per point. The
    floor is the lowest height-histogram peak (1 cm bins within 4 sigma of z = 0) holding at least
    half the highest peak's points; its points' exact floor depths ``z* = -c_z / ray_z`` give their
    disparity excess ``d (1 - z / z*)``, fitted by least squares on the basis, once more without the
    residuals beyond 3 robust sigmas.
    """
    nan3 = np.full(3, np.nan)
    if not len(h_m):
        return nan3, 0.0, "no_floor", 0.0
    w = max(4.0 * sigma_m, _FLOOR_WINDOW_MIN_M)
    near = np.abs(h_m) < w
    if near.sum() < min_share * len(h_m):
        return nan3, float(near.mean()) if len(h_m) else 0.0, "no_floor", 0.0
    counts = np.bincount(((h_m[near] + w) / _FLOOR_BIN_M).astype(np.int64), minlength=int(2 * w / _FLOOR_BIN_M) + 1)
    smooth = np.convolve(counts, np.ones(3), mode="same")
    peak = int(np.flatnonzero(smooth >= _FLOOR_PEAK_SHARE * smooth.max())[0])
    # the peak may rise over several bins: climb to its top
    while peak + 1 < len(smooth) and smooth[peak + 1] > smooth[peak]:
        peak += 1
    mode = (peak + 0.5) * _FLOOR_BIN_M - w
    dev = np.abs(h_m - mode)
    band = dev[::_SPREAD_STEP][dev[::_SPREAD_STEP] < 0.05]
    spread = _MAD_TO_SIGMA * float(np.median(band)) if len(band) else 0.0
    half = max(3.0 * spread, _FLOOR_BIN_M)
    on = dev < half
    share = float(on.mean())
    if share < min_share:
        return nan3, share, "no_floor", half
    step = max(1, int(on.sum()) // _FLOOR_FIT_POINTS)
    idx = np.flatnonzero(on)[::step]
    excess = (disp_px[idx] * (1.0 - z_m[idx] * ray_z[idx] / -c_z_m)).astype(np.float64)
    A = basis[:, idx].T.astype(np.float64)
    coef = np.linalg.lstsq(A, excess, rcond=None)[0]
    r = excess - A @ coef
    keep = np.abs(r) <= 3.0 * _MAD_TO_SIGMA * np.median(np.abs(r)) + 1e-9
    if keep.sum() >= 3:
        coef = np.linalg.lstsq(A[keep], excess[keep], rcond=None)[0]
    return coef, share, None, half


def pixel_rays(cal: StereoCalibration, stride: int) -> np.ndarray:
    """(3, H', W') float32 crane-frame direction per ``stride``-th pixel, scaled so that
    ``X_crane = C + depth * ray`` (``X_crane = R^T X_cam + C``, ``X_cam = depth (x, y, 1)``)."""
    x = ((np.arange(0, cal.width_px, stride) + 0.5 - cal.cx_px) / cal.fx_px)[None, :]
    y = ((np.arange(0, cal.height_px, stride) + 0.5 - cal.cy_px) / cal.fy_px)[:, None]
    R = cal.R
    return np.stack([R[0, k] * x + R[1, k] * y + R[2, k] for k in range(3)]).astype(np.float32)


def rotation_basis(cal: StereoCalibration, stride: int) -> np.ndarray:
    """(3, H' W') float32 (1 + x^2, x y, y) per ``stride``-th pixel, flat (see :func:`floor_datum`)."""
    x = ((np.arange(0, cal.width_px, stride) + 0.5 - cal.cx_px) / cal.fx_px)[None, :]
    y = ((np.arange(0, cal.height_px, stride) + 0.5 - cal.cy_px) / cal.fy_px)[:, None]
    shape = (len(y), x.shape[1])
    return np.stack([np.broadcast_to(1.0 + x * x, shape), x * y, np.broadcast_to(y, shape)]).reshape(3, -1).astype(np.float32)


def _valid_pixels(result: StereoResult, config: FusionConfig, with_disparity: bool):
    """Flat indices of the ``stride``-th pixels kept (finite, not speckle) and their depth, sigma and
    (``with_disparity``) disparity (None where the result has none at all)."""
    s = config.stride
    depth = np.ascontiguousarray(result.depth_m[::s, ::s], np.float32)
    sig = np.ascontiguousarray(result.depth_sigma_m[::s, ::s], np.float32)
    ok = np.isfinite(depth)
    # speckle filter: an isolated mismatch differs from its neighbours' median (holes count as 0,
    # so a pixel among holes goes too: unknown, not guessed)
    med3 = cv2.medianBlur(np.where(ok, depth, np.float32(0)), 3)
    with np.errstate(invalid="ignore"):
        ok &= np.abs(depth - med3) <= np.float32(config.speckle_k) * sig  # False where sig is NaN
    d = None
    if with_disparity:
        disp = np.ascontiguousarray(result.disparity_px[::s, ::s], np.float32)
        fin = np.isfinite(disp)
        if (ok & fin).any():
            ok &= fin
            d = disp.ravel()
    pix = np.flatnonzero(ok)
    return pix, depth.ravel()[pix], sig.ravel()[pix], (None if d is None else d[pix])


def pair_cells(result: StereoResult, cal: StereoCalibration, grid: MapGrid, config: FusionConfig,
               rays: np.ndarray | None = None, basis: np.ndarray | None = None) -> PairCells:
    """Cell medians of one pair's points (crane frame) on ``grid`` (see the module docstring).

    A cell's 1-sigma: with the floor datum, its robust spread (IQR over the square root of its
    independent points, ``pixel_correlation``) and the pair's floor-cell scatter in quadrature;
    without, the larger of that spread and the sensor's own depth sigma (mean over the cell: its
    correlated part, e.g. the baseline, does not average down); floored at ``sigma_floor_m``.
    ``rays`` (:func:`pixel_rays`) and ``basis`` (:func:`rotation_basis`) are computed if None.
    """
    s = config.stride
    rays = (pixel_rays(cal, s) if rays is None else rays).reshape(3, -1)
    pix, z, sig, d = _valid_pixels(result, config, config.floor_datum)
    c = np.asarray(result.camera_centre_crane_m, np.float32)
    rz = rays[2][pix]
    h = z * rz + c[2]
    eps, share, why, band_m = float("nan"), float("nan"), "off", 0.0
    if config.floor_datum and d is None:
        why = "no_disparity"  # depth without disparity: nothing to correct, the sensor's depth stands
    elif config.floor_datum:
        basis = rotation_basis(cal, s) if basis is None else basis
        b = basis[:, pix]
        coef, share, why, band_m = floor_datum(h, z, rz, d, b, float(c[2]), float(np.median(sig)) if len(sig) else 0.0,
                                               config.min_floor_share)
        eps = float(coef[0])
        if why is None:
            with np.errstate(divide="ignore", invalid="ignore"):
                dd = d - (coef.astype(np.float32) @ b)
                z = np.where(dd > 0, z * d / dd, np.nan).astype(np.float32)
            h = z * rz + c[2]
    fx = (z * rays[0][pix] + np.float32(c[0] - grid.x0_m)) * np.float32(1.0 / grid.cell_m)
    fy = (z * rays[1][pix] + np.float32(c[1] - grid.y0_m)) * np.float32(1.0 / grid.cell_m)
    inside = (fx >= 0) & (fx < grid.nx) & (fy >= 0) & (fy < grid.ny) & np.isfinite(h)
    cell = fy[inside].astype(np.int64) * grid.nx + fx[inside].astype(np.int64)
    h, sig = h[inside], sig[inside]
    if not len(cell):
        e = np.zeros(0)
        return PairCells(e.astype(np.int64), e, e, e.astype(np.int64), eps, share, why)
    return _cell_medians(cell, h, sig, float(c[2]), cal, grid, config, (eps, share, why, band_m))


def _sorted_by_cell(cell: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cells and heights sorted by (cell, height), by one sort of packed integer keys: 32-bit where
    the pair's cell range leaves at least 16 bits of height (heights then exact to range / 2^16 or
    better, 0.05 mm over 3 m), else 64-bit at :data:`_KEY_QUANTUM_M`."""
    c0 = int(cell.min())
    local = cell - c0
    cell_bits = max(int(local.max()).bit_length(), 1)
    hmin, span = float(h.min()), float(h.max()) - float(h.min())
    if cell_bits <= 16:
        hbits, dtype = 32 - cell_bits, np.uint32
    else:
        hbits, dtype = _KEY_HEIGHT_BITS, np.int64
    top = (1 << hbits) - 1
    quantum = max(span / top, 1e-9) if dtype is np.uint32 else _KEY_QUANTUM_M
    q = np.minimum(np.rint((h - hmin) / quantum), top).astype(dtype)
    key = np.sort((local.astype(dtype) << dtype(hbits)) | q)
    return (key >> dtype(hbits)).astype(np.int64) + c0, (key & dtype(top)) * quantum + hmin


def _cell_medians(cell, h, sig, c_z_m, cal, grid, config, datum) -> PairCells:
    """Per-cell median, 1-sigma and count of one pair's points (see :func:`pair_cells`)."""
    eps, share, why, band_m = datum
    s = config.stride
    cs, hs = _sorted_by_cell(cell, h)
    starts = np.flatnonzero(np.r_[True, cs[1:] != cs[:-1]])
    n = np.diff(np.r_[starts, len(cs)])
    med = 0.5 * (hs[starts + (n - 1) // 2] + hs[starts + n // 2])
    # pixels that a surface at the median height fills in one cell (the camera looks about straight down)
    range_m = np.maximum(c_z_m - med, 1e-3)
    expected = (grid.cell_m * cal.fx_px / (range_m * s)) * (grid.cell_m * cal.fy_px / (range_m * s))
    keep = (n >= config.min_points) & (n >= config.min_fill * expected)
    starts, n, med = starts[keep], n[keep], med[keep]
    iqr = hs[starts + (3 * (n - 1)) // 4] - hs[starts + (n - 1) // 4]
    cells = cs[starts]
    # the sensor's sigma: mean over the cell by bincount on the unsorted points (cheap, and it is smooth)
    sig_sum = np.bincount(cell, weights=sig, minlength=grid.nx * grid.ny)
    cnt = np.bincount(cell, minlength=grid.nx * grid.ny)
    sensor_sigma = sig_sum[cells] / np.maximum(cnt[cells], 1)
    spread = iqr * _IQR_TO_SIGMA / np.sqrt(np.maximum(n / config.pixel_correlation, 1.0))
    if why is None:
        # With the floor as the range reference the sensor's own sigma (its baseline / offset part)
        # no longer applies; what the pair's errors share across cells (sub-pixel bias, a residual
        # tilt) shows as the scatter of its floor cells about z = 0.
        fl = np.abs(med) < band_m
        sys_m = _MAD_TO_SIGMA * float(np.median(np.abs(med[fl]))) if fl.any() else 0.0
        own = np.sqrt(spread * spread + sys_m * sys_m)
    else:
        own = np.maximum(sensor_sigma, spread)
    sigma = np.maximum(own, config.sigma_floor_m)
    return PairCells(cells, med, sigma, n, eps, share, why)


def _disagreement(map_h, map_s, pair_h, pair_s, k_sigma, *, with_offset=False) -> tuple[float, float, int, float]:
    """(share beyond k sigma, median residual [m] if ``with_offset`` else NaN, overlap cells, mean
    squared normalised residual truncated at k^2) of two aligned height arrays. The last ranks
    shifts: a share counts only the few cells beyond k sigma (a handful on a mostly bare floor, where
    one cell more or less decides), the truncated mean weighs every overlap cell's fit."""
    both = np.isfinite(map_h) & np.isfinite(pair_h)
    n = int(both.sum())
    if not n:
        return float("nan"), float("nan"), 0, float("nan")
    r = pair_h[both] - map_h[both]
    s2 = map_s[both] ** 2 + pair_s[both] ** 2
    k2 = k_sigma * k_sigma
    z2 = r * r / s2
    share = float(np.count_nonzero(z2 > k2)) / n
    return share, float(np.median(r)) if with_offset else float("nan"), n, float(np.mean(np.minimum(z2, k2)))


def _row_median(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Median over each row's finite entries (NaN where none) and their count; rows are short (the
    reservoir), so one sort beats ``nanmedian``."""
    srt = np.sort(a, axis=1)  # NaN sort last
    m = np.isfinite(a).sum(axis=1)
    i = np.arange(len(a))
    lo, hi = srt[i, np.maximum(m - 1, 0) // 2], srt[i, m // 2]
    return np.where(m > 0, 0.5 * (lo + hi), np.nan).astype(np.float32), m


class MapFusion:
    """The incremental map (module docstring): ``add_pair`` per pair, then read the arrays."""

    def __init__(self, grid: MapGrid, cal: StereoCalibration, config: FusionConfig | None = None):
        self.grid, self.cal, self.config = grid, cal, config or FusionConfig()
        k, n = self.config.reservoir, grid.nx * grid.ny
        self._h = np.full((n, k), np.nan, np.float32)
        self._s = np.full((n, k), np.nan, np.float32)
        self._n = np.zeros(n, np.int32)
        self._max = np.full(n, np.nan, np.float32)
        self._off = np.full((n, k), np.inf, np.float32)  # each entry's camera distance off the cell [m]
        # the fused estimate, kept current for the cells each pair touches
        self._fused_h = np.full(n, np.nan, np.float32)
        self._fused_s = np.full(n, np.nan, np.float32)
        self._own_s = np.full(n, np.nan, np.float32)  # the fused sigma without the relief term
        self.reports: list[PairReport] = []
        self._rays = pixel_rays(cal, self.config.stride)
        self._basis = rotation_basis(cal, self.config.stride)

    # --- reading -------------------------------------------------------------------------------
    def _estimate(self, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height and sigma [m] of ``cells`` from their reservoirs (see :attr:`sigma_m`)."""
        h, s = self._h[cells], self._s[cells]
        med, m = _row_median(h)
        mad, _ = _row_median(np.abs(h - med[:, None]))
        p = self.config.nadir_pairs
        if p < self.config.reservoir:
            near = np.argsort(self._off[cells], axis=1)[:, :p]
            est, _ = _row_median(np.take_along_axis(h, near, axis=1))
        else:
            est = med
        with np.errstate(invalid="ignore", divide="ignore"):
            own2 = np.nansum(s * s, axis=1) / (m * m)
            scatter = np.where(m >= 2, _MAD_TO_SIGMA * mad / np.sqrt(np.maximum(m - 1, 1)), 0.0)
            sigma = np.where(m > 0, np.sqrt(own2 + scatter * scatter), np.nan).astype(np.float32)
        return est, sigma

    def _height_flat(self, cells=None) -> np.ndarray:
        return self._fused_h if cells is None else self._fused_h[cells]

    def _sigma_flat(self, cells=None) -> np.ndarray:
        return self._fused_s if cells is None else self._fused_s[cells]

    @property
    def height_m(self) -> np.ndarray:
        """(ny, nx) float32 fused height [m]: the median of the ``nadir_pairs`` most overhead entries;
        NaN = unknown."""
        return self._height_flat().reshape(self.grid.ny, self.grid.nx)

    @property
    def sigma_m(self) -> np.ndarray:
        """(ny, nx) float32 1-sigma [m]: sqrt(mean own sigma^2 / m + (1.4826 MAD / sqrt(m - 1))^2 +
        (relief_share relief)^2), the second term from m >= 2 pair medians on (two that disagree
        say so), the third the range of fused heights over the cell and its 8 neighbours."""
        return self._sigma_flat().reshape(self.grid.ny, self.grid.nx)

    @property
    def n_obs(self) -> np.ndarray:
        """(ny, nx) int32 accepted pairs that saw each cell (all of them, not only the kept ones)."""
        return self._n.reshape(self.grid.ny, self.grid.nx).copy()

    @property
    def max_m(self) -> np.ndarray:
        """(ny, nx) float32 largest accepted pair median [m] (the planner's conservative height)."""
        return self._max.reshape(self.grid.ny, self.grid.nx).copy()

    @property
    def valid(self) -> np.ndarray:
        return self.n_obs > 0

    # --- fusing --------------------------------------------------------------------------------
    def add_pair(self, result: StereoResult, *, pair_id: int | None = None) -> PairReport:
        """Check one pair against the map and fuse it if consistent; the report is also kept."""
        pid = len(self.reports) if pair_id is None else int(pair_id)
        if result.depth_m.shape != (self.cal.height_px, self.cal.width_px):
            raise ValueError(f"depth map {result.depth_m.shape} does not match the calibration's "
                             f"{self.cal.height_px} x {self.cal.width_px} image")
        pc = pair_cells(result, self.cal, self.grid, self.config, self._rays, self._basis)
        if not len(pc.cell):
            rep = PairReport(pid, False, "outside_grid", 0, 0)
        else:
            rep = self._check(pid, pc)
            if rep.accepted:
                self._fuse(pc, result.camera_centre_crane_m)
        rep = replace(rep, datum_offset_px=pc.datum_offset_px, floor_share=pc.floor_share, datum_reason=pc.datum_reason)
        self.reports.append(rep)
        return rep

    def _check(self, pid: int, pc: PairCells) -> PairReport:
        cfg, g = self.config, self.grid
        known = self._n[pc.cell] > 0
        n_overlap = int(known.sum())
        if n_overlap < cfg.min_overlap_cells:
            return PairReport(pid, True, "no_overlap", len(pc.cell), n_overlap)
        # the pair's window of the grid, widened by the searched shift
        jy, ix = np.divmod(pc.cell, g.nx)
        m = cfg.max_shift_cells
        j0, j1 = max(int(jy.min()) - m, 0), min(int(jy.max()) + m + 1, g.ny)
        i0, i1 = max(int(ix.min()) - m, 0), min(int(ix.max()) + m + 1, g.nx)
        win = (np.arange(j0, j1)[:, None] * g.nx + np.arange(i0, i1)[None, :]).ravel()
        shape = (j1 - j0, i1 - i0)
        map_h = self._height_flat(win).reshape(shape)
        map_s = self._own_s[win].reshape(shape)  # without the relief term: it would absorb a shift
        ph = np.full(shape, np.nan, np.float32)
        ps = np.full(shape, np.nan, np.float32)
        ph[jy - j0, ix - i0], ps[jy - j0, ix - i0] = pc.height_m, pc.sigma_m
        d0, offset, _, cost0 = _disagreement(map_h, map_s, ph, ps, cfg.k_sigma, with_offset=True)
        best, best_d, best_cost = (0, 0), d0, cost0
        for axis in (0, 1):  # along x, then along y at the best x
            for step in range(-m, m + 1):
                dx, dy = (step, best[1]) if axis == 0 else (best[0], step)
                if (dx, dy) == best:
                    continue
                d, _, n, cost = _disagreement(map_h, map_s, _shifted(ph, dx, dy), _shifted(ps, dx, dy), cfg.k_sigma)
                if n >= cfg.min_overlap_cells and cost < best_cost:
                    best, best_d, best_cost = (dx, dy), d, cost
        base = dict(pair_id=pid, n_cells=len(pc.cell), n_overlap=n_overlap, offset_m=offset, disagreement=d0,
                    best_shift_cells=best, best_disagreement=best_d, misfit=cost0, best_misfit=best_cost)
        both = np.isfinite(map_h) & np.isfinite(ph)
        s_med = float(np.median(np.sqrt(map_s[both] ** 2 + ps[both] ** 2)))
        if abs(offset) > cfg.k_sigma * s_med:
            return PairReport(accepted=False, reason="height_inconsistent", **base)
        if best != (0, 0) and cost0 >= cfg.shift_gain * best_cost:
            return PairReport(accepted=False, reason="pose_inconsistent", **base)
        return PairReport(accepted=True, reason=None, **base)

    def _fuse(self, pc: PairCells, centre_m) -> None:
        slot = self._n[pc.cell] % self.config.reservoir
        jy, ix = np.divmod(pc.cell, self.grid.nx)
        xs, ys = self.grid.centres_m()
        self._off[pc.cell, slot] = np.hypot(xs[ix] - centre_m[0], ys[jy] - centre_m[1])
        self._h[pc.cell, slot] = pc.height_m
        self._s[pc.cell, slot] = pc.sigma_m
        self._n[pc.cell] += 1
        self._max[pc.cell] = np.fmax(self._max[pc.cell], pc.height_m)
        self._fused_h[pc.cell], self._own_s[pc.cell] = self._estimate(pc.cell)
        self._add_relief(pc.cell)

    def _add_relief(self, cells: np.ndarray) -> None:
        """Refresh the fused sigma of ``cells`` and their neighbours: the own sigma and
        ``relief_share`` of the local relief (the range of the fused heights over each cell and its 8
        neighbours) in quadrature."""
        g = self.grid
        jy, ix = np.divmod(cells, g.nx)
        j0, j1 = max(int(jy.min()) - 2, 0), min(int(jy.max()) + 3, g.ny)
        i0, i1 = max(int(ix.min()) - 2, 0), min(int(ix.max()) + 3, g.nx)
        win = (np.arange(j0, j1)[:, None] * g.nx + np.arange(i0, i1)[None, :])
        h = self._fused_h[win]
        fin = np.isfinite(h)
        k = np.ones((3, 3), np.uint8)
        hi = cv2.dilate(np.where(fin, h, np.float32(-1e9)), k, borderType=cv2.BORDER_REPLICATE)
        lo = cv2.erode(np.where(fin, h, np.float32(1e9)), k, borderType=cv2.BORDER_REPLICATE)
        relief = np.where(fin, hi - lo, np.nan) * np.float32(self.config.relief_share)
        own = self._own_s[win]
        self._fused_s[win] = np.sqrt(own * own + relief * relief)


def _shifted(a: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """``a`` moved by (dx, dy) cells (x = columns), NaN where nothing moved in."""
    out = np.full_like(a, np.nan)
    H, W = a.shape
    out[max(dy, 0):H + min(dy, 0), max(dx, 0):W + min(dx, 0)] = a[max(-dy, 0):H - max(dy, 0), max(-dx, 0):W - max(dx, 0)]
    return out
