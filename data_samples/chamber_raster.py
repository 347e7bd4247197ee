"""Ray casting of the mill chamber seen through its transparent end wall (numba kernels).

Camera (sim frame of physics.md: drum axis x, gravity -z): the transparent wall is the plane
``x = xw = L / 2``; the camera looks along -x; image right is +y, image up is +z, turned by the
roll ``r`` (counter-clockwise in the image, y up): ``right = y cos r - z sin r``,
``up = y sin r + z cos r``. An image point ``(u, v)`` (px, pixel centres at integers) has
``right = (u - cu) / S``, ``up = (cv - v) / S`` and is the wall-plane point ``(y_w, z_w)``. Its ray is the set of points ``(x, k(x) y_w, k(x) z_w)`` with
``k(x) = k0 + k1 x``: orthographic ``k = 1``; a pinhole on the axis at distance ``D`` in front of the
wall has ``k = (xw + D - x) / D``. So the depth of a hit is ``xw - x`` and the nearest surface is
the hit with the largest ``x``.

Surfaces: balls (spheres; the front root of a quadratic in ``x``), blades (boxes
``x_lo <= x <= x_hi``, ``s_root <= s <= r_tip``, ``|w| <= h_b`` in the rotating blade frame,
physics.md 3.5), the hub (a cylinder reaching the wall: seen where ``rho_w <= r_hub``), the drum
(far end wall or cylinder) and the dark outside (``rho_w > R_drum``).

Every pixel has ``ss x ss`` sub-samples; each sub-sample shows its nearest surface; the pixel is
their mean. A ball's visible fraction is the share of its sub-samples (inside its silhouette)
at which it is the nearest surface, counted exactly on the sub-sample grid.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Luminance (fraction of full scale) of the fixed surfaces.
LUM_OUTSIDE = 0.03
LUM_HUB = 0.09
LUM_BLADE = 0.26
LUM_FAR_WALL = 0.42
LUM_DRUM = 0.34


@njit(cache=True)
def bin_balls(u, v, rad, tile, ntx, nty):
    """Bin balls by the tiles their bounding squares touch (CSR lists).

    Parameters
    ----------
    u, v : ndarray, shape (n,)
        Projected centres (px).
    rad : ndarray, shape (n,)
        Bounding radii (px).
    tile : int
        Tile size (px).
    ntx, nty : int
        Tiles along x and y.

    Returns
    -------
    start : ndarray, shape (ntx * nty + 1,), int64
    items : ndarray, int64
        Ball indices of tile ``t`` are ``items[start[t]:start[t + 1]]``.
    """
    n = u.shape[0]
    lo_x = np.empty(n, np.int64)
    hi_x = np.empty(n, np.int64)
    lo_y = np.empty(n, np.int64)
    hi_y = np.empty(n, np.int64)
    count = np.zeros(ntx * nty + 1, np.int64)
    for i in range(n):
        lo_x[i] = max(int(math.floor((u[i] - rad[i]) / tile)), 0)
        hi_x[i] = min(int(math.floor((u[i] + rad[i]) / tile)), ntx - 1)
        lo_y[i] = max(int(math.floor((v[i] - rad[i]) / tile)), 0)
        hi_y[i] = min(int(math.floor((v[i] + rad[i]) / tile)), nty - 1)
        for ty in range(lo_y[i], hi_y[i] + 1):
            for tx in range(lo_x[i], hi_x[i] + 1):
                count[ty * ntx + tx + 1] += 1
    for t in range(ntx * nty):
        count[t + 1] += count[t]
    items = np.empty(count[ntx * nty], np.int64)
    fill = count[:-1].copy()
    for i in range(n):
        for ty in range(lo_y[i], hi_y[i] + 1):
            for tx in range(lo_x[i], hi_x[i] + 1):
                t = ty * ntx + tx
                items[fill[t]] = i
                fill[t] += 1
    return count, items


@njit(cache=True)
def _wall_point(u, v, cu, cv, S, cr, sr):
    """Wall-plane point (y, z) in m seen at image point (u, v) px, for a camera rolled by r."""
    right = (u - cu) / S
    up = (cv - v) / S
    return right * cr + up * sr, -right * sr + up * cr


@njit(cache=True)
def _ball_hit(yw, zw, k0, k1, bx, by, bz, r):
    """Largest x where the ray meets the sphere, or -inf; and the hit point offset (unit normal)."""
    a0 = yw * k0 - by
    a1 = yw * k1
    b0 = zw * k0 - bz
    b1 = zw * k1
    qa = 1.0 + a1 * a1 + b1 * b1
    qb = -bx + a0 * a1 + b0 * b1
    qc = bx * bx + a0 * a0 + b0 * b0 - r * r
    disc = qb * qb - qa * qc
    if disc < 0.0:
        return -np.inf, 0.0, 0.0, 0.0
    x = (-qb + math.sqrt(disc)) / qa
    return x, (x - bx) / r, (a0 + a1 * x) / r, (b0 + b1 * x) / r


@njit(cache=True)
def _blade_hit(yw, zw, k0, k1, c, s, hb, s_root, r_tip, x_lo, x_hi):
    """Largest x in the blade box (at angle theta, ``c, s = cos, sin theta``) along the ray, or -inf."""
    sw = yw * c + zw * s
    ww = -yw * s + zw * c
    if sw <= 0.0:
        return -np.inf
    k_lo = s_root / sw
    k_hi = r_tip / sw
    aw = abs(ww)
    if aw > 0.0:
        k_hi = min(k_hi, hb / aw)
    if k_lo > k_hi:
        return -np.inf
    if k1 == 0.0:
        if k0 < k_lo or k0 > k_hi:
            return -np.inf
        return x_hi
    # k decreases with x (k1 < 0): k in [k_lo, k_hi] <=> x in [(k_hi - k0)/k1, (k_lo - k0)/k1]
    xa = (k_hi - k0) / k1
    xb = (k_lo - k0) / k1
    lo = max(xa, x_lo)
    hi = min(xb, x_hi)
    if lo > hi:
        return -np.inf
    return hi


@njit(cache=True)
def _shade(nx, ny, nz, light):
    """Shiny steel sphere: camera-frame normal (right = ny, up = nz, towards camera = nx)."""
    u, v, w = ny, nz, nx
    if w < 0.0:
        w = 0.0
    hx = light[0]
    hy = light[1]
    hz = light[2] + 1.0
    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
    ndl = u * light[0] + v * light[1] + w * light[2]
    if ndl < 0.0:
        ndl = 0.0
    ndh = (u * hx + v * hy + w * hz) / hn
    spec = ndh ** light[6] if ndh > 0.0 else 0.0
    rim = 0.35 + 0.65 * math.sqrt(w)
    val = (light[3] + light[4] * ndl) * rim + light[5] * spec
    return min(val, 1.0)


@njit(cache=True)
def _fixed(yw, zw, k0, k1, xw, drum_r, drum_len, hub_r, blades, reach):
    """Nearest fixed or rotor surface along the ray: (x of the hit, luminance); x = inf outside."""
    rho = math.sqrt(yw * yw + zw * zw)
    if rho > drum_r:
        return np.inf, LUM_OUTSIDE
    if rho <= hub_r:
        return xw, LUM_HUB
    x_far = xw - drum_len
    if rho * (k0 + k1 * x_far) <= drum_r:
        best_x = x_far
        lum = LUM_FAR_WALL
    else:
        best_x = (drum_r / rho - k0) / k1
        lum = LUM_DRUM
    if k1 != 0.0 or rho <= reach:
        for b in range(blades.shape[0]):
            xb = _blade_hit(yw, zw, k0, k1, blades[b, 6], blades[b, 7], blades[b, 1],
                            blades[b, 2], blades[b, 3], blades[b, 4], blades[b, 5])
            if xb > best_x:
                best_x = xb
                lum = LUM_BLADE
    return best_x, lum


@njit(cache=True)
def _fixed_margin(yw, zw, k0, k1, drum_r, drum_len, xw, hub_r, blades):
    """A lower bound of the distance (m, in the wall plane) from a point to any edge of the fixed
    surfaces as the camera sees them: rim, hub, far-wall/cylinder boundary, blade outlines.

    Under perspective a blade covers the union of its outline scaled by ``1 / k(x)`` over its
    axial extent: points well inside the largest (nearest) outline are surely covered, points
    well outside the bounding box of the union surely not; in between the margin is 0.
    """
    rho = math.sqrt(yw * yw + zw * zw)
    m = min(abs(rho - drum_r), abs(rho - hub_r))
    m = min(m, abs(rho - drum_r / (k0 + k1 * (xw - drum_len))))
    for b in range(blades.shape[0]):
        c = blades[b, 6]
        s = blades[b, 7]
        sw = yw * c + zw * s
        ww = abs(-yw * s + zw * c)
        ka = k0 + k1 * blades[b, 5]  # nearest face: the largest outline
        kb = k0 + k1 * blades[b, 4]
        g1 = sw - blades[b, 2] / ka
        g2 = blades[b, 3] / ka - sw
        g3 = blades[b, 1] / ka - ww
        if g1 >= 0.0 and g2 >= 0.0 and g3 >= 0.0:
            d = min(g1, min(g2, g3))  # inside the largest outline: distance to its edge
        else:
            # outside the union's bounding box: the largest axis gap is a lower bound
            o1 = blades[b, 2] / kb - sw
            o2 = sw - blades[b, 3] / ka
            o3 = ww - blades[b, 1] / ka
            d = max(0.0, max(o1, max(o2, o3)))
        m = min(m, d)
    return m


@njit(cache=True)
def render_chamber_frame(out, visible, total, cu, cv, S, cr, sr, k0, k1, ss, xw, drum_r,
                         drum_len, hub_r, blades, balls, bu, bv, brad, start, items, tile, ntx,
                         light, depth_dim):
    """Ray cast one frame.

    Parameters
    ----------
    out : ndarray, shape (H, W), float64
        Output luminance in [0, 1] of full scale (overwritten).
    visible, total : ndarray, shape (n,), int64
        Per ball: sub-samples where it is the nearest surface / inside its silhouette
        (accumulated; zero them first).
    cu, cv : float
        Image position of the drum axis (px).
    S : float
        Scale at the wall plane (px/m).
    cr, sr : float
        Cosine and sine of the camera roll (see module docstring).
    k0, k1 : float
        Ray model (see module docstring).
    ss : int
        Sub-samples per pixel along each axis.
    xw, drum_r, drum_len, hub_r : float
        Wall position, drum radius and length, hub radius (m).
    blades : ndarray, shape (nb, 8)
        Per blade: angle (rad), half thickness, root s, tip radius, x_lo, x_hi (m), cos and
        sin of the angle.
    balls : ndarray, shape (n, 4)
        Per ball: x, y, z (m), radius (m).
    bu, bv, brad : ndarray, shape (n,)
        Projected centres and bounding radii of the balls (px).
    start, items : CSR tile lists from :func:`bin_balls`.
    tile, ntx : int
        Tile size (px) and tiles per row.
    light : ndarray, shape (7,)
        Ball shading (see raster.sphere_window).
    depth_dim : float
        Fractional dimming of a ball per metre of depth behind the wall (light enters there).

    Notes
    -----
    A pixel that no ball touches and that lies farther than half a pixel diagonal from every
    edge of the fixed surfaces is uniform: it is evaluated once.
    """
    H, W = out.shape
    inv = 1.0 / (ss * ss)
    reach = 0.0
    for b in range(blades.shape[0]):
        reach = max(reach, blades[b, 3])
    half_diag = 0.7072 / S
    cand = np.empty(balls.shape[0], np.int64)
    # whole tiles without balls, farther than half their diagonal from every edge, are uniform
    nty = (H + tile - 1) // tile
    tile_half_diag = 0.7072 * tile / S
    uniform_tile = np.zeros(ntx * nty, np.bool_)
    tile_lum = np.zeros(ntx * nty)
    for t in range(ntx * nty):
        if start[t + 1] > start[t]:
            continue
        tu = (t % ntx) * tile + 0.5 * (tile - 1)
        tv = (t // ntx) * tile + 0.5 * (tile - 1)
        yc, zc = _wall_point(tu, tv, cu, cv, S, cr, sr)
        if _fixed_margin(yc, zc, k0, k1, drum_r, drum_len, xw, hub_r, blades) > tile_half_diag:
            uniform_tile[t] = True
            tile_lum[t] = _fixed(yc, zc, k0, k1, xw, drum_r, drum_len, hub_r, blades, reach)[1]
    for i in range(H):
        ty = i // tile
        for j in range(W):
            t = ty * ntx + j // tile
            if uniform_tile[t]:
                out[i, j] = tile_lum[t]
                continue
            nc = 0
            for q in range(start[t], start[t + 1]):
                m = items[q]
                du = j - bu[m]
                dv = i - bv[m]
                lim = brad[m] + 0.7072
                if du * du + dv * dv <= lim * lim:
                    cand[nc] = m
                    nc += 1
            if nc == 0:
                yc, zc = _wall_point(j, i, cu, cv, S, cr, sr)
                if _fixed_margin(yc, zc, k0, k1, drum_r, drum_len, xw, hub_r, blades) > half_diag:
                    out[i, j] = _fixed(yc, zc, k0, k1, xw, drum_r, drum_len, hub_r, blades,
                                       reach)[1]
                    continue
            acc = 0.0
            for a in range(ss):
                for bb in range(ss):
                    yw, zw = _wall_point(j + (bb + 0.5) / ss - 0.5, i + (a + 0.5) / ss - 0.5,
                                         cu, cv, S, cr, sr)
                    best_x, lum = _fixed(yw, zw, k0, k1, xw, drum_r, drum_len, hub_r, blades,
                                         reach)
                    if best_x == np.inf:  # outside the drum: no ball is seen there
                        acc += lum
                        continue
                    win = -1
                    for q in range(nc):
                        m = cand[q]
                        xb, nx, ny, nz = _ball_hit(yw, zw, k0, k1, balls[m, 0], balls[m, 1],
                                                   balls[m, 2], balls[m, 3])
                        if xb == -np.inf:
                            continue
                        total[m] += 1
                        if xb > best_x:
                            best_x = xb
                            win = m
                            lum = _shade(nx, ny, nz, light) * max(0.0, 1.0 - depth_dim * (xw - xb))
                    if win >= 0:
                        visible[win] += 1
                    acc += lum
            out[i, j] = acc * inv


@njit(cache=True)
def silhouette_count(cu, cv, S, cr, sr, k0, k1, ss, ball, u, v, brad):
    """Number of sub-samples inside one ball's silhouette, over its whole (unclipped) window."""
    n = 0
    i0 = int(math.floor(v - brad))
    i1 = int(math.ceil(v + brad))
    j0 = int(math.floor(u - brad))
    j1 = int(math.ceil(u + brad))
    for i in range(i0, i1 + 1):
        for a in range(ss):
            for j in range(j0, j1 + 1):
                for bb in range(ss):
                    yw, zw = _wall_point(j + (bb + 0.5) / ss - 0.5, i + (a + 0.5) / ss - 0.5,
                                         cu, cv, S, cr, sr)
                    xb, nx, ny, nz = _ball_hit(yw, zw, k0, k1, ball[0], ball[1], ball[2], ball[3])
                    if xb != -np.inf:
                        n += 1
    return n
