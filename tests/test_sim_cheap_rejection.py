"""The cheap rejections of the mill's quartic contact times change no answer.

``drum_time`` and ``sphere_static_time`` skip the root search for a ball that cannot reach the drum (or
the fixed sphere) before its horizon; the answer must be exactly that of the full search (the derivative
cascade of ``first_contact_poly4`` on the same coefficients and cap), over states crowded next to the
wall (or the sphere), where the rejection decides.
"""

import numpy as np

from simulator.predict import drum_time, first_contact_poly4, sphere_static_time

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


def _static_full(dx, dy, dz, vx, vy, vz, g, sigma2, t_hi):
    """sphere_static_time without its concave-bound rejection: the fall cap, then the full quartic search."""
    disc = vz * vz + 2.0 * g * (dz + np.sqrt(sigma2))
    if disc < 0.0:
        return np.inf
    t_fall = 1.01 * (vz + np.sqrt(disc)) / g
    if t_fall <= 0.0:
        return np.inf
    t_hi = min(t_hi, t_fall)
    az = -g
    return first_contact_poly4(dx * dx + dy * dy + dz * dz - sigma2, 2.0 * (dx * vx + dy * vy + dz * vz),
                               vx * vx + vy * vy + vz * vz + dz * az, vz * az, 0.25 * az * az, t_hi)


def test_sphere_static_time_rejection_keeps_every_answer(rng):
    # a moving ball next to a fixed one, from touching to a diameter apart, slow (a bed) to fast
    n = 20_000
    sigma = 0.005
    gap = sigma * 10.0 ** rng.uniform(-12, 0, n)
    u = rng.normal(size=(n, 3))
    d = u / np.linalg.norm(u, axis=1)[:, None] * (sigma + gap)[:, None]
    w = rng.normal(size=(n, 3))
    v = w / np.linalg.norm(w, axis=1)[:, None] * (10.0 ** rng.uniform(-4, 0.5, n))[:, None]
    hor = 10.0 ** rng.uniform(-6, 0, n)
    hits = 0
    for k in range(n):
        args = (d[k, 0], d[k, 1], d[k, 2], v[k, 0], v[k, 1], v[k, 2], G, sigma * sigma, hor[k])
        got = sphere_static_time(*args)
        ref = _static_full(*args)
        assert got == ref, (k, args, got, ref)
        hits += np.isfinite(ref)
    assert 0.1 * n < hits < 0.9 * n
