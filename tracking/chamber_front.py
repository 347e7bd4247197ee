"""Chamber mode, front-lit balls with a highlight: finding them by the highlight.

A ray-traced (or real) front-lit steel ball is dark, with a bright spot, the
mirror image of the light near the camera, at one offset from its centre.  In
a heap the ball's edge band lies on its neighbours and their shadows, so the
band fit of :mod:`tracking.chamber_fit` often fails there (its background is
not the wall) and the gradient vote of :mod:`tracking.chamber_search` does not
see the ball at all; the highlight is still there, small and bright on a dark
disc.  Here every frame's highlights are found (a white top-hat of about the
highlight's size, its local maxima), and each highlight no accepted ball
claims gives a ball centre (its centroid less the offset the tracker learned),
if

* it is as bright against its ring as the clip's clear balls' highlights are
  (``min_signature``), and the ring round it is as dark as their rings are
  (not a bright spot on the wall, a blade or the hub) or, on a ball lighter
  than those (the wall mirrored in it), at most half way from their median
  ring to the level just outside the ball, and, where no band fit passes,
  its brightest sample above the wall's level and the ball's surface round it
  dark (a gap of lit wall between dark balls and shadows is a bright spot on
  a dark ring too), and
* the centre is not one of a ball already found.

The centre is then refined by the band fit where that succeeds and agrees
with the highlight (within ``agree_px``); else the highlight's centre is kept.

A ball in another's shadow has a dim highlight whose centroid the shadow's
edge and the noise pull 1-3 px off, so the highlight test refuses it: the band
fit its track's prediction started holds it instead, where its highlight is
still about where a ball's is and nothing else was found there
(:func:`unlit_fits`).  Optionally (the tracker's ``dim_highlights``), a ball
in shadow that no track holds is taken from its dim highlight alone
(:func:`dim_balls`): a top-hat peak below the lit balls' level, brighter than
their dark surface, with a dark ring and no found ball within about a
radius; its offset from the centre is learned from the band fits of balls
in shadow (:func:`dim_offsets_from`).  The shadow cuts the highlight, so
these centres are 1-1.5 px off (on the POV-Ray clips); where the tracker
gives the balls' contrast, each is moved onto the ball's outline
(:func:`refine_dim`: 1.3 -> ~0.8 px rms there).

Everything compared against is learned from the clip's own confident balls
(:func:`learn_levels`); no level is fixed per clip.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from .ring_rows import row_runs, segment
from .chamber_highlight import disc_args, _brightest, _hist_clear, _hist_select, _ring_hist, _ring_median


#: The ring round a highlight is judged by this quantile of its samples: a ball's own
#: surface is dark all round its highlight, a bright spot on a ball's limb has the wall
#: (or a blade) on one side.
_RING_Q = 0.9


@njit(cache=True)
def _ring_kernel(img, scale, xy, r_in, r_out, q, out, ring, hist):
    """The ``q`` quantile of the samples between ``r_in`` and ``r_out`` of each centre (nan: none).

    With a ``hist`` of 256 bins (uint8 frames) the samples are counted by grey
    level and the quantile taken from the counts (:func:`_hist_quantile`: the
    value of ``np.quantile``, without its copies and partial sort).
    """
    h, w = img.shape
    ri2 = r_in * r_in
    ro2 = r_out * r_out
    use_hist = hist.shape[0] == 256
    for i in range(xy.shape[0]):
        cx, cy = xy[i, 0], xy[i, 1]
        n = 0
        for y in range(max(0, int(math.ceil(cy - r_out))), min(h - 1, int(math.floor(cy + r_out))) + 1):
            dy = y - cy
            # the row's run of the outer disc, a pixel wider each side, less the run surely
            # inside the inner circle (the test below decides; the order is the same)
            x_lo, x_hi, in_lo, in_hi = row_runs(cx, dy, ro2, ri2, w, 1)
            for seg in range(2):  # left of the inner run, then right of it
                lo, hi = segment(seg, x_lo, x_hi, in_lo, in_hi)
                for x in range(lo, hi):
                    dx = x - cx
                    d2 = dx * dx + dy * dy
                    if ri2 <= d2 < ro2 and n < ring.shape[0]:
                        if use_hist:
                            hist[int(img[y, x])] += 1
                        else:
                            ring[n] = img[y, x] * scale
                        n += 1
        if n == 0:
            out[i] = np.nan
        elif use_hist:
            out[i] = _hist_quantile(hist, n, q, scale)
            _hist_clear(hist)
        else:
            out[i] = np.quantile(ring[:n], q)


@njit(cache=True)
def _hist_quantile(hist, n, q, scale):
    """``np.quantile`` (numba's: linear between the closest ranks) of ``n`` samples counted in ``hist``."""
    if n == 1:
        a, _ = _hist_select(hist, 0)
        return a * scale
    percentile = q * 100.0
    if percentile == 100.0:
        a, _ = _hist_select(hist, n - 1)
        return a * scale
    if percentile == 0.0:
        a, _ = _hist_select(hist, 0)
        return a * scale
    rank = 1 + (n - 1) * (percentile / 100.0)
    f = math.floor(rank)
    m = rank - f
    lo, hi = _hist_select(hist, int(f - 1))
    return (lo * scale) * (1 - m) + (hi * scale) * m


@njit(cache=True)
def _signature_ring_kernel(img, scale, xy, r, q, sig, ring_q, ring, hist):
    """Each centre's highlight signature (as ``highlight_signature``) and the ``q`` quantile of the
    same ring (as :func:`ring_level` with its default radii), from one scan of the disc."""
    ri2 = (0.45 * r) ** 2
    ro = 0.75 * r
    use_hist = hist.shape[0] == 256
    for i in range(xy.shape[0]):
        best, _, _, n = _brightest(img, scale, xy[i, 0], xy[i, 1], ri2, ro, ring, hist)
        if n == 0:
            sig[i] = np.nan
            ring_q[i] = np.nan
            _hist_clear(hist)
            continue
        ring_q[i] = _hist_quantile(hist, n, q, scale) if use_hist else np.quantile(ring[:n], q)
        if best == -np.inf:
            sig[i] = np.nan
            _hist_clear(hist)
        else:
            sig[i] = best - _ring_median(ring, hist, n, scale)


def signature_and_ring(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0,
                       q: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """``highlight_signature(frame, xy, r_px)`` and ``ring_level(frame, xy, r_px, q=q)`` (their default
    radii, 0.45 and 0.75 of ``r_px``: the same ring) from one scan of each disc; the same values."""
    if not r_px > 0:
        raise ValueError(f"r_px={r_px!r}: need a radius > 0 px")
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"q={q!r}: need a quantile in 0 .. 1")
    xy = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    sig = np.empty(len(xy))
    ring_q = np.empty(len(xy))
    ring = np.empty(int(4 * (0.75 * r_px + 2) ** 2) + 16)
    _signature_ring_kernel(frame, float(scale), xy, float(r_px), float(q), sig, ring_q, ring, _ring_hist(frame))
    return sig, ring_q


def ring_level(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0,
               inner_frac: float = 0.45, ring_frac: float = 0.75, q: float = 0.5) -> np.ndarray:
    """The ``q`` quantile of the samples of the ring ``inner_frac .. ring_frac`` radii round each centre.

    Parameters
    ----------
    frame : ndarray, shape (H, W), uint8, uint16 or float32
    xy : ndarray, shape (n, 2)
        Centres [px].
    r_px : float
        Ball radius [px].
    scale : float
        Multiplies sample values.

    Returns
    -------
    ndarray, shape (n,)
        Quantiles in scaled units (nan where the ring is outside the frame).
    """
    frame, xy = disc_args(frame, xy, r_px, inner_frac, ring_frac, inner_may_be_zero=True)
    out = np.empty(len(xy))
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"q={q!r}: need a quantile in 0 .. 1")
    ring = np.empty(int(4 * (ring_frac * r_px + 2) ** 2) + 16)
    _ring_kernel(frame, float(scale), xy, float(inner_frac * r_px), float(ring_frac * r_px), float(q), out, ring,
                 _ring_hist(frame))
    return out


@njit(cache=True, inline="always")
def _is_top(sm, x, y, half):
    """Whether no sample of the square of half width ``half`` around pixel (x, y) exceeds it."""
    h, w = sm.shape
    v = sm[y, x]
    for yy in range(max(0, y - half), min(h, y + half + 1)):
        for xx in range(max(0, x - half), min(w, x + half + 1)):
            if sm[yy, xx] > v:
                return False
    return True


@njit(cache=True)
def _peak_kernel(sm, level, half, mask, use_mask, out):
    """Pixels of ``sm`` at least ``level`` and not below any sample of their square of half width ``half``.

    Every pixel tested in turn (the plain form; :func:`highlight_peaks` tests only the pixels a
    threshold leaves, with :func:`_top_kernel`, and finds the same).
    """
    h, w = sm.shape
    n = 0
    for y in range(h):
        for x in range(w):
            if sm[y, x] < level or (use_mask and mask[y, x] == 0):
                continue
            if _is_top(sm, x, y, half) and n < out.shape[0]:
                out[n, 0] = x
                out[n, 1] = y
                n += 1
    return n


@njit(cache=True)
def _top_kernel(sm, cand, half, out):
    """:func:`_peak_kernel` on its candidates only: of the pixels ``cand`` (k, 2) (x, y; those at least
    the level, inside the mask, row by row), those not below any sample of their square.

    The 3 x 3 neighbours are tested first: on the smoothed top-hat most pixels
    that are no peak have a brighter one among them, so the full square is
    scanned for few (the same answer: a brighter sample anywhere in it)."""
    n = 0
    for i in range(cand.shape[0]):
        x = cand[i, 0]
        y = cand[i, 1]
        if half > 1 and not _is_top(sm, x, y, 1):
            continue
        if _is_top(sm, x, y, half) and n < out.shape[0]:
            out[n, 0] = x
            out[n, 1] = y
            n += 1
    return n


@njit(cache=True)
def _unclaimed_kernel(xy, claims, lim2, keep):
    """``keep[i]``: no claim within ``sqrt(lim2)`` of ``xy[i]``."""
    for i in range(xy.shape[0]):
        keep[i] = True
        for j in range(claims.shape[0]):
            dx = xy[i, 0] - claims[j, 0]
            dy = xy[i, 1] - claims[j, 1]
            if dx * dx + dy * dy <= lim2:
                keep[i] = False
                break


@njit(cache=True)
def _greedy_kernel(xy, order, lim2, keep):
    """``keep``: in ``order``, the points with no point kept before them within ``sqrt(lim2)``."""
    for i in range(xy.shape[0]):
        keep[i] = False
    for a in range(order.shape[0]):
        i = order[a]
        ok = True
        for b in range(a):
            j = order[b]
            if keep[j]:
                dx = xy[i, 0] - xy[j, 0]
                dy = xy[i, 1] - xy[j, 1]
                if dx * dx + dy * dy <= lim2:
                    ok = False
                    break
        keep[i] = ok


_NO_MASK = np.ones((1, 1), np.uint8)
#: At most this many highlight peaks per frame (the brightest first would need a sort; the
#: frame's balls give far fewer).
_MAX_PEAKS = 20000


def _tophat(frame8, r_px, size_frac):
    import cv2

    k = max(3, int(round(size_frac * r_px)) | 1)
    th = cv2.morphologyEx(frame8, cv2.MORPH_TOPHAT, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    return cv2.blur(th, (3, 3)), k


def highlight_peaks(frame8: np.ndarray, r_px: float, *, min_level: float, mask: np.ndarray | None = None,
                    size_frac: float = 0.45) -> np.ndarray:
    """Pixels ``(n, 2)`` (x, y) where a small bright spot peaks.

    The white top-hat with a disc of about ``size_frac * r_px`` (odd, at least
    3 px) keeps what is brighter than its surroundings and smaller than that
    disc (a ball's highlight; not the wall, a blade's face or a ball's lit
    side); smoothed over 3 x 3 pixels, its local maxima over a square of that
    size of at least ``min_level`` grey levels are returned (inside ``mask``
    where given).
    """
    return peak_values(frame8, r_px, min_level=min_level, mask=mask, size_frac=size_frac)[0]


def peak_values(frame8: np.ndarray, r_px: float, *, min_level: float, mask: np.ndarray | None = None,
                size_frac: float = 0.45) -> tuple[np.ndarray, np.ndarray]:
    """:func:`highlight_peaks` (``(n, 2)`` pixels) and the smoothed top-hat at each ``(n,)`` [grey levels].

    The peaks at a higher level are those of these whose value is at least
    that level (rounded up), in the same order.
    """
    if frame8.dtype != np.uint8 or frame8.ndim != 2:
        raise ValueError(f"frame8 of dtype {frame8.dtype} and shape {frame8.shape}: need a 2-d uint8 frame")
    import cv2

    sm, k = _tophat(frame8, r_px, size_frac)
    # the candidates (at least the level, inside the mask) in row order, as _peak_kernel scans
    # them: a threshold and a scan for nonzero pixels (vectorised) instead of a test per pixel
    level = math.ceil(max(1.0, float(min_level)))  # a grey level v >= min_level is v >= this
    if level > 255:
        return np.zeros((0, 2)), np.zeros(0)
    _, above = cv2.threshold(sm, level - 1, 255, cv2.THRESH_BINARY)
    if mask is not None:
        above = cv2.bitwise_and(above, np.ascontiguousarray(mask, dtype=np.uint8))
    cand = cv2.findNonZero(above)
    if cand is None:
        return np.zeros((0, 2)), np.zeros(0)
    out = np.empty((_MAX_PEAKS, 2))
    n = _top_kernel(sm, cand.reshape(-1, 2).astype(np.int64), k // 2, out)
    pk = out[:n].copy()
    return pk, sm[pk[:, 1].astype(np.int64), pk[:, 0].astype(np.int64)].astype(np.float64)


@njit(cache=True, inline="always")
def _bil(img, scale, x, y):
    h, w = img.shape
    if not (0.0 <= x < w - 1 and 0.0 <= y < h - 1):
        return np.nan
    ix = int(x)
    iy = int(y)
    fx = x - ix
    fy = y - iy
    return scale * ((img[iy, ix] * (1 - fx) + img[iy, ix + 1] * fx) * (1 - fy)
                    + (img[iy + 1, ix] * (1 - fx) + img[iy + 1, ix + 1] * fx) * fy)


@njit(cache=True)
def _edge_kernel(img, scale, xy, r0, min_step, n_rays, rounds, arc, out, n_used):
    step = 0.2
    th = np.empty(n_rays)
    cth = np.empty(n_rays)  # cos and sin of th (the ray's, computed once)
    sth = np.empty(n_rays)
    ray_c = np.empty(n_rays)
    ray_s = np.empty(n_rays)
    for k in range(n_rays):
        t = 2.0 * math.pi * k / n_rays
        ray_c[k] = math.cos(t)
        ray_s[k] = math.sin(t)
    a = np.zeros((3, 3))
    bvec = np.zeros(3)
    e = np.empty(n_rays)
    res = np.empty(n_rays)
    use = np.empty(n_rays, np.bool_)
    for i in range(xy.shape[0]):
        cx, cy, rr = xy[i, 0], xy[i, 1], r0
        m = 0
        for _ in range(rounds):
            m = 0
            for k in range(n_rays):
                t = 2.0 * math.pi * k / n_rays
                c = ray_c[k]
                s = ray_s[k]
                if c * arc[0] + s * arc[1] > arc[2]:
                    continue  # the side where the ball's shadow falls
                lo = _bil(img, scale, cx + 0.9 * rr * c, cy + 0.9 * rr * s)
                hi = _bil(img, scale, cx + (rr + 2.5) * c, cy + (rr + 2.5) * s)
                if not (hi - lo >= min_step):
                    continue  # no step from the ball to the wall here (a shadow, a neighbour)
                lv = 0.5 * (lo + hi)
                d = 0.85 * rr
                prev = _bil(img, scale, cx + d * c, cy + d * s)
                while d < rr + 2.5:
                    v = _bil(img, scale, cx + (d + step) * c, cy + (d + step) * s)
                    if prev < lv <= v:
                        th[m] = t
                        cth[m] = c
                        sth[m] = s
                        e[m] = d + step * (lv - prev) / (v - prev)
                        m += 1
                        break
                    prev = v
                    d += step
            if m < 8:
                break
            # the circle edge = R + dx cos + dy sin, the worst edges left out (Tukey-like trimming)
            for k in range(m):
                use[k] = True
            dx = dy = 0.0
            R = rr
            for _it in range(4):
                a[:, :] = 0.0
                bvec[:] = 0.0
                nu = 0
                for k in range(m):
                    if use[k]:
                        row = (1.0, cth[k], sth[k])
                        for p in range(3):
                            bvec[p] += row[p] * e[k]
                            for q in range(3):
                                a[p, q] += row[p] * row[q]
                        nu += 1
                if nu < 8 or np.linalg.det(a) < 1e-3 * nu ** 3:
                    m = 0
                    break
                sol = np.linalg.solve(a, bvec)
                R, dx, dy = sol[0], sol[1], sol[2]
                for k in range(m):
                    res[k] = abs(e[k] - R - dx * cth[k] - dy * sth[k])
                lim = max(0.3, 3.0 * np.median(res[:m]))
                for k in range(m):
                    use[k] = res[k] <= lim
            if m == 0:
                break
            cx += dx
            cy += dy
            rr = R
            nu = 0
            for k in range(m):
                if use[k]:
                    nu += 1
            m = nu
        out[i, 0] = cx
        out[i, 1] = cy
        out[i, 2] = rr
        n_used[i] = m


def edge_circles(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0, min_step: float,
                 n_rays: int = 48, rounds: int = 3, shadow_arc=None) -> tuple[np.ndarray, np.ndarray]:
    """Circles through each ball's outline where it meets the wall.

    Along ``n_rays`` rays from the centre, where the sample at ``r + 2.5`` px
    exceeds the one at ``0.9 r`` by at least ``min_step`` (scaled units: a dark
    ball on a bright wall; rays into a shadow or a neighbour have no such
    step), the edge is where the profile first crosses half-way between those
    two from ``0.85 r`` out.  Rays within ``shadow_arc`` (``(ux, uy,
    half_angle_rad)``, as :func:`tracking.chamber_fit.fit_balls` takes it) are
    not cast: a shadow just beside the ball has a step of its own.  A circle (centre and radius free) is fitted to
    the edges, the worst left out while off by more than 3 median residuals
    (0.3 px at least), and the rays cast again from its centre (``rounds``).

    Returns
    -------
    circles : ndarray, shape (n, 3)
        ``x_px, y_px, r_px``.
    n_used : ndarray of int, shape (n,)
        Edges the last circle rests on (0: fewer than 8 rays had an edge).
    """
    if not r_px > 0 or n_rays < 8:
        raise ValueError(f"r_px={r_px!r}, n_rays={n_rays!r}: need a radius > 0 px and at least 8 rays")
    xy = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    if shadow_arc is None:
        arc = np.array([1.0, 0.0, 2.0])
    else:
        ux, uy, ha = (float(v) for v in shadow_arc)
        nrm = math.hypot(ux, uy)
        if not (nrm > 0 and 0.0 <= ha <= math.pi):
            raise ValueError(f"shadow_arc={shadow_arc!r}: need a direction (ux, uy) != 0 and a half angle in 0 .. pi")
        arc = np.array([ux / nrm, uy / nrm, math.cos(ha)])
    out = np.empty((len(xy), 3))
    n_used = np.zeros(len(xy), np.int64)
    _edge_kernel(frame, float(scale), xy, float(r_px), float(min_step), int(n_rays), int(rounds), arc, out, n_used)
    return out, n_used


#: Balls whose outline sets the highlight's offset: no other ball found within this many radii, ...
_ISOLATED = 2.5
#: ... and an edge on at least this share of the rays, the circle's radius within this of the ball's [px].
_EDGE_SHARE = 0.6
_EDGE_R_TOL = 1.0


def learn_levels(frame: np.ndarray, frame8: np.ndarray, xy: np.ndarray, r_px: float, hl_off: np.ndarray, *,
                 scale: float, wall: float, size_frac: float = 0.45) -> dict | None:
    """What a confident ball's highlight, ring and outline look like in this clip.

    Parameters
    ----------
    frame, frame8 : ndarray, shape (H, W)
        The frame (its own depth, and as uint8).
    xy : ndarray, shape (n, 2)
        Centres [px] of balls the tracker accepted (band fits; at least 8).
    hl_off : ndarray, shape (2,)
        Highlight offset from the fits' centres [px] (what the tracker learned).
    wall : float
        The far wall's level (scaled units).

    Returns
    -------
    dict or None
        ``peak_level`` (top-hat level, grey levels, a third of the balls'
        median: what :func:`highlight_peaks` needs), ``ring_max`` (scaled:
        the largest ring level of a ball: the balls' median plus six of their
        median absolute deviations, at most a quarter of the way to the
        wall), ``ring_med`` (scaled: the balls' median ring level), ``spot_min``
        (scaled: ``_SPOT_SHARE`` of the way from the wall to the balls' median
        highlight's brightest sample; None if that is not above the wall),
        ``inner_max`` (scaled: ``_INNER_SHARE`` of the way from ``ring_med`` to
        the wall), ``dim_level`` (grey levels: ``_DIM_TOP`` of the balls'
        median top-hat, the least of a dimmed highlight, :func:`dim_balls`),
        ``dim_spot`` (scaled: ``_DIM_SPOT_SHARE`` of the way from ``ring_med``
        to the balls' median highlight's brightest sample; None if that is not
        above ``ring_med``), ``hl_off`` (the given one until :func:`offsets_from` sets it
        from the outlines of isolated balls), ``fit_off`` (0) and ``w_hl``
        (0: the fit's centre alone); None with fewer than 8 balls.
    """
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    if len(xy) < 8:
        return None
    th, _ = _tophat(frame8, r_px, size_frac)
    h, w = th.shape
    lev = []
    for x, y in xy + np.asarray(hl_off, float):
        xi, yi = int(round(x)), int(round(y))
        if 2 <= xi < w - 2 and 2 <= yi < h - 2:
            lev.append(float(th[yi - 2:yi + 3, xi - 2:xi + 3].max()))
    spot = spot_level(frame, xy + np.asarray(hl_off, float), scale=scale)
    spot = spot[np.isfinite(spot)]
    ring = ring_level(frame, xy, r_px, scale=scale, q=_RING_Q)
    ring = ring[np.isfinite(ring)]
    if len(lev) < 8 or len(ring) < 8:
        return None
    med = float(np.median(ring))
    mad = 1.4826 * float(np.median(np.abs(ring - med)))
    if np.issubdtype(frame.dtype, np.integer):
        # grey levels: a spread below the rounding of one level is not resolved (MAD 0 where most
        # balls' ring quantiles are one level): at least the rounding error's, a level / sqrt(12)
        mad = max(mad, scale / math.sqrt(12.0))
    ring_max = med + max(6.0 * mad, 0.0)
    ring_max = min(ring_max, med + 0.25 * (wall - med)) if wall > med else ring_max
    spot_med = float(np.median(spot)) if len(spot) >= 8 else None
    spot_min = wall + _SPOT_SHARE * (spot_med - wall) if spot_med is not None and spot_med > wall else None
    inner_max = med + _INNER_SHARE * (wall - med) if wall > med else None
    # a ball in another's shadow: its highlight dimmed, still brighter than a lit ball's dark surface
    dim_spot = med + _DIM_SPOT_SHARE * (spot_med - med) if spot_med is not None and spot_med > med else None
    return {"peak_level": float(np.median(lev)) / 3.0, "ring_max": ring_max, "ring_med": med, "spot_min": spot_min,
            "inner_max": inner_max, "dim_level": float(np.median(lev)) * _DIM_TOP, "dim_spot": dim_spot,
            "hl_off": np.asarray(hl_off, float).copy(), "fit_off": np.zeros(2), "w_hl": 0.0, "n_outline": 0}


def outline_samples(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float, contrast: float,
                    shadow_arc=None, centroid=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offsets of the highlight and of the band fit from the outline's centre, per isolated ball.

    ``xy`` (n, 2): band fits' centres of one frame.  The balls with no other
    within ``_ISOLATED`` radii whose outline (:func:`edge_circles`, steps of
    half the ball's ``contrast``) rests on at least ``_EDGE_SHARE`` of the rays
    cast and has about the ball's radius give a row each.  ``centroid``: as
    for :func:`front_centres`.

    Returns
    -------
    d_hl, d_fit : ndarray, shape (m, 2)
        Highlight centroid less the outline's centre, and the fit's centre less it [px].
    d_all : ndarray, shape (k, 4)
        Highlight centroid less the fit's centre, and the fit's centre, of every ball of
        ``xy`` (isolated or not) whose highlight is found [px].
    """
    from .chamber_highlight import highlight_centroid

    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    if len(xy) < 2:
        return empty_samples()
    hc_all = highlight_centroid(frame, xy, r_px, scale=scale) if centroid is None else centroid(xy)
    d_all = np.column_stack([hc_all - xy, xy])[np.isfinite(hc_all).all(axis=1)]
    none = (*empty_samples()[:2], d_all)
    d2 = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    iso = np.nonzero(d2.min(axis=1) > (_ISOLATED * r_px) ** 2)[0]
    if len(iso) == 0:
        return none
    n_rays = 48
    circ, n_used = edge_circles(frame, xy[iso], r_px, scale=scale, min_step=0.5 * abs(contrast), n_rays=n_rays,
                                shadow_arc=shadow_arc)
    cast = n_rays
    if shadow_arc is not None:
        cast = int(round(n_rays * (1.0 - float(shadow_arc[2]) / math.pi)))
    hc = hc_all[iso]
    ok = (n_used >= _EDGE_SHARE * cast) & (np.abs(circ[:, 2] - r_px) < _EDGE_R_TOL) & np.isfinite(hc).all(axis=1)
    return hc[ok] - circ[ok, :2], xy[iso][ok] - circ[ok, :2], d_all


def empty_samples() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """No samples yet of :func:`outline_samples` (``d_hl``, ``d_fit``, ``d_all``: the shapes it returns)."""
    return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 4))


def offsets_from(levels: dict, d_hl: np.ndarray, d_fit: np.ndarray, d_all: np.ndarray, min_balls: int = 8) -> dict:
    """``levels`` with ``hl_off``, ``fit_off``, ``w_hl``, ``n_outline``, ``hl_at``, ``hl_grad`` and ``hl_ref``.

    ``fit_off`` is the median of :func:`outline_samples`' ``d_fit``,
    ``hl_off`` that of ``d_all`` plus ``fit_off`` (the highlight's offset
    over all balls, not only the isolated ones).  The weight of the highlight's centre against the fit's is
    inverse to their variances: the highlight's scatter ``s_h`` (median
    distance from its offset, isolated balls: it does not depend on the
    neighbours) and the fit's, which does (a ball in a heap is fitted worse),
    from the scatter ``D`` of the two centres' disagreement over all balls
    (``d_all``): ``s_f^2 = D^2 - s_h^2``, ``w_hl = s_f^2 / D^2``.

    A ball shown by its highlight alone has no fit to average with, and its
    highlight's offset is not one across the field: the light is at a finite
    distance, so the point of the ball that mirrors it moves with the ball's
    place (the band fit's centre moves the other way, and their average with
    ``w_hl`` hardly at all).  With the places of ``d_all`` (its columns 2-3)
    and at least ``_GRAD_MIN`` samples the highlight's offset from the fit is
    fitted as ``a + G (x - hl_ref)`` (each component by least absolute
    deviations, ``hl_ref`` the samples' median place, a term of ``G`` not
    ``_GRAD_T`` standard errors from 0 left at 0): ``hl_at = a + fit_off``,
    ``hl_grad = G`` (2, 2) [px / px]; else ``hl_at = hl_off`` and ``G = 0``
    (:func:`highlight_offset`).  With fewer than ``min_balls`` samples
    ``levels`` is returned unchanged.
    """
    d_all = np.asarray(d_all, float)
    if len(d_hl) < min_balls or len(d_all) < min_balls:
        return levels
    out = dict(levels)
    out["fit_off"] = np.median(d_fit, axis=0)
    sh2 = float(np.median(np.hypot(*(d_hl - np.median(d_hl, axis=0)).T))) ** 2
    # the highlight's offset over all balls (through their fits, whose offset the isolated ones
    # give): in a heap the highlight sits elsewhere on the ball than on an isolated one (the
    # neighbours' mirror images beside it), and most balls, and nearly all that only their
    # highlight shows, are in the heap
    out["hl_off"] = np.median(d_all[:, :2], axis=0) + out["fit_off"]
    dd2 = float(np.median(np.hypot(*(d_all[:, :2] - (out["hl_off"] - out["fit_off"])).T))) ** 2
    out["w_hl"] = max(dd2 - sh2, 0.0) / max(dd2, 1e-12)
    out["n_outline"] = len(d_hl)
    if d_all.shape[1] >= 4 and len(d_all) >= _GRAD_MIN:
        ref = np.median(d_all[:, 2:4], axis=0)
        a, grad = _affine_offset(d_all[:, :2], d_all[:, 2:4] - ref)
        out["hl_at"], out["hl_grad"], out["hl_ref"] = a + out["fit_off"], grad, ref
    else:
        out["hl_at"], out["hl_grad"], out["hl_ref"] = out["hl_off"].copy(), np.zeros((2, 2)), np.zeros(2)
    return out


#: The highlight's offset gets a gradient across the field from this many pooled samples on, ...
_GRAD_MIN = 40
#: ... each of its terms where at least this many standard errors from 0.
_GRAD_T = 3.0
#: Rounds of reweighting towards least absolute deviations.
_L1_ROUNDS = 8


def _affine_offset(d: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``a`` (2,) and ``G`` (2, 2) with ``d ~ a + pos @ G.T``, each component by least absolute deviations.

    Iteratively reweighted least squares (weights 1 / |residual|, at least
    1e-3 px); the standard errors of ``G`` from the residuals' median absolute
    deviation; a term under ``_GRAD_T`` of them is set to 0 and the rest
    fitted again.  ``d``, ``pos`` (n, 2) [px].
    """
    a = np.zeros(2)
    grad = np.zeros((2, 2))
    for c in range(2):
        use = np.ones(2, bool)
        for _ in range(2):  # fitted, then again without the terms that are not resolved
            cols = np.column_stack([np.ones(len(d)), pos[:, use]])
            coef = _lad(cols, d[:, c])
            res = d[:, c] - cols @ coef
            sigma = 1.4826 * float(np.median(np.abs(res - np.median(res))))
            cov = np.linalg.pinv(cols.T @ cols) * sigma ** 2
            se = np.sqrt(np.maximum(np.diag(cov)[1:], 0.0))
            t_ok = np.abs(coef[1:]) >= _GRAD_T * np.maximum(se, 1e-15)
            if t_ok.all():
                break
            idx = np.nonzero(use)[0]
            use[idx[~t_ok]] = False
            if not use.any():
                coef = np.array([np.median(d[:, c])])
                break
        a[c] = coef[0]
        grad[c, use] = coef[1:] if use.any() else 0.0
    return a, grad


def _lad(cols: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least absolute deviations coefficients of ``y ~ cols @ coef`` (reweighted least squares)."""
    coef = np.linalg.lstsq(cols, y, rcond=None)[0]
    for _ in range(_L1_ROUNDS):
        w = 1.0 / np.maximum(np.abs(y - cols @ coef), 1e-3)
        cw = cols * w[:, None]
        coef = np.linalg.lstsq(cw.T @ cols, cw.T @ y, rcond=None)[0]
    return coef


def highlight_offset(levels: dict, xy: np.ndarray, hl_off=None) -> np.ndarray:
    """The highlight's offset from the centre of a ball shown by it alone, at each place ``xy`` (n, 2) [px].

    ``levels["hl_at"]`` plus ``levels["hl_grad"]`` times the place less
    ``levels["hl_ref"]`` (see :func:`offsets_from`); before those are learned,
    ``hl_off`` (default ``levels["hl_off"]``) everywhere.  Returns (n, 2) [px].
    """
    xy = np.asarray(xy, float).reshape(-1, 2)
    grad = levels.get("hl_grad")
    if grad is None:
        off = np.asarray(levels["hl_off"] if hl_off is None else hl_off, float)
        return np.broadcast_to(off, xy.shape).copy()
    return np.asarray(levels["hl_at"], float) + (xy - np.asarray(levels["hl_ref"], float)) @ np.asarray(grad, float).T


#: A ball shown by its highlight alone (no band fit passes) needs its highlight's brightest sample
#: at least this share of the way from the wall's level to the clip's balls' (median) ...
_SPOT_SHARE = 0.05
#: ... and the brightest of its ring from ``_INNER_PX`` out to the highlight ring's inner edge at
#: most this share of the way from the balls' median ring to the wall (a ball's own surface, where
#: a gap of wall has dark balls and lit wall).
_INNER_SHARE = 0.25
_INNER_PX = 3.0


@njit(cache=True)
def _spot_kernel(img, xy, reach, scale, out):
    h, w = img.shape
    for k in range(xy.shape[0]):
        x = xy[k, 0]
        y = xy[k, 1]
        out[k] = np.nan
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        xi = int(round(x))  # round half to even, as Python's round
        yi = int(round(y))
        if reach <= xi < w - reach and reach <= yi < h - reach:
            best = img[yi - reach, xi - reach]
            for yy in range(yi - reach, yi + reach + 1):
                for xx in range(xi - reach, xi + reach + 1):
                    if img[yy, xx] > best:
                        best = img[yy, xx]
            out[k] = float(best) * scale


def spot_level(frame: np.ndarray, xy: np.ndarray, *, scale: float = 1.0, reach_px: int = 2) -> np.ndarray:
    """The brightest sample (scaled) within ``reach_px`` (a square) of each point ``(n, 2)`` [px]; nan outside."""
    xy = np.ascontiguousarray(np.asarray(xy, float).reshape(-1, 2))
    out = np.empty(len(xy))
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    _spot_kernel(frame, xy, int(reach_px), float(scale), out)
    return out


def highlight_balls(frame: np.ndarray, frame8: np.ndarray, claims: np.ndarray, r_px: float, hl_off: np.ndarray,
                    levels: dict, *, scale: float, min_signature: float, mask: np.ndarray | None = None,
                    claim_frac: float = 0.6, peaks: np.ndarray | None = None) -> np.ndarray:
    """Ball centres ``(n, 2)`` [px] from the highlights no ball in ``claims`` has.

    A highlight (:func:`highlight_peaks` at ``levels["peak_level"]``) gives
    the centre ``centroid - hl_off`` (with the gradient of :func:`highlight_offset`
    at the centroid); it is kept if no claim (nor a kept
    centre) lies within ``claim_frac * r_px`` of it, its signature
    (:func:`tracking.chamber_highlight.highlight_signature`) is at least
    ``min_signature`` and its ring median at most ``levels["ring_max"]``.
    Brighter highlights are taken first.  ``peaks`` (n, 2): those highlight
    peaks, if already found.
    """
    from .chamber_highlight import highlight_centroid

    pk = highlight_peaks(frame8, r_px, min_level=levels["peak_level"], mask=mask) if peaks is None else peaks
    claims = np.ascontiguousarray(np.asarray(claims, np.float64).reshape(-1, 2))
    lim2 = (claim_frac * r_px) ** 2
    keep = np.empty(len(pk), np.bool_)
    _unclaimed_kernel(pk, claims, lim2, keep)
    pk = pk[keep]
    if len(pk) == 0:
        return np.zeros((0, 2))
    # the centroid of the spot: the brightest sample near the peak and its neighbours
    hc = highlight_centroid(frame, pk, _SPOT_FRAC * r_px / 0.45, scale=scale,
                            reach_px=int(levels.get("hl_reach", 2)))
    hc = hc[np.isfinite(hc).all(axis=1)]
    c = hc - highlight_offset(levels, hc, hl_off)
    if len(c) == 0:
        return c
    keep = np.empty(len(c), np.bool_)
    _unclaimed_kernel(c, claims, lim2, keep)
    c = c[keep]
    z, ring = signature_and_ring(frame, c, r_px, scale=scale, q=_RING_Q)
    ok = (z >= min_signature) & (ring <= levels["ring_max"])
    lighter = (z >= min_signature) & ~ok
    if lighter.any():
        # a ball lighter than the clip's first balls (the wall mirrored in it) is still darker
        # than the wall round it; a bright spot on the wall or a blade has that round it
        ring_med = levels.get("ring_med", levels["ring_max"])
        out = ring_level(frame, c[lighter], r_px, scale=scale, inner_frac=1.0 + _OUT_IN_PX / r_px,
                         ring_frac=1.0 + _OUT_OUT_PX / r_px, q=0.5)
        ok[lighter] = ring[lighter] <= ring_med + _LIGHTER * (out - ring_med)
    c, z = np.ascontiguousarray(c[ok]), z[ok]
    keep = np.empty(len(c), np.bool_)
    _greedy_kernel(c, np.argsort(-z), lim2, keep)
    return c[keep]


def dim_balls(frame: np.ndarray, pk: np.ndarray, claims: np.ndarray, r_px: float, hl_off: np.ndarray,
              levels: dict, *, scale: float, min_signature: float, claim_frac: float = 0.6,
              found_frac: float | None = None, with_hc: bool = False):
    """Ball centres ``(n, 2)`` [px] from the dim highlights ``pk`` (n, 2) (top-hat peaks below the level
    of :func:`highlight_balls`, at least ``levels["dim_level"]``) no ball in ``claims`` has.

    A ball in another's shadow (a heap against the drum's rim) mirrors little
    light: its top-hat peak is below the least of the lit balls'.  Its
    highlight is still brighter than a lit ball's dark surface
    (``levels["dim_spot"]``, the brightest sample near the peak, taken first:
    it leaves few of the many dim peaks of the wall and the balls' limbs), its
    signature is at least ``_DIM_SIG * min_signature`` and its ring is as dark
    as a ball's (``levels["ring_max"]``, no lighter ring allowed), and its
    centre is at least ``found_frac`` (default ``_DIM_FOUND_R``) radii from every claim (a dim spot
    nearer a found ball is on that ball's limb, mirroring a neighbour's
    highlight, or on a ball hidden behind it).  Dim centres less than
    ``claim_frac`` radii apart: the one with the higher signature is kept.
    With ``with_hc``, also the highlights' centroids (n, 2) [px] are returned.
    """
    from .chamber_highlight import highlight_centroid

    none = (np.zeros((0, 2)), np.zeros((0, 2))) if with_hc else np.zeros((0, 2))

    pk = np.ascontiguousarray(np.asarray(pk, np.float64).reshape(-1, 2))
    if levels.get("dim_spot") is None or levels.get("dim_grad") is None or len(pk) == 0:
        return none
    claims = np.ascontiguousarray(np.asarray(claims, np.float64).reshape(-1, 2))
    lim2 = (claim_frac * r_px) ** 2
    far2 = ((_DIM_FOUND_R if found_frac is None else found_frac) * r_px) ** 2
    keep = np.empty(len(pk), np.bool_)
    _unclaimed_kernel(pk, claims, far2, keep)
    pk = pk[keep]
    if len(pk) == 0:
        return none
    pk = pk[spot_level(frame, pk, scale=scale) >= levels["dim_spot"]]
    if len(pk) == 0:
        return none
    hc = highlight_centroid(frame, pk, _SPOT_FRAC * r_px / 0.45, scale=scale,
                            reach_px=int(levels.get("hl_reach", 2)))
    hc = hc[np.isfinite(hc).all(axis=1)]
    c = hc - dim_offset(levels, hc)
    if len(c) == 0:
        return none
    keep = np.empty(len(c), np.bool_)
    _unclaimed_kernel(np.ascontiguousarray(c), claims, far2, keep)
    c, hc = c[keep], hc[keep]
    z, ring = signature_and_ring(frame, c, r_px, scale=scale, q=_RING_Q)
    ok = (z >= _DIM_SIG * min_signature) & (ring <= levels["ring_max"])
    c, z, hc = np.ascontiguousarray(c[ok]), z[ok], hc[ok]
    keep = np.empty(len(c), np.bool_)
    _greedy_kernel(c, np.argsort(-z), lim2, keep)
    return (c[keep], hc[keep]) if with_hc else c[keep]


@njit(cache=True)
def _ray_dirs(n_rays, arc):
    """The unit directions (cos, sin) of ``n_rays`` rays round a circle, those within ``arc`` left out."""
    ray_c = np.empty(n_rays)
    ray_s = np.empty(n_rays)
    m = 0
    for k in range(n_rays):
        t = 2.0 * math.pi * k / n_rays
        c = math.cos(t)
        s = math.sin(t)
        if c * arc[0] + s * arc[1] > arc[2]:
            continue  # the side where the ball's shadow falls
        ray_c[m] = c
        ray_s[m] = s
        m += 1
    return ray_c[:m], ray_s[:m]


@njit(cache=True, inline="always")
def _outline_at(img, scale, cx, cy, r, delta, ray_c, ray_s):
    acc = 0.0
    for k in range(ray_c.shape[0]):
        c = ray_c[k]
        s = ray_s[k]
        v = _bil(img, scale, cx + (r + delta) * c, cy + (r + delta) * s) \
            - _bil(img, scale, cx + (r - delta) * c, cy + (r - delta) * s)
        if v > 0.0:  # nan (outside the frame) is not
            acc += v
    return acc


@njit(cache=True)
def _outline_score_kernel(img, scale, pts, r, delta, n_rays, arc, out):
    ray_c, ray_s = _ray_dirs(n_rays, arc)
    for i in range(pts.shape[0]):
        out[i] = _outline_at(img, scale, pts[i, 0], pts[i, 1], r, delta, ray_c, ray_s)


def outline_score(frame: np.ndarray, pts: np.ndarray, r_px: float, *, scale: float = 1.0, shadow_arc=None,
                  delta_px: float = 0.5, n_rays: int = 48) -> np.ndarray:
    """How well a dark disc of radius ``r_px`` centred at each point ``pts`` (m, 2) [px] meets its outline.

    The sum over ``n_rays`` rays of the step out of the disc, the sample
    ``delta_px`` outside the circle less the one ``delta_px`` inside, where
    that is positive (darker inside: a ball's limb against the wall or a lit
    neighbour; a shadow or a neighbour in front gives none).  Rays within
    ``shadow_arc`` (``(ux, uy, half_angle_rad)``, as :func:`edge_circles`)
    are not cast.  Returns (m,) in the frame's units times ``scale``.
    """
    pts = np.ascontiguousarray(np.asarray(pts, np.float64).reshape(-1, 2))
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    arc = _arc_args(shadow_arc)
    out = np.empty(len(pts))
    _outline_score_kernel(frame, float(scale), pts, float(r_px), float(delta_px), int(n_rays), arc, out)
    return out


@functools.lru_cache(maxsize=16)
def _disc_grid(step: float, reach: float, inner: float = 0.0) -> np.ndarray:
    """Offsets (m, 2) [px] on a square grid of ``step`` within ``inner .. reach`` of 0, the nearest first
    (read only: one array per argument set)."""
    g = np.arange(-reach, reach + 1e-9, step)
    pts = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    d = np.hypot(pts[:, 0], pts[:, 1])
    use = (d <= reach + 1e-9) & (d >= inner - 1e-9)
    pts = pts[use][np.argsort(d[use], kind="stable")]
    pts.flags.writeable = False
    return pts


@njit(cache=True)
def _best_on_grid_kernel(img, scale, starts, grid, pen, r, delta, n_rays, arc, out):
    ray_c, ray_s = _ray_dirs(n_rays, arc)
    for i in range(starts.shape[0]):
        best = -np.inf
        best_sc = 0.0
        bx = by = np.nan
        for j in range(grid.shape[0]):
            cx = starts[i, 0] + grid[j, 0]
            cy = starts[i, 1] + grid[j, 1]
            acc = _outline_at(img, scale, cx, cy, r, delta, ray_c, ray_s)
            if acc - pen[j] > best:
                best = acc - pen[j]
                best_sc = acc
                bx = cx
                by = cy
        out[i, 0] = bx if best_sc > 0.0 else np.nan
        out[i, 1] = by if best_sc > 0.0 else np.nan


def _arc_args(shadow_arc) -> np.ndarray:
    """``shadow_arc`` ``(ux, uy, half_angle_rad)`` or None as the kernels take it: ``(ux, uy, cos)``, unit ``u``."""
    if shadow_arc is None:
        return np.array([1.0, 0.0, 2.0])
    ux, uy, ha = (float(v) for v in shadow_arc)
    return np.array([ux / math.hypot(ux, uy), uy / math.hypot(ux, uy), math.cos(ha)])


def best_on_grid(frame: np.ndarray, starts: np.ndarray, grid: np.ndarray, r_px: float, *, scale: float = 1.0,
                 shadow_arc=None, pen=None, delta_px: float = 0.5, n_rays: int = 48) -> np.ndarray:
    """For each start (n, 2) [px], the point of ``start + grid`` (m, 2) [px] with the highest
    :func:`outline_score` less ``pen`` (m,) (0 if None); the first of equals.  Where no point has any
    outline (score 0), nan.  Returns (n, 2) [px]."""
    starts = np.ascontiguousarray(np.asarray(starts, np.float64).reshape(-1, 2))
    grid = np.ascontiguousarray(np.asarray(grid, np.float64).reshape(-1, 2))
    pen = np.zeros(len(grid)) if pen is None else np.ascontiguousarray(np.asarray(pen, np.float64))
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    out = np.empty((len(starts), 2))
    _best_on_grid_kernel(frame, float(scale), starts, grid, pen, float(r_px), float(delta_px), int(n_rays),
                         _arc_args(shadow_arc), out)
    return out


def refine_dim(frame: np.ndarray, xy: np.ndarray, hc: np.ndarray, r_px: float, *, scale: float,
               contrast: float, shadow_arc=None) -> np.ndarray:
    """Centres (n, 2) [px] of balls in shadow, from their outlines and where their dim highlight lies.

    ``xy`` (n, 2): the centres from the highlights' centroids ``hc`` (n, 2)
    less the field of :func:`dim_offset`.  The shadow leaves a part of the
    light the ball mirrors, on one side or another, so the highlight lies
    1-1.5 px from the centre in any direction (on the POV-Ray clips) and the
    field's centre is 1.3 px off (rms).  Two estimates, averaged:

    * the point within ``_DIM_EDGE_REACH`` px of ``xy`` where the disc meets
      the ball's outline best (:func:`outline_score`, the shadow's side
      ``shadow_arc`` left out: the shadow on the wall has an edge of its own);
    * the point ``_DIM_RING_IN .. _DIM_RING_OUT`` times ``_DIM_RING_R`` radii
      from the highlight where the outline score (all round) less
      ``_DIM_RING_W * contrast`` per px squared of its distance off that ring
      is highest.

    An estimate that finds no outline at all (score 0) is ``xy``.
    ``contrast``: the balls' contrast against the wall (scaled units).
    """
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    hc = np.asarray(hc, np.float64).reshape(-1, 2)
    out = xy.copy()
    if len(xy) == 0:
        return out
    ok = np.isfinite(hc).all(axis=1)
    if not ok.any():
        return out
    ring = _DIM_RING_R * r_px
    near = _disc_grid(_DIM_GRID_PX, _DIM_EDGE_REACH)
    around = _disc_grid(_DIM_GRID_PX, _DIM_RING_OUT * ring, _DIM_RING_IN * ring)
    pen = _DIM_RING_W * contrast * (np.hypot(around[:, 0], around[:, 1]) - ring) ** 2
    a = best_on_grid(frame, xy[ok], near, r_px, scale=scale, shadow_arc=shadow_arc)
    b = best_on_grid(frame, hc[ok], around, r_px, scale=scale, pen=pen)
    a = np.where(np.isfinite(a), a, xy[ok])
    b = np.where(np.isfinite(b), b, xy[ok])
    out[ok] = 0.5 * (a + b)
    return out


#: :func:`refine_dim`: candidate centres on a grid of this step [px], within this reach [px] of the
#: field's centre ...
_DIM_GRID_PX = 0.25
_DIM_EDGE_REACH = 1.0
#: ... and between these multiples of this many radii from the highlight, each off that ring
#: penalised by this many times the balls' contrast per px squared (tuned on the front-lit
#: dev clips: 0.055 radii is 0.8 px there).
_DIM_RING_R = 0.055
_DIM_RING_IN = 0.7
_DIM_RING_OUT = 1.7
_DIM_RING_W = 0.75


def dim_offset(levels: dict, xy: np.ndarray) -> np.ndarray:
    """A dimmed highlight's offset from its ball's centre at each place ``xy`` (n, 2) [px]:
    ``levels["dim_at"]`` plus ``levels["dim_grad"]`` times the place less ``levels["dim_ref"]``
    (:func:`dim_offsets_from`).  Returns (n, 2) [px]."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    return np.asarray(levels["dim_at"], float) + (xy - np.asarray(levels["dim_ref"], float)) \
        @ np.asarray(levels["dim_grad"], float).T


def dim_offsets_from(levels: dict, d: np.ndarray, pos: np.ndarray, min_balls: int = 20) -> dict:
    """``levels`` with ``dim_at``, ``dim_grad`` and ``dim_ref`` from pooled balls in shadow.

    A dimmed highlight mirrors another, wider light than a lit ball's (what
    of the light the ball in front leaves): its offset from the centre is not
    the lit one's and grows across the field.  ``d`` (n, 2): highlight
    centroid less the outline's centre of band fits that passed and whose
    highlight did not (a track's prediction started them), ``pos`` (n, 2)
    their centroids [px]; fitted as :func:`offsets_from` does
    (``_affine_offset`` about the median place).  Unchanged with fewer than
    ``min_balls``.
    """
    d = np.asarray(d, float).reshape(-1, 2)
    pos = np.asarray(pos, float).reshape(-1, 2)
    if len(d) < min_balls:
        return levels
    out = dict(levels)
    ref = np.median(pos, axis=0)
    a, grad = _affine_offset(d, pos - ref)
    out["dim_at"], out["dim_grad"], out["dim_ref"] = a, grad, ref
    return out


#: A dimmed highlight (:func:`dim_balls`): its top-hat at least this share of the lit balls' median ...
_DIM_TOP = 0.1
#: ... its brightest sample at least this share of the way from the balls' dark ring to their
#: highlights' brightest ...
_DIM_SPOT_SHARE = 0.12
#: ... and its signature at least this share of the least a lit ball's has; its centre at least
#: this many radii from every ball found.
_DIM_SIG = 0.7
_DIM_FOUND_R = 1.1


#: A ball's ring may be lighter than ``ring_max`` where it is at most this fraction of the way
#: from the clip's median ring to the level just outside the ball (``_OUT_IN_PX .. _OUT_OUT_PX``
#: beyond its radius).
_LIGHTER = 0.5
_OUT_IN_PX = 2.0
_OUT_OUT_PX = 5.0


#: The highlight's centroid is sought within this many radii of its peak.
_SPOT_FRAC = 0.2


def front_centres(frame, frame8, claims, r_px, hl_off, levels, *, scale, min_signature, mask, fit, good, cold,
                  agree_px=1.0, centroid=None, with_dim=False, dim_highlights=False, contrast=None, shadow_arc=None,
                  alone_claim_frac=None, min_spot_px2=None, cut_spot=None):
    """The balls of :func:`highlight_balls`, each refined by the band fit where it can be.

    Parameters
    ----------
    fit : callable
        ``fit(starts (n, 6), others (m, 2)) -> rows`` as
        :func:`tracking.chamber_fit.fit_balls` returns them.
    good : callable
        ``good(rows) -> bool (n,)``: the fits that found a ball.
    cold : ndarray, shape (4,)
        Levels ``bg, gain, bx, by`` a new ball's fit starts from.
    hl_off : ndarray, shape (2,)
        The highlight's offset from a band fit's centre [px].
    agree_px : float
        A passing fit is taken if its highlight (centroid less ``hl_off``) is
        within this distance [px] of its centre.
    centroid : callable, optional
        ``centroid(xy (n, 2)) -> (n, 2)``: the highlight centroids at radius
        ``r_px`` (:func:`tracking.chamber_highlight.highlight_centroid`, default;
        the tracker passes one that remembers those of the frame).

    Returns
    -------
    xy : ndarray, shape (n, 2)
        Centres [px].
    lev : ndarray, shape (n, 4)
        Levels (the fit's, else ``cold``).
    rms : ndarray, shape (n,)
        The fit's rms, nan where the highlight's centre is kept.
    dim_highlights : bool
        Also the balls of :func:`dim_balls` (once ``levels`` holds what they need).
    contrast, shadow_arc : float, tuple, optional
        With ``contrast`` (the balls' against the wall, scaled units), the
        centres of dimmed highlights no fit refined are moved onto their
        outlines (:func:`refine_dim`, the shadow's side ``shadow_arc``).
    alone_claim_frac : float, optional
        A ball no band fit refined is dropped where a claim lies within this
        many radii of it (the highlight of a ball mostly behind that one).
    min_spot_px2 : float, optional
        ... and where its spot (:func:`tracking.chamber_highlight.spot_areas`) has
        fewer samples than this (a highlight cut by a ball in front).
    cut_spot : tuple, optional
        ``(area_px2, min_frac)``: such a ball whose spot has at least
        ``min_frac`` of the clip's spot ``area_px2`` is kept instead, centred
        where its whole spot would be (:func:`cut_centres`).
    dim : ndarray of bool, shape (n,)
        With ``with_dim`` only: the centres of dimmed highlights
        (:func:`dim_balls`) no fit refined, and those of cut spots, final as they are.
    """
    from .chamber_fit import COL
    from .chamber_highlight import highlight_centroid

    dim = hc_dim = None
    if dim_highlights and levels.get("dim_spot") is not None and levels.get("dim_grad") is not None \
            and levels["dim_level"] < levels["peak_level"]:
        # the peaks down to the dim highlights' level: those at the lit balls' level first
        pk, val = peak_values(frame8, r_px, min_level=levels["dim_level"], mask=mask)
        lit = val >= math.ceil(max(1.0, float(levels["peak_level"])))
        c = highlight_balls(frame, frame8, claims, r_px, levels["hl_off"], levels, scale=scale,
                            min_signature=min_signature, mask=mask, peaks=pk[lit])
        d, d_hc = dim_balls(frame, pk[~lit], np.vstack([np.asarray(claims, float).reshape(-1, 2), c]), r_px,
                            levels["hl_off"], levels, scale=scale, min_signature=min_signature, with_hc=True)
        dim = np.concatenate([np.zeros(len(c), bool), np.ones(len(d), bool)])
        hc_dim = np.vstack([np.full((len(c), 2), np.nan), d_hc])
        c = np.vstack([c, d])
    else:
        c = highlight_balls(frame, frame8, claims, r_px, levels["hl_off"], levels, scale=scale,
                            min_signature=min_signature, mask=mask)
    if len(c) == 0:
        return (c, np.zeros((0, 4)), np.zeros(0)) + ((np.zeros(0, bool),) if with_dim else ())
    if dim is None:
        dim = np.zeros(len(c), bool)
    cold = np.asarray(cold, float)
    out = fit(np.column_stack([c, np.repeat(cold[None, :], len(c), axis=0)]), np.asarray(claims).reshape(-1, 2))
    ok = good(out)
    hc = highlight_centroid(frame, out[:, :2], r_px, scale=scale) if centroid is None else centroid(out[:, :2])
    ok &= np.hypot(*(hc - out[:, :2] - np.asarray(hl_off, float)).T) <= agree_px
    xy = np.where(ok[:, None], out[:, :2], c)
    lev = np.where(ok[:, None], out[:, [COL["bg"], COL["gain"], COL["bx"], COL["by"]]], cold[None, :])
    if contrast is not None and (dim & ~ok).any():
        idx = np.nonzero(dim & ~ok)[0]
        xy[idx] = refine_dim(frame, c[idx], hc_dim[idx], r_px, scale=scale, contrast=contrast, shadow_arc=shadow_arc)
    keep = np.ones(len(c), bool)
    if levels.get("spot_min") is not None and not ok.all():
        # a ball shown by its highlight alone: the highlight mirrors the light, brighter than the
        # wall (a gap of lit wall between dark balls and shadows is a bright spot on a dark ring
        # too, but only as bright as the wall, and no band fit passes there)
        idx = np.nonzero(~ok)[0]
        spot = spot_level(frame, c[idx] + highlight_offset(levels, c[idx]), scale=scale)
        keep[idx] = spot >= levels["spot_min"]
        if dim[idx].any():
            # a dimmed highlight (a ball in shadow) is below the wall: it has its own least
            keep[idx[dim[idx]]] = spot[dim[idx]] >= levels["dim_spot"]
        if levels.get("inner_max") is not None:
            inner = ring_level(frame, c[idx], r_px, scale=scale, inner_frac=_INNER_PX / r_px, ring_frac=0.45, q=_RING_Q)
            keep[idx] &= inner <= levels["inner_max"]
    cut = np.zeros(len(c), bool)
    if (alone_claim_frac is not None or min_spot_px2 is not None) and not ok.all():
        idx = np.nonzero(~ok & keep)[0]
        if cut_spot is not None and min_spot_px2 is not None and len(idx):
            # a spot cut by a ball in front: its centre where the whole spot's would be
            keep[idx] = alone_whole(frame, c[idx], claims, r_px, scale=scale, claim_frac=alone_claim_frac)
            idx = idx[keep[idx]]
            xy[idx], keep[idx], cut[idx] = cut_centres(frame, c[idx], r_px, scale=scale, levels=levels,
                                                       min_spot_px2=min_spot_px2, cut_spot=cut_spot)
        else:
            keep[idx] = alone_whole(frame, c[idx], claims, r_px, scale=scale, claim_frac=alone_claim_frac,
                                    min_spot_px2=min_spot_px2)
    res = (xy[keep], lev[keep], np.where(ok, out[:, COL["rms"]], np.nan)[keep])
    return res + (((dim | cut)[keep] & ~ok[keep]),) if with_dim else res


#: A cut spot's samples lie within this many spot radii of their median ...
_CUT_REACH = 1.5
#: ... and its side is taken where the other side's model misses this share of them more.
_CUT_MARGIN = 0.3


def spot_samples(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0,
                 inner_frac: float = 0.45, ring_frac: float = 0.75) -> np.ndarray:
    """The samples [px] (k, 2) of the highlight's spot of the ball at ``xy`` (2,), as
    :func:`tracking.chamber_highlight.spot_areas` counts them: within ``ring_frac * r_px``
    of the centre, above half-way from the ring's median (``inner_frac`` out) to the
    brightest sample of the middle."""
    h, w = frame.shape
    ro = ring_frac * r_px
    x0, x1 = max(0, int(math.ceil(xy[0] - ro))), min(w - 1, int(math.floor(xy[0] + ro)))
    y0, y1 = max(0, int(math.ceil(xy[1] - ro))), min(h - 1, int(math.floor(xy[1] + ro)))
    if x1 < x0 or y1 < y0:
        return np.zeros((0, 2))
    gy, gx = np.mgrid[y0:y1 + 1, x0:x1 + 1]
    v = frame[y0:y1 + 1, x0:x1 + 1].astype(np.float64) * scale
    d2 = (gx - xy[0]) ** 2 + (gy - xy[1]) ** 2
    mid = d2 < (inner_frac * r_px) ** 2
    ring = (d2 >= (inner_frac * r_px) ** 2) & (d2 < ro * ro)
    if not mid.any() or not ring.any():
        return np.zeros((0, 2))
    half = 0.5 * (v[mid].max() + np.median(v[ring]))
    on = (d2 < ro * ro) & (v > half)
    return np.column_stack([gx[on], gy[on]]).astype(np.float64)


def cut_centres(frame, xy, r_px, *, scale, levels, min_spot_px2, cut_spot):
    """Centres, keep and cut flags of balls shown by their highlight alone (centres ``xy`` (k, 2) [px]).

    A spot of at least ``min_spot_px2`` samples is whole (kept, its centre as
    given).  A smaller one of at least ``cut_spot[1]`` of the clip's spot
    ``cut_spot[0]`` [px^2] is taken as cut by a ball in front: the centre is
    the whole spot's less the highlight's offset, the side it is cut on the
    one whose model of the cut spot best matches its samples
    (:func:`tracking.chamber_cut.cut_direction`).  Others are dropped.
    Returns xy (k, 2), keep (k,), cut (k,).
    """
    from .chamber_cut import cut_direction
    from .chamber_highlight import spot_areas

    area0, min_frac = cut_spot
    rho = math.sqrt(area0 / math.pi)
    xy = np.asarray(xy, float).reshape(-1, 2).copy()
    area = spot_areas(frame, xy, r_px, scale=scale)
    keep = area >= min_spot_px2
    cut = np.zeros(len(xy), bool)
    for j in np.nonzero(~keep & (area >= min_frac * area0))[0]:
        px = spot_samples(frame, xy[j], r_px, scale=scale)
        if len(px) < 3:
            continue
        # the spot's own samples (not another highlight's within reach): near their median
        px = px[np.hypot(*(px - np.median(px, axis=0)).T) <= _CUT_REACH * rho]
        if len(px) < 3:
            continue
        s = cut_direction(px, min(1.0, len(px) / area0), rho, min_margin=_CUT_MARGIN)
        if s is None:
            continue
        xy[j] = s - highlight_offset(levels, s[None, :])[0]
        keep[j] = cut[j] = True
    return xy, keep, cut


def alone_whole(frame: np.ndarray, xy: np.ndarray, claims: np.ndarray, r_px: float, *, scale: float = 1.0,
                claim_frac: float | None = None, min_spot_px2: float | None = None) -> np.ndarray:
    """Which balls shown by their highlight alone (centres ``xy`` (n, 2) [px]) to keep.

    A ball is refused where a claim (``claims`` (m, 2), balls found by their band
    fit) lies within ``claim_frac * r_px`` of it (the highlight of a ball mostly
    behind that one), or where its highlight's spot
    (:func:`tracking.chamber_highlight.spot_areas`) has fewer than
    ``min_spot_px2`` samples (a spot cut by a ball in front, whose centroid is
    not the ball's).  None: that test is not made.  Returns bool (n,).
    """
    xy = np.asarray(xy, float).reshape(-1, 2)
    keep = np.ones(len(xy), bool)
    cl = np.asarray(claims, float).reshape(-1, 2)
    if claim_frac is not None and len(cl) and len(xy):
        d2 = ((xy[:, None, :] - cl[None, :, :]) ** 2).sum(axis=2)
        keep &= ~(d2 < (claim_frac * r_px) ** 2).any(axis=1)
    if min_spot_px2 is not None and keep.any():
        from .chamber_highlight import spot_areas

        idx = np.nonzero(keep)[0]
        keep[idx] = spot_areas(frame, xy[idx], r_px, scale=scale) >= min_spot_px2
    return keep


def combine_centres(frame: np.ndarray, xy: np.ndarray, fitted: np.ndarray, r_px: float, levels: dict, *,
                    scale: float, centroid=None, final=None) -> np.ndarray:
    """Each ball's centre from its band fit and its highlight, weighted as :func:`learn_levels` found.

    ``xy`` (n, 2): the band fits' centres where ``fitted``, else already the
    highlight's.  A fit's centre less ``levels["fit_off"]`` and its
    highlight's centroid less ``levels["hl_off"]`` (both offsets from the
    outline's centre) are averaged with weight ``levels["w_hl"]`` on the
    latter; rows whose highlight is not found keep the fit.  A row not
    fitted gets its highlight's centroid less the offset at that place
    (:func:`highlight_offset`).  Returns the new centres (n, 2) [px].
    ``centroid``: as for :func:`front_centres`.  Rows ``final`` (bool, n) are
    kept as they are (the dimmed highlights' centres).
    """
    from .chamber_highlight import highlight_centroid

    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    fitted = np.asarray(fitted, bool)
    if len(xy) == 0:
        return xy.copy()
    hc = highlight_centroid(frame, xy, r_px, scale=scale) if centroid is None else centroid(xy)
    w = float(levels["w_hl"])
    fit_c = xy - levels["fit_off"]
    both = np.where(np.isfinite(hc), w * (hc - levels["hl_off"]) + (1.0 - w) * fit_c, fit_c)
    alone = hc - highlight_offset(levels, np.where(np.isfinite(hc), hc, xy))
    out = np.where(fitted[:, None], both, np.where(np.isfinite(hc), alone, xy))
    if final is not None:
        out[final] = xy[final]
    return out

#: A band fit from a track's prediction that passes the band tests but not the highlight's (a ball
#: in another's shadow: its highlight dim, its centroid pulled by noise and the shadow's edge) is
#: kept where its highlight centroid lies within this many radii of where a ball's would be (one
#: hidden behind a nearer ball sees that ball's highlight, 0.3-0.6 r off) ...
_UNLIT_HL_R = 0.2
#: ... and nothing else was found within this many radii of it (elsewhere the ball is shown).
_UNLIT_FREE_R = 0.5


def unlit_fits(found_xy: np.ndarray, xy: np.ndarray, hc: np.ndarray, r_px: float, hl_off: np.ndarray) -> np.ndarray:
    """Which band fits a track's prediction started, refused only for their highlight, are balls in shadow.

    Parameters
    ----------
    found_xy : ndarray, shape (m, 2)
        Centres [px] of the balls found in the frame (band fits and highlights).
    xy : ndarray, shape (n, 2)
        Centres [px] of the fits that passed the band tests and failed the highlight's.
    hc : ndarray, shape (n, 2)
        Their highlight centroids [px] (nan: none).
    r_px : float
        Ball radius [px].
    hl_off : ndarray, shape (2,)
        The highlight's offset from a band fit's centre [px].

    Returns
    -------
    keep : ndarray of bool, shape (n,)
        The fits whose highlight centroid lies within ``_UNLIT_HL_R`` radii of
        its place (dim, not another ball's) and with no found ball within
        ``_UNLIT_FREE_R`` radii.
    """
    xy = np.asarray(xy, float).reshape(-1, 2)
    hc = np.asarray(hc, float).reshape(-1, 2)
    found_xy = np.asarray(found_xy, float).reshape(-1, 2)
    off = np.hypot(*(hc - xy - np.asarray(hl_off, float)).T)
    keep = off <= _UNLIT_HL_R * r_px  # nan (no highlight at all) is refused
    if len(found_xy) and keep.any():
        d2 = ((xy[:, None, :] - found_xy[None, :, :]) ** 2).sum(axis=2)
        keep &= ~(d2 < (_UNLIT_FREE_R * r_px) ** 2).any(axis=1)
    return keep


__all__ = ["highlight_peaks", "ring_level", "edge_circles", "learn_levels", "outline_samples", "empty_samples",
           "offsets_from", "highlight_offset", "highlight_balls", "dim_balls", "dim_offset",
           "dim_offsets_from", "outline_score", "best_on_grid", "refine_dim", "peak_values", "front_centres",
           "combine_centres", "unlit_fits", "alone_whole", "cut_centres", "spot_samples"]
