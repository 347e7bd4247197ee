"""Measures that decide whether a mill run shows what the founding paper reports.

Contract: plain functions of arrays (times in s, speeds in m/s, radii in m), no run-folder I/O. They turn
the paper's qualitative observations into numbers:

* :func:`resample_median` - the paper's median speed every 0.03 s from a finer series, then its 3-point
  median filter (``simulator.observers.median_filter3``);
* :func:`periodicity` - how periodic ("saw-tooth") a signal is: the height of the first peak of its
  autocorrelation after the first zero crossing (near 1 for a clean periodic signal, near 0 for noise)
  and the lag of that peak (the period);
* :func:`autocorrelation_at` - the autocorrelation at a given lag (e.g. the blade-passing period);
* :func:`histogram_quantiles` / :func:`relative_width` - quantiles of a binned distribution and its
  interquartile range over the median (the width of the speed distribution);
* :func:`wall_fraction` / :func:`uniform_wall_fraction` - the share of balls within one diameter of the
  drum, and what a uniform spread over the free annulus would give;
* :func:`radial_profile` - number density against radius, relative to a uniform spread.
"""

from __future__ import annotations

import numpy as np


def resample_median(t_s, median_mps, interval_s=0.03):
    """Keep the samples of a median-speed series that fall on multiples of ``interval_s``.

    Parameters
    ----------
    t_s : ndarray, (K,)
        Tick times, s (a finer grid whose step divides ``interval_s``).
    median_mps : ndarray, (K,)
        Median ball speed at each tick, m/s.
    interval_s : float
        The paper's histogram interval, s.

    Returns
    -------
    t : ndarray, (M,)
        Times on the coarse grid, s.
    m : ndarray, (M,)
        Median speeds there, m/s.
    m_filtered : ndarray, (M,)
        The paper's 3-point median filter of ``m``.
    """
    from simulator.observers import median_filter3

    t = np.asarray(t_s, dtype=np.float64)
    m = np.asarray(median_mps, dtype=np.float64)
    k = np.round(t / interval_s)
    keep = (k >= 1) & (np.abs(t - k * interval_s) < 1e-6 * interval_s + 1e-12)
    return t[keep], m[keep], median_filter3(m[keep])


def _acf(x):
    """Normalised autocorrelation (biased estimator) of a mean-removed series, lags 0 .. len-1."""
    x = np.asarray(x, dtype=np.float64)
    x = x - x.mean()
    n = x.size
    den = float(np.dot(x, x))
    if n < 2 or den <= 0.0:
        return np.zeros(max(n, 1))
    full = np.correlate(x, x, mode="full")[n - 1:]
    return full / den


def detrend(t, x):
    """``x`` minus its least-squares straight line in ``t`` (removes a slow drift before the ACF)."""
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if x.size < 2:
        return x - x.mean()
    a, b = np.polyfit(t, x, 1)
    return x - (a * t + b)


def periodicity(t_s, signal, max_lag_fraction=0.5):
    """Height and lag of the first autocorrelation peak after its first zero crossing.

    Parameters
    ----------
    t_s : ndarray, (K,)
        Equally spaced sample times, s.
    signal : ndarray, (K,)
        The series (e.g. median speed, m/s); a linear drift is removed first.
    max_lag_fraction : float
        Largest lag searched, as a fraction of the series length (longer lags rest on few pairs).

    Returns
    -------
    peak : float
        Largest autocorrelation of the first positive lobe after the first zero crossing, in [0, 1];
        0 if the ACF never crosses zero and rises again within the searched lags (no periodicity found).
    period_s : float or None
        Lag of the peak, s (None when ``peak`` is 0).

    Notes
    -----
    A sine or saw-tooth sampled over several periods gives a peak near 1 at its period; white noise
    gives a peak of order ``1 / sqrt(K)``. The biased ACF estimator shrinks a lag-``L`` value by
    ``1 - L/K``; the peak is divided by that factor so that a clean periodic signal reads close to 1.
    """
    t = np.asarray(t_s, dtype=np.float64)
    x = detrend(t, signal)
    n = x.size
    if n < 6:
        return 0.0, None
    dt = (t[-1] - t[0]) / (n - 1)
    r = _acf(x)
    hi = max(int(n * max_lag_fraction), 3)
    below = np.flatnonzero(r[1:hi + 1] <= 0.0)
    if below.size == 0:
        return 0.0, None
    first = int(below[0]) + 1
    lags = np.arange(first, hi + 1)
    corrected = r[lags] / (1.0 - lags / n)
    pos = np.flatnonzero(corrected > 0.0)
    if pos.size == 0:
        return 0.0, None
    # the first positive lobe after the first zero crossing, up to where the ACF turns negative again
    start = int(pos[0])
    neg = np.flatnonzero(corrected[start:] <= 0.0)
    stop = start + (int(neg[0]) if neg.size else corrected.size - start)
    j = start + int(np.argmax(corrected[start:stop]))
    return min(float(corrected[j]), 1.0), float(lags[j] * dt)


def autocorrelation_at(t_s, signal, lag_s):
    """Autocorrelation of the detrended ``signal`` at ``lag_s`` (linear interpolation between lags).

    Returns NaN if ``lag_s`` is longer than half the series.
    """
    t = np.asarray(t_s, dtype=np.float64)
    x = detrend(t, signal)
    n = x.size
    if n < 4:
        return float("nan")
    dt = (t[-1] - t[0]) / (n - 1)
    q = lag_s / dt
    if q > n / 2:
        return float("nan")
    r = _acf(x)
    lo = int(np.floor(q))
    f = q - lo
    val = (1 - f) * r[lo] / (1 - lo / n) + f * r[lo + 1] / (1 - (lo + 1) / n)
    return float(val)


def histogram_quantiles(bin_lo, bin_hi, counts, qs=(0.25, 0.5, 0.75)):
    """Quantiles of a binned distribution (linear within a bin).

    Parameters
    ----------
    bin_lo, bin_hi : ndarray, (B,)
        Bin edges (e.g. m/s), increasing.
    counts : ndarray, (B,)
        Counts (any non-negative weights).
    qs : sequence of float
        Quantiles in [0, 1].

    Returns
    -------
    ndarray, (len(qs),)
        NaN where the histogram is empty.
    """
    lo = np.asarray(bin_lo, dtype=np.float64)
    hi = np.asarray(bin_hi, dtype=np.float64)
    c = np.asarray(counts, dtype=np.float64)
    tot = c.sum()
    if tot <= 0:
        return np.full(len(qs), np.nan)
    cum = np.concatenate([[0.0], np.cumsum(c)]) / tot
    edges = np.concatenate([lo[:1], hi])
    return np.interp(np.asarray(qs, dtype=np.float64), cum, edges)


def relative_width(bin_lo, bin_hi, counts):
    """Interquartile range over the median of a binned distribution (dimensionless)."""
    q1, q2, q3 = histogram_quantiles(bin_lo, bin_hi, counts)
    return float((q3 - q1) / q2) if q2 > 0 else float("nan")


def wall_fraction(radius_from_axis_m, drum_radius_m, ball_radius_m):
    """Share of balls whose surface is within one ball diameter of the drum wall.

    A ball counts when its centre lies at ``r > R_drum - 3 R`` (gap to the wall below ``2 R``).
    """
    r = np.asarray(radius_from_axis_m, dtype=np.float64)
    if r.size == 0:
        return float("nan")
    return float(np.mean(r > drum_radius_m - 3.0 * ball_radius_m))


def uniform_wall_fraction(drum_radius_m, ball_radius_m, hub_radius_m):
    """:func:`wall_fraction` of balls spread uniformly over the annulus their centres can reach."""
    r_out = drum_radius_m - ball_radius_m
    r_in = hub_radius_m + ball_radius_m
    r_w = drum_radius_m - 3.0 * ball_radius_m
    return float((r_out**2 - r_w**2) / (r_out**2 - r_in**2))


def radial_profile(radius_from_axis_m, r_in_m, r_out_m, bins=30):
    """Number density against distance from the drum axis, relative to a uniform spread.

    Parameters
    ----------
    radius_from_axis_m : ndarray, (N,)
        Ball centre distances from the axis, m (pooled over frames).
    r_in_m, r_out_m : float
        The annulus centres can reach (hub + R, drum - R), m.
    bins : int

    Returns
    -------
    centres_m : ndarray, (bins,)
    relative_density : ndarray, (bins,)
        Count per annulus area over the mean count per area (1 everywhere for a uniform spread).
    """
    r = np.asarray(radius_from_axis_m, dtype=np.float64)
    edges = np.linspace(r_in_m, r_out_m, bins + 1)
    counts, _ = np.histogram(np.clip(r, r_in_m, r_out_m), bins=edges)
    area = np.pi * (edges[1:] ** 2 - edges[:-1] ** 2)
    dens = counts / area
    mean = counts.sum() / (np.pi * (r_out_m**2 - r_in_m**2)) if r.size else 1.0
    return 0.5 * (edges[1:] + edges[:-1]), dens / mean


def settled_time(t_s, m_filtered, min_window_s, band=0.05):
    """First time from which a series stays within a band about its later mean, to the end of the run.

    Parameters
    ----------
    t_s : ndarray, (K,)
        Tick times, s, increasing.
    m_filtered : ndarray, (K,)
        The filtered median speed, m/s.
    min_window_s : float
        At least this much of the run must follow (a series is not called settled on its last ticks).
    band : float
        Allowed deviation, a fraction of the mean of the values from that time on.

    Returns
    -------
    float or None
        The earliest tick ``t_k`` such that every value from ``t_k`` on lies within
        ``(1 +- band) * mean(values from t_k on)``; None if no such tick leaves ``min_window_s``.

    Notes
    -----
    Unlike a drift test on one window, a saw-tooth or a slow decay never passes: the whole rest of
    the run must stay in the band (the paper: "an asymptotic value, which will not change
    significantly with increasing simulation time").
    """
    t = np.asarray(t_s, dtype=np.float64)
    m = np.asarray(m_filtered, dtype=np.float64)
    if t.size == 0:
        return None
    # suffix means and suffix extremes, so each candidate start is O(1)
    n = t.size
    csum = np.cumsum(m[::-1])[::-1]
    mean = csum / np.arange(n, 0, -1)
    hi = np.maximum.accumulate(m[::-1])[::-1]
    lo = np.minimum.accumulate(m[::-1])[::-1]
    ok = (hi <= (1 + band) * mean) & (lo >= (1 - band) * mean) & (t[-1] - t >= min_window_s * (1 - 1e-9))
    idx = np.flatnonzero(ok)
    return float(t[idx[0]]) if idx.size else None
