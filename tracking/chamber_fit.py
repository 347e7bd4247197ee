"""Fast per-ball fits for chamber mode: one tabulated ball image, a few Gauss-Newton steps.

In a chamber clip every ball has the same radius and is lit by the same light,
so the disk model of :mod:`tracking.refine` fitted once to a typical ball
(edge width, shading, limb darkening) describes them all up to a gain and an
offset.  That model is tabulated once on a fine grid, with its analytic
gradient, and each ball of each frame is then fitted as

    I(x, y) = b + bx (x - x0) + by (y - y0) + g T(x - cx, y - cy),

six parameters (``cx, cy`` non-linear, the rest linear) over the pixels of the
edge band ``inner_frac * r <= d <= r + outer`` (the specular highlight inside
is left out, as in the full fit).  A table look-up (bilinear, of the value and
both derivatives) replaces a dozen transcendental functions per pixel, and a
start at the track's prediction needs two to four steps.

Overlapping and touching balls: a pixel within ``r + excl_margin`` of a
neighbour's centre (its latest estimate: fitted if already done in this
frame, else its start) is left out of the fit.  Whichever of the two is in
front, the pixels left are then those of one ball or of the background, so a
partly hidden ball is fitted on its visible crescent alone.

Layers: :func:`build_template` (the table), :func:`fit_balls_kernel` (all
balls of one frame, ``@njit``, writes rows of ``out``) and :func:`fit_balls`
(validates, allocates, returns the array).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .linsolve import damp, eliminate
from .refine import _eval as _disk_model
from .ring_rows import row_runs, segment

#: Columns of the array returned by :func:`fit_balls`.
FAST_COLUMNS = ("x_px", "y_px", "gain", "bg", "bx", "by", "rms", "spread", "n_pix", "n_iter", "status", "n_front")
N_FAST = len(FAST_COLUMNS)
#: Index of each column.
COL = {name: k for k, name in enumerate(FAST_COLUMNS)}

#: Status codes (column ``status``).
OK = 0
TOO_FEW_PIXELS = 1
SINGULAR = 2
MOVED_TOO_FAR = 3
NO_BALL = 4  # after the coarse stage the gain is far below a ball's: not worth finishing
_MIN_COARSE_GAIN = 0.25

_NPAR = 6  # cx, cy, b, g, bx, by
_MIN_PIX = 30


@njit(cache=True)
def _template_kernel(p, shaded, half, step, tab):
    """Tabulate the model ``p`` (centre at 0, no background) and its gradient."""
    n = tab.shape[0]
    jm = np.empty((1, p.shape[0]))
    for iy in range(n):
        y = -half + iy * step
        for ix in range(n):
            x = -half + ix * step
            v = _disk_model(p, x, y, 0.0, 0.0, shaded, jm, 0, True)
            tab[iy, ix, 0] = v
            # the model's derivative by the centre is minus the derivative by the offset
            tab[iy, ix, 1] = -jm[0, 0]
            tab[iy, ix, 2] = -jm[0, 1]


def build_template(params: np.ndarray, *, shaded: bool = True, margin_px: float = 4.0,
                   step_px: float = 0.125):
    """Tabulate a ball's image and its gradient on a fine grid.

    Parameters
    ----------
    params : ndarray, shape (12,)
        Full disk-model parameters (``return_params`` of
        :func:`tracking.refine.fit_disks`); centre, background and its gradient
        are ignored (the table is centred at 0 on a zero background).
    shaded : bool
        Shaded-sphere model (else a flat disk).
    margin_px : float
        The table reaches ``r + margin_px`` from the centre [px].
    step_px : float
        Grid spacing [px].

    Returns
    -------
    (table, half_px, step_px)
        ``table`` of shape (n, n, 3), float32: the ball's image above the
        background in scaled sample units and its derivatives by x and y
        [1/px] (interleaved, so one look-up touches few cache lines), sampled
        at ``-half_px + k * step_px`` along each axis (first index = y).
    """
    p = np.array(params, dtype=np.float64).copy()
    p[0] = p[1] = 0.0
    p[4] = p[5] = p[6] = 0.0
    half = float(math.ceil((p[2] + margin_px) / step_px) * step_px)
    n = int(round(2 * half / step_px)) + 1
    tab = np.empty((n, n, 3), np.float32)
    _template_kernel(p, bool(shaded), half, float(step_px), tab)
    return tab, half, float(step_px)


@njit(cache=True, inline="always")
def _grid(half, inv_step, px, py):
    """Table index of pixel (0, 0) and the bilinear weights, for a ball centred at (px, py).

    Pixels sit at integer coordinates and the table has ``m = 1 / step`` (an
    integer) samples per pixel, so every pixel of one ball has the same
    fractional table position: pixel (x, y) reads the samples at
    ``(iy0 + m y, ix0 + m x)`` and their neighbours with these weights.
    """
    fx = (half - px) * inv_step
    fy = (half - py) * inv_step
    ix0 = int(math.floor(fx))
    iy0 = int(math.floor(fy))
    ax = fx - ix0
    ay = fy - iy0
    return ix0, iy0, (1.0 - ax) * (1.0 - ay), ax * (1.0 - ay), (1.0 - ax) * ay, ax * ay


@njit(cache=True, inline="always")
def _at(tab, ix, iy, w00, w01, w10, w11, res):
    """Value and gradient of the table at sample (iy, ix) with the weights of :func:`_grid`; 0 outside."""
    n = tab.shape[0]
    if ix < 0 or iy < 0 or ix >= n - 1 or iy >= n - 1:
        res[0] = 0.0
        res[1] = 0.0
        res[2] = 0.0
        return
    res[0] = w00 * tab[iy, ix, 0] + w01 * tab[iy, ix + 1, 0] + w10 * tab[iy + 1, ix, 0] + w11 * tab[iy + 1, ix + 1, 0]
    res[1] = w00 * tab[iy, ix, 1] + w01 * tab[iy, ix + 1, 1] + w10 * tab[iy + 1, ix, 1] + w11 * tab[iy + 1, ix + 1, 1]
    res[2] = w00 * tab[iy, ix, 2] + w01 * tab[iy, ix + 1, 2] + w10 * tab[iy + 1, ix, 2] + w11 * tab[iy + 1, ix + 1, 2]


@njit(cache=True)
def _claim_fill(shape_h, shape_w, mask, use_mask, cnt):
    """``cnt`` (H, W) uint8 set to 0 inside the mask and 255 outside it (0 everywhere without one)."""
    if use_mask:
        for y in range(shape_h):
            for x in range(shape_w):
                cnt[y, x] = 0 if mask[y, x] != 0 else 255
    else:
        cnt[:, :] = 0


@njit(cache=True)
def claim_map(shape_h, shape_w, cur, excl_r, mask, use_mask, cnt):
    """Count, per pixel, the balls within ``excl_r`` of it (255 outside the mask).

    ``cnt`` (H, W) uint8 is filled in place; a ball's own disc is taken off
    again when its pixels are gathered.
    """
    _claim_fill(shape_h, shape_w, mask, use_mask, cnt)
    for i in range(cur.shape[0]):
        _paint(cnt, cur[i, 0], cur[i, 1], excl_r, 1)


@njit(cache=True)
def claim_map_radii(shape_h, shape_w, cur, excl, mask, use_mask, cnt):
    """:func:`claim_map` with a radius of its own for each ball: ``excl`` (n,) [px]."""
    _claim_fill(shape_h, shape_w, mask, use_mask, cnt)
    for i in range(cur.shape[0]):
        _paint(cnt, cur[i, 0], cur[i, 1], excl[i], 1)


@njit(cache=True)
def _claims(cur, others, excl_c, excl_o, mask, use_mask, with_others, cnt, cnt_o):
    """The claim maps of :func:`fit_balls_kernel`: ``cnt`` counts the balls ``cur`` (n, 2) and ``others`` (m, 2).

    ``excl_c`` (n,) and ``excl_o`` (m,) are the radii of their claims [px].
    With ``with_others``, ``cnt_o`` (H, W) also receives the claims of
    ``others`` alone wherever the mask is set (255 outside it, like ``cnt``:
    :func:`_front_pixels` never reads it there).  The counts add, so the
    others are painted first and copied, then the balls ``cur`` added: each
    disc is painted once.
    """
    claim_map_radii(cnt.shape[0], cnt.shape[1], others, excl_o, mask, use_mask, cnt)
    if with_others:
        for y in range(cnt.shape[0]):  # (a loop: an array assignment would copy through a temporary)
            src = cnt[y]
            dst = cnt_o[y]
            for x in range(cnt.shape[1]):
                dst[x] = src[x]
    for j in range(cur.shape[0]):
        _paint(cnt, cur[j, 0], cur[j, 1], excl_c[j], 1)


@njit(cache=True)
def _paint(cnt, cx, cy, rad, delta):
    """Add ``delta`` to the count of every pixel within ``rad`` of (cx, cy) (255 stays)."""
    h, w = cnt.shape
    r2 = rad * rad
    d8 = np.uint8(delta & 0xFF)  # delta mod 256: c + d8 stored as uint8 is c + delta stored as uint8
    y_lo = max(0, int(math.ceil(cy - rad)))
    y_hi = min(h - 1, int(math.floor(cy + rad)))
    for y in range(y_lo, y_hi + 1):
        dy = y - cy
        half = math.sqrt(max(r2 - dy * dy, 0.0))
        x_lo = max(0, int(math.ceil(cx - half)))
        x_hi = min(w - 1, int(math.floor(cx + half)))
        # the ends of the run may fail the exact test (rounding of the square root); the
        # distance grows with |x - cx|, so once both ends pass so does every pixel between
        while x_lo <= x_hi and not ((x_lo - cx) * (x_lo - cx) + dy * dy < r2):
            x_lo += 1
        while x_hi >= x_lo and not ((x_hi - cx) * (x_hi - cx) + dy * dy < r2):
            x_hi -= 1
        if x_hi < x_lo:
            continue
        # the run as its own slice, indexed from 0: the loop vectorises (about half the time of
        # indexing the row by column); the same sums, wrapped to uint8 as before
        run = cnt[y, x_lo:x_hi + 1]
        for k in range(run.shape[0]):
            c = run[k]
            run[k] = c if c == 255 else c + d8


@njit(cache=True)
def _gather(img, scale, cnt, cx, cy, r_in, r_out, own_x, own_y, excl_r, sub, xs, ys, vs, arc):
    """Every ``sub``-th pixel of the band ``r_in..r_out`` around (cx, cy) that no other ball claims.

    ``cnt`` counts the claims (see :func:`claim_map`); the ball's own claim, a
    disc of ``excl_r`` around (own_x, own_y), is discounted.  Returns how many.
    Pixels are taken row by row, left to right; each row skips the run of
    pixels that lie inside ``r_in`` by a margin of a pixel (they would fail the
    distance test anyway), and the ``sub``-th pixel is picked by a countdown.
    ``arc = (ux, uy, c)``: pixels whose direction from the centre is within
    ``acos(c)`` of the unit vector (ux, uy) are left out (the side where the
    shadow falls; ``c > 1``: none).
    """
    ux = arc[0]
    uy = arc[1]
    ac = arc[2]
    use_arc = ac <= 1.0
    ac2 = ac * ac
    h, w = img.shape
    ri2 = r_in * r_in
    ro2 = r_out * r_out
    e2 = excl_r * excl_r
    cap = xs.shape[0]
    n = 0
    skip = 0  # accepted pixels still to pass over before the next one is taken
    y_lo = max(0, int(math.ceil(cy - r_out)))
    y_hi = min(h - 1, int(math.floor(cy + r_out)))
    for y in range(y_lo, y_hi + 1):
        dy = y - cy
        # pixels x_in_lo..x_in_hi are inside the inner circle for sure (|dx| < half_in - 1)
        x_lo, x_hi, x_in_lo, x_in_hi = row_runs(cx, dy, ro2, ri2, w, 0)
        oy = y - own_y
        x = x_lo
        while x <= x_hi:
            if x == x_in_lo:
                x = x_in_hi + 1
                continue
            dx = x - cx
            d2 = dx * dx + dy * dy
            if d2 > ro2 or d2 < ri2:
                x += 1
                continue
            c = cnt[y, x]
            if c == 255:
                x += 1
                continue
            if use_arc:
                dot = dx * ux + dy * uy
                if dot > 0.0 and dot * dot > ac2 * d2:
                    x += 1
                    continue
            ox = x - own_x
            if ox * ox + oy * oy < e2:
                c -= 1
            if c > 0:
                x += 1
                continue
            if skip > 0:
                skip -= 1
                x += 1
                continue
            skip = sub - 1
            if n < cap:
                xs[n] = x
                ys[n] = y
                vs[n] = img[y, x] * scale
                n += 1
            x += 1
    return n


#: A ball's shadow side is widened to the share of its ring in shadow only where at least
#: this share of the ring is free of neighbours (in a heap the dark gaps between the balls
#: are no shadow side).
_WIDE_ARC_RING = 0.5


@njit(cache=True)
def _shadow_side(img, scale, cnt, cx, cy, r, own_x, own_y, excl_r, bg, thr, half_cos, arc):
    """The side of a ball where its shadow falls, from the ring ``r + 1 .. r + 3.5`` around it.

    Unclaimed ring pixels darker than ``bg`` by more than ``thr`` are the
    shadow's; if they are at least a tenth of the ring, ``arc`` becomes their
    mean direction with the wider of ``half_cos`` and the half angle of an
    arc holding that share of the ring (``pi k / n``, at most pi / 2: the
    shadow of a ball far from the wall is wider than the clip's median one,
    and the part of it left in the band pulls the fit towards it; only where
    at least ``_WIDE_ARC_RING`` of the ring is unclaimed), else no arc.
    """
    h, w = img.shape
    ri = r + 1.0
    ro = r + 3.5
    ri2 = ri * ri
    ro2 = ro * ro
    e2 = excl_r * excl_r
    sx = 0.0
    sy = 0.0
    n = 0
    n_all = 0
    k = 0
    for y in range(max(0, int(math.ceil(cy - ro))), min(h - 1, int(math.floor(cy + ro))) + 1):
        dy = y - cy
        oy = y - own_y
        # the row's run of the outer disc, a pixel wider each side, less the run surely inside
        # the inner circle (the test below decides; the pixels and their order are the same)
        x_lo, x_hi, in_lo, in_hi = row_runs(cx, dy, ro2, ri2, w, 1)
        for seg in range(2):  # left of the inner run, then right of it
            lo, hi = segment(seg, x_lo, x_hi, in_lo, in_hi)
            for x in range(lo, hi):
                dx = x - cx
                d2 = dx * dx + dy * dy
                if d2 < ri2 or d2 > ro2:
                    continue
                n_all += 1
                c = cnt[y, x]
                if c == 255:
                    continue
                ox = x - own_x
                if ox * ox + oy * oy < e2:
                    c -= 1
                if c > 0:
                    continue
                n += 1
                if bg - img[y, x] * scale > thr:
                    k += 1
                    dd = math.sqrt(d2)
                    sx += dx / dd
                    sy += dy / dd
    nrm = math.hypot(sx, sy)
    if k < 0.1 * n or nrm <= 0.0:
        arc[2] = 2.0
        return
    arc[0] = sx / nrm
    arc[1] = sy / nrm
    arc[2] = half_cos
    if n >= _WIDE_ARC_RING * n_all:
        arc[2] = min(half_cos, math.cos(min(math.pi * k / n, 0.5 * math.pi)))


@njit(cache=True)
def _shadow_sides_kernel(img, scale, xy, r, wall, thr, half_cos, cnt, out):
    arc = np.empty(3)
    for i in range(xy.shape[0]):
        _shadow_side(img, scale, cnt, xy[i, 0], xy[i, 1], r, -1e9, -1e9, 1.0, wall, thr, half_cos, arc)
        out[i, 0] = arc[0]
        out[i, 1] = arc[1]
        out[i, 2] = arc[2]


def shadow_sides(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0, wall: float,
                 thr: float, half_angle: float) -> np.ndarray:
    """Each ball's shadow side as the band fit's ``shadow_local`` finds it, neighbours not left out.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
    xy : ndarray, shape (n, 2)
        Centres [px] (of balls with no neighbour near: the ring round each is taken whole).
    r_px : float
        Ball radius [px].
    wall, thr : float
        The far wall's level and how much darker a shadow's pixel is (scaled units).
    half_angle : float
        The clip's half angle of the shadow side [rad] (0 .. pi / 2).

    Returns
    -------
    ndarray, shape (n, 3)
        ``(ux, uy, cos_half)`` rows as :func:`fit_balls` uses them (``cos_half`` 2: no shadow side).
    """
    if not 0.0 <= half_angle <= math.pi / 2:
        raise ValueError(f"half_angle={half_angle!r}: need 0 .. pi/2 rad")
    xy = np.ascontiguousarray(np.asarray(xy, np.float64).reshape(-1, 2))
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    out = np.empty((len(xy), 3))
    cnt = np.zeros((1, 1), np.uint8) if len(xy) == 0 else np.zeros(frame.shape, np.uint8)
    _shadow_sides_kernel(frame, float(scale), xy, float(r_px), float(wall), float(thr), math.cos(half_angle), cnt,
                         out)
    return out


@njit(cache=True)
def _front_pixels(img, scale, cnt, cnt_o, only_o, p, r_in, r_front, own_x, own_y, excl_r, sub, x0, y0, tab, half,
                  inv_step, thr, arc):
    """Pixels of the band inside ``r_front`` of the fitted centre that a neighbour claims but the fit explains.

    A ball in front of a neighbour covers the part of the neighbour's disc
    that lies inside its own: those pixels show this ball, and the fitted
    model (``p``) predicts them to within ``thr``.  A ball behind the
    neighbour is hidden there: its edge, which the model puts inside
    ``r_front``, is not seen.  Every ``sub``-th such pixel is tested; returns
    how many pass, in pixels of the whole band.  ``only_o``: only pixels that
    no other fitted ball claims, only balls found otherwise (``cnt_o``, their
    claim counts).
    """
    h, w = img.shape
    ri2 = r_in * r_in
    rf2 = r_front * r_front
    e2 = excl_r * excl_r
    m = int(round(inv_step))
    ix0, iy0, w00, w01, w10, w11 = _grid(half, inv_step, p[0], p[1])
    nt = tab.shape[0]
    cx = p[0]
    cy = p[1]
    n = 0
    k = 0
    y_lo = max(0, int(math.ceil(cy - r_front)))
    y_hi = min(h - 1, int(math.floor(cy + r_front)))
    for y in range(y_lo, y_hi + 1):
        dy = y - cy
        half_w = math.sqrt(max(rf2 - dy * dy, 0.0))
        x_lo = max(0, int(math.ceil(cx - half_w)))
        x_hi = min(w - 1, int(math.floor(cx + half_w)))
        oy = y - own_y
        for x in range(x_lo, x_hi + 1):
            dx = x - cx
            d2 = dx * dx + dy * dy
            if d2 > rf2 or d2 < ri2:
                continue
            c = cnt[y, x]
            if c == 255:
                continue
            if arc[2] <= 1.0:
                dot = dx * arc[0] + dy * arc[1]
                if dot > 0.0 and dot * dot > arc[2] * arc[2] * d2:
                    continue
            ox = x - own_x
            if ox * ox + oy * oy < e2:
                c -= 1
            if c <= 0:
                continue  # the fit's own pixel, not a neighbour's
            if only_o and c != cnt_o[y, x]:
                continue  # another new ball claims it
            k += 1
            if (k - 1) % sub != 0:
                continue
            ix = ix0 + m * x
            iy = iy0 + m * y
            tv = 0.0
            if ix >= 0 and iy >= 0 and ix < nt - 1 and iy < nt - 1:
                tv = w00 * tab[iy, ix, 0] + w01 * tab[iy, ix + 1, 0] + w10 * tab[iy + 1, ix, 0] + w11 * tab[iy + 1, ix + 1, 0]
            e = img[y, x] * scale - (p[2] + p[4] * (x - x0) + p[5] * (y - y0) + p[3] * tv)
            if abs(e) < thr:
                n += 1
    return n * sub


@njit(cache=True)
def _index_pixels(xs, ys, n, m, nt, off, box):
    """Each gathered pixel's offset into the flattened table, and the pixels' bounding box.

    ``off[t] = 3 (m ys[t] nt + m xs[t])``: pixel (x, y) of a ball whose pixel
    (0, 0) reads table sample (iy0, ix0) reads ``3 (iy0 nt + ix0) + off[t]``
    (:func:`_normal`); ``box = (x_min, x_max, y_min, y_max)`` lets a pass test
    once whether every look-up is inside the table.
    """
    x_lo = y_lo = 1 << 40
    x_hi = y_hi = -(1 << 40)
    for t in range(n):
        x = int(xs[t])
        y = int(ys[t])
        off[t] = 3 * (m * y * nt + m * x)
        x_lo = min(x_lo, x)
        x_hi = max(x_hi, x)
        y_lo = min(y_lo, y)
        y_hi = max(y_hi, y)
    box[0] = x_lo
    box[1] = x_hi
    box[2] = y_lo
    box[3] = y_hi


@njit(cache=True)
def _normal(p, xs, ys, vs, wt, n, stride, x0, y0, tab, half, inv_step, a, b, lk, rb, flat, off, box):
    """Normal equations (a = J^T W J, b = J^T W res) at p; return the weighted sum of squares.

    The (unweighted) residuals go into ``rb`` (every ``stride``-th entry).
    ``lk`` (3, >= n) is scratch: the table's value and gradient at each pixel,
    looked up first, so that the sums (:func:`_accumulate`) run over plain
    arrays.  ``flat`` is ``tab`` flattened, ``off`` and ``box`` the pixels'
    offsets and bounding box (:func:`_index_pixels`): where the whole box
    reads inside the table, the look-ups index ``flat`` directly (the same
    samples and arithmetic as the indexed look-up with its bounds tests).
    """
    m = int(round(inv_step))  # table samples per pixel (fit_balls checks it is an integer)
    ix0, iy0, w00, w01, w10, w11 = _grid(half, inv_step, p[0], p[1])
    nt = tab.shape[0]
    q = 0
    if ix0 + m * box[0] >= 0 and iy0 + m * box[2] >= 0 and ix0 + m * box[1] < nt - 1 and iy0 + m * box[3] < nt - 1:
        base = 3 * (iy0 * nt + ix0)
        rs = 3 * nt
        for t in range(0, n, stride):
            k = base + off[t]
            lk[0, q] = w00 * flat[k] + w01 * flat[k + 3] + w10 * flat[k + rs] + w11 * flat[k + rs + 3]
            lk[1, q] = w00 * flat[k + 1] + w01 * flat[k + 4] + w10 * flat[k + rs + 1] + w11 * flat[k + rs + 4]
            lk[2, q] = w00 * flat[k + 2] + w01 * flat[k + 5] + w10 * flat[k + rs + 2] + w11 * flat[k + rs + 5]
            q += 1
        return _accumulate(p, xs, ys, vs, wt, n, stride, x0, y0, a, b, lk, rb)
    for t in range(0, n, stride):
        ix = ix0 + m * int(xs[t])
        iy = iy0 + m * int(ys[t])
        if ix < 0 or iy < 0 or ix >= nt - 1 or iy >= nt - 1:
            lk[0, q] = 0.0
            lk[1, q] = 0.0
            lk[2, q] = 0.0
        else:
            for c in range(3):
                lk[c, q] = (w00 * tab[iy, ix, c] + w01 * tab[iy, ix + 1, c] + w10 * tab[iy + 1, ix, c]
                            + w11 * tab[iy + 1, ix + 1, c])
        q += 1
    return _accumulate(p, xs, ys, vs, wt, n, stride, x0, y0, a, b, lk, rb)


@njit(cache=True, inline="always", fastmath={"reassoc", "nsz", "contract"})
def _sums(p, xs, ys, vs, wt, nq, stride, x0, y0, lk, rb):
    """The loop of :func:`_accumulate` over ``nq`` pixels ``stride`` apart: its 28 sums.

    Inlined where it is called: with ``stride`` the constant 1 there the loads
    are contiguous and the loop vectorises (the reduction reordered, as its
    fast-math flags allow); with a stride that is a variable it runs pixel by
    pixel, about four times slower per pixel.
    """
    g = p[3]
    pb = p[2]
    pbx = p[4]
    pby = p[5]
    ss = 0.0
    s00 = s01 = s02 = s03 = s04 = s05 = 0.0
    s11 = s12 = s13 = s14 = s15 = 0.0
    s22 = s23 = s24 = s25 = 0.0
    s33 = s34 = s35 = 0.0
    s44 = s45 = 0.0
    s55 = 0.0
    r0 = r1 = r2 = r3 = r4 = r5 = 0.0
    for q in range(nq):
        t = q * stride
        tv = lk[0, q]
        tx = lk[1, q]
        ty = lk[2, q]
        ux = xs[t] - x0
        uy = ys[t] - y0
        res = vs[t] - (pb + pbx * ux + pby * uy + g * tv)
        rb[t] = res
        wq = wt[t]
        ss += wq * res * res
        j0 = -g * tx
        j1 = -g * ty
        w0 = wq * j0
        w1 = wq * j1
        w3 = wq * tv
        w4 = wq * ux
        w5 = wq * uy
        s00 += w0 * j0
        s01 += w0 * j1
        s02 += w0
        s03 += w0 * tv
        s04 += w0 * ux
        s05 += w0 * uy
        s11 += w1 * j1
        s12 += w1
        s13 += w1 * tv
        s14 += w1 * ux
        s15 += w1 * uy
        s22 += wq
        s23 += w3
        s24 += w4
        s25 += w5
        s33 += w3 * tv
        s34 += w3 * ux
        s35 += w3 * uy
        s44 += w4 * ux
        s45 += w4 * uy
        s55 += w5 * uy
        r0 += w0 * res
        r1 += w1 * res
        r2 += wq * res
        r3 += w3 * res
        r4 += w4 * res
        r5 += w5 * res
    return (ss, s00, s01, s02, s03, s04, s05, s11, s12, s13, s14, s15, s22, s23, s24, s25, s33, s34, s35, s44, s45,
            s55, r0, r1, r2, r3, r4, r5)


@njit(cache=True, fastmath={"reassoc", "nsz", "contract"})
def _accumulate(p, xs, ys, vs, wt, n, stride, x0, y0, a, b, lk, rb):
    """The sums of :func:`_normal` from the looked-up table values ``lk``.

    The Jacobian row is ``(-g Tx, -g Ty, 1, T, x - x0, y - y0)``; its 21
    distinct products are summed in scalars (a loop over a 6 x 6 triangle
    costs several times more per pixel), in any order (:func:`_sums`: with
    ``stride`` 1, the fine passes, the loop vectorises).  Every ``stride``-th
    pixel only.
    """
    nq = (n + stride - 1) // stride
    if stride == 1:
        sums = _sums(p, xs, ys, vs, wt, nq, 1, x0, y0, lk, rb)
    else:
        sums = _sums(p, xs, ys, vs, wt, nq, stride, x0, y0, lk, rb)
    (ss, s00, s01, s02, s03, s04, s05, s11, s12, s13, s14, s15, s22, s23, s24, s25, s33, s34, s35, s44, s45,
     s55, r0, r1, r2, r3, r4, r5) = sums
    a[0, 0] = s00
    a[0, 1] = a[1, 0] = s01
    a[0, 2] = a[2, 0] = s02
    a[0, 3] = a[3, 0] = s03
    a[0, 4] = a[4, 0] = s04
    a[0, 5] = a[5, 0] = s05
    a[1, 1] = s11
    a[1, 2] = a[2, 1] = s12
    a[1, 3] = a[3, 1] = s13
    a[1, 4] = a[4, 1] = s14
    a[1, 5] = a[5, 1] = s15
    a[2, 2] = s22
    a[2, 3] = a[3, 2] = s23
    a[2, 4] = a[4, 2] = s24
    a[2, 5] = a[5, 2] = s25
    a[3, 3] = s33
    a[3, 4] = a[4, 3] = s34
    a[3, 5] = a[5, 3] = s35
    a[4, 4] = s44
    a[4, 5] = a[5, 4] = s45
    a[5, 5] = s55
    b[0] = r0
    b[1] = r1
    b[2] = r2
    b[3] = r3
    b[4] = r4
    b[5] = r5
    return ss


@njit(cache=True)
def _solve6(a, b, lam, out, m):
    """Solve (A + lam diag A) x = b by Gaussian elimination with row pivoting (``m``: 6 x 7 scratch).

    ``a`` is symmetric positive semi-definite; returns False when a pivot
    vanishes (a parameter the pixels do not determine).
    """
    tiny = 1e-13 * damp(a, b, lam, _NPAR, m) + 1e-300
    return eliminate(m, _NPAR, tiny, out)


@njit(cache=True)
def _gn_work(cap):
    """Scratch of :func:`_gn`: normal equations, trial, step, look-ups (3, cap), elimination arrays,
    and the gathered pixels' table offsets (cap) and bounding box (:func:`_index_pixels`)."""
    return (np.empty((_NPAR, _NPAR)), np.empty(_NPAR), np.empty((_NPAR, _NPAR)), np.empty(_NPAR),
            np.empty(_NPAR), np.empty(_NPAR), np.empty((3, cap)), np.empty((_NPAR, _NPAR + 1)),
            np.empty(cap, np.int64), np.zeros(4, np.int64))


@njit(cache=True)
def _gn(p, xs, ys, vs, wt, n, stride, x0, y0, tab, half, inv_step, max_iter, max_step, tol, res, rtmp, work,
        looked_up=False):
    """Damped Gauss-Newton on p in place; return (passes over the pixels, ok, looked_up).

    ``res`` receives the residuals at the final ``p`` (every ``stride``-th
    entry; with stride 1 no further pass is needed for them); ``rtmp`` is scratch,
    and so is ``work`` (:func:`_gn_work`: the small arrays, made once per frame).
    ``looked_up``: the table look-ups of ``work`` are those at this ``p`` (the
    last pass of the previous call was at it, same pixels and stride; only the
    weights changed): the first pass sums them again without looking up.  The
    returned ``looked_up`` says the same of the final ``p``.
    """
    a, b, at, bt, step, trial, lk, m, off, box = work
    flat = tab.reshape(tab.size)
    lam = 1e-4
    rcur = res
    rtr = rtmp
    swapped = False
    if looked_up:
        ss = _accumulate(p, xs, ys, vs, wt, n, stride, x0, y0, a, b, lk, rcur)
    else:
        ss = _normal(p, xs, ys, vs, wt, n, stride, x0, y0, tab, half, inv_step, a, b, lk, rcur, flat, off, box)
    looked_up = True
    it = 1
    ok = True
    while it < max_iter:
        if not _solve6(a, b, lam, step, m):
            lam *= 10.0
            if lam > 1e6:
                ok = False
                break
            continue
        sh = max(abs(step[0]), abs(step[1]))
        f = max_step / sh if sh > max_step else 1.0
        if f * sh < tol and lam < 1e-3:
            # converged: a step this small is taken without a pass to check it (near the
            # minimum the Gauss-Newton step is good); the residuals stay those before it
            for i in range(_NPAR):
                p[i] += step[i]
            looked_up = False
            break
        for i in range(_NPAR):
            trial[i] = p[i] + f * step[i]
        ss_t = _normal(trial, xs, ys, vs, wt, n, stride, x0, y0, tab, half, inv_step, at, bt, lk, rtr, flat, off,
                       box)
        it += 1
        looked_up = ss_t <= ss  # the look-ups are the trial's: those at p if it is taken
        if ss_t <= ss:
            rcur, rtr = rtr, rcur
            swapped = not swapped
            for i in range(_NPAR):
                p[i] = trial[i]
                b[i] = bt[i]
                for k in range(_NPAR):
                    a[i, k] = at[i, k]
            ss = ss_t
            lam = max(lam * 0.3, 1e-7)
            if f * sh < tol:
                break
        else:
            lam *= 10.0
            if lam > 1e6:
                break
    if swapped:
        for t in range(0, n, stride):
            res[t] = rcur[t]
    return it, ok, looked_up


@njit(cache=True)
def _residuals(p, xs, ys, vs, n, x0, y0, tab, half, inv_step, res, lk):
    """Residuals of the model p at the gathered pixels (into ``res``); return their rms."""
    ss = 0.0
    m = int(round(inv_step))
    ix0, iy0, w00, w01, w10, w11 = _grid(half, inv_step, p[0], p[1])
    for t in range(n):
        _at(tab, ix0 + m * int(xs[t]), iy0 + m * int(ys[t]), w00, w01, w10, w11, lk)
        e = vs[t] - (p[2] + p[4] * (xs[t] - x0) + p[5] * (ys[t] - y0) + p[3] * lk[0])
        res[t] = e
        ss += e * e
    return math.sqrt(ss / max(n, 1))


@njit(cache=True)
def fit_balls_kernel(img, scale, mask, use_mask, tabs, kt, half, step, rads, rads_o, inner_frac, outer,
                     excl_margin, starts, cold, others, max_iter, max_shift, tol, robust, noise, reselect, sub,
                     front_k, front_in, front_only_others, front_need, arc_all, arc_local, arc_thr, cnt, cnt_o,
                     out):
    """Fit every ball ``starts[i] = (x, y, b, g, bx, by)`` in ``img``; write rows of ``out``.

    ``sub``: every ``sub``-th pixel of the band is fitted.
    ``cold[i]``: the start is rough (a new ball, a track without velocity) and
    gets a coarse stage first.
    ``others`` (m, 2): centres of balls that are not fitted but claim their
    pixels all the same.  ``noise``: the image noise (scaled units) that sets
    the robust weights (0: each fit's own rms).  ``reselect`` [px]: a coarse
    fit that moved further than this from its start takes its band again.  ``cnt`` (H, W) uint8 is scratch for the claim map.  Neighbours are excluded
    by their latest estimate: a ball whose fit moved updates its claim before
    the next ball is fitted.  ``tabs`` (k, n, n, 3): tables of one size and
    step, ball ``i`` fitted with ``tabs[kt[i]]`` and radius ``rads[i]`` [px]
    (its band and its claim); ``rads_o`` (m,): the radii of the ``others``.
    Returns the number of fits with status OK.
    """
    nb = starts.shape[0]
    inv_step = 1.0 / step
    r_big = 0.0
    for i in range(nb):
        r_big = max(r_big, rads[i])
    cap = int(4.0 * (r_big + outer + 2.0) * (r_big + outer + 2.0)) + 16
    xs = np.empty(cap)
    ys = np.empty(cap)
    vs = np.empty(cap)
    wt = np.empty(cap)
    res = np.empty(cap)
    rtmp = np.empty(cap)
    cur = starts[:, :2].copy()
    excl_c = np.empty(nb)
    for i in range(nb):
        excl_c[i] = rads[i] + excl_margin
    excl_o = np.empty(others.shape[0])
    for j in range(others.shape[0]):
        excl_o[j] = rads_o[j] + excl_margin
    _claims(cur, others, excl_c, excl_o, mask, use_mask, front_k > 0.0 and front_only_others, cnt, cnt_o)
    p = np.empty(_NPAR)
    lk = np.empty(3)
    work = _gn_work(cap)
    off, box = work[8], work[9]
    m_tab = int(round(inv_step))
    nt = tabs.shape[1]
    arc = arc_all.copy()
    n_ok = 0
    for i in range(nb):
        tab = tabs[kt[i]]
        r = rads[i]
        r_in = inner_frac * r
        r_out = r + outer
        excl_r = excl_c[i]
        xi = starts[i, 0]
        yi = starts[i, 1]
        for k in range(_NPAR):
            p[k] = starts[i, k]
        status = OK
        total = 0
        res_ok = False  # res holds the residuals of every pixel at p
        looked_up = False  # work's table look-ups are those of the fine pixels at p
        if arc_local and arc_all[2] <= 1.0:
            _shadow_side(img, scale, cnt, p[0], p[1], r, cur[i, 0], cur[i, 1], excl_r, p[2], arc_thr, arc_all[2], arc)
        # coarse (cold starts only): every other pixel of the band, until the centre settles
        n = _gather(img, scale, cnt, p[0], p[1], r_in, r_out, cur[i, 0], cur[i, 1], excl_r, sub, xs, ys, vs, arc)
        _index_pixels(xs, ys, n, m_tab, nt, off, box)
        if n < _MIN_PIX:
            status = TOO_FEW_PIXELS
        elif cold[i]:
            for t in range(n):
                wt[t] = 1.0
            it, ok, _ = _gn(p, xs, ys, vs, wt, n, 2, xi, yi, tab, half, inv_step, max_iter, 0.3 * r, 0.05, res,
                            rtmp, work)
            total += it
            if not ok:
                status = SINGULAR
            elif abs(p[0] - xi) > max_shift or abs(p[1] - yi) > max_shift:
                status = MOVED_TOO_FAR
        if status == OK and cold[i] and p[3] < _MIN_COARSE_GAIN:
            status = NO_BALL
        if status == OK and math.hypot(p[0] - xi, p[1] - yi) > reselect:
            # the band was taken around a start that was off: take it again around the estimate
            if arc_local and arc_all[2] <= 1.0:
                _shadow_side(img, scale, cnt, p[0], p[1], r, cur[i, 0], cur[i, 1], excl_r, p[2], arc_thr,
                             arc_all[2], arc)
            n = _gather(img, scale, cnt, p[0], p[1], r_in, r_out, cur[i, 0], cur[i, 1], excl_r, sub, xs, ys, vs, arc)
            _index_pixels(xs, ys, n, m_tab, nt, off, box)
            if n < _MIN_PIX:
                status = TOO_FEW_PIXELS
            for t in range(n):
                wt[t] = 1.0
        if status == OK:
            # fine: all pixels
            for t in range(n):
                wt[t] = 1.0
            it, ok, looked_up = _gn(p, xs, ys, vs, wt, n, 1, xi, yi, tab, half, inv_step,
                                    3 if cold[i] else max_iter, 0.3 * r, tol, res, rtmp, work)
            res_ok = True
            total += it
            if not ok:
                status = SINGULAR
            elif abs(p[0] - xi) > max_shift or abs(p[1] - yi) > max_shift:
                status = MOVED_TOO_FAR
        weighted = False
        if status == OK and robust:
            # Tukey weights against what the model cannot explain (a hidden ball's crescent
            # behind, a blade edge, a highlight); only where some residuals stand out of the
            # noise.  The first unweighted fit may have been pulled towards the intruder, so
            # the cut starts wide and narrows (graduated: 3, then 1 times 4.7 sigma).
            ssr = 0.0
            for t in range(n):
                ssr += res[t] * res[t]
            rms = math.sqrt(ssr / max(n, 1))
            sig = noise if noise > 0.0 else rms
            n_out = 0
            c1 = 4.685 * sig + 1e-9
            for t in range(n):
                if abs(res[t]) > c1:
                    n_out += 1
            if n_out > 0.02 * n:
                weighted = True
                for stage in range(2):
                    c = c1 * (3.0, 1.0)[stage]
                    for t in range(n):
                        q = res[t] / c
                        wt[t] = (1.0 - q * q) ** 2 if abs(q) < 1.0 else 0.0
                    # the weights change, p does not: the last pass's table look-ups serve again
                    it, ok, looked_up = _gn(p, xs, ys, vs, wt, n, 1, xi, yi, tab, half, inv_step, 2, 0.3 * r, tol,
                                            res, rtmp, work, looked_up)
                    total += it
                    if not ok:
                        status = SINGULAR
                        break
                    if abs(p[0] - xi) > max_shift or abs(p[1] - yi) > max_shift:
                        status = MOVED_TOO_FAR
                        break
        # residual and spread of the pixels (what a fit with no ball would leave); the
        # last fine Gauss-Newton left the residuals at p
        if not res_ok:
            _residuals(p, xs, ys, vs, n, xi, yi, tab, half, inv_step, res, lk)
        ss = 0.0
        sw = 0.0
        m1 = 0.0
        for t in range(n):
            wq = wt[t] if weighted else 1.0
            ss += wq * res[t] * res[t]
            sw += wq
            m1 += wq * vs[t]
        m2 = 0.0
        if sw > 0.0:
            m1 /= sw
            for t in range(n):
                wq = wt[t] if weighted else 1.0
                m2 += wq * (vs[t] - m1) ** 2
        out[i, 0] = p[0]
        out[i, 1] = p[1]
        out[i, 2] = p[3]
        out[i, 3] = p[2]
        out[i, 4] = p[4]
        out[i, 5] = p[5]
        out[i, 6] = math.sqrt(ss / sw) if sw > 0.0 else np.nan
        out[i, 7] = math.sqrt(m2 / sw) if sw > 0.0 else np.nan
        out[i, 8] = sw * sub  # in pixels of the whole band
        out[i, 9] = total
        out[i, 10] = status
        out[i, 11] = 0.0
        if status == OK and front_k > 0.0 and sw * sub <= front_need:
            sig = noise if noise > 0.0 else out[i, 6]
            out[i, 11] = _front_pixels(img, scale, cnt, cnt_o, front_only_others, p, r_in, r - front_in, cur[i, 0], cur[i, 1], excl_r, sub,
                                       xi, yi, tab, half, inv_step, front_k * sig, arc)
        if status == OK:
            n_ok += 1
            if math.hypot(p[0] - cur[i, 0], p[1] - cur[i, 1]) > 0.25:
                _paint(cnt, cur[i, 0], cur[i, 1], excl_r, -1)
                _paint(cnt, p[0], p[1], excl_r, 1)
                cur[i, 0] = p[0]
                cur[i, 1] = p[1]
    return n_ok


_NO_MASK = np.ones((1, 1), np.uint8)
#: The last table widened to float64: (weak reference to the given table, the copy).
_WIDE_LAST = [None, None]


def _wide(tab):
    """``tab`` as a contiguous float64 array (the same values: float32 widens exactly).

    The passes read the table's samples as float64 either way; read from a
    float64 copy they spare the conversions.  The last table's copy is kept (a
    tracker fits with one table for the whole clip): a table must not be
    changed in place once it has been fitted with.
    """
    import weakref

    if tab.dtype == np.float64 and tab.flags.c_contiguous:
        return tab
    ref, wide = _WIDE_LAST
    if ref is not None and ref() is tab:
        return wide
    wide = np.ascontiguousarray(tab, dtype=np.float64)
    _WIDE_LAST[0], _WIDE_LAST[1] = weakref.ref(tab), wide
    return wide


def fit_balls(frame: np.ndarray, starts: np.ndarray, template, *, r_px: float, scale: float = 1.0,
              mask: np.ndarray | None = None, inner_frac: float = 0.6, outer_px: float = 2.5,
              excl_margin_px: float = 1.0, max_iter: int = 6, max_shift_px: float | None = None,
              tol_px: float = 0.02, robust: bool = True, noise: float = 0.0,
              reselect_px: float = 1.5, cold: np.ndarray | bool = True, subsample: int = 1,
              others: np.ndarray | None = None, front_k: float = 0.0, front_in_px: float = 1.0,
              front_only_others: bool = False, front_need_px: float = np.inf, shadow_arc=None,
              shadow_local: bool = False,
              shadow_thr: float = 0.0, scratch: np.ndarray | None = None,
              scratch2: np.ndarray | None = None, radii: np.ndarray | None = None,
              table_index: np.ndarray | None = None, others_r: np.ndarray | None = None) -> np.ndarray:
    """Fit the tabulated ball to every start in one frame.

    Parameters
    ----------
    frame : ndarray, shape (H, W), uint8, uint16 or float32
    starts : ndarray, shape (n, 2) or (n, 6)
        ``x_px, y_px`` of each ball's start (its prediction) and optionally the
        linear parameters ``bg, gain, bx, by`` to start from (else ``bg`` 0,
        gain 1, no gradient).
    template : tuple
        What :func:`build_template` returned, or ``(tables, half_px, step_px)``
        with ``tables`` of shape (k, n, n, 3): several such tables of one size
        and step (balls of different radii, see ``table_index``).
    r_px : float
        Ball radius [px] (the table's): of every ball where ``radii`` is None.
    scale : float
        Multiplies sample values (``1 / (2**bits - 1)``: the table's units).
    mask : ndarray of uint8, shape (H, W), optional
        Pixels where ``mask == 0`` are ignored (outside the drum).
    inner_frac, outer_px : float
        The fitted band: ``inner_frac * r`` to ``r + outer_px`` from the centre.
    excl_margin_px : float
        Pixels closer than ``r + excl_margin_px`` to another ball's centre are
        left out [px].
    max_iter : int
        Gauss-Newton passes of the coarse stage (the fine stage takes at most 3).
    max_shift_px : float, optional
        A fit ending further than this from its start fails (default ``0.6 r``).
    tol_px : float
        Converged when a step moves the centre less than this [px].
    robust : bool
        A last round with Tukey weights on the residuals (only where more than
        2 % of them lie beyond 4.7 ``noise``).
    noise : float
        Noise of the samples (scaled units); 0: each fit's own rms.
    reselect_px : float
        A fit whose coarse stage (every other pixel) moved further than this
        from its start takes its band again around the new estimate [px].
    cold : bool or ndarray of bool, shape (n,)
        Rough starts (more than a few tenths of a pixel off): these get a
        coarse stage on every other pixel first; the others go straight to
        the fit on all pixels.
    subsample : int
        Fit every ``subsample``-th pixel of the band (2 halves the cost; the
        noise part of the error grows by about sqrt 2).
    others : ndarray, shape (m, 2), optional
        Centres [px] of balls found otherwise: not fitted, but their pixels
        are left out like a neighbour's.
    front_k : float
        If > 0, column ``n_front`` counts the pixels inside ``r - front_in_px``
        of the fitted centre that a neighbour claims (so the fit left them out)
        and that the fitted model predicts to within ``front_k`` times
        ``noise`` (or the fit's rms): what the ball shows of itself where it
        lies in front of the neighbour.  0: not counted (column 0).
    front_in_px : float
        See ``front_k`` [px]: keeps the ball's own blurred edge, which a
        neighbour behind changes, out of the count.
    front_need_px : float
        ``n_front`` is counted only for fits with fewer pixels than this of
        their own (``n_pix``; others get 0): where it can matter to a test of
        ``n_pix + n_front`` against this number.
    front_only_others : bool
        Count for ``n_front`` only the pixels that ``others`` alone claim (not
        the other starts: new balls do not vouch for each other).
    shadow_arc : (ux, uy, half_angle_rad), optional
        Leave out the band's pixels whose direction from the centre is within
        ``half_angle_rad`` (at most pi / 2) of the unit vector ``(ux, uy)``: the
        side of each ball where its shadow on the far wall falls (what the table
        cannot describe, since the shadow's distance varies from ball to ball).
    shadow_local : bool
        With ``shadow_arc``: each ball's shadow side is where the ring just
        outside it is darker than its background by more than ``shadow_thr``
        (scaled units; a tenth of the ring at least, else nothing is left out);
        only the half angle of ``shadow_arc`` is used (a light near the view
        throws each ball's shadow away from the light's foot, in a direction
        of its own).
    scratch, scratch2 : ndarray of uint8, shape (H, W), optional
        Reused for the claim maps (saves an allocation per frame).
    radii : ndarray, shape (n,), optional
        Each start's ball radius [px] (its band and its claim): that of the
        table it is fitted with.  Default ``r_px`` for all.
    table_index : ndarray of int, shape (n,), optional
        With a stack of tables: which one each start is fitted with (default 0).
    others_r : ndarray, shape (m,), optional
        Radii of the ``others`` [px] (their claims); default ``r_px``.

    Returns
    -------
    ndarray, shape (n, 11)
        Columns :data:`FAST_COLUMNS`; ``gain`` multiplies the table, ``bg`` is the
        background level at the start (scaled units), ``bx, by`` its gradient
        [per px], ``rms`` and ``spread`` in scaled units (weighted like the
        fit), ``n_pix`` the pixels' summed weights, ``status`` as the module's
        codes, ``n_front`` as ``front_k`` says.
    """
    st = np.asarray(starts, dtype=np.float64)
    if st.ndim != 2 or st.shape[1] not in (2, 6):
        raise ValueError(f"starts of shape {st.shape}: need (n, 2) or (n, 6)")
    if st.shape[1] == 2:
        st = np.column_stack([st, np.zeros(len(st)), np.ones(len(st)), np.zeros((len(st), 2))])
    st = np.ascontiguousarray(st)
    out = np.zeros((len(st), N_FAST))
    if len(st) == 0:
        return out
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    tab, half, step = template
    tab = _wide(tab)
    tabs = tab if tab.ndim == 4 else tab.reshape((1,) + tab.shape)
    kt = np.zeros(len(st), np.int64) if table_index is None else \
        np.ascontiguousarray(np.broadcast_to(np.asarray(table_index, np.int64), (len(st),)))
    if len(kt) and (kt.min() < 0 or kt.max() >= len(tabs)):
        raise ValueError(f"table_index outside 0 .. {len(tabs) - 1}")
    rads = np.full(len(st), float(r_px)) if radii is None else \
        np.ascontiguousarray(np.broadcast_to(np.asarray(radii, np.float64), (len(st),)))
    if abs(1.0 / step - round(1.0 / step)) > 1e-9 or abs(half / step - round(half / step)) > 1e-6:
        raise ValueError(f"template: step {step!r} px and half width {half!r} px; the step must be 1/m px "
                         "(m an integer) and the half width a multiple of it, as build_template makes them")
    use_mask = mask is not None
    m = np.ascontiguousarray(mask, dtype=np.uint8) if use_mask else _NO_MASK
    if scratch is None or scratch.shape != frame.shape:
        scratch = np.empty(frame.shape, np.uint8)
    only_o = bool(front_only_others) and front_k > 0
    if not only_o:
        scratch2 = _NO_MASK
    elif scratch2 is None or scratch2.shape != frame.shape:
        scratch2 = np.empty(frame.shape, np.uint8)
    if shadow_arc is None:
        arc = np.array([1.0, 0.0, 2.0])
    else:
        ux, uy, ha = (float(v) for v in shadow_arc)
        nrm = math.hypot(ux, uy)
        if not (nrm > 0 and 0.0 <= ha <= math.pi / 2):
            raise ValueError(f"shadow_arc={shadow_arc!r}: need a direction (ux, uy) != 0 and a half angle in "
                             "0 .. pi/2 rad")
        arc = np.array([ux / nrm, uy / nrm, math.cos(ha)])
    shift = 0.6 * r_px if max_shift_px is None else float(max_shift_px)
    oth = np.zeros((0, 2)) if others is None else np.ascontiguousarray(np.asarray(others, np.float64).reshape(-1, 2))
    cold_arr = np.ascontiguousarray(np.broadcast_to(np.asarray(cold, dtype=np.bool_), (len(st),)))
    rads_o = np.full(len(oth), float(r_px)) if others_r is None else \
        np.ascontiguousarray(np.broadcast_to(np.asarray(others_r, np.float64), (len(oth),)))
    fit_balls_kernel(frame, float(scale), m, use_mask, tabs, kt, float(half), float(step), rads, rads_o,
                     float(inner_frac), float(outer_px), float(excl_margin_px), st, cold_arr, oth, int(max_iter),
                     shift,
                     float(tol_px), bool(robust), float(noise), float(reselect_px), int(subsample), float(front_k),
                     float(front_in_px), only_o, float(front_need_px), arc, bool(shadow_local), float(shadow_thr), scratch, scratch2, out)
    return out


__all__ = ["build_template", "fit_balls", "fit_balls_kernel", "claim_map", "claim_map_radii", "shadow_sides",
           "FAST_COLUMNS", "COL", "OK", "NO_BALL"]
