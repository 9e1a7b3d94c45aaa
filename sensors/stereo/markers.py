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
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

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
    g = cv2.GaussianBlur(gray, (0, 0), 1.2)
    gxx = cv2.Sobel(g, cv2.CV_32F, 2, 0, ksize=3)
    gyy = cv2.Sobel(g, cv2.CV_32F, 0, 2, ksize=3)
    gxy = cv2.Sobel(g, cv2.CV_32F, 1, 1, ksize=3)
    s = np.maximum(gxy * gxy - gxx * gyy, 0)
    peak = cv2.dilate(s, np.ones((7, 7), np.uint8))
    thr = SADDLE_REL_MIN * float(s.max())
    ys, xs = np.nonzero((s >= peak) & (s > thr) & (s > 0))
    # stay clear of the border so that the ring and the sub-pixel window fit
    m = 8
    keep = (xs >= m) & (ys >= m) & (xs < gray.shape[1] - m) & (ys < gray.shape[0] - m)
    pts = np.column_stack([xs[keep], ys[keep]]).astype(np.float32)
    return pts, s[ys[keep], xs[keep]]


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


def _clusters(pts: np.ndarray) -> list[np.ndarray]:
    n = len(pts)
    if n == 0:
        return []
    d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    nn = d.min(axis=1)
    link = d < 1.5 * np.minimum(nn[:, None], nn[None, :])
    i, j = np.nonzero(link)
    graph = coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    k, labels = connected_components(graph, directed=False)
    return [np.flatnonzero(labels == c) for c in range(k)]


def _order_lattice(pts: np.ndarray, cols: int, rows: int) -> tuple[np.ndarray, float] | None:
    """Order points as a ``cols`` x ``rows`` lattice (row by row); None if they are not one."""
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c)
    e1 = vt[0] if cols >= rows else vt[1]
    if e1[0] < 0 or (abs(e1[0]) < 1e-9 and e1[1] < 0):
        e1 = -e1
    e2 = np.array([-e1[1], e1[0]])
    if e2[1] < 0:
        e2 = -e2
    a, b = (pts - c) @ e1, (pts - c) @ e2
    order = np.argsort(b)
    grid = []
    for r in range(rows):
        idx = order[r * cols:(r + 1) * cols]
        grid.append(idx[np.argsort(a[idx])])
    grid = np.array(grid)
    # the gap between rows must exceed the spread inside a row
    rb = b[grid]
    if rows > 1 and np.min(rb[1:].min(axis=1) - rb[:-1].max(axis=1)) <= 0:
        return None
    g = pts[grid]
    steps = np.concatenate([np.linalg.norm(np.diff(g, axis=1), axis=2).ravel(),
                            np.linalg.norm(np.diff(g, axis=0), axis=2).ravel()])
    med = float(np.median(steps))
    if med <= 0 or np.max(np.abs(steps - med)) > LATTICE_TOL * med:
        return None
    return g.reshape(-1, 2), med


def detect_boards(gray: np.ndarray, inner_corners: tuple[int, int], *, subpixel: bool = True
                  ) -> tuple[list[Board], list[PartialBoard]]:
    """All complete boards (and partial clusters) in a float32 gray image."""
    cols, rows = inner_corners
    need = cols * rows
    pts, strength = _saddles(gray)
    if len(pts) == 0:
        return [], []
    ok = _ring_ok(gray, pts)
    pts, strength = pts[ok], strength[ok]
    boards, partial = [], []
    smooth = None
    for idx in _clusters(pts):
        if len(idx) > need:
            idx = idx[np.argsort(strength[idx])[::-1][:need]]
        if len(idx) < need:
            if len(idx) >= max(4, need // 2):
                partial.append(PartialBoard(pts[idx].mean(axis=0), len(idx)))
            continue
        lat = _order_lattice(pts[idx], cols, rows)
        if lat is None:
            partial.append(PartialBoard(pts[idx].mean(axis=0), len(idx)))
            continue
        corners, spacing = lat
        if subpixel:
            if smooth is None:
                smooth = cv2.GaussianBlur(gray, (0, 0), SUBPIX_BLUR_PX)
            half = int(np.clip(round(0.5 * spacing), 3, 8))
            corners = cv2.cornerSubPix(smooth, corners.reshape(-1, 1, 2).astype(np.float32), (half, half), (-1, -1),
                                       (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)).reshape(-1, 2)
        boards.append(Board(corners.astype(np.float64), spacing))
    return boards, partial


def reading_order(centres: np.ndarray, heights: np.ndarray) -> np.ndarray:
    """Indices of board centres in reading order: rows top to bottom, left to right within a row."""
    if len(centres) == 0:
        return np.empty(0, int)
    by_v = np.argsort(centres[:, 1])
    rows, current = [], [by_v[0]]
    for i in by_v[1:]:
        if centres[i, 1] - centres[current[-1], 1] > 0.5 * float(np.median(heights)):
            rows.append(current)
            current = [i]
        else:
            current.append(i)
    rows.append(current)
    return np.array([i for r in rows for i in sorted(r, key=lambda k: centres[k, 0])])
