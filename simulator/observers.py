"""Observers: what is recorded at histogram ticks and frame times (all from snapshots).

Contract: functions of plain arrays, no engine state. The driver takes a
snapshot (positions and velocities evaluated analytically at the tick, the
state untouched) and hands it here.
"""

from __future__ import annotations

import numpy as np


def speed_histogram(vel, edges):
    """Counts of ball speeds |v| (m/s) in bins ``edges`` (m/s); speeds above the last edge go in the last bin."""
    sp = np.sqrt(np.sum(vel * vel, axis=1))
    sp = np.minimum(sp, np.nextafter(edges[-1], 0.0))
    return np.histogram(sp, bins=edges)[0]


def median_filter3(m):
    """The founding paper's 3-point median filter (centred; the ends are kept as they are)."""
    m = np.asarray(m, dtype=np.float64)
    out = m.copy()
    if m.size >= 3:
        out[1:-1] = np.median(np.stack([m[:-2], m[1:-1], m[2:]]), axis=0)
    return out


def steady_state_time(t, m_filtered, window_s, drift_tol=0.02):
    """First time from which the filtered median speed stops drifting (physics.md 7).

    Over every window of ``window_s`` starting at a tick, fit a line to the
    filtered median; the run is steady from the first tick whose window has a
    fitted change (slope x window) below ``drift_tol`` of the window's mean.

    Returns
    -------
    float or None
        Time in s, or None if no full window is steady.
    """
    t = np.asarray(t, dtype=np.float64)
    m = np.asarray(m_filtered, dtype=np.float64)
    for k in range(t.size):
        sel = (t >= t[k]) & (t <= t[k] + window_s + 1e-12)
        if t[sel][-1] - t[k] < window_s * (1 - 1e-9) or sel.sum() < 3:
            return None
        mean = m[sel].mean()
        if mean <= 0:
            continue
        slope = np.polyfit(t[sel], m[sel], 1)[0]
        if abs(slope * window_s) < drift_tol * mean:
            return float(t[k])
    return None
