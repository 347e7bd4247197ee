"""The cheap rejections of the mill's quartic contact times change no answer.

``drum_time`` skips the root search for a ball that cannot reach the drum before its horizon; the
answer must be exactly that of the full search (the derivative cascade of ``first_contact_poly4`` on
the same coefficients and cap), over states crowded next to the wall, where the rejection decides.
"""

import numpy as np

from simulator.predict import drum_time, first_contact_poly4

RC = 0.0625  # room for a ball centre in the reference drum, m
G = 9.81


def _drum_full(y0, z0, vy, vz, g, rc, t_hi):
    """drum_time without any rejection: the quartic gap and the fall-through cap, searched in full."""
    c0 = rc * rc - y0 * y0 - z0 * z0
    c1 = -2.0 * (y0 * vy + z0 * vz)
    c2 = -(vy * vy + vz * vz - g * z0)
    c3 = g * vz
    c4 = -0.25 * g * g
    t_max = 1.01 * (abs(vz) + np.sqrt(vz * vz + 4.0 * g * rc)) / g
    return first_contact_poly4(c0, c1, c2, c3, c4, min(t_hi, t_max))


def test_drum_time_rejection_keeps_every_answer(rng):
    n = 20_000
    gap = RC * 10.0 ** rng.uniform(-12, -1, n)  # from touching to a tenth of the radius
    ang = rng.uniform(0, 2 * np.pi, n)
    rho = RC - gap
    speed = 10.0 ** rng.uniform(-4, 1, n)
    dirn = rng.uniform(0, 2 * np.pi, n)
    hor = 10.0 ** rng.uniform(-6, -1, n)
    hits = 0
    for k in range(n):
        y0, z0 = rho[k] * np.cos(ang[k]), rho[k] * np.sin(ang[k])
        vy, vz = speed[k] * np.cos(dirn[k]), speed[k] * np.sin(dirn[k])
        got = drum_time(y0, z0, vy, vz, G, RC, hor[k])
        ref = _drum_full(y0, z0, vy, vz, G, RC, hor[k])
        assert got == ref, (k, y0, z0, vy, vz, hor[k], got, ref)
        hits += np.isfinite(ref)
    # both outcomes are well represented, so the rejection was exercised against real contacts
    assert 0.1 * n < hits < 0.9 * n
