"""Lens distortion: the Brown–Conrady model in OpenCV's form, its exact inverse and its validity.

Conventions (OpenCV's, ``cv2.projectPoints``): coefficients ``(k1, k2, p1, p2, k3)``, dimensionless,
acting on *normalized* camera coordinates ``x = X/Z, y = Y/Z`` (OpenCV camera frame):

    r² = x² + y²,   radial = 1 + k1 r² + k2 r⁴ + k3 r⁶
    x_d = x radial + 2 p1 x y + p2 (r² + 2 x²)
    y_d = y radial + p1 (r² + 2 y²) + 2 p2 x y

and the pixel is ``(fx x_d + cx, fx y_d + cy)``. Negative ``k1`` is barrel distortion.

The functions use only ``+ - * /``, so they take numpy arrays and Dr.Jit arrays alike (the renderer
undistorts its jittered samples on the device with the same code the truth uses in float64).
"""
from __future__ import annotations

import numpy as np

#: Newton steps of :func:`undistort`. Measured: from the distorted point as the start, 6 steps
#: reach 1e-15 (float64) for |k1| <= 0.5 over a 90° field; 12 leave room for stronger lenses.
UNDISTORT_NEWTON_STEPS = 12


def distort(x, y, dist):
    """Distorted normalized coordinates ``(x_d, y_d)`` of undistorted ``(x, y)``."""
    k1, k2, p1, p2, k3 = (float(c) for c in dist)
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return (x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)


def distort_jacobian(x, y, dist):
    """The 2x2 Jacobian ``d(x_d, y_d) / d(x, y)`` as ``(a, b, c, d)`` = ``[[a, b], [c, d]]``."""
    k1, k2, p1, p2, k3 = (float(c) for c in dist)
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    d_radial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)     # d radial / d r²
    a = radial + 2.0 * x * x * d_radial + 2.0 * p1 * y + 6.0 * p2 * x
    b = 2.0 * x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y     # = d y_d / d x too
    d = radial + 2.0 * y * y * d_radial + 6.0 * p1 * y + 2.0 * p2 * x
    return a, b, b, d


def undistort(x_d, y_d, dist, *, steps: int = UNDISTORT_NEWTON_STEPS):
    """Undistorted ``(x, y)`` whose :func:`distort` is ``(x_d, y_d)``: Newton's method, exact.

    OpenCV's ``cv2.undistortPoints`` runs 5 fixed-point steps, which leaves 0.1 px and more near the
    corners of a wide lens; the truth needs the exact inverse, hence Newton with the analytic Jacobian.
    """
    x, y = x_d * 1.0, y_d * 1.0
    for _ in range(steps):
        fx, fy = distort(x, y, dist)
        ex, ey = fx - x_d, fy - y_d
        a, b, c, d = distort_jacobian(x, y, dist)
        det = a * d - b * c
        x = x - (d * ex - b * ey) / det
        y = y - (a * ey - c * ex) / det
    return x, y


def invertibility_problem(dist, width_px: int, height_px: int, fx_px: float, cx_px: float,
                          cy_px: float) -> str | None:
    """Why the model does not map the image one-to-one onto viewing rays (None: it does).

    Checked along the image border, where distortion is strongest: the inverse must converge to a
    point that distorts back within 1e-9 px, with a positive Jacobian determinant (no fold), on
    the ray's front side (radial factor > 0).
    """
    n = 64
    t = (np.arange(n) + 0.5) / n
    u = np.concatenate([t * width_px, t * width_px, np.zeros(n), np.full(n, float(width_px))])
    v = np.concatenate([np.zeros(n), np.full(n, float(height_px)), t * height_px, t * height_px])
    xd, yd = (u - cx_px) / fx_px, (v - cy_px) / fx_px
    with np.errstate(all="ignore"):
        x, y = undistort(xd, yd, dist)
        bx, by = distort(x, y, dist)
        a, b, c, d = distort_jacobian(x, y, dist)
        k1, k2, _, _, k3 = (float(c_) for c_ in dist)
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        err_px = np.hypot(bx - xd, by - yd) * fx_px
        bad = ~(np.isfinite(err_px) & (err_px < 1e-9) & (a * d - b * c > 0) & (radial > 0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        return (f"the distortion {tuple(dist)} folds over or cannot be inverted at the image border "
                f"(pixel ({u[i]:.0f}, {v[i]:.0f})): no lens maps rays like this; give smaller coefficients")
    return None
