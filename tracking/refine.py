"""Sub-pixel ball centres: a least-squares fit of an edge-blurred disk model.

The model of the image near one ball is

    I(x, y) = bg + gx (x - x0) + gy (y - y0) + E((r - d) / s) * L(x, y),
    d = sqrt((x - cx)^2 + (y - cy)^2),  E(u) = 1 / (1 + exp(-1.702 u)),

a disk of radius ``r`` centred at ``(cx, cy)`` whose edge is blurred by
about a Gaussian of width ``s`` (the logistic E is within 1 % of the normal
distribution function: optics, pixel integration, slight defocus) on a
background with a linear gradient (uneven light).  The ball's own brightness
``L`` (relative to the background) is one of two models:

* ``flat``: ``L = a``, a silhouette (a backlit ball: ``a < 0``);
* ``shaded``: a sphere lit from one side, ambient plus clamped diffuse light,
  darkened towards the limb::

      L = (a + softplus(lx u + ly v + q w)) * (1 - k + k sqrt(w)),
      u = (x - cx) / r,  v = (y - cy) / r,  w = sqrt(1 - u^2 - v^2),

  ``(u, v, w)`` is the surface normal, ``softplus`` a smooth ``max(0, .)``
  (the side turned away from the light gets ambient light only) and ``k`` the
  strength of the limb darkening of a shiny ball (grazing normals reflect the
  dark surroundings).  On such a ball the rim is brighter than the
  background on the lit side and darker on the other; a model without the
  clamp or the limb is pulled a few tenths of a pixel towards the light.

Only pixels in a band around the edge enter the fit (``inner_frac * r`` to
``r + outer``): the centre is set by the edge, so a specular highlight or
shading inside the ball, which would pull an intensity centroid, has no say.
After the first convergence the fit is repeated with Tukey weights on the
residuals, which discounts what the model cannot explain (a blade edge, a
neighbouring ball, a highlight that reaches the rim).  Pixels can be kept out
of the fit altogether: by a mask (e.g. outside the drum), below a plate line
(the mirror image in a polished plate), or when they lie closer to another
candidate's disk than to this one's (touching and overlapping balls).

Coordinates follow the pixel convention of design.md: x right, y down,
integer values at pixel centres, origin at the centre of the top-left pixel.

The kernel works on the whole frame in its native type (uint8, uint16 or
float32) and a scale factor, so nothing is copied or converted per frame.
"""

from __future__ import annotations

import math
import threading

import numpy as np
from numba import njit

#: Columns of the array returned by :func:`fit_disks`.
FIT_COLUMNS = ("x_px", "y_px", "r_px", "s_px", "bg", "amp", "rms", "n_pix", "n_iter", "status", "spread")
N_FIT = len(FIT_COLUMNS)

#: Status codes of a fit (column ``status``).
OK = 0
TOO_FEW_PIXELS = 1
SINGULAR = 2
MOVED_TOO_FAR = 3
BAD_SHAPE = 4

_K_LOGISTIC = 1.702  # logistic(1.702 u) ~ standard normal CDF of u
_NP = 12  # parameters: cx, cy, r, s, bg, gx, gy, a, lx, ly, q, k (the last four: shaded only)
_RESELECT_PX = 0.2  # a warm-started fit that moved further gets a second round
_BETA = 10.0  # sharpness of the softplus clamp of the diffuse term
_K0 = 0.3  # starting limb darkening
_S_MIN = 0.2
_SQ_MIN = 0.01  # sqrt(1 - rho) is clamped at 0.1 so its slope stays finite at the rim
_S_MAX_FRAC = 0.2  # edge width at most a fifth of the radius (or _S_MAX_PX)
_S_MAX_PX = 2.5


@njit(cache=True)
def _select(img, scale, mask, use_mask, cx, cy, r, inner_frac, outer, cands, self_idx, use_excl,
            plate, sectors, xs, ys, vs, cap, thin, lower_in=0.0):
    """Collect the pixels of the edge band around (cx, cy, r); return how many.

    ``sectors`` (m,) uint8: with m > 0, a pixel whose direction from the centre
    falls in sector ``j`` (of m equal angles from +x towards +y) is used only
    if ``sectors[j]``.
    """
    n_sec = sectors.shape[0]
    h, w = img.shape
    ro = r + outer
    ri = inner_frac * r
    x_lo = max(0, int(math.floor(cx - ro)))
    x_hi = min(w - 1, int(math.ceil(cx + ro)))
    y_lo = max(0, int(math.floor(cy - ro)))
    y_hi = min(h - 1, int(math.ceil(cy + ro)))
    n = 0
    # neighbours that can claim pixels of this band (one pass over the candidates)
    ncand = cands.shape[0]
    nbs = np.empty(ncand if use_excl else 0, np.int64)
    nn = 0
    if use_excl:
        for j in range(ncand):
            if j == self_idx:
                continue
            if abs(cands[j, 0] - cx) < ro + cands[j, 2] + 2.0 and abs(cands[j, 1] - cy) < ro + cands[j, 2] + 2.0:
                nbs[nn] = j
                nn += 1
    for y in range(y_lo, y_hi + 1):
        dy = y - cy
        # the row's pixels that can be in the band, with a pixel's margin each way so that
        # the exact test below decides every pixel it decided before (same pixels, same order);
        # the ones inside the inner circle are jumped over
        if abs(dy) > ro + 1e-6:
            continue
        half = math.sqrt(max(ro * ro - dy * dy, 0.0)) + 1.0
        xa = max(x_lo, int(math.ceil(cx - half)))
        xb = min(x_hi, int(math.floor(cx + half)))
        skip_a = xb + 1
        skip_b = xb
        if abs(dy) < ri - 1.0:
            hole = math.sqrt(ri * ri - dy * dy) - 1.0
            skip_a = int(math.ceil(cx - hole))
            skip_b = int(math.floor(cx + hole))
        x = xa - 1
        while x < xb:
            x += 1
            if x == skip_a and skip_a <= skip_b:
                x = skip_b
                continue
            dx = x - cx
            d = math.sqrt(dx * dx + dy * dy)
            if d > ro or d < ri:
                continue
            if use_mask and mask[y, x] == 0:
                continue
            if plate[0] != 0.0 and y > plate[1] + plate[2] * x - 0.5:
                continue
            if lower_in > 0.0 and d < r - lower_in and dy - plate[2] * dx > 0.0:
                continue  # inside the limb on the plate's side of the ball (it mirrors the plate)
            if thin > 0.0 and abs(d - r) > thin and (x + y) % 2 == 1:
                continue  # away from the edge: every other pixel (a checkerboard)
            if n_sec > 0:
                j = int((math.atan2(dy, dx) / (2.0 * math.pi) + 1.0) * n_sec) % n_sec
                if sectors[j] == 0:
                    continue
            if use_excl:
                own = d - r
                taken = False
                for q in range(nn):
                    j = nbs[q]
                    ex = x - cands[j, 0]
                    ey = y - cands[j, 1]
                    rj = cands[j, 2]
                    lim = rj + 1.5
                    if abs(ex) > lim or abs(ey) > lim:
                        continue
                    dj = math.sqrt(ex * ex + ey * ey)
                    if dj < lim and dj - rj < own:
                        taken = True
                        break
                if taken:
                    continue
            if n < cap:
                xs[n] = x
                ys[n] = y
                vs[n] = img[y, x] * scale
                n += 1
    return n


@njit(cache=True, inline="always")
def _eval_px(cx, cy, r, inv_s, bg, gx, gy, a, lx, ly, q, k, inv_r, x, y, x0, y0, shaded, jm, t, want_jac):
    """:func:`_eval` on the parameters as scalars, with ``inv_s = 1 / s`` and ``inv_r = 1 / r``
    taken once by the caller: a loop over pixels then reads no parameter array and divides
    by neither per pixel (the compiler cannot hoist them: ``jm`` might alias ``p``).
    """
    dx = x - cx
    dy = y - cy
    d = math.sqrt(dx * dx + dy * dy)
    if d < 1e-9:
        d = 1e-9
    u = (r - d) * inv_s
    e = 1.0 / (1.0 + math.exp(-_K_LOGISTIC * u))
    g = _K_LOGISTIC * e * (1.0 - e)  # dE/du
    back = bg + gx * (x - x0) + gy * (y - y0)
    if not shaded:
        level = a
        if want_jac:
            lg = level * g * inv_s
            inv_d = 1.0 / d
            jm[t, 0] = lg * dx * inv_d
            jm[t, 1] = lg * dy * inv_d
            jm[t, 2] = lg
            jm[t, 3] = -lg * u
            jm[t, 4] = 1.0
            jm[t, 5] = x - x0
            jm[t, 6] = y - y0
            jm[t, 7] = e
            for i in range(8, _NP):
                jm[t, i] = 0.0
        return back + e * level
    rho = d * d * inv_r * inv_r
    inside = rho < 1.0 - _SQ_MIN
    w = math.sqrt(1.0 - rho) if inside else math.sqrt(_SQ_MIN)
    sw = math.sqrt(w)
    z = (lx * dx + ly * dy) * inv_r + q * w
    bz = _BETA * z
    if bz > 30.0:
        sp = z
        sg = 1.0
    else:
        ebz = math.exp(bz)
        sp = math.log1p(ebz) * (1.0 / _BETA)
        sg = ebz / (1.0 + ebz)
    amb = a + sp
    lim = 1.0 - k + k * sw
    level = amb * lim
    if want_jac:
        # derivatives of w, sqrt(w) through rho (zero where w is clamped)
        if inside:
            c = inv_r * inv_r / w
            dw_cx = dx * c  # dw/dcx = -(1/2w) drho/dcx, drho/dcx = -2 dx / r^2
            dw_cy = dy * c
            dw_r = rho * inv_r / w
        else:
            dw_cx = 0.0
            dw_cy = 0.0
            dw_r = 0.0
        dsw = 0.5 / sw  # d sqrt(w) / dw
        dz_cx = -lx * inv_r + q * dw_cx
        dz_cy = -ly * inv_r + q * dw_cy
        dz_r = -(lx * dx + ly * dy) * inv_r * inv_r + q * dw_r
        sgl = sg * lim
        akd = amb * k * dsw
        dl_cx = sgl * dz_cx + akd * dw_cx
        dl_cy = sgl * dz_cy + akd * dw_cy
        dl_r = sgl * dz_r + akd * dw_r
        lg = level * g * inv_s
        inv_d = 1.0 / d
        jm[t, 0] = lg * dx * inv_d + e * dl_cx
        jm[t, 1] = lg * dy * inv_d + e * dl_cy
        jm[t, 2] = lg + e * dl_r
        jm[t, 3] = -lg * u
        jm[t, 4] = 1.0
        jm[t, 5] = x - x0
        jm[t, 6] = y - y0
        el = e * lim
        jm[t, 7] = el
        esg = el * sg
        jm[t, 8] = esg * dx * inv_r
        jm[t, 9] = esg * dy * inv_r
        jm[t, 10] = esg * w
        jm[t, 11] = e * amb * (sw - 1.0)
    return back + e * level


@njit(cache=True)
def _eval(p, x, y, x0, y0, shaded, jm, t, want_jac):
    """Model value at (x, y); with ``want_jac`` its gradient goes into row ``t`` of ``jm``.

    Written with few divisions (reciprocals taken once): this runs once per
    pixel per pass and is most of a fit's time (:func:`_jac_res` calls
    :func:`_eval_px` with the reciprocals taken once per pass).
    """
    return _eval_px(p[0], p[1], p[2], 1.0 / p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11],
                    1.0 / p[2], x, y, x0, y0, shaded, jm, t, want_jac)


@njit(cache=True)
def _jac_res(p, xs, ys, vs, n, x0, y0, shaded, jm, rw):
    """Rows of the Jacobian into ``jm[:n]`` and residuals (data - model) into ``rw[:n]``, unweighted."""
    cx, cy, r, inv_s = p[0], p[1], p[2], 1.0 / p[3]
    bg, gx, gy, a = p[4], p[5], p[6], p[7]
    lx, ly, q, k = p[8], p[9], p[10], p[11]
    inv_r = 1.0 / r
    for t in range(n):
        rw[t] = vs[t] - _eval_px(cx, cy, r, inv_s, bg, gx, gy, a, lx, ly, q, k, inv_r, xs[t], ys[t], x0, y0,
                                 shaded, jm, t, True)


@njit(cache=True)
def _accumulate(wts, n, fix_r, a, b, jm, rw):
    """a = J^T W J and b = J^T W r from the rows left by :func:`_jac_res` (scaled in place);
    return the weighted sum of squares."""
    ss = 0.0
    for t in range(n):
        sw = math.sqrt(wts[t])
        res = sw * rw[t]
        rw[t] = res
        ss += res * res
        for i in range(_NP):
            jm[t, i] *= sw
        if fix_r:
            jm[t, 2] = 0.0  # radius held: its column drops out, its step is zero
    jn = jm[:n]
    a[:, :] = np.dot(jn.T, jn)
    b[:] = np.dot(jn.T, rw[:n])
    return ss


@njit(cache=True)
def _normal_eq(p, xs, ys, vs, wts, n, x0, y0, shaded, fix_r, a, b, jm, rw):
    """Fill a = J^T W J and b = J^T W r; return the weighted sum of squares.

    ``jm`` (cap, _NP) and ``rw`` (cap,) are scratch; the products go through BLAS.
    """
    _jac_res(p, xs, ys, vs, n, x0, y0, shaded, jm, rw)
    return _accumulate(wts, n, fix_r, a, b, jm, rw)


@njit(cache=True)
def _solve(a, b, lam, out):
    """Solve (A + lam diag A) x = b by Cholesky; return False if not positive definite."""
    m = np.empty((_NP, _NP))
    for i in range(_NP):
        for k in range(_NP):
            m[i, k] = a[i, k]
        m[i, i] += lam * a[i, i] + 1e-12
    for j in range(_NP):
        sdiag = m[j, j]
        for k in range(j):
            sdiag -= m[j, k] * m[j, k]
        if sdiag <= 0.0:
            return False
        m[j, j] = math.sqrt(sdiag)
        for i in range(j + 1, _NP):
            sv = m[i, j]
            for k in range(j):
                sv -= m[i, k] * m[j, k]
            m[i, j] = sv / m[j, j]
    y = np.empty(_NP)
    for i in range(_NP):
        sv = b[i]
        for k in range(i):
            sv -= m[i, k] * y[k]
        y[i] = sv / m[i, i]
    for i in range(_NP - 1, -1, -1):
        sv = y[i]
        for k in range(i + 1, _NP):
            sv -= m[k, i] * out[k]
        out[i] = sv / m[i, i]
    return True


@njit(cache=True)
def _clamp(p, r_lo, r_hi, s_cap):
    if p[3] < _S_MIN:
        p[3] = _S_MIN
    if p[2] < r_lo:
        p[2] = r_lo
    if p[2] > r_hi:
        p[2] = r_hi
    s_max = s_cap if s_cap > 0.0 else max(_S_MAX_PX, _S_MAX_FRAC * p[2])
    if p[3] > s_max:
        p[3] = s_max


@njit(cache=True)
def _lm(p, xs, ys, vs, wts, n, x0, y0, shaded, fix_r, max_iter, r_lo, r_hi, s_cap, tol, jm, rw, ss_out,
        have_rows, take):
    """Levenberg-Marquardt on p in place; return the number of passes over the pixels.

    Each pass evaluates the normal equations at a trial point; a trial that
    raises the cost is undone and the damping raised.  A step that would move
    the centre and the radius by less than ``tol`` ends the fit without being
    ``ss_out[0]`` receives the weighted sum of squared residuals at the final
    ``p``.  With ``have_rows``, ``jm`` and ``rw`` already hold the unweighted
    rows at ``p`` (:func:`_jac_res`, as the robust weights were taken from them).
    """
    a = np.empty((_NP, _NP))
    b = np.empty(_NP)
    a_t = np.empty((_NP, _NP))
    b_t = np.empty(_NP)
    step = np.empty(_NP)
    trial = np.empty(_NP)
    lam = 1e-3
    it = 1
    if have_rows:
        ss = _accumulate(wts, n, fix_r, a, b, jm, rw)
    else:
        ss = _normal_eq(p, xs, ys, vs, wts, n, x0, y0, shaded, fix_r, a, b, jm, rw)
    while it < max_iter:
        if not _solve(a, b, lam, step):
            lam *= 10.0
            if lam > 1e8:
                break
            continue
        lim = take if it <= 2 else tol
        if abs(step[0]) < lim and abs(step[1]) < lim and abs(step[2]) < lim and lam < 1e-3:
            # converged: a step this small is taken without a pass to check it
            for i in range(_NP):
                p[i] += step[i]
            _clamp(p, r_lo, r_hi, s_cap)
            break
        for i in range(_NP):
            trial[i] = p[i] + step[i]
        _clamp(trial, r_lo, r_hi, s_cap)
        it += 1
        ss_new = _normal_eq(trial, xs, ys, vs, wts, n, x0, y0, shaded, fix_r, a_t, b_t, jm, rw)
        if ss_new <= ss:
            for i in range(_NP):
                p[i] = trial[i]
                b[i] = b_t[i]
                for k in range(_NP):
                    a[i, k] = a_t[i, k]
            ss = ss_new
            lam = max(lam * 0.3, 1e-7)
            if abs(step[0]) < tol and abs(step[1]) < tol and abs(step[2]) < tol:
                break
        else:
            lam *= 4.0
            if lam > 1e8:
                break
    ss_out[0] = ss
    return it


@njit(cache=True)
def _start_levels(p, xs, ys, vs, n, shaded):
    """Initial background (outside the disk) and amplitude (inside minus outside)."""
    so = 0.0
    no = 0
    si = 0.0
    ni = 0
    for t in range(n):
        dx = xs[t] - p[0]
        dy = ys[t] - p[1]
        d = math.sqrt(dx * dx + dy * dy)
        if d > p[2] + 1.0:
            so += vs[t]
            no += 1
        elif d < p[2] - 1.0:
            si += vs[t]
            ni += 1
    if no == 0 or ni == 0:
        return False
    p[4] = so / no
    p[5] = 0.0
    p[6] = 0.0
    contrast = si / ni - p[4]
    p[7] = contrast
    p[8] = 0.0
    p[9] = 0.0
    p[10] = 0.0
    p[11] = 0.0
    if shaded:
        # softplus(0) = log(2) / beta is part of the ambient term at the start
        p[11] = _K0
        p[7] = contrast / (1.0 - _K0 + _K0 * 0.8) - math.log(2.0) / _BETA
    return True


@njit(cache=True)
def _fit_one(img, scale, mask, use_mask, cands, idx, use_excl, plate, sectors, inner_frac, outer,
             max_iter, robust, max_shift, r_max, r_frac_lo, r_frac_hi, s_cap, shaded, fix_r, init,
             has_init, tol, thin, xs, ys, vs, wts, jm, rw, out, pout, take, lower_in):
    cx0 = cands[idx, 0]
    cy0 = cands[idx, 1]
    r0 = cands[idx, 2]
    s0 = cands[idx, 3]
    p = np.empty(_NP)
    p[0] = cx0
    p[1] = cy0
    p[2] = r0
    p[3] = max(s0, _S_MIN)
    if has_init:
        # warm start (the same ball's fit in the previous frame): levels and
        # shading carry over, only the position comes from the candidate
        for k in range(3, _NP):
            p[k] = init[idx, k]
        p[3] = max(p[3], _S_MIN)  # an edge width below the floor (e.g. 0) would divide by zero
    cap = xs.shape[0]
    # the radius may move by a limited factor: a bright highlight inside a
    # shaded ball is itself disk-like and must not capture the fit
    r_lo = max(0.5, r_frac_lo * r0)
    r_hi = min(r_max, r_frac_hi * r0)
    total_it = 0
    status = OK
    n = 0
    # a warm start needs one round unless the ball was found away from where its
    # pixel band was taken; then the band is taken again around the new estimate
    rounds = 1 if has_init == 1 else 2
    ss_last = np.full(1, np.nan)  # weighted squared residuals at the last round's result
    rnd = -1
    while rnd + 1 < rounds:
        rnd += 1
        bx = p[0]
        by = p[1]
        # the pixel set follows the current estimate (a motion-blurred ball is longer than r)
        n = _select(img, scale, mask, use_mask, p[0], p[1], p[2], inner_frac, outer + p[3],
                    cands, idx, use_excl, plate, sectors, xs, ys, vs, cap, thin, lower_in)
        if n < 12:
            status = TOO_FEW_PIXELS
            break
        if rnd == 0 and not has_init:
            if not _start_levels(p, xs, ys, vs, n, shaded):
                status = TOO_FEW_PIXELS
                break
        for t in range(n):
            wts[t] = 1.0
        have_rows = False
        if robust and rnd == rounds - 1:
            # Tukey biweight on residuals scaled by their median absolute deviation
            # (the pass that gives them also gives the Jacobian LM starts from)
            _jac_res(p, xs, ys, vs, n, cx0, cy0, shaded, jm, rw)
            have_rows = True
            res = np.empty(n)
            for t in range(n):
                res[t] = abs(rw[t])
            mad = np.median(res) * 1.4826
            c = 4.685 * max(mad, 1e-6)
            for t in range(n):
                q = res[t] / c
                wts[t] = (1.0 - q * q) ** 2 if q < 1.0 else 0.0
        total_it += _lm(p, xs, ys, vs, wts, n, cx0, cy0, shaded, fix_r, max_iter, r_lo, r_hi, s_cap, tol, jm,
                        rw, ss_last, have_rows, take)
        if abs(p[0] - cx0) > max_shift or abs(p[1] - cy0) > max_shift:
            status = MOVED_TOO_FAR
            break
        if has_init and rounds == 1 and math.hypot(p[0] - bx, p[1] - by) > _RESELECT_PX:
            rounds = 2
    if status == OK and ((not fix_r and (p[2] <= r_lo * 1.0001 or p[2] >= r_hi * 0.9999))
                         or not math.isfinite(p[0] + p[1] + p[2])):
        status = BAD_SHAPE
    ss = ss_last[0]
    sw = 0.0
    if n > 0 and math.isfinite(ss):
        for t in range(n):
            sw += wts[t]
    out[0] = p[0]
    out[1] = p[1]
    out[2] = p[2]
    out[3] = p[3]
    out[4] = p[4]
    out[5] = p[7]
    out[6] = math.sqrt(ss / sw) if sw > 0 else np.nan
    out[7] = n
    out[8] = total_it
    out[9] = status
    # spread of the fitted pixels about their weighted mean: what a ball-free
    # patch would leave as residual; rms / spread near 1 means "nothing there"
    if sw > 0:
        m1 = 0.0
        for t in range(n):
            m1 += wts[t] * vs[t]
        m1 /= sw
        m2 = 0.0
        for t in range(n):
            m2 += wts[t] * (vs[t] - m1) ** 2
        out[10] = math.sqrt(m2 / sw)
    else:
        out[10] = np.nan
    for k in range(_NP):
        pout[k] = p[k]


@njit(cache=True)
def fit_disks_kernel(img, scale, mask, use_mask, cands, use_excl, plate, sectors, inner_frac, outer,
                     max_iter, robust, max_shift, r_max, r_frac_lo, r_frac_hi, s_cap, shaded, fix_r, init,
                     has_init, n_sweeps, out, pout, tol=2e-3, thin=0.0, take=0.0, lower_in=0.0):
    """Fit every candidate ``cands[i] = (x, y, r, s)`` in ``img``; write rows of ``out``.

    Returns the number of fits with status OK.
    """
    return _fit_disks_scratch(img, scale, mask, use_mask, cands, use_excl, plate, sectors, inner_frac, outer,
                              max_iter, robust, max_shift, r_max, r_frac_lo, r_frac_hi, s_cap, shaded, fix_r,
                              init, has_init, n_sweeps, out, pout, tol, thin, take, lower_in,
                              np.empty(0))


@njit(cache=True)
def _scratch_rows(cands, outer, max_shift):
    """Pixels a fit of ``cands`` may collect at most (the size of its scratch arrays)."""
    cap = 64
    for i in range(cands.shape[0]):
        ro = cands[i, 2] + outer + 2.0 * cands[i, 3] + max_shift + 3.0
        c = int(4.0 * ro * ro + 8.0 * ro + 16.0)
        if c > cap:
            cap = c
    return cap


@njit(cache=True)
def _fit_disks_scratch(img, scale, mask, use_mask, cands, use_excl, plate, sectors, inner_frac, outer,
                       max_iter, robust, max_shift, r_max, r_frac_lo, r_frac_hi, s_cap, shaded, fix_r, init,
                       has_init, n_sweeps, out, pout, tol, thin, take, lower_in, scratch):
    """:func:`fit_disks_kernel` with its per-pixel work arrays carved from ``scratch`` (1-D float64)
    when it is long enough, else allocated: a caller fitting one ball per frame keeps one
    scratch array instead of allocating (and first touching) about 0.3 MB per call."""
    cap = _scratch_rows(cands, outer, max_shift)
    need = cap * (_NP + 5)
    work = scratch if scratch.shape[0] >= need else np.empty(need)
    jm = work[:cap * _NP].reshape((cap, _NP))
    o = cap * _NP
    xs = work[o:o + cap]
    ys = work[o + cap:o + 2 * cap]
    vs = work[o + 2 * cap:o + 3 * cap]
    wts = work[o + 3 * cap:o + 4 * cap]
    rw = work[o + 4 * cap:o + 5 * cap]
    n_ok = 0
    # neighbours are excluded by their latest estimate: a refined position
    # replaces the start as soon as it is known, and with exclusion the whole
    # set is fitted a second time from the first results
    work = cands.copy()
    sweeps = n_sweeps if use_excl else 1
    for sweep in range(sweeps):
        n_ok = 0
        for i in range(cands.shape[0]):
            if sweep == 1:
                work[i, 0] = cands[i, 0]
                work[i, 1] = cands[i, 1]
                work[i, 2] = cands[i, 2]
            _fit_one(img, scale, mask, use_mask, work, i, use_excl, plate, sectors, inner_frac, outer,
                     max_iter, robust, max_shift, r_max, r_frac_lo, r_frac_hi, s_cap, shaded, fix_r, init,
                     has_init, tol, thin, xs, ys, vs, wts, jm, rw, out[i], pout[i], max(take, tol), lower_in)
            if out[i, 9] == OK:
                n_ok += 1
                if use_excl:
                    work[i, 0] = out[i, 0]
                    work[i, 1] = out[i, 1]
                    work[i, 2] = out[i, 2]
    return n_ok


_EMPTY_MASK = np.ones((1, 1), np.uint8)
_NO_PLATE = np.zeros(3)
_ALL_SECTORS = np.zeros(0, np.uint8)
_F64 = np.dtype(np.float64)
#: sample types the kernel reads as they are (others are converted to float32)
_NATIVE_TYPES = frozenset((np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.float32)))
#: work arrays of the fits (:func:`_fit_disks_scratch`), kept between calls, one per thread: room
#: for a ball of radius ~30 px; larger fits allocate their own
_SCRATCH_LEN = 64 * 64 * (_NP + 5)
_local = threading.local()


def _scratch() -> np.ndarray:
    buf = getattr(_local, "scratch", None)
    if buf is None:
        buf = _local.scratch = np.zeros(_SCRATCH_LEN)
    return buf
#: the kernel's plate arrays ``(1, y0, slope)``, by line (a tracker passes the same line every frame)
_PLATES: dict = {}


def _plate_array(plate_line) -> np.ndarray:
    """``(1, y0_px, slope)`` for the kernel, made once per line."""
    key = (float(plate_line[0]), float(plate_line[1]))
    arr = _PLATES.get(key)
    if arr is None:
        if len(_PLATES) > 64:
            _PLATES.clear()
        arr = _PLATES[key] = np.array([1.0, key[0], key[1]])
    return arr


def fit_disks(
    frame: np.ndarray,
    candidates: np.ndarray,
    *,
    scale: float = 1.0,
    mask: np.ndarray | None = None,
    exclude_neighbours: bool = False,
    plate_line: tuple[float, float] | None = None,
    inner_frac: float = 0.5,
    outer_px: float = 3.0,
    max_iter: int = 20,
    robust: bool = True,
    max_shift_px: float | None = None,
    r_max_px: float | None = None,
    r_range: tuple[float, float] = (0.7, 1.4),
    model: str = "flat",
    fix_radius: bool = False,
    init: np.ndarray | None = None,
    return_params: bool = False,
    s_max_px: float | None = None,
    sweeps: int = 2,
    sectors: np.ndarray | None = None,
    settle: bool = False,
    tol_px: float = 2e-3,
    thin_px: float | None = None,
    take_px: float | None = None,
    lower_rim_px: float | None = None,
):
    """Refine ball candidates to sub-pixel centres and radii.

    Parameters
    ----------
    frame : ndarray, shape (H, W), uint8, uint16 or float32
        One video frame.
    candidates : ndarray, shape (n, 3) or (n, 4)
        Starting guesses ``x_px, y_px, r_px[, s_px]`` (``s_px``: edge blur width
        [px], default 0.7).
    scale : float
        Multiplies sample values (e.g. ``1 / (2**bits - 1)`` to work in [0, 1]).
    mask : ndarray of uint8, shape (H, W), optional
        Pixels where ``mask == 0`` are ignored (e.g. outside the drum).
    exclude_neighbours : bool
        Ignore pixels that lie closer to another candidate's disk (many balls).
    plate_line : (y0_px, slope), optional
        Ignore pixels below the line ``y = y0_px + slope * x`` (mirror image).
    inner_frac : float
        Inner edge of the fitted band as a fraction of the radius (0 fits the
        whole disk; 0.5 keeps highlights out).
    outer_px : float
        Band reaches this far outside the radius [px] (plus the edge width).
    max_iter : int
        Levenberg-Marquardt iterations per round.
    robust : bool
        Add a final round with Tukey weights on the residuals.
    max_shift_px : float, optional
        A fit whose centre moves further than this from its start fails
        (status ``MOVED_TOO_FAR``); default the starting radius.
    r_max_px : float, optional
        Largest radius accepted [px]; default three times the largest start.
    r_range : (lo, hi)
        The fitted radius stays within these factors of its start; a fit that
        ends on a bound fails (status ``BAD_SHAPE``).
    model : {"flat", "shaded"}
        The ball's brightness model (see the module notes): a silhouette, or a
        sphere lit from one side.
    fix_radius : bool
        Hold the radius at its start (a ball of known size): fewer unknowns,
        and no smaller disk inside a shaded ball to settle on.
    init : ndarray, shape (n, 12), optional
        Full parameter vectors to start from (``params`` of an earlier call,
        e.g. the same balls in the previous frame); the position and radius
        still come from ``candidates``.  One round instead of two.
    return_params : bool
        Also return the full fitted parameter vectors, shape (n, 12).
    s_max_px : float, optional
        Largest edge width [px]; default ``max(2.5, 0.2 r)`` (motion blur).
        A sharp, still ball is better held to about 1 px, so the edge width
        cannot trade against the radius.
    sweeps : int
        With ``exclude_neighbours``: passes over all candidates (the second
        uses the neighbours' refined positions; 1 when the starts are good).
    sectors : ndarray of bool, shape (m,), optional
        Use only the pixels in the directions (from the centre) of the sectors
        that are True: sector ``j`` spans the angles ``2 pi j / m`` to
        ``2 pi (j + 1) / m`` from +x towards +y (down).  Leaves out the part of
        the rim that has no contrast (see :func:`tracking.rim.rim_contrast`).
    settle : bool
        With ``init``: two rounds as from a cold start (the robust weights are
        taken at the first round's result, not at the start), so that a start
        a few tenths of a pixel off cannot down-weight the very pixels that
        would move the fit; costs a second round.
    tol_px : float
        Convergence: an accepted step moving centre and radius by less than
        this [px] ends a round.  1e-2 saves one pass in four on clean footage
        but loses a front-lit ball in 5 % sensor noise (a round ended before a
        slow slide was over), so the default stays at 2e-3.
    thin_px : float, optional
        Pixels further than this [px] from the current rim (inside: the shading;
        outside: the background) are taken on a checkerboard only, every other
        pixel; the rim itself, which sets the centre, is taken whole.  Fewer
        pixels per pass for a fit that starts near its answer (a tracked ball).
    take_px : float, optional
        A round's first or second step (computed from at most two passes) that moves the
        centre and the radius by less than this [px] is taken without a pass to check it
        and ends the round, as any step below ``tol_px`` is (default: ``tol_px``, nothing
        changes).  For a warm start near its answer such a step is a Gauss-Newton step close
        to the minimum: 0.03 px saves 1.2 passes of 4 on a tracked ball; later steps (a fit
        still sliding) keep ``tol_px``.

    Returns
    -------
    ndarray, shape (n, 11), float64
        Columns :data:`FIT_COLUMNS`: ``x_px, y_px, r_px, s_px, bg, amp, rms, n_pix,
        n_iter, status, spread``; ``bg``, ``amp`` (the ball's level ``a``), ``rms``
        and ``spread`` (standard deviation of the fitted pixels: the rms a fit
        with no ball would leave) in scaled sample units; ``n_iter`` counts
        passes over the pixels.
    """
    if model not in ("flat", "shaded"):
        raise ValueError(f"model {model!r}: must be 'flat' or 'shaded'")
    # the checks and conversions below run once per call, and a tracked ball in drop mode is one
    # call per frame: they are written to cost little (no copies of arrays already in shape)
    cands = candidates
    if not (type(cands) is np.ndarray and cands.dtype == _F64):
        cands = np.asarray(cands, dtype=np.float64)
    if cands.ndim != 2 or cands.shape[1] not in (3, 4):
        raise ValueError(f"candidates of shape {cands.shape}: need (n, 3) or (n, 4)")
    n_c = cands.shape[0]
    if cands.shape[1] == 3:
        cands = np.column_stack([cands, np.full(n_c, 0.7)])
    if not cands.flags.c_contiguous:
        cands = np.ascontiguousarray(cands)
    out = np.zeros((n_c, N_FIT))
    pout = np.zeros((n_c, _NP))
    if n_c == 0:
        return (out, pout) if return_params else out
    has_init = 0 if init is None else (2 if settle else 1)
    if has_init:
        if not (type(init) is np.ndarray and init.dtype == _F64 and init.flags.c_contiguous):
            init = np.ascontiguousarray(init, dtype=np.float64)
        if init.shape != (n_c, _NP):
            raise ValueError(f"init of shape {init.shape}: need ({n_c}, {_NP})")
    else:
        init = pout
    if frame.dtype not in _NATIVE_TYPES:
        frame = frame.astype(np.float32)
    use_mask = mask is not None
    m = np.ascontiguousarray(mask, dtype=np.uint8) if use_mask else _EMPTY_MASK
    plate = _NO_PLATE if plate_line is None else _plate_array(plate_line)
    if max_shift_px is None or r_max_px is None:
        r_big = float(cands[0, 2]) if n_c == 1 else float(cands[:, 2].max())
        if max_shift_px is None:
            max_shift_px = max(2.0, r_big)
        if r_max_px is None:
            r_max_px = 3.0 * r_big + 3.0
    sec = _ALL_SECTORS if sectors is None else np.ascontiguousarray(sectors, dtype=np.uint8)
    _fit_disks_scratch(frame, float(scale), m, use_mask, cands, bool(exclude_neighbours), plate, sec,
                       float(inner_frac), float(outer_px), int(max_iter), bool(robust),
                       float(max_shift_px), float(r_max_px), float(r_range[0]), float(r_range[1]),
                       0.0 if s_max_px is None else float(s_max_px), model == "shaded", bool(fix_radius), init,
                       has_init, int(sweeps), out, pout, float(tol_px),
                       0.0 if thin_px is None else float(thin_px), 0.0 if take_px is None else float(take_px),
                       0.0 if lower_rim_px is None or plate_line is None else float(lower_rim_px), _scratch())
    return (out, pout) if return_params else out


__all__ = ["fit_disks", "fit_disks_kernel", "FIT_COLUMNS", "OK"]
