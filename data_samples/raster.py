"""Anti-aliased, motion-blurred sphere rasterisation in a small pixel window (numba kernels).

Pixel convention (design.md): x right, y down, integer coordinates at pixel
centres. A window is the block of pixels ``x0 .. x0 + nx - 1``,
``y0 .. y0 + ny - 1``. Each pixel is split into ``ss x ss`` sub-samples at
offsets ``(k + 0.5) / ss - 0.5``; each sub-sample also gets a linear edge ramp
one sub-sample wide (``clip((r - d) * ss + 0.5, 0, 1)``), so the coverage of a
disk is a smooth function of its centre, which keeps the intensity centroid
unbiased to a few thousandths of a pixel.

Motion blur: the disk is drawn at ``n`` positions along the exact trajectory
across the exposure, with weights that sum to 1 (the trapezoid rule over the
exposure, endpoints included, so a straight streak is exactly ``v * exposure``
long).

A mirror (reflection in a polished plate) is drawn by mapping every
sub-sample point ``p`` through an affine map ``q = A p + b`` before it is
tested against the real ball: the window then shows the ball's mirror image.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def sphere_window(cx, cy, wt, r, x0, y0, ss, amat, bvec, light, shade, cov, lum):
    """Accumulate coverage and shaded luminance of a moving sphere in a window.

    Parameters
    ----------
    cx, cy : ndarray, shape (n,), float64
        Ball centre (px) at the blur sub-steps.
    wt : ndarray, shape (n,), float64
        Sub-step weights, summing to 1.
    r : float
        Ball radius (px).
    x0, y0 : int
        Pixel coordinates of the window's top-left pixel.
    ss : int
        Sub-samples per pixel along each axis.
    amat : ndarray, shape (2, 2); bvec : ndarray, shape (2,)
        Affine map applied to sub-sample points (identity for the ball itself).
    light : ndarray, shape (7,)
        Shading: light direction (3, unit, camera frame x right, y up, z to the
        camera), ambient, diffuse, specular gain, specular exponent.
    shade : bool
        Compute the shaded luminance ``lum`` (front-lit look) or only ``cov``.
    cov, lum : ndarray, shape (ny, nx), float64
        Outputs (overwritten): fraction of each pixel covered by the ball (time
        averaged), and coverage-weighted luminance in [0, 1] of full scale.
    """
    ny, nx = cov.shape
    inv = 1.0 / (ss * ss)
    hx = light[0] + 0.0
    hy = light[1] + 0.0
    hz = light[2] + 1.0
    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
    hx /= hn
    hy /= hn
    hz /= hn
    for i in range(ny):
        for j in range(nx):
            c_acc = 0.0
            l_acc = 0.0
            for a in range(ss):
                py = y0 + i + (a + 0.5) / ss - 0.5
                for b in range(ss):
                    px = x0 + j + (b + 0.5) / ss - 0.5
                    qx = amat[0, 0] * px + amat[0, 1] * py + bvec[0]
                    qy = amat[1, 0] * px + amat[1, 1] * py + bvec[1]
                    for k in range(cx.shape[0]):
                        dx = qx - cx[k]
                        dy = qy - cy[k]
                        d2 = dx * dx + dy * dy
                        if d2 > (r + 1.0) * (r + 1.0):
                            continue
                        d = math.sqrt(d2)
                        c = (r - d) * ss + 0.5
                        if c <= 0.0:
                            continue
                        if c > 1.0:
                            c = 1.0
                        c *= wt[k]
                        c_acc += c
                        if shade:
                            u = dx / r
                            v = -dy / r
                            w2 = 1.0 - u * u - v * v
                            w = math.sqrt(w2) if w2 > 0.0 else 0.0
                            ndl = u * light[0] + v * light[1] + w * light[2]
                            if ndl < 0.0:
                                ndl = 0.0
                            ndh = u * hx + v * hy + w * hz
                            spec = ndh ** light[6] if ndh > 0.0 else 0.0
                            # darker rim: grazing normals reflect the dark surroundings
                            rim = 0.35 + 0.65 * math.sqrt(w)
                            val = (light[3] + light[4] * ndl) * rim + light[5] * spec
                            if val > 1.0:
                                val = 1.0
                            l_acc += c * val
            cov[i, j] = c_acc * inv
            lum[i, j] = l_acc * inv


def blur_weights(n: int) -> np.ndarray:
    """Trapezoid-rule weights for ``n`` equally spaced sub-steps (endpoints included)."""
    if n <= 1:
        return np.ones(1)
    w = np.ones(n)
    w[0] = w[-1] = 0.5
    return w / w.sum()
