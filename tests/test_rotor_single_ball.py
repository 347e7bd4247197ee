"""One ball in a drum with the turning rotor: prediction and response plugged together, event by event.

A miniature event loop (drum from inside, flat end walls, hub and blades; nothing else) shows that the
rotor primitives work as the engine will use them: every prediction starts from the state the last
response left (often touching the rotor), the energy ledger closes (change of kinetic, spin and potential
energy = rotor work - dissipation), no part is ever overlapped, and time keeps advancing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from simulator.rotor_geometry import REFERENCE_ROTOR, blade_signed_distance, rotor_from_dict
from simulator.rotor_predict import (
    OUT_BLADE, OUT_C, OUT_N, OUT_SIZE, OUT_T, STATUS_HIT, STATUS_RECHECK, predict_rotor,
    quartic_first_root)
from simulator.rotor_response import (
    RESP_D, RESP_SIZE, RESP_V, RESP_W, RESP_WORK, contact_velocity, respond_moving_wall)

R = 0.0025
M = 7800.0 * 4.0 / 3.0 * math.pi * R ** 3
I = 0.4 * M * R * R
G = 9.81
V_EL = 0.05  # m/s

EV_DRUM, EV_END, EV_ROTOR, EV_RECHECK = 0, 1, 2, 3


@njit
def _drum_time(r, v, g, rc, t_hi):
    """Ball inside the drum: gap rc^2 - y^2 - z^2 (logical-state rule), time from now or -1."""
    y0, z0, vy, vz = r[1], r[2], v[1], v[2]
    rho = math.hypot(y0, z0)
    c0 = (rc - rho) * (rc + rho)
    return quartic_first_root(-0.25 * g * g, g * vz, -(vy * vy + vz * vz - g * z0),
                              -2.0 * (y0 * vy + z0 * vz), c0, 0.0, t_hi, True)


@njit
def _run(r, v, w, n_events, g, drum_r, half_len, e_n, beta, e_wall, beta_wall, omega, hub_r, th0, hb, rr, rt, xlo, xhi,
         log):
    """Process n_events; log per event: time, kind, W, D, deepest gap of any part / R after it."""
    t = 0.0
    out = np.zeros(OUT_SIZE)
    resp = np.zeros(RESP_SIZE)
    n = np.zeros(3)
    rc = np.zeros(3)
    for ev in range(n_events):
        horizon = 0.5
        td = _drum_time(r, v, g, drum_r - R, horizon)
        t_ev = t + td if td >= 0.0 else t + horizon
        kind = EV_DRUM
        # end walls: axial motion is linear
        if v[0] > 0.0:
            te = (half_len - R - r[0]) / v[0]
        elif v[0] < 0.0:
            te = (-half_len + R - r[0]) / v[0]
        else:
            te = np.inf
        te = max(te, 0.0)
        if t + te < t_ev:
            t_ev = t + te
            kind = EV_END
        st = predict_rotor(r, v, t, t_ev, R, g, omega, hub_r, th0, hb, rr, rt, xlo, xhi, out)
        if st == STATUS_HIT:
            t_ev = out[OUT_T]
            kind = EV_ROTOR
        elif st == STATUS_RECHECK:
            t_ev = out[OUT_T]
            kind = EV_RECHECK
        elif st != 0:
            log[ev, 1] = -1.0
            return ev
        tau = t_ev - t
        r[0] += v[0] * tau
        r[1] += v[1] * tau
        r[2] += v[2] * tau - 0.5 * g * tau * tau
        v[2] -= g * tau
        t = t_ev
        om = 0.0
        if kind == EV_DRUM:
            rho = math.hypot(r[1], r[2])
            n[0], n[1], n[2] = 0.0, -r[1] / rho, -r[2] / rho
        elif kind == EV_END:
            n[0], n[1], n[2] = (-1.0 if r[0] > 0 else 1.0), 0.0, 0.0
        elif kind == EV_ROTOR:
            for j in range(3):
                n[j] = out[OUT_N + j]
            om = omega
        wk = 0.0
        dd = 0.0
        if kind != EV_RECHECK:
            for j in range(3):
                rc[j] = r[j] - R * n[j]
            # elastic below V_EL (as DynamO's ElasticV): keeps the drum's whispering-gallery
            # collapse (physics.md 4) finite; it is not the rotor's business
            gn = contact_velocity(v, w, R, n, rc, om)[0]
            e, b = (e_n, beta) if kind == EV_ROTOR else (e_wall, beta_wall)
            if -gn < V_EL:
                e = 1.0
            if respond_moving_wall(v, w, R, M, n, rc, om, e, b, resp) == 1:
                for j in range(3):
                    v[j] = resp[RESP_V + j]
                    w[j] = resp[RESP_W + j]
                wk = resp[RESP_WORK]
                dd = resp[RESP_D]
        # deepest gap of any part now
        gap = drum_r - R - math.hypot(r[1], r[2])
        gap = min(gap, half_len - R - abs(r[0]))
        gap = min(gap, math.hypot(r[1], r[2]) - hub_r - R)
        for k in range(th0.shape[0]):
            d, a, b, c, f = blade_signed_distance(r[0], r[1], r[2], th0[k] + omega * t, hb[k], rr[k],
                                                  rt[k], xlo[k], xhi[k])
            gap = min(gap, d - R)
        log[ev, 0] = t
        log[ev, 1] = kind
        log[ev, 2] = wk
        log[ev, 3] = dd
        log[ev, 4] = gap / R
    return n_events


def _energy(r, v, w):
    return 0.5 * M * v @ v + 0.5 * I * w @ w + M * G * r[2]


@pytest.mark.parametrize("case", [
    # elastic and smooth everywhere: the rotor only pumps energy in (D = 0)
    dict(rpm=1300.0, thickness_m=0.005, e_n=1.0, beta=-1.0, e_wall=1.0, beta_wall=-1.0, min_rotor=1000),
    # dissipative rough rotor contacts, thin fast blades; elastic smooth drum and end walls
    dict(rpm=3000.0, thickness_m=0.001, e_n=0.8, beta=0.3, e_wall=1.0, beta_wall=-1.0, min_rotor=20),
    dict(rpm=1300.0, thickness_m=0.005, e_n=0.8, beta=0.3, e_wall=1.0, beta_wall=-1.0, min_rotor=20),
])
def test_single_ball_ledger_closes_and_nothing_overlaps(case):
    """20,000 events of one ball in the reference drum (0.065 m radius, 0.15 m long)."""
    rot = rotor_from_dict({**REFERENCE_ROTOR, "rpm": case["rpm"], "thickness_m": case["thickness_m"]})
    n_events = 20000
    r = np.array([0.0123, 0.0, -0.045])
    v = np.array([0.3, 1.0, 0.0])
    w = np.zeros(3)
    e0 = _energy(r, v, w)
    log = np.zeros((n_events, 5))
    done = _run(r, v, w, n_events, G, 0.065, 0.075, case["e_n"], case["beta"], case["e_wall"],
                case["beta_wall"], rot.omega_radps, rot.hub_radius_m, rot.theta0_rad,
                rot.half_thickness_m, rot.root_radius_m, rot.tip_radius_m, rot.x_lo_m, rot.x_hi_m, log)
    assert done == n_events
    kinds = log[:, 1].astype(int)
    counts = np.bincount(kinds, minlength=4)
    assert counts[EV_ROTOR] >= case["min_rotor"]  # the rotor takes part
    assert counts[EV_RECHECK] <= 1e-3 * n_events
    # energy ledger: Delta(E_kin + E_rot + E_pot) = sum W - sum D, to 1e-9 of the energy turned over
    e1 = _energy(r, v, w)
    work, diss = log[:, 2].sum(), log[:, 3].sum()
    assert work > 0.0  # the driven rotor does work on the ball
    turnover = e0 + np.abs(log[:, 2]).sum() + diss
    assert abs((e1 - e0) - (work - diss)) <= 1e-9 * turnover
    assert (log[:, 3] >= 0).all()
    # no overlap with any part beyond 1e-9 R, ever
    assert log[:, 4].min() >= -1e-9
    # time advances: no stall, events are not piling up at one instant
    t = log[:, 0]
    assert np.all(np.diff(t) >= 0) and t[-1] > 1.0
