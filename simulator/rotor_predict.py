"""Earliest future contact of a flying ball with the rotor: hub and turning blades (physics.md 3.4-3.5).

Contract
--------
A ball is given by its centre ``r0`` (m) and velocity ``v0`` (m/s) at its local time ``t0`` (s); it flies
on the parabola ``r(t) = r0 + v0 (t - t0) + g_vec (t - t0)**2 / 2`` with ``g_vec = (0, 0, -g)``. The search
covers only ``[t0, t_hi]``, where ``t_hi`` is the ball's current earliest other event. Every kernel writes
into a preallocated ``out`` array (``OUT_SIZE`` float64, indices ``OUT_*``) and returns a
:class:`Status`:

* ``HIT``: contact at ``out[OUT_T]`` with blade ``out[OUT_BLADE]`` (-1 for the hub) on feature
  ``out[OUT_FEATURE]`` (codes of :mod:`simulator.rotor_geometry`); ``out[OUT_N:OUT_N+3]`` is the lab unit
  normal from the rotor towards the ball centre and ``out[OUT_C:OUT_C+3]`` the contact point
  ``r - R n`` (m).
* ``NONE``: no contact in ``[t0, t_hi]``.
* ``RECHECK``: the search hit its iteration cap; no contact exists before ``out[OUT_T]``, predict again
  from there (a conservative lower bound, never a fake hit).
* ``OVERLAP``: the ball centre is deep inside a blade (more than half a radius): an error for the driver.

Contacts follow the logical-state rule (physics.md 3.0): a contact is the first time the gap ``h`` is
<= 0 while ``dh/dt < 0`` (beyond round-off: a ball sliding along a blade face has a rate of order 1e-16
of its speed, of either sign, and is not approaching it); a ball starting in (round-off) contact and approaching collides now, one
starting in contact and receding does not collide until it approaches again. Only approaching contacts
are returned. The gap rate of a blade equals the normal contact velocity ``g_n`` of physics.md 0, so
a ball that has just been given ``g_n > 0`` by the response is never re-collided.

Method
------
Hub: the gap ``y**2 + z**2 - (r_hub + R)**2`` is a quartic in time; its monotone pieces come from the
derivative cascade (the quadratic second derivative splits the first derivative into monotone parts whose
roots are bracketed), and the first piece with a sign change is refined by bisection. No closed form.

Blades: cheap rejection first (the axial window where the ball is within reach of the blade's x range
is exact, because axial motion is linear; then an angular sector test: a ball whose polar angle is
farther from the blade's than the blade's angular half-width plus what the ball and the blade can turn
through before ``t_hi`` cannot touch it (:func:`_sector_miss`); then the first time the ball comes within
the radius of the blade's tip corners plus R, again a quartic). Inside that window, conservative advancement (physics.md
3.5 steps 1-3, 5): at each point the gap ``h`` and its exact rate ``h'`` are known. The distance to a
convex box is a convex function of the ball's blade-frame position ``q``, so along the flight
``h(t + d) >= h + h' d - A2 d**2 / 2`` with ``A2`` any bound on ``|q''|`` over the window,
``A2 = g + 2 |Omega| |v_p|max + Omega**2 rho_max + |alpha| rho_max`` (gravity, Coriolis, centrifugal, and
the Euler term of a start-up ramp's angular acceleration ``alpha``, rad/s^2; ``|Omega|`` is its largest value
on the ramp, the final speed); the edge and corner
curvature only helps and needs no term of its own. The distance is also 1-Lipschitz, so
``|h'| <= V1 = |v|max + |Omega| rho_max``. No contact happens before the positive root of that parabola,
nor before ``h / V1``; while the closest feature stays one face, the face coordinate's own acceleration
gives a tighter bound (zero for the axial end faces). The steps never pass a root, so the first stop
with ``h <= H_TOL_REL * R`` and ``h' < 0`` is the earliest contact (step 4 of 3.5, a search before an
overshooting root, is not needed). A touch within round-off that is not approaching may sink by
``H_TOL_REL * R / 2`` before the next look, and a floor step moves the blade relative to the ball by at
most ``FLOOR_REL * R``; after ``MAX_ITER`` steps the search returns ``RECHECK``.

The kernels that take arrays are compiled without reference counting (``_nrt=False``; they allocate
nothing and every array they see is the caller's for the whole call): the atomic counts on their array
arguments, at each of the per-blade calls, were half the time of a prediction.

Numba's on-disk cache does not notice changes in functions called from another module: after
editing this file, callers compiled with ``cache=True`` elsewhere must have their cache cleared.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np
from numba import njit

from simulator.rotor_geometry import FEATURE_HUB, blade_root_s, box_signed_distance, rotor_angle, rotor_turn


class Status(IntEnum):
    """Outcome of a rotor prediction."""

    NONE = 0
    HIT = 1
    RECHECK = 2
    OVERLAP = 3


STATUS_NONE = 0
STATUS_HIT = 1
STATUS_RECHECK = 2
STATUS_OVERLAP = 3

OUT_T = 0  # event time (s)
OUT_BLADE = 1  # blade index, -1 for the hub
OUT_FEATURE = 2  # feature code
OUT_N = 3  # 3 entries: lab normal, from rotor towards the ball centre
OUT_C = 6  # 3 entries: contact point (m)
OUT_ITER = 9  # advancement steps spent (all blades of this call)
OUT_SEARCHED = 10  # number of blades that survived the cheap rejection
OUT_SIZE = 11

H_TOL_REL = 1e-10  # a contact is declared at a gap <= H_TOL_REL * R while approaching
# ... and approaching means faster than round-off: the gap rate comes from velocities rotated into the
# blade frame, which carries ~1e-16 of the speeds involved; a rate within HD_TOL_REL of them is a slide.
HD_TOL_REL = 1e-13
FLOOR_REL = 1e-10  # floor step: relative blade-ball motion of at most FLOOR_REL * R
MAX_ITER = 4000  # advancement steps per blade before a RECHECK is returned
_MARGIN_REL = 1e-9  # widening of the cheap-rejection ranges, relative to R


def new_out():
    """A fresh output array for the kernels, shape (OUT_SIZE,), float64."""
    return np.zeros(OUT_SIZE)


# --- polynomial root isolation (derivative cascade) ---------------------------------------------

@njit(cache=True)
def _p4(c4, c3, c2, c1, c0, t):
    return (((c4 * t + c3) * t + c2) * t + c1) * t + c0


@njit(cache=True)
def _dp4(c4, c3, c2, c1, t):
    return ((4.0 * c4 * t + 3.0 * c3) * t + 2.0 * c2) * t + c1


@njit(cache=True)
def _quadratic_roots(a, b, c):
    """Real roots (r1 <= r2) of a t^2 + b t + c; count 0, 1 or 2 (stable form)."""
    if a == 0.0:
        if b == 0.0:
            return 0, 0.0, 0.0
        r = -c / b
        return 1, r, r
    disc = b * b - 4.0 * a * c
    if disc <= 0.0:
        # a double root of f'' does not change the monotonicity of f'; ignore it
        return 0, 0.0, 0.0
    q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
    r1 = q / a
    r2 = c / q if q != 0.0 else r1
    if r1 > r2:
        r1, r2 = r2, r1
    return 2, r1, r2


@njit(cache=True)
def _bisect_dp4(c4, c3, c2, c1, a, b):
    """Root of the (monotone on [a, b]) derivative of the quartic, by bisection."""
    fa = _dp4(c4, c3, c2, c1, a)
    for _ in range(200):
        m = 0.5 * (a + b)
        if m <= a or m >= b:
            break
        fm = _dp4(c4, c3, c2, c1, m)
        if (fm > 0.0) == (fa > 0.0):
            a, fa = m, fm
        else:
            b = m
    return 0.5 * (a + b)


@njit(cache=True)
def _bisect_p4(c4, c3, c2, c1, c0, a, b):
    """Left end of a tiny bracket around the crossing, with f(a) > 0 >= f(b) (safe side)."""
    for _ in range(200):
        m = 0.5 * (a + b)
        if m <= a or m >= b:
            break
        if _p4(c4, c3, c2, c1, c0, m) > 0.0:
            a = m
        else:
            b = m
    return a


@njit(cache=True)
def _nth(i, lo, q1, q2, hi, k1, k2):
    """Knot ``i`` of lo, (q1 if k1), (q2 if k2), hi."""
    if i == 0:
        return lo
    if k1:
        if i == 1:
            return q1
        i -= 1
    if k2:
        if i == 1:
            return q2
    return hi


@njit(cache=True)
def _nth3(i, lo, r1, r2, r3, hi, nr):
    """Point ``i`` of lo, r1 .. r_nr, hi."""
    if i == 0:
        return lo
    if i > nr:
        return hi
    if i == 1:
        return r1
    if i == 2:
        return r2
    return r3


@njit(cache=True)
def quartic_first_root(c4, c3, c2, c1, c0, lo, hi, logical):
    """Earliest contact time of the gap polynomial ``f(t) = c4 t^4 + ... + c0`` on [lo, hi].

    With ``logical`` true this is the logical-state rule: the first t where f <= 0 while f is
    decreasing (f' < 0). With ``logical`` false: simply the first t with f(t) <= 0 (conservative,
    returns the last point where f > 0). Returns -1.0 if there is none.
    """
    if hi < lo:
        return -1.0
    # breakpoints: roots of f' inside (lo, hi), found inside the monotone pieces of f'; the knots
    # lo, q1, q2, hi and the points lo, r1..r3, hi are kept in scalars (no allocation per call)
    n2, q1, q2 = _quadratic_roots(12.0 * c4, 6.0 * c3, 2.0 * c2)
    k1 = n2 >= 1 and lo < q1 < hi
    k2 = n2 == 2 and q2 > q1 and lo < q2 < hi
    nk = 2 + int(k1) + int(k2)
    r1 = 0.0
    r2 = 0.0
    r3 = 0.0
    nr = 0
    for i in range(nk - 1):
        a = _nth(i, lo, q1, q2, hi, k1, k2)
        b = _nth(i + 1, lo, q1, q2, hi, k1, k2)
        da = _dp4(c4, c3, c2, c1, a)
        db = _dp4(c4, c3, c2, c1, b)
        if (da < 0.0 < db) or (db < 0.0 < da):
            r = _bisect_dp4(c4, c3, c2, c1, a, b)
            if nr == 0:
                r1 = r
            elif nr == 1:
                r2 = r
            else:
                r3 = r
            nr += 1
    for i in range(nr + 1):
        a = _nth3(i, lo, r1, r2, r3, hi, nr)
        b = _nth3(i + 1, lo, r1, r2, r3, hi, nr)
        fa = _p4(c4, c3, c2, c1, c0, a)
        fb = _p4(c4, c3, c2, c1, c0, b)
        if logical:
            if not fb < fa:
                continue  # f not decreasing on this piece: no approaching contact
        if fa <= 0.0:
            return a
        if fb <= 0.0:
            return _bisect_p4(c4, c3, c2, c1, c0, a, b)
    return -1.0


@njit(cache=True, _nrt=False)
def _radial_quartic(r0, v0, g, rc):
    """Coefficients of y(t)^2 + z(t)^2 - rc^2 for the ball's flight (t from its local time)."""
    y0 = r0[1]
    z0 = r0[2]
    vy = v0[1]
    vz = v0[2]
    rho = math.hypot(y0, z0)
    c0 = (rho - rc) * (rho + rc)  # no cancellation near contact
    return 0.25 * g * g, -g * vz, vy * vy + vz * vz - g * z0, 2.0 * (y0 * vy + z0 * vz), c0


# --- hub ----------------------------------------------------------------------------------------

@njit(cache=True, _nrt=False)
def predict_hub(r0, v0, t0, t_hi, radius, g, hub_radius, out):
    """Earliest approaching contact of the ball with the hub cylinder on [t0, t_hi].

    Parameters
    ----------
    r0, v0 : ndarray, (3,)
        Ball centre (m) and velocity (m/s) at ``t0`` (s).
    t_hi : float
        End of the search (s).
    radius : float
        Ball radius R (m).
    g : float
        Gravity (m/s^2), acting along -z.
    hub_radius : float
        Hub radius (m).
    out : ndarray, (OUT_SIZE,)
        Filled on a hit (blade index -1, feature ``FEATURE_HUB``).

    Returns
    -------
    int
        ``STATUS_HIT`` or ``STATUS_NONE``.
    """
    tau_hi = t_hi - t0
    if tau_hi < 0.0:
        return STATUS_NONE
    # cheap rejection: the ball cannot come that close to the axis within the horizon
    rc = hub_radius + radius
    if (math.sqrt(r0[1] * r0[1] + r0[2] * r0[2]) - math.sqrt(v0[1] * v0[1] + v0[2] * v0[2]) * tau_hi
            - 0.5 * g * tau_hi * tau_hi > rc * (1.0 + _MARGIN_REL) + _MARGIN_REL * radius):
        return STATUS_NONE
    c4, c3, c2, c1, c0 = _radial_quartic(r0, v0, g, rc)
    tau = quartic_first_root(c4, c3, c2, c1, c0, 0.0, tau_hi, True)
    if tau < 0.0:
        return STATUS_NONE
    px = r0[0] + v0[0] * tau
    py = r0[1] + v0[1] * tau
    pz = r0[2] + v0[2] * tau - 0.5 * g * tau * tau
    rho = math.hypot(py, pz)
    ny = py / rho
    nz = pz / rho
    out[OUT_T] = t0 + tau
    out[OUT_BLADE] = -1.0
    out[OUT_FEATURE] = FEATURE_HUB
    out[OUT_N] = 0.0
    out[OUT_N + 1] = ny
    out[OUT_N + 2] = nz
    out[OUT_C] = px
    out[OUT_C + 1] = py - radius * ny
    out[OUT_C + 2] = pz - radius * nz
    return STATUS_HIT


# --- one blade ----------------------------------------------------------------------------------

@njit(cache=True, _nrt=False)
def _sector_miss(r0, v0, hi, radius, g, half_thickness, s_lo, phase0, aw):
    """Whether the ball stays out of the blade's angular sector over [0, hi] (a cheap, exact rejection).

    A contact needs the centre within the blade box grown by R along each blade axis: ``s >= s_lo - R``
    and ``|w| <= h_b + R``. With ``s_lo > R`` that means a relative angle ``delta`` between the
    centre's polar angle and the blade of ``|delta| <= asin((h_b + R) / rho) < pi / 2``. Over the
    window the centre moves along a path of length at most ``L = |v_p| hi + g hi**2 / 2`` in the y-z
    plane, so it stays at ``rho >= rho_min = rho0 - L`` and its polar angle changes by at most
    ``L / rho_min``; the blade turns by at most ``aw hi``. Any contact therefore needs
    ``|delta0| <= D = asin((h_b + R) / rho_min) + L / rho_min + aw hi``, and as
    ``sin D <= (h_b + R) / rho_min + L / rho_min + aw hi = thr``, a start with ``s0 <= 0`` or
    ``|w0| > thr rho0`` (blade-frame coordinates at the start) has none. Returns False (no claim)
    whenever the bound cannot be used (``s_lo <= R``, ``rho_min <= h_b + R`` or ``thr >= 1``).
    """
    margin = _MARGIN_REL * radius
    if s_lo - radius - margin <= 0.0:
        return False
    y0 = r0[1]
    z0 = r0[2]
    rho0 = math.sqrt(y0 * y0 + z0 * z0)
    vp = math.sqrt(v0[1] * v0[1] + v0[2] * v0[2])
    path = vp * hi + 0.5 * g * hi * hi
    rho_min = rho0 - path
    wb = half_thickness + radius + margin
    if rho_min <= wb:
        return False
    thr = ((wb + path) / rho_min + aw * hi) * (1.0 + _MARGIN_REL) + _MARGIN_REL
    if thr >= 1.0:
        return False
    c = math.cos(phase0)
    sn = math.sin(phase0)
    s0 = y0 * c + z0 * sn
    w0 = -y0 * sn + z0 * c
    return s0 <= 0.0 or abs(w0) > thr * rho0


@njit(cache=True)
def _axial_window(x0, vx, tau_hi, radius, x_lo, x_hi):
    """Exact axial rejection: the part of [0, tau_hi] where the centre is within R of the blade's x range.

    Returns (lo, hi); ``hi < lo`` when there is none.
    """
    margin = _MARGIN_REL * radius
    a = x_lo - radius - margin
    b = x_hi + radius + margin
    if vx == 0.0:
        if x0 < a or x0 > b:
            return 0.0, -1.0
        return 0.0, tau_hi
    t1 = (a - x0) / vx
    t2 = (b - x0) / vx
    if t1 > t2:
        t1, t2 = t2, t1
    return max(0.0, t1), min(tau_hi, t2)


@njit(cache=True, _nrt=False)
def _blade_window(r0, v0, lo, hi, radius, g, half_thickness, tip_radius, s_lo, phase0, aw):
    """Cheap rejection inside the axial window [lo, hi]: the part where the ball can reach the blade, or (-1, -1)."""
    margin = _MARGIN_REL * radius
    # radial range: the ball must come within the tip corners' radius plus R (first against the
    # cheaper, larger tip + h_b)
    rho0 = math.sqrt(r0[1] * r0[1] + r0[2] * r0[2])
    vp = math.sqrt(v0[1] * v0[1] + v0[2] * v0[2])
    if rho0 - vp * hi - 0.5 * g * hi * hi > (tip_radius + half_thickness + radius + margin) * (1.0 + 1e-9):
        return -1.0, -1.0
    # angular range: the blade must come within reach of the ball's polar angle
    if _sector_miss(r0, v0, hi, radius, g, half_thickness, s_lo, phase0, aw):
        return -1.0, -1.0
    reach = math.hypot(tip_radius, half_thickness) + radius + margin
    if rho0 - vp * hi - 0.5 * g * hi * hi > reach * (1.0 + 1e-9):
        return -1.0, -1.0
    c4, c3, c2, c1, c0 = _radial_quartic(r0, v0, g, reach)
    entry = quartic_first_root(c4, c3, c2, c1, c0, lo, hi, False)
    if entry < 0.0:
        return -1.0, -1.0
    return entry, hi


@njit(cache=True, _nrt=False)
def _blade_gap(r0, v0, tau, g, omega, phase0, radius, half_thickness, s_lo, tip_radius, x_lo, x_hi,
               alpha, t_ramp, t0):
    """Gap h, its rate h', distance d, feature, blade-frame normal and local kinematics at tau."""
    px = r0[0] + v0[0] * tau
    py = r0[1] + v0[1] * tau
    pz = r0[2] + v0[2] * tau - 0.5 * g * tau * tau
    vx = v0[0]
    vy = v0[1]
    vz = v0[2] - g * tau
    th = phase0 + rotor_turn(omega, alpha, t_ramp, t0, tau)
    omega = omega - alpha * (t_ramp - min(t0 + tau, t_ramp))  # the speed at t0 + tau
    c = math.cos(th)
    sn = math.sin(th)
    s = py * c + pz * sn
    w = -py * sn + pz * c
    d, nx, ns, nw, feat = box_signed_distance(px, s, w, x_lo, x_hi, s_lo, tip_radius, half_thickness)
    sdot = vy * c + vz * sn + omega * w
    wdot = -vy * sn + vz * c - omega * s
    hdot = nx * vx + ns * sdot + nw * wdot
    return d - radius, hdot, d, feat, nx, ns, nw, c, sn, px, py, pz, s, w


@njit(cache=True)
def _v1_bound(vv, vp, rho, g, aw, win):
    """Bound on the ball's speed relative to the blade frame over a window (m/s)."""
    return vv + g * win + aw * (rho + vp * win + 0.5 * g * win * win)


@njit(cache=True)
def _safe_step(h, hd, a2):
    """Longest step over which h'' >= -a2 proves there is no approaching contact (may be inf).

    With h > 0: the positive root of h + hd t - a2 t^2 / 2 (the gap stays positive before it).
    With h <= 0 and hd >= 0 (touching, receding): hd / a2 (the gap keeps growing before it).
    """
    if h > 0.0:
        if a2 <= 0.0:
            return np.inf if hd >= 0.0 else h / (-hd)
        disc = math.sqrt(hd * hd + 2.0 * a2 * h)
        if hd > 0.0:
            return (hd + disc) / a2
        return 2.0 * h / (disc - hd)
    if a2 <= 0.0:
        return np.inf
    return hd / a2


@njit(cache=True)
def _face_step(h, hd, feat, xb, sb, wb, c, sn, vv, vp, rho, g, aw, rem, vrel, half_thickness, s_lo,
               tip_radius, x_lo, x_hi, aa):
    """Safe step from the tighter bound that holds while the closest feature stays one face.

    In a face region the gap is that blade coordinate itself, so only its own acceleration counts:
    zero along x, and for s and w the gravity part follows the blade angle while the centrifugal
    part of w scales with |w|, not with the radius. This holds while the other two coordinates
    cannot reach the ends of their ranges, which sets the window. An angular acceleration ``aa``
    (rad/s^2, absolute) adds its Euler term ``aa |w|`` to s'' and ``aa |s|`` to w''. Returns 0 elsewhere.
    """
    ix = feat // 9 - 1
    i_s = (feat // 3) % 3 - 1
    iw = feat % 3 - 1
    if (ix != 0) + (i_s != 0) + (iw != 0) != 1:
        return 0.0
    if ix != 0:
        margin = min(sb - s_lo, tip_radius - sb, wb + half_thickness, half_thickness - wb)
    elif i_s != 0:
        margin = min(xb - x_lo, x_hi - xb, wb + half_thickness, half_thickness - wb)
    else:
        margin = min(xb - x_lo, x_hi - xb, sb - s_lo, tip_radius - sb)
    if not margin > 0.0:
        return 0.0
    wf = min(rem, margin / vrel)
    v1f = _v1_bound(vv, vp, rho, g, aw, wf)
    if v1f * wf > margin:
        wf *= margin / (v1f * wf)
    vp_max = vp + g * wf
    if ix != 0:
        a2 = 0.0  # axial motion is free flight: x'' = 0
    elif i_s != 0:
        a2 = g * min(1.0, abs(sn) + aw * wf) + 2.0 * aw * vp_max + aw * aw * (
            rho + vp * wf + 0.5 * g * wf * wf) + aa * (abs(wb) + v1f * wf)
    else:
        a2 = g * min(1.0, abs(c) + aw * wf) + 2.0 * aw * vp_max + aw * aw * (abs(wb) + v1f * wf) + aa * (
            rho + vp * wf + 0.5 * g * wf * wf)
    return min(_safe_step(h, hd, a2), wf)


@njit(cache=True, _nrt=False)
def _blade_search(r0, v0, t0, t_hi, radius, g, omega, theta0, half_thickness, root_radius,
                  tip_radius, x_lo, x_hi, alpha, t_ramp):
    """:func:`predict_blade` with its results returned instead of written (no output array).

    Returns
    -------
    status, t, feature, nx, ny, nz, cx, cy, cz, iters, searched
        The status; the event time (s) of a hit, recheck or overlap; on a hit the feature code,
        the lab normal and the contact point (m); the advancement steps spent and 1 if the blade
        survived the cheap rejection (else 0).
    """
    tau_hi = t_hi - t0
    if tau_hi < 0.0:
        return STATUS_NONE, 0.0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0
    # the exact axial rejection first: most blades of a staggered rotor are at another x
    lo, hi = _axial_window(r0[0], v0[0], tau_hi, radius, x_lo, x_hi)
    if hi < lo:
        return STATUS_NONE, 0.0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0
    phase0 = theta0 + rotor_angle(omega, alpha, t_ramp, t0)
    phase0 -= 2.0 * math.pi * math.floor(phase0 / (2.0 * math.pi))
    s_lo = blade_root_s(half_thickness, root_radius)
    aw = max(abs(omega), abs(omega - alpha * t_ramp))  # the largest speed, at one end of the ramp
    tau, tau_end = _blade_window(r0, v0, lo, hi, radius, g, half_thickness, tip_radius, s_lo, phase0, aw)
    if tau < 0.0:
        return STATUS_NONE, 0.0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0
    h_tol = H_TOL_REL * radius
    step_prev = 0.0
    for it in range(MAX_ITER):
        h, hd, d, feat, nx, ns, nw, c, sn, px, py, pz, sb, wb = _blade_gap(
            r0, v0, tau, g, omega, phase0, radius, half_thickness, s_lo, tip_radius, x_lo, x_hi,
            alpha, t_ramp, t0)
        if h < -0.5 * radius:
            return STATUS_OVERLAP, t0 + tau, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, it + 1, 1
        if h <= h_tol and hd < 0.0 and hd < -HD_TOL_REL * (
                abs(v0[0]) + abs(v0[1]) + abs(v0[2] - g * tau) + aw * (abs(sb) + abs(wb))):
            ny = ns * c - nw * sn
            nz = ns * sn + nw * c
            return (STATUS_HIT, t0 + tau, feat, nx, ny, nz, px - radius * nx, py - radius * ny, pz - radius * nz,
                    it + 1, 1)
        rem = tau_end - tau
        if rem <= 0.0:
            return STATUS_NONE, 0.0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, it + 1, 1
        # Bounds over the window [tau, tau + win]. The distance to a convex box is a convex
        # function of the blade-frame position q, so h(tau + t) >= h + h' t - a2 t^2 / 2 with a2 any
        # bound on |q''| (the curvature of the distance only helps); |q''| <= g + 2 Omega |v_p| +
        # Omega^2 rho (+ |alpha| rho on a ramp) in the turning frame. Also |h'| <= v1 (the distance
        # is 1-Lipschitz).
        aa = abs(alpha) if t0 + tau < t_ramp else 0.0
        vz = v0[2] - g * tau
        vp = math.hypot(v0[1], vz)
        vv = math.hypot(v0[0], vp)
        rho = math.hypot(py, pz)
        vrel = vv + aw * rho
        win = min(rem, max(2.0 * step_prev, 2.0 * max(h, h_tol) / vrel))
        v1 = _v1_bound(vv, vp, rho, g, aw, win)
        a2 = g + 2.0 * aw * (vp + g * win) + (aw * aw + aa) * (rho + vp * win + 0.5 * g * win * win)
        # Touching within round-off and not approaching: allow the gap to fall by half the contact
        # tolerance below min(h, 0) before looking again (a tangential touch otherwise stalls).
        h_eff = h if h > h_tol else max(h, 0.0) + 0.5 * h_tol
        step = min(_safe_step(h_eff, hd, a2), win)
        if h > 0.0:
            step = max(step, min(h / v1, win))
        step = max(step, _face_step(h_eff, hd, feat, px, sb, wb, c, sn, vv, vp, rho, g, aw, rem, vrel,
                                    half_thickness, s_lo, tip_radius, x_lo, x_hi, aa))
        floor = FLOOR_REL * radius / v1
        if step < floor:
            step = floor
        tau += step
        step_prev = step
        if tau >= tau_end:
            return STATUS_NONE, 0.0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, it + 1, 1
    return STATUS_RECHECK, t0 + tau, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, MAX_ITER, 1


@njit(cache=True, _nrt=False)
def _write_hit(out, feat, nx, ny, nz, cx, cy, cz):
    """Store a blade hit's feature, contact normal and contact point in ``out``."""
    out[OUT_FEATURE] = feat
    out[OUT_N] = nx
    out[OUT_N + 1] = ny
    out[OUT_N + 2] = nz
    out[OUT_C] = cx
    out[OUT_C + 1] = cy
    out[OUT_C + 2] = cz


@njit(cache=True, _nrt=False)
def predict_blade(r0, v0, t0, t_hi, radius, g, omega, theta0, half_thickness, root_radius,
                  tip_radius, x_lo, x_hi, out, alpha=0.0, t_ramp=0.0):
    """Earliest approaching contact of the ball with one turning blade on [t0, t_hi].

    Parameters
    ----------
    r0, v0 : ndarray, (3,)
        Ball centre (m) and velocity (m/s) at ``t0`` (s).
    t_hi : float
        End of the search (s).
    radius, g : float
        Ball radius (m); gravity (m/s^2) along -z.
    omega : float
        Rotor speed about +x (rad/s); with a ramp, the speed at its end.
    theta0, half_thickness, root_radius, tip_radius, x_lo, x_hi : float
        The blade (rad, m): angle at t = 0 and box extent, as in :class:`~simulator.rotor_geometry.Rotor`.
    out : ndarray, (OUT_SIZE,)
        Filled on a hit (blade index left to the caller) or with the recheck time;
        ``out[OUT_ITER]`` is incremented by the steps spent, ``out[OUT_SEARCHED]`` by 1 if the blade
        survived the cheap rejection.
    alpha, t_ramp : float
        Start-up ramp: angular acceleration (rad/s^2) until ``t_ramp`` (s); the blade angle is
        ``theta0 + rotor_angle(omega, alpha, t_ramp, t)``. Default: constant speed.

    Returns
    -------
    int
        A :class:`Status` value.
    """
    st, t, feat, nx, ny, nz, cx, cy, cz, iters, searched = _blade_search(
        r0, v0, t0, t_hi, radius, g, omega, theta0, half_thickness, root_radius, tip_radius, x_lo, x_hi,
        alpha, t_ramp)
    out[OUT_ITER] += iters
    out[OUT_SEARCHED] += searched
    if st != STATUS_NONE:
        out[OUT_T] = t
    if st == STATUS_HIT:
        _write_hit(out, feat, nx, ny, nz, cx, cy, cz)
    return st


# --- the whole rotor ----------------------------------------------------------------------------

@njit(cache=True, _nrt=False)
def predict_rotor(r0, v0, t0, t_hi, radius, g, omega, hub_radius, theta0, half_thickness,
                  root_radius, tip_radius, x_lo, x_hi, out, alpha=0.0, t_ramp=0.0):
    """Earliest approaching contact of the ball with the hub or any blade on [t0, t_hi].

    Parameters
    ----------
    r0, v0 : ndarray, (3,)
        Ball centre (m) and velocity (m/s) at ``t0`` (s).
    t_hi : float
        End of the search (s): the ball's current earliest other event.
    radius, g, omega, hub_radius : float
        Ball radius (m), gravity (m/s^2, along -z), rotor speed about +x (rad/s), hub radius (m).
    theta0, half_thickness, root_radius, tip_radius, x_lo, x_hi : ndarray, (N,)
        The blades, as in :class:`~simulator.rotor_geometry.Rotor` (rad, m).
    out : ndarray, (OUT_SIZE,) or longer
        Result (see module docstring); ``out[OUT_ITER]`` and ``out[OUT_SEARCHED]`` are reset here.
    alpha, t_ramp : float
        Start-up ramp (rad/s^2, s), as in :func:`predict_blade`; ``omega`` is then the final speed.

    Returns
    -------
    int
        A :class:`Status` value. The hub wins ties; a RECHECK before any hit is returned as such.
    """
    out[OUT_ITER] = 0.0
    out[OUT_SEARCHED] = 0.0
    # cheap rejection of the whole rotor (most balls of a mill, far from it): the ball cannot come
    # within the reach of any feature, a bound looser than each feature's own rejection below
    tau_hi = t_hi - t0
    reach = hub_radius
    for k in range(theta0.shape[0]):
        reach = max(reach, tip_radius[k] + half_thickness[k])
    reach = (reach + radius) * (1.0 + _MARGIN_REL) + _MARGIN_REL * radius
    rho = math.sqrt(r0[1] * r0[1] + r0[2] * r0[2])
    vp = math.sqrt(v0[1] * v0[1] + v0[2] * v0[2])
    if tau_hi < 0.0 or rho - vp * tau_hi - 0.5 * g * tau_hi * tau_hi > reach * (1.0 + 1e-9):
        return STATUS_NONE
    status = predict_hub(r0, v0, t0, t_hi, radius, g, hub_radius, out)
    t_best = out[OUT_T] if status == STATUS_HIT else t_hi
    for k in range(theta0.shape[0]):
        st, tk, feat, nx, ny, nz, cx, cy, cz, iters, searched = _blade_search(
            r0, v0, t0, t_best, radius, g, omega, theta0[k], half_thickness[k], root_radius[k], tip_radius[k],
            x_lo[k], x_hi[k], alpha, t_ramp)
        out[OUT_ITER] += iters
        out[OUT_SEARCHED] += searched
        if st == STATUS_NONE:
            continue
        if st == STATUS_OVERLAP:
            out[OUT_T] = tk
            out[OUT_BLADE] = k
            return STATUS_OVERLAP
        if tk < t_best or status == STATUS_NONE:
            out[OUT_T] = tk
            out[OUT_BLADE] = k
            if st == STATUS_HIT:
                _write_hit(out, feat, nx, ny, nz, cx, cy, cz)
            t_best = tk
            status = st
    return status


def predict_rotor_contact(rotor, r0, v0, t0, t_hi, radius, g=9.81):
    """Python convenience wrapper of :func:`predict_rotor` for one ball.

    Returns
    -------
    status : Status
    out : ndarray, (OUT_SIZE,)
    """
    out = new_out()
    st = predict_rotor(np.asarray(r0, dtype=np.float64), np.asarray(v0, dtype=np.float64),
                       float(t0), float(t_hi), float(radius), float(g), float(rotor.omega_radps),
                       float(rotor.hub_radius_m), rotor.theta0_rad, rotor.half_thickness_m,
                       rotor.root_radius_m, rotor.tip_radius_m, rotor.x_lo_m, rotor.x_hi_m, out,
                       float(rotor.alpha_radps2), float(rotor.ramp_s))
    return Status(st), out
