"""One image row's share of a ring (annulus) around a ball: which columns to scan.

The ring scans of the chamber tracker (the band fits, the shadow side, the highlight's ring
statistics) visit, row by row, the run of the outer disc less the run that lies inside the
inner circle for sure; the exact distance test of each visited pixel still decides. Visiting
the pixels in the same order as a scan of the whole square keeps every sum the same.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def row_runs(cx, dy, ro2, ri2, w, pad):
    """Columns of the row ``dy`` px below the centre ``cx`` to scan for the ring ``ri2 <= d^2 <= ro2``.

    Parameters
    ----------
    cx : float
        Centre column [px].
    dy : float
        The row's offset from the centre row [px].
    ro2, ri2 : float
        Squared outer and inner radii [px^2].
    w : int
        Image width [px].
    pad : int
        Columns added on each side of the outer disc's run (1 where the caller's own distance
        test is the only bound).

    Returns
    -------
    x_lo, x_hi : int
        The outer disc's run, ``pad`` wider each side, clipped to the image.
    in_lo, in_hi : int
        The run surely inside the inner circle (``|dx| < sqrt(ri2 - dy^2) - 1``), to be skipped;
        ``in_lo = x_hi + 1, in_hi = x_hi`` (nothing to skip) where there is none.
    """
    half = math.sqrt(max(ro2 - dy * dy, 0.0))
    x_lo = max(0, int(math.ceil(cx - half)) - pad)
    x_hi = min(w - 1, int(math.floor(cx + half)) + pad)
    in_lo = x_hi + 1
    in_hi = x_hi
    if dy * dy < ri2:
        half_in = math.sqrt(ri2 - dy * dy)
        a = int(math.floor(cx - half_in)) + 2
        b = int(math.ceil(cx + half_in)) - 2
        if a <= b:
            in_lo = a
            in_hi = b
    return x_lo, x_hi, in_lo, in_hi


@njit(cache=True, inline="always")
def segment(seg, x_lo, x_hi, in_lo, in_hi):
    """Columns ``lo <= x < hi`` of part ``seg`` of a row's scan (:func:`row_runs`): 0 left of the
    inner run, 1 right of it; together the outer run less the inner one, in column order."""
    if seg == 0:
        return x_lo, min(in_lo, x_hi + 1)
    return max(x_lo, in_hi + 1), x_hi + 1
