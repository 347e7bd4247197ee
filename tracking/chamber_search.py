"""Chamber mode: find balls that no track explains, by gradient votes for circle centres.

Only the part of the frame no fitted ball claims is searched, on a copy
reduced by ``f`` (default 2).  Every pixel there with a strong intensity
gradient votes for the two points one ball radius away along its gradient
direction (either polarity: a shaded ball's rim is darker than the background
on one side and brighter on the other).  A ball's rim puts its votes on its
centre; straight edges (blades) and large circles (hub, drum rim) spread
theirs.  Peaks of the smoothed votes with at least ``min_votes_frac`` of a
full rim's votes are the candidates, strongest first.

This is the circle Hough transform for one known radius, restricted to the
unclaimed pixels: a fraction of the cost of a full-frame circle search when
most balls are already tracked.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .chamber_fit import claim_map, claim_map_radii


@njit(cache=True)
def _votes(small, cnt, r_s, thr, acc):
    """Gradient votes of the pixels of ``small`` where ``cnt`` is 0 (no ball claims them); into ``acc``."""
    h, w = small.shape
    thr2 = thr * thr
    # integer frames: the test below on the whole-level differences first (the same test:
    # (d / 2)^2 is exact, and scaling both sides by 4 keeps their order)
    thr2_4 = 4.0 * thr2
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            if cnt[y, x] != 0:
                continue
            dx = int(small[y, x + 1]) - int(small[y, x - 1])
            dy = int(small[y + 1, x]) - int(small[y - 1, x])
            if float(dx * dx + dy * dy) < thr2_4:
                continue
            gx = 0.5 * (float(small[y, x + 1]) - float(small[y, x - 1]))
            gy = 0.5 * (float(small[y + 1, x]) - float(small[y - 1, x]))
            m2 = gx * gx + gy * gy
            if m2 < thr2:
                continue
            m = math.sqrt(m2)
            ux = gx / m * r_s
            uy = gy / m * r_s
            for sgn in (-1.0, 1.0):
                vx = x + sgn * ux
                vy = y + sgn * uy
                ix = int(math.floor(vx))
                iy = int(math.floor(vy))
                if ix < 0 or iy < 0 or ix >= w - 1 or iy >= h - 1:
                    continue
                ax = vx - ix
                ay = vy - iy
                acc[iy, ix] += (1.0 - ax) * (1.0 - ay)
                acc[iy, ix + 1] += ax * (1.0 - ay)
                acc[iy + 1, ix] += (1.0 - ax) * ay
                acc[iy + 1, ix + 1] += ax * ay


@njit(cache=True)
def _peaks(acc, min_votes, min_sep, out):
    """Local maxima of ``acc`` (3 x 3 box sums) above ``min_votes``, at least ``min_sep`` apart.

    Writes ``x, y, votes`` rows (reduced pixels, sub-pixel by the centroid of
    the 3 x 3 neighbourhood) into ``out``, strongest first; returns how many.
    """
    h, w = acc.shape
    box = np.zeros((h, w))
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            box[y, x] = _box_exact(acc, y, x)
    cap = out.shape[0]
    cand = np.empty((cap * 4, 3))
    nc = 0
    for y in range(2, h - 2):
        for x in range(2, w - 2):
            v = box[y, x]
            if v < min_votes:
                continue
            is_max = True
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    if (dy != 0 or dx != 0) and box[y + dy, x + dx] > v:
                        is_max = False
            if not is_max or nc >= cand.shape[0]:
                continue
            _add_peak(acc, y, x, v, cand, nc)
            nc += 1
    return _strongest_apart(cand, nc, min_sep, out)


@njit(cache=True, inline="always")
def _add_peak(acc, y, x, v, cand, nc):
    """Row ``nc`` of ``cand``: the peak at (y, x) of box sum ``v``, placed at the centroid of its 3 x 3 votes."""
    sx = 0.0
    sy = 0.0
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            a = acc[y + dy, x + dx]
            sx += a * dx
            sy += a * dy
    cand[nc, 0] = x + sx / max(v, 1e-12)
    cand[nc, 1] = y + sy / max(v, 1e-12)
    cand[nc, 2] = v


@njit(cache=True)
def _strongest_apart(cand, nc, min_sep, out):
    """The rows of ``cand[:nc]`` strongest first, each at least ``min_sep`` from the stronger kept; into ``out``."""
    cap = out.shape[0]
    order = np.argsort(-cand[:nc, 2])
    n = 0
    s2 = min_sep * min_sep
    for q in range(nc):
        k = order[q]
        clash = False
        for j in range(n):
            dx = out[j, 0] - cand[k, 0]
            dy = out[j, 1] - cand[k, 1]
            if dx * dx + dy * dy < s2:
                clash = True
                break
        if clash:
            continue
        if n < cap:
            out[n, 0] = cand[k, 0]
            out[n, 1] = cand[k, 1]
            out[n, 2] = cand[k, 2]
            n += 1
    return n


#: Relative margin of the row-sum bound of :func:`_peaks_bounded`: box sums of nine
#: non-negative votes in two orders differ by far less (about 2e-15 relative).
_BOUND_MARGIN = 1e-12


@njit(cache=True, inline="always")
def _box_exact(acc, y, x):
    """The 3 x 3 sum of ``acc`` around (y, x), added in :func:`_peaks`'s order."""
    s = 0.0
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            s += acc[y + dy, x + dx]
    return s


@njit(cache=True)
def _peaks_bounded(acc, min_votes, min_sep, out):
    """:func:`_peaks`, same output, with the box sums bounded by column sums first.

    The votes are non-negative, so a 3 x 3 sum taken as three column sums
    differs from the one :func:`_peaks` adds pixel by pixel by a few rounding
    units only: a pixel whose bound is clearly below ``min_votes`` is settled
    without its exact sum, which is added (and its neighbours') only for the
    few pixels the bound cannot decide.
    """
    h, w = acc.shape
    col = np.zeros(w)
    thr = min_votes * (1.0 - _BOUND_MARGIN)
    cap = out.shape[0]
    cand = np.empty((cap * 4, 3))
    nc = 0
    for y in range(2, h - 2):
        for x in range(1, w - 1):
            col[x] = acc[y - 1, x] + acc[y, x] + acc[y + 1, x]
        for x in range(2, w - 2):
            if col[x - 1] + col[x] + col[x + 1] < thr:
                continue
            v = _box_exact(acc, y, x)
            if v < min_votes:
                continue
            is_max = True
            for dy in range(-1, 2):
                for dx in range(-1, 2):
                    if (dy != 0 or dx != 0) and _box_exact(acc, y + dy, x + dx) > v:
                        is_max = False
            if not is_max or nc >= cand.shape[0]:
                continue
            _add_peak(acc, y, x, v, cand, nc)
            nc += 1
    return _strongest_apart(cand, nc, min_sep, out)


_MASK_CACHE: list = [None, None, None]  # (mask, size, reduced mask) of the last call
_BUF: dict = {}  # the last call's arrays by size, used again (a fresh array costs its pages' first touch)


def _buffer(name: str, shape: tuple, dtype) -> np.ndarray:
    """A scratch array kept between calls (contents undefined)."""
    a = _BUF.get(name)
    if a is None or a.shape != shape:
        a = _BUF[name] = np.empty(shape, dtype)
    return a


def _reduced_mask(mask: np.ndarray, ws: int, hs: int) -> np.ndarray:
    """``mask`` reduced to ``ws x hs`` (nearest); the drum's mask is the same every frame, so
    the last one is kept (the array itself, so it cannot be mistaken for a new one)."""
    import cv2

    if _MASK_CACHE[0] is mask and _MASK_CACHE[1] == (ws, hs):
        return _MASK_CACHE[2]
    small = cv2.resize(mask, (ws, hs), interpolation=cv2.INTER_NEAREST)
    _MASK_CACHE[:] = [mask, (ws, hs), small]
    return small


def search_unclaimed(frame8: np.ndarray, r_px: float, claims: np.ndarray, *, mask: np.ndarray | None = None,
                     claim_margin_px: float = 3.0, factor: int = 2, grad_thr: float = 6.0,
                     min_votes_frac: float = 0.35, max_found: int = 64,
                     claims_r: np.ndarray | None = None) -> np.ndarray:
    """Centres of balls of radius ``r_px`` outside the discs of the ``claims``.

    Parameters
    ----------
    frame8 : ndarray, shape (H, W), uint8
    r_px : float
        Ball radius [px].
    claims : ndarray, shape (m, 2)
        Centres [px] of the balls already found; their discs of radius
        ``r_px + claim_margin_px`` are not searched.
    mask : ndarray of uint8, shape (H, W), optional
        Only pixels with ``mask != 0`` vote (the drum interior).
    factor : int
        Reduction of the searched copy.
    grad_thr : float
        Smallest gradient magnitude that votes [grey levels per reduced pixel].
    min_votes_frac : float
        A peak needs this fraction of a full rim's votes.
    max_found : int
        At most this many candidates (the strongest).
    claims_r : ndarray, shape (m,), optional
        Each claim's own ball radius [px] (balls of different radii); default ``r_px``.

    Returns
    -------
    ndarray, shape (n, 3)
        ``x_px, y_px, votes`` in full-size pixels (design.md convention),
        strongest first.
    """
    import cv2

    f = max(1, int(factor))
    h, w = frame8.shape
    hs, ws = h // f, w // f
    small = cv2.resize(frame8, (ws, hs), dst=_buffer("small", (hs, ws), np.uint8),
                       interpolation=cv2.INTER_AREA) if f > 1 else frame8
    if mask is not None:
        msmall = _reduced_mask(mask, ws, hs) if f > 1 else mask
        use_mask = True
    else:
        msmall = np.ones((1, 1), np.uint8)
        use_mask = False
    # claims in reduced pixels: a full-size centre X is at (X + 0.5) / f - 0.5 there
    cl = (np.asarray(claims, dtype=np.float64).reshape(-1, 2) + 0.5) / f - 0.5
    cnt = _buffer("cnt", (hs, ws), np.uint8)
    if claims_r is None:
        claim_map(hs, ws, np.ascontiguousarray(cl), float(r_px + claim_margin_px) / f, msmall, use_mask, cnt)
    else:
        rc = (np.asarray(claims_r, np.float64).reshape(-1) + claim_margin_px) / f
        claim_map_radii(hs, ws, np.ascontiguousarray(cl), np.ascontiguousarray(rc), msmall, use_mask, cnt)
    acc = _buffer("acc", (hs, ws), np.float64)
    acc.fill(0.0)
    r_s = r_px / f
    _votes(small, cnt, float(r_s), float(grad_thr), acc)
    out = np.empty((int(max_found), 3))
    n = _peaks_bounded(acc, float(min_votes_frac * 2.0 * math.pi * r_s), float(r_s), out)
    res = out[:n].copy()
    res[:, 0] = (res[:, 0] + 0.5) * f - 0.5
    res[:, 1] = (res[:, 1] + 0.5) * f - 0.5
    return res


__all__ = ["search_unclaimed"]
