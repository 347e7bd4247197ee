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

import numpy as np
import pandas as pd

__all__ = ["velocity_jumps"]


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
    need = ["frame", "particle", time_col, *pos_cols]
    missing = [c for c in need if c not in tracks.columns]
    if missing:
        raise ValueError(f"tracks: missing columns {missing}; have {list(tracks.columns)}")
    df = tracks[need].sort_values(["particle", "frame"], kind="stable")
    f = df["frame"].to_numpy()
    p = df["particle"].to_numpy()
    t = df[time_col].to_numpy(dtype=np.float64)
    x = df[list(pos_cols)].to_numpy(dtype=np.float64)
    empty = pd.DataFrame({"particle": [], "frame": [], "t_s": [], "dv_mps": []})
    if f.size < 4:
        return empty
    # forward velocity of every consecutive pair in one track
    pair = (p[1:] == p[:-1]) & (f[1:] - f[:-1] == 1)
    v = np.full((f.size - 1, x.shape[1]), np.nan)
    v[pair] = (x[1:] - x[:-1])[pair] / (t[1:] - t[:-1])[pair, None]
    # jump across interval k (rows k, k+1): v[k+1] - v[k-1]; valid when both pairs exist
    dv = np.full(f.size - 1, np.nan)
    both = np.zeros(f.size - 1, dtype=bool)
    both[1:-1] = pair[:-2] & pair[1:-1] & pair[2:]
    k = np.flatnonzero(both)
    dv[k] = np.linalg.norm(v[k + 1] - v[k - 1], axis=1)
    # one event per kink: the largest dv among its valid neighbours along the track
    left = np.r_[np.nan, dv[:-1]]
    right = np.r_[dv[1:], np.nan]
    peak = both & (dv >= min_jump_mps) & ~(left > dv) & ~(right >= dv)
    i = np.flatnonzero(peak)
    if i.size == 0:
        return empty
    return pd.DataFrame(
        {"particle": p[i], "frame": f[i], "t_s": 0.5 * (t[i] + t[i + 1]), "dv_mps": dv[i]}
    ).reset_index(drop=True)
