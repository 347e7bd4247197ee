"""Median speed over time and the time to steady state (physics.md section 7).

Both sources give ball speeds per frame: the simulator's ``trajectories.parquet`` has velocities
(``vx_mps, vy_mps, vz_mps``); a tracked video has positions only, from which :func:`track_speeds`
takes central differences along each track. :func:`median_speed_series` reduces either to one
median per frame; :func:`median_filter3` is the paper's 3-point median filter; and
:func:`time_to_steady_state` finds where the filtered median stops drifting: the first window of
``window_s`` whose fitted linear drift (over the window and over each of its halves) is below
``drift_tol`` of its mean (and, when motor power is given, whose mean ratio of input power to
dissipated power is within ``power_tol`` of 1). The window test is the simulator's own
(:func:`simulator.observers.steady_state_scan`), so a run's summary and a comparison agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from simulator import observers as _observers

__all__ = [
    "SteadyState",
    "median_filter3",
    "median_speed_series",
    "time_to_steady_state",
    "track_speeds",
]


def median_filter3(x, causal: bool = False) -> np.ndarray:
    """The paper's 3-point median filter (the simulator's own, :func:`simulator.observers.median_filter3`).

    Parameters
    ----------
    x : array_like, shape (K,)
        Samples ``M_k`` at equal time steps.
    causal : bool
        False: ``median(M[k-1], M[k], M[k+1])``; True: ``median(M[k-2], M[k-1], M[k])``
        (one-sample lag, usable while a run is still going).

    Returns
    -------
    ndarray, shape (K,)
        Filtered samples; missing neighbours at the ends repeat the nearest sample, so the first
        (and, centred, the last) value is kept as it is.
    """
    return _observers.median_filter3(x, causal)


def track_speeds(
    tracks: pd.DataFrame,
    pos_cols=("x_m", "y_m"),
    time_col: str = "t_s",
) -> pd.DataFrame:
    """Speeds along tracks by central differences over consecutive frames.

    Parameters
    ----------
    tracks : DataFrame
        Tracks table (design.md): ``frame``, ``particle``, ``t_s`` and metric positions
        ``pos_cols`` (m). Detections whose neighbour frames (frame - 1 and frame + 1) are not both
        in the same track get no speed (a gap or an end would bias the difference).
    pos_cols : sequence of str
        Position columns in m (2 for a video, 3 for a simulation).
    time_col : str
        Time column in s.

    Returns
    -------
    DataFrame
        ``frame``, ``t_s``, ``particle``, ``speed_mps`` for every interior detection.
    """
    need = ["frame", "particle", time_col, *pos_cols]
    missing = [c for c in need if c not in tracks.columns]
    if missing:
        raise ValueError(f"tracks: missing columns {missing}; have {list(tracks.columns)}")
    df = tracks[need].sort_values(["particle", "frame"], kind="stable")
    frame = df["frame"].to_numpy()
    part = df["particle"].to_numpy()
    t = df[time_col].to_numpy(dtype=np.float64)
    pos = df[list(pos_cols)].to_numpy(dtype=np.float64)
    if frame.size < 3:
        return pd.DataFrame({"frame": [], "t_s": [], "particle": [], "speed_mps": []})
    # Interior row i uses rows i-1 and i+1: same particle, frames exactly one apart.
    ok = (
        (part[2:] == part[1:-1])
        & (part[:-2] == part[1:-1])
        & (frame[2:] - frame[1:-1] == 1)
        & (frame[1:-1] - frame[:-2] == 1)
    )
    dt = t[2:] - t[:-2]
    ok &= dt > 0
    vel = (pos[2:] - pos[:-2])[ok] / dt[ok, None]
    mid = np.flatnonzero(ok) + 1
    return pd.DataFrame(
        {
            "frame": frame[mid],
            "t_s": t[mid],
            "particle": part[mid],
            "speed_mps": np.sqrt(np.sum(vel**2, axis=1)),
        }
    )


def median_speed_series(df: pd.DataFrame, speed_col: str | None = None) -> pd.DataFrame:
    """Median ball speed per frame.

    Parameters
    ----------
    df : DataFrame
        Either a simulator trajectories table (``frame, t_s, vx_mps, vy_mps, vz_mps``) or a table
        with a speed column (``speed_col``, m/s), e.g. from :func:`track_speeds`.
    speed_col : str, optional
        Speed column; default ``speed_mps`` if present, else the norm of ``vx/vy/vz_mps``.

    Returns
    -------
    DataFrame
        ``frame``, ``t_s``, ``median_speed_mps``, ``n`` (balls in that frame), sorted by frame.
    """
    if speed_col is None and "speed_mps" in df.columns:
        speed_col = "speed_mps"
    if speed_col is None:
        vcols = ["vx_mps", "vy_mps", "vz_mps"]
        if not set(vcols) <= set(df.columns):
            raise ValueError(f"need a speed column or {vcols}; have {list(df.columns)}")
        speed = np.sqrt(np.sum(df[vcols].to_numpy(dtype=np.float64) ** 2, axis=1))
    else:
        if speed_col not in df.columns:
            raise ValueError(f"speed_col = {speed_col!r}: not a column; have {list(df.columns)}")
        speed = df[speed_col].to_numpy(dtype=np.float64)
    work = pd.DataFrame({"frame": df["frame"].to_numpy(), "t_s": df["t_s"].to_numpy(), "v": speed})
    g = work.groupby("frame", sort=True)
    out = pd.DataFrame(
        {"t_s": g["t_s"].first(), "median_speed_mps": g["v"].median(), "n": g["v"].size()}
    ).reset_index()
    return out


@dataclass(frozen=True)
class SteadyState:
    """Outcome of :func:`time_to_steady_state`; falsy when no steady window was found.

    Attributes
    ----------
    t_steady_s : float
        Start of the first steady window, s (NaN if none).
    mean_mps : float
        Mean of the filtered median speed over that window, m/s (NaN if none).
    drift : float
        Fitted relative drift over that window (slope * window / mean); NaN if none.
    reason : str
        Why no window qualified (empty when found).
    """

    t_steady_s: float
    mean_mps: float
    drift: float
    reason: str = ""

    def __bool__(self) -> bool:
        return bool(np.isfinite(self.t_steady_s))


def time_to_steady_state(
    t_s,
    median_speed_mps,
    *,
    window_s: float = 1.0,
    drift_tol: float = 0.02,
    power_in_W=None,
    power_diss_W=None,
    power_tol: float = 0.05,
    filtered: bool = False,
) -> SteadyState:
    """First time the median speed stops drifting (physics.md section 7).

    Parameters
    ----------
    t_s : array_like, shape (K,)
        Sample times, s, increasing (every 0.03 s in the paper).
    median_speed_mps : array_like, shape (K,)
        Median ball speed ``M_k``, m/s.
    window_s : float
        Length of the test window, s (the paper's ~1 s = 34 samples at 0.03 s).
    drift_tol : float
        Largest allowed ``|slope * window / mean|`` of a linear fit over the window (and over each half).
    power_in_W, power_diss_W : array_like, shape (K,), optional
        Motor (rotor) input power and dissipated power, W; when given, the window's mean
        ``P_in / P_diss`` must also be within ``power_tol`` of 1.
    filtered : bool
        True if ``median_speed_mps`` is already median-filtered; otherwise
        :func:`median_filter3` (centred) is applied first.

    Returns
    -------
    SteadyState
        Truthy with the window start, mean and drift; falsy with a reason if no window qualifies.
    """
    t = np.asarray(t_s, dtype=np.float64).ravel()
    m = np.asarray(median_speed_mps, dtype=np.float64).ravel()
    if t.shape != m.shape:
        raise ValueError(f"t_s and median_speed_mps: lengths differ ({t.size} vs {m.size})")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("t_s: times must be strictly increasing")
    if not window_s > 0:
        raise ValueError(f"window_s = {window_s!r}: must be a positive duration in s")
    mf = m if filtered else median_filter3(m)
    k, drift, mean = _observers.steady_state_scan(
        t, mf, window_s, drift_tol, power_in_W, power_diss_W, power_tol
    )
    if drift.size == 0:
        return SteadyState(np.nan, np.nan, np.nan, f"series of {t.size} samples is shorter than a window of {window_s} s")
    if k < 0:
        best = float(np.nanmin(np.abs(drift))) if np.any(np.isfinite(drift)) else np.nan
        return SteadyState(np.nan, np.nan, np.nan, f"no window of {window_s} s qualifies; smallest drift {best:.3g} (tolerance {drift_tol})")
    return SteadyState(float(t[k]), float(mean[k]), float(drift[k]))
