"""Drop-test replay: re-play a tracked drop with a restitution curve and show the position residuals.

A fitted e_n(v) curve is only as good as the motion it reproduces. :func:`replay_drop` takes
a tracked drop (centre height over time, metres, y up), fits the first flight (a parabola with the
known g), and then moves the ball analytically: free flight under gravity, and at every contact
(centre at ``contact_height_m``) the rebound speed ``e_n(v_in) * v_in``. The replayed heights at
the tracked times, and their residuals, say where (which bounce, which speed) the curve and the
experiment part ways.

Only the vertical (normal) motion is replayed: an oblique drop's horizontal motion needs e_t and
spin and is left out here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["DropReplay", "bounce_schedule", "replay_drop"]


def _e_n_function(curve):
    """A vectorised e_n(v) from a restitution Curve (``.evaluate``), a number, or a callable."""
    if hasattr(curve, "evaluate"):
        return lambda v: np.asarray(curve.evaluate(v), dtype=np.float64)
    if callable(curve):
        return lambda v: np.asarray(curve(v), dtype=np.float64)
    value = float(curve)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"curve = {value!r}: a constant e_n must be within [0, 1]")
    return lambda v: np.full(np.shape(v), value)


def bounce_schedule(t0_s, z0_m, v0_mps, contact_height_m, e_n, *, g_mps2=9.81, t_end_s=np.inf,
                    v_rest_mps=1e-3, max_bounces=1000):
    """Contact times and rebound speeds of a ball dropped from a known state.

    Parameters
    ----------
    t0_s, z0_m, v0_mps : float
        Start time (s), centre height (m, above ``contact_height_m``), vertical velocity (m/s, up > 0).
    contact_height_m : float
        Centre height at contact, m (plate top + ball radius).
    e_n : callable
        Vectorised e_n(v) of the normal impact speed v (m/s).
    g_mps2 : float
        Gravity, m/s^2.
    t_end_s : float
        Stop after this time, s.
    v_rest_mps : float
        A rebound slower than this ends the bouncing; the ball then rests at contact height.
    max_bounces : int
        Upper bound on the number of contacts (a guard for e_n close to 1).

    Returns
    -------
    t_contact_s, v_in_mps, v_out_mps : ndarray, shape (K,)
        Contact times and impact / rebound speeds (both positive).
    """
    if not z0_m >= contact_height_m:
        raise ValueError(f"z0_m = {z0_m!r}: the ball starts below the contact height {contact_height_m!r} m")
    if not g_mps2 > 0:
        raise ValueError(f"g_mps2 = {g_mps2!r}: must be > 0")
    h = z0_m - contact_height_m
    # first contact: h + v0 t - g t^2 / 2 = 0, the positive root (stable form)
    disc = v0_mps * v0_mps + 2 * g_mps2 * h
    t_fly = (v0_mps + np.sqrt(disc)) / g_mps2
    v_in = np.sqrt(disc)
    t = t0_s + t_fly
    tc, vi, vo = [], [], []
    while t <= t_end_s and len(tc) < max_bounces:
        v_out = float(e_n(np.array([v_in]))[0]) * v_in
        tc.append(t)
        vi.append(v_in)
        vo.append(v_out)
        if v_out < v_rest_mps:
            break
        t += 2 * v_out / g_mps2
        v_in = v_out
    return np.array(tc), np.array(vi), np.array(vo)


def _height_at(t, t0, z0, v0, zc, tc, vo, g):
    """Analytic centre height at times t, given the schedule from :func:`bounce_schedule`."""
    z = np.empty_like(t)
    k = np.searchsorted(tc, t, side="right")  # number of contacts at or before t
    first = k == 0
    dt = t[first] - t0
    z[first] = z0 + v0 * dt - 0.5 * g * dt * dt
    rest = ~first
    j = k[rest] - 1
    dt = t[rest] - tc[j]
    # in flight the centre is never below contact height; only a ball that came to rest after its
    # last contact would dip below it, and it stays on the plate instead
    z[rest] = np.maximum(zc + vo[j] * dt - 0.5 * g * dt * dt, zc)
    return z


def _fit_first_flight(t, z, zc, g, min_points=3):
    """Least-squares z0, v0 at t[0] of the samples before the first contact, with g fixed.

    The first contact is the first local minimum in the lowest quarter of the drop height above
    the contact height ``zc`` (noise makes shallow minima near the top, where the ball is slow).
    """
    low = z < zc + 0.25 * (z.max() - zc)
    dz = np.diff(z)
    is_min = np.zeros(z.size, dtype=bool)
    is_min[1:-1] = (dz[:-1] < 0) & (dz[1:] >= 0)
    cand = np.flatnonzero(is_min & low)
    # the sample nearest the contact may already belong to the bounce: leave it out
    end = int(cand[0]) if cand.size else z.size
    if end < min_points:
        raise ValueError(f"tracks: only {end} samples before the first bounce; need at least {min_points} to fit the drop")
    tt = t[:end] - t[0]
    a = np.column_stack([np.ones(end), tt])
    rhs = z[:end] + 0.5 * g * tt * tt
    (z0, v0), *_ = np.linalg.lstsq(a, rhs, rcond=None)
    return float(z0), float(v0), end


@dataclass(frozen=True)
class DropReplay:
    """Result of :func:`replay_drop`.

    Attributes
    ----------
    table : DataFrame
        ``t_s``, ``z_tracked_m``, ``z_replay_m``, ``residual_m`` (tracked - replay), ``bounce``
        (contacts before that time).
    t_contact_s, v_in_mps, v_out_mps : ndarray
        The replayed contacts.
    z0_m, v0_mps : float
        Fitted state at the first tracked time.
    rms_m : float
        RMS residual over all samples, m.
    rms_by_bounce_m : list of float
        RMS residual per flight (0 = before the first contact), m.
    """

    table: pd.DataFrame
    t_contact_s: np.ndarray
    v_in_mps: np.ndarray
    v_out_mps: np.ndarray
    z0_m: float
    v0_mps: float
    rms_m: float
    rms_by_bounce_m: list

    def to_dict(self) -> dict:
        """JSON-ready summary (without the table)."""
        return {
            "z0_m": self.z0_m,
            "v0_mps": self.v0_mps,
            "rms_m": self.rms_m,
            "rms_by_bounce_m": list(self.rms_by_bounce_m),
            "t_contact_s": self.t_contact_s.tolist(),
            "v_in_mps": self.v_in_mps.tolist(),
            "v_out_mps": self.v_out_mps.tolist(),
        }


def replay_drop(
    tracks: pd.DataFrame,
    curve,
    contact_height_m: float,
    *,
    height_col: str = "y_m",
    g_mps2: float = 9.81,
    particle=None,
    v_rest_mps: float = 1e-3,
) -> DropReplay:
    """Replay a tracked drop with a restitution curve.

    Parameters
    ----------
    tracks : DataFrame
        Drop tracks with ``t_s`` and the centre height ``height_col`` (m, up; design.md's ``y_m``
        of a calibrated drop test). One particle, or choose it with ``particle``.
    curve : restitution Curve, float or callable
        Normal restitution e_n(v) of the ball-plate pair.
    contact_height_m : float
        Centre height at contact, m (plate top + ball radius, in the tracks' metric frame).
    height_col : str
        Column with the centre height, m.
    g_mps2 : float
        Gravity, m/s^2 (the calibrated value).
    particle : int, optional
        Which track, if the table has several.
    v_rest_mps : float
        Rebounds slower than this end the replay (the ball rests on the plate).

    Returns
    -------
    DropReplay
    """
    need = ["t_s", height_col]
    missing = [c for c in need if c not in tracks.columns]
    if missing:
        raise ValueError(f"tracks: missing columns {missing}; have {list(tracks.columns)}")
    df = tracks
    if "particle" in df.columns:
        ids = np.unique(df["particle"])
        if particle is None:
            if ids.size != 1:
                raise ValueError(f"particle: tracks hold {ids.size} particles {ids[:5].tolist()}...; choose one")
        else:
            if particle not in ids:
                raise ValueError(f"particle = {particle!r}: not in the tracks; have {ids[:10].tolist()}")
            df = df[df["particle"] == particle]
    df = df.sort_values("t_s", kind="stable")
    t = df["t_s"].to_numpy(dtype=np.float64)
    z = df[height_col].to_numpy(dtype=np.float64)
    e_n = _e_n_function(curve)
    z0, v0, _ = _fit_first_flight(t, z, contact_height_m, g_mps2)
    z0 = max(z0, contact_height_m)
    tc, vi, vo = bounce_schedule(t[0], z0, v0, contact_height_m, e_n, g_mps2=g_mps2, t_end_s=t[-1],
                                 v_rest_mps=v_rest_mps)
    zr = _height_at(t, t[0], z0, v0, contact_height_m, tc, vo, g_mps2)
    res = z - zr
    bounce = np.searchsorted(tc, t, side="right")
    table = pd.DataFrame({"t_s": t, "z_tracked_m": z, "z_replay_m": zr, "residual_m": res, "bounce": bounce})
    by = [float(np.sqrt(np.mean(res[bounce == k] ** 2))) for k in range(int(bounce.max()) + 1) if np.any(bounce == k)]
    return DropReplay(table, tc, vi, vo, z0, v0, float(np.sqrt(np.mean(res**2))), by)
