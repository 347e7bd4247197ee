"""Rotor geometry: a hub (cylinder on the drum axis) and flat blades that turn about +x.

Contract
--------
A rotor is a :class:`Rotor` of flat float64 arrays (one entry per blade) plus scalars. Blade ``k`` is a
box in the frame that turns with it (physics.md 3.5). With the blade angle
``theta_k(t) = theta0_k + Theta(t)`` (:func:`rotor_angle`: ``omega * t`` at constant speed; with a
start-up ramp ``omega0 t + alpha t**2 / 2`` up to the ramp's end, linear after) and the unit
vectors ``s_hat = (cos theta, sin theta)`` (radial, along the blade) and
``w_hat = (-sin theta, cos theta)`` (blade normal) in the y-z plane, a lab point ``(x, y, z)`` has
blade coordinates ``x``, ``s = (y, z) . s_hat``, ``w = (y, z) . w_hat`` and the blade is
``x_lo <= x <= x_hi``, ``s_root <= s <= r_tip``, ``|w| <= h_b``.

The root end ``s_root = sqrt(r_hub**2 - h_b**2)`` lies inside the hub, so the blade meets the hub in a
concave junction: a ball can touch the root face or its edges only while it touches the hub as well,
and the hub event covers it.

Distances are exact signed distances to the box (negative inside). The closest feature is coded by the
side on which the point lies along each blade axis (-1 below, 0 within, +1 above), see
:func:`feature_code` and :class:`FeatureKind`.

Everything in SI: metres, seconds, radians, rad/s.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Any, Mapping, NamedTuple

import numpy as np
from numba import njit

# Feature codes: 9*(ix+1) + 3*(is+1) + (iw+1), ix/is/iw in {-1, 0, 1}.
FEATURE_INSIDE = 13  # (0, 0, 0): the point is inside the box
FEATURE_HUB = 27  # not a blade feature: the hub cylinder


class FeatureKind(IntEnum):
    """What part of a blade (or the hub) a contact is on."""

    FACE = 0  # one of the two broad faces, w = +-h_b
    TIP_FACE = 1  # s = r_tip
    END_FACE = 2  # x = x_lo or x_hi
    TIP_EDGE = 3  # tip face meets a broad face (runs along x)
    END_EDGE = 4  # end face meets a broad face (runs along s)
    END_TIP_EDGE = 5  # end face meets the tip face (runs along w)
    TIP_CORNER = 6  # end face, tip face and broad face meet
    ROOT = 7  # anything on the root end s = s_root (buried in the hub; no event of its own)
    HUB = 8  # the hub cylinder
    INSIDE = 9  # point inside the blade (an overlap, never a valid contact)


@njit(cache=True)
def feature_code(ix, i_s, iw):
    """Feature code of the box region given the side along x, s and w (-1, 0 or +1 each)."""
    return 9 * (ix + 1) + 3 * (i_s + 1) + (iw + 1)


def feature_sides(code: int) -> tuple[int, int, int]:
    """Inverse of :func:`feature_code`: ``(ix, is, iw)``, each -1, 0 or +1."""
    code = int(code)
    return code // 9 - 1, (code // 3) % 3 - 1, code % 3 - 1


def feature_kind(code: int) -> FeatureKind:
    """Classify a feature code (see module docstring)."""
    code = int(code)
    if code == FEATURE_HUB:
        return FeatureKind.HUB
    if code == FEATURE_INSIDE:
        return FeatureKind.INSIDE
    ix, i_s, iw = feature_sides(code)
    if i_s == -1:
        return FeatureKind.ROOT
    n = (ix != 0) + (i_s != 0) + (iw != 0)
    if n == 3:
        return FeatureKind.TIP_CORNER
    if n == 1:
        if iw != 0:
            return FeatureKind.FACE
        return FeatureKind.TIP_FACE if i_s != 0 else FeatureKind.END_FACE
    if ix == 0:
        return FeatureKind.TIP_EDGE
    return FeatureKind.END_EDGE if i_s == 0 else FeatureKind.END_TIP_EDGE


@njit(cache=True)
def blade_root_s(half_thickness, root_radius):
    """Radial coordinate of the blade's root end, inside the hub (m)."""
    return math.sqrt(max(root_radius * root_radius - half_thickness * half_thickness, 0.0))


@njit(cache=True)
def _axis_side(q, lo, hi):
    """Offset of ``q`` from the interval [lo, hi] and the side (-1, 0, +1)."""
    if q < lo:
        return q - lo, -1
    if q > hi:
        return q - hi, 1
    return 0.0, 0


@njit(cache=True)
def box_signed_distance(x, s, w, x_lo, x_hi, s_lo, s_hi, hw):
    """Exact signed distance from a point to the blade box, in blade coordinates.

    Parameters
    ----------
    x, s, w : float
        Point in blade coordinates (m).
    x_lo, x_hi, s_lo, s_hi : float
        Box extent along x and s (m).
    hw : float
        Half thickness (m); the box is ``|w| <= hw``.

    Returns
    -------
    d : float
        Signed distance (m), negative inside.
    nx, ns, nw : float
        Unit normal of the box at the closest point, pointing towards the point (outside), or the
        outward normal of the nearest face (inside).
    feature : int
        Feature code of the closest point (``FEATURE_INSIDE`` for a point inside).
    """
    dx, ix = _axis_side(x, x_lo, x_hi)
    ds, i_s = _axis_side(s, s_lo, s_hi)
    dw, iw = _axis_side(w, -hw, hw)
    if ix != 0 or i_s != 0 or iw != 0:
        d = math.sqrt(dx * dx + ds * ds + dw * dw)
        return d, dx / d, ds / d, dw / d, feature_code(ix, i_s, iw)
    # Inside: the nearest face decides (ties go to the first axis tested).
    best = x - x_lo
    nx, ns, nw = -1.0, 0.0, 0.0
    if x_hi - x < best:
        best = x_hi - x
        nx, ns, nw = 1.0, 0.0, 0.0
    if s - s_lo < best:
        best = s - s_lo
        nx, ns, nw = 0.0, -1.0, 0.0
    if s_hi - s < best:
        best = s_hi - s
        nx, ns, nw = 0.0, 1.0, 0.0
    if w + hw < best:
        best = w + hw
        nx, ns, nw = 0.0, 0.0, -1.0
    if hw - w < best:
        best = hw - w
        nx, ns, nw = 0.0, 0.0, 1.0
    return -best, nx, ns, nw, FEATURE_INSIDE


@njit(cache=True)
def blade_signed_distance(px, py, pz, theta, half_thickness, root_radius, tip_radius, x_lo, x_hi):
    """Exact signed distance from a lab point to one blade at blade angle ``theta``.

    Parameters
    ----------
    px, py, pz : float
        Lab point (m).
    theta : float
        Blade angle (rad) in the y-z plane, measured from +y towards +z.
    half_thickness, root_radius, tip_radius, x_lo, x_hi : float
        Blade description (m), as in :class:`Rotor`.

    Returns
    -------
    d : float
        Signed distance (m), negative inside.
    nx, ny, nz : float
        Lab-frame unit normal from the closest blade point towards the point; the closest point
        is ``p - d * n``.
    feature : int
        Feature code (see module docstring).
    """
    c = math.cos(theta)
    sn = math.sin(theta)
    s = py * c + pz * sn
    w = -py * sn + pz * c
    s_lo = blade_root_s(half_thickness, root_radius)
    d, nx, ns, nw, feat = box_signed_distance(px, s, w, x_lo, x_hi, s_lo, tip_radius, half_thickness)
    return d, nx, ns * c - nw * sn, ns * sn + nw * c, feat


@njit(cache=True)
def rotor_angle(omega, alpha, ramp_s, t):
    """Angle (rad) the rotor has turned through at time ``t`` (s).

    The rotor turns at ``omega - alpha * (ramp_s - t)`` for ``t < ramp_s`` (constant angular
    acceleration ``alpha``, rad/s^2, from ``omega0 = omega - alpha * ramp_s``) and at ``omega``
    (rad/s) after, so ``Theta(t) = omega0 t + alpha t**2 / 2`` up to ``ramp_s`` and linear after.
    With ``alpha = 0`` this is exactly ``omega * t``.
    """
    r = ramp_s - min(t, ramp_s)
    return omega * t + 0.5 * alpha * (r * r - ramp_s * ramp_s)


@njit(cache=True)
def rotor_turn(omega, alpha, ramp_s, t0, tau):
    """Angle (rad) turned from ``t0`` to ``t0 + tau`` (s): ``rotor_angle(t0 + tau) - rotor_angle(t0)``.

    Without the large ``omega * t0`` term, so a search that starts late in a long run keeps its
    precision; exactly ``omega * tau`` when ``alpha = 0``.
    """
    r0 = ramp_s - min(t0, ramp_s)
    r1 = ramp_s - min(t0 + tau, ramp_s)
    return omega * tau + 0.5 * alpha * (r1 * r1 - r0 * r0)


@njit(cache=True)
def rotor_speed(omega, alpha, ramp_s, t):
    """Rotor speed (rad/s) at time ``t`` (s): ``omega - alpha * (ramp_s - t)`` on the ramp, ``omega`` after."""
    return omega - alpha * (ramp_s - min(t, ramp_s))


@njit(cache=True)
def hub_signed_distance(py, pz, hub_radius):
    """Signed distance (m) from a lab point to the hub cylinder (radius ``hub_radius`` about x)."""
    return math.hypot(py, pz) - hub_radius


class Rotor(NamedTuple):
    """A rotor as flat arrays; every per-blade array has shape (N,) and dtype float64.

    Attributes
    ----------
    omega_radps : float
        Rotation speed about +x (rad/s); positive turns +y towards +z. With a start-up ramp, the
        speed reached at its end.
    hub_radius_m : float
        Hub (shaft) radius (m); the hub is a cylinder on the x axis spanning the drum.
    theta0_rad : ndarray, (N,)
        Blade angle at t = 0 (rad).
    half_thickness_m : ndarray, (N,)
        Half of the blade thickness h_b (m).
    root_radius_m : ndarray, (N,)
        Radius where the blade leaves the hub (m) (= hub radius).
    tip_radius_m : ndarray, (N,)
        Blade tip radius r_t (m).
    x_lo_m, x_hi_m : ndarray, (N,)
        Axial extent of each blade (m).
    alpha_radps2 : float
        Angular acceleration on the start-up ramp (rad/s^2); 0 without a ramp.
    ramp_s : float
        End of the start-up ramp (s); 0 = constant speed from t = 0.
    """

    omega_radps: float
    hub_radius_m: float
    theta0_rad: np.ndarray
    half_thickness_m: np.ndarray
    root_radius_m: np.ndarray
    tip_radius_m: np.ndarray
    x_lo_m: np.ndarray
    x_hi_m: np.ndarray
    alpha_radps2: float = 0.0
    ramp_s: float = 0.0

    @property
    def n_blades(self) -> int:
        return int(self.theta0_rad.shape[0])

    def angle(self, t: float) -> float:
        """Angle (rad) the rotor has turned through at time ``t`` (s), see :func:`rotor_angle`."""
        return float(rotor_angle(self.omega_radps, self.alpha_radps2, self.ramp_s, float(t)))

    def speed(self, t: float) -> float:
        """Rotor speed (rad/s) at time ``t`` (s)."""
        return float(rotor_speed(self.omega_radps, self.alpha_radps2, self.ramp_s, float(t)))

    def blade_angle(self, k: int, t: float) -> float:
        """Angle (rad) of blade ``k`` at time ``t`` (s)."""
        return float(self.theta0_rad[k] + self.angle(t))

    @property
    def reach_radius_m(self) -> float:
        """Largest distance of any rotor point from the axis (the tip corners), m."""
        return float(np.max(np.hypot(self.tip_radius_m, self.half_thickness_m)))


class BladeDistance(NamedTuple):
    """Result of :func:`blade_distance`."""

    distance_m: float
    closest_point_m: np.ndarray  # (3,) lab frame
    normal: np.ndarray  # (3,) unit, lab frame, from the blade towards the point
    feature: int
    kind: FeatureKind


def blade_distance(rotor: Rotor, k: int, point_m, t_s: float) -> BladeDistance:
    """Exact signed distance from a lab point to blade ``k`` of ``rotor`` at time ``t_s``.

    Parameters
    ----------
    rotor : Rotor
    k : int
        Blade index, ``0 <= k < rotor.n_blades``.
    point_m : array_like, (3,)
        Lab point (m).
    t_s : float
        Time (s); sets the blade angle.
    """
    p = np.asarray(point_m, dtype=np.float64)
    d, nx, ny, nz, feat = blade_signed_distance(
        p[0], p[1], p[2], rotor.blade_angle(k, t_s), rotor.half_thickness_m[k],
        rotor.root_radius_m[k], rotor.tip_radius_m[k], rotor.x_lo_m[k], rotor.x_hi_m[k])
    n = np.array([nx, ny, nz])
    return BladeDistance(float(d), p - d * n, n, int(feat), feature_kind(feat))


def hub_distance(rotor: Rotor, point_m) -> float:
    """Signed distance (m) from a lab point to the hub cylinder."""
    p = np.asarray(point_m, dtype=np.float64)
    return float(hub_signed_distance(p[1], p[2], rotor.hub_radius_m))


# --- construction from a scene's [rotor] table -------------------------------------------------

_KEYS = {
    "hub_radius_m": "hub (shaft) radius, m",
    "blades": "number of blades N",
    "thickness_m": "blade thickness, m",
    "tip_radius_m": "blade tip radius, m",
    "axial_width_m": "axial extent of each blade, m",
    "axial_centers_m": "list of N blade centre positions along x, m (default: pitch 1.5 widths, centred on 0)",
    "angles_deg": "list of N blade angles at t = 0, degrees (default: k * 360 / N)",
    "rpm": "rotation speed about +x, revolutions per minute (sign gives the direction)",
    "ramp_s": "start-up ramp, s: the rotor accelerates at a constant rate from rpm_start to rpm over "
              "0 <= t <= ramp_s (default 0: constant speed from t = 0)",
    "rpm_start": "speed at t = 0 on a start-up ramp, rev/min, between 0 and rpm (default 0: from rest)",
}
_REQUIRED = ("hub_radius_m", "blades", "thickness_m", "tip_radius_m", "axial_width_m", "rpm")


def _number(table, key, section):
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{key} = {value!r} in [{section}]: must be a finite number")
    return float(value)


def _number_list(table, key, n, section):
    value = table[key]
    if (not isinstance(value, (list, tuple)) or len(value) != n
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                   for v in value)):
        raise ValueError(f"{key} = {value!r} in [{section}]: must be a list of {n} finite numbers "
                         f"(one per blade)")
    return np.array(value, dtype=np.float64)


def rotor_from_dict(table: Mapping[str, Any], section: str = "rotor") -> Rotor:
    """Build a :class:`Rotor` from a plain dict like a scene's ``[rotor]`` table.

    Keys: ``hub_radius_m``, ``blades`` (N), ``thickness_m``, ``tip_radius_m``, ``axial_width_m``,
    ``rpm`` (required); ``ramp_s`` and ``rpm_start`` (a start-up ramp at constant angular
    acceleration from ``rpm_start``, default 0, to ``rpm`` over ``ramp_s`` seconds);
    ``axial_centers_m`` (N blade centres along x, m; default: pitch 1.5 widths, centred on x = 0,
    which staggers the reference rotor along its shaft) and ``angles_deg`` (N angles at t = 0;
    default ``k * 360 / N``, i.e. 90 degrees apart for four blades).

    Raises
    ------
    ValueError
        Unknown or missing key, or a bad value; the message names the key, the value and what is
        allowed.
    """
    if not isinstance(table, Mapping):
        raise ValueError(f"[{section}] = {table!r}: must be a table with keys {', '.join(_KEYS)}")
    for key in table:
        if key not in _KEYS:
            allowed = "; ".join(f"{k} ({v})" for k, v in _KEYS.items())
            raise ValueError(f"unknown key {key!r} in [{section}]: allowed keys are {allowed}")
    for key in _REQUIRED:
        if key not in table:
            raise ValueError(f"missing key {key!r} in [{section}]: {_KEYS[key]}")
    blades = table["blades"]
    if isinstance(blades, bool) or not isinstance(blades, int) or not 1 <= blades <= 64:
        raise ValueError(f"blades = {blades!r} in [{section}]: must be an integer from 1 to 64")
    hub = _number(table, "hub_radius_m", section)
    if hub <= 0.0:
        raise ValueError(f"hub_radius_m = {hub!r} in [{section}]: must be > 0")
    thick = _number(table, "thickness_m", section)
    if not 0.0 < thick < 2.0 * hub:
        raise ValueError(f"thickness_m = {thick!r} in [{section}]: must be > 0 and below twice "
                         f"hub_radius_m ({2.0 * hub!r}) so that the blade root sits inside the hub")
    tip = _number(table, "tip_radius_m", section)
    if tip <= hub:
        raise ValueError(f"tip_radius_m = {tip!r} in [{section}]: must be larger than hub_radius_m "
                         f"({hub!r})")
    width = _number(table, "axial_width_m", section)
    if width <= 0.0:
        raise ValueError(f"axial_width_m = {width!r} in [{section}]: must be > 0")
    rpm = _number(table, "rpm", section)
    ramp = _number(table, "ramp_s", section) if "ramp_s" in table else 0.0
    if ramp < 0.0:
        raise ValueError(f"ramp_s = {ramp!r} in [{section}]: must be >= 0 (seconds of start-up ramp; "
                         f"0 = constant speed)")
    rpm0 = rpm
    if "rpm_start" in table:
        rpm0 = _number(table, "rpm_start", section)
        if ramp == 0.0:
            raise ValueError(f"rpm_start = {rpm0!r} in [{section}]: needs a start-up ramp, set ramp_s > 0 "
                             f"(or drop rpm_start)")
        if not (0.0 <= rpm0 <= rpm or rpm <= rpm0 <= 0.0):
            raise ValueError(f"rpm_start = {rpm0!r} in [{section}]: must lie between 0 and rpm ({rpm!r}) "
                             f"inclusive: the ramp accelerates the rotor in the direction of rpm")
    elif ramp > 0.0:
        rpm0 = 0.0
    if "axial_centers_m" in table:
        centers = _number_list(table, "axial_centers_m", blades, section)
    else:
        centers = (np.arange(blades) - 0.5 * (blades - 1)) * 1.5 * width
    if "angles_deg" in table:
        theta0 = np.radians(_number_list(table, "angles_deg", blades, section))
    else:
        theta0 = 2.0 * np.pi * np.arange(blades) / blades
    n = np.ones(blades)
    omega = 2.0 * math.pi * rpm / 60.0
    return Rotor(
        omega_radps=omega,
        hub_radius_m=hub,
        theta0_rad=np.ascontiguousarray(theta0, dtype=np.float64),
        half_thickness_m=0.5 * thick * n,
        root_radius_m=hub * n,
        tip_radius_m=tip * n,
        x_lo_m=np.ascontiguousarray(centers - 0.5 * width),
        x_hi_m=np.ascontiguousarray(centers + 0.5 * width),
        alpha_radps2=(omega - 2.0 * math.pi * rpm0 / 60.0) / ramp if ramp > 0.0 else 0.0,
        ramp_s=ramp,
    )


#: The reference rotor of physics.md section 6 (placeholders marked ASSUMED there), at 1300 rpm.
REFERENCE_ROTOR = {
    "hub_radius_m": 0.015,
    "blades": 4,
    "thickness_m": 0.005,
    "tip_radius_m": 0.050,
    "axial_width_m": 0.025,
    "rpm": 1300.0,
}
