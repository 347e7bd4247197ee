"""Connected patches of a binary image with their bounding boxes and areas; discs painted out.

OpenCV's ``connectedComponentsWithStats`` spends most of its time on the
statistics (it also sums every patch's centroid); here the labels come from
the same block-based labelling (Grana's BBDT: the same labels in the same
order) and the boxes and areas from one compiled pass over them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: A painted disc reaches this far [px] beyond its radius: about as far as OpenCV's filled circle
#: (a polygon, filled to its edge) for the radii painted here (4-15 px).
DISC_REACH_PX = 0.35


@njit(cache=True, inline="always")
def _booking(n, w):
    """Empty books of labels ``0..n-1`` in an image ``w`` wide: left, top, right, bottom, area."""
    return (np.full(n, w, np.int64), np.full(n, -1, np.int64), np.full(n, -1, np.int64),
            np.full(n, -1, np.int64), np.zeros(n, np.int64))


@njit(cache=True, inline="always")
def _add_run(lo_x, lo_y, hi_x, hi_y, area, k, x, x1, y):
    """Book the run ``x..x1-1`` of row ``y`` to label ``k``'s box and area (rows come in order)."""
    area[k] += x1 - x
    if x < lo_x[k]:
        lo_x[k] = x
    if x1 - 1 > hi_x[k]:
        hi_x[k] = x1 - 1
    if lo_y[k] < 0:
        lo_y[k] = y
    hi_y[k] = y


@njit(cache=True)
def _stats_table(lo_x, lo_y, hi_x, hi_y, area):
    """OpenCV's stats rows ``(left, top, width, height, area)`` (int32) from the booked runs."""
    n = area.shape[0]
    stats = np.empty((n, 5), np.int32)
    for k in range(n):
        if area[k] == 0:
            # OpenCV's row of an empty label (only the background's can be: an image all foreground)
            stats[k, 0] = -1
            stats[k, 1] = 2147483647
            stats[k, 2] = 0
            stats[k, 3] = 0
        else:
            stats[k, 0] = lo_x[k]
            stats[k, 1] = lo_y[k]
            stats[k, 2] = hi_x[k] - lo_x[k] + 1
            stats[k, 3] = hi_y[k] - lo_y[k] + 1
        stats[k, 4] = area[k]
    return stats


@njit(cache=True)
def _box_stats(labels, n):
    """``(left, top, width, height, area)`` of labels ``0..n-1`` (int32, as OpenCV's stats).

    Each row is taken in runs of one label (the background's are long).
    """
    h, w = labels.shape
    lo_x, lo_y, hi_x, hi_y, area = _booking(n, w)
    for y in range(h):
        x = 0
        while x < w:
            k = labels[y, x]
            x1 = x + 1
            while x1 < w and labels[y, x1] == k:
                x1 += 1
            _add_run(lo_x, lo_y, hi_x, hi_y, area, k, x, x1, y)
            x = x1
    return _stats_table(lo_x, lo_y, hi_x, hi_y, area)


@njit(cache=True)
def _box_stats_words(labels, words, n):
    """:func:`_box_stats` reading the binary image as 64-bit words (``words``: its rows viewed as
    uint64, the width a multiple of 8) along the background's runs (label 0, where the image is
    0): a word of 0 is eight of its pixels at once."""
    h, w = labels.shape
    lo_x, lo_y, hi_x, hi_y, area = _booking(n, w)
    for y in range(h):
        lrow = labels[y]
        wrow = words[y]
        x = 0
        while x < w:
            k = lrow[x]
            x1 = x + 1
            if k == 0:
                while x1 < w and (x1 & 7) != 0 and lrow[x1] == 0:
                    x1 += 1
                while x1 + 8 <= w and (x1 & 7) == 0 and wrow[x1 >> 3] == 0:
                    x1 += 8
                while x1 < w and lrow[x1] == 0:
                    x1 += 1
            else:
                while x1 < w and lrow[x1] == k:
                    x1 += 1
            _add_run(lo_x, lo_y, hi_x, hi_y, area, k, x, x1, y)
            x = x1
    return _stats_table(lo_x, lo_y, hi_x, hi_y, area)


#: The last reduced copies of a mask (:func:`reduced_mask`): (mask, factor, how) -> copy.
_REDUCED = {}


def reduced_mask(mask, f, how="nearest"):
    """A mask reduced by the factor ``f``: every ``f``-th sample (``how="slice"``: ``mask[::f, ::f]``
    cut to ``shape // f``; ``"nearest"``: OpenCV's nearest-neighbour resize to that size).

    The tracker's mask is one array for the whole clip, reduced for every frame: the copy is
    kept for the last mask object seen (the same object is taken to hold the same samples)
    and returned again (read-only).
    """
    import cv2

    h, w = mask.shape[0] // f, mask.shape[1] // f
    key = (f, how)
    hit = _REDUCED.get(key)
    if hit is not None and hit[0] is mask:
        return hit[1]
    if how == "slice":
        out = np.ascontiguousarray(mask[::f, ::f][:h, :w])
    elif how == "nearest":
        out = cv2.resize(mask, (w, h), interpolation=cv2.INTER_NEAREST)
    else:
        raise ValueError(f"how={how!r}: 'slice' or 'nearest'")
    out.flags.writeable = False
    _REDUCED[key] = (mask, out)
    return out


def label_patches(binary):
    """8-connected patches of ``binary`` (uint8, 0 background).

    Returns
    -------
    (n, labels, stats)
        As the first three of OpenCV's ``connectedComponentsWithStatsWithAlgorithm(binary, 8,
        CV_32S, CCL_GRANA)``: the number of labels (the background 0 included), the labels
        (int32, shape of ``binary``) and ``stats`` (n, 5) int32: left, top, width, height, area
        [pixels of ``binary``].
    """
    import cv2

    if binary.dtype != np.uint8 or binary.ndim != 2:
        raise ValueError(f"binary: a 2-D uint8 image is needed, got dtype {binary.dtype} and shape {binary.shape}")
    n, labels = cv2.connectedComponentsWithAlgorithm(binary, 8, cv2.CV_32S, cv2.CCL_GRANA)
    if binary.shape[1] % 8 == 0 and binary.flags.c_contiguous:
        # (the background, label 0, is where the image is 0: most of it, eight pixels at a time)
        return n, labels, _box_stats_words(labels, binary.view(np.uint64), n)
    return n, labels, _box_stats(labels, n)


@njit(cache=True)
def _paint_discs(img, xy, rad, value):
    h, w = img.shape
    for j in range(xy.shape[0]):
        cx = xy[j, 0]
        cy = xy[j, 1]
        y_lo = max(0, int(math.ceil(cy - rad)))
        y_hi = min(h - 1, int(math.floor(cy + rad)))
        r2 = rad * rad
        for y in range(y_lo, y_hi + 1):
            dy2 = (y - cy) ** 2
            if dy2 > r2:
                continue
            half = math.sqrt(r2 - dy2)
            x_lo = max(0, int(math.ceil(cx - half)))
            x_hi = min(w - 1, int(math.floor(cx + half)))
            for x in range(x_lo, x_hi + 1):
                img[y, x] = value


def paint_discs(img, xy, r_px, value=0):
    """Set the pixels of ``img`` (2-D, in place) within ``r_px + DISC_REACH_PX`` of each centre.

    Parameters
    ----------
    img : ndarray, shape (H, W)
    xy : array_like, shape (n, 2)
        Centres [px of ``img``]; those off the image paint only what of them is on it.
    r_px : float
        Radius [px of ``img``], >= 0.
    value : scalar
        What the pixels are set to.
    """
    if not r_px >= 0:
        raise ValueError(f"r_px: {r_px!r}; a radius >= 0 is needed")
    pts = np.ascontiguousarray(np.asarray(xy, np.float64).reshape(-1, 2))
    _paint_discs(img, pts, float(r_px) + DISC_REACH_PX, img.dtype.type(value))


__all__ = ["label_patches", "paint_discs", "reduced_mask", "DISC_REACH_PX"]
