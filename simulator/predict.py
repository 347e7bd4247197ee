"""Collision-time primitives: pure functions of relative states, no engine state.

Contract: every function returns the time *from now* (s, >= 0) of the first
contact that obeys the logical-state rule of physics.md 3.0 (an overlapping pair
that approaches collides now; an overlapping pair that separates gets no event
until it turns back while still overlapping), or ``inf`` if there is none
within the search horizon. Gap functions are positive when free.
"""

from __future__ import annotations

import numpy as np
from numba import njit

INF = np.inf


@njit(cache=True)
def pair_time(dx, dy, dz, dvx, dvy, dvz, sigma2):
    """Time to contact of two spheres in linear relative motion (physics.md 3.1).

    Parameters
    ----------
    dx, dy, dz : float
        Relative position r1 - r2 now, m.
    dvx, dvy, dvz : float
        Relative velocity v1 - v2, m/s (constant: both feel the same gravity).
    sigma2 : float
        Squared contact distance (R1 + R2)^2, m^2.

    Returns
    -------
    float
        Time from now, s; ``inf`` if they never touch while approaching.
    """
    b = dx * dvx + dy * dvy + dz * dvz
    if b >= 0.0:
        return INF
    c = dx * dx + dy * dy + dz * dz - sigma2
    if c <= 0.0:
        return 0.0
    a = dvx * dvx + dvy * dvy + dvz * dvz
    disc = b * b - a * c
    if disc < 0.0:
        return INF
    # cancellation-free root: c / (-b + sqrt(b^2 - a c))
    return c / (-b + np.sqrt(disc))


@njit(cache=True)
def quadratic_gap_time(h0, h1, h2):
    """First entering root of the gap ``h(t) = h0 + h1 t + h2 t^2 / 2``.

    Used for planes under gravity (h2 = n.g) and, with h2 = 0, any plane.

    Parameters
    ----------
    h0 : float
        Gap now, m (negative: overlapping by round-off).
    h1 : float
        Gap rate now, m/s.
    h2 : float
        Gap acceleration, m/s^2.

    Returns
    -------
    float
        Time from now, s, or ``inf``.
    """
    if h0 <= 0.0:
        if h1 < 0.0:
            return 0.0
        if h2 >= 0.0:
            return INF
        ts = -h1 / h2
        hs = h0 + h1 * ts + 0.5 * h2 * ts * ts
        if hs <= 0.0:
            return ts  # never separated: turns back while touching
        s = np.sqrt(h1 * h1 - 2.0 * h2 * h0)
        return (h1 + s) / (-h2)
    if h2 == 0.0:
        if h1 < 0.0:
            return h0 / (-h1)
        return INF
    disc = h1 * h1 - 2.0 * h2 * h0
    if h2 < 0.0:
        s = np.sqrt(disc)  # disc > 0 since h0 > 0 and h2 < 0
        if h1 > 0.0:
            return (h1 + s) / (-h2)
        return 2.0 * h0 / (s - h1)
    # h2 > 0: both roots on the same side
    if h1 >= 0.0 or disc < 0.0:
        return INF
    return 2.0 * h0 / (np.sqrt(disc) - h1)


@njit(cache=True)
def _p4(c0, c1, c2, c3, c4, t):
    return c0 + t * (c1 + t * (c2 + t * (c3 + t * c4)))


@njit(cache=True)
def _d4(c1, c2, c3, c4, t):
    return c1 + t * (2.0 * c2 + t * (3.0 * c3 + t * 4.0 * c4))


@njit(cache=True)
def _dd4(c2, c3, c4, t):
    return 2.0 * c2 + t * (6.0 * c3 + t * 12.0 * c4)


@njit(cache=True)
def _root_d4(c1, c2, c3, c4, a, b):
    """Root of the monotone h' on [a, b] (sign change assumed), bisection + Newton."""
    fa = _d4(c1, c2, c3, c4, a)
    x = 0.5 * (a + b)
    for _ in range(200):
        f = _d4(c1, c2, c3, c4, x)
        if (f > 0.0) == (fa > 0.0):
            a = x
            fa = f
        else:
            b = x
        d = _dd4(c2, c3, c4, x)
        xn = x - f / d if d != 0.0 else 0.5 * (a + b)
        if not (a < xn < b):
            xn = 0.5 * (a + b)
        if abs(xn - x) <= 1e-15 * abs(xn) or b - a <= 1e-15 * abs(b):
            return xn
        x = xn
    return x


@njit(cache=True)
def _root_h4(c0, c1, c2, c3, c4, a, b):
    """Root of the decreasing h on [a, b] with h(a) > 0 >= h(b)."""
    x = b
    for _ in range(200):
        f = _p4(c0, c1, c2, c3, c4, x)
        if f > 0.0:
            a = x
        else:
            b = x
        d = _d4(c1, c2, c3, c4, x)
        xn = x - f / d if d < 0.0 else 0.5 * (a + b)
        if not (a <= xn <= b):
            xn = 0.5 * (a + b)
        if abs(xn - x) <= 2e-16 * abs(xn) or b - a <= 2e-16 * abs(b):
            # prefer the side that is not overlapping
            return a if abs(xn - a) < 4e-16 * abs(b) + 1e-300 else xn
        x = xn
    return a


@njit(cache=True)
def first_contact_poly4(c0, c1, c2, c3, c4, t_hi):
    """First entering root on [0, t_hi] of a quartic gap h(t) = sum c_k t^k.

    Roots are isolated with the derivative cascade of physics.md 3.2: the
    quadratic h'' splits [0, t_hi] into pieces where h' is monotone, their
    roots split it into pieces where h is monotone, and the first decreasing
    piece that crosses zero is refined by safeguarded Newton. No closed-form
    quartic formula is used, so grazing contacts (double roots) are not lost
    to cancellation.

    Parameters
    ----------
    c0, c1, c2, c3, c4 : float
        Coefficients of the gap, SI (m^2 s^-k for squared-distance gaps).
    t_hi : float
        Search horizon, s (finite, > 0).

    Returns
    -------
    float
        Time from now, s, or ``inf``.
    """
    if not (t_hi > 0.0) or t_hi == INF:
        return INF
    # critical points of h': roots of the quadratic h'' = 2c2 + 6c3 t + 12c4 t^2,
    # kept as scalars p1 < p2 (m of them inside (0, t_hi)): no array is allocated per call
    q0 = 0.0
    q1 = t_hi
    qa = 12.0 * c4
    qb = 6.0 * c3
    qc = 2.0 * c2
    m = 0
    p1 = 0.0
    p2 = 0.0
    if qa != 0.0:
        disc = qb * qb - 4.0 * qa * qc
        if disc > 0.0:
            s = np.sqrt(disc)
            if qb >= 0.0:
                r1 = (-qb - s) / (2.0 * qa)
            else:
                r1 = (-qb + s) / (2.0 * qa)
            r2 = qc / (qa * r1) if r1 != 0.0 else -qb / qa
            if r1 > r2:
                r1, r2 = r2, r1
            if q0 < r1 < q1:
                p1 = r1
                m = 1
            if q0 < r2 < q1 and r2 != r1:
                if m == 0:
                    p1 = r2
                else:
                    p2 = r2
                m += 1
    elif qb != 0.0:
        r1 = -qc / qb
        if q0 < r1 < q1:
            p1 = r1
            m = 1
    # pieces [0, p1], [p1, p2], [p2, t_hi] (as many as there are) hold at most one root of h' each;
    # those roots split [0, t_hi] into pieces where h is monotone, walked in order
    a = 0.0
    ha = _p4(c0, c1, c2, c3, c4, 0.0)
    for k in range(m + 1):
        lo = 0.0 if k == 0 else (p1 if k == 1 else p2)
        hi = t_hi if k == m else (p1 if k == 0 else p2)
        fa = _d4(c1, c2, c3, c4, lo)
        fb = _d4(c1, c2, c3, c4, hi)
        if (fa < 0.0 and fb > 0.0) or (fa > 0.0 and fb < 0.0):
            r = _root_d4(c1, c2, c3, c4, lo, hi)
            if r > a and r < t_hi:
                res, ha = _monotone_piece(c0, c1, c2, c3, c4, a, r, ha)
                if res >= 0.0:
                    return res
                a = r
    res, ha = _monotone_piece(c0, c1, c2, c3, c4, a, t_hi, ha)
    if res >= 0.0:
        return res
    return INF


@njit(cache=True)
def _monotone_piece(c0, c1, c2, c3, c4, a, b, ha):
    """First entering root of h on [a, b] where h is monotone (``ha = h(a)``).

    Returns
    -------
    (float, float)
        The root (-1 if h does not enter contact there) and ``h(b)``.
    """
    hb = _p4(c0, c1, c2, c3, c4, b)
    decreasing = hb < ha or (hb == ha and _d4(c1, c2, c3, c4, 0.5 * (a + b)) < 0.0)
    if decreasing:
        if ha <= 0.0:
            return a, hb  # touching and turning (back) towards contact
        if hb <= 0.0:
            return _root_h4(c0, c1, c2, c3, c4, a, b), hb
    return -1.0, hb


@njit(cache=True)
def drum_time(y0, z0, vy, vz, g, rc, t_hi):
    """Ball inside a drum on the x axis under gravity -z (physics.md 3.2).

    Gap ``h = rc^2 - (y^2 + z^2)``, ``rc`` = drum radius - ball radius.

    Parameters
    ----------
    y0, z0 : float
        Ball centre now, m.
    vy, vz : float
        Velocity now, m/s.
    g : float
        Gravity magnitude (along -z), m/s^2.
    rc : float
        Radius available to the centre, m.
    t_hi : float
        Search horizon, s; capped by the time the parabola needs to cross the drum.

    Returns
    -------
    float
        Time from now, s, or ``inf``.
    """
    # cheap rejection: |r(t) - axis| <= rho0 + |v| t + g t^2 / 2 stays clearly inside rc up to t_hi
    if t_hi < INF:
        reach = np.sqrt(y0 * y0 + z0 * z0) + np.sqrt(vy * vy + vz * vz) * t_hi + 0.5 * abs(g) * t_hi * t_hi
        if reach < rc * (1.0 - 1e-9):
            return INF
    c0 = rc * rc - y0 * y0 - z0 * z0
    c1 = -2.0 * (y0 * vy + z0 * vz)
    c2 = -(vy * vy + vz * vz - g * z0)
    c3 = g * vz
    c4 = -0.25 * g * g
    # second cheap rejection (a ball near the drum that does not fly outwards, most of a mill's bed):
    # on [0, t_hi] the cubic and quartic terms are >= -(|c3| t_hi + |c4| t_hi^2) t^2, so the gap is
    # at least the concave c0 + c1 t + m t^2, positive on the whole range when it is at both ends
    if t_hi < INF:
        m = min(c2, 0.0) - abs(c3) * t_hi - abs(c4) * t_hi * t_hi
        floor = 2e-9 * rc * rc
        if c0 > floor and c0 + (c1 + m * t_hi) * t_hi > floor:
            return INF
    # a contact always exists before the centre could have fallen (or flown) across the drum
    if g > 0.0:
        t_max = (abs(vz) + np.sqrt(vz * vz + 4.0 * g * rc)) / g
    else:
        speed = np.sqrt(vy * vy + vz * vz)
        if speed == 0.0:
            return INF
        t_max = 2.0 * rc / speed
    t_max *= 1.01
    if t_hi < t_max:
        t_max = t_hi
    return first_contact_poly4(c0, c1, c2, c3, c4, t_max)


@njit(cache=True)
def sphere_static_time(dx, dy, dz, vx, vy, vz, g, sigma2, t_hi):
    """Moving ball (gravity -z) against a fixed sphere: quartic gap, horizon t_hi.

    ``d = r_ball - r_fixed``; gap ``|d + v t + a t^2/2|^2 - sigma^2`` with a = (0, 0, -g).
    """
    if g == 0.0:
        return pair_time(dx, dy, dz, vx, vy, vz, sigma2)
    # once the ball is below the fixed sphere's lowest reach and falling, it cannot touch
    reach = dz + np.sqrt(sigma2)
    disc = vz * vz + 2.0 * g * reach
    if disc < 0.0:
        return INF  # apex below the fixed sphere's reach
    t_fall = 1.01 * (vz + np.sqrt(disc)) / g
    if t_fall <= 0.0:
        return INF
    if t_hi > t_fall:
        t_hi = t_fall
    az = -g
    c0 = dx * dx + dy * dy + dz * dz - sigma2
    c1 = 2.0 * (dx * vx + dy * vy + dz * vz)
    c2 = vx * vx + vy * vy + vz * vz + dz * az
    c3 = vz * az
    c4 = 0.25 * az * az
    # cheap rejection (most neighbours of a moving ball in a bed, most moving neighbours of a resting
    # one): on [0, t_hi] the quartic term is >= 0 and the cubic one >= -|c3| t_hi t^2, so the gap is at
    # least the concave c0 + c1 t + m t^2, positive on the whole range when it is at both ends
    m = min(c2, 0.0) - abs(c3) * t_hi
    floor = 2e-9 * sigma2
    if c0 > floor and c0 + (c1 + m * t_hi) * t_hi > floor:
        return INF
    return first_contact_poly4(c0, c1, c2, c3, c4, t_hi)


@njit(cache=True)
def boundary_time(x0, v, a, lo, hi):
    """First time a coordinate ``x0 + v t + a t^2/2`` leaves ``[lo, hi]``.

    Parameters
    ----------
    x0, v, a : float
        Position (m), velocity (m/s), acceleration (m/s^2) along one axis.
    lo, hi : float
        Cell boundaries, m (``-inf``/``inf`` for open outer cells).

    Returns
    -------
    (float, int)
        Time from now (s) and the direction (+1 through ``hi``, -1 through
        ``lo``, 0 if never).
    """
    if a == 0.0:
        if v > 0.0:
            if hi == INF:
                return INF, 0
            return max(hi - x0, 0.0) / v, 1
        if v < 0.0:
            if lo == -INF:
                return INF, 0
            return max(x0 - lo, 0.0) / (-v), -1
        return INF, 0
    # with acceleration (only gravity: a < 0 along z)
    du = max(hi - x0, 0.0)
    dl = max(x0 - lo, 0.0)
    if a < 0.0:
        if v > 0.0 and hi != INF:
            disc = v * v + 2.0 * a * du
            if disc >= 0.0:
                return 2.0 * du / (v + np.sqrt(disc)), 1
        if lo == -INF:
            return INF, 0
        s = np.sqrt(v * v - 2.0 * a * dl)
        if v >= 0.0:
            return (v + s) / (-a), -1
        return 2.0 * dl / (s - v), -1
    # a > 0 (not used by the engine; kept symmetric)
    if v < 0.0 and lo != -INF:
        disc = v * v - 2.0 * a * dl
        if disc >= 0.0:
            return 2.0 * dl / (-v + np.sqrt(disc)), -1
    if hi == INF:
        return INF, 0
    s = np.sqrt(v * v + 2.0 * a * du)
    if v <= 0.0:
        return (s - v) / a, 1
    return 2.0 * du / (v + s), 1
