"""Motion-stereo pairs drawn in code, with exactly known geometry (no renderer needed).

The scene copies the paper lab (``shared/notes/paper.md`` §1): a camera 2.9 m above a textured
floor looking straight down, six 5 x 4-square checkerboards (0.027 m squares, white margin of one
square) facing the camera at the paper's six real ranges used as depths (2.456 ... 1.267 m), in 3
columns x 2 rows, and a levelling staff (10 mm bands, 50 mm wide, 2 m long) on the floor along x
across the lower part of the image. The second shot is the first camera moved by ``B`` along
camera x and then rotated by ``R`` (``X2 = R (X1 - t)``), i.e. the rotation acts on the image as the
homography ``K R K^-1``.

Every pixel is one ray; the patterns are box-filtered over the pixel's footprint in closed form
(the integral of a square wave is a triangle wave), so edges and corners are anti-aliased exactly
for axis-aligned patterns and to second order in the rotation otherwise. The floor texture is a
smooth (bilinear) random field sampled at the hit point, identical for both views.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from sensors.common import EncoderCounts, Frame
from sensors.stereo import StereoCalibration

FX_PX = 8e-3 / 7.4e-6  # f = 8 mm, pitch 7.4 um -> 1081.08 px
WIDTH, HEIGHT = 640, 480
CX, CY = 320.0, 240.0
FLOOR_Z_M = 2.9
STAFF_THICKNESS_M = 0.01
BASELINE_M = 0.029924
#: The paper's real ranges (Tab. 2), used here as the boards' depths, far to near.
MARKER_Z_M = (2.456, 2.209, 1.953, 1.713, 1.453, 1.267)
#: Image positions of the board centres (u, v), reading order.
MARKER_UV = ((120.0, 125.0), (320.0, 125.0), (520.0, 125.0), (120.0, 295.0), (320.0, 295.0), (520.0, 295.0))
SQUARE_M = 0.027
SQUARES = (5, 4)
STAFF_V_PX = 430.0
STAFF_WIDTH_M = 0.05
STAFF_LENGTH_M = 2.0
GRADUATION_M = 0.01


def calibration(**overrides) -> StereoCalibration:
    """The calibration that matches the drawn scene (exact intrinsics, no distortion)."""
    kw = dict(fx_px=FX_PX, fy_px=FX_PX, cx_px=CX, cy_px=CY, width_px=WIDTH, height_px=HEIGHT,
              camera_origin_crane_m=(0.0, 0.0, FLOOR_Z_M), staff_graduation_m=GRADUATION_M,
              marker_squares=SQUARES, marker_square_m=SQUARE_M, disparity_range_px=(0, 32))
    kw.update(overrides)
    return StereoCalibration(**kw)


@dataclass(frozen=True)
class Scene:
    """What is in front of the first camera (first-camera axes, metres)."""

    marker_centres_m: tuple[tuple[float, float, float], ...]
    staff: bool = True
    texture_seed: int = 1

    @property
    def marker_ranges_m(self) -> np.ndarray:
        return np.linalg.norm(np.asarray(self.marker_centres_m), axis=1)


def paper_lab_scene(*, staff: bool = True, drop: tuple[int, ...] = ()) -> Scene:
    centres = []
    for i, ((u, v), z) in enumerate(zip(MARKER_UV, MARKER_Z_M)):
        if i in drop:
            continue
        centres.append(((u - CX) * z / FX_PX, (v - CY) * z / FX_PX, z))
    return Scene(tuple(centres), staff=staff)


@dataclass
class Pair:
    """A drawn pair with its truth."""

    first: Frame
    second: Frame
    scene: Scene
    baseline_m: float
    rotation_rad: np.ndarray
    truth_disparity_px: np.ndarray = field(repr=False)


def _tri(x: np.ndarray, s: float) -> np.ndarray:
    """Integral of the square wave that is +1 on [0, s) and -1 on [s, 2 s)."""
    r = np.mod(x, 2 * s)
    return np.where(r < s, r, 2 * s - r)


def _box_square(x: np.ndarray, s: float, w: np.ndarray) -> np.ndarray:
    """Square wave (+1 / -1, period 2 s) box-filtered over width w, at x."""
    return (_tri(x + 0.5 * w, s) - _tri(x - 0.5 * w, s)) / w


def _box_square_in(x: np.ndarray, s: float, length: float, w: np.ndarray) -> np.ndarray:
    """Square wave restricted to [0, length] (zero outside), box-filtered over width w, at x."""
    lo = np.clip(x - 0.5 * w, 0.0, length)
    hi = np.clip(x + 0.5 * w, 0.0, length)
    return (_tri(hi, s) - _tri(lo, s)) / w


def _box_inside(x: np.ndarray, lo: float, hi: float, w: np.ndarray) -> np.ndarray:
    """Share of [x - w/2, x + w/2] inside [lo, hi]."""
    return np.clip((np.minimum(x + 0.5 * w, hi) - np.maximum(x - 0.5 * w, lo)) / w, 0.0, 1.0)


@lru_cache(maxsize=4)
def _texture_grids(seed: int) -> list[tuple[float, float, np.ndarray]]:
    rng = np.random.default_rng(seed)
    grids = []
    for spacing_m, amp in ((0.006, 28.0), (0.02, 22.0), (0.08, 14.0)):
        n = int(3.2 / spacing_m) + 4
        grids.append((spacing_m, amp, rng.standard_normal((n, n)).astype(np.float32)))
    return grids


def _floor_texture(X: np.ndarray, Y: np.ndarray, seed: int) -> np.ndarray:
    val = np.full(X.shape, 130.0, np.float32)
    for spacing, amp, grid in _texture_grids(seed):
        n = grid.shape[0]
        gx = ((X + 1.6) / spacing).astype(np.float32)
        gy = ((Y + 1.6) / spacing).astype(np.float32)
        val += amp * cv2.remap(grid, np.clip(gx, 0, n - 1), np.clip(gy, 0, n - 1), cv2.INTER_LINEAR)
    return val


def _draw(scene: Scene, origin: np.ndarray, R: np.ndarray, *, noise_dn: float, rng: np.random.Generator
          ) -> tuple[np.ndarray, np.ndarray]:
    """Image (uint8) and per-pixel z-depth in first-camera axes of the hit, for a camera at ``origin``."""
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    rays = np.stack([(u + 0.5 - CX) / FX_PX, (v + 0.5 - CY) / FX_PX, np.ones_like(u)], axis=-1)
    d = rays @ R  # rows of R^T ray: the ray in first-camera axes
    ox, oy, oz = origin

    def hit(z: float):
        s = (z - oz) / d[..., 2]
        return ox + s * d[..., 0], oy + s * d[..., 1]

    # footprint of one pixel on a plane at depth z [m]
    Xf, Yf = hit(FLOOR_Z_M)
    img = _floor_texture(Xf, Yf, scene.texture_seed)
    depth = np.full(u.shape, FLOOR_Z_M)
    if scene.staff:
        zs = FLOOR_Z_M - STAFF_THICKNESS_M
        Xs, Ys = hit(zs)
        w = zs / FX_PX
        ys0 = (STAFF_V_PX - CY) * zs / FX_PX
        x0 = -STAFF_LENGTH_M / 2
        cov = _box_inside(Xs, x0, x0 + STAFF_LENGTH_M, w) * _box_inside(Ys, ys0 - STAFF_WIDTH_M / 2, ys0 + STAFF_WIDTH_M / 2, w)
        bands = 125.0 + 105.0 * _box_square(Xs - x0, GRADUATION_M, w)
        img = cov * bands + (1 - cov) * img
        depth = np.where(cov > 0.5, zs, depth)
    # boards, far to near so that nearer ones cover farther ones
    order = np.argsort([-c[2] for c in scene.marker_centres_m])
    cols, rows = SQUARES
    for k in order:
        xc, yc, zc = scene.marker_centres_m[k]
        Xb, Yb = hit(zc)
        w = zc / FX_PX
        half_w, half_h = (cols + 2) * SQUARE_M / 2, (rows + 2) * SQUARE_M / 2
        cov = _box_inside(Xb, xc - half_w, xc + half_w, w) * _box_inside(Yb, yc - half_h, yc + half_h, w)
        # black squares = 1/2 I_area (1 - sq(x) sq(y)): a sum of separable products, so its box
        # filter is exact: 1/2 box(I_x) box(I_y) - 1/2 box(sq I_x) box(sq I_y)
        ax, ay = Xb - (xc - cols * SQUARE_M / 2), Yb - (yc - rows * SQUARE_M / 2)
        black_share = 0.5 * _box_inside(ax, 0, cols * SQUARE_M, w) * _box_inside(ay, 0, rows * SQUARE_M, w) \
            - 0.5 * _box_square_in(ax, SQUARE_M, cols * SQUARE_M, w) * _box_square_in(ay, SQUARE_M, rows * SQUARE_M, w)
        white, black = 225.0, 25.0
        board = white - (white - black) * black_share
        img = cov * board + (1 - cov) * img
        depth = np.where(cov > 0.5, zc, depth)
    if noise_dn:
        img = img + rng.normal(0.0, noise_dn, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8), depth


def draw_pair(*, scene: Scene | None = None, baseline_m: float = BASELINE_M,
              rotation_rad=(0.0, 0.0, 0.0), start_x_m: float = 1.2345, noise_dn: float = 1.0,
              seed: int = 0, cal: StereoCalibration | None = None) -> Pair:
    """A first/second frame pair of the scene; counts are the trolley positions rounded to counts."""
    scene = scene or paper_lab_scene()
    cal = cal or calibration()
    rng = np.random.default_rng(seed)
    R = cv2.Rodrigues(np.asarray(rotation_rad, float).reshape(3, 1))[0]
    img1, depth1 = _draw(scene, np.zeros(3), np.eye(3), noise_dn=noise_dn, rng=rng)
    img2, _ = _draw(scene, np.array([baseline_m, 0.0, 0.0]), R, noise_dn=noise_dn, rng=rng)
    res = cal.trolley_m_per_count
    c1 = int(round(start_x_m / res))
    c2 = int(round((start_x_m + baseline_m) / res))
    f1 = Frame(img1, 0.0, 8, EncoderCounts(c1, 0, 0))
    f2 = Frame(img2, 0.5, 8, EncoderCounts(c2, 0, 0))
    return Pair(f1, f2, scene, baseline_m, np.asarray(rotation_rad, float), (FX_PX * baseline_m / depth1).astype(np.float32))


def draw_board(*, centre_px: tuple[float, float], square_px: float, white_dn: float, black_dn: float = 19.0,
               clip_dn: float = 254.0, background_dn: float = 100.0, shape: tuple[int, int] = (160, 200),
               squares: tuple[int, int] = SQUARES, noise_dn: float = 0.0, seed: int = 0) -> np.ndarray:
    """One axis-aligned board, box-sampled exactly (as a renderer's box filter does), whites clipped.

    ``centre_px`` is the inner corners' centre in array coordinates (pixel ``i`` centred on ``i``);
    ``white_dn`` above ``clip_dn`` saturates the white squares and margin, as the paper-lab
    exposure does. Returns float32 DN.
    """
    cols, rows = squares
    v, u = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float64)
    cx, cy = centre_px
    x = (u - cx) / square_px + cols / 2
    y = (v - cy) / square_px + rows / 2
    w = np.full_like(u, 1.0 / square_px)
    inside_pattern = _box_inside(x, 0, cols, w) * _box_inside(y, 0, rows, w)
    black = 0.5 * inside_pattern - 0.5 * _box_square_in(x, 1.0, cols, w) * _box_square_in(y, 1.0, rows, w)
    board = _box_inside(x, -1, cols + 1, w) * _box_inside(y, -1, rows + 1, w)
    img = board * (white_dn - (white_dn - black_dn) * black) + (1 - board) * background_dn
    if noise_dn:
        img = img + np.random.default_rng(seed).normal(0.0, noise_dn, img.shape)
    return np.clip(np.round(np.minimum(img, clip_dn)), 0, 255).astype(np.float32)
