"""Impacts seen in tracks: the velocity change of a ball across a collision, from positions only.

A camera sees a collision as a kink in a track. Between frames a ball flies freely (gravity adds
only ``g dt``), so with forward velocities ``v_k = (p_{k+1} - p_k) / dt`` a single collision
inside the frame interval [k, k+1] changes the velocity from ``v_{k-1}`` to ``v_{k+1}``:
``dv_k = |v_{k+1} - v_{k-1}|`` is the whole jump (for a wall hit ``(1 + e_n)`` times the normal
speed). :func:`velocity_jumps` reports ``dv_k`` where it exceeds ``min_jump_mps`` and is the
largest of its neighbours along the track (one event per kink).

Applied the same way to tracked balls and to simulated balls seen by the camera, it gives an
impact-velocity distribution that compares like with like; it is not the simulator's exact
``|g_n|`` (two collisions in one frame interval look like one, grazing hits below the threshold
are not seen).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pandas as pd

__all__ = ["Kinks", "track_kinks", "velocity_jumps"]


class Kinks(NamedTuple):
    """Kinks of tracks (:func:`track_kinks`): the sorted detections and the kink intervals.

    ``particle``, ``frame``, ``t_s`` (s) and ``pos`` (m, shape (n, d)) are the detections sorted by
    particle and frame; ``u`` (m/s, shape (n - 1, d)) the forward velocity of each consecutive pair
    of one track (NaN elsewhere); ``dv`` (m/s, shape (n - 1,)) the jump across each interval;
    ``k`` the intervals that are kinks (a local maximum of ``dv`` along the track), ascending.
    """

    particle: np.ndarray
    frame: np.ndarray
    t_s: np.ndarray
    pos: np.ndarray
    u: np.ndarray
    dv: np.ndarray
    k: np.ndarray


def track_kinks(tracks: pd.DataFrame, pos_cols=("y_m", "z_m"), time_col: str = "t_s") -> Kinks:
    """Every kink of the tracks: the frame intervals ``k -> k+1`` whose neighbours ``k-1 -> k`` and
    ``k+1 -> k+2`` exist (consecutive frames), with the jump ``dv_k = |u_{k+1} - u_{k-1}|`` the
    largest among its neighbours along the track (one per kink; no threshold).

    Parameters
    ----------
    tracks : DataFrame
        ``frame``, ``particle``, ``time_col`` and positions ``pos_cols`` in m.
    pos_cols : sequence of str
        Position columns, m.
    time_col : str
        Time column, s.

    Returns
    -------
    Kinks
    """
    need = ["frame", "particle", time_col, *pos_cols]
    missing = [c for c in need if c not in tracks.columns]
    if missing:
        raise ValueError(f"tracks: missing columns {missing}; have {list(tracks.columns)}")
    df = tracks[need].sort_values(["particle", "frame"], kind="stable")
    f = df["frame"].to_numpy(np.int64)
    p = df["particle"].to_numpy(np.int64)
    t = df[time_col].to_numpy(dtype=np.float64)
    x = df[list(pos_cols)].to_numpy(dtype=np.float64)
    n = f.size
    if n < 4:
        return Kinks(p, f, t, x, np.full((max(n - 1, 0), x.shape[1]), np.nan), np.full(max(n - 1, 0), np.nan),
                     np.zeros(0, dtype=np.int64))
    # forward velocity of every consecutive pair in one track
    dt = t[1:] - t[:-1]
    pair = (p[1:] == p[:-1]) & (f[1:] - f[:-1] == 1) & (dt > 0)
    u = np.full((n - 1, x.shape[1]), np.nan)
    u[pair] = (x[1:] - x[:-1])[pair] / dt[pair, None]
    # jump across interval k (rows k, k+1): u[k+1] - u[k-1]; valid when both pairs exist
    both = np.zeros(n - 1, dtype=bool)
    both[1:-1] = pair[:-2] & pair[1:-1] & pair[2:]
    k = np.flatnonzero(both)
    dv = np.full(n - 1, np.nan)
    dv[k] = np.linalg.norm(u[k + 1] - u[k - 1], axis=1)
    # one event per kink: the largest dv among its valid neighbours along the track
    left = np.r_[np.nan, dv[:-1]]
    right = np.r_[dv[1:], np.nan]
    return Kinks(p, f, t, x, u, dv, np.flatnonzero(both & ~(left > dv) & ~(right >= dv)))


def velocity_jumps(
    tracks: pd.DataFrame,
    pos_cols=("y_m", "z_m"),
    *,
    min_jump_mps: float = 0.2,
    time_col: str = "t_s",
) -> pd.DataFrame:
    """Velocity changes at kinks of the tracks.

    Parameters
    ----------
    tracks : DataFrame
        ``frame``, ``particle``, ``t_s`` and positions ``pos_cols`` in m.
    pos_cols : sequence of str
        Position columns, m.
    min_jump_mps : float
        Smallest velocity change counted as an impact, m/s (above the position noise ``~
        sigma_pos * 2 / dt`` and the gravity change ``2 g dt``).
    time_col : str
        Time column, s.

    Returns
    -------
    DataFrame
        ``particle``, ``frame`` (start of the frame interval holding the kink), ``t_s`` (its
        middle), ``dv_mps`` (the jump), one row per detected impact.
    """
    if not min_jump_mps > 0:
        raise ValueError(f"min_jump_mps = {min_jump_mps!r}: must be > 0 m/s")
    kk = track_kinks(tracks, pos_cols, time_col)
    i = kk.k[kk.dv[kk.k] >= min_jump_mps]
    if i.size == 0:
        return pd.DataFrame({"particle": [], "frame": [], "t_s": [], "dv_mps": []})
    t = kk.t_s
    return pd.DataFrame(
        {"particle": kk.particle[i], "frame": kk.frame[i], "t_s": 0.5 * (t[i] + t[i + 1]), "dv_mps": kk.dv[i]}
    ).reset_index(drop=True)
