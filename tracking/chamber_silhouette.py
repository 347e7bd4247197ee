"""Chamber mode, silhouettes (backlit balls): overlapping pairs fitted as the union of two discs.

In a backlit view every ball is a dark disc on the bright light, whatever its
depth: where two balls overlap the image is the *union* of their two discs,
and which one is in front cannot be told, nor does it matter for the image.
The single-ball fits of :mod:`tracking.chamber_fit` leave a neighbour's disc
out of each fit; in a dense cluster at the wall a ball in front of one just
behind it (centres a fraction of a radius apart) then keeps too few pixels of
its own, or one fit sits between the two centres.  Here such a pair is fitted
jointly, both centres free, on the pixels of both discs' bands:

    I(x) = b + bx (x - x0) + by (y - y0) + G [1 - (1 - U_A(x)) (1 - U_B(x))],

``U = T / T_c`` the tabulated ball (:func:`tracking.chamber_fit.build_template`)
over its level in the middle (0 outside, 1 inside: the share of the light it
blocks), ``G`` the ball's level above the background (negative: dark).  The
product is the light both discs let through.

Pairs are tried (:func:`split_pairs`, after the frame's single fits and the
duplicate merge) where (a) a dark patch that no detection's disc covers
touches a detection (a second ball sticking out beside it), (b) such a patch
touches none but is of one or two balls' size (a pair the search did not take
for a ball: the union of two discs is no circle), or (c) a track whose fit
failed this frame is predicted to overlap a detection or another such track.
A pair fit (Tukey-weighted where something else is in its pixels) is kept if
it converged, the two centres are at least ``_MIN_SEP_PX`` apart (closer, one
ball hides the other and one centre is all there is), its residual is well
below that of one ball on the same pixels and below the tracker's limit, it
explains most of its pixels, each ball's own band at the ball's level (a disc
laid on a blade is lighter) and each ball's outline against the light (a disc
laid inside a dark cluster of other balls has none), and neither centre is on
another detection.  Where only the first ball passes (a detection's pair), its
centre alone is moved to the pair fit's.

:func:`silhouette_look` tells from the tabulated ball whether the balls are
silhouettes (a flat dark middle); only then is any of this done.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .chamber_fit import _wide
from .linsolve import damp, eliminate, take_trial
from .patch_labels import label_patches, paint_discs, reduced_mask

#: A pair's centres closer than this [px] are one ball as far as the image tells.
_MIN_SEP_PX = 1.0
#: Gauss-Newton passes of a pair fit (two rounds: the pixels are taken again around the result).
_PAIR_ITER = 5
#: The tabulated ball is a silhouette when its middle (within this fraction of the radius) varies
#: by less than this fraction of its level there, and is darker than the background.
_FLAT_IN = 0.5
_FLAT_TOL = 0.1

_NP = 8  # Ax, Ay, Bx, By, b, G, bx, by


def silhouette_look(template, r_px: float) -> bool:
    """Whether the tabulated ball is a silhouette: dark and flat in its middle.

    Parameters
    ----------
    template : tuple
        ``(table, half_px, step_px)`` of :func:`tracking.chamber_fit.build_template`.
    r_px : float
        Ball radius [px].
    """
    tab, half, step = template
    g = -half + step * np.arange(tab.shape[0])
    d = np.hypot(g[None, :], g[:, None])
    mid = tab[..., 0][d <= _FLAT_IN * r_px]
    if mid.size == 0:
        return False
    level = float(np.median(mid))
    return level < 0.0 and float(mid.max() - mid.min()) < _FLAT_TOL * abs(level)


@njit(cache=True)
def _gather_pair(img, scale, mask, use_mask, ax, ay, bx, by, r_in, r_out, others, excl_r, xs, ys, vs):
    """Pixels within ``r_out`` of A or B, not within ``r_in`` of either, unclaimed by ``others``.

    Every other pixel only, in a checkerboard (the fit needs a few hundred).
    """
    h, w = img.shape
    x_lo = max(0, int(math.ceil(min(ax, bx) - r_out)))
    x_hi = min(w - 1, int(math.floor(max(ax, bx) + r_out)))
    y_lo = max(0, int(math.ceil(min(ay, by) - r_out)))
    y_hi = min(h - 1, int(math.floor(max(ay, by) + r_out)))
    ro2 = r_out * r_out
    ri2 = r_in * r_in
    e2 = excl_r * excl_r
    cap = xs.shape[0]
    n = 0
    for y in range(y_lo, y_hi + 1):
        for x in range(x_lo + ((x_lo + y) & 1), x_hi + 1, 2):
            da = (x - ax) ** 2 + (y - ay) ** 2
            db = (x - bx) ** 2 + (y - by) ** 2
            if (da > ro2 and db > ro2) or da < ri2 or db < ri2:
                continue
            if use_mask and mask[y, x] == 0:
                continue
            claimed = False
            for j in range(others.shape[0]):
                if (x - others[j, 0]) ** 2 + (y - others[j, 1]) ** 2 < e2:
                    claimed = True
                    break
            if claimed or n >= cap:
                continue
            xs[n] = x
            ys[n] = y
            vs[n] = img[y, x] * scale
            n += 1
    return n


@njit(cache=True, inline="always", fastmath=True)
def _look3(tab, half, inv_step, dx, dy):
    """Table value and gradient ``(v, d/dx, d/dy)`` at offset (dx, dy) [px] from a ball's centre
    (bilinear; 0 outside), as scalars."""
    fx = (dx + half) * inv_step
    fy = (dy + half) * inv_step
    ix = int(math.floor(fx))
    iy = int(math.floor(fy))
    return _look3_at(tab, ix, iy, fx - ix, fy - iy)


@njit(cache=True, inline="always", fastmath=True)
def _look3_at(tab, ix, iy, ax, ay):
    """:func:`_look3` at table cell ``(ix, iy)`` with the fractions ``(ax, ay)`` given."""
    n = tab.shape[0]
    if ix < 0 or iy < 0 or ix >= n - 1 or iy >= n - 1:
        return 0.0, 0.0, 0.0
    w00 = (1.0 - ax) * (1.0 - ay)
    w01 = ax * (1.0 - ay)
    w10 = (1.0 - ax) * ay
    w11 = ax * ay
    v0 = w00 * tab[iy, ix, 0] + w01 * tab[iy, ix + 1, 0] + w10 * tab[iy + 1, ix, 0] + w11 * tab[iy + 1, ix + 1, 0]
    v1 = w00 * tab[iy, ix, 1] + w01 * tab[iy, ix + 1, 1] + w10 * tab[iy + 1, ix, 1] + w11 * tab[iy + 1, ix + 1, 1]
    v2 = w00 * tab[iy, ix, 2] + w01 * tab[iy, ix + 1, 2] + w10 * tab[iy + 1, ix, 2] + w11 * tab[iy + 1, ix + 1, 2]
    return v0, v1, v2


@njit(cache=True, fastmath=True)
def _normal_pair(p, xs, ys, vs, wt, n, x0, y0, tab, half, inv_step, tc, pair, a, b, rb, jac, want_ab=True,
                 sums=True):
    """Normal equations of the union model at ``p``; returns the sum of squares.

    ``want_ab`` False: the sum of squares and residuals only (``a``, ``b`` untouched).
    ``sums`` False: the Jacobian's rows are left in ``jac`` and ``a``, ``b`` untouched (the caller
    sums them with :func:`normal_sums` if it needs them).

    ``pair`` False: B is absent (a single ball; its rows are left at zero).
    ``tab``: the ball's table (:func:`_look3`).  ``wt``: each
    pixel's weight; the residuals go into ``rb``.  ``jac`` (9, >= n): scratch
    for the Jacobian's rows (and one weighted), whose products are then summed
    row by row over the pixels (contiguous runs the compiler vectorises).
    """
    ss = 0.0
    g = p[5]
    pax = p[0]
    pay = p[1]
    pbx = p[2]
    pby = p[3]
    p4 = p[4]
    p6 = p[6]
    p7 = p[7]
    gt = -g / tc
    # the pixels are on the integer grid: where the table's step divides a pixel, every pixel
    # falls at the same fraction of a table cell (per ball), and its cell is an integer offset
    kst = int(inv_step)
    fixed = kst == inv_step
    fax = (half - pax) * inv_step
    fay = (half - pay) * inv_step
    fbx = (half - pbx) * inv_step
    fby = (half - pby) * inv_step
    iax = int(math.floor(fax))
    iay = int(math.floor(fay))
    ibx = int(math.floor(fbx))
    iby = int(math.floor(fby))
    aax = fax - iax
    aay = fay - iay
    abx = fbx - ibx
    aby = fby - iby
    for t in range(n):
        xt = xs[t]
        yt = ys[t]
        if fixed:
            kx = kst * int(xt)
            ky = kst * int(yt)
            la0, la1, la2 = _look3_at(tab, iax + kx, iay + ky, aax, aay)
        else:
            la0, la1, la2 = _look3(tab, half, inv_step, xt - pax, yt - pay)
        ua = la0 / tc
        if pair:
            if fixed:
                lb0, lb1, lb2 = _look3_at(tab, ibx + kx, iby + ky, abx, aby)
            else:
                lb0, lb1, lb2 = _look3(tab, half, inv_step, xt - pbx, yt - pby)
            ub = lb0 / tc
        else:
            lb0 = lb1 = lb2 = 0.0
            ub = 0.0
        s = 1.0 - (1.0 - ua) * (1.0 - ub)
        ux = xt - x0
        uy = yt - y0
        res = vs[t] - (p4 + p6 * ux + p7 * uy + g * s)
        rb[t] = res
        ss += wt[t] * res * res
        if not want_ab:
            continue
        # d/dA: the table's derivative by the pixel offset, with the sign of a centre shift
        jac[0, t] = gt * (1.0 - ub) * la1
        jac[1, t] = gt * (1.0 - ub) * la2
        jac[2, t] = gt * (1.0 - ua) * lb1
        jac[3, t] = gt * (1.0 - ua) * lb2
        jac[4, t] = 1.0
        jac[5, t] = s
        jac[6, t] = ux
        jac[7, t] = uy
    if not want_ab or not sums:
        return ss
    normal_sums(jac, wt, rb, n, _NP, a, b)
    return ss


@njit(cache=True, fastmath=True)
def normal_sums(jac, wt, res, n, npar, a, b):
    """``a = J W J^T`` and ``b = J W res`` from the Jacobian's rows ``jac[:npar, :n]`` (row ``npar``:
    scratch for one weighted row), each entry summed over the pixels in contiguous runs the
    compiler vectorises; shared with the cluster fit (:mod:`tracking.chamber_cluster`)."""
    for i in range(npar):
        bi = 0.0
        for t in range(n):
            wi = wt[t] * jac[i, t]
            jac[npar, t] = wi
            bi += wi * res[t]
        b[i] = bi
        for j in range(i, npar):
            s0 = 0.0
            for t in range(n):
                s0 += jac[npar, t] * jac[j, t]
            a[i, j] = s0
            a[j, i] = s0


@njit(cache=True)
def _solve(a, b, lam, out, pair, m):
    """(A + lam diag A) x = b by Gaussian elimination with pivoting; B's rows fixed at 0 unless ``pair``.

    ``m`` (_NP, _NP + 1): scratch for the augmented system (written in full).
    """
    big = damp(a, b, lam, _NP, m)
    if not pair:
        # B's centre held: its rows and columns out, its step 0
        for i in (2, 3):
            for k in range(_NP + 1):
                m[i, k] = 0.0
            for k in range(_NP):
                m[k, i] = 0.0
            m[i, i] = 1.0
    tiny = 1e-13 * big + 1e-300
    return eliminate(m, _NP, tiny, out)


@njit(cache=True)
def _lm(p, xs, ys, vs, wt, n, x0, y0, tab, half, inv_step, tc, pair, max_iter, max_step, res, work):
    """Levenberg-Marquardt on ``p`` in place; returns (sum of squares, ok).

    ``work``: the scratch arrays of :func:`_lm_work` (for at least ``n`` pixels).
    """
    a, b, at, bt, step, trial, rt, jac, msys = work
    lam = 1e-3
    ss = _normal_pair(p, xs, ys, vs, wt, n, x0, y0, tab, half, inv_step, tc, pair, a, b, res, jac)
    it = 0
    while it < max_iter:
        if not _solve(a, b, lam, step, pair, msys):
            lam *= 10.0
            if lam > 1e6:
                return ss, False
            continue
        sh = max(abs(step[0]), abs(step[1]), abs(step[2]), abs(step[3]))
        f = max_step / sh if sh > max_step else 1.0
        for i in range(_NP):
            trial[i] = p[i] + f * step[i]
        # a trial's Jacobian rows are summed into normal equations only once it is taken, and not
        # at all when its step is this short (taken, it ends the fit; refused, the equations at
        # ``p`` are used next) or on the last pass: its sum of squares and residuals suffice
        last = f * sh < 0.02
        want = it + 1 < max_iter and not last
        ss_t = _normal_pair(trial, xs, ys, vs, wt, n, x0, y0, tab, half, inv_step, tc, pair, at, bt, rt, jac,
                            want, False)
        it += 1
        if ss_t <= ss:
            if last:
                # the fit ends here: its parameters, residuals and sum of squares are what is used
                for i in range(_NP):
                    p[i] = trial[i]
                for t in range(n):
                    res[t] = rt[t]
                ss = ss_t
                break
            if want:
                normal_sums(jac, wt, rt, n, _NP, at, bt)
            take_trial(p, trial, a, at, b, bt, res, rt, _NP, n)
            ss = ss_t
            lam = max(lam * 0.3, 1e-7)
        else:
            lam *= 10.0
            if lam > 1e6:
                break
    return ss, True


@njit(cache=True)
def _lm_work(cap):
    """Scratch arrays of :func:`_lm` for up to ``cap`` pixels (allocated once per kernel call)."""
    return (np.empty((_NP, _NP)), np.empty(_NP), np.empty((_NP, _NP)), np.empty(_NP), np.empty(_NP),
            np.empty(_NP), np.empty(cap), np.empty((_NP + 1, cap)), np.empty((_NP, _NP + 1)))


@njit(cache=True)
def _ball_shares(xs, ys, wt, res, n, ax, ay, bx, by, r, r_out, out):
    """Each ball's own band and outline pixels of a pair fit, in one pass over the ``n`` pixels.

    Row ``c`` of ``out`` (2, 5), ball A (``c`` 0) or B: the count of its own
    pixels (within ``r - 0.5`` of its centre, beyond ``r + 0.5`` of the
    other's), the sums of their weights and residuals, the count of its
    outline pixels (``r + 0.5 .. r_out`` from its centre, beyond ``r + 0.5``
    of the other's) and the sum of their weights.  Each sum runs over the
    pixels in their order, as four separate passes (one per ball and kind) would.
    """
    lo2 = (r - 0.5) ** 2
    hi2 = (r + 0.5) ** 2
    ro2 = r_out * r_out
    ka = 0
    wa = 0.0
    ra = 0.0
    kao = 0
    wao = 0.0
    kb = 0
    wb = 0.0
    rb = 0.0
    kbo = 0
    wbo = 0.0
    for t in range(n):
        da = (xs[t] - ax) ** 2 + (ys[t] - ay) ** 2
        db = (xs[t] - bx) ** 2 + (ys[t] - by) ** 2
        if db > hi2:
            if da < lo2:
                ka += 1
                wa += wt[t]
                ra += res[t]
            elif da > hi2 and da < ro2:
                kao += 1
                wao += wt[t]
        if da > hi2:
            if db < lo2:
                kb += 1
                wb += wt[t]
                rb += res[t]
            elif db > hi2 and db < ro2:
                kbo += 1
                wbo += wt[t]
    out[0, 0] = ka
    out[0, 1] = wa
    out[0, 2] = ra
    out[0, 3] = kao
    out[0, 4] = wao
    out[1, 0] = kb
    out[1, 1] = wb
    out[1, 2] = rb
    out[1, 3] = kbo
    out[1, 4] = wbo


@njit(cache=True)
def fit_pairs_kernel(img, scale, mask, use_mask, tab, half, step, tc, r, inner_frac, outer, excl_margin,
                     noise, starts, others_all, out, lazy=False):
    """Fit each pair ``starts[i] = (Ax, Ay, Bx, By, b, G)``; rows of ``out`` (see :func:`fit_pairs`).

    ``others_all`` (m, 2): centres of the other balls (their discs are left
    out; a pair's own A and B are skipped where they coincide with one).
    ``noise`` > 0: a last round with Tukey weights (cut 4.7 ``noise``, after
    one at three times that) where residuals stand out (a third ball, a blade).
    ``lazy``: ``rms_single`` is left NaN where the first ball's share, own band
    or outline fails :func:`split_pairs`' thresholds (that pair is not kept
    whatever the single fit gives).
    """
    inv_step = 1.0 / step
    r_in = inner_frac * r
    r_out = r + outer
    excl_r = r + excl_margin
    cap = int(2.0 * (2.0 * r_out + 2.0) * (2.0 * r_out + 2.0)) + 16
    xs = np.empty(cap)
    ys = np.empty(cap)
    vs = np.empty(cap)
    wt = np.empty(cap)
    res = np.empty(cap)
    res1 = np.empty(cap)
    p = np.empty(_NP)
    q = np.empty(_NP)
    near = np.empty((others_all.shape[0], 2))
    shares = np.empty((2, 5))
    work = _lm_work(cap)
    for i in range(starts.shape[0]):
        for k in range(4):
            p[k] = starts[i, k]
        p[4] = starts[i, 4]
        p[5] = starts[i, 5]
        p[6] = 0.0
        p[7] = 0.0
        x0 = 0.5 * (p[0] + p[2])
        y0 = 0.5 * (p[1] + p[3])
        ok = True
        n = 0
        ss = 0.0
        for rnd in range(2):
            # the other balls near the pair, less A and B themselves
            m = 0
            reach = 2.0 * excl_r + abs(p[0] - p[2]) + abs(p[1] - p[3]) + 2.0
            for j in range(others_all.shape[0]):
                ox = others_all[j, 0]
                oy = others_all[j, 1]
                if abs(ox - x0) > reach or abs(oy - y0) > reach:
                    continue
                if (ox - starts[i, 0]) ** 2 + (oy - starts[i, 1]) ** 2 < 0.25 or \
                        (ox - starts[i, 2]) ** 2 + (oy - starts[i, 3]) ** 2 < 0.25:
                    continue
                near[m, 0] = ox
                near[m, 1] = oy
                m += 1
            n = _gather_pair(img, scale, mask, use_mask, p[0], p[1], p[2], p[3], r_in, r_out, near[:m],
                             excl_r, xs, ys, vs)
            if n < 2 * _NP + 20:
                ok = False
                break
            for t in range(n):
                wt[t] = 1.0
            ss, ok = _lm(p, xs, ys, vs, wt, n, x0, y0, tab, half, inv_step, tc, True, _PAIR_ITER, 0.3 * r, res,
                         work)
            if not ok:
                break
        sw = float(n)
        if ok and noise > 0.0:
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
                    ss, ok = _lm(p, xs, ys, vs, wt, n, x0, y0, tab, half, inv_step, tc, True, 2, 0.3 * r, res,
                                 work)
                    if not ok:
                        break
                sw = 0.0
                ss = 0.0
                for t in range(n):
                    u = res[t] / c1
                    wq = (1.0 - u * u) ** 2 if abs(u) < 1.0 else 0.0
                    sw += wq
                    ss += wq * res[t] * res[t]
        out[i, 0] = p[0]
        out[i, 1] = p[1]
        out[i, 2] = p[2]
        out[i, 3] = p[3]
        out[i, 4] = p[4] + p[6] * (0.5 * (p[0] + p[2]) - x0) + p[7] * (0.5 * (p[1] + p[3]) - y0)
        out[i, 5] = p[5]
        out[i, 6] = math.sqrt(ss / sw) if ok and sw > 0 else np.nan
        out[i, 7] = sw
        out[i, 8] = 1.0 if ok else 0.0
        out[i, 10] = p[6]
        out[i, 11] = p[7]
        # each ball's own pixels (its edge band outside the other's disc): how many, and what
        # share of them the fit explains (weight); a second ball on something else explains few
        _ball_shares(xs, ys, wt, res, n, p[0], p[1], p[2], p[3], r, r_out, shares)
        for c in range(2):
            k = shares[c, 0]
            out[i, 12 + 2 * c] = k
            out[i, 13 + 2 * c] = shares[c, 1] / k if k > 0 else np.nan
            # the mean residual there, in units of the level (a blade is lighter than a ball)
            out[i, 21 + c] = shares[c, 2] / k / abs(p[5]) if k > 0 and p[5] != 0.0 else np.nan
            # ... and its outline: the background just outside it (not in the other's disc)
            k = shares[c, 3]
            out[i, 17 + 2 * c] = k
            out[i, 18 + 2 * c] = shares[c, 4] / k if k > 0 else np.nan
        out[i, 16] = sw / n if n > 0 else np.nan
        # the same pixels and weights, one ball at A only (B absent): what the pair improves on
        # (``lazy``: not where the first ball's own band or outline already fails split_pairs' tests)
        single = np.nan
        hopeless = lazy and not (out[i, 16] >= _SHARE and out[i, 13] >= _SHARE and out[i, 18] >= _OUTLINE
                                 and abs(out[i, 21]) < _EXCESS)
        if ok and sw > 0 and not hopeless:
            for k in range(_NP):
                q[k] = p[k]
            ss1, ok1 = _lm(q, xs, ys, vs, wt, n, x0, y0, tab, half, inv_step, tc, False, 3, 0.3 * r, res1,
                           work)
            if ok1:
                single = math.sqrt(ss1 / sw)
        out[i, 9] = single


#: Columns of :func:`fit_pairs`' result.
PAIR_COLUMNS = ("ax_px", "ay_px", "bx_px", "by_px", "bg", "level", "rms", "n_pix", "ok", "rms_single",
                "grad_x", "grad_y", "n_own_a", "share_a", "n_own_b", "share_b", "share", "n_out_a", "share_out_a",
                "n_out_b", "share_out_b", "excess_a", "excess_b")


def fit_pairs(frame, starts, template, *, r_px, scale=1.0, mask=None, others=None, inner_frac=0.6,
              outer_px=2.5, excl_margin_px=1.0, noise=0.0, lazy=False):
    """Fit overlapping pairs of silhouettes as the union of two discs.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    starts : ndarray, shape (n, 6)
        ``Ax, Ay, Bx, By`` [px] (the two centres to start from), ``bg`` (the
        background, scaled units) and ``level``: the ball's level above the
        background in its middle (scaled units, negative for a dark ball).
    template : tuple
        :func:`tracking.chamber_fit.build_template`'s table of the ball.
    r_px : float
        Ball radius [px].
    scale : float
        Multiplies sample values.
    mask : ndarray of uint8, shape (H, W), optional
        Pixels where it is 0 are left out.
    others : ndarray, shape (m, 2), optional
        Centres of the other balls; pixels within ``r_px + excl_margin_px`` of
        one are left out (a start's own A or B, if listed, is skipped).
    inner_frac, outer_px : float
        Pixels within ``inner_frac * r_px`` of either centre (a silhouette's
        flat middle) and beyond ``r_px + outer_px`` of both are left out.
    noise : float
        Noise of the samples (scaled units); > 0: Tukey-weighted refits where
        residuals stand out of it (rms and pixels are then the weighted ones).
    lazy : bool
        Skip the fit of one ball (``rms_single`` NaN) where the first ball's
        share, own band or outline already fails :func:`split_pairs`' tests.

    Returns
    -------
    ndarray, shape (n, 12)
        Columns :data:`PAIR_COLUMNS`: both centres, background at the pair's
        middle, level, rms of the pair fit and of a fit of one ball at A on
        the same pixels (scaled units), pixels used, ok (1.0 converged) and
        the background's gradient [per px].
    """
    st = np.ascontiguousarray(np.asarray(starts, np.float64).reshape(-1, 6))
    out = np.full((len(st), len(PAIR_COLUMNS)), np.nan)
    if len(st) == 0:
        return out
    tab, half, step = template
    tc = float(_centre_level(template))
    if not tc < 0.0:
        raise ValueError(f"template: level {tc!r} in the middle; fit_pairs needs a dark silhouette (level < 0)")
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    use_mask = mask is not None
    m = np.ascontiguousarray(mask, dtype=np.uint8) if use_mask else np.ones((1, 1), np.uint8)
    oth = np.zeros((0, 2)) if others is None else np.ascontiguousarray(np.asarray(others, np.float64).reshape(-1, 2))
    # the table read as float64 (the same values, spared a conversion per look-up: a sixth faster)
    fit_pairs_kernel(frame, float(scale), m, use_mask, _wide(tab), float(half), float(step), tc, float(r_px),
                     float(inner_frac), float(outer_px), float(excl_margin_px), float(noise), st, oth, out,
                     bool(lazy))
    return out


def _centre_level(template) -> float:
    tab, half, step = template
    k = int(round(half / step))
    return float(tab[k, k, 0])


#: Dark patches tried as pairs: area between these multiples of a ball's disc, and at most this
#: long [radii] along their major axis.
_BLOB_AREA = (0.3, 2.6)
_BLOB_LONG = 4.5
#: The patches are found on a copy of the frame reduced by this factor.
_PATCH_DOWN = 2
#: A dark patch beside a ball has at least this many pixels (of the frame; 10: the thin crescent
#: of a ball 3-5 px behind a detection, as in the heaps at the drum wall).
_CRESCENT_PX = 10
#: Lost tracks are tried as the second ball of a pair.
_LOST = True


@njit(cache=True)
def _patch_scan(labels, stats, cand, f, xy, r, pts, starts_pt, cents, bi, bk, bb):
    """The pixels of each patch ``cand[q]`` (row-major, frame coordinates) into ``pts``
    (``starts_pt[q]:starts_pt[q + 1]``), its centroid into ``cents[q]``, and the balls of ``xy``
    beside it (``blob_pairs``' rule) as ``(bi, bk, bb)`` rows: ball, patch, B.  Returns the rows."""
    n = 0
    nb = 0
    reach = 3.0 * r + 2.0
    lim = r + 0.5 + f
    for q in range(cand.shape[0]):
        k = cand[q]
        x0 = stats[k, 0]
        y0 = stats[k, 1]
        w = stats[k, 2]
        h = stats[k, 3]
        starts_pt[q] = n
        sx = 0.0
        sy = 0.0
        for yy in range(h):
            for xx in range(w):
                if labels[y0 + yy, x0 + xx] == k:
                    px = (float(xx + x0) + 0.5) * f - 0.5
                    py = (float(yy + y0) + 0.5) * f - 0.5
                    pts[n, 0] = px
                    pts[n, 1] = py
                    sx += px
                    sy += py
                    n += 1
        m = n - starts_pt[q]
        cx = sx / m
        cy = sy / m
        cents[q, 0] = cx
        cents[q, 1] = cy
        for i in range(xy.shape[0]):
            if not math.hypot(xy[i, 0] - cx, xy[i, 1] - cy) < reach:
                continue
            lo = np.inf
            hi = -np.inf
            for t in range(starts_pt[q], n):
                d = math.hypot(pts[t, 0] - xy[i, 0], pts[t, 1] - xy[i, 1])
                lo = min(lo, d)
                hi = max(hi, d)
            if lo < lim:
                ux = cx - xy[i, 0]
                uy = cy - xy[i, 1]
                nu = max(math.hypot(ux, uy), 1e-9)
                ux = ux / nu
                uy = uy / nu
                s = max(hi - r, 1.0)
                bi[nb] = i
                bk[nb] = q
                bb[nb, 0] = xy[i, 0] + ux * s
                bb[nb, 1] = xy[i, 1] + uy * s
                nb += 1
    starts_pt[cand.shape[0]] = n
    return nb


def reduce_frame(frame):
    """The frame reduced by ``_PATCH_DOWN`` (area average), as the patch searches label it."""
    import cv2

    f = _PATCH_DOWN
    if f == 1:
        return frame
    return cv2.resize(frame, (frame.shape[1] // f, frame.shape[0] // f), interpolation=cv2.INTER_AREA)


def blob_pairs(frame, xy, thr, r_px, *, scale=1.0, mask=None, reduced=None):
    """Starts of pair fits on dark patches (below ``thr``) that no ball of ``xy`` covers.

    Patches are 8-connected, inside ``mask`` and outside every disc of radius
    ``r_px + 0.5`` around ``xy``.  A patch of at least ``_CRESCENT_PX`` pixels
    touching a ball's disc (within ``r_px + 1.5`` of its centre), and of at
    most ``_BLOB_AREA[1]`` discs, is a second ball sticking out beside it:
    ``(i, B)``, B the ball's centre moved towards the patch by how far the
    patch reaches beyond its radius.  A patch of one or two balls' area
    (``_BLOB_AREA`` discs; touching a ball or not) gets two starts ``(A, B)``
    on its major axis, a radius in from either end (or half a pixel either
    side of its centroid if shorter).  Patches longer than ``_BLOB_LONG``
    radii (blades, the hub) are left alone.  ``reduced``: :func:`reduce_frame` of
    ``frame`` if the caller has it.

    Returns
    -------
    (beside, free)
        Lists of ``(i, B)`` and ``(A, B)`` (points as arrays of 2) [px].
    """
    import cv2

    f = _PATCH_DOWN
    r = float(r_px)
    xy = np.asarray(xy, float).reshape(-1, 2)
    img = frame
    if f > 1:
        # the patches on a reduced copy (a quarter of the pixels to label); points are mapped back
        size = (frame.shape[1] // f, frame.shape[0] // f)
        img = reduced if reduced is not None and reduced.shape == (size[1], size[0]) else reduce_frame(frame)
        if mask is not None:
            mask = reduced_mask(mask, f, "nearest")  # (the same copy every frame)
    if img.dtype == np.uint8 or img.dtype == np.uint16:
        dark = (img < math.ceil(thr / scale)).view(np.uint8)  # integer samples: one pass, no copy
    else:
        dark = (img * np.float32(scale) < thr).view(np.uint8)
    if mask is not None:
        dark &= mask
    xs = (xy + 0.5) / f - 0.5  # centres on the reduced copy
    rad = int(round((r + 0.5) / f * 16))
    # the centres and radius rounded to 1/16 px (np.rint rounds halves to even, as round does)
    paint_discs(dark, np.rint(xs * 16) / 16, rad / 16)
    # block-based labelling (Grana's BBDT): the same labels, in the same order, as the default
    # (Spaghetti, also block-based), a third faster here; the boxes and areas in a compiled pass
    n, labels, stats = label_patches(dark)
    stats[:, cv2.CC_STAT_AREA] *= f * f
    disc = math.pi * r * r
    beside, free = [], []
    area_all = stats[:, cv2.CC_STAT_AREA]
    size = np.maximum(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]) * f
    cand = np.nonzero((area_all >= _CRESCENT_PX) & (area_all <= _BLOB_AREA[1] * disc) & (size <= _BLOB_LONG * r))[0]
    cand = np.ascontiguousarray(cand[cand > 0], dtype=np.int64)
    if not len(cand):
        return beside, free
    big = area_all[cand] >= _BLOB_AREA[0] * disc
    # the patches' pixels, centroids and the balls beside them in one compiled pass (pixel
    # coordinates are multiples of half a pixel: their sums, hence the centroids, are exact)
    cap = int(stats[cand, cv2.CC_STAT_AREA].sum() // (f * f)) + 1
    pts_all = np.empty((cap, 2))
    starts_pt = np.empty(len(cand) + 1, np.int64)
    cents_c = np.empty((len(cand), 2))
    bi = np.empty(len(xy) * len(cand) + 1, np.int64)
    bk = np.empty_like(bi)
    bb = np.empty((len(bi), 2))
    nb = _patch_scan(labels, np.ascontiguousarray(stats, dtype=np.int64), cand, f, xy, r, pts_all, starts_pt,
                     cents_c, bi, bk, bb)
    j = 0
    for q in range(len(cand)):
        while j < nb and bk[j] == q:
            beside.append((int(bi[j]), bb[j].copy()))
            j += 1
        if not big[q]:
            continue
        pts = pts_all[starts_pt[q]:starts_pt[q + 1]]
        c = cents_c[q]
        cov = np.cov((pts - c).T)
        val, vec = np.linalg.eigh(cov)
        u = vec[:, 1]
        t = (pts - c) @ u
        half = max(float(t.max() - t.min()) / 2 - r, 0.5)
        free.append((c - half * u, c + half * u))
    return beside, free


#: A pair fit is kept if its rms is below the tracker's limit and below this fraction of the
#: rms of one ball on the same pixels, ...
_GAIN_BETTER = 0.5
#: ... if it explains (robust weight) this share of its pixels and of each ball's own band, ...
_SHARE = 0.8
#: ... and this share of the pixels just outside each ball's disc (its outline against the
#: light; at least ``_OUTLINE_MIN`` of them for the second ball).
_OUTLINE = 0.6
_OUTLINE_MIN = 10
#: ... a lost track's second ball needs no outline pixels, and of those it has this share
#: (:func:`second_outline_ok`)
_OUTLINE_LOST = 0.5
#: ... and where each ball's own band is, its mean residual is less than this fraction of the
#: ball's level (a disc laid on a blade, lighter than a ball, has it well above).
_EXCESS = 0.05
#: Reach of a pair's start [radii]: A may move this far from its start, B twice as far.
_PAIR_SHIFT = 0.6


@njit(cache=True)
def _nearest(p, q):
    """Distance from each point of ``p`` (m, 2) to the nearest of ``q`` (n >= 1, 2), and which
    (the first of equals; a NaN distance wins, as for ``np.min`` / ``np.argmin``)."""
    m = p.shape[0]
    d_min = np.empty(m)
    d_arg = np.empty(m, np.int64)
    for k in range(m):
        best = np.inf
        lim2 = np.inf
        arg = 0
        for i in range(q.shape[0]):
            dx = p[k, 0] - q[i, 0]
            dy = p[k, 1] - q[i, 1]
            if dx * dx + dy * dy > lim2:
                continue  # surely farther than the best so far (hypot and the square root agree to 1e-15)
            d = math.hypot(dx, dy)
            if math.isnan(d):
                best = d
                arg = i
                break
            if d < best or i == 0:
                best = d
                arg = i
                lim2 = d * d * (1.0 + 1e-9)
        d_min[k] = best
        d_arg[k] = arg
    return d_min, d_arg


def second_outline_ok(share, n, lost):
    """Whether a pair's second ball shows enough outline against the light.

    ``share`` and ``n``: the explained share and count of its outline pixels
    (arrays); ``lost``: the second ball is a lost track's.  A ball needs
    ``_OUTLINE_MIN`` outline pixels, ``_OUTLINE`` of them explained; a lost
    track's ball was seen, and where its outline is hidden (the drum wall,
    neighbours all round) its own band, which the pair needs anyway, is enough:
    of the outline pixels it has (if any), ``_OUTLINE_LOST`` must be explained.
    """
    share = np.asarray(share, float)
    n = np.asarray(n, float)
    with np.errstate(invalid="ignore"):
        return ((share >= _OUTLINE) & (n >= _OUTLINE_MIN)) | (np.asarray(lost, bool) & ~(share < _OUTLINE_LOST))


@njit(cache=True)
def _place_pairs(order, keep, a_ok, src_i, res, gain, found, rms, lim2, new_rows, new_rms, kept):
    """:func:`split_pairs`' choice: the pair fits in ``order`` (kept pairs, then first balls alone),
    each placed unless a centre lands within ``sqrt(lim2)`` of one placed before (its own
    detection aside) or its detection is taken.  ``found`` and ``rms`` are updated in place, the
    new rows go into ``new_rows`` / ``new_rms``, ``kept`` marks the pairs placed; returns the
    number of new rows."""
    n = found.shape[0]
    used = np.zeros(n, np.bool_)
    placed = np.empty((n + 2 * res.shape[0], 2))
    for k in range(n):
        placed[k, 0] = found[k, 0]
        placed[k, 1] = found[k, 1]
    n_placed = n
    n_new = 0
    for j in order:
        if not (keep[j] or a_ok[j]):
            break
        i = src_i[j]
        if i >= 0 and used[i]:
            continue
        hit_a = False
        hit_b = False
        for k in range(n_placed):
            if k == i:
                continue
            dx = placed[k, 0] - res[j, 0]
            dy = placed[k, 1] - res[j, 1]
            if dx * dx + dy * dy < lim2:
                hit_a = True
            dx = placed[k, 0] - res[j, 2]
            dy = placed[k, 1] - res[j, 3]
            if dx * dx + dy * dy < lim2:
                hit_b = True
        if not keep[j]:
            # the first ball alone, moved by the pair fit
            if hit_a:
                continue
            used[i] = True
            found[i, 0] = res[j, 0]
            found[i, 1] = res[j, 1]
            placed[i, 0] = res[j, 0]
            placed[i, 1] = res[j, 1]
            continue
        if hit_a or hit_b:
            continue  # a centre on another ball
        if i >= 0:
            used[i] = True
            found[i, 0] = res[j, 0]
            found[i, 1] = res[j, 1]
            found[i, 2] = res[j, 4]
            found[i, 3] = gain[j]
            found[i, 4] = res[j, 10]
            found[i, 5] = res[j, 11]
            rms[i] = res[j, 6]
            placed[i, 0] = res[j, 0]
            placed[i, 1] = res[j, 1]
        else:
            new_rows[n_new, 0] = res[j, 0]
            new_rows[n_new, 1] = res[j, 1]
            new_rows[n_new, 2] = res[j, 4]
            new_rows[n_new, 3] = gain[j]
            new_rows[n_new, 4] = res[j, 10]
            new_rows[n_new, 5] = res[j, 11]
            new_rms[n_new] = res[j, 6]
            n_new += 1
            placed[n_placed, 0] = res[j, 0]
            placed[n_placed, 1] = res[j, 1]
            n_placed += 1
        new_rows[n_new, 0] = res[j, 2]
        new_rows[n_new, 1] = res[j, 3]
        new_rows[n_new, 2] = res[j, 4]
        new_rows[n_new, 3] = gain[j]
        new_rows[n_new, 4] = res[j, 10]
        new_rows[n_new, 5] = res[j, 11]
        new_rms[n_new] = res[j, 6]
        n_new += 1
        placed[n_placed, 0] = res[j, 2]
        placed[n_placed, 1] = res[j, 3]
        n_placed += 1
        kept[j] = True
    return n_new


def split_pairs(frame, found, rms, predicted, template, *, r_px, scale, mask, rms_lim, gain_range,
                noise=0.0, inner_frac=0.6, outer_px=2.5, log=None, reduced=None):
    """Detections with overlapping pairs of silhouettes fitted as two balls.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    found : ndarray, shape (n, 6)
        The frame's detections: ``x_px, y_px, bg, gain, bx, by`` (the fast fits' levels).
    rms : ndarray, shape (n,)
        Their fits' rms (scaled units).
    predicted : ndarray, shape (m, 2)
        Where the active tracks are expected [px]; those with no detection
        within half a radius are tried as the second ball of a pair.
    template : tuple
        The tabulated ball (:func:`tracking.chamber_fit.build_template`), a silhouette.
    r_px, scale, mask
        As for :func:`fit_pairs`.
    rms_lim : float or None
        Largest rms of a kept pair fit (scaled units; None: no limit).
    noise : float
        Noise of the samples (scaled units) for the pair fits' robust weights.
    gain_range : (float, float)
        Gains a kept pair's level may have (relative to the table's).
    reduced : ndarray, optional
        :func:`reduce_frame` of ``frame``, if the caller has it (else it is made here).
    log : list, optional
        Appended with ``(row, kind, kept, start)`` for each pair tried: its
        row of :func:`fit_pairs`, how it was found (0 a patch beside a
        detection, 1 a lost track, 2 a patch on its own), whether both balls
        were kept, and its start (diagnostics).

    Returns
    -------
    (found, rms)
        New arrays: a pair's first ball replaces the detection it started
        from (if any), its second is appended.
    """
    found = np.array(found, float)  # copies: rows are replaced
    rms = np.array(rms, float)
    rms_lim = np.inf if rms_lim is None else float(rms_lim)
    n = len(found)
    r = float(r_px)
    tc = _centre_level(template)
    starts, src, kind = [], [], []
    pred = np.asarray(predicted, float).reshape(-1, 2)
    # the detections' typical background and level (the lost tracks' and the patches' starts)
    bg_med = float(np.median(found[:, 2])) if n else None
    lv_med = float(np.median(found[:, 3])) * tc if n else None
    if len(pred) and _LOST:
        if n:
            d_min, d_arg = _nearest(np.ascontiguousarray(pred), np.ascontiguousarray(found[:, :2]))
            lost = d_min > 0.5 * r
        else:
            lost = np.ones(len(pred), bool)
        bg0 = bg_med
        lv0 = lv_med
        if bg0 is not None:
            # a ball is dark at its centre, wherever it is: a lost track predicted on the light
            # has no ball there (it left, or never was one)
            ix = np.clip(np.rint(pred[:, 0]).astype(int), 0, frame.shape[1] - 1)
            iy = np.clip(np.rint(pred[:, 1]).astype(int), 0, frame.shape[0] - 1)
            lost &= frame[iy, ix] * scale < bg0 + 0.5 * lv0
        li = np.nonzero(lost)[0]
        # each lost track's nearest detection, for all of them at once (python floats: the same values)
        if n and len(li):
            near_li = (d_min[li] < 2.0 * r + 1.0).tolist()
            i_li = d_arg[li].tolist()
        else:
            near_li = [False] * len(li)
            i_li = [0] * len(li)
        fl = found.tolist()
        pl = pred.tolist()
        for q, k in enumerate(li.tolist()):
            if near_li[q]:
                i = i_li[q]
                fi = fl[i]
                starts.append([fi[0], fi[1], pl[k][0], pl[k][1], fi[2], fi[3] * tc])
                src.append((i, -1))
                kind.append(1)
            elif bg0 is not None:
                # two lost tracks overlapping each other
                dl = np.hypot(pred[li, 0] - pred[k, 0], pred[li, 1] - pred[k, 1])
                for k2 in li[(dl < 2.0 * r + 1.0) & (li > k)]:
                    starts.append([pred[k, 0], pred[k, 1], pred[k2, 0], pred[k2, 1], bg0, lv0])
                    src.append((-1, -1))
                    kind.append(1)
    if n >= 8:
        # dark patches no detection covers, of one or two balls' size: an overlapping pair the
        # search did not take for a ball (the union of two discs is no circle)
        bg0 = bg_med
        lv0 = lv_med
        beside, free = blob_pairs(frame, found[:, :2], bg0 + 0.5 * lv0, r, scale=scale, mask=mask, reduced=reduced)
        for i, b in beside:
            starts.append([found[i, 0], found[i, 1], b[0], b[1], found[i, 2], found[i, 3] * tc])
            src.append((i, -1))
            kind.append(0)
        for a, b in free:
            starts.append([a[0], a[1], b[0], b[1], bg0, lv0])
            src.append((-1, -1))
            kind.append(2)
    starts = np.array(starts).reshape(-1, 6)
    kind = np.array(kind, int)
    if not len(starts):
        return found, rms
    res = fit_pairs(frame, starts, template, r_px=r, scale=scale, mask=mask, others=found[:, :2],
                    inner_frac=inner_frac, outer_px=outer_px, noise=noise, lazy=True)
    sep = np.hypot(res[:, 0] - res[:, 2], res[:, 1] - res[:, 3])
    gain = res[:, 5] / tc
    with np.errstate(invalid="ignore"):
        base = (res[:, 8] == 1.0) & (sep >= _MIN_SEP_PX) & (res[:, 6] < rms_lim) \
            & (gain > gain_range[0]) & (gain < gain_range[1]) \
            & (np.hypot(res[:, 0] - starts[:, 0], res[:, 1] - starts[:, 1]) < _PAIR_SHIFT * r) \
            & (np.hypot(res[:, 2] - starts[:, 2], res[:, 3] - starts[:, 3]) < 2 * _PAIR_SHIFT * r)
        base &= res[:, 6] < _GAIN_BETTER * res[:, 9]
        # most pixels explained, and the first ball's own band and outline, at the ball's level
        # (a blade is lighter): its centre is the pair fit's
        a_ok = base & (res[:, 16] >= _SHARE) & (res[:, 13] >= _SHARE) & (res[:, 18] >= _OUTLINE) \
            & (np.abs(res[:, 21]) < _EXCESS)
        # ... the second ball's too (a disc laid inside a dark cluster of other balls explains
        # its middle but not an outline: there is none): both balls are the pair fit's
        keep = a_ok & (res[:, 15] >= _SHARE) & second_outline_ok(res[:, 20], res[:, 19], kind == 1) \
            & (np.abs(res[:, 22]) < _EXCESS)
    if mask is not None:
        for c in (0, 2):
            ix = np.clip(np.rint(res[:, c]).astype(int), 0, frame.shape[1] - 1)
            iy = np.clip(np.rint(res[:, c + 1]).astype(int), 0, frame.shape[0] - 1)
            inside = np.where(np.isfinite(res[:, c]), mask[iy, ix] != 0, False)
            keep &= inside
            if c == 0:
                a_ok &= inside
    # a first ball alone is taken from a pair only where it is a detection of this frame
    a_ok &= np.array([q[0] >= 0 for q in src]) & ~keep
    # pairs first (best improvement first), then first balls alone
    rank = res[:, 6] / np.maximum(res[:, 9], 1e-12)
    order = np.lexsort((rank, ~keep, ~(keep | a_ok)))
    src_i = np.array([q[0] for q in src], np.int64)
    new_rows = np.empty((2 * len(res), 6))
    new_rms = np.empty(2 * len(res))
    kept = np.zeros(len(res), bool)
    n_new = _place_pairs(np.ascontiguousarray(order, dtype=np.int64), keep, a_ok, src_i, res, gain, found, rms,
                         (0.5 * r) ** 2, new_rows, new_rms, kept)
    rows = [found] if n else []
    rr = [rms] if n else []
    if log is not None:
        for j in range(len(res)):
            log.append((res[j].copy(), kind[j], bool(kept[j]), starts[j].copy()))
    if n_new:
        rows.append(new_rows[:n_new])
        rr.append(new_rms[:n_new])
    if not rows:
        return np.zeros((0, 6)), np.zeros(0)
    return np.vstack(rows), np.concatenate(rr)


__all__ = ["silhouette_look", "reduce_frame", "fit_pairs", "fit_pairs_kernel", "blob_pairs", "split_pairs", "second_outline_ok",
           "PAIR_COLUMNS"]
