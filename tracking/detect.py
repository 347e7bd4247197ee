"""Cheap candidate detection: where in a frame might balls be?

A candidate is a rough centre and radius, good enough to start the sub-pixel
fit of :mod:`tracking.refine` (within about a third of a radius).  The
detector works on a reduced copy of the frame (``downscale``) so it costs a
fraction of a millisecond even on large frames:

1. background: a median over a coarse grid (a ball covers a minority of each
   median's support), interpolated back, so uneven light and vignetting drop
   out;
2. contrast ``|frame - background|`` against the noise, estimated from the
   median absolute deviation of the contrast itself;
3. threshold, a small closing (so a highlight or a dark rim does not split a
   ball), connected components; blobs of the wrong size or shape are dropped.

Both polarities are found at once: dark silhouettes on a backlight and
shaded, partly bright, partly dark front-lit balls.  Touching balls (chamber
mode) are split by :func:`split_blob` with the distance transform.

:func:`find_plate_line` finds the edge of the plate a drop test bounces on:
the strongest straight, nearly horizontal intensity step across the frame.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def to_uint8(frame: np.ndarray, bit_depth: int) -> np.ndarray:
    """A uint8 view of the data for the cheap stages (drops the low bits of 16-bit data).

    A 2-d uint16 frame goes through one compiled pass (:func:`_shift_to_uint8`:
    0.5 ms for 800x800 against 4 ms for the numpy expression's three passes and
    two temporaries); other arrays through :func:`_to_uint8_plain`.  The same
    values either way.
    """
    if frame.dtype == np.uint8:
        return frame
    shift = max(bit_depth - 8, 0)
    if frame.dtype == np.uint16 and frame.ndim == 2:
        out = np.empty(frame.shape, np.uint8)
        _shift_to_uint8(frame, shift, out)
        return out
    return _to_uint8_plain(frame, bit_depth)


def _to_uint8_plain(frame: np.ndarray, bit_depth: int) -> np.ndarray:
    """:func:`to_uint8` in numpy (the reference of the compiled pass)."""
    shift = max(bit_depth - 8, 0)
    return np.minimum(frame >> shift, 255).astype(np.uint8)


@njit(cache=True)
def _shift_to_uint8(frame, shift, out):
    """``out = min(frame >> shift, 255)`` of a 2-d uint16 ``frame`` into uint8 ``out``, row by row."""
    h, w = frame.shape
    for y in range(h):
        src = frame[y]
        dst = out[y]
        for x in range(w):
            v = src[x] >> shift
            dst[x] = v if v < 255 else 255


def background(small: np.ndarray, cell_px: int = 8, median_k: int = 7) -> np.ndarray:
    """Smooth background estimate of a uint8 image.

    The image is reduced by ``cell_px`` (area average), median filtered with a
    ``median_k`` square and enlarged again; objects narrower than about
    ``cell_px * median_k / 2`` pixels disappear from it.

    Returns
    -------
    ndarray, same shape as ``small``, uint8
    """
    import cv2

    h, w = small.shape
    ch, cw = max(1, h // cell_px), max(1, w // cell_px)
    coarse = cv2.resize(small, (cw, ch), interpolation=cv2.INTER_AREA)
    k = min(median_k, 2 * (min(ch, cw) // 2) - 1)
    if k >= 3:
        coarse = cv2.medianBlur(coarse, k)
    return cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)


def _grouped_median_abs(counts: np.ndarray, centre: float) -> float:
    """Median of ``|X - centre|`` for integer data spread evenly over its unit bins.

    ``counts[k]`` samples have the value ``k``; each stands for a value uniformly spread
    over ``[k - 0.5, k + 0.5]``, so the result is continuous in the data (the plain
    median of integers jumps by whole levels).  The share of samples within ``t`` of
    ``centre`` is piecewise linear in ``t``, with breaks where ``centre +- t`` meets a bin
    edge: it is evaluated at those breaks and solved on the segment that holds one half.
    """
    edges = np.arange(counts.size + 1, dtype=np.float64) - 0.5
    cdf = np.concatenate(([0.0], np.cumsum(counts)))  # grouped CDF at the edges, linear between
    half = 0.5 * cdf[-1]
    t = np.concatenate(([0.0], np.sort(np.abs(edges - centre))))
    share = np.interp(centre + t, edges, cdf) - np.interp(centre - t, edges, cdf)
    i = max(1, int(np.searchsorted(share, half)))
    return float(t[i - 1] + (half - share[i - 1]) * (t[i] - t[i - 1]) / (share[i] - share[i - 1]))


def _grouped_median(counts: np.ndarray) -> float:
    """Median of integer data (``counts[k]`` samples of value ``k``) spread over unit bins."""
    c = np.cumsum(counts)
    half = 0.5 * c[-1]
    j = int(np.searchsorted(c, half))  # first bin whose cumulative count reaches half
    below = c[j - 1] if j > 0 else 0
    return float(j - 0.5 + (half - below) / counts[j])


def noise_sigma(diff: np.ndarray) -> float:
    """Robust standard deviation (1.4826 * median absolute deviation) of an int image.

    Both medians are those of grouped data (each integer level spread over its unit
    bin), so the estimate moves continuously with the noise: the median of integer
    levels jumps between 1 and 2 (and the estimate between 1.48 and 2.97) for noise
    of 1-2 levels, halving or doubling any threshold set from it.

    Parameters
    ----------
    diff : ndarray of uint8 or uint16, shape (H, W)
        Image, sampled every 4th row and column.

    Returns
    -------
    float
        In the image's levels.
    """
    sub = diff[::4, ::4].ravel()
    if sub.size == 0:
        return 0.0
    counts = np.bincount(sub).astype(np.float64)
    return float(1.4826 * _grouped_median_abs(counts, _grouped_median(counts)))


def find_candidates(frame: np.ndarray, *, bit_depth: int = 8, r_min_px: float = 3.0,
                    r_max_px: float = 80.0, downscale: int = 2, threshold_sigma: float = 6.0,
                    min_contrast: float = 0.03, mask: np.ndarray | None = None,
                    bg: np.ndarray | None = None, split: bool = False,
                    r_hint_px: float | None = None) -> np.ndarray:
    """Find ball candidates in one frame.

    Parameters
    ----------
    frame : ndarray, shape (H, W), uint8 or uint16
    bit_depth : int
        Significant bits of the samples.
    r_min_px, r_max_px : float
        Radii accepted [px] (full-resolution pixels).
    downscale : int
        Work on a copy reduced by this factor (1 = full resolution).
    threshold_sigma : float
        Contrast threshold in units of the noise.
    min_contrast : float
        Lowest contrast accepted, as a fraction of full scale (guards clean
        renders whose noise estimate is 0).
    mask : ndarray of uint8, shape (H, W), optional
        Only pixels with ``mask != 0`` are searched.
    bg : ndarray or float, optional
        Background at the reduced size (see :func:`background`) or one level
        for the whole (small) frame, in uint8 units; estimated if not given.
    split : bool
        Split blobs larger than one ball into several (touching balls).
    r_hint_px : float, optional
        Expected radius [px], used when splitting.

    Returns
    -------
    ndarray, shape (n, 4)
        ``x_px, y_px, r_px, contrast`` per candidate (full-resolution pixel
        convention of design.md; contrast as a fraction of full scale).
    """
    import cv2

    f = max(1, int(downscale))
    img8 = to_uint8(frame, bit_depth)
    h, w = img8.shape
    small = cv2.resize(img8, (w // f, h // f), interpolation=cv2.INTER_AREA) if f > 1 else img8
    if bg is None:
        bg = background(small)
    elif np.isscalar(bg):
        bg = np.full_like(small, int(np.clip(round(float(bg)), 0, 255)))
    diff = cv2.absdiff(small, bg)
    if mask is not None:
        msmall = cv2.resize(mask, (small.shape[1], small.shape[0]), interpolation=cv2.INTER_NEAREST) \
            if f > 1 else mask
        diff[msmall == 0] = 0
    sigma = noise_sigma(diff)
    thr = max(threshold_sigma * sigma, min_contrast * 255.0, 2.0)
    binary = (diff > thr).astype(np.uint8)
    binary = cv2.morphologyEx(binary, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    # 16-bit labels where they cannot run out (8-connected components are at most one per 2x2
    # block): the same labelling, and OpenCV takes a path three times cheaper for it (320x400:
    # 0.22 vs 0.69 ms of CPU on one thread)
    ltype = cv2.CV_16U if ((binary.shape[0] + 1) // 2) * ((binary.shape[1] + 1) // 2) < 65535 else cv2.CV_32S
    n, labels, stats, cents = cv2.connectedComponentsWithStats(binary, connectivity=8, ltype=ltype)
    rmin = r_min_px / f
    rmax = r_max_px / f
    out = []
    for i in range(1, n):
        x0, y0, bw, bh, area = stats[i]
        short = min(bw, bh) / 2.0
        if short < 0.6 * rmin or short > 1.3 * rmax + 1:
            continue
        fill = area / float(bw * bh)
        if fill < 0.35:
            continue
        long_ = max(bw, bh) / 2.0
        contrast = float(diff[y0:y0 + bh, x0:x0 + bw][labels[y0:y0 + bh, x0:x0 + bw] == i].max()) / 255.0
        r_one = r_hint_px / f if r_hint_px else short
        if split and area > 1.6 * math.pi * r_one * r_one:
            for cx, cy, rr in split_blob(labels[y0:y0 + bh, x0:x0 + bw] == i, r_one):
                out.append(((x0 + cx + 0.5) * f - 0.5, (y0 + cy + 0.5) * f - 0.5, rr * f, contrast))
            continue
        if long_ > 4.0 * short + 2:  # a line (plate edge, blade), not a ball
            continue
        # bounding-box centre: unlike the blob centroid it ignores how the
        # contrast is distributed inside (highlight, dark rim)
        cx = x0 + bw / 2.0
        cy = y0 + bh / 2.0
        out.append((cx * f - 0.5, cy * f - 0.5, (short + 0.25) * f, contrast))
    if not out:
        return np.zeros((0, 4))
    return np.array(out, dtype=np.float64)


def split_blob(blob: np.ndarray, r_px: float) -> list[tuple[float, float, float]]:
    """Split a blob of touching balls of radius about ``r_px`` into ball centres.

    Peaks of the distance transform at least ``r_px`` apart are taken, the
    highest first.  Coordinates are in the blob's own pixel frame.
    """
    import cv2

    pad = np.pad(blob.astype(np.uint8), 1)
    dist = cv2.distanceTransform(pad, cv2.DIST_L2, 3)[1:-1, 1:-1]
    k = max(3, int(2 * round(0.6 * r_px) + 1))
    peaks = (dist >= cv2.dilate(dist, np.ones((k, k), np.uint8))) & (dist >= 0.55 * r_px)
    ys, xs = np.nonzero(peaks)
    order = np.argsort(-dist[ys, xs])
    taken: list[tuple[float, float, float]] = []
    for j in order:
        x, y = float(xs[j]), float(ys[j])
        if all((x - a) ** 2 + (y - b) ** 2 > (0.9 * r_px) ** 2 for a, b, _ in taken):
            taken.append((x, y, r_px))
    return taken


def find_plate_line(frame: np.ndarray, *, bit_depth: int = 8, n_strips: int = 16,
                    lower_frac: float = 0.3, min_step_sigma: float = 8.0,
                    min_step_noise: float = 5.0):
    """Find the plate's top edge as a straight line ``y = y0 + slope * x``.

    Each of ``n_strips`` vertical strips gives the row of its strongest
    vertical intensity step (median over the strip's columns, so a ball in it
    does not matter), refined to sub-pixel by a parabola through the peak; a
    line is fitted through the strips that agree.  Only the lower part of the
    frame (below ``lower_frac`` of the height) is searched: the plate is below
    the ball.

    A strip's step counts if it exceeds ``min_step_sigma`` times the pixel
    noise over 3, or ``min_step_noise`` times the noise of the strip's own
    smoothed gradient profile (the fairer bar for narrow strips); at least half
    the strips must then agree on one straight line within 1.5 px.

    Returns
    -------
    (y0_px, slope) or None
        ``None`` when no step is strong and straight enough across the frame.
    """
    img = frame.astype(np.float32)
    h, w = img.shape
    y_lo = int(h * lower_frac)
    sw = w // n_strips
    if sw < 2 or h - y_lo < 8:
        return None
    xs, ys, steps = [], [], []
    noise = []
    grad_noise = []
    for k in range(n_strips):
        strip = img[y_lo:, k * sw:(k + 1) * sw]
        prof = np.median(strip, axis=1)
        prof = np.convolve(prof, np.ones(3) / 3.0, mode="same")
        signed = (prof[2:] - prof[:-2]) / 2.0
        grad = np.abs(signed)
        grad[:2] = 0
        grad[-2:] = 0
        i = int(np.argmax(grad))
        g0, g1, g2 = grad[i - 1], grad[i], grad[i + 1]
        den = g0 - 2 * g1 + g2
        off = 0.5 * (g0 - g2) / den if den < 0 else 0.0
        xs.append(k * sw + (sw - 1) / 2.0)
        ys.append(y_lo + i + 1 + off)
        steps.append(g1)
        noise.append(np.median(np.abs(np.diff(strip[:, :4], axis=0))))
        # the noise of this very gradient profile (robust: the step is one outlier)
        core = signed[2:-2]
        grad_noise.append(1.4826 * float(np.median(np.abs(core - np.median(core)))))
    xs, ys, steps = np.array(xs), np.array(ys), np.array(steps)
    quant = 0.5 * (2 ** (bit_depth - 8) if bit_depth > 8 else 1)
    sig = max(float(np.median(noise)) * 1.4826, quant)
    # A step counts when it stands out of the strip's own gradient noise. The
    # older bar (pixel noise / 3) assumed wide strips; for a narrow frame (a
    # 96 px wide drop test: 6 columns a strip) it asked for a step the median of
    # 6 noisy columns cannot show, and no plate was found at higher noise.
    g_sig = max(float(np.median(grad_noise)), quant / 3.0)
    good = (steps > min_step_sigma * sig / 3.0) | (steps > min_step_noise * g_sig)
    if good.sum() < max(4, n_strips // 2):
        return None
    # start from the strips near the median row (a ball in a strip makes an outlier)
    keep = good & (np.abs(ys - np.median(ys[good])) < 3.0 + 0.05 * w)
    for _ in range(3):
        a, b = np.polyfit(xs[keep], ys[keep], 1)
        res = np.abs(ys - (a * xs + b))
        keep = good & (res < 1.5)
        if keep.sum() < max(4, n_strips // 2):
            return None
    a, b = np.polyfit(xs[keep], ys[keep], 1)
    if abs(a) > 0.2:
        return None
    return float(b), float(a)


__all__ = ["find_candidates", "find_plate_line", "background", "split_blob", "to_uint8"]
