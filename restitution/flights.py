"""Free flights of a tracked ball: finding the impacts that separate them, parabola fits.

Contract: a track is a time series of centre positions ``t`` (s, increasing)
and ``p`` (shape (N, 2), m; x right, y up). Between impacts the centre moves on
a parabola with a constant acceleration (gravity); an impact is an abrupt jump
of the velocity component along "up". This module

* finds candidate impacts from the jump of the finite-difference velocity over
  a short lag (:func:`find_impacts`),
* fits one flight with known gravity (:func:`fit_flight`: linear least squares
  in the two unknowns height and velocity at the flight's mid-time, with
  outlier rejection and a 2x2 covariance), and
* fits a common acceleration vector to many flights at once
  (:func:`fit_gravity`), which measures the direction of gravity in the image
  (a rolled camera) and its magnitude (a check of fps and px/m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Lag over which the velocity jump at an impact is measured (s); short against
#: any flight worth measuring (0.2 m/s gives 41 ms), long against a frame (at least 2 frames,
#: so that an impact between two frames still shows most of its jump).
DETECTION_LAG_S = 0.004

#: Bandwidth of the autocorrelation-consistent flight covariance, as a
#: fraction of the flight's points (:func:`correlation_inflation`).
HAC_LAG_FRACTION = 0.25


@dataclass(frozen=True)
class FlightFit:
    """One free flight ``z(t) = a + b (t - tm) - g/2 (t - tm)^2`` and ``s(t) = c + d (t - tm)``.

    Attributes
    ----------
    a, b : float
        Height (m) and normal velocity (m/s) at ``tm``.
    c, d : float
        Tangential position (m) and velocity (m/s) at ``tm``.
    tm : float
        Reference time (s): mean time of the points used.
    g : float
        Acceleration used, m/s^2 (along -z).
    cov_ab, cov_cd : ndarray, shape (2, 2)
        Covariances of (a, b) and (c, d), m^2, m^2/s, m^2/s^2.
    sigma_z, sigma_s : float
        Estimated 1-sigma position noise along z and s (m).
    n : int
        Points used.
    t_first, t_last : float
        Time span of the points used (s).
    rms : float
        RMS residual of the normal fit (m).
    inflation_z, inflation_s : float
        Factors (>= 1) by which correlated residuals widened the covariances
        (:func:`correlation_inflation`); 1 for independent errors.
    g_free, g_free_err : float
        The flight's own acceleration along -z (m/s^2) when it is fitted
        freely to the same points, and its 1-sigma error (with the same
        correlation widening); NaN for fewer than 4 points. A flight whose
        own curvature differs from ``g`` is seen through a distorted scale
        (a centre bias that changes along the image).
    """

    a: float
    b: float
    c: float
    d: float
    tm: float
    g: float
    cov_ab: np.ndarray
    cov_cd: np.ndarray
    sigma_z: float
    sigma_s: float
    n: int
    t_first: float
    t_last: float
    rms: float
    inflation_z: float = 1.0
    inflation_s: float = 1.0
    g_free: float = float("nan")
    g_free_err: float = float("nan")

    def z(self, t):
        """Normal height (m) at times ``t`` (s)."""
        tau = np.asarray(t, dtype=float) - self.tm
        return self.a + self.b * tau - 0.5 * self.g * tau * tau


def velocity_jump(t, z, lag):
    """Jump of the finite-difference velocity across each sample.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Times, s, strictly increasing.
    z : ndarray, shape (N,)
        Heights along "up", m.
    lag : int
        Lag in samples (>= 1).

    Returns
    -------
    jump : ndarray, shape (N,)
        ``(z[k+L]-z[k])/(t[k+L]-t[k]) - (z[k]-z[k-L])/(t[k]-t[k-L])`` (m/s), NaN
        where the window leaves the track.
    span : ndarray, shape (N,)
        ``(t[k+L] - t[k-L]) / 2`` (s): a free flight under gravity g has
        ``jump = -g * span``.
    """
    n = t.size
    jump = np.full(n, np.nan)
    span = np.full(n, np.nan)
    if n > 2 * lag:
        k = np.arange(lag, n - lag)
        up = (z[k + lag] - z[k]) / (t[k + lag] - t[k])
        down = (z[k] - z[k - lag]) / (t[k] - t[k - lag])
        jump[k] = up - down
        span[k] = 0.5 * (t[k + lag] - t[k - lag])
    return jump, span


def find_impacts(t, z, fps, g, v_min_mps=0.02):
    """Candidate impacts: samples where the velocity along "up" jumps upwards.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Times, s.
    z : ndarray, shape (N,)
        Heights along "up", m.
    fps : float
        Frame rate, Hz (sets the lag, :data:`DETECTION_LAG_S`).
    g : float
        Gravity, m/s^2.
    v_min_mps : float
        Smallest sum of approach and rebound speed taken as an impact, m/s.

    Returns
    -------
    idx : ndarray of int
        Sample index nearest to each candidate impact, increasing.
    sigma_z : float
        Position noise estimated from the same differences (m, 1 sigma).

    Notes
    -----
    With noise sigma_z the jump has noise ``sqrt(6) sigma_z / (L dt)``; a sample
    is a candidate if its excess over free fall exceeds six of those, ``v_min``,
    and twice what a ball resting on the plate shows (``g * span``). Each run
    of samples above the threshold gives one candidate, its maximum; candidates
    closer than ``2 L`` samples are one impact.
    """
    lag = max(2, int(round(DETECTION_LAG_S * fps)))
    jump, span = velocity_jump(t, z, lag)
    excess = jump + g * span
    ok = np.isfinite(excess)
    if not np.any(ok):
        return np.zeros(0, dtype=int), float("nan")
    med = np.median(excess[ok])
    mad = 1.4826 * np.median(np.abs(excess[ok] - med))
    dt_lag = lag / fps
    sigma_z = mad * dt_lag / np.sqrt(6.0)
    thr = max(6.0 * mad, v_min_mps, 2.0 * g * dt_lag)
    above = ok & (excess > thr)
    idx = []
    k = 0
    n = t.size
    while k < n:
        if above[k]:
            j = k
            while j + 1 < n and above[j + 1]:
                j += 1
            idx.append(k + int(np.argmax(excess[k : j + 1])))
            k = j + 1
        else:
            k += 1
    # one impact shows as a triangle 2 L samples wide; noise can cut it into
    # several runs: keep the highest candidate within each such window
    kept = []
    for i in idx:
        if kept and i - kept[-1] <= 2 * lag:
            if excess[i] > excess[kept[-1]]:
                kept[-1] = i
            continue
        kept.append(i)
    return np.asarray(kept, dtype=int), float(sigma_z)


def correlation_inflation(r, A=None, max_lag=None):
    """Variance factor of a least-squares fit whose errors are correlated in time.

    A tracker's centre error is not white: its sub-pixel bias changes slowly
    with the ball's position and brightness, so residuals are alike over many
    frames. Two estimates, the larger wins:

    * first-order autoregression: with lag-1 correlation ``rho`` the
      variances of a mean and of a trend are ``(1 + rho) / (1 - rho)`` times
      those of independent errors;
    * heteroscedasticity-and-autocorrelation-consistent (Newey-West) sandwich
      of the fit with regressors ``A`` and Bartlett weights up to ``max_lag``
      frames, which also sees weak correlation that persists over many lags;
      the factor is the ratio of its variances to the independent-error ones
      (the larger of the two parameters).

    Negative correlation counts as none (factor >= 1), and the factor is
    capped at ``n / 2`` (never fewer than two effective points).

    Parameters
    ----------
    r : ndarray, shape (N,)
        Residuals of one fit in time order.
    A : ndarray, shape (N, P), optional
        Design matrix of the fit (for the sandwich; without it only the
        autoregressive estimate is used).
    max_lag : int, optional
        Bandwidth of the sandwich, frames; default ``HAC_LAG_FRACTION * N``.

    Returns
    -------
    float
        The variance factor, >= 1.
    """
    r = np.asarray(r, dtype=float)
    n = r.size
    ss = float(r @ r)
    if n < 4 or not ss > 0:
        return 1.0
    rho = min(max(float(r[:-1] @ r[1:]) / ss, 0.0), 0.999)
    f = (1.0 + rho) / (1.0 - rho)
    if A is not None:
        L = int(max_lag) if max_lag is not None else int(HAC_LAG_FRACTION * n)
        L = min(max(L, 1), n - 1)
        u = A * r[:, None]
        omega = u.T @ u
        for lag in range(1, L + 1):
            g = u[lag:].T @ u[:-lag]
            omega += (1.0 - lag / (L + 1.0)) * (g + g.T)
        inv = np.linalg.inv(A.T @ A)
        hac = inv @ omega @ inv
        white = inv * (ss / max(n - A.shape[1], 1))
        f = max(f, float(np.max(np.diag(hac) / np.diag(white))))
    return float(min(max(f, 1.0), max(n / 2.0, 1.0)))


def fit_flight(t, z, s, g, sigma_floor=0.0, reject=5.0, max_iter=4, correlated=True):
    """Fit one free flight with known gravity; reject outliers.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Times, s.
    z, s : ndarray, shape (N,)
        Normal height and tangential position, m.
    g : float
        Gravity along -z, m/s^2.
    sigma_floor : float
        Lower bound of the noise estimate (m), e.g. from :func:`find_impacts`.
    reject : float
        Points with a residual above ``reject`` sigma are dropped and the fit repeated.
    max_iter : int
        Rounds of rejection.
    correlated : bool
        Widen the covariances by :func:`correlation_inflation` of the
        residuals (the default; False treats the errors as independent).

    Returns
    -------
    FlightFit or None
        None if fewer than 3 points survive.
    """
    keep = _robust_start(t, z, g, reject, sigma_floor)
    for _ in range(max_iter):
        if keep.sum() < 3:
            return None
        tt, zz, ss = t[keep], z[keep], s[keep]
        tm = float(tt.mean())
        tau = tt - tm
        A = np.column_stack([np.ones_like(tau), tau])
        yz = zz + 0.5 * g * tau * tau
        coef_z, *_ = np.linalg.lstsq(A, yz, rcond=None)
        coef_s, *_ = np.linalg.lstsq(A, ss, rcond=None)
        rz = yz - A @ coef_z
        rs = ss - A @ coef_s
        dof = max(tt.size - 2, 1)
        sig_z = max(float(np.sqrt(rz @ rz / dof)), sigma_floor)
        sig_s = max(float(np.sqrt(rs @ rs / dof)), sigma_floor)
        # robust scale for rejection (a single wild point inflates the rms)
        rob = max(1.4826 * float(np.median(np.abs(rz))), sigma_floor, 1e-12)
        tau_all = t - tm
        res_all = z + 0.5 * g * tau_all**2 - (coef_z[0] + coef_z[1] * tau_all)
        new_keep = np.abs(res_all) <= reject * max(rob, 0.5 * sig_z)
        if np.array_equal(new_keep, keep):
            break
        keep = new_keep
    if keep.sum() < 3:
        return None
    inv = np.linalg.inv(A.T @ A)
    fz = correlation_inflation(rz, A) if correlated else 1.0
    fs = correlation_inflation(rs, A) if correlated else 1.0
    g_free, g_free_err = _free_curvature(tau, zz, fz)
    return FlightFit(
        a=float(coef_z[0]), b=float(coef_z[1]), c=float(coef_s[0]), d=float(coef_s[1]),
        tm=tm, g=float(g), cov_ab=inv * sig_z**2 * fz, cov_cd=inv * sig_s**2 * fs,
        sigma_z=sig_z, sigma_s=sig_s, n=int(tt.size), t_first=float(tt[0]),
        t_last=float(tt[-1]), rms=float(np.sqrt(np.mean(rz * rz))),
        inflation_z=fz, inflation_s=fs, g_free=g_free, g_free_err=g_free_err,
    )


def _free_curvature(tau, z, inflation):
    """Acceleration along -z (m/s^2) of a parabola fitted freely to (tau, z), and its 1-sigma error."""
    n = tau.size
    if n < 4:
        return float("nan"), float("nan")
    A = np.column_stack([np.ones(n), tau, -0.5 * tau * tau])
    coef, *_ = np.linalg.lstsq(A, z, rcond=None)
    r = z - A @ coef
    var = float(r @ r) / (n - 3)
    try:
        cov = np.linalg.inv(A.T @ A) * var * inflation
    except np.linalg.LinAlgError:
        return float("nan"), float("nan")
    return float(coef[2]), float(np.sqrt(max(cov[2, 2], 0.0)))


def _robust_start(t, z, g, reject, sigma_floor):
    """Points to start the outlier rejection from.

    A plain least-squares start is pulled by a long burst of bad detections
    (a tracker that locked onto something else after an impact); so the
    parabola is also fitted to each half of the flight, and the candidate with
    the smallest median absolute residual over all points (robust to nearly
    half of them being bad) decides which points look good.
    """
    n = t.size
    if n < 8:
        return np.ones(n, dtype=bool)
    tau = t - t.mean()
    A = np.column_stack([np.ones(n), tau])
    y = z + 0.5 * g * tau * tau
    best = None
    for sl in (slice(0, n), slice(0, n // 2), slice(n // 2, n)):
        coef, *_ = np.linalg.lstsq(A[sl], y[sl], rcond=None)
        res = np.abs(y - A @ coef)
        med = float(np.median(res))
        if best is None or med < best[0]:
            best = (med, res)
    med, res = best
    return res <= reject * max(1.4826 * med, sigma_floor, 1e-12)


@dataclass(frozen=True)
class GravityFit:
    """Common acceleration of many flights, in image axes (x right, y up).

    Attributes
    ----------
    accel : ndarray, shape (2,)
        Acceleration vector, m/s^2 (gravity points along it).
    cov : ndarray, shape (2, 2)
        Its covariance, (m/s^2)^2.
    n_points, n_flights : int
        Data used.
    flight_rms : ndarray, shape (n_flights,)
        RMS residual (both axes) of each flight, m.
    """

    accel: np.ndarray
    cov: np.ndarray
    n_points: int
    n_flights: int
    flight_rms: np.ndarray

    @property
    def g(self):
        """Magnitude, m/s^2."""
        return float(np.hypot(*self.accel))

    @property
    def g_err(self):
        """1-sigma error of the magnitude, m/s^2."""
        u = self.accel / self.g
        return float(np.sqrt(u @ self.cov @ u))

    @property
    def up(self):
        """Unit vector against gravity, shape (2,)."""
        return -self.accel / self.g

    @property
    def roll_rad(self):
        """Angle of "up" from the image's up axis, rad (counter-clockwise positive)."""
        u = self.up
        return float(np.arctan2(-u[0], u[1]))


def fit_gravity(flights, reject=4.0):
    """Fit one acceleration vector shared by many flights, dropping flights that do not fit.

    Parameters
    ----------
    flights : list of (t, p)
        As for :func:`fit_gravity_once`.
    reject : float
        A flight whose RMS residual exceeds ``reject`` times the median of all
        flights (a resting ball, two bounces taken as one) is dropped and the
        fit repeated.

    Returns
    -------
    GravityFit or None
    """
    flights = [(t, p) for t, p in flights if t.size >= 4]
    for _ in range(4):
        fit = fit_gravity_once(flights)
        if fit is None or len(flights) < 2:
            return fit
        rms = fit.flight_rms
        ref = max(float(np.median(rms)), 1e-9)
        keep = rms <= reject * ref
        if keep.all():
            return fit
        flights = [f for f, k in zip(flights, keep) if k]
    return fit_gravity_once(flights)


def fit_gravity_once(flights):
    """Fit one acceleration vector shared by many flights (each with its own start and velocity).

    Parameters
    ----------
    flights : list of (t, p)
        ``t`` shape (N_i,) in s, ``p`` shape (N_i, 2) in m (x right, y up); at
        least 4 points each.

    Returns
    -------
    GravityFit or None
        None without usable flights.
    """
    flights = [(t, p) for t, p in flights if t.size >= 4]
    if not flights:
        return None
    n = sum(t.size for t, _ in flights)
    nf = len(flights)
    A = np.zeros((n, 2 * nf + 1))
    yx = np.empty(n)
    yy = np.empty(n)
    row = 0
    for j, (t, p) in enumerate(flights):
        tau = t - t.mean()
        sl = slice(row, row + t.size)
        A[sl, 2 * j] = 1.0
        A[sl, 2 * j + 1] = tau
        A[sl, -1] = 0.5 * tau * tau
        yx[sl] = p[:, 0]
        yy[sl] = p[:, 1]
        row += t.size
    coef, *_ = np.linalg.lstsq(A, np.column_stack([yx, yy]), rcond=None)
    res = np.column_stack([yx, yy]) - A @ coef
    dof = max(n - A.shape[1], 1)
    var = (res * res).sum(axis=0) / dof
    inv = np.linalg.pinv(A.T @ A)
    acc = coef[-1]
    cov = np.diag(var * inv[-1, -1])
    rms = np.empty(nf)
    row = 0
    for j, (t, _) in enumerate(flights):
        r = res[row : row + t.size]
        rms[j] = np.sqrt(np.mean(r * r))
        row += t.size
    return GravityFit(accel=np.array(acc, dtype=float), cov=cov, n_points=int(n), n_flights=nf,
                      flight_rms=rms)
