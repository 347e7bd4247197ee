"""Chamber mode: move rough starts onto the ball by correlation with the typical ball's image.

The fast fit of :mod:`tracking.chamber_fit` converges from a start a few
tenths of a radius off, but no further: from a circle of the gradient Hough
transform on a compressed frame (centres 3-5 px off at r = 14.5 px, radii
scattered by 20 %), or from the last position of a track seen once (no
velocity yet, the ball moved up to half a radius), its coarse stage can slide
onto the background and end with a negative gain.  The normalised
correlation of the tabulated ball (:func:`tracking.chamber_fit.build_template`,
sampled at whole pixels) with the image, in a window of ``reach_px`` around
each start, peaks on the ball whichever part of it the start was nearest;
its maximum (refined by a parabola through the peak and its neighbours; within
a pixel of the centre, well inside the fit's reach) is the new start.  A neighbour's centre is two radii from the
ball's, so outside the window when the start was within ``2 r - reach`` of
the ball.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def template_image(template, r_px: float, outer_px: float) -> np.ndarray:
    """The tabulated ball at whole pixels, ``(2 h + 1, 2 h + 1)`` float32, ``h = ceil(r + outer)``.

    Samples beyond ``r + outer_px`` from the centre are nan (not part of the
    template): the correlation sees the ball and a ring of background around it.
    """
    tab, half, step = template
    m = int(round(1.0 / step))
    h = int(math.ceil(r_px + outer_px))
    c = int(round(half / step))  # table index of the centre
    if h * m > c:
        h = c // m
    img = tab[c - h * m:c + h * m + 1:m, c - h * m:c + h * m + 1:m, 0].astype(np.float32)
    yy, xx = np.mgrid[-h:h + 1, -h:h + 1]
    img[np.hypot(xx, yy) > r_px + outer_px] = np.nan  # not part of the template
    return img


@njit(cache=True)
def _ncc(img, mask, use_mask, tmpl, h, x0, y0, sub):
    """Normalised correlation of ``tmpl`` (centre at index h) placed with its centre on pixel (x0, y0).

    Every ``sub``-th template pixel in x and y; pixels outside the frame or the
    mask are left out of every sum.
    """
    H, W = img.shape
    st = 0.0
    stt = 0.0
    si = 0.0
    sii = 0.0
    sti = 0.0
    n = 0.0
    for v in range(0, 2 * h + 1, sub):
        y = y0 + v - h
        if y < 0 or y >= H:
            continue
        for u in range(0, 2 * h + 1, sub):
            t = tmpl[v, u]
            if math.isnan(t):
                continue
            x = x0 + u - h
            if x < 0 or x >= W:
                continue
            if use_mask and mask[y, x] == 0:
                continue
            i = float(img[y, x])
            st += t
            stt += t * t
            si += i
            sii += i * i
            sti += t * i
            n += 1.0
    if n < 8.0:
        return -2.0
    ct = stt - st * st / n
    ci = sii - si * si / n
    if ct <= 0.0 or ci <= 0.0:
        return -2.0
    return (sti - st * si / n) / math.sqrt(ct * ci)


#: The coarse pass's best correlation may fall this far short of ``min_score`` (it samples
#: every third offset) and the start still gets the climb.
_COARSE_SLACK = 0.2


@njit(cache=True, inline="always")
def _ncc_at(img, mask, use_mask, tmpl, h, ix, iy, dx, dy, sub, memo, seen, stamp, off):
    """:func:`_ncc` at offset (dx, dy) from pixel (ix, iy), remembered for this start (``stamp``).

    The coarse grid, the climb's overlapping 3 x 3 neighbourhoods and the last
    one ask for many offsets more than once; each is computed once per start.
    """
    s = 0 if sub == 2 else 1
    a = dy + off
    b = dx + off
    if seen[s, a, b] == stamp:
        return memo[s, a, b]
    c = _ncc(img, mask, use_mask, tmpl, h, ix + dx, iy + dy, sub)
    memo[s, a, b] = c
    seen[s, a, b] = stamp
    return c


@njit(cache=True)
def _snap_kernel(img, mask, use_mask, tmpl, xy, reach, min_score, out, score):
    h = tmpl.shape[0] // 2
    k = int(math.ceil(reach))
    cs = np.empty((3, 3))
    # offsets reach k (coarse grid) plus the climb (4 + 3 steps) and its last neighbourhood
    off = k + 9
    memo = np.empty((2, 2 * off + 1, 2 * off + 1))
    seen = np.zeros((2, 2 * off + 1, 2 * off + 1), np.int64)
    for i in range(xy.shape[0]):
        stamp = i + 1
        x = xy[i, 0]
        y = xy[i, 1]
        out[i, 0] = x
        out[i, 1] = y
        ix = int(math.floor(x + 0.5))
        iy = int(math.floor(y + 0.5))
        # coarse: every third offset, every other template pixel
        best = -3.0
        bx = 0
        by = 0
        for dy in range(-k, k + 1, 3):
            for dx in range(-k, k + 1, 3):
                if (ix + dx - x) ** 2 + (iy + dy - y) ** 2 > reach * reach:
                    continue
                c = _ncc_at(img, mask, use_mask, tmpl, h, ix, iy, dx, dy, 2, memo, seen, stamp, off)
                if c > best:
                    best = c
                    bx = dx
                    by = dy
        if best < min_score - _COARSE_SLACK:
            score[i] = best  # no ball near: not worth the climb
            continue
        # climb to the best whole-pixel offset (every other template pixel), then the
        # 3 x 3 neighbourhood of it on the whole template
        for sub in (2, 1):
            for _ in range(4 if sub == 2 else 3):
                for a in range(3):
                    for b in range(3):
                        cs[a, b] = _ncc_at(img, mask, use_mask, tmpl, h, ix, iy, bx + b - 1, by + a - 1, sub, memo,
                                           seen, stamp, off)
                j = np.argmax(cs)
                a, b = j // 3, j % 3
                if a == 1 and b == 1:
                    break
                bx += b - 1
                by += a - 1
        for a in range(3):
            for b in range(3):
                cs[a, b] = _ncc_at(img, mask, use_mask, tmpl, h, ix, iy, bx + b - 1, by + a - 1, 1, memo, seen,
                                   stamp, off)
        best = cs[1, 1]
        score[i] = cs.max()
        if best < min_score:
            continue
        fx = 0.0
        fy = 0.0
        den = cs[1, 0] - 2.0 * best + cs[1, 2]
        if den < 0.0 and cs[1, 0] > -2.0 and cs[1, 2] > -2.0:
            fx = min(max(0.5 * (cs[1, 0] - cs[1, 2]) / den, -0.5), 0.5)
        den = cs[0, 1] - 2.0 * best + cs[2, 1]
        if den < 0.0 and cs[0, 1] > -2.0 and cs[2, 1] > -2.0:
            fy = min(max(0.5 * (cs[0, 1] - cs[2, 1]) / den, -0.5), 0.5)
        nx = ix + bx + fx
        ny = iy + by + fy
        if (nx - x) ** 2 + (ny - y) ** 2 <= (reach + 1.0) ** 2:
            out[i, 0] = nx
            out[i, 1] = ny


_NO_MASK = np.ones((1, 1), np.uint8)


def snap_starts(frame: np.ndarray, xy: np.ndarray, timg: np.ndarray, reach_px: float,
                mask: np.ndarray | None = None, min_score: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """Starts moved to the best match of the ball image within ``reach_px``.

    A coarse pass (every third offset, every other template pixel) finds the
    peak, a climb (every other pixel) the best whole-pixel offset near it, and
    a parabola through the correlations of the whole template there and at
    its neighbours the fraction.

    Parameters
    ----------
    frame : ndarray, shape (H, W), uint8, uint16 or float32
    xy : ndarray, shape (n, 2)
        Rough centres [px].
    timg : ndarray, shape (2 h + 1, 2 h + 1), float32
        :func:`template_image` (nan: not part of the template).
    reach_px : float
        Largest move [px] (the fine pass may add a pixel).
    mask : ndarray of uint8, shape (H, W), optional
        Pixels with ``mask == 0`` (outside the drum) are left out.
    min_score : float
        A start whose best normalised correlation is below this stays where it
        was.

    Returns
    -------
    xy_new : ndarray, shape (n, 2)
        Moved centres [px].
    score : ndarray, shape (n,)
        Best correlation (-1 .. 1; -2 where too few pixels were inside).
    """
    if not reach_px >= 0:
        raise ValueError(f"reach_px={reach_px!r}: need a distance >= 0 px")
    xy = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
    out = np.empty_like(xy)
    score = np.full(len(xy), -2.0)
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    use_mask = mask is not None
    m = np.ascontiguousarray(mask, dtype=np.uint8) if use_mask else _NO_MASK
    _snap_kernel(frame, m, use_mask, np.ascontiguousarray(timg, dtype=np.float64), xy, float(reach_px),
                 float(min_score), out, score)
    return out, score


__all__ = ["template_image", "snap_starts"]
