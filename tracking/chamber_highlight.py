"""Chamber mode: the specular highlight that tells a front-lit ball from its shadow.

A front-lit steel ball mirrors the light near the camera in a bright spot near
its centre; the ball's shadow on the far wall is a disc of the same size and
darkness, with a sharp edge but nothing inside.  The fitted band of
:mod:`tracking.chamber_fit` leaves the middle of the disc out (the highlight is
what its model does not describe), so both fit alike; the middle tells them
apart.  The *signature* of a fit is the brightest sample within ``inner_frac``
radii of its centre less the median of the ring from there to ``ring_frac``
radii.  A backlit ball has no highlight (its signature is that of the noise,
and so is every fit's), so the test is used only where the typical ball has a
highlight (see :class:`tracking.chamber.ChamberTracker`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _ring_run(img, y, x0, x1, scale, ring, hist, use_hist, n):
    """Take the ring pixels ``x0..x1-1`` of row ``y`` (into ``hist`` or ``ring`` after its ``n``
    samples, as :func:`_brightest` keeps them); returns the new count (past ``ring``'s size only
    counted)."""
    cap = ring.shape[0]
    for x in range(x0, x1):
        if n < cap:
            if use_hist:
                hist[int(img[y, x])] += 1
            else:
                ring[n] = img[y, x] * scale
            n += 1
    return n


@njit(cache=True, inline="always")
def _brightest(img, scale, cx, cy, ri2, ro, ring, hist):
    """Brightest sample within ``sqrt(ri2)`` of (cx, cy), its pixel, and the ring out to ``ro``.

    Returns ``(best, bx, by, n)``: the ring's ``n`` samples are left in ``ring[:n]``,
    or, with a ``hist`` of 256 bins (uint8 frames), counted by grey level in it
    instead (see :func:`_hist_select`); ``best`` is -inf where no sample of the
    middle lies in the frame.

    Each row's pixels within ``ro`` (the exact test ``dx^2 + dy^2 < ro^2``) are a
    run, and so are those of the middle (``< ri2``) inside it: both runs are
    found from their ends (the distance grows with ``|dx|``), then the ring's
    pixels left of the middle, the middle's and the ring's right of it are read
    in column order without a test each.
    """
    h, w = img.shape
    ro2 = ro * ro
    use_hist = hist.shape[0] == 256
    best = -np.inf
    bx = 0
    by = 0
    n = 0
    for y in range(max(0, int(math.ceil(cy - ro))), min(h - 1, int(math.floor(cy + ro))) + 1):
        dy = y - cy
        dy2 = dy * dy
        # the columns scanned: the disc's run by the square root, a pixel wider each side ...
        half = math.sqrt(max(ro2 - dy2, 0.0))
        x_lo = max(0, int(math.ceil(cx - half)) - 1)
        x_hi = min(w - 1, int(math.floor(cx + half)) + 1)
        # ... less those the exact test refuses at either end
        while x_lo <= x_hi and not ((x_lo - cx) * (x_lo - cx) + dy2 < ro2):
            x_lo += 1
        while x_hi >= x_lo and not ((x_hi - cx) * (x_hi - cx) + dy2 < ro2):
            x_hi -= 1
        if x_hi < x_lo:
            continue
        # the middle's run within it (i_lo > i_hi: none)
        i_lo = x_hi + 1
        i_hi = x_hi
        if dy2 < ri2:
            half_in = math.sqrt(ri2 - dy2)
            a = min(max(x_lo, int(math.ceil(cx - half_in))), x_hi)
            b = max(min(x_hi, int(math.floor(cx + half_in))), x_lo)
            while a > x_lo and (a - 1 - cx) * (a - 1 - cx) + dy2 < ri2:
                a -= 1
            while a <= x_hi and not ((a - cx) * (a - cx) + dy2 < ri2):
                a += 1
            while b < x_hi and (b + 1 - cx) * (b + 1 - cx) + dy2 < ri2:
                b += 1
            while b >= a and not ((b - cx) * (b - cx) + dy2 < ri2):
                b -= 1
            if a <= b:
                i_lo = a
                i_hi = b
        n = _ring_run(img, y, x_lo, min(i_lo, x_hi + 1), scale, ring, hist, use_hist, n)
        for x in range(i_lo, i_hi + 1):
            v = img[y, x] * scale
            if v > best:
                best = v
                bx = x
                by = y
        n = _ring_run(img, y, max(i_hi + 1, x_lo), x_hi + 1, scale, ring, hist, use_hist, n)
    return best, bx, by, n


@njit(cache=True, inline="always")
def _hist_select(hist, k):
    """The grey levels of rank ``k`` and ``k + 1`` (0-based, ascending) of the samples counted in ``hist``."""
    c = 0
    lo = -1
    for level in range(hist.shape[0]):
        c += hist[level]
        if lo < 0 and c > k:
            lo = level
        if c > k + 1:
            return lo, level
    return lo, lo


@njit(cache=True, inline="always")
def _hist_clear(hist):
    for level in range(hist.shape[0]):
        hist[level] = 0


@njit(cache=True, inline="always")
def _ring_median(ring, hist, n, scale):
    """``np.median`` of the ring's ``n`` samples (from ``hist`` where it is used; then cleared).

    Counting by grey level spares the copy and partial sort of ``np.median``;
    the value is the same (the middle sample, or the mean of the middle two).
    """
    if hist.shape[0] != 256:
        return np.median(ring[:n])
    half = n >> 1
    if n & 1 == 0:
        a, b = _hist_select(hist, half - 1)
        m = (a * scale + b * scale) / 2
    else:
        a, _ = _hist_select(hist, half)
        m = a * scale
    _hist_clear(hist)
    return m


def _ring_hist(frame):
    """The grey-level histogram the kernels count ring samples in (uint8 frames), else an empty one."""
    return np.zeros(256 if frame.dtype == np.uint8 else 0, np.int64)


@njit(cache=True)
def _signature_kernel(img, scale, xy, r, inner_frac, ring_frac, out, ring, hist):
    ri2 = (inner_frac * r) ** 2
    ro = ring_frac * r
    for i in range(xy.shape[0]):
        best, _, _, n = _brightest(img, scale, xy[i, 0], xy[i, 1], ri2, ro, ring, hist)
        if n == 0 or best == -np.inf:
            out[i] = np.nan
            _hist_clear(hist)
        else:
            out[i] = best - _ring_median(ring, hist, n, scale)


@njit(cache=True, inline="always")
def _spot_centroid(img, scale, bx, by, reach, half, out, i):
    """``out[i]``: centroid of the scaled samples above ``half`` (weights: their excess) in the
    square of half width ``reach`` around pixel (bx, by); left as it is if there is none."""
    h, w = img.shape
    sw = 0.0
    sx = 0.0
    sy = 0.0
    for y in range(max(0, by - reach), min(h - 1, by + reach) + 1):
        for x in range(max(0, bx - reach), min(w - 1, bx + reach) + 1):
            q = img[y, x] * scale - half
            if q > 0.0:
                sw += q
                sx += q * x
                sy += q * y
    if sw > 0.0:
        out[i, 0] = sx / sw
        out[i, 1] = sy / sw


@njit(cache=True)
def _both_kernel(img, scale, xy, r, inner_frac, ring_frac, reach, sig, cen, ring, hist):
    """Per disc, from one scan: ``sig`` as :func:`_signature_kernel` gives it, and ``cen`` the centroid of the
    spot above half-way from the ring's median to the brightest sample (:func:`_spot_centroid`)."""
    ri2 = (inner_frac * r) ** 2
    ro = ring_frac * r
    for i in range(xy.shape[0]):
        cen[i, 0] = np.nan
        cen[i, 1] = np.nan
        best, bx, by, n = _brightest(img, scale, xy[i, 0], xy[i, 1], ri2, ro, ring, hist)
        if n == 0 or best == -np.inf:
            sig[i] = np.nan
            _hist_clear(hist)
            continue
        med = _ring_median(ring, hist, n, scale)
        sig[i] = best - med
        half = 0.5 * (best + med)
        _spot_centroid(img, scale, bx, by, reach, half, cen, i)


def disc_args(frame, xy, r_px, inner_frac, ring_frac, inner_may_be_zero=False):
    """The checked arguments of the per-ball disc and ring statistics of this module and of
    :mod:`tracking.chamber_front`: ``frame`` as uint8, uint16 or float32, ``xy`` as a contiguous
    (n, 2) float64 array; a ValueError naming the value for a ring that is not ``0 < inner_frac <
    ring_frac`` (``0 <=`` with ``inner_may_be_zero``) or a radius that is not positive."""
    lo_ok = inner_frac >= 0.0 if inner_may_be_zero else inner_frac > 0.0
    if not (lo_ok and inner_frac < ring_frac):
        need = "0 <= inner_frac < ring_frac" if inner_may_be_zero else "0 < inner_frac < ring_frac"
        raise ValueError(f"inner_frac={inner_frac!r}, ring_frac={ring_frac!r}: need {need}")
    if not r_px > 0:
        raise ValueError(f"r_px={r_px!r}: need a radius > 0 px")
    xy = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    return frame, xy


def highlight_signature_centroid(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0,
                                 inner_frac: float = 0.45, ring_frac: float = 0.75, reach_px: int = 2):
    """:func:`highlight_signature` and :func:`highlight_centroid` (same arguments) from one scan.

    Returns
    -------
    signature : ndarray, shape (n,)
    centroid : ndarray, shape (n, 2)
        The same values as the two functions give.
    """
    frame, xy = disc_args(frame, xy, r_px, inner_frac, ring_frac)
    sig = np.empty(len(xy))
    cen = np.empty_like(xy)
    ring = np.empty(int(4 * (ring_frac * r_px + 2) ** 2) + 16)
    _both_kernel(frame, float(scale), xy, float(r_px), float(inner_frac), float(ring_frac), int(reach_px), sig, cen,
                 ring, _ring_hist(frame))
    return sig, cen


def highlight_centroid(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0,
                       inner_frac: float = 0.45, ring_frac: float = 0.75, reach_px: int = 2) -> np.ndarray:
    """Where the highlight is: the centroid of the brightest spot near each centre.

    The brightest sample within ``inner_frac * r_px`` of the start and its
    neighbours within ``reach_px`` (a square), weighted by how far they are
    above half-way from the ring's median (as :func:`highlight_signature`) to
    that sample.  With one light and an orthographic view the highlight sits
    at the same offset from every ball's centre, whatever lies beside the ball
    (its shadow, a neighbour): consistent centres to learn the ball's image
    from (:mod:`tracking.chamber_learn`).

    Returns
    -------
    ndarray, shape (n, 2)
        Centroids [px] (nan where the disc is outside the frame).
    """
    frame, xy = disc_args(frame, xy, r_px, inner_frac, ring_frac)
    out = np.empty_like(xy)
    ring = np.empty(int(4 * (ring_frac * r_px + 2) ** 2) + 16)
    _both_kernel(frame, float(scale), xy, float(r_px), float(inner_frac), float(ring_frac), int(reach_px),
                 np.empty(len(xy)), out, ring, _ring_hist(frame))
    return out


@njit(cache=True)
def _spot_area_kernel(img, scale, xy, r, inner_frac, ring_frac, out, ring, hist):
    """Per disc: how many samples within ``ring_frac * r`` of the centre lie above half-way from the
    ring's median to the brightest sample of the middle (the spot of :func:`_both_kernel`); nan: none."""
    h, w = img.shape
    ri2 = (inner_frac * r) ** 2
    ro = ring_frac * r
    ro2 = ro * ro
    for i in range(xy.shape[0]):
        cx, cy = xy[i, 0], xy[i, 1]
        best, _, _, n = _brightest(img, scale, cx, cy, ri2, ro, ring, hist)
        if n == 0 or best == -np.inf:
            out[i] = np.nan
            _hist_clear(hist)
            continue
        half = 0.5 * (best + _ring_median(ring, hist, n, scale))
        k = 0
        for y in range(max(0, int(math.ceil(cy - ro))), min(h - 1, int(math.floor(cy + ro))) + 1):
            for x in range(max(0, int(math.ceil(cx - ro))), min(w - 1, int(math.floor(cx + ro))) + 1):
                if (x - cx) * (x - cx) + (y - cy) * (y - cy) < ro2 and img[y, x] * scale > half:
                    k += 1
        out[i] = k


def spot_areas(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0,
               inner_frac: float = 0.45, ring_frac: float = 0.75) -> np.ndarray:
    """Per ball, the samples of its highlight's spot (as :func:`spot_radius` counts them; nan: none)."""
    return _per_ball(_spot_area_kernel, frame, xy, r_px, scale, inner_frac, ring_frac)


def spot_radius(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0,
                inner_frac: float = 0.45, ring_frac: float = 0.75) -> float:
    """How large the balls' highlight is: the radius [px] of a disc of its median area.

    Per ball, the samples within ``ring_frac * r_px`` of its centre above half-way
    from the ring's median to the brightest sample of the middle (the spot whose
    centroid :func:`highlight_centroid` takes) are counted; the median count over
    the balls is the area ``A``, and ``sqrt(A / pi)`` is returned (nan: no ball
    in the frame).  A pin-point highlight gives 1-2 px; a broad or clipped one
    (a plateau of equal samples, any of which may be the brightest) more.

    Parameters
    ----------
    frame : ndarray, shape (H, W), uint8, uint16 or float32
    xy : ndarray, shape (n, 2)
        Centres [px] of balls that show their highlight whole.
    r_px : float
        Ball radius [px].
    scale, inner_frac, ring_frac :
        As for :func:`highlight_signature`.
    """
    area = spot_areas(frame, xy, r_px, scale=scale, inner_frac=inner_frac, ring_frac=ring_frac)
    area = area[np.isfinite(area)]
    return float(np.sqrt(np.median(area) / math.pi)) if len(area) else float("nan")


def highlight_signature(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0,
                        inner_frac: float = 0.45, ring_frac: float = 0.75) -> np.ndarray:
    """Brightest sample near each centre less the median of the ring around it.

    Parameters
    ----------
    frame : ndarray, shape (H, W), uint8, uint16 or float32
    xy : ndarray, shape (n, 2)
        Ball centres [px].
    r_px : float
        Ball radius [px].
    scale : float
        Multiplies sample values.
    inner_frac, ring_frac : float
        The middle reaches ``inner_frac * r_px``, the ring from there to
        ``ring_frac * r_px`` (0 < inner_frac < ring_frac).

    Returns
    -------
    ndarray, shape (n,)
        Signature in scaled sample units (nan where the disc is outside the frame).
    """
    return _per_ball(_signature_kernel, frame, xy, r_px, scale, inner_frac, ring_frac)


def _per_ball(kernel, frame, xy, r_px, scale, inner_frac, ring_frac):
    """One value per ball from ``kernel`` (the signature's or the spot area's), shape (n,)."""
    frame, xy = disc_args(frame, xy, r_px, inner_frac, ring_frac)
    out = np.empty(len(xy))
    ring = np.empty(int(4 * (ring_frac * r_px + 2) ** 2) + 16)
    kernel(frame, float(scale), xy, float(r_px), float(inner_frac), float(ring_frac), out, ring, _ring_hist(frame))
    return out


__all__ = ["highlight_signature", "highlight_centroid", "highlight_signature_centroid", "spot_radius"]
