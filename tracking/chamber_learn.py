"""Chamber mode: the typical ball's table learned from the clip's own balls.

The table of :mod:`tracking.chamber_fit` is normally the disk model of
:mod:`tracking.refine` fitted to a few isolated balls.  Ray-traced steel (a dark
ball with a pin-point highlight, limb darkening, its shadow on the far wall
beside it) is not what that model describes: the fitted radius grows into the
shadow and the centres follow it.  Here the table is measured instead:

1. every pixel within ``r + margin`` of a ball found in the frame (and no
   nearer than ``r + 1`` px to another) is a sample of the ball's image at
   its offset from the centre; binned by direction (``n_sectors`` sectors)
   and distance (``bin_px``), the median of each bin is the polar profile (a
   shadow falls on some balls' sides only, and a median does not see it);
2. in each sector the edge is where the profile crosses half-way from the
   ring inside (``0.6 .. 0.9 r``) to the ring outside (``r + 2 .. r + 3.5``);
   sectors without contrast there (the shadow's side), or without a clean
   step there (the level back and forth around the crossing) are left out; a circle
   ``e = R + dx cos t + dy sin t`` fitted to the edges gives the radius and
   the offset of the centres used from the edge circle's centre, by which
   every centre is moved, and the profile is measured again
   (:func:`learn_profile` does both, ``rounds`` times); the longest run of
   sectors the circle leaves out or whose outside is not the wall's usual
   level is the side where shadows fall (``shadow_arc``), which the fits and
   the outlines measured later leave out;
3. the table is the profile less the median outside level, interpolated to
   the fine grid, with its gradient by finite differences
   (:func:`table_from_profile`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def _profile(frame, xy, r, scale, reach, n_sec, bin_px, others, bins=None):
    """Median profile (n_sec, n_bins) (nan where a bin has fewer than 3 samples) and the counts.

    ``bins = (k_lo, k_hi)``: only the samples of the distance bins ``k_lo .. k_hi`` are taken
    (the others stay nan, count 0; their medians are the same as with all bins); default all.
    """
    from .chamber_fit import claim_map

    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    pts = np.ascontiguousarray(np.vstack([xy, others]) if len(others) else xy, dtype=np.float64)
    cnt = np.empty(frame.shape, np.uint8)
    claim_map(frame.shape[0], frame.shape[1], pts, float(r + 1.0), np.ones((1, 1), np.uint8), False, cnt)
    cap = int(len(xy) * (2 * reach + 2) ** 2) + 16
    nb = int(math.ceil(reach / bin_px))
    k_lo, k_hi = (0, nb - 1) if bins is None else (int(bins[0]), int(bins[1]))
    sec = np.empty(cap, np.int64)
    dbin = np.empty(cap, np.int64)
    val = np.empty(cap)
    levels = frame.dtype == np.uint8  # grey levels kept too: the medians by a counting sort
    lev = np.empty(cap if levels else 0, np.int64)
    n = _samples(frame, float(scale), xy, float(reach), float(r + 1.0), cnt, int(n_sec), float(bin_px), nb, k_lo,
                 k_hi, sec, dbin, val, lev)
    prof = np.full(n_sec * nb, np.nan)
    cnt_b = np.zeros(n_sec * nb, np.int64)
    if levels:
        _bin_medians_levels(sec[:n], dbin[:n], lev[:n], float(scale), nb, prof, cnt_b)
    else:
        _bin_medians(sec[:n], dbin[:n], val[:n], nb, prof, cnt_b)
    return prof.reshape(n_sec, nb), cnt_b.reshape(n_sec, nb)


@njit(cache=True, inline="always")
def _bin_keys(sec, dbin, nb, cnt):
    """Each sample's bin ``sec * nb + min(dbin, nb - 1)``, counted into ``cnt`` (length ``n_bins``).

    Returns
    -------
    key : ndarray, shape (n,), int64
        The samples' bins.
    start : ndarray, shape (n_bins + 1,), int64
        Where each bin's samples begin once bucketed by bin (the counts' running sum).
    """
    n = sec.shape[0]
    nk = cnt.shape[0]
    key = np.empty(n, np.int64)
    for i in range(n):
        key[i] = sec[i] * nb + min(dbin[i], nb - 1)
        cnt[key[i]] += 1
    start = np.empty(nk + 1, np.int64)
    start[0] = 0
    for k in range(nk):
        start[k + 1] = start[k] + cnt[k]
    return key, start


@njit(cache=True)
def _bin_medians(sec, dbin, v, nb, prof, cnt):
    """Median of the samples of each bin ``sec * nb + min(dbin, nb - 1)`` into ``prof`` (3 samples at
    least), their number into ``cnt``.

    The samples are first bucketed by bin (a counting sort), then each bin's few
    are sorted alone: the same medians as sorting all samples by bin and value,
    in a fraction of the time (a lexsort of some 10^5 samples costs about 20 ms,
    once per learning round).
    """
    n = v.shape[0]
    nk = prof.shape[0]
    key, start = _bin_keys(sec, dbin, nb, cnt)
    pos = start[:nk].copy()
    buf = np.empty(n)
    for i in range(n):
        buf[pos[key[i]]] = v[i]
        pos[key[i]] += 1
    for k in range(nk):
        m = cnt[k]
        if m >= 3:
            s = buf[start[k]:start[k] + m]
            _insertion_sort(s)
            prof[k] = s[m // 2] if m % 2 == 1 else 0.5 * (s[m // 2 - 1] + s[m // 2])


@njit(cache=True)
def _bin_medians_levels(sec, dbin, lev, scale, nb, prof, cnt):
    """:func:`_bin_medians` of the samples ``lev * scale`` (``lev`` grey levels 0 .. 255): the same medians.

    The samples are ordered by level (a counting sort over the 256 levels),
    then stably by bin (a counting sort over the bins): each bin's samples
    come out in ascending order, with no sort per bin.
    """
    n = lev.shape[0]
    nk = prof.shape[0]
    key, start = _bin_keys(sec, dbin, nb, cnt)
    at = np.zeros(257, np.int64)
    for i in range(n):
        at[lev[i] + 1] += 1
    for g in range(256):
        at[g + 1] += at[g]
    by_lev = np.empty(n, np.int64)
    for i in range(n):
        g = lev[i]
        by_lev[at[g]] = i
        at[g] += 1
    pos = start[:nk].copy()
    buf = np.empty(n, np.int64)
    for q in range(n):
        i = by_lev[q]
        buf[pos[key[i]]] = lev[i]
        pos[key[i]] += 1
    for k in range(nk):
        m = cnt[k]
        if m >= 3:
            s0 = start[k]
            if m % 2 == 1:
                prof[k] = buf[s0 + m // 2] * scale
            else:
                prof[k] = 0.5 * (buf[s0 + m // 2 - 1] * scale + buf[s0 + m // 2] * scale)


@njit(cache=True)
def _insertion_sort(a):
    """Sort ``a`` in place (a bin's few tens of samples: no allocation, few moves)."""
    for i in range(1, a.shape[0]):
        v = a[i]
        j = i - 1
        while j >= 0 and a[j] > v:
            a[j + 1] = a[j]
            j -= 1
        a[j + 1] = v


#: The approximate direction of :func:`_sector` is off by less than 0.00151 rad (|z| <= 1, measured
#: on 4e6 points); a direction this close [rad] to a sector's edge is taken from atan2 instead.
_SECTOR_MARGIN = 0.006


@njit(cache=True, inline="always")
def _sector(dx, dy, n_sec):
    """``int((atan2(dy, dx) / (2 pi) + 1) n_sec) % n_sec``, with atan2 only near a sector's edge.

    The direction is first approximated (the octant's ratio ``z``, |z| <= 1, and
    ``atan z ~ pi/4 z - z (|z| - 1)(0.2447 + 0.0663 |z|)``, Rajan et al. 2006);
    where it lies more than ``_SECTOR_MARGIN`` inside a sector, so does the true
    direction (and atan2's, within an ulp of it): that sector.  Else, and at
    the centre itself, atan2 and the formula decide, as they always did.
    """
    ax = abs(dx)
    ay = abs(dy)
    if ax > 1e-6 or ay > 1e-6:
        if ax >= ay:
            z = dy / dx
            az = abs(z)
            a = 0.7853981633974483 * z - z * (az - 1.0) * (0.2447 + 0.0663 * az)
            t = a if dx > 0.0 else (a + math.pi if dy >= 0.0 else a - math.pi)
        else:
            z = dx / dy
            az = abs(z)
            a = 0.7853981633974483 * z - z * (az - 1.0) * (0.2447 + 0.0663 * az)
            t = (0.5 * math.pi - a) if dy > 0.0 else (-0.5 * math.pi - a)
        u = (t / (2.0 * math.pi) + 1.0) * n_sec
        f = math.floor(u)
        edge = _SECTOR_MARGIN * n_sec / (2.0 * math.pi)  # the margin in sectors
        if edge < u - f < 1.0 - edge:
            return int(f) % n_sec
    t = math.atan2(dy, dx)
    return int((t / (2.0 * math.pi) + 1.0) * n_sec) % n_sec


@njit(cache=True)
def _sectors_plain(dx, dy, n_sec, out):
    """The sector formula of :func:`_sector` through atan2 for every point (its reference)."""
    for i in range(dx.shape[0]):
        t = math.atan2(dy[i], dx[i])
        out[i] = int((t / (2.0 * math.pi) + 1.0) * n_sec) % n_sec


@njit(cache=True)
def _sectors_fast(dx, dy, n_sec, out):
    """:func:`_sector` of every point (tested against :func:`_sectors_plain`)."""
    for i in range(dx.shape[0]):
        out[i] = _sector(dx[i], dy[i], n_sec)


@njit(cache=True)
def _samples(img, scale, xy, reach, excl_r, cnt, n_sec, bin_px, nb, k_lo, k_hi, sec, dbin, val, lev):
    """Samples (sector, distance bin, value) within ``reach`` of every centre of ``xy`` that no other
    centre's disc of ``excl_r`` covers (``cnt``: the claim counts of all centres); returns how many.

    Only samples whose bin ``min(dbin, nb - 1)`` lies in ``k_lo .. k_hi`` are taken (the
    direction is computed for those alone; its sector by :func:`_sector`).  ``lev`` (as long as ``val``, or empty): the
    samples' grey levels as well.
    """
    h, w = img.shape
    e2 = excl_r * excl_r
    n = 0
    cap = val.shape[0]
    with_lev = lev.shape[0] > 0
    for i in range(xy.shape[0]):
        cx = xy[i, 0]
        cy = xy[i, 1]
        for y in range(max(0, int(math.ceil(cy - reach))), min(h - 1, int(math.floor(cy + reach))) + 1):
            dy = y - cy
            for x in range(max(0, int(math.ceil(cx - reach))), min(w - 1, int(math.floor(cx + reach))) + 1):
                dx = x - cx
                d2 = dx * dx + dy * dy
                if d2 >= reach * reach:
                    continue
                c = int(cnt[y, x])
                if d2 < e2:
                    c -= 1
                if c > 0:
                    continue
                db = int(math.sqrt(d2) / bin_px)
                k = min(db, nb - 1)
                if k < k_lo or k > k_hi:
                    continue
                if n >= cap:
                    return n
                sec[n] = _sector(dx, dy, n_sec)
                dbin[n] = db
                val[n] = img[y, x] * scale
                if with_lev:
                    lev[n] = int(img[y, x])
                n += 1
    return n


def _nanmedian(x):
    """``np.nanmedian`` of a short 1-d array with a number in it: the same value, without its
    per-call checks (a sort of the numbers and the middle one, or the mean of the middle two)."""
    v = np.sort(x[~np.isnan(x)])
    m = len(v)
    return v[m // 2] if m % 2 else (v[m // 2 - 1] + v[m // 2]) / 2


def _edge_bins(r, reach, bin_px):
    """The distance bins :func:`_edges` reads (those centred ``0.6 r .. r + 3.5``), a bin more each side.

    ``(k_lo, k_hi)`` for :func:`_profile`'s ``bins``: the rounds of :func:`learn_profile` need the
    edges alone, so the samples inside ``0.6 r`` (a fifth of the disc) are not taken there.
    """
    nb = int(math.ceil(reach / bin_px))
    d = (np.arange(nb) + 0.5) * bin_px
    used = np.flatnonzero((d >= 0.6 * r) & (d <= r + 3.5))
    if len(used) == 0:
        return 0, nb - 1
    return max(int(used[0]) - 1, 0), min(int(used[-1]) + 1, nb - 1)


def _edges(prof, r, bin_px):
    """Per sector: edge radius (nan: no clear edge), contrast (inside less outside level), outside level.

    Compiled (:func:`_edges_kernel`); the same values as :func:`_edges_plain`.
    """
    prof = np.ascontiguousarray(prof, dtype=np.float64)
    n_sec, nb = prof.shape
    edge = np.full(n_sec, np.nan)
    con = np.full(n_sec, np.nan)
    out_lv = np.full(n_sec, np.nan)
    _edges_kernel(prof, float(r), float(bin_px), float(_SHARP_PX), float(_STEP_FRAC), edge, con, out_lv)
    return edge, con, out_lv


@njit(cache=True, inline="always")
def _sorted_median(v, m):
    """Median of the first ``m`` (> 0) values of ``v`` (sorted in place), as :func:`_nanmedian`."""
    s = np.sort(v[:m])
    return s[m // 2] if m % 2 else (s[m // 2 - 1] + s[m // 2]) / 2


@njit(cache=True, inline="always")
def _band_median(p, d, lo, hi, buf):
    """Median of the profile values ``p`` (not nan) whose bin distance ``d`` lies in [lo, hi], px;
    nan if there is none. ``buf`` is scratch of ``p``'s length."""
    m = 0
    for j in range(p.shape[0]):
        if d[j] >= lo and d[j] <= hi and not np.isnan(p[j]):
            buf[m] = p[j]
            m += 1
    return _sorted_median(buf, m) if m else np.nan


@njit(cache=True, inline="always")
def _sign(x):
    """``np.sign`` of a number (not nan): 1, -1 or 0 (also for -0.0)."""
    if x > 0.0:
        return 1
    if x < 0.0:
        return -1
    return 0


@njit(cache=True, error_model="numpy")
def _edges_kernel(prof, r, bin_px, sharp_px, step_frac, edge, con, out_lv):
    """:func:`_edges_plain` on flat loops: ``edge``, ``con``, ``out_lv`` (n_sec,) filled where found."""
    n_sec, nb = prof.shape
    d = np.empty(nb)
    for j in range(nb):
        d[j] = (j + 0.5) * bin_px
    in_lo, in_hi = 0.6 * r, 0.9 * r
    out_lo, out_hi = r + 2.0, r + 3.5
    lo = np.searchsorted(d, 0.8 * r)
    hi = np.searchsorted(d, r + 2.0)
    buf = np.empty(nb)
    for s in range(n_sec):
        p = prof[s]
        a = _band_median(p, d, in_lo, in_hi, buf)
        if np.isnan(a):
            continue
        b = _band_median(p, d, out_lo, out_hi, buf)
        if np.isnan(b):
            continue
        con[s] = a - b
        out_lv[s] = b
        half = 0.5 * (a + b)
        # the crossing nearest the radius, searched from 0.8 r out to r + 2 (the first of the nearest)
        k = -1
        best = np.inf
        for j in range(lo, hi - 1):
            q0 = p[j] - half
            q1 = p[j + 1] - half
            if np.isnan(q0) or np.isnan(q1) or _sign(q0) == _sign(q1):
                continue
            dist = abs(d[j] - r)
            if dist < best:
                best = dist
                k = j
        if k < 0:
            continue
        q0 = p[k] - half
        q1 = p[k + 1] - half
        t = q0 / (q0 - q1)
        e = d[k] + t * bin_px
        if sharp_px > 0:
            clean = True
            for j in range(nb):
                u = (p[j] - a) / (b - a)
                if np.isnan(u):
                    continue
                if d[j] >= in_lo and d[j] <= e - sharp_px and u > step_frac:
                    clean = False
                    break
                if d[j] >= e + sharp_px and d[j] <= out_hi and u < 1.0 - step_frac:
                    clean = False
                    break
            if not clean:
                continue
        edge[s] = e


def _edges_plain(prof, r, bin_px):
    """:func:`_edges` in numpy, sector by sector (the reference of the compiled form)."""
    n_sec, nb = prof.shape
    d = (np.arange(nb) + 0.5) * bin_px
    inner = (d >= 0.6 * r) & (d <= 0.9 * r)
    outer = (d >= r + 2.0) & (d <= r + 3.5)
    edge = np.full(n_sec, np.nan)
    con = np.full(n_sec, np.nan)
    out_lv = np.full(n_sec, np.nan)
    for s in range(n_sec):
        p = prof[s]
        if np.isnan(p[inner]).all() or np.isnan(p[outer]).all():
            continue
        a, b = _nanmedian(p[inner]), _nanmedian(p[outer])
        con[s] = a - b
        out_lv[s] = b
        half = 0.5 * (a + b)
        # the crossing nearest the radius, searched from 0.8 r out to r + 2
        lo, hi = np.searchsorted(d, 0.8 * r), np.searchsorted(d, r + 2.0)
        q = p[lo:hi] - half
        ok = ~np.isnan(q)
        idx = np.flatnonzero(ok[:-1] & ok[1:] & (np.sign(q[:-1]) != np.sign(q[1:])))
        if len(idx) == 0:
            continue
        k = idx[np.argmin(np.abs(d[lo + idx] - r))]
        t = q[k] / (q[k] - q[k + 1])
        e = d[lo + k] + t * bin_px
        if _SHARP_PX > 0:
            # a clean step only: within _SHARP_PX of the crossing the profile is at the inside's
            # level (less _STEP_FRAC of the contrast) inside, at the outside's beyond (else
            # a shadow or a neighbour lies there on many balls, and the crossing is theirs)
            u = (p - a) / (b - a)
            ins = (d >= 0.6 * r) & (d <= e - _SHARP_PX) & ~np.isnan(u)
            out = (d >= e + _SHARP_PX) & (d <= r + 3.5) & ~np.isnan(u)
            if (u[ins] > _STEP_FRAC).any() or (u[out] < 1.0 - _STEP_FRAC).any():
                continue
        edge[s] = e
    return edge, con, out_lv


#: A sector's outside level may differ from the median of the sectors' by this fraction of the
#: contrast, ...
_OUT_TOL = 0.15
#: ... and its edge from the fitted circle by this much [px] (else the worst is left out, and
#: the circle fitted again).
_EDGE_TOL_PX = 0.15
#: A sector's edge counts only if the profile is within ``_STEP_FRAC`` of the contrast of the
#: inside's level from ``0.6 r`` to ``_SHARP_PX`` [px] inside the crossing, and of the outside's
#: from ``_SHARP_PX`` beyond it to ``r + 3.5`` (a clean step: where many balls have a shadow or
#: a neighbour just beyond their rim, the median profile crosses the half level more than once,
#: and the crossing nearest a wrong radius estimate is not the ball's).
_SHARP_PX = 1.0
_STEP_FRAC = 0.25
#: The shadow side (``shadow_arc``) also takes the sectors the edge circle leaves out.  Every
#: outline the tracker draws later (the band fits' pixels, :func:`tracking.chamber_front.edge_circles`'
#: rays) then leaves out the side where a clean edge is not the rule; with only the sectors whose
#: median outside level is off, a shadow on half the balls was seen by nobody and the outlines of
#: those balls leaned into it (POV-Ray front-lit seed 7: centres (+0.08, +0.10) px off, towards
#: the shadows' side).
_ARC_UNUSED = True
#: The edge circle needs clean edges in at least this share of the sectors (rounded up: 7 of 16).
#: Balls in heaps against the drum's rim have neighbours and shadows below and beside them: on
#: the POV-Ray front-lit clips of simulator seeds 109 and 110 the median profile has a clean step
#: in 7 of the 16 sectors only, and with half required the learning refused the frame and the
#: model's table (its radius 0.3-0.6 px too large) found 31-44 % of the balls.
_MIN_EDGE_SHARE = 0.4


def learn_profile(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0,
                  others: np.ndarray | None = None, margin_px: float = 4.0, n_sectors: int = 16,
                  bin_px: float = 0.1, rounds: int = 5, min_contrast_frac: float = 0.5,
                  min_sectors: int | None = None):
    """Polar median profile of the balls at ``xy``, re-centred on their edge circle.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    xy : ndarray, shape (n, 2)
        Centres [px] of balls found in ``frame`` (a few tenths of a pixel to a
        pixel off is fine: the edge circle corrects a common offset).
    r_px : float
        Radius estimate [px].
    scale : float
        Multiplies sample values.
    others : ndarray, shape (m, 2), optional
        Further centres [px] whose discs are left out of the samples.
    margin_px : float
        The profile reaches ``r_px + margin_px``.
    n_sectors : int
        Directions of the profile (>= 8).
    bin_px : float
        Distance bins [px].
    rounds : int
        Re-centrings on the edge circle.
    min_contrast_frac : float
        A sector's edge counts if its contrast has the sign of the median
        contrast and at least this fraction of its magnitude.
    min_sectors : int, optional
        The least number of sectors with a clean edge the edge circle is
        fitted to (default ``_MIN_EDGE_SHARE`` of ``n_sectors``, rounded up,
        at least 3).

    Returns
    -------
    dict or None
        ``profile`` (n_sectors, n_bins) [scaled units], ``bin_px``, ``r_px``
        (the edge circle's radius), ``offset_px`` (total shift applied to the
        centres), ``background`` (median outside level), ``sectors_used``,
        ``shadow_arc`` (``(ux, uy, half_angle_rad)`` of the longest run of sectors
        whose outside is not the far wall's usual level or that the edge circle
        leaves out, half a sector wider on each side, at most half the circle, or None: the argument of
        :func:`tracking.chamber_fit.fit_balls`);
        None when fewer than ``min_sectors`` sectors show an edge.
    """
    if n_sectors < 8:
        raise ValueError(f"n_sectors={n_sectors}: need at least 8")
    least = max(3, math.ceil(_MIN_EDGE_SHARE * n_sectors)) if min_sectors is None else int(min_sectors)
    if not 3 <= least <= n_sectors:
        raise ValueError(f"min_sectors={min_sectors}: need 3 .. n_sectors ({n_sectors})")
    # the worst sectors are left out of the circle only while more than half of them remain
    floor = max(least, n_sectors // 2)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    oth = np.zeros((0, 2)) if others is None else np.asarray(others, dtype=np.float64).reshape(-1, 2)
    r = float(r_px)
    shift = np.zeros(2)
    theta = (np.arange(n_sectors) + 0.5) * 2 * math.pi / n_sectors
    prof = None
    used = None
    for _ in range(max(1, int(rounds))):
        reach = r + margin_px
        prof, _ = _profile(frame, xy + shift, r, scale, reach, n_sectors, bin_px, oth,
                           bins=_edge_bins(r, reach, bin_px))
        edge, con, out_lv = _edges(prof, r, bin_px)
        good = ~np.isnan(edge) & ~np.isnan(con)
        if good.sum() < least:
            return None
        med = np.median(con[good])
        # a sector whose outside is not the far wall's usual level (a shadow there, on some
        # balls at some distance) has no clean edge
        bg_all = np.median(out_lv[good])
        good &= (np.sign(con) == np.sign(med)) & (np.abs(con) >= min_contrast_frac * abs(med)) \
            & (np.abs(out_lv - bg_all) <= _OUT_TOL * abs(med))
        if good.sum() < least:
            return None
        while True:
            # the circle through the edges; the worst sector goes while it is off by more than
            # the tolerance (next to a shadow the edge is the shadow's)
            A = np.column_stack([np.ones(good.sum()), np.cos(theta[good]), np.sin(theta[good])])
            (R, dx, dy), *_ = np.linalg.lstsq(A, edge[good], rcond=None)
            res = np.where(good, np.abs(edge - (R + dx * np.cos(theta) + dy * np.sin(theta))), -1.0)
            worst = int(np.argmax(res))
            if res[worst] <= _EDGE_TOL_PX or good.sum() <= floor:
                break
            good[worst] = False
        shift += (dx, dy)
        r = float(R)
        used = good
        if math.hypot(dx, dy) < 0.02:
            break
    reach = r + margin_px
    prof, _ = _profile(frame, xy + shift, r, scale, reach, n_sectors, bin_px, oth)
    nb = prof.shape[1]
    d = (np.arange(nb) + 0.5) * bin_px
    outer = (d >= r + 2.0) & (d <= r + 3.5)
    bg = float(np.nanmedian(prof[used][:, outer]))
    _, con, out_lv = _edges(prof, r, bin_px)
    med = np.nanmedian(con[used])
    shadow = ~np.isnan(out_lv) & (np.abs(out_lv - np.median(out_lv[used])) > _OUT_TOL * abs(med))
    if _ARC_UNUSED:
        # and the sectors the edge circle does not rest on: no clean step there on the typical
        # ball (a shadow beside the rim on some balls and not on others leaves the median
        # outside level near the wall's, but the step is not clean), or the edge off the circle
        shadow |= ~used
    return {"profile": prof, "bin_px": float(bin_px), "r_px": r, "offset_px": shift, "background": bg,
            "sectors_used": used, "shadow_arc": _arc(shadow, theta)}


def _arc(shadow, theta):
    """The longest circular run of ``shadow`` sectors as ``(ux, uy, half_angle_rad)`` (None: no run, or
    every sector; of a run longer than half the circle its middle half)."""
    m = len(shadow)
    if not shadow.any() or shadow.all():
        return None
    # start the scan just after a sector without shadow, so no run wraps
    k0 = int(np.flatnonzero(~shadow)[0]) + 1
    best, run = [], []
    for j in range(m):
        s = (k0 + j) % m
        if shadow[s]:
            run.append(s)
            if len(run) > len(best):
                best = list(run)
        else:
            run = []
    if len(best) > m // 2:
        # more than half the outline without a clean edge (balls in heaps): its middle half is
        # left out, so that every fit still rests on half the outline
        cut = (len(best) - m // 2) // 2
        best = best[cut:cut + m // 2]
    ux, uy = np.cos(theta[best]).sum(), np.sin(theta[best]).sum()
    half = min((len(best) / 2 + 0.5) * 2 * math.pi / m, math.pi / 2)
    return float(ux), float(uy), float(half)


@njit(cache=True)
def _interpolate(prof, g, t, bin_px, val):
    """The profile ``prof`` (n_sec, nb) at the grid points ``(g[j], g[i])`` (direction ``t[i, j]``) into
    ``val[i, j]``: linear in distance and (circularly) in direction, 0 beyond the last bin; the
    arithmetic of :func:`_interpolate_plain`, point by point (the same values, without its temporaries)."""
    n_sec, nb = prof.shape
    n = g.shape[0]
    lim = (nb - 0.5) * bin_px
    for i in range(n):
        for j in range(n):
            d = math.hypot(g[j], g[i])
            if d > lim:
                val[i, j] = 0.0
                continue
            fs = (t[i, j] / (2 * math.pi) * n_sec - 0.5) % n_sec  # sector centres at (s + 0.5) 2 pi / n_sec
            fl = math.floor(fs)
            s0 = int(fl) % n_sec
            s1 = (s0 + 1) % n_sec
            a = fs - fl
            fd = min(max(d / bin_px - 0.5, 0.0), nb - 1.0)
            d0 = int(math.floor(fd))
            d1 = min(d0 + 1, nb - 1)
            b = fd - d0
            val[i, j] = ((1 - a) * ((1 - b) * prof[s0, d0] + b * prof[s0, d1])
                         + a * ((1 - b) * prof[s1, d0] + b * prof[s1, d1]))


def _interpolate_plain(prof, g, t, bin_px):
    """:func:`_interpolate` in numpy, on whole arrays (the reference of the compiled form)."""
    n_sec, nb = prof.shape
    u, v = np.meshgrid(g, g)
    d = np.hypot(u, v)
    fs = (t / (2 * math.pi) * n_sec - 0.5) % n_sec
    s0 = np.floor(fs).astype(int) % n_sec
    s1 = (s0 + 1) % n_sec
    a = fs - np.floor(fs)
    fd = np.clip(d / bin_px - 0.5, 0, nb - 1)
    d0 = np.floor(fd).astype(int)
    d1 = np.minimum(d0 + 1, nb - 1)
    b = fd - d0
    val = ((1 - a) * ((1 - b) * prof[s0, d0] + b * prof[s0, d1])
           + a * ((1 - b) * prof[s1, d0] + b * prof[s1, d1]))
    val[d > (nb - 0.5) * bin_px] = 0.0
    return val


def table_from_profile(learned: dict, *, margin_px: float = 4.0, step_px: float = 0.125):
    """The fine table of :func:`tracking.chamber_fit.build_template` from a learned profile.

    The profile less its background, smoothed a little (a bin along the
    distance, neighbouring sectors), interpolated linearly in distance and
    (circularly) in direction; nan bins take the sector's nearest value, then
    the other sectors' median.  The gradient is the central difference on the
    fine grid.

    Returns
    -------
    (table, half_px, step_px)
        As :func:`tracking.chamber_fit.build_template`.
    """
    prof = np.array(learned["profile"], dtype=np.float64) - learned["background"]
    n_sec, nb = prof.shape
    bin_px = learned["bin_px"]
    # fill gaps: the median over the sectors at that distance, then 0 (outside)
    col = np.nanmedian(np.where(np.isnan(prof).all(axis=0, keepdims=True), 0.0, prof), axis=0)
    prof = np.where(np.isnan(prof), col[None, :], prof)
    prof = np.nan_to_num(prof)
    # smooth: [1 2 1] / 4 along distance and along direction (circular)
    pd_ = np.pad(prof, ((0, 0), (1, 1)), mode="edge")
    prof = 0.25 * pd_[:, :-2] + 0.5 * pd_[:, 1:-1] + 0.25 * pd_[:, 2:]
    prof = 0.25 * np.roll(prof, 1, axis=0) + 0.5 * prof + 0.25 * np.roll(prof, -1, axis=0)
    r = learned["r_px"]
    half = float(math.ceil((r + margin_px) / step_px) * step_px)
    n = int(round(2 * half / step_px)) + 1
    g = -half + np.arange(n) * step_px
    u, v = np.meshgrid(g, g)  # first index y
    t = np.arctan2(v, u)  # numpy's (a compiled atan2 differs from it in the last bit)
    val = np.empty((n, n))
    _interpolate(np.ascontiguousarray(prof), g, t, float(bin_px), val)
    gy, gx = np.gradient(val, step_px)
    tab = np.empty((n, n, 3), np.float32)
    tab[..., 0] = val
    tab[..., 1] = gx
    tab[..., 2] = gy
    return tab, half, float(step_px)


__all__ = ["learn_profile", "table_from_profile"]
