"""Exact motion of a ball dropped onto a flat plate: flights, impacts, rest.

Physical frame (metres, seconds): ``X`` along the plate, ``Y`` up (normal to
the plate), the plate surface at ``Y = 0``, gravity ``(0, -g)``. The spin
``omega`` (rad/s) is about the axis out of the image plane (``Z = X x Y``,
counter-clockwise positive). The ball touches the plate when its centre is at
``Y = R``.

Between impacts the ball flies on an exact parabola; impact times are roots of
a quadratic, so the whole sequence is analytic. At an impact (physics.md 1.1,
wall form with ``n = (0, 1)``, ``beta = -e_t``):

* normal: ``v_out = e_n(v_in) * v_in`` (speeds positive);
* contact-point slip ``g_t = vx + R * omega``;
  ``vx' = vx - 2/7 (1 + beta) g_t``, ``omega' = omega - 5/7 (1 + beta) g_t / R``,
  which gives ``g_t' = -beta g_t``; ``e_t = None`` means frictionless (no change).

Rest: the ball is declared at rest at the impact whose rebound speed is below
``v_rest = max(rest_speed_mps, g / (2 fps))`` (the second term: the next flight
would be shorter than one frame interval). From then on it stays where it is,
in contact with the plate, with no motion at all (an idealisation: rolling and
the remaining Zeno bounces are not modelled).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .laws import Law


@dataclass(frozen=True)
class DropPath:
    """Piecewise-parabolic trajectory of the ball centre in the physical frame.

    Segment ``k`` starts at ``t0[k]`` (s) at ``(x0[k], y0[k])`` (m) with velocity
    ``(vx[k], vy[k])`` (m/s) and spin ``omega[k]`` (rad/s) under gravity
    ``gk[k]`` (m/s^2; 0 for the resting segment). All arrays have shape (K,).
    """

    t0: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    omega: np.ndarray
    gk: np.ndarray
    impacts: list
    rest_time_s: float | None

    def state(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Return centre positions ``(X, Y)`` in m at times ``t`` (s, any shape)."""
        t = np.asarray(t, dtype=float)
        k = np.clip(np.searchsorted(self.t0, t, side="right") - 1, 0, len(self.t0) - 1)
        dt = np.maximum(t - self.t0[k], 0.0)
        x = self.x0[k] + self.vx[k] * dt
        y = self.y0[k] + self.vy[k] * dt - 0.5 * self.gk[k] * dt * dt
        return x, y

    def velocity(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Return centre velocities ``(vX, vY)`` in m/s at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        k = np.clip(np.searchsorted(self.t0, t, side="right") - 1, 0, len(self.t0) - 1)
        dt = np.maximum(t - self.t0[k], 0.0)
        return self.vx[k] + 0.0 * dt, self.vy[k] - self.gk[k] * dt


def drop_path(*, radius_m: float, x0_m: float, drop_height_m: float, vx_mps: float,
              omega0_radps: float, g_mps2: float, law: Law, e_t: float | None,
              t_end_s: float, v_rest_mps: float, max_impacts: int = 10000) -> DropPath:
    """Compute the bounce sequence of a ball released at rest vertically at ``t = 0``.

    Parameters
    ----------
    radius_m : float
        Ball radius R (m).
    x0_m : float
        Release position along the plate (m).
    drop_height_m : float
        Height of the ball's lowest point above the plate at release (m); the
        centre starts at ``Y = R + drop_height_m``.
    vx_mps, omega0_radps : float
        Horizontal launch speed (m/s) and initial spin (rad/s).
    g_mps2 : float
        Gravitational acceleration (m/s^2, > 0).
    law : Law
        Normal restitution ``e_n(v_in)``.
    e_t : float or None
        Tangential restitution (paper convention, ``beta = -e_t``); None: frictionless.
    t_end_s : float
        Stop computing impacts after this time (s).
    v_rest_mps : float
        Rebound speeds below this (m/s) put the ball at rest.

    Returns
    -------
    DropPath
        The trajectory, with ``impacts`` (list of dicts; normal speeds positive,
        tangential values signed along +X) and ``rest_time_s`` (None if the
        ball still bounces at ``t_end_s``).
    """
    R, g = float(radius_m), float(g_mps2)
    beta = None if e_t is None else -float(e_t)
    t0, x0, y0 = [0.0], [float(x0_m)], [R + float(drop_height_m)]
    vx, vy, om, gk = [float(vx_mps)], [0.0], [float(omega0_radps)], [g]
    impacts, rest = [], None
    t, x, y, u, w, s = 0.0, x0[0], y0[0], vx[0], 0.0, om[0]
    while len(impacts) < max_impacts:
        h = y - R
        disc = w * w + 2.0 * g * h
        v_in = math.sqrt(max(disc, 0.0))
        tau = (w + v_in) / g  # positive root of h + w tau - g tau^2 / 2 = 0
        t_imp = t + tau
        if t_imp > t_end_s:
            break
        x_imp = x + u * tau
        e = law(v_in)
        v_out = e * v_in
        gt_in = u + R * s
        if beta is None:
            u_out, s_out = u, s
        else:
            u_out = u - (2.0 / 7.0) * (1.0 + beta) * gt_in
            s_out = s - (5.0 / 7.0) * (1.0 + beta) * gt_in / R
        at_rest = v_out < v_rest_mps
        impacts.append({
            "t_impact_s": t_imp, "v_in_mps": v_in, "v_out_mps": 0.0 if at_rest else v_out,
            "e_n": e, "vt_in_mps": u, "vt_out_mps": 0.0 if at_rest else u_out,
            "gt_in_mps": gt_in, "gt_out_mps": 0.0 if at_rest else u_out + R * s_out,
            "omega_in_radps": s, "omega_out_radps": 0.0 if at_rest else s_out,
            "X_m": x_imp, "rest": bool(at_rest),
        })
        if at_rest:
            rest = t_imp
            t0.append(t_imp); x0.append(x_imp); y0.append(R)
            vx.append(0.0); vy.append(0.0); om.append(0.0); gk.append(0.0)
            break
        t, x, y, u, w, s = t_imp, x_imp, R, u_out, v_out, s_out
        t0.append(t); x0.append(x); y0.append(y)
        vx.append(u); vy.append(w); om.append(s); gk.append(g)
    arr = lambda a: np.asarray(a, dtype=float)  # noqa: E731
    return DropPath(arr(t0), arr(x0), arr(y0), arr(vx), arr(vy), arr(om), arr(gk), impacts, rest)
