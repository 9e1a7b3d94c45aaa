"""Checkerboard markers: find every board in an image, order its inner corners, refine them.

OpenCV's ``findChessboardCorners`` finds one board per image; the workspace has six. So:

1. saddle points: the Hessian determinant of the lightly blurred image is strongly negative at a
   checkerboard X-corner;
2. a ring test keeps only candidates whose surrounding circle reads dark-bright-dark-bright with
   opposite sectors alike (what an X-corner looks like, and concrete texture rarely does);
3. candidates closer than 1.5 times their nearest-neighbour spacing are linked into one board;
4. a board with exactly the expected number of inner corners is ordered as a lattice (principal
   axis of the corner cloud), rows top to bottom and left to right in the image;
5. ``cornerSubPix`` refines each corner (skipped in the paper's whole-pixel mode).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import nnls

#: Candidates weaker than this share of the strongest saddle are ignored.
SADDLE_REL_MIN = 0.08
#: Radius of the ring test [px] (fits inside one square of the smallest expected board, ~12 px).
RING_RADIUS_PX = 4.0
#: Ring samples.
RING_SAMPLES = 16
#: Opposite ring samples may differ by at most this share of the ring's contrast.
RING_SYMMETRY_MAX = 0.35
#: Blur before cornerSubPix [px]: on the raw image its result depends on the corner's sub-pixel phase
#: (a board-mean bias up to 0.07 px on the drawn scene); sigma 2 brings that under 0.013 px.
SUBPIX_BLUR_PX = 2.0
#: Lattice spacings may deviate from their median by this share.
LATTICE_TOL = 0.25


@dataclass(frozen=True)
class Board:
    """One detected board: its inner corners (N, 2) in array coordinates, row by row, and spacing."""

    corners: np.ndarray
    spacing_px: float

    @property
    def centre(self) -> np.ndarray:
        return self.corners.mean(axis=0)


@dataclass(frozen=True)
class PartialBoard:
    """A cluster of X-corners that did not make a complete board (occluded, cut by the border)."""

    centre: np.ndarray
    n_corners: int


def _saddles(gray: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """X-corner candidates (whole pixels, full resolution) and their saddle strength.

    Found at half resolution: ``pyrDown``'s 5-tap blur stands in for the smoothing the Hessian
    needs, and the smallest boards' 12 px squares are still 6 px there; a quarter of the pixels
    (the ring test and ``cornerSubPix`` work at full resolution).
    """
    g = cv2.pyrDown(np.asarray(gray, np.float32))
    gxx = cv2.Sobel(g, cv2.CV_32F, 2, 0, ksize=3)
    gyy = cv2.Sobel(g, cv2.CV_32F, 0, 2, ksize=3)
    gxy = cv2.Sobel(g, cv2.CV_32F, 1, 1, ksize=3)
    s = np.maximum(gxy * gxy - gxx * gyy, 0)
    peak = cv2.dilate(s, np.ones((5, 5), np.uint8))
    thr = SADDLE_REL_MIN * float(s.max())
    ys, xs = np.nonzero((s >= peak) & (s > thr) & (s > 0))
    # stay clear of the border so that the ring and the sub-pixel window fit
    m = 4
    keep = (xs >= m) & (ys >= m) & (xs < g.shape[1] - m) & (ys < g.shape[0] - m)
    xs, ys = xs[keep], ys[keep]
    # a parabola through the peak and its neighbours puts the candidate within about half a
    # full-resolution pixel (whole half-resolution pixels would be up to 1.4 px off)
    c, l, r_, u, d = s[ys, xs], s[ys, xs - 1], s[ys, xs + 1], s[ys - 1, xs], s[ys + 1, xs]
    dx = np.clip(0.5 * (l - r_) / np.minimum(l + r_ - 2 * c, -1e-12), -0.5, 0.5)
    dy = np.clip(0.5 * (u - d) / np.minimum(u + d - 2 * c, -1e-12), -0.5, 0.5)
    # pyrDown's pixel i is centred on full-resolution pixel 2 i
    pts = 2.0 * np.column_stack([xs + dx, ys + dy]).astype(np.float32)
    return pts, c


def _ring_ok(gray: np.ndarray, pts: np.ndarray) -> np.ndarray:
    ang = np.arange(RING_SAMPLES) * (2 * np.pi / RING_SAMPLES)
    mx = (pts[:, 0:1] + RING_RADIUS_PX * np.cos(ang)[None, :]).astype(np.float32)
    my = (pts[:, 1:2] + RING_RADIUS_PX * np.sin(ang)[None, :]).astype(np.float32)
    ring = cv2.remap(gray, mx, my, cv2.INTER_LINEAR)
    lo, hi = ring.min(axis=1), ring.max(axis=1)
    contrast = hi - lo
    centred = ring - 0.5 * (lo + hi)[:, None]
    sign = centred > 0
    changes = np.count_nonzero(sign != np.roll(sign, 1, axis=1), axis=1)
    half = RING_SAMPLES // 2
    asym = np.abs(ring[:, :half] - ring[:, half:]).mean(axis=1)
    strong = contrast > 0.25 * np.percentile(contrast, 90) if len(contrast) else contrast > 0
    return (changes == 4) & (asym < RING_SYMMETRY_MAX * contrast) & strong


def _clusters(pts: np.ndarray, min_size: int = 1) -> list[np.ndarray]:
    """Candidates linked when closer than 1.5 times their nearest-neighbour spacing; groups of at
    least ``min_size``."""
    n = len(pts)
    if n == 0:
        return []
    q = np.asarray(pts, np.float64)
    d2 = (q[:, None, 0] - q[None, :, 0]) ** 2 + (q[:, None, 1] - q[None, :, 1]) ** 2   # (np.hypot is 7x slower)
    np.fill_diagonal(d2, np.inf)
    nn2 = d2.min(axis=1)
    link = d2 < 2.25 * np.minimum(nn2[:, None], nn2[None, :])
    # connected components by label propagation: each candidate takes the smallest label among
    # its links until nothing changes (a board's lattice is a few links across)
    np.fill_diagonal(link, True)
    labels = np.arange(n)
    while True:
        new = np.where(link, labels[None, :], n).min(axis=1)
        if np.array_equal(new, labels):
            break
        labels = new
    _, labels = np.unique(labels, return_inverse=True)
    sizes = np.bincount(labels)
    order = np.argsort(labels, kind="stable")
    groups = np.split(order, np.cumsum(sizes)[:-1])
    return [g for g in groups if g.size >= min_size]


def _order_lattices(pts: np.ndarray, cols: int, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """Order each of B point sets (B, cols * rows, 2) as a ``cols`` x ``rows`` lattice, row by row.

    Returns the ordered points (B, cols * rows, 2) and each set's median step [px], NaN where the
    set is not such a lattice. All sets in one vectorised pass: per set, the dozens of small numpy
    calls cost more than their arithmetic (6 boards per view: 0.8 ms one by one).
    """
    p = np.asarray(pts, np.float64)
    nb = p.shape[0]
    q = p - p.mean(axis=1, keepdims=True)
    # principal axis of each 2-D cloud from its 2x2 scatter matrix (closed form, no SVD)
    sxx, syy = (q[..., 0] * q[..., 0]).sum(axis=1), (q[..., 1] * q[..., 1]).sum(axis=1)
    sxy = (q[..., 0] * q[..., 1]).sum(axis=1)
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    e1 = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    if cols < rows:
        e1 = np.stack([-e1[:, 1], e1[:, 0]], axis=1)
    e1[(e1[:, 0] < 0) | ((np.abs(e1[:, 0]) < 1e-9) & (e1[:, 1] < 0))] *= -1.0
    e2 = np.stack([-e1[:, 1], e1[:, 0]], axis=1)
    e2[e2[:, 1] < 0] *= -1.0
    a = (q * e1[:, None, :]).sum(axis=2)
    b = (q * e2[:, None, :]).sum(axis=2)
    grid = np.argsort(b, axis=1).reshape(nb, rows, cols)
    a_g = np.take_along_axis(a, grid.reshape(nb, -1), axis=1).reshape(nb, rows, cols)
    grid = np.take_along_axis(grid, np.argsort(a_g, axis=2), axis=2)
    ok = np.ones(nb, bool)
    if rows > 1:  # the gap between rows must exceed the spread inside a row
        rb = np.take_along_axis(b, grid.reshape(nb, -1), axis=1).reshape(nb, rows, cols)
        ok &= (rb[:, 1:].min(axis=2) - rb[:, :-1].max(axis=2)).min(axis=1) > 0
    g = np.take_along_axis(p, grid.reshape(nb, -1, 1), axis=1).reshape(nb, rows, cols, 2)
    dc, dr = np.diff(g, axis=2), np.diff(g, axis=1)
    steps = np.sqrt(np.concatenate([(dc * dc).sum(axis=3).reshape(nb, -1),
                                    (dr * dr).sum(axis=3).reshape(nb, -1)], axis=1))
    k = steps.shape[1] // 2
    med = np.partition(steps, k, axis=1)[:, k]   # (upper) median
    with np.errstate(invalid="ignore"):
        ok &= (med > 0) & (np.abs(steps - med[:, None]).max(axis=1) <= LATTICE_TOL * med)
    return g.reshape(nb, -1, 2), np.where(ok, med, np.nan)


def detect_boards(gray: np.ndarray, inner_corners: tuple[int, int], *, subpixel: bool = True,
                  regions: np.ndarray | None = None) -> tuple[list[Board], list[PartialBoard]]:
    """All complete boards (and partial clusters) in a float32 gray image.

    ``regions`` (K, 4) of (x0, y0, x1, y1) limits the search to candidates inside those boxes
    (where boards can be, e.g. the second view of boards found in the first).
    """
    cols, rows = inner_corners
    need = cols * rows
    pts, strength = _saddles(gray)
    if regions is not None and len(pts):
        reg = np.asarray(regions, float).reshape(-1, 4)
        inside = ((pts[:, None, 0] >= reg[None, :, 0]) & (pts[:, None, 1] >= reg[None, :, 1])
                  & (pts[:, None, 0] <= reg[None, :, 2]) & (pts[:, None, 1] <= reg[None, :, 3])).any(axis=1)
        pts, strength = pts[inside], strength[inside]
    if len(pts) == 0:
        return [], []
    ok = _ring_ok(gray, pts)
    pts, strength = pts[ok], strength[ok]
    full, found = [], []   # clusters of exactly ``need`` candidates; per cluster (idx, its index in full or -1)
    for idx in _clusters(pts, min_size=min(4, need)):
        if len(idx) > need:
            idx = idx[np.argsort(strength[idx])[::-1][:need]]
        found.append((idx, len(full) if len(idx) == need else -1))
        if len(idx) == need:
            full.append(idx)
    grids, spacings = _order_lattices(pts[np.stack(full)], cols, rows) if full else (None, None)
    boards, partial = [], []
    for idx, k in found:
        if k < 0 or not np.isfinite(spacings[k]):
            if k >= 0 or len(idx) >= max(4, need // 2):
                partial.append(PartialBoard(pts[idx].mean(axis=0), len(idx)))
            continue
        corners, spacing = grids[k], float(spacings[k])
        if subpixel:
            corners = _subpixel(gray, corners, spacing)
        boards.append(Board(corners.astype(np.float64), spacing))
    return boards, partial


def _subpixel(gray: np.ndarray, corners: np.ndarray, spacing: float) -> np.ndarray:
    """``cornerSubPix`` on the blurred image, blurring only the board's neighbourhood."""
    half = int(np.clip(round(0.5 * spacing), 3, 8))
    reach = half + int(np.ceil(4 * SUBPIX_BLUR_PX)) + 3
    h, w = gray.shape
    x0, y0 = (max(int(v), 0) for v in np.floor(corners.min(axis=0)) - reach)
    x1, y1 = int(min(np.ceil(corners[:, 0].max()) + reach, w)), int(min(np.ceil(corners[:, 1].max()) + reach, h))
    roi = cv2.GaussianBlur(np.ascontiguousarray(gray[y0:y1, x0:x1], np.float32), (0, 0), SUBPIX_BLUR_PX,
                           borderType=cv2.BORDER_REPLICATE)
    c = (corners - np.array([x0, y0], float)).reshape(-1, 1, 2).astype(np.float32)
    c = cv2.cornerSubPix(roi, c, (half, half), (-1, -1), (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1e-2))
    return c.reshape(-1, 2).astype(np.float64) + np.array([x0, y0], float)


def reading_order(centres: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """Indices of board centres in reading order: rows top to bottom, left to right within a row."""
    if len(centres) == 0:
        return np.empty(0, int)
    by_v = np.argsort(centres[:, 1])
    rows, current = [], [by_v[0]]
    gap = 0.5 * float(np.median(heights))
    for i in by_v[1:]:
        if centres[i, 1] - centres[current[-1], 1] > gap:
            rows.append(current)
            current = [i]
        else:
            current.append(i)
    rows.append(current)
    return np.array([i for r in rows for i in sorted(r, key=lambda k: centres[k, 0])])


@dataclass(frozen=True)
class LatticeSteps:
    """A board's corner lattice as a similarity: the square's size in pixels and how well it fits.

    ``scale_px`` is the common length of the column and row steps (least squares over all corners),
    ``sigma_px`` its 1-sigma from the fit's residuals, ``anisotropy`` the larger of the relative
    difference of the affine column and row step lengths and the cosine of the angle between them
    (0 for a board that faces the camera).
    """

    scale_px: float
    sigma_px: float
    anisotropy: float


def lattice_anisotropy(corners: np.ndarray, cols: int, rows: int) -> float:
    """How far a corner lattice is from a square one: the larger of the relative difference of its
    mean column and row steps and the cosine between them (0 for a board facing the camera)."""
    C = np.asarray(corners, float).reshape(rows, cols, 2)
    U = (C[:, -1] - C[:, 0]).mean(axis=0) / max(cols - 1, 1)
    V = (C[-1] - C[0]).mean(axis=0) / max(rows - 1, 1)
    nu, nv = float(np.hypot(*U)), float(np.hypot(*V))
    return max(abs(nu - nv) / max(0.5 * (nu + nv), 1e-12), abs(float(U @ V)) / max(nu * nv, 1e-12))


def lattice_steps(corners: np.ndarray, cols: int, rows: int) -> LatticeSteps:
    """Fit ``corner(i, j) = c + a (i, j) + b (-j, i)`` (and an affine lattice for the anisotropy)."""
    pts = np.asarray(corners, float).reshape(rows * cols, 2)
    i, j = np.meshgrid(np.arange(cols, dtype=float), np.arange(rows, dtype=float))
    i, j = i.ravel() - i.mean(), j.ravel() - j.mean()
    one, zero = np.ones_like(i), np.zeros_like(i)
    A = np.concatenate([np.column_stack([one, zero, i, -j]), np.column_stack([zero, one, j, i])])
    y = np.concatenate([pts[:, 0], pts[:, 1]])
    p, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - A @ p
    s2 = float(res @ res) / max(1, len(y) - 4)
    cov = s2 * np.linalg.inv(A.T @ A)
    a, b = p[2], p[3]
    scale = float(np.hypot(a, b))
    sigma = float(np.sqrt(max(a * a * cov[2, 2] + b * b * cov[3, 3] + 2 * a * b * cov[2, 3], 0.0))) / max(scale, 1e-12)
    G = np.column_stack([one, i, j])
    (_, U0, V0), *_ = np.linalg.lstsq(G, pts[:, 0], rcond=None)
    (_, U1, V1), *_ = np.linalg.lstsq(G, pts[:, 1], rcond=None)
    U, V = np.array([U0, U1]), np.array([V0, V1])
    nu, nv = np.linalg.norm(U), np.linalg.norm(V)
    aniso = max(abs(nu - nv) / max(0.5 * (nu + nv), 1e-12), abs(float(U @ V)) / max(nu * nv, 1e-12))
    return LatticeSteps(scale, sigma, float(aniso))


#: Column fit: a board counts as axis-aligned when its rows drift by less than this share of a
#: column step per column (1.1 degrees); others keep their corner positions.
COLUMN_FIT_MAX_TILT = 0.02
#: Column fit: pixels on each side of an edge that enter the fit.
COLUMN_FIT_HALF_WIDTH_PX = 2
#: Column fit: soft-clip temperature of the saturation model [DN].
COLUMN_FIT_SOFT_CLIP_DN = 1.5
#: Column fit: starting white level where the whites saturate, as a multiple of the clip level
#: (the fit then finds it from the edges; starting from 1.05 to 2.4 gives the same results).
COLUMN_FIT_WHITE_START = 1.3
#: Column fit: Gauss-Newton steps unweighted, then with the fitted noise model (more change nothing
#: measurable on the rendered boards; fewer lose up to 0.1 % on the most saturated ones).
COLUMN_FIT_ITERATIONS = (3, 1)
#: Column fit: largest Gauss-Newton step of the lattice position, step and shear per iteration [px].
COLUMN_FIT_MAX_STEP = 0.3
#: Column fit: floor of the pixel noise variance model [DN^2] (quantisation alone is 1/12).
COLUMN_FIT_MIN_VAR_DN2 = 0.1
#: Column fit: a pixel this close to the saturation level counts as clipped [share of it].
CLIPPED_SHARE = 0.97


@dataclass(frozen=True)
class ColumnFit:
    """A board's column lattice fitted to its square-row profiles with a model of the pixels.

    ``centre_x_px`` is the x of the inner-corner centre (array coordinates, at the board's middle
    row), ``step_px`` the column step (the square's width in pixels), both with 1-sigma from the fit,
    ``white_dn`` the fitted white level (above the clip level when the whites saturate) and
    ``rms_dn`` the fit's residual in units of the modelled pixel noise (about 1 for a good fit).
    """

    centre_x_px: float
    step_px: float
    sigma_centre_px: float
    sigma_step_px: float
    white_dn: float
    rms_dn: float


def fit_columns(items: list[tuple[np.ndarray, Board]], inner_corners: tuple[int, int], saturation_dn: float
                ) -> list[ColumnFit | None]:
    """Sub-pixel column positions of axis-aligned boards, robust to saturated white squares.

    Why: the white squares of a well-lit board saturate; then an edge pixel's value says where the
    edge is only for some sub-pixel phases, and the corner refinement locks to the pixel grid
    (``cornerSubPix`` on the rendered paper-lab boards: up to 0.04 px of board-mean error, 0.3 % of
    the far marker's range, the same at 16 and 256 spp). Here every square row of the board is
    averaged into one profile and all its edges are fitted at once with the box-sampled pixel
    model ``I = G (W - (W - B) beta)``, soft-clipped at the saturation level: ``beta`` is the black
    share of the pixel, ``W`` the (possibly unobservable) white level, ``B`` black, ``G`` a linear
    gain across the board (vignetting, lamps). The lattice (left boundary, step, row shear) ties the
    edges together, so the edges whose phase is informative fix ``W`` and the others follow.
    Measured on drawn boards (12 px squares, white 1.2 to 1.8 times the clip): 0.0005 px rms, where
    the corners are off by 0.02 px.

    ``items`` are (float image, board) pairs, fitted in one vectorised Gauss-Newton; a board that is
    not axis-aligned (see :data:`COLUMN_FIT_MAX_TILT`) or too close to the image border gives None.
    """
    cols, rows = inner_corners
    nsq, R = cols + 1, rows + 1
    out: list[ColumnFit | None] = [None] * len(items)
    if not items:
        return out
    He = COLUMN_FIT_HALF_WIDTH_PX
    off_e = np.arange(-He, He + 1)
    off_i = np.arange(-2, 3)
    rowc = 0.5 * rows
    C = np.stack([np.asarray(b.corners, float).reshape(rows, cols, 2) for _, b in items])   # (N, rows, cols, 2)
    q0 = (C[:, :, -1, 0] - C[:, :, 0, 0]).mean(axis=1) / max(cols - 1, 1)
    qy = (C[:, -1, :, 1] - C[:, 0, :, 1]).mean(axis=1) / max(rows - 1, 1)
    drift = (C[:, :, -1, 1] - C[:, :, 0, 1]).mean(axis=1) / max(cols - 1, 1)
    jj = np.arange(rows, dtype=float) - 0.5 * (rows - 1)
    col0 = C[:, :, 0, 0]
    kappa = ((col0 - col0.mean(axis=1, keepdims=True)) @ jj) / max(float(jj @ jj), 1e-12) if rows > 1 else 0 * q0
    # left boundary of the checker area at the board's middle row (square-row coordinate 0)
    x0 = col0.mean(axis=1) - q0
    ytop = C[:, 0, :, 1].mean(axis=1) - qy
    ka = np.floor(x0 - np.abs(kappa) * rowc - 0.7 * q0).astype(int)
    kb = np.ceil(x0 + np.abs(kappa) * rowc + (nsq + 0.7) * q0).astype(int)
    r0 = np.ceil(ytop[:, None] + (np.arange(R) + 0.2) * qy[:, None]).astype(int)
    r1 = np.floor(ytop[:, None] + (np.arange(R) + 0.8) * qy[:, None]).astype(int) + 1
    shapes = np.array([img.shape for img, _ in items])
    live = ((q0 > 0) & (qy > 0) & (np.abs(drift) <= COLUMN_FIT_MAX_TILT * np.maximum(q0, 1e-9))
            & (ka >= 0) & (r0[:, 0] >= 0) & (kb < shapes[:, 1]) & (r1[:, -1] <= shapes[:, 0]) & np.all(r1 > r0, axis=1))
    idx = np.flatnonzero(live)
    if idx.size == 0:
        return out
    q0, qy, kappa, x0, ka, r0, r1 = q0[idx], qy[idx], kappa[idx], x0[idx], ka[idx], r0[idx], r1[idx]
    Lmax = int((kb[idx] - ka).max()) + 1
    N = idx.size
    P = np.zeros((N, R, Lmax))
    bounds = np.stack([r0, r1], axis=2).reshape(N, -1)                          # r0, r1 per square row
    counts = (r1 - r0)[..., None]
    for n, i in enumerate(idx):
        img = items[i][0]
        x1 = min(ka[n] + Lmax, img.shape[1])
        # sums over [r0, r1) of each square row (the even slots of reduceat; odd ones are the gaps;
        # the crop ends at the last r1, so that bound is left out)
        sums = np.add.reduceat(img[r0[n, 0]:r1[n, -1], ka[n]:x1], bounds[n, :-1] - r0[n, 0], axis=0,
                               dtype=np.float64)
        P[n, :, :x1 - ka[n]] = sums[0::2] / counts[n]
    jr = np.arange(R) - rowc                                                    # square-row offsets
    x0r = x0[:, None] + kappa[:, None] * jr                                     # (N, R)
    centres = x0r[..., None] + (np.arange(nsq) + 0.5) * q0[:, None, None]       # (N, R, nsq)
    kc = np.clip(np.rint(centres).astype(int) - ka[:, None, None], 0, Lmax - 1)
    cv = np.take_along_axis(P, kc, axis=2)
    lo_v, hi_v = cv.min(axis=(1, 2), keepdims=True), cv.max(axis=(1, 2), keepdims=True)
    black = cv < 0.5 * (lo_v + hi_v)
    colour = np.pad(black, ((0, 0), (0, 0), (1, 1)))                            # white margins
    is_edge = colour[..., :-1] != colour[..., 1:]                               # (N, R, nsq + 1)
    m_idx = np.arange(nsq + 1, dtype=float)
    e = x0r[..., None] + m_idx * q0[:, None, None]
    ke = np.rint(e)[..., None].astype(int) + off_e                              # (N, R, nsq + 1, 2He + 1)
    ki = np.rint(centres)[..., None].astype(int) + off_i                        # (N, R, nsq, 5)
    shape_e, shape_i = ke.shape, ki.shape
    K = np.concatenate([ke.reshape(N, -1), ki.reshape(N, -1)], axis=1).astype(float)
    J = np.concatenate([np.broadcast_to(jr[None, :, None, None], shape_e).reshape(N, -1),
                        np.broadcast_to(jr[None, :, None, None], shape_i).reshape(N, -1)], axis=1)
    M = np.concatenate([np.broadcast_to(m_idx[None, None, :, None], shape_e).reshape(N, -1),
                        np.full((N, int(np.prod(shape_i[1:]))), -1.0)], axis=1)
    Sg = np.concatenate([np.broadcast_to(np.where(colour[..., 1:], 1.0, -1.0)[..., None], shape_e).reshape(N, -1),
                         np.zeros((N, int(np.prod(shape_i[1:]))))], axis=1)
    valid = np.concatenate([np.broadcast_to(is_edge[..., None], shape_e).reshape(N, -1),
                            np.broadcast_to(black[..., None], shape_i).reshape(N, -1)], axis=1).astype(float)
    rows_of = np.concatenate([np.broadcast_to(np.arange(R)[None, :, None, None], shape_e).reshape(N, -1),
                              np.broadcast_to(np.arange(R)[None, :, None, None], shape_i).reshape(N, -1)], axis=1)
    kk = K.astype(int) - ka[:, None]
    inside = (kk >= 0) & (kk < Lmax)
    valid *= inside
    # drop the sample slots no board uses (white squares, non-edges): about half of them
    used = valid.any(axis=0)
    n_int_all = int(np.prod(shape_i[1:]))
    int_used = used[-n_int_all:]
    K, J, M, Sg, valid, rows_of, kk = (a[:, used] for a in (K, J, M, Sg, valid, rows_of, kk))
    Y = P[np.arange(N)[:, None], rows_of, np.clip(kk, 0, Lmax - 1)]
    Sg = np.where(valid > 0, Sg, 0.0)
    # the clip level: where most white square centres sit near saturation, their median
    sat_level = CLIPPED_SHARE * saturation_dn
    wmask = ~black
    nw = np.maximum(wmask.sum(axis=(1, 2)), 1)
    clipped_share = ((cv >= sat_level) & wmask).sum(axis=(1, 2)) / nw
    cmask = wmask & (cv >= sat_level)
    S = np.where(clipped_share > 0.5, (cv * cmask).sum(axis=(1, 2)) / np.maximum(cmask.sum(axis=(1, 2)), 1), np.inf)[:, None]
    W_data = (cv * wmask).sum(axis=(1, 2)) / nw
    n_int = int(np.count_nonzero(int_used))
    vi = valid[:, valid.shape[1] - n_int:]
    B0 = np.where(vi.sum(axis=1) > 0, (Y[:, valid.shape[1] - n_int:] * vi).sum(axis=1) / np.maximum(vi.sum(axis=1), 1),
                  lo_v[:, 0, 0])
    XC = (x0 + 0.5 * nsq * q0)[:, None]
    finite = np.isfinite(S)
    S_safe = np.where(finite, S, 0.0)
    soft = COLUMN_FIT_SOFT_CLIP_DN
    edge = Sg != 0
    dK = K - XC

    def evaluate(th):
        x0, q, kap, W, Bk, g = (th[:, i:i + 1] for i in range(6))
        e = x0 + kap * J + M * q
        raw = np.where(Sg > 0, K + 0.5 - e, e - K + 0.5)
        beta = np.where(edge, np.clip(raw, 0.0, 1.0), 1.0)
        dbeta_de = np.where(edge & (raw > 0.0) & (raw < 1.0), -Sg, 0.0)
        G = 1.0 + g * dK
        base = W - (W - Bk) * beta
        I = G * base
        z = (S_safe - I) / soft
        Mv = np.where(finite, S_safe - soft * np.logaddexp(0.0, z), I)
        dM = np.where(finite, 0.5 * (1.0 + np.tanh(0.5 * z)), 1.0)             # sigmoid(z)
        dI_de = -G * (W - Bk) * dbeta_de
        Jm = np.stack([dI_de, dI_de * M, dI_de * J, G * (1.0 - beta), G * beta, dK * base], axis=-1)
        return Mv, Jm * dM[..., None]

    def gauss_newton(th, sw, iters, model):
        """``iters`` steps from ``th`` whose model ``(Mv, Jm)`` is given; returns the new ones."""
        Mv, Jm = model
        for _ in range(iters):
            r = (Y - Mv) * sw
            Jw = Jm * sw[..., None]
            A = Jw.swapaxes(-1, -2) @ Jw + 1e-9 * np.eye(6)
            step = np.linalg.solve(A, (Jw.swapaxes(-1, -2) @ r[..., None]))[..., 0]
            np.clip(step[:, :3], -COLUMN_FIT_MAX_STEP, COLUMN_FIT_MAX_STEP, out=step[:, :3])
            th = th + step
            th[:, 3] = np.maximum(th[:, 3], th[:, 4] + 1.0)
            Mv, Jm = evaluate(th)
            if np.max(np.abs(step[:, :2])) < 1e-5:
                break
        return th, (Mv, Jm)

    W0 = np.where(np.isfinite(S[:, 0]), COLUMN_FIT_WHITE_START * np.where(np.isfinite(S[:, 0]), S[:, 0], 0.0), W_data)
    th = np.column_stack([x0, q0, kappa, W0, B0, np.zeros(N)])
    th, model = gauss_newton(th, valid, COLUMN_FIT_ITERATIONS[0], evaluate(th))
    # The noise grows with the signal (shot noise, and a renderer's Monte-Carlo noise is a share of
    # the radiance): edge pixels, half white, are far noisier than the black interiors. Fit one
    # variance model var = a + c M^2 to all unclipped residuals, refit with its weights, and take
    # the sandwich covariance, which stays honest where that model is only roughly right.
    Mv = model[0]
    r = (Y - Mv) * valid
    sw = valid
    use = (valid > 0) & (Mv < S_safe - 3.0 * soft) | ((valid > 0) & ~finite)
    if np.count_nonzero(use) > 20:
        X = np.column_stack([np.ones(np.count_nonzero(use)), Mv[use] ** 2])
        coef, _ = nnls(X, r[use] ** 2)
        sw = valid / np.sqrt(np.maximum(coef[0] + coef[1] * Mv ** 2, COLUMN_FIT_MIN_VAR_DN2))
        th, model = gauss_newton(th, sw, COLUMN_FIT_ITERATIONS[1], model)
    r = (Y - model[0]) * sw
    Jm = model[1] * sw[..., None]
    A = Jm.swapaxes(-1, -2) @ Jm + 1e-9 * np.eye(6)
    Ai = np.linalg.pinv(A)
    cov = Ai @ ((Jm * r[..., None] ** 2).swapaxes(-1, -2) @ Jm) @ Ai
    s2 = (r ** 2).sum(-1) / np.maximum(valid.sum(-1) - 6, 1)
    gvec = np.array([1.0, 0.5 * nsq, 0, 0, 0, 0])
    for r_, i in enumerate(idx):
        out[i] = ColumnFit(centre_x_px=float(th[r_, 0] + 0.5 * nsq * th[r_, 1]), step_px=float(th[r_, 1]),
                           sigma_centre_px=float(np.sqrt(max(gvec @ cov[r_] @ gvec, 0.0))),
                           sigma_step_px=float(np.sqrt(max(cov[r_, 1, 1], 0.0))), white_dn=float(th[r_, 3]),
                           rms_dn=float(np.sqrt(s2[r_])))
    return out
