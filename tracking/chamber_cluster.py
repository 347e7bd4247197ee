"""Chamber mode, silhouettes (backlit balls): balls in clusters of three or more overlapping discs.

Balls pressed against the drum's wall pile up along the viewing axis: their
silhouettes form dark clusters of three to six overlapping discs.  The
single-ball fits (:mod:`tracking.chamber_fit`) see too little of any one
ball's band there, and the pair model (:mod:`tracking.chamber_silhouette`)
explains two discs, not more: a cluster keeps one or two detections, and a
ball whose outline shows plainly beside them (an arc of the cluster's edge no
detection's disc explains) is missed.

Here, after the frame's single and pair fits, the dark pixels no detection's
disc covers are grouped into patches (:func:`uncovered_patches`).  A patch
of at least ``_SEED_AREA`` pixels gets a new ball where a disc of the ball's
radius covers most of it while lying inside the dark (:func:`seed_centre`:
the distance to the light at least ``r - _SEED_SLACK``; outside the drum counts
as dark, a ball at the rim has no light beyond it).  Then the new ball and the
detections overlapping it are fitted jointly as the union of their discs,

    I(x) = b + bx (x - x0) + by (y - y0) + G [1 - prod_k (1 - U_k(x))],

every centre free and the farther detections whose discs reach the pixels held
(:func:`fit_cluster`; ``U`` as in :mod:`tracking.chamber_silhouette`, with
Tukey weights where something else is in the pixels: a blade).  The new ball
is kept if the fit converged with a residual below the tracker's limit and
well below that of the same fit without it, its own band (inside its disc,
outside every other) and its outline against the light (just outside its
disc, outside every other) are explained, its band is at the ball's level (a
disc laid on a blade is lighter), and its centre is inside the drum and on no
other detection.  A patch is seeded again while enough of it is left.

Nothing is learned or set per clip: the level and background come from the
frame's detections, the residual limit and noise from the tracker.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .chamber_fit import _wide
from .chamber_silhouette import _look3, _look3_at, normal_sums as _sums
from .linsolve import damp, eliminate, take_trial
from .patch_labels import DISC_REACH_PX, _paint_discs, label_patches, paint_discs, reduced_mask

#: A patch of uncovered dark pixels seeds a ball if at least this many pixels (of the frame)
#: remain after an erosion by one pixel (the slivers along a detection's blurred edge go).
_SEED_AREA = 40
#: A seed's disc lies in the dark: its centre at least ``r - _SEED_SLACK`` [px] from the light.
_SEED_SLACK = 2.0
#: The patches are found on a copy of the frame reduced by this factor.
_PATCH_DOWN = 2
#: Patches larger than this many discs, or longer than this many radii, are blades or the hub
#: (a blade of the POV-Ray mill is 14 radii long, its hub 36 discs; a heap of half a dozen
#: balls against the drum's rim, with a few hidden behind, fits within these).
_PATCH_MAX_AREA = 12.0
_PATCH_MAX_LONG = 10.0
#: Detections within this many radii of a seed are fitted with it (free); those within
#: ``_HOLD_RADII`` are held (their discs are in the model, their centres fixed).
_FREE_RADII = 2.0
_HOLD_RADII = 4.0
#: At most this many free balls in one cluster fit.
_MAX_FREE = 7
#: Seeds per patch (a heap may hold half a dozen missing balls; they are fitted together, and
#: each one modelled explains the outline of the others: seeded a few at a time, the fit of
#: a heap's first seeds has the next balls' dark where their outline should be light).
_PER_PATCH = _MAX_FREE
#: Gauss-Newton iterations of a cluster fit, per round (two rounds: pixels taken again).
_ITER = 6
#: The fit with the new ball must leave less than this fraction of the rms without it.
_BETTER = 0.5
#: Own band and outline tests (as the pair fits').
_SHARE = 0.8
_OUTLINE = 0.6
_OUTLINE_MIN = 10
_EXCESS = 0.05
#: A new ball may move this far [radii] from its seed; a free detection half as far.
_SHIFT = 0.6

_MAXK = 8  # free balls a kernel call handles


@njit(cache=True)
def _gather(img, scale, mask, use_mask, p, k, fixed, r_in, r_out, xs, ys, vs, hold):
    """Pixels within ``r_out`` of a free centre, not within ``r_in`` of any centre (checkerboard);
    ``hold[t]``: the light the held balls let through at each pixel."""
    h, w = img.shape
    x_lo = 1e30
    x_hi = -1e30
    y_lo = 1e30
    y_hi = -1e30
    for j in range(k):
        x_lo = min(x_lo, p[2 * j])
        x_hi = max(x_hi, p[2 * j])
        y_lo = min(y_lo, p[2 * j + 1])
        y_hi = max(y_hi, p[2 * j + 1])
    xa = max(0, int(math.ceil(x_lo - r_out)))
    xb = min(w - 1, int(math.floor(x_hi + r_out)))
    ya = max(0, int(math.ceil(y_lo - r_out)))
    yb = min(h - 1, int(math.floor(y_hi + r_out)))
    ro2 = r_out * r_out
    ri2 = r_in * r_in
    cap = xs.shape[0]
    n = 0
    for y in range(ya, yb + 1):
        for x in range(xa + ((xa + y) & 1), xb + 1, 2):
            near = False
            inner = False
            for j in range(k):
                d2 = (x - p[2 * j]) ** 2 + (y - p[2 * j + 1]) ** 2
                if d2 < ri2:
                    inner = True
                    break
                if d2 <= ro2:
                    near = True
            if inner or not near:
                continue
            for j in range(fixed.shape[0]):
                if (x - fixed[j, 0]) ** 2 + (y - fixed[j, 1]) ** 2 < ri2:
                    inner = True
                    break
            if inner:
                continue
            if use_mask and mask[y, x] == 0:
                continue
            if n >= cap:
                return n
            xs[n] = x
            ys[n] = y
            vs[n] = img[y, x] * scale
            n += 1
    return n


@njit(cache=True)
def _hold_light(xs, ys, n, fixed, tab, half, inv_step, tc, hold):
    """``hold[t]``: the light the held balls ``fixed`` let through at pixel ``t``.

    A ball further than ``half + 1`` px from the pixel along x or y is off its
    table there (more than a table cell beyond its edge: the look-up is 0, its
    factor exactly 1), so it is left out of the product without a look-up.
    """
    reach = half + 1.0
    for t in range(n):
        f = 1.0
        for j in range(fixed.shape[0]):
            dx = xs[t] - fixed[j, 0]
            dy = ys[t] - fixed[j, 1]
            if abs(dx) > reach or abs(dy) > reach:
                continue
            u = _look3(tab, half, inv_step, dx, dy)[0] / tc
            f *= 1.0 - u
        hold[t] = f


@njit(cache=True)
def _hold_light_plain(xs, ys, n, fixed, tab, half, inv_step, tc, hold):
    """:func:`_hold_light` with every held ball looked up at every pixel (the reference of its test)."""
    for t in range(n):
        f = 1.0
        for j in range(fixed.shape[0]):
            u = _look3(tab, half, inv_step, xs[t] - fixed[j, 0], ys[t] - fixed[j, 1])[0] / tc
            f *= 1.0 - u
        hold[t] = f


@njit(cache=True)
def _normal(p, k, xs, ys, vs, wt, hold, n, x0, y0, tab, half, inv_step, tc, a, b, res, drop, want, jac, sums=True):
    """Normal equations of the union model (ball ``drop`` left out if >= 0); the sum of squares.

    ``jac`` (2 k + 5, >= n): scratch for the Jacobian's rows (and one weighted) when ``want``,
    whose products are summed row by row (:func:`_sums`); ``sums`` False: the rows are left in
    ``jac``, ``a`` and ``b`` untouched (the caller sums them if it needs them).
    """
    npar = 2 * k + 4
    g = p[2 * k + 1]
    u = np.empty(_MAXK)
    gx = np.empty(_MAXK)
    gy = np.empty(_MAXK)
    act = np.empty(_MAXK, np.int64)  # the balls on the table at the pixel (the others' factors are 1)
    # the pixels are on the integer grid: where the table's step divides a pixel, every pixel falls
    # at the same fraction of a table cell (per ball), and its cell is an integer offset
    kst = int(inv_step)
    fixed = kst == inv_step
    cell = np.empty((_MAXK, 2), np.int64)
    frac = np.empty((_MAXK, 2))
    for j in range(k):
        for c in range(2):
            fc = (half - p[2 * j + c]) * inv_step
            cell[j, c] = int(math.floor(fc))
            frac[j, c] = fc - cell[j, c]
    ss = 0.0
    nt = tab.shape[0]
    z = 0.0 / tc  # a table value of 0 over the centre level (-0.0: the level is negative)
    for t in range(n):
        xt = xs[t]
        yt = ys[t]
        kx = kst * int(xt)
        ky = kst * int(yt)
        prod = hold[t]
        na = 0
        for j in range(k):
            if j == drop:
                u[j] = 0.0
                gx[j] = 0.0
                gy[j] = 0.0
                continue
            if fixed:
                ix = cell[j, 0] + kx
                iy = cell[j, 1] + ky
                if ix < 0 or iy < 0 or ix >= nt - 1 or iy >= nt - 1:
                    # off the table (its look-up is 0, 0, 0): the same quotients without dividing
                    u[j] = z
                    gx[j] = z
                    gy[j] = z
                    continue  # (its factor 1 - z is 1: the product is the same without it)
                v0, v1, v2 = _look3_at(tab, ix, iy, frac[j, 0], frac[j, 1])
            else:
                v0, v1, v2 = _look3(tab, half, inv_step, xt - p[2 * j], yt - p[2 * j + 1])
            u[j] = v0 / tc
            gx[j] = v1 / tc
            gy[j] = v2 / tc
            prod *= 1.0 - u[j]
            act[na] = j
            na += 1
        s = 1.0 - prod
        ux = xt - x0
        uy = yt - y0
        r = vs[t] - (p[2 * k] + p[2 * k + 2] * ux + p[2 * k + 3] * uy + g * s)
        res[t] = r
        wq = wt[t]
        ss += wq * r * r
        if not want:
            continue
        # the Jacobian's column of this pixel: the centres of the balls whose table reaches it
        # (most pixels see two or three of the cluster's balls; the others' entries are 0), the
        # four levels; a pixel of weight 0 adds nothing to the sums
        for j in range(k):
            if gx[j] == 0.0 and gy[j] == 0.0:
                jac[2 * j, t] = 0.0
                jac[2 * j + 1, t] = 0.0
                continue
            # the light the others let through at this pixel: prod over the rest
            rest = hold[t]
            for e in range(na):
                q = act[e]
                if q != j:
                    rest *= 1.0 - u[q]
            jac[2 * j, t] = -g * rest * gx[j]
            jac[2 * j + 1, t] = -g * rest * gy[j]
        jac[2 * k, t] = 1.0
        jac[2 * k + 1, t] = s
        jac[2 * k + 2, t] = ux
        jac[2 * k + 3, t] = uy
    if not want or not sums:
        return ss
    _sums(jac, wt, res, n, npar, a, b)
    return ss


@njit(cache=True)
def _lm(p, k, xs, ys, vs, wt, hold, n, x0, y0, tab, half, inv_step, tc, max_iter, max_step, res):
    npar = 2 * k + 4
    a = np.empty((npar, npar))
    b = np.empty(npar)
    at = np.empty((npar, npar))
    bt = np.empty(npar)
    m = np.empty((npar, npar + 1))
    step = np.empty(npar)
    trial = np.empty(npar)
    rt = np.empty(n)
    jac = np.empty((npar + 1, n))
    lam = 1e-3
    ss = _normal(p, k, xs, ys, vs, wt, hold, n, x0, y0, tab, half, inv_step, tc, a, b, res, -1, True, jac)
    it = 0
    while it < max_iter:
        big = damp(a, b, lam, npar, m)
        if not eliminate(m, npar, 1e-13 * big + 1e-300, step):
            lam *= 10.0
            if lam > 1e6:
                return ss, False
            continue
        sh = 0.0
        for i in range(2 * k):
            sh = max(sh, abs(step[i]))
        f = max_step / sh if sh > max_step else 1.0
        for i in range(npar):
            trial[i] = p[i] + f * step[i]
        # a trial's Jacobian rows are summed into normal equations only once it is taken, and not
        # at all when its step is this short (taken, it ends the fit; refused, the equations at
        # ``p`` are used next) or on the last pass: its sum of squares and residuals suffice
        last = f * sh < 0.02
        want = it + 1 < max_iter and not last
        ss_t = _normal(trial, k, xs, ys, vs, wt, hold, n, x0, y0, tab, half, inv_step, tc, at, bt, rt, -1,
                       want, jac, False)
        it += 1
        if ss_t <= ss:
            if last:
                for i in range(npar):
                    p[i] = trial[i]
                for t in range(n):
                    res[t] = rt[t]
                ss = ss_t
                break
            if want:
                _sums(jac, wt, rt, n, npar, at, bt)
            take_trial(p, trial, a, at, b, bt, res, rt, npar, n)
            ss = ss_t
            lam = max(lam * 0.3, 1e-7)
        else:
            lam *= 10.0
            if lam > 1e6:
                break
    return ss, True


@njit(cache=True)
def fit_cluster_kernel(img, scale, mask, use_mask, tab, half, step, tc, r, inner_frac, outer, noise,
                       free, fixed, bg, level, p, stats, first=0):
    """Fit ``free`` (k, 2) centres jointly with ``fixed`` (m, 2) held; see :func:`fit_cluster`.

    ``p`` (2k + 4) receives the parameters (centres, b, G, bx, by); ``stats``
    (k, 6): per free ball from ``first`` on (the rows before are left as they
    are) own pixels, their explained share, outline pixels, their explained
    share, mean residual in the own band over |G|, and the rms of the same fit
    without that ball (held parameters).  Returns
    ``(ok, rms, n_weighted)``.
    """
    k = free.shape[0]
    inv_step = 1.0 / step
    r_in = inner_frac * r
    r_out = r + outer
    cap = int(k * 2.0 * (r_out + 1.0) * (r_out + 1.0) * 2.0) + 64
    xs = np.empty(cap)
    ys = np.empty(cap)
    vs = np.empty(cap)
    wt = np.empty(cap)
    hold = np.empty(cap)
    res = np.empty(cap)
    for j in range(k):
        p[2 * j] = free[j, 0]
        p[2 * j + 1] = free[j, 1]
    p[2 * k] = bg
    p[2 * k + 1] = level
    p[2 * k + 2] = 0.0
    p[2 * k + 3] = 0.0
    x0 = 0.0
    y0 = 0.0
    for j in range(k):
        x0 += free[j, 0] / k
        y0 += free[j, 1] / k
    ok = True
    n = 0
    ss = 0.0
    for rnd in range(2):
        n = _gather(img, scale, mask, use_mask, p, k, fixed, r_in, r_out, xs, ys, vs, hold)
        if n < 8 * k + 20:
            return False, np.nan, 0.0
        _hold_light(xs, ys, n, fixed, tab, half, inv_step, tc, hold)
        for t in range(n):
            wt[t] = 1.0
        ss, ok = _lm(p, k, xs, ys, vs, wt, hold, n, x0, y0, tab, half, inv_step, tc, _ITER, 0.3 * r, res)
        if not ok:
            return False, np.nan, 0.0
    sw = float(n)
    if noise > 0.0:
        c1 = 4.685 * noise
        n_out = 0
        for t in range(n):
            if abs(res[t]) > c1:
                n_out += 1
        if n_out > 0.02 * n:
            for stage in range(2):
                c = c1 * (3.0, 1.0)[stage]
                for t in range(n):
                    u = res[t] / c
                    wt[t] = (1.0 - u * u) ** 2 if abs(u) < 1.0 else 0.0
                ss, ok = _lm(p, k, xs, ys, vs, wt, hold, n, x0, y0, tab, half, inv_step, tc, 2, 0.3 * r, res)
                if not ok:
                    return False, np.nan, 0.0
            sw = 0.0
            ss = 0.0
            for t in range(n):
                u = res[t] / c1
                wq = (1.0 - u * u) ** 2 if abs(u) < 1.0 else 0.0
                wt[t] = wq
                sw += wq
                ss += wq * res[t] * res[t]
    if sw <= 0.0:
        return False, np.nan, 0.0
    lo2 = (r - 0.5) ** 2
    hi2 = (r + 0.5) ** 2
    dummy_a = np.empty((1, 1))
    dummy_b = np.empty(1)
    rt = np.empty(n)
    for j in range(first, k):
        cx = p[2 * j]
        cy = p[2 * j + 1]
        n_own = 0
        w_own = 0.0
        r_own = 0.0
        n_ol = 0
        w_ol = 0.0
        for t in range(n):
            d2 = (xs[t] - cx) ** 2 + (ys[t] - cy) ** 2
            if d2 > r_out * r_out:
                continue
            alone = True
            for q in range(k):
                if q != j and (xs[t] - p[2 * q]) ** 2 + (ys[t] - p[2 * q + 1]) ** 2 <= hi2:
                    alone = False
                    break
            if alone:
                for q in range(fixed.shape[0]):
                    if (xs[t] - fixed[q, 0]) ** 2 + (ys[t] - fixed[q, 1]) ** 2 <= hi2:
                        alone = False
                        break
            if not alone:
                continue
            if d2 < lo2:
                n_own += 1
                w_own += wt[t]
                r_own += res[t]
            elif d2 > hi2:
                n_ol += 1
                w_ol += wt[t]
        stats[j, 0] = n_own
        stats[j, 1] = w_own / n_own if n_own > 0 else np.nan
        stats[j, 2] = n_ol
        stats[j, 3] = w_ol / n_ol if n_ol > 0 else np.nan
        stats[j, 4] = r_own / n_own / abs(p[2 * k + 1]) if n_own > 0 and p[2 * k + 1] != 0.0 else np.nan
        # the same pixels and weights without this ball (the rest as fitted)
        ss0 = _normal(p, k, xs, ys, vs, wt, hold, n, x0, y0, tab, half, inv_step, tc, dummy_a, dummy_b, rt, j,
                      False, dummy_a)
        stats[j, 5] = math.sqrt(ss0 / sw)
    # the background at the cluster's middle
    p[2 * k] += 0.0
    return ok, math.sqrt(ss / sw), sw


def fit_cluster(frame, free, template, *, r_px, scale=1.0, mask=None, fixed=None, bg=0.0, level=-1.0,
                inner_frac=0.6, outer_px=2.5, noise=0.0, first=0):
    """Fit ``free`` balls jointly as the union of their silhouettes, ``fixed`` ones held.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    free : ndarray, shape (k, 2)
        Start centres [px] of the balls fitted (1 <= k <= 8).
    template : tuple
        :func:`tracking.chamber_fit.build_template`'s table of the ball (a dark silhouette).
    r_px : float
        Ball radius [px].
    scale : float
        Multiplies sample values.
    mask : ndarray of uint8, shape (H, W), optional
        Pixels where it is 0 are left out.
    fixed : ndarray, shape (m, 2), optional
        Centres [px] of balls held where they are (their discs block light in the model).
    bg, level : float
        Start background and the ball's level above it in its middle (scaled units).
    inner_frac, outer_px : float
        Pixels within ``inner_frac * r_px`` of a centre, and farther than
        ``r_px + outer_px`` from every free centre, are left out.
    noise : float
        Noise of the samples (scaled units); > 0: Tukey-weighted refits where residuals stand out.
    first : int
        The per-ball figures are computed for balls ``first..`` only (NaN before).

    Returns
    -------
    dict or None
        None if the fit failed; else ``xy`` (k, 2) [px], ``bg``, ``level``,
        ``rms`` (scaled units), ``n`` (weighted pixels) and per ball ``n_own``,
        ``share_own``, ``n_out``, ``share_out``, ``excess`` and ``rms_without``.
    """
    tab, half, step = template
    tc = float(tab[int(round(half / step)), int(round(half / step)), 0])
    if not tc < 0.0:
        raise ValueError(f"template: level {tc!r} in the middle; fit_cluster needs a dark silhouette (level < 0)")
    fr = np.ascontiguousarray(np.asarray(free, np.float64).reshape(-1, 2))
    k = len(fr)
    if not 1 <= k <= _MAXK:
        raise ValueError(f"free: {k} balls; fit_cluster fits 1 to {_MAXK}")
    fx = np.zeros((0, 2)) if fixed is None else np.ascontiguousarray(np.asarray(fixed, np.float64).reshape(-1, 2))
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    use_mask = mask is not None
    m = np.ascontiguousarray(mask, dtype=np.uint8) if use_mask else np.ones((1, 1), np.uint8)
    p = np.empty(2 * k + 4)
    stats = np.full((k, 6), np.nan)
    # the table read as float64 (the same values, spared a conversion per look-up), the copy the pair
    # and single fits read: one table in the cache
    ok, rms, sw = fit_cluster_kernel(frame, float(scale), m, use_mask, _wide(tab), float(half), float(step), tc,
                                     float(r_px), float(inner_frac), float(outer_px), float(noise), fr, fx, float(bg),
                                     float(level), p, stats, int(first))
    if not ok:
        return None
    return {"xy": p[:2 * k].reshape(k, 2).copy(), "bg": float(p[2 * k]), "level": float(p[2 * k + 1]),
            "grad": (float(p[2 * k + 2]), float(p[2 * k + 3])), "rms": float(rms), "n": float(sw),
            "n_own": stats[:, 0].copy(), "share_own": stats[:, 1].copy(), "n_out": stats[:, 2].copy(),
            "share_out": stats[:, 3].copy(), "excess": stats[:, 4].copy(), "rms_without": stats[:, 5].copy()}


def _dark(img, thr, scale):
    """uint8 0/1: samples darker than ``thr`` (scaled units)."""
    if img.dtype == np.uint8 or img.dtype == np.uint16:
        return (img < math.ceil(thr / scale)).view(np.uint8)
    return (img * np.float32(scale) < thr).view(np.uint8)


def _paint(img, xy, r_px, f=1, x0=0, y0=0):
    """Zero the discs of radius ``r_px + 0.5`` round ``xy`` [frame px] in ``img`` (a copy reduced by
    ``f``, or a window from ``(x0, y0)``)."""
    rad = int(round((r_px + 0.5) / f * 16))
    pts = (np.asarray(xy, float).reshape(-1, 2) - (x0, y0) + 0.5) / f - 0.5
    paint_discs(img, np.rint(pts * 16) / 16, rad / 16)


def uncovered_patches(frame, thr, xy, r_px, *, scale=1.0, mask=None, reduced=None):
    """Patches of dark samples (below ``thr``) outside every disc of radius ``r_px + 0.5`` round ``xy``.

    Found on a copy of the frame reduced by ``_PATCH_DOWN`` (a quarter of the
    pixels to label).  Returns ``(n, labels, stats)`` of OpenCV's connected
    components, ``labels`` on the reduced copy, ``stats`` (left, top, width,
    height, area) in frame pixels.  ``reduced``: the reduced copy, if the caller has it
    (``cv2.resize`` of ``frame``, area average).
    """
    import cv2

    f = _PATCH_DOWN
    size = (frame.shape[1] // f, frame.shape[0] // f)
    if reduced is not None and f > 1 and reduced.shape == (size[1], size[0]):
        img = reduced  # the caller's copy, reduced as here
    else:
        img = cv2.resize(frame, size, interpolation=cv2.INTER_AREA) if f > 1 else frame
    dark = _dark(img, thr, scale)
    if mask is not None:
        dark &= reduced_mask(mask, f, "slice")  # (the same copy every frame)
    _paint(dark, xy, r_px, f)
    n, labels, stats = label_patches(dark)
    stats[:, :4] *= f
    stats[:, 4] *= f * f
    return n, labels, stats


@njit(cache=True)
def _window_kernel(img, thr_i, mask, use_mask, labels, lab, f, xa, ya, xb, yb, bx0, by0, bx1, by1, xy, rad):
    """A patch's window ``[ya:yb, xa:xb]`` of the frame as :func:`add_cluster_balls` takes it.

    ``img``: integer samples, dark where below ``thr_i``.  Returns ``(sil_roi,
    free_roi, count)``: the dark pixels or those outside the mask, and the dark
    pixels inside the mask with the discs of radius ``rad`` round ``xy``
    (frame pixels, rounded to 1/16 from the window's corner as :func:`_paint`
    does) painted out, eroded by the 3 x 3 square, where the dilated (3 x 3)
    patch ``lab`` of ``labels`` (the copy reduced by ``f``) is, and their
    count.  As OpenCV's erosion and dilation, the window's border leaves the
    pixels at it as they are (only the neighbours inside count).  The patch
    lies in the box ``bx0 <= x < bx1``, ``by0 <= y < by1`` (frame pixels), so
    only that box and two pixels round it are worked on.
    """
    h = yb - ya
    w = xb - xa
    lh, lw = labels.shape
    sil_roi = np.empty((h, w), np.uint8)
    free_roi = np.zeros((h, w), np.uint8)
    dark_roi = np.empty((h, w), np.uint8)
    patch = np.empty((h, w), np.uint8)
    box = (bx0, by0, bx1, by1)
    pts = np.empty((xy.shape[0], 2))
    for j in range(xy.shape[0]):
        pts[j, 0] = np.rint(((xy[j, 0] - float(xa) + 0.5) / 1.0 - 0.5) * 16.0) / 16.0
        pts[j, 1] = np.rint(((xy[j, 1] - float(ya) + 0.5) / 1.0 - 0.5) * 16.0) / 16.0
    for y in range(h):
        row = img[ya + y, xa:xb]
        out = sil_roi[y]
        if use_mask:
            mrow = mask[ya + y, xa:xb]
            for x in range(w):
                out[x] = (row[x] < thr_i) | (mrow[x] == 0)
        else:
            for x in range(w):
                out[x] = row[x] < thr_i
    # the dark pixels and the patch's where the erosion of the dilated patch's pixels reads them
    ry0 = max(box[1] - ya - 2, 0)
    ry1 = min(box[3] - ya + 2, h)
    rx0 = max(box[0] - xa - 2, 0)
    rx1 = min(box[2] - xa + 2, w)
    lxs = np.empty(max(rx1 - rx0, 0), np.int64)
    for x in range(rx0, rx1):
        lxs[x - rx0] = (xa + x) // f
    for y in range(ry0, ry1):
        ly = (ya + y) // f
        for x in range(rx0, rx1):
            d = np.uint8(1) if img[ya + y, xa + x] < thr_i else np.uint8(0)
            dark_roi[y, x] = d & mask[ya + y, xa + x] if use_mask else d
            lx = lxs[x - rx0]
            patch[y, x] = np.uint8(1) if ly < lh and lx < lw and labels[ly, lx] == lab else np.uint8(0)
    _paint_discs(dark_roi, pts, rad, np.uint8(0))
    # the 3 x 3 erosion of the dark pixels and dilation of the patch at the pixels of the dilated
    # patch's box, in two passes (along the rows, then the columns), neighbours inside the window
    cy0 = max(ry0, box[1] - ya - 1)
    cy1 = min(ry1, box[3] - ya + 1)
    cx0 = max(rx0, box[0] - xa - 1)
    cx1 = min(rx1, box[2] - xa + 1)
    total = 0
    if cy1 <= cy0 or cx1 <= cx0:
        return sil_roi, free_roi, total
    hlo = np.empty((ry1 - ry0, cx1 - cx0), np.uint8)
    hhi = np.empty((ry1 - ry0, cx1 - cx0), np.uint8)
    for y in range(ry0, ry1):
        for x in range(cx0, cx1):
            lo = dark_roi[y, x]
            hi = patch[y, x]
            if x > 0:
                lo = min(lo, dark_roi[y, x - 1])
                hi = max(hi, patch[y, x - 1])
            if x + 1 < w:
                lo = min(lo, dark_roi[y, x + 1])
                hi = max(hi, patch[y, x + 1])
            hlo[y - ry0, x - cx0] = lo
            hhi[y - ry0, x - cx0] = hi
    for y in range(cy0, cy1):
        y0 = max(y - 1, 0) - ry0
        y1 = min(y + 2, h) - ry0
        for x in range(cx1 - cx0):
            lo = hlo[y0, x]
            hi = hhi[y0, x]
            for yy in range(y0 + 1, y1):
                lo = min(lo, hlo[yy, x])
                hi = max(hi, hhi[yy, x])
            v = lo & hi
            free_roi[y, x + cx0] = v
            total += v
    return sil_roi, free_roi, total


def _window(frame, thr, scale, mask, labels, lab, xa, ya, xb, yb, box, xy, r_px):
    """``(sil_roi, free_roi, count)`` of a patch's window (:func:`_window_kernel`; ``box``: the patch's
    ``(x0, y0, x1, y1)`` in frame pixels), or None where the samples are not integers (the caller
    takes the window with numpy and OpenCV, :func:`_window_plain`)."""
    if frame.dtype != np.uint8 and frame.dtype != np.uint16:
        return None
    rad = int(round((r_px + 0.5) * 16))  # the discs' radius as _paint takes it (f = 1)
    use_mask = mask is not None
    sil_roi, free_roi, total = _window_kernel(
        frame, math.ceil(thr / scale), mask if use_mask else _NO_MASK, use_mask, labels, int(lab), _PATCH_DOWN,
        xa, ya, xb, yb, int(box[0]), int(box[1]), int(box[2]), int(box[3]),
        np.ascontiguousarray(np.asarray(xy, np.float64).reshape(-1, 2)), float(rad / 16) + DISC_REACH_PX)
    return sil_roi, free_roi, int(total)


_NO_MASK = np.ones((1, 1), np.uint8)


def _window_plain(frame, thr, scale, mask, labels, lab, xa, ya, xb, yb, xy, r_px):
    """:func:`_window`'s ``(sil_roi, free_roi)`` with numpy and OpenCV (any sample type)."""
    import cv2

    f = _PATCH_DOWN
    grow = np.ones((3, 3), np.uint8)
    dark_roi = _dark(frame[ya:yb, xa:xb], thr, scale).copy()
    sil_roi = dark_roi.copy()
    if mask is not None:
        m_roi = mask[ya:yb, xa:xb]
        dark_roi &= m_roi
        sil_roi |= (m_roi == 0).view(np.uint8)
    _paint(dark_roi, xy, r_px, 1, xa, ya)
    free_roi = cv2.erode(dark_roi, grow)
    blk = (labels[ya // f:(yb - 1) // f + 1, xa // f:(xb - 1) // f + 1] == lab).view(np.uint8)
    up = np.repeat(np.repeat(blk, f, axis=0), f, axis=1)[ya - (ya // f) * f:, xa - (xa // f) * f:]
    patch = np.zeros_like(free_roi)  # (the reduced copy may miss the frame's last odd row or column)
    patch[:up.shape[0], :up.shape[1]] = up[:yb - ya, :xb - xa]
    free_roi &= cv2.dilate(patch, grow)
    return sil_roi, free_roi


def _disc_kernel(r_px):
    k = int(math.ceil(r_px))
    yy, xx = np.mgrid[-k:k + 1, -k:k + 1]
    return ((xx * xx + yy * yy) <= r_px * r_px).astype(np.float32)


def seed_distance(dark_roi):
    """Distance [px] from each pixel of a window to the nearest 0 of ``dark_roi`` (float32).

    OpenCV's 5 x 5 chamfer estimate of the Euclidean distance, the window's
    border counting as dark (the window reaches past the patch).
    """
    import cv2

    pad = cv2.copyMakeBorder(dark_roi, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=1)
    return cv2.distanceTransform(pad, cv2.DIST_L2, 5)[1:-1, 1:-1]


@njit(cache=True)
def _best_cover(free, dt, thr, r, pre):
    """The pixel where a disc of radius ``r`` covers the most of ``free`` with ``dt >= thr`` there.

    ``pre`` (h, w + 1) int64: scratch for each row's running count of ``free``.
    The count of a disc is summed row by row from those running counts (the
    disc's pixels are the integer offsets within ``r``, as :func:`_disc_kernel`);
    pixels with ``dt < thr`` count 0.  Returns ``(x, y, count)``, the first of
    equal counts in row-major order (as ``np.argmax``); ``(0, 0, 0)`` if none.
    """
    h, w = free.shape
    # the running counts, and the box of the pixels of ``free`` (a disc further than its radius
    # from the box in x or y covers none of them: its count is 0)
    fx0 = w
    fx1 = -1
    fy0 = h
    fy1 = -1
    for y in range(h):
        pre[y, 0] = 0
        for x in range(w):
            v = free[y, x]
            pre[y, x + 1] = pre[y, x] + v
            if v != 0:
                fx0 = min(fx0, x)
                fx1 = max(fx1, x)
                fy0 = min(fy0, y)
                fy1 = max(fy1, y)
    k = int(math.ceil(r))
    hw = np.empty(2 * k + 1, np.int64)
    r2 = r * r
    for dy in range(-k, k + 1):
        m = -1
        for dx in range(0, k + 1):
            if dx * dx + dy * dy <= r2:
                m = dx
        hw[dy + k] = m
    # pixel (0, 0) counts at least 0, so it is the answer unless a disc covers some of ``free``;
    # such a disc has its centre within ``k`` of the box: only those centres are counted
    best = 0
    bx = 0
    by = 0
    if fx1 < 0:
        return bx, by, best
    # the counts of ``free`` in the squares of side 2 k + 1 bound the discs' counts: a centre whose
    # square holds no more than the best count so far cannot beat it (only a larger count does)
    sq = np.zeros((h + 1, w + 1), np.int64)
    for y in range(h):
        for x in range(w):
            sq[y + 1, x + 1] = sq[y, x + 1] + pre[y, x + 1]
    for y in range(max(0, fy0 - k), min(h, fy1 + k + 1)):
        y0 = max(0, y - k)
        y1 = min(h, y + k + 1)
        for x in range(max(0, fx0 - k), min(w, fx1 + k + 1)):
            c = 0
            x0 = max(0, x - k)
            x1 = min(w, x + k + 1)
            if dt[y, x] >= thr and sq[y1, x1] - sq[y0, x1] - sq[y1, x0] + sq[y0, x0] > best:
                for dy in range(-k, k + 1):
                    yy = y + dy
                    m = hw[dy + k]
                    if yy < 0 or yy >= h or m < 0:
                        continue
                    x_lo = max(0, x - m)
                    x_hi = min(w, x + m + 1)
                    if x_hi > x_lo:
                        c += pre[yy, x_hi] - pre[yy, x_lo]
            if c > best:
                best = c
                bx = x
                by = y
    return bx, by, best


def seed_at(dt, free_roi, r_px):
    """:func:`seed_centre` with the distance to the light (:func:`seed_distance`) already known."""
    free = np.ascontiguousarray(free_roi, dtype=np.uint8)
    pre = np.empty((free.shape[0], free.shape[1] + 1), np.int64)
    x, y, c = _best_cover(free, np.ascontiguousarray(dt, dtype=np.float32), np.float32(r_px - _SEED_SLACK),
                          float(r_px), pre)
    return float(x), float(y), float(c)


def seed_centre(dark_roi, free_roi, r_px, kernel=None):
    """Where in an image window a ball's disc covers most of ``free_roi`` and lies in ``dark_roi``.

    Parameters
    ----------
    dark_roi : ndarray of uint8, shape (h, w)
        1 where a ball's silhouette may be (dark, or outside the drum).
    free_roi : ndarray of uint8, shape (h, w)
        1 at the dark pixels no detection covers.
    r_px : float
        Ball radius [px].
    kernel : unused
        (Kept for callers that pass :func:`_disc_kernel`'s disc.)

    Returns
    -------
    (x, y, covered)
        The centre in window pixels and how many ``free_roi`` pixels its disc covers
        (0 where no disc fits in the dark): the disc's centre at least
        ``r_px - _SEED_SLACK`` from the light (:func:`seed_distance`), the first
        of equal counts in row-major order.
    """
    return seed_at(seed_distance(dark_roi), free_roi, r_px)


def add_cluster_balls(frame, found, rms, template, *, r_px, scale, mask, rms_lim, gain_range, noise=0.0,
                      inner_frac=0.6, outer_px=2.5, move=False, log=None, reduced=None):
    """Detections with the balls of clusters (three or more overlapping silhouettes) added.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    found : ndarray, shape (n, 6)
        The frame's detections ``x_px, y_px, bg, gain, bx, by``.
    rms : ndarray, shape (n,)
        Their fits' rms (scaled units).
    template : tuple
        The tabulated ball, a silhouette.
    r_px, scale, mask, noise, inner_frac, outer_px
        As for :func:`fit_cluster`.
    rms_lim : float or None
        Largest rms of a kept cluster fit (scaled units).
    gain_range : (float, float)
        Gains a kept cluster's level may have (relative to the table's).
    move : bool
        Also move the cluster's detections to the joint fit's centres.
    reduced : ndarray, optional
        The frame reduced by ``_PATCH_DOWN`` (``cv2.resize``, area average), if the caller has it.
    log : list, optional
        Appended with ``(seed_xy, result_or_None, kept)`` for each seed tried.

    Returns
    -------
    (found, rms)
        New arrays, the added balls appended.
    """
    import cv2

    found = np.array(found, float)
    rms = np.array(rms, float)
    n0 = len(found)
    if n0 < 8:
        return found, rms
    r = float(r_px)
    rms_lim = np.inf if rms_lim is None else float(rms_lim)
    tab, half, step = template
    tc = float(tab[int(round(half / step)), int(round(half / step)), 0])
    bg0 = float(np.median(found[:, 2]))
    lv0 = float(np.median(found[:, 3])) * tc
    thr = bg0 + 0.5 * lv0
    n, labels, stats = uncovered_patches(frame, thr, found[:, :2], r, scale=scale, mask=mask, reduced=reduced)
    disc = math.pi * r * r
    pad = int(math.ceil(2 * r + 2))
    h, w = frame.shape
    new_rows, new_rms = [], []
    # the patches of a size to hold missing balls (most are specks), picked at once
    st = stats.astype(np.int64)
    fits = (st[:, 4] >= _SEED_AREA) & (st[:, 4] <= _PATCH_MAX_AREA * disc) \
        & (np.maximum(st[:, 2], st[:, 3]) <= _PATCH_MAX_LONG * r)
    fits[0] = False
    for lab in np.nonzero(fits)[0].tolist():
        x0, y0, bw, bh, area = st[lab].tolist()
        xa, ya = max(0, x0 - pad), max(0, y0 - pad)
        xb, yb = min(w, x0 + bw + pad), min(h, y0 + bh + pad)
        # the window at full size: where a silhouette may be (dark, or outside the drum), and the
        # dark pixels no detection covers (eroded: the slivers along a blurred edge go), in this patch
        allxy = np.vstack([found[:, :2]] + ([np.array(new_rows)[:, :2]] if new_rows else []))
        near = (allxy[:, 0] > xa - r - 2) & (allxy[:, 0] < xb + r + 2) & (allxy[:, 1] > ya - r - 2) \
            & (allxy[:, 1] < yb + r + 2)
        win = _window(frame, thr, scale, mask, labels, lab, xa, ya, xb, yb, (x0, y0, x0 + bw, y0 + bh),
                      allxy[near], r)
        if win is not None:
            sil_roi, free_roi, left = win
        else:
            sil_roi, free_roi = _window_plain(frame, thr, scale, mask, labels, lab, xa, ya, xb, yb, allxy[near], r)
            left = int(free_roi.sum())
        # the patch's missing balls, greedily: each seed where a disc covers most of what is left
        seeds = []
        dt = None
        for q in range(_PER_PATCH):
            if q > 0:
                left = int(free_roi.sum())
            if left < _SEED_AREA:
                break
            if dt is None:
                dt = seed_distance(sil_roi)  # the same for every seed of the patch
            sx, sy, cov = seed_at(dt, free_roi, r)
            if cov < _SEED_AREA:
                break
            seeds.append([sx + xa, sy + ya])
            cv2.circle(free_roi, (int(round(sx * 16)), int(round(sy * 16))), int(round((r + 0.5) * 16)), 0, -1,
                       lineType=cv2.LINE_8, shift=4)
        if not seeds:
            continue
        seeds = np.array(seeds)
        d = np.min(np.hypot(allxy[:, None, 0] - seeds[None, :, 0], allxy[:, None, 1] - seeds[None, :, 1]), axis=1)
        fr_idx = np.nonzero(d < _FREE_RADII * r + 1.0)[0]
        fr_idx = fr_idx[np.argsort(d[fr_idx])][:_MAX_FREE - len(seeds)]
        # the held ones: near, and not free (ascending, as np.setdiff1d gives them, without its sort)
        held = d < _HOLD_RADII * r + outer_px
        held[fr_idx] = False
        hold = np.nonzero(held)[0]
        free = np.vstack([allxy[fr_idx], seeds])
        res = fit_cluster(frame, free, template, r_px=r, scale=scale, mask=mask, fixed=allxy[hold], bg=bg0,
                          level=lv0, inner_frac=inner_frac, outer_px=outer_px, noise=noise, first=len(fr_idx))
        kept = np.zeros(len(seeds), bool) if res is None else \
            _accept(res, free, len(fr_idx), allxy, r, rms_lim, gain_range, tc, mask)
        if log is not None:
            log.append((seeds.copy(), res, kept, len(fr_idx)))
        if not kept.any():
            continue
        lv = [res["bg"], res["level"] / tc, res["grad"][0], res["grad"][1]]
        for q in np.nonzero(kept)[0]:
            c = res["xy"][len(fr_idx) + q]
            new_rows.append([c[0], c[1], *lv])
            new_rms.append(res["rms"])
        if move:
            for q, j in enumerate(fr_idx):
                if j < n0:
                    found[j, :2] = res["xy"][q]
    if new_rows:
        found = np.vstack([found, np.array(new_rows)])
        rms = np.concatenate([rms, np.array(new_rms)])
    return found, rms


def _accept(res, free, n_old, allxy, r, rms_lim, gain_range, tc, mask):
    """Which of a cluster fit's new balls (rows ``n_old..`` of ``free``) it shows."""
    xy = res["xy"]
    gain = res["level"] / tc
    k = len(xy)
    ok = np.zeros(k - n_old, bool)
    if not (res["rms"] < rms_lim and gain_range[0] < gain < gain_range[1]):
        return ok
    if np.any(np.hypot(xy[:n_old, 0] - free[:n_old, 0], xy[:n_old, 1] - free[:n_old, 1]) > 0.5 * _SHIFT * r):
        return ok
    for q, j in enumerate(range(n_old, k)):
        if not res["rms"] < _BETTER * res["rms_without"][j]:
            continue
        if not (res["share_own"][j] >= _SHARE and res["share_out"][j] >= _OUTLINE
                and res["n_out"][j] >= _OUTLINE_MIN and abs(res["excess"][j]) < _EXCESS):
            continue
        if np.hypot(*(xy[j] - free[j])) > _SHIFT * r:
            continue
        if mask is not None:
            ix, iy = int(round(xy[j, 0])), int(round(xy[j, 1]))
            if not (0 <= iy < mask.shape[0] and 0 <= ix < mask.shape[1]) or mask[iy, ix] == 0:
                continue
        # on no other detection (the free ones where the fit put them) nor another new ball
        others = np.vstack([allxy, xy[:j], xy[j + 1:]])
        if np.any(np.hypot(others[:, 0] - xy[j, 0], others[:, 1] - xy[j, 1]) < 0.5 * r):
            continue
        ok[q] = True
    return ok


__all__ = ["fit_cluster", "fit_cluster_kernel", "uncovered_patches", "seed_centre", "seed_at", "seed_distance",
           "add_cluster_balls"]
