"""Collision responses: impulses for ball-ball and ball-wall contacts (physics.md 1).

Contract: a response receives the contact normal ``n`` (unit, from partner to
ball 1, i.e. towards ball 1's centre), the restitution ``e_n`` already
evaluated, the tangential law and its parameters, and updates velocities (and
spins, if kept) in place. It returns the normal approach speed ``|g_n|``, the
tangential contact speed ``|g_t|``, the energy dissipated ``D`` (J) and, for
walls, the work ``W = J . u_w`` of a moving surface (J).

Tangential laws (``kinds.Tangential``):

* ``SMOOTH``: no tangential impulse, spins untouched (none are kept).
* ``CONSTANT``: ``g_t' = -beta g_t`` with the consistent impulse form (1.1);
  the parameter is ``beta = -e_t``.
* ``FRICTION``: Walton's three-parameter law (1.2), parameters ``mu``, ``beta0``.
* ``PAPER``: the founding paper's printed equations (1.4), verbatim: with
  ``n = (r1 - r2)/|r1 - r2|`` and ``g_t = (v1 - v2)_t + R n x (w1 + w2)``,
  ``v1,2' = v1,2 -/+ [(1 + e_n) g_n n + (1 - e_t) g_t] / 2`` and
  ``w1,2' = w1,2 + (1 - e_t) n x g_t / (2R)``; against a wall (an
  extrapolation, the paper gives none) ``v' = v - [(1 + e_n) g_n n + (1 - e_t) g_t]``
  and ``w' = w + (1 - e_t) n x g_t / R``. It can create energy; ``D`` is then
  negative and the engine counts such events.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from simulator.kinds import T_CONSTANT, T_FRICTION, T_PAPER, T_SMOOTH


@njit(cache=True)
def normal_rebound(gn, e_n, v_scale):
    """Normal contact velocity after the impact, ``-e_n g_n``, at least a round-off floor.

    An approach speed below the velocity resolution (a pair that touches while
    hardly moving towards each other) would otherwise leave the velocities
    unchanged and the same contact would be found again at the same time. The
    floor ``1e-14 v_scale`` (v_scale = sum of the speeds involved, m/s) makes
    every contact end receding; the energy it adds is within round-off and is
    booked in D like any other change.
    """
    out = -e_n * gn
    floor = 1e-14 * v_scale + 1e-300
    return out if out > floor else floor


@njit(cache=True)
def tangential_beta(tmode, tprm, gn_abs, gt_abs, e_n, q):
    """beta of the consistent laws (CONSTANT, FRICTION) for one contact.

    Parameters
    ----------
    tmode : int
        ``kinds.Tangential`` value.
    tprm : ndarray, shape (3,)
        CONSTANT: [beta, -, -]; FRICTION: [mu, beta0, -].
    gn_abs, gt_abs : float
        Normal approach speed and tangential contact speed, m/s.
    e_n : float
        Normal restitution of this contact.
    q : float
        Moment of inertia factor (2/5 for solid spheres).

    Returns
    -------
    float
        beta in [-1, 1].
    """
    if tmode == T_CONSTANT:
        return tprm[0]
    if tmode == T_FRICTION:
        mu = tprm[0]
        beta0 = tprm[1]
        if gt_abs < 1e-12:
            return -1.0
        b = -1.0 + mu * (1.0 + e_n) * (1.0 + 1.0 / q) * gn_abs / gt_abs
        return min(beta0, b)
    return -1.0


@njit(cache=True)
def ball_ball(vel, spin, i, j, nx, ny, nz, e_n, tmode, tprm, m, radius, q):
    """Collide balls ``i`` and ``j`` (equal solid spheres), normal ``n`` from j to i.

    Parameters
    ----------
    vel : ndarray, shape (N, 3)
        Velocities, m/s (updated in place).
    spin : ndarray, shape (N, 3) or (0, 3)
        Angular velocities, rad/s (updated in place when kept).
    i, j : int
        Ball indices.
    nx, ny, nz : float
        Unit normal (r_i - r_j)/|r_i - r_j|.
    e_n : float
        Normal restitution for this impact.
    tmode : int
        Tangential law; SMOOTH if no spins are kept.
    tprm : ndarray, shape (3,)
        Parameters of the tangential law.
    m, radius, q : float
        Ball mass (kg), radius (m), inertia factor.

    Returns
    -------
    gn_abs, gt_abs, D, jn : float
        Normal approach speed (m/s), tangential contact speed (m/s),
        dissipated energy (J), normal impulse magnitude on ball i (N s).
    """
    gx = vel[i, 0] - vel[j, 0]
    gy = vel[i, 1] - vel[j, 1]
    gz = vel[i, 2] - vel[j, 2]
    gn = gx * nx + gy * ny + gz * nz
    m_eff = 0.5 * m
    vs = abs(vel[i, 0]) + abs(vel[i, 1]) + abs(vel[i, 2]) + abs(vel[j, 0]) + abs(vel[j, 1]) + abs(vel[j, 2])
    if tmode == T_SMOOTH:
        gn1 = normal_rebound(gn, e_n, vs)
        jn = -m_eff * (gn - gn1)
        dv = jn / m
        vel[i, 0] += dv * nx
        vel[i, 1] += dv * ny
        vel[i, 2] += dv * nz
        vel[j, 0] -= dv * nx
        vel[j, 1] -= dv * ny
        vel[j, 2] -= dv * nz
        return -gn, 0.0, 0.5 * m_eff * (gn * gn - gn1 * gn1), jn
    # contact velocity with spin: g = v1 - v2 + n x (R w1 + R w2)
    sx = radius * (spin[i, 0] + spin[j, 0])
    sy = radius * (spin[i, 1] + spin[j, 1])
    sz = radius * (spin[i, 2] + spin[j, 2])
    gx += ny * sz - nz * sy
    gy += nz * sx - nx * sz
    gz += nx * sy - ny * sx
    gn = gx * nx + gy * ny + gz * nz
    tx = gx - gn * nx
    ty = gy - gn * ny
    tz = gz - gn * nz
    gt = np.sqrt(tx * tx + ty * ty + tz * tz)
    gn1 = normal_rebound(gn, e_n, vs + gt)
    if tmode == T_PAPER:
        e_t = tprm[0]
        e0 = 0.5 * m * (
            vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2 + vel[j, 0] ** 2 + vel[j, 1] ** 2 + vel[j, 2] ** 2
        ) + 0.5 * q * m * radius * radius * (
            spin[i, 0] ** 2 + spin[i, 1] ** 2 + spin[i, 2] ** 2 + spin[j, 0] ** 2 + spin[j, 1] ** 2 + spin[j, 2] ** 2
        )
        kx = 0.5 * ((gn - gn1) * nx + (1.0 - e_t) * tx)
        ky = 0.5 * ((gn - gn1) * ny + (1.0 - e_t) * ty)
        kz = 0.5 * ((gn - gn1) * nz + (1.0 - e_t) * tz)
        vel[i, 0] -= kx
        vel[i, 1] -= ky
        vel[i, 2] -= kz
        vel[j, 0] += kx
        vel[j, 1] += ky
        vel[j, 2] += kz
        f = (1.0 - e_t) / (2.0 * radius)
        wx = f * (ny * tz - nz * ty)
        wy = f * (nz * tx - nx * tz)
        wz = f * (nx * ty - ny * tx)
        spin[i, 0] += wx
        spin[i, 1] += wy
        spin[i, 2] += wz
        spin[j, 0] += wx
        spin[j, 1] += wy
        spin[j, 2] += wz
        e1 = 0.5 * m * (
            vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2 + vel[j, 0] ** 2 + vel[j, 1] ** 2 + vel[j, 2] ** 2
        ) + 0.5 * q * m * radius * radius * (
            spin[i, 0] ** 2 + spin[i, 1] ** 2 + spin[i, 2] ** 2 + spin[j, 0] ** 2 + spin[j, 1] ** 2 + spin[j, 2] ** 2
        )
        return -gn, gt, e0 - e1, -m_eff * (gn - gn1)
    beta = tangential_beta(tmode, tprm, -gn, gt, e_n, q)
    m_t = m_eff * q / (1.0 + q)
    jn = -m_eff * (gn - gn1)
    ct = -m_t * (1.0 + beta)
    jx = jn * nx + ct * tx
    jy = jn * ny + ct * ty
    jz = jn * nz + ct * tz
    vel[i, 0] += jx / m
    vel[i, 1] += jy / m
    vel[i, 2] += jz / m
    vel[j, 0] -= jx / m
    vel[j, 1] -= jy / m
    vel[j, 2] -= jz / m
    # w_i' = w_i - (R / I) n x J for both balls
    f = -1.0 / (q * m * radius)
    wx = f * (ny * jz - nz * jy)
    wy = f * (nz * jx - nx * jz)
    wz = f * (nx * jy - ny * jx)
    spin[i, 0] += wx
    spin[i, 1] += wy
    spin[i, 2] += wz
    spin[j, 0] += wx
    spin[j, 1] += wy
    spin[j, 2] += wz
    d = 0.5 * m_eff * (gn * gn - gn1 * gn1) + 0.5 * m_t * (1.0 - beta * beta) * gt * gt
    return -gn, gt, d, jn


@njit(cache=True)
def ball_wall(vel, spin, i, nx, ny, nz, ux, uy, uz, e_n, tmode, tprm, m, radius, q):
    """Collide ball ``i`` with a wall of infinite mass (surface velocity ``u_w``).

    Parameters
    ----------
    vel, spin : ndarray
        As in :func:`ball_ball`.
    i : int
        Ball index.
    nx, ny, nz : float
        Unit wall normal at the contact, pointing to the ball centre.
    ux, uy, uz : float
        Surface velocity of the wall at the contact point, m/s (0 for static walls).
    e_n, tmode, tprm, m, radius, q
        As in :func:`ball_ball`.

    Returns
    -------
    gn_abs, gt_abs, D, W : float
        Normal approach speed (m/s), tangential contact speed (m/s),
        dissipated energy (J), work done by the wall (J).
    """
    gx = vel[i, 0] - ux
    gy = vel[i, 1] - uy
    gz = vel[i, 2] - uz
    vs = abs(gx) + abs(gy) + abs(gz)
    if tmode == T_SMOOTH:
        gn = gx * nx + gy * ny + gz * nz
        gn1 = normal_rebound(gn, e_n, vs)
        jn = -m * (gn - gn1)
        vel[i, 0] += jn / m * nx
        vel[i, 1] += jn / m * ny
        vel[i, 2] += jn / m * nz
        w = jn * (nx * ux + ny * uy + nz * uz)
        return -gn, 0.0, 0.5 * m * (gn * gn - gn1 * gn1), w
    sx = radius * spin[i, 0]
    sy = radius * spin[i, 1]
    sz = radius * spin[i, 2]
    gx += ny * sz - nz * sy
    gy += nz * sx - nx * sz
    gz += nx * sy - ny * sx
    gn = gx * nx + gy * ny + gz * nz
    tx = gx - gn * nx
    ty = gy - gn * ny
    tz = gz - gn * nz
    gt = np.sqrt(tx * tx + ty * ty + tz * tz)
    gn1 = normal_rebound(gn, e_n, vs + gt)
    if tmode == T_PAPER:
        e_t = tprm[0]
        e0 = 0.5 * m * (vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2) + 0.5 * q * m * radius * radius * (
            spin[i, 0] ** 2 + spin[i, 1] ** 2 + spin[i, 2] ** 2
        )
        jx = -m * ((gn - gn1) * nx + (1.0 - e_t) * tx)
        jy = -m * ((gn - gn1) * ny + (1.0 - e_t) * ty)
        jz = -m * ((gn - gn1) * nz + (1.0 - e_t) * tz)
        vel[i, 0] += jx / m
        vel[i, 1] += jy / m
        vel[i, 2] += jz / m
        f = (1.0 - e_t) / radius
        spin[i, 0] += f * (ny * tz - nz * ty)
        spin[i, 1] += f * (nz * tx - nx * tz)
        spin[i, 2] += f * (nx * ty - ny * tx)
        e1 = 0.5 * m * (vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2) + 0.5 * q * m * radius * radius * (
            spin[i, 0] ** 2 + spin[i, 1] ** 2 + spin[i, 2] ** 2
        )
        w = jx * ux + jy * uy + jz * uz
        return -gn, gt, e0 - e1 + w, w
    beta = tangential_beta(tmode, tprm, -gn, gt, e_n, q)
    m_t = m * q / (1.0 + q)
    jn = -m * (gn - gn1)
    ct = -m_t * (1.0 + beta)
    jx = jn * nx + ct * tx
    jy = jn * ny + ct * ty
    jz = jn * nz + ct * tz
    vel[i, 0] += jx / m
    vel[i, 1] += jy / m
    vel[i, 2] += jz / m
    f = -1.0 / (q * m * radius)
    spin[i, 0] += f * (ny * jz - nz * jy)
    spin[i, 1] += f * (nz * jx - nx * jz)
    spin[i, 2] += f * (nx * jy - ny * jx)
    d = 0.5 * m * (gn * gn - gn1 * gn1) + 0.5 * m_t * (1.0 - beta * beta) * gt * gt
    w = jx * ux + jy * uy + jz * uz
    return -gn, gt, d, w
