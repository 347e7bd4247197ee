"""Cheap rejection of a whole rotor search, made before the search is called (issue 4: the rotor's share).

In a mill most re-predicted balls lie in the bed, near the drum: some are beyond the blade tips'
reach, most (at 300 rpm) within it but at another blade's x range or far from any blade's angle.
:func:`simulator.rotor_predict.predict_rotor` rejects all of them, but only after a call that passes
the blade arrays and after one blade's phase and its cosine and sine: about 50 ns for a ball beyond
the tips and 200 ns for one within their reach, a sixth of a mill's prediction time. :func:`rotor_miss`
makes the same rejections on scalars, inlined into the caller, and uses a blade's cosine and sine from
a cached anchor (:func:`blade_trig`), so that the search is called only for the few balls that may
meet the rotor. It claims a miss only where each of the search's own cheap rejections would (hub,
radial reach, axial window, angular sector: :mod:`simulator.rotor_predict`), each taken over the
whole horizon instead of the axial window (a weaker claim), so a claimed miss is a search that would
have returned ``STATUS_NONE``.

The anchor cache ``trig`` holds ``TRIG_STRIDE`` floats per blade: the blade angle at the anchor (rad)
and its cosine and sine. A blade's cosine and sine at an angle ``phi`` are those of the anchor turned
by ``eps = phi - anchor`` (Taylor series of ``cos eps`` and ``sin eps`` to a truncation below 1e-19),
while ``|eps| <= TRIG_EPS_MAX``; beyond that, or with a cache that was never filled (cosine and sine
zero), they are computed directly and become the new anchor. The anchor does not drift (rotations are
never chained), and a cache shared by another rotor only costs a recomputation (its angles differ).
"""

from __future__ import annotations

import math

from numba import njit

from simulator.rotor_geometry import blade_root_s, rotor_angle

TRIG_STRIDE = 3  #: floats per blade in the anchor cache: angle (rad), cosine, sine
TRIG_EPS_MAX = 0.05  #: largest turn (rad) from the anchor served by the series
#: widening of the rejection ranges relative to R (that of ``rotor_predict``, plus a little for the
#: different rounding of these scalar forms)
_MARGIN_REL = 1e-9
_EXTRA_REL = 1e-9


@njit(cache=True, inline="always")
def blade_trig(trig, b, phi):
    """Cosine and sine of an angle ``phi`` (rad), from the anchor at ``trig[b:b + 3]`` (updated in place)."""
    c = trig[b + 1]
    s = trig[b + 2]
    eps = phi - trig[b]
    if c * c + s * s > 0.5 and abs(eps) <= TRIG_EPS_MAX:
        e2 = eps * eps
        ce = 1.0 - e2 * (0.5 - e2 * (1.0 / 24.0 - e2 * (1.0 / 720.0 - e2 * (1.0 / 40320.0))))
        se = eps * (1.0 - e2 * (1.0 / 6.0 - e2 * (1.0 / 120.0 - e2 * (1.0 / 5040.0 - e2 * (1.0 / 362880.0)))))
        return c * ce - s * se, s * ce + c * se
    c = math.cos(phi)
    s = math.sin(phi)
    trig[b] = phi
    trig[b + 1] = c
    trig[b + 2] = s
    return c, s


@njit(cache=True, inline="always")
def rotor_miss(x, y, z, vx, vy, vz, tau_hi, radius, g, omega, alpha, t_ramp, t0, hub_radius, bl, trig, off):
    """Whether a ball certainly meets neither hub nor blade within ``tau_hi`` (s) from ``t0`` (s).

    Parameters
    ----------
    x, y, z, vx, vy, vz : float
        Ball centre (m) and velocity (m/s) at ``t0``; gravity ``g`` (m/s^2) along -z.
    tau_hi : float
        Horizon of the search, s from ``t0`` (>= 0).
    radius : float
        Ball radius R, m.
    omega, alpha, t_ramp : float
        Rotor motion: final speed (rad/s), start-up ramp acceleration (rad/s^2) and end (s).
    hub_radius : float
        Hub radius, m.
    bl : ndarray, (6, NB)
        Blades: theta0 (rad), half thickness, root radius, tip radius, x_lo, x_hi (m).
    trig : ndarray, (off + TRIG_STRIDE * NB,) or longer
        Anchor cache of :func:`blade_trig`: blade ``k``'s anchor at ``off + TRIG_STRIDE * k``.
    off : int
        Where the cache starts in ``trig``.

    Returns
    -------
    bool
        True: :func:`simulator.rotor_predict.predict_rotor` would return ``STATUS_NONE``.
        False: no claim (search).
    """
    if tau_hi < 0.0:
        return True
    margin = _MARGIN_REL * radius
    rho0 = math.sqrt(y * y + z * z)
    vp = math.sqrt(vy * vy + vz * vz)
    path = vp * tau_hi + 0.5 * g * tau_hi * tau_hi
    rho_min = rho0 - path
    # the hub, as predict_hub's rejection
    if not rho_min > (hub_radius + radius) * (1.0 + _MARGIN_REL) + margin + _EXTRA_REL * radius:
        return False
    x_a = x
    x_b = x + vx * tau_hi
    if x_b < x_a:
        x_a, x_b = x_b, x_a
    aw = max(abs(omega), abs(omega - alpha * t_ramp))
    base = rotor_angle(omega, alpha, t_ramp, t0)
    for k in range(bl.shape[1]):
        hb = bl[1, k]
        wide = margin + _EXTRA_REL * radius
        # axial window (exact in rotor_predict; here the x range swept over the whole horizon)
        if x_b < bl[4, k] - radius - wide or x_a > bl[5, k] + radius + wide:
            continue
        # radial reach of the tip corners (the larger tip + h_b, as the search's first test)
        if rho_min > (bl[3, k] + hb + radius + margin) * (1.0 + 1e-9) + _EXTRA_REL * radius:
            continue
        # angular sector (rotor_predict._sector_miss over the whole horizon)
        s_lo = blade_root_s(hb, bl[2, k])
        if s_lo - radius - margin <= 0.0:
            return False
        wb = hb + radius + margin
        if rho_min <= wb:
            return False
        thr = ((wb + path) / rho_min + aw * tau_hi) * (1.0 + _MARGIN_REL) + _MARGIN_REL
        if thr >= 1.0:
            return False
        c, sn = blade_trig(trig, off + TRIG_STRIDE * k, bl[0, k] + base)
        s0 = y * c + z * sn
        w0 = -y * sn + z * c
        if not (s0 <= -_EXTRA_REL * rho0 or abs(w0) > thr * rho0 * (1.0 + _EXTRA_REL)):
            return False
    return True
