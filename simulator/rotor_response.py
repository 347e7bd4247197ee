"""Collision response of a ball against a driven, moving rotor surface (physics.md 0, 1.1-1.3).

Contract
--------
The rotor is driven (infinite inertia, prescribed rotation ``Omega`` about +x), so a ball-rotor contact
is a ball-wall contact with the wall's surface velocity ``u_w = Omega x r_c`` at the contact point
``r_c``. With the contact normal ``n`` (unit, from the rotor towards the ball centre) the contact
velocity is ``g = v + R n x omega - u_w``, ``g_n = g . n`` (< 0 approaching), ``g_t = g - g_n n``.
The impulse on the ball is ``J = -m (1 + e_n) g_n n - m_t (1 + beta) g_t`` with ``m_t = m q / (1 + q)``
(``q = 2/5``: ``m_t = 2 m / 7``); ``beta = -e_t`` in the paper's convention. Then
``v' = v + J / m``, ``omega' = omega - (R / I) n x J``, the dissipated energy is
``D = m (1 - e_n^2) g_n^2 / 2 + m_t (1 - beta^2) |g_t|^2 / 2`` and the rotor's work on the ball
``W = J . u_w``, so that ``Delta E_ball = W - D`` (translation plus spin). The torque impulse on the
rotor about +x is ``-(r_c x J) . x_hat``; ``Omega`` times it equals ``-W``.

Evaluate ``e_n`` (and ``beta``) from :func:`contact_velocity` first when they depend on the impact
speed, then call :func:`respond_moving_wall`. The kernel writes into ``out`` (``RESP_SIZE`` float64).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

Q_SOLID = 0.4  # I = q m R^2 for a solid sphere

RESP_V = 0  # 3 entries: new velocity (m/s)
RESP_W = 3  # 3 entries: new angular velocity (rad/s)
RESP_J = 6  # 3 entries: impulse on the ball (N s)
RESP_D = 9  # dissipated energy D (J)
RESP_WORK = 10  # rotor work on the ball W = J . u_w (J)
RESP_TORQUE = 11  # torque impulse on the rotor about +x (N m s)
RESP_GN = 12  # normal contact velocity before the impact (m/s), < 0
RESP_GT = 13  # |g_t| before the impact (m/s)
RESP_SIZE = 14

GT_EPS = 1e-12  # below this |g_t| (m/s) no tangential impulse (physics.md 1.2)


@njit(cache=True)
def surface_velocity(omega_rotor, rc):
    """Velocity (m/s) of the rotor surface at point ``rc`` (m): Omega x_hat x rc, as 3 floats."""
    return 0.0, -omega_rotor * rc[2], omega_rotor * rc[1]


@njit(cache=True)
def contact_velocity(v, w, radius, n, rc, omega_rotor):
    """Normal and tangential contact velocity of a ball against the turning rotor.

    Parameters
    ----------
    v, w : ndarray, (3,)
        Ball velocity (m/s) and angular velocity (rad/s).
    radius : float
        Ball radius (m).
    n : ndarray, (3,)
        Unit normal from the rotor towards the ball centre.
    rc : ndarray, (3,)
        Contact point (m).
    omega_rotor : float
        Rotor speed about +x (rad/s).

    Returns
    -------
    g_n : float
        Normal contact velocity (m/s), negative when approaching.
    gtx, gty, gtz : float
        Tangential contact velocity (m/s).
    """
    ux, uy, uz = surface_velocity(omega_rotor, rc)
    # R n x omega
    sx = radius * (n[1] * w[2] - n[2] * w[1])
    sy = radius * (n[2] * w[0] - n[0] * w[2])
    sz = radius * (n[0] * w[1] - n[1] * w[0])
    gx = v[0] + sx - ux
    gy = v[1] + sy - uy
    gz = v[2] + sz - uz
    gn = gx * n[0] + gy * n[1] + gz * n[2]
    return gn, gx - gn * n[0], gy - gn * n[1], gz - gn * n[2]


@njit(cache=True)
def beta_from_friction(g_n, g_t_norm, e_n, mu, beta0):
    """Tangential restitution beta of the Walton model (physics.md 1.2) for a solid sphere on a wall.

    Sticking if ``(1 + beta0) |g_t| <= mu (1 + e_n) (1 + 1/q) |g_n|`` (beta = beta0), otherwise sliding
    with ``|J_t| = mu |J_n|``.
    """
    if g_t_norm < GT_EPS:
        return beta0
    slide = -1.0 + mu * (1.0 + e_n) * (1.0 + 1.0 / Q_SOLID) * abs(g_n) / g_t_norm
    return min(beta0, slide)


@njit(cache=True)
def respond_moving_wall(v, w, radius, mass, n, rc, omega_rotor, e_n, beta, out):
    """Impulse response of a solid sphere against the driven rotor surface.

    Parameters
    ----------
    v, w : ndarray, (3,)
        Ball velocity (m/s) and angular velocity (rad/s) at the contact.
    radius, mass : float
        Ball radius (m) and mass (kg).
    n : ndarray, (3,)
        Unit normal from the rotor towards the ball centre.
    rc : ndarray, (3,)
        Contact point (m).
    omega_rotor : float
        Rotor speed about +x (rad/s).
    e_n : float
        Normal restitution, in [0, 1].
    beta : float
        Tangential restitution, in [-1, 1] (-1 smooth, +1 perfectly rough; beta = -e_t).
    out : ndarray, (RESP_SIZE,)
        New v, omega, impulse J, D, W, rotor torque impulse, g_n and |g_t| (see ``RESP_*``).

    Returns
    -------
    int
        1 if the impulse was applied, 0 if the ball is not approaching (g_n >= 0; ``out`` then holds
        the unchanged state and zero impulse).
    """
    gn, gtx, gty, gtz = contact_velocity(v, w, radius, n, rc, omega_rotor)
    gt = math.sqrt(gtx * gtx + gty * gty + gtz * gtz)
    out[RESP_GN] = gn
    out[RESP_GT] = gt
    if gn >= 0.0:
        for i in range(3):
            out[RESP_V + i] = v[i]
            out[RESP_W + i] = w[i]
            out[RESP_J + i] = 0.0
        out[RESP_D] = 0.0
        out[RESP_WORK] = 0.0
        out[RESP_TORQUE] = 0.0
        return 0
    m_t = mass * Q_SOLID / (1.0 + Q_SOLID)
    if gt < GT_EPS:
        kt = 0.0
    else:
        kt = m_t * (1.0 + beta)
    kn = -mass * (1.0 + e_n) * gn
    jx = kn * n[0] - kt * gtx
    jy = kn * n[1] - kt * gty
    jz = kn * n[2] - kt * gtz
    inertia = Q_SOLID * mass * radius * radius
    f = radius / inertia
    # omega' = omega - (R / I) n x J
    cx = n[1] * jz - n[2] * jy
    cy = n[2] * jx - n[0] * jz
    cz = n[0] * jy - n[1] * jx
    out[RESP_V] = v[0] + jx / mass
    out[RESP_V + 1] = v[1] + jy / mass
    out[RESP_V + 2] = v[2] + jz / mass
    out[RESP_W] = w[0] - f * cx
    out[RESP_W + 1] = w[1] - f * cy
    out[RESP_W + 2] = w[2] - f * cz
    out[RESP_J] = jx
    out[RESP_J + 1] = jy
    out[RESP_J + 2] = jz
    if gt < GT_EPS:
        dt = 0.0
    else:
        dt = 0.5 * m_t * (1.0 - beta * beta) * gt * gt
    out[RESP_D] = 0.5 * mass * (1.0 - e_n * e_n) * gn * gn + dt
    ux, uy, uz = surface_velocity(omega_rotor, rc)
    out[RESP_WORK] = jx * ux + jy * uy + jz * uz
    # torque impulse of -J applied at rc, about +x: -(rc x J)_x
    out[RESP_TORQUE] = -(rc[1] * jz - rc[2] * jy)
    return 1


def respond(v, w, radius, mass, n, rc, omega_rotor, e_n, beta):
    """Python wrapper of :func:`respond_moving_wall`; returns ``(applied, out)``."""
    out = np.zeros(RESP_SIZE)
    f64 = lambda a: np.asarray(a, dtype=np.float64)  # noqa: E731
    ok = respond_moving_wall(f64(v), f64(w), float(radius), float(mass), f64(n), f64(rc),
                             float(omega_rotor), float(e_n), float(beta), out)
    return bool(ok), out
