"""Brute-force oracle for ball-rotor contacts, the random flights it is run on, and checks of the oracle.

The oracle knows nothing of the predictor's method: it samples the exact gap of every rotor part
(hub and each blade, from the distances of ``simulator.rotor_geometry``) along the flight on a fine time
grid (relative ball-blade motion of at most ``RES_REL * R`` per step), refines every sampled local minimum
by golden-section search, and so gives the deepest penetration on an interval. A prediction is then
judged as follows (tolerances relative to the ball radius R):

* a hit at ``t_p`` is real: ``t0 <= t_p <= t_hi``, the reported part's gap at ``t_p`` lies between
  the starting overlap (if any) and the predictor's contact tolerance, both widened by ``TOL_REL * R``,
  the part is approaching (finite-difference gap rate not positive), and the reported normal and
  contact point are the geometric ones;
* nothing was missed and nothing is late: the deepest penetration of any part on ``[t0, t_p]``
  (``[t0, t_hi]`` without a hit, ``[t0, t_recheck]`` for a recheck) is no deeper than the starting
  overlap (a legal start may overlap by round-off, up to ``START_OVERLAP_REL * R``) plus ``TOL_REL * R``.

Other rotor test files import the generators and the checker from here.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from simulator.rotor_geometry import (
    blade_root_s, blade_signed_distance, hub_signed_distance, rotor_angle, rotor_from_dict, rotor_speed,
    REFERENCE_ROTOR)
from simulator.rotor_predict import (
    H_TOL_REL, OUT_BLADE, OUT_C, OUT_N, OUT_SIZE, OUT_T, STATUS_HIT, STATUS_NONE, STATUS_RECHECK, predict_rotor)

RES_REL = 0.02  # oracle grid: relative motion per step, in ball radii
TOL_REL = 1e-10  # allowed penetration beyond the starting overlap, and gap at contact, in ball radii
START_OVERLAP_REL = 1e-9  # largest round-off overlap of a legal start, in ball radii
RADIUS = 0.0025
G = 9.81
DRUM_RADIUS = 0.065
HALF_LENGTH = 0.075

ROTORS = {
    "reference_1300rpm": dict(REFERENCE_ROTOR),
    "fast_3000rpm": {**REFERENCE_ROTOR, "rpm": 3000.0},
    "thin_1mm_1300rpm": {**REFERENCE_ROTOR, "thickness_m": 0.001},
    "reverse_3blades": {**REFERENCE_ROTOR, "blades": 3, "rpm": -800.0, "angles_deg": [10.0, 130.0, 250.0],
                        "axial_centers_m": [-0.04, 0.0, 0.04], "axial_width_m": 0.03},
    "still": {**REFERENCE_ROTOR, "rpm": 0.0},
    # start-up ramps (flights start at 0 .. 0.2 s, so on the ramp and after it)
    "ramp_from_rest_1300rpm": {**REFERENCE_ROTOR, "ramp_s": 0.1},
    "ramp_600_to_3000rpm": {**REFERENCE_ROTOR, "rpm": 3000.0, "rpm_start": 600.0, "ramp_s": 0.12},
    "ramp_reverse_thin": {**REFERENCE_ROTOR, "rpm": -2000.0, "thickness_m": 0.001, "ramp_s": 0.05},
}

NRES = 10
KIND_RANDOM = 0  # anywhere in the drum annulus
KIND_NEAR_TIP = 1  # start close to the tip circle
KIND_GRAZE = 2  # pass a blade feature tangentially at a tiny gap or penetration
KIND_CONTACT_START = 3  # start touching a blade (round-off), any direction
KIND_HUB_START = 4  # start touching the hub or grazing it
N_KINDS = 5


def rotor_arrays(table):
    """The rotor as the oracle's arguments; the first is its motion ``kin = (omega, alpha, ramp_s)``
    (final speed rad/s, ramp acceleration rad/s^2, ramp end s: :func:`rotor_angle`)."""
    r = rotor_from_dict(table)
    return (np.array([r.omega_radps, r.alpha_radps2, r.ramp_s]), r.hub_radius_m, r.theta0_rad,
            r.half_thickness_m, r.root_radius_m,
            r.tip_radius_m, r.x_lo_m, r.x_hi_m)


# --- exact gaps ----------------------------------------------------------------------------------

@njit(cache=True)
def part_gap(part, r0, v0, t0, t, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi):
    """Gap (m) of rotor part ``part`` (-1 hub, k blade k) at time t for the flight (r0, v0, t0)."""
    tau = t - t0
    px = r0[0] + v0[0] * tau
    py = r0[1] + v0[1] * tau
    pz = r0[2] + v0[2] * tau - 0.5 * g * tau * tau
    if part < 0:
        return hub_signed_distance(py, pz, hub_r) - radius
    d, nx, ny, nz, f = blade_signed_distance(px, py, pz, th0[part] + rotor_angle(omega[0], omega[1], omega[2], t),
                                             hb[part], rr[part],
                                             rt[part], xlo[part], xhi[part])
    return d - radius


@njit(cache=True)
def _golden_min(part, r0, v0, t0, a, b, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi):
    invphi = 0.6180339887498949
    c = b - invphi * (b - a)
    d = a + invphi * (b - a)
    fc = part_gap(part, r0, v0, t0, c, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi)
    fd = part_gap(part, r0, v0, t0, d, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi)
    for _ in range(80):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - invphi * (b - a)
            fc = part_gap(part, r0, v0, t0, c, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi)
        else:
            a, c, fc = c, d, fd
            d = a + invphi * (b - a)
            fd = part_gap(part, r0, v0, t0, d, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi)
        if b - a <= 1e-16 * (abs(a) + abs(b)) + 1e-300:
            break
    return min(fc, fd)


@njit(cache=True)
def oracle_min_gap(r0, v0, t0, t_end, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi):
    """Deepest (smallest) gap of any rotor part over [t0, t_end] and the part it belongs to."""
    span = max(t_end - t0, 0.0)
    vmax = math.sqrt(v0[0] ** 2 + v0[1] ** 2 + v0[2] ** 2) + g * span
    rho_max = math.hypot(r0[1], r0[2]) + math.hypot(v0[1], v0[2]) * span + 0.5 * g * span * span
    om_max = max(abs(omega[0]), abs(omega[0] - omega[1] * omega[2]))  # the ramp's end or start
    vrel = vmax + om_max * rho_max + 1e-12
    n = int(math.ceil(span * vrel / (RES_REL * radius))) + 1
    best = np.inf
    best_part = -2
    for part in range(-1, th0.shape[0]):
        h_prev2 = np.inf
        h_prev1 = np.inf
        for i in range(n + 2):
            if i <= n:
                t = t0 + span * i / n
                h = part_gap(part, r0, v0, t0, t, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi)
            else:
                h = np.inf
            if h < best:
                best = h
                best_part = part
            # sampled local minimum at i - 1: refine it on its two neighbouring intervals
            if i >= 1 and h_prev1 <= h_prev2 and h_prev1 <= h and h_prev1 < 0.2 * radius:
                a = t0 + span * max(i - 2, 0) / n
                b = t0 + span * min(i, n) / n
                if b > a:
                    m = _golden_min(part, r0, v0, t0, a, b, g, radius, omega, hub_r, th0, hb, rr, rt,
                                    xlo, xhi)
                    if m < best:
                        best = m
                        best_part = part
            h_prev2 = h_prev1
            h_prev1 = h
    return best, best_part


# --- checking a predictor on many flights -------------------------------------------------------

@njit  # not cached: numba's cache would not notice changes in the predictor it calls
def check_flights(r0s, v0s, t0s, this, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi,
                  t_shift, res):
    """Predict every flight and judge the prediction with the oracle.

    ``t_shift`` is added to every predicted time before judging (0 for real checks; used to prove
    that late and early answers are caught). ``res`` (n, NRES) receives: status, predicted time, part,
    gap of the part at the predicted time / R, deepest gap on [t0, t_p] / R, finite-difference gap
    rate (m/s), 1 - n_pred . n_geom, the part of the deepest gap, the smallest gap at t0 / R, and
    the round-off level of the finite-difference rate (m/s).
    """
    out = np.zeros(OUT_SIZE)
    for i in range(r0s.shape[0]):
        r0 = r0s[i]
        v0 = v0s[i]
        t0 = t0s[i]
        t_hi = this[i]
        st = predict_rotor(r0, v0, t0, t_hi, radius, g, omega[0], hub_r, th0, hb, rr, rt, xlo, xhi, out,
                           omega[1], omega[2])
        res[i, 0] = st
        if st == STATUS_HIT or st == STATUS_RECHECK:
            tp = out[OUT_T] + t_shift
        else:
            tp = t_hi
        res[i, 1] = tp
        part = int(out[OUT_BLADE]) if st == STATUS_HIT else -2
        res[i, 2] = part
        res[i, 3] = 0.0
        res[i, 5] = 0.0
        res[i, 6] = 0.0
        if st == STATUS_HIT:
            hp = part_gap(part, r0, v0, t0, tp, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi)
            res[i, 3] = hp / radius
            vv = math.sqrt(v0[0] ** 2 + v0[1] ** 2 + v0[2] ** 2) + 1.0
            eps = 1e-5 * radius / vv
            ha = part_gap(part, r0, v0, t0, tp - eps, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi)
            hb2 = part_gap(part, r0, v0, t0, tp + eps, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi)
            res[i, 5] = (hb2 - ha) / (2.0 * eps)
            # round-off of a gap evaluated at time tp (the blade angle omega t carries |t| ulps)
            noise = 1e-15 * (abs(tp) * (abs(omega[0]) * 0.1 + vv) + 0.1)
            res[i, 9] = 1e-6 + 2.0 * noise / eps
            # geometric normal at tp
            tau = tp - t0
            px = r0[0] + v0[0] * tau
            py = r0[1] + v0[1] * tau
            pz = r0[2] + v0[2] * tau - 0.5 * g * tau * tau
            if part < 0:
                rho = math.hypot(py, pz)
                nx, ny, nz = 0.0, py / rho, pz / rho
            else:
                d, nx, ny, nz, f = blade_signed_distance(px, py, pz,
                                                         th0[part] + rotor_angle(omega[0], omega[1], omega[2], tp),
                                                         hb[part],
                                                         rr[part], rt[part], xlo[part], xhi[part])
            res[i, 6] = 1.0 - (nx * out[OUT_N] + ny * out[OUT_N + 1] + nz * out[OUT_N + 2])
            # the contact point is r - R n
            cerr = (abs(px - radius * nx - out[OUT_C]) + abs(py - radius * ny - out[OUT_C + 1])
                    + abs(pz - radius * nz - out[OUT_C + 2]))
            if cerr > 1e-9 * radius:
                res[i, 6] = max(res[i, 6], 1.0)
        m, mp = oracle_min_gap(r0, v0, t0, min(max(tp, t0), t_hi), g, radius, omega, hub_r, th0, hb,
                               rr, rt, xlo, xhi)
        res[i, 4] = m / radius
        res[i, 7] = mp
        h0 = np.inf
        for part in range(-1, th0.shape[0]):
            h0 = min(h0, part_gap(part, r0, v0, t0, t0, g, radius, omega, hub_r, th0, hb, rr, rt, xlo,
                                  xhi))
        res[i, 8] = h0 / radius
    return res


def failures(res, t0s, this):
    """Indices of flights that fail the oracle's judgement, by reason (a dict of index arrays)."""
    st = res[:, 0]
    hit = st == STATUS_HIT
    start_overlap = np.minimum(res[:, 8], 0.0)  # a legal start may touch within round-off
    return {
        "in the past or beyond t_hi": np.flatnonzero(hit & ((res[:, 1] < t0s) | (res[:, 1] > this))),
        "gap at contact not ~0": np.flatnonzero(
            hit & ((res[:, 3] > H_TOL_REL + TOL_REL) | (res[:, 3] < start_overlap - TOL_REL))),
        "not approaching": np.flatnonzero(hit & (res[:, 5] > res[:, 9])),
        "wrong normal or contact point": np.flatnonzero(hit & (res[:, 6] > 1e-9)),
        "missed or late (penetration before)": np.flatnonzero(res[:, 4] < start_overlap - TOL_REL),
        "overlap status": np.flatnonzero(st > STATUS_RECHECK),
    }


# --- flights -------------------------------------------------------------------------------------

@njit(cache=True)
def _build_flights(u, kinds, t_offset, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi, r0s, v0s, t0s, this):
    nb = th0.shape[0]
    for i in range(u.shape[0]):
        uu = u[i]
        kind = kinds[i]
        t_ref = t_offset + 0.2 * uu[0]  # absolute time of the construction, s
        speed = 15.0 * uu[1] ** 1.5
        # random unit vector
        cz = 2.0 * uu[2] - 1.0
        ph = 2.0 * math.pi * uu[3]
        sz = math.sqrt(max(0.0, 1.0 - cz * cz))
        dirx, diry, dirz = sz * math.cos(ph), sz * math.sin(ph), cz
        horizon = 10.0 ** (-5.0 + 3.0 * uu[4])  # 10 us .. 10 ms
        if kind == KIND_RANDOM or kind == KIND_NEAR_TIP:
            if kind == KIND_RANDOM:
                rho = hub_r + radius + (DRUM_RADIUS - hub_r - 2.0 * radius) * math.sqrt(uu[5])
            else:
                rho = rt[0] + radius + 0.004 * (2.0 * uu[5] - 1.0)
            ang = 2.0 * math.pi * uu[6]
            x = (2.0 * uu[7] - 1.0) * (HALF_LENGTH - radius)
            r0s[i, 0] = x
            r0s[i, 1] = rho * math.cos(ang)
            r0s[i, 2] = rho * math.sin(ang)
            v0s[i, 0] = speed * dirx
            v0s[i, 1] = speed * diry
            v0s[i, 2] = speed * dirz
            t0s[i] = t_ref
            this[i] = t_ref + horizon
            continue
        if kind == KIND_HUB_START:
            ang = 2.0 * math.pi * uu[6]
            dgap = radius * (2.0 * uu[8] - 1.0) * 10.0 ** (-12.0 + 9.0 * uu[9])
            rho = hub_r + radius + dgap
            ny, nz = math.cos(ang), math.sin(ang)
            r0s[i, 0] = (2.0 * uu[7] - 1.0) * (HALF_LENGTH - radius)
            r0s[i, 1] = rho * ny
            r0s[i, 2] = rho * nz
            if uu[10] < 0.5:
                # tangential (grazing) start: remove the normal part of the velocity
                vn = diry * ny + dirz * nz
                diry -= vn * ny
                dirz -= vn * nz
            v0s[i, 0] = speed * dirx
            v0s[i, 1] = speed * diry
            v0s[i, 2] = speed * dirz
            t0s[i] = t_ref
            this[i] = t_ref + horizon
            continue
        # KIND_GRAZE / KIND_CONTACT_START: a point on a blade feature, an outward normal there
        k = min(int(uu[5] * nb), nb - 1)
        s_lo = blade_root_s(hb[k], rr[k])
        # sides along x, s, w: pick a feature among those a ball can touch (s side 0 or +1)
        fsel = uu[6]
        ix = 0
        i_s = 0
        iw = 0
        if fsel < 0.15:
            iw = 1 if uu[11] < 0.5 else -1  # broad face
        elif fsel < 0.3:
            i_s = 1  # tip face
        elif fsel < 0.4:
            ix = 1 if uu[11] < 0.5 else -1  # end face
        elif fsel < 0.6:
            i_s = 1
            iw = 1 if uu[11] < 0.5 else -1  # tip edge
        elif fsel < 0.7:
            ix = 1 if uu[11] < 0.5 else -1
            iw = 1 if uu[12] < 0.5 else -1  # end edge
        elif fsel < 0.8:
            ix = 1 if uu[11] < 0.5 else -1
            i_s = 1  # end-tip edge
        else:
            ix = 1 if uu[11] < 0.5 else -1
            i_s = 1
            iw = 1 if uu[12] < 0.5 else -1  # tip corner
        # closest point on the box, and a normal in the feature's normal cone
        xs = xlo[k] + (xhi[k] - xlo[k]) * uu[7]
        ss = s_lo + 0.1 * (rt[k] - s_lo) + 0.9 * (rt[k] - s_lo) * uu[8]
        ws = hb[k] * (2.0 * uu[9] - 1.0)
        nx = 0.0
        ns = 0.0
        nw = 0.0
        a1 = 0.5 * math.pi * uu[10]
        a2 = 0.5 * math.pi * uu[13]
        if ix != 0:
            xs = xhi[k] if ix > 0 else xlo[k]
        if i_s != 0:
            ss = rt[k]
        if iw != 0:
            ws = hb[k] * iw
        nsides = (ix != 0) + (i_s != 0) + (iw != 0)
        if nsides == 1:
            nx, ns, nw = float(ix), float(i_s), float(iw)
        elif nsides == 2:
            ca, sa = math.cos(a1), math.sin(a1)
            if ix == 0:
                ns, nw = ca, sa * iw
            elif i_s == 0:
                nx, nw = ca * ix, sa * iw
            else:
                nx, ns = ca * ix, sa
        else:
            nx = math.cos(a1) * math.cos(a2) * ix
            ns = math.sin(a1) * math.cos(a2)
            nw = math.sin(a2) * iw
        if kind == KIND_GRAZE:
            dgap = radius * (1.0 if uu[14] < 0.5 else -1.0) * 10.0 ** (-12.0 + 9.0 * uu[15])
        else:
            dgap = radius * (2.0 * uu[14] - 1.0) * 1e-12
        qx = xs + (radius + dgap) * nx
        qs = ss + (radius + dgap) * ns
        qw = ws + (radius + dgap) * nw
        # blade-frame velocity: tangential for a graze, any for a contact start
        vx, vs, vw = speed * dirx, speed * diry, speed * dirz
        if kind == KIND_GRAZE or uu[10] < 0.2:
            vn = vx * nx + vs * ns + vw * nw
            vx -= vn * nx
            vs -= vn * ns
            vw -= vn * nw
        th = th0[k] + rotor_angle(omega[0], omega[1], omega[2], t_ref)
        om = rotor_speed(omega[0], omega[1], omega[2], t_ref)
        c, sn = math.cos(th), math.sin(th)
        py = qs * c - qw * sn
        pz = qs * sn + qw * c
        # lab velocity = blade-frame velocity rotated + Omega x r
        vy = vs * c - vw * sn - om * pz
        vz = vs * sn + vw * c + om * py
        if kind == KIND_GRAZE:
            back = horizon * uu[12]
            # back-propagate the parabola to t0 = t_ref - back
            v0y = vy
            v0z = vz + G * back
            r0s[i, 0] = qx - vx * back
            r0s[i, 1] = py - v0y * back
            # z(t_ref) = z0 + v0z back - G back^2 / 2  =>  z0 = pz - v0z back + G back^2 / 2
            r0s[i, 2] = pz - v0z * back + 0.5 * G * back * back
            v0s[i, 0] = vx
            v0s[i, 1] = v0y
            v0s[i, 2] = v0z
            t0s[i] = t_ref - back
            this[i] = t_ref + horizon * uu[1]
        else:
            r0s[i, 0] = qx
            r0s[i, 1] = py
            r0s[i, 2] = pz
            v0s[i, 0] = vx
            v0s[i, 1] = vy
            v0s[i, 2] = vz
            t0s[i] = t_ref
            this[i] = t_ref + horizon


@njit(cache=True)
def _start_gaps(r0s, v0s, t0s, g, radius, omega, hub_r, th0, hb, rr, rt, xlo, xhi, out):
    for i in range(r0s.shape[0]):
        m = np.inf
        for part in range(-1, th0.shape[0]):
            m = min(m, part_gap(part, r0s[i], v0s[i], t0s[i], t0s[i], g, radius, omega, hub_r, th0, hb,
                                rr, rt, xlo, xhi))
        out[i] = m
    return out


def make_flights(rotor, n, seed, kind_weights=(0.3, 0.2, 0.3, 0.12, 0.08), t_offset=0.0):
    """Random flights for a rotor (arrays from :func:`rotor_arrays`): r0 (n, 3), v0 (n, 3), t0, t_hi, kind.

    Flights that start overlapping a part by more than ``START_OVERLAP_REL * R`` are not legal states and are
    replaced by others of the same kind.
    """
    rng = np.random.default_rng(seed)
    omega, hub_r, th0, hb, rr, rt, xlo, xhi = rotor
    p = np.asarray(kind_weights, dtype=float)
    kinds = rng.choice(N_KINDS, size=n, p=p / p.sum()).astype(np.int64)
    r0s = np.empty((n, 3))
    v0s = np.empty((n, 3))
    t0s = np.empty(n)
    this = np.empty(n)
    todo = np.arange(n)
    for _ in range(50):
        u = rng.random((todo.size, 16))
        r, v, t, th = (np.empty((todo.size, 3)), np.empty((todo.size, 3)), np.empty(todo.size),
                       np.empty(todo.size))
        _build_flights(u, kinds[todo], float(t_offset), RADIUS, omega, hub_r, th0, hb, rr, rt, xlo, xhi, r, v, t, th)
        gaps = _start_gaps(r, v, t, G, RADIUS, omega, hub_r, th0, hb, rr, rt, xlo, xhi,
                           np.empty(todo.size))
        ok = gaps >= -START_OVERLAP_REL * RADIUS
        idx = todo[ok]
        r0s[idx], v0s[idx], t0s[idx], this[idx] = r[ok], v[ok], t[ok], th[ok]
        todo = todo[~ok]
        if todo.size == 0:
            break
    keep = np.ones(n, bool)
    keep[todo] = False
    return r0s[keep], v0s[keep], t0s[keep], this[keep], kinds[keep]


def run_check(rotor, flights, t_shift=0.0):
    r0s, v0s, t0s, this, kinds = flights
    omega, hub_r, th0, hb, rr, rt, xlo, xhi = rotor
    res = np.zeros((r0s.shape[0], NRES))
    check_flights(r0s, v0s, t0s, this, G, RADIUS, omega, hub_r, th0, hb, rr, rt, xlo, xhi,
                  float(t_shift), res)
    return res


# --- tests of the oracle itself ----------------------------------------------------------------

def test_oracle_finds_known_straight_drop_contact():
    """Still rotor, ball falling onto a horizontal blade face: the contact time is known exactly."""
    rotor = rotor_arrays(ROTORS["still"])
    omega, hub_r, th0, hb, rr, rt, xlo, xhi = rotor
    x = 0.5 * (xlo[0] + xhi[0])
    r0 = np.array([x, 0.03, 0.02])
    v0 = np.array([0.0, 0.0, -1.0])
    drop = 0.02 - hb[0] - RADIUS
    t_c = (-1.0 + math.sqrt(1.0 + 2.0 * G * drop)) / G
    before, _ = oracle_min_gap(r0, v0, 0.0, t_c - 1e-9, G, RADIUS, *rotor)
    after, part = oracle_min_gap(r0, v0, 0.0, t_c + 1e-6, G, RADIUS, *rotor)
    assert 0.0 < before < 1e-5 * RADIUS
    assert after < -1e-7 * RADIUS and part == 0


def test_oracle_resolves_a_dip_narrower_than_its_grid():
    """A fast ball crossing a blade edge by 1e-6 R is seen, although the dip lasts far less than a step."""
    rotor = rotor_arrays(ROTORS["fast_3000rpm"])
    flights = make_flights(rotor, 400, seed=7, kind_weights=(0, 0, 1, 0, 0))
    r0s, v0s, t0s, this, kinds = flights
    omega, hub_r, th0, hb, rr, rt, xlo, xhi = rotor
    # the constructions with a penetration of more than 1e-8 R at t_ref must show a negative minimum
    seen = 0
    for i in range(r0s.shape[0]):
        m, _ = oracle_min_gap(r0s[i], v0s[i], t0s[i], this[i], G, RADIUS, *rotor)
        seen += m < 0.0
    assert seen > 0.3 * r0s.shape[0]


def test_checker_catches_late_and_early_answers():
    """The judgement has teeth: shifting every predicted time by +-1 us turns passes into failures."""
    rotor = rotor_arrays(ROTORS["reference_1300rpm"])
    flights = make_flights(rotor, 600, seed=11)
    good = run_check(rotor, flights)
    assert sum(len(v) for v in failures(good, flights[2], flights[3]).values()) == 0
    hits = good[:, 0] == STATUS_HIT
    assert hits.sum() > 50
    for shift, reason in ((2e-6, "missed or late (penetration before)"), (-2e-6, "gap at contact not ~0")):
        bad = run_check(rotor, flights, t_shift=shift)
        f = failures(bad, flights[2], flights[3])
        flagged = np.zeros(len(bad), bool)
        for v in f.values():
            flagged[v] = True
        # nearly every hit with a non-negligible approach speed is flagged
        fast = hits & (np.abs(good[:, 5]) > 0.05)
        assert flagged[fast].mean() > 0.95, reason
        assert len(f[reason]) > 0


def test_no_contact_status_is_judged_over_the_whole_horizon():
    rotor = rotor_arrays(ROTORS["still"])
    omega, hub_r, th0, hb, rr, rt, xlo, xhi = rotor
    x = 0.5 * (xlo[0] + xhi[0])
    r0 = np.array([[x, 0.03, 0.02]])
    v0 = np.array([[0.0, 0.0, -1.0]])
    res = np.zeros((1, NRES))
    check_flights(r0, v0, np.array([0.0]), np.array([0.1]), G, RADIUS, *rotor, 0.0, res)
    assert res[0, 0] == STATUS_HIT
    # a horizon that ends before the contact: no hit, and the oracle agrees
    check_flights(r0, v0, np.array([0.0]), np.array([0.005]), G, RADIUS, *rotor, 0.0, res)
    assert res[0, 0] == STATUS_NONE and res[0, 4] > 0.0
