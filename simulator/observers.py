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


def median_filter3(m, causal=False):
    """The founding paper's 3-point median filter.

    Parameters
    ----------
    m : array_like, shape (K,)
        Samples ``M_k`` at equal time steps.
    causal : bool
        False: ``median(M[k-1], M[k], M[k+1])``; True: ``median(M[k-2], M[k-1], M[k])`` (one-sample
        lag, usable while a run is still going).

    Returns
    -------
    ndarray, shape (K,)
        Filtered samples; a missing neighbour at an end repeats the nearest sample, so the first
        (and, centred, the last) value is kept as it is.
    """
    m = np.asarray(m, dtype=np.float64).ravel()
    if m.size < 3:
        return m.copy()
    pad = np.concatenate([[m[0], m[0]], m]) if causal else np.concatenate([[m[0]], m, [m[-1]]])
    return np.median(np.stack([pad[:-2], pad[1:-1], pad[2:]]), axis=0)


def window_drift(t, m, n):
    """Relative drift and mean over every run of ``n`` consecutive samples (sliding sums).

    Parameters
    ----------
    t : ndarray, shape (K,)
        Sample times, s, increasing.
    m : ndarray, shape (K,)
        Samples (e.g. the filtered median speed, m/s).
    n : int
        Samples per window, 2 <= n <= K.

    Returns
    -------
    drift, mean : ndarray, shape (K - n + 1,)
        For the window starting at sample k: the least-squares slope times the window's span,
        over the window's mean (NaN where the mean is not positive), and that mean.
    """
    tc = t - t.mean()  # centred: the sums stay well conditioned

    def sums(x):
        c = np.concatenate([[0.0], np.cumsum(x)])
        return c[n:] - c[:-n]

    st, sm, stt, stm = sums(tc), sums(m), sums(tc * tc), sums(tc * m)
    var = stt - st * st / n
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = (stm - st * sm / n) / var
        mean = sm / n
        span = t[n - 1:] - t[: t.size - n + 1]
        drift = np.where(mean > 0, slope * span / mean, np.nan)
    return drift, mean


def steady_state_scan(t, m_filtered, window_s, drift_tol=0.02, power_in_W=None, power_diss_W=None,
                      power_tol=0.05):
    """Test every window of ``window_s`` for steady state (physics.md 7).

    A window is steady when the fitted linear drift of the filtered median over it is below
    ``drift_tol`` of its mean, the drift over each of its two halves is too (a rise followed by a
    fall has no net slope, but each half drifts), and, when the input and dissipated powers are
    given, the window's mean ``P_in / P_diss`` is within ``power_tol`` of 1.

    Parameters
    ----------
    t : array_like, shape (K,)
        Sample times, s, strictly increasing and about equally spaced.
    m_filtered : array_like, shape (K,)
        Filtered median speed, m/s.
    window_s : float
        Window length, s (the paper's ~1 s = 34 samples at 0.03 s).
    drift_tol : float
        Largest allowed ``|slope * span / mean|`` over the window and over each half.
    power_in_W, power_diss_W : array_like, shape (K,), optional
        Mean motor input power and dissipated power over the interval ending at each sample, W.
    power_tol : float
        Largest allowed ``|P_in / P_diss - 1|`` over a window.

    Returns
    -------
    k : int
        Index of the first steady window's first sample, -1 if none (or the series is shorter
        than a window).
    drift, mean : ndarray, shape (K - n + 1,)
        Every window's drift and mean (empty if the series is shorter than a window).
    """
    t = np.asarray(t, dtype=np.float64).ravel()
    m = np.asarray(m_filtered, dtype=np.float64).ravel()
    empty = np.empty(0)
    if (power_in_W is None) != (power_diss_W is None):
        raise ValueError("power_in_W and power_diss_W: give both or neither")
    if t.size < 3:
        return -1, empty, empty
    dt = float(np.median(np.diff(t)))
    n = int(round(window_s / dt)) + 1
    if n < 3 or n > t.size:
        return -1, empty, empty
    drift, mean = window_drift(t, m, n)
    ok = np.abs(drift) < drift_tol
    nh = (n + 1) // 2
    half, _ = window_drift(t, m, nh)
    nw = drift.size
    ok &= (np.abs(half[:nw]) < drift_tol) & (np.abs(half[n - nh: n - nh + nw]) < drift_tol)
    if power_in_W is not None:
        pin = np.asarray(power_in_W, dtype=np.float64).ravel()
        pdi = np.asarray(power_diss_W, dtype=np.float64).ravel()
        if pin.shape != t.shape or pdi.shape != t.shape:
            raise ValueError("power_in_W, power_diss_W: need one value per sample time")
        c_in = np.concatenate([[0.0], np.cumsum(pin)])
        c_di = np.concatenate([[0.0], np.cumsum(pdi)])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = (c_in[n:] - c_in[:-n]) / (c_di[n:] - c_di[:-n])
        ok &= np.abs(ratio - 1.0) <= power_tol
    hits = np.flatnonzero(ok)
    return (int(hits[0]) if hits.size else -1), drift, mean


def steady_state_time(t, m_filtered, window_s, drift_tol=0.02, power_in_W=None, power_diss_W=None,
                      power_tol=0.05):
    """First time from which the filtered median speed is steady (see :func:`steady_state_scan`).

    Returns
    -------
    float or None
        Start of the first steady window, s, or None if no full window is steady.
    """
    k, _, _ = steady_state_scan(t, m_filtered, window_s, drift_tol, power_in_W, power_diss_W, power_tol)
    return float(np.asarray(t, dtype=np.float64).ravel()[k]) if k >= 0 else None
