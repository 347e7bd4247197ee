"""Calibration by a response surface: how the observed speed quantiles change with a parameter.

A single tracked video is one realisation of a chaotic charge, and so is every simulator run,
so the distance of one run to the video never reaches zero and its minimum over a noisy search
lands wherever the noise puts it. Here the runs are used differently:

1. every run (parameter value ``x_i``, one seed) is reduced to the quantiles ``q_i(p)`` of the
   in-plane speeds of the balls the camera sees, at probabilities ``p`` in a trimmed range
   (default 0.02 .. 0.5: the slow half of the distribution, where a tracker loses few balls;
   it loses fast ones, whose tracks break);
2. a polynomial in ``x`` (default cubic) is fitted, by least squares over all runs, to every
   quantile: ``Q(x, p)``, the expected observation at ``x`` with the seed noise averaged out;
3. the estimate is the ``x`` that minimises the trimmed quantile distance
   ``D(x) = mean_p |q_obs(p) - Q(x, p)|`` (m/s) to the tracked video's quantiles (a dense grid,
   then scipy's bounded scalar search around its best point);
4. the uncertainty is measured, not assumed: every run in turn plays the experiment, the
   surface is refitted without it and its parameter is estimated (leave-one-out). The errors of
   the runs near the estimate give ``sigma`` (root mean square, so a bias counts too) and the
   interval ``best +- 2 sigma``. This includes the chaos of a single experiment of that length,
   which a distance-within-noise rule over replicate means leaves out.

The observation need not be speed quantiles: any vector of summary statistics per run works
(simulated method of moments). With several statistics of different units and noise, e.g. the
tangential share kept at drum-wall impacts (:mod:`compare.wall_impacts`) stacked with speed
quantiles, each is scaled by its own seed noise, measured as the RMS residual of the runs about
the fitted surface (:func:`residual_scale`), and the distance is the mean squared scaled
deviation (:func:`scaled_distance`); the leave-one-out estimates then rescale from the reduced fit.

The functions here are pure numpy on arrays; :mod:`compare.calibrate` runs the simulations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DEFAULT_P", "Response", "speed_quantiles", "quantile_distance", "scaled_distance",
           "fit_response", "residual_scale", "estimate", "cross_validate", "cv_interval"]

#: Probabilities at which speed distributions are compared (the slow half, see the module).
DEFAULT_P = np.linspace(0.02, 0.5, 25)


def speed_quantiles(speeds, p=DEFAULT_P) -> np.ndarray:
    """Quantiles of a speed sample.

    Parameters
    ----------
    speeds : array_like, shape (n,)
        Speeds, m/s (non-finite values are dropped).
    p : array_like, shape (P,)
        Probabilities in [0, 1].

    Returns
    -------
    ndarray, shape (P,)
        Quantiles, m/s (linear interpolation between order statistics).
    """
    v = np.asarray(speeds, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size < 2:
        raise ValueError(f"speeds: need at least 2 finite speeds, got {v.size}")
    return np.quantile(v, np.asarray(p, dtype=np.float64))


def quantile_distance(q_a, q_b) -> np.ndarray:
    """Trimmed quantile distance: the mean over p of ``|q_a(p) - q_b(p)|``, m/s.

    Over the full range p = 0 .. 1 (densely sampled) this is the 1-Wasserstein distance; over a
    part of it, the W1 of the two distributions' middle parts.

    Parameters
    ----------
    q_a, q_b : array_like, shape (..., P)
        Quantiles at the same probabilities, m/s; broadcast against each other.

    Returns
    -------
    ndarray, shape (...)
    """
    return np.mean(np.abs(np.asarray(q_a, float) - np.asarray(q_b, float)), axis=-1)


def scaled_distance(q_a, q_b, scale) -> np.ndarray:
    """Mean squared deviation of two statistic vectors, each component in units of its noise.

    Parameters
    ----------
    q_a, q_b : array_like, shape (..., P)
        Statistics (any units, the same per component); broadcast against each other.
    scale : array_like, shape (P,)
        Noise of every component, same units as it (> 0), e.g. :func:`residual_scale`.

    Returns
    -------
    ndarray, shape (...)
        ``mean_j ((q_a[j] - q_b[j]) / scale[j])**2`` (dimensionless).
    """
    sc = np.asarray(scale, dtype=np.float64)
    if not np.all(np.isfinite(sc) & (sc > 0)):
        raise ValueError(f"scale: every component's noise must be finite and > 0, got {sc}")
    return np.mean(((np.asarray(q_a, float) - np.asarray(q_b, float)) / sc) ** 2, axis=-1)


@dataclass(frozen=True)
class Response:
    """Fitted response surface ``Q(x, p)``: one polynomial in ``x`` per probability.

    Attributes
    ----------
    lo, hi : float
        Parameter range; the polynomial variable is ``u = (2 x - lo - hi) / (hi - lo)`` in [-1, 1].
    coef : ndarray, shape (degree + 1, P)
        Coefficients of ``u**0 .. u**degree`` for every probability, m/s.
    """

    lo: float
    hi: float
    coef: np.ndarray

    @property
    def degree(self) -> int:
        return self.coef.shape[0] - 1

    def _basis(self, x) -> np.ndarray:
        u = (2.0 * np.asarray(x, dtype=np.float64) - self.lo - self.hi) / (self.hi - self.lo)
        return u[..., None] ** np.arange(self.degree + 1)

    def predict(self, x) -> np.ndarray:
        """Expected quantiles at parameter values ``x`` (shape (...)); returns (..., P), m/s."""
        return self._basis(x) @ self.coef


def fit_response(x, q, lo: float, hi: float, degree: int = 3) -> Response:
    """Least-squares polynomial fit of every quantile against the parameter.

    Parameters
    ----------
    x : array_like, shape (n,)
        Parameter value of every run.
    q : array_like, shape (n, P)
        Speed quantiles of every run, m/s.
    lo, hi : float
        Parameter range (sets the scaling of the polynomial variable).
    degree : int
        Polynomial degree; needs more than ``degree`` distinct values of ``x``.

    Returns
    -------
    Response
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] != x.size:
        raise ValueError(f"q: need shape (n, P) with n = {x.size} runs, got {q.shape}")
    if int(degree) != degree or degree < 1:
        raise ValueError(f"degree = {degree!r}: must be an integer >= 1")
    if np.unique(x).size <= degree:
        raise ValueError(f"degree {degree}: needs at least {degree + 1} distinct parameter values, "
                         f"got {np.unique(x).size}")
    if not hi > lo:
        raise ValueError(f"lo = {lo}, hi = {hi}: need lo < hi")
    resp = Response(float(lo), float(hi), np.zeros((int(degree) + 1, q.shape[1])))
    coef, *_ = np.linalg.lstsq(resp._basis(x), q, rcond=None)
    return Response(float(lo), float(hi), coef)


def residual_scale(resp: Response, x, q) -> np.ndarray:
    """Seed noise of every statistic: the RMS residual of the runs about the fitted surface.

    Parameters
    ----------
    resp : Response
        Surface fitted to ``x, q``.
    x : array_like, shape (n,)
        Parameter value of every run.
    q : array_like, shape (n, P)
        Statistics of every run.

    Returns
    -------
    ndarray, shape (P,)
        ``sqrt(sum of squared residuals / (n - degree - 1))`` per component (same units as it),
        floored at 1e-12 times the largest so that a noiseless component cannot divide by zero.
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    q = np.asarray(q, dtype=np.float64)
    dof = x.size - resp.degree - 1
    if dof < 1:
        raise ValueError(f"residual_scale: {x.size} runs leave no degree of freedom for a degree-{resp.degree} "
                         f"surface; need at least {resp.degree + 2}")
    s = np.sqrt(np.sum((q - resp.predict(x)) ** 2, axis=0) / dof)
    return np.maximum(s, 1e-12 * max(float(s.max()), 1e-300))


def estimate(resp: Response, q_obs, n_dense: int = 401, scale=None) -> tuple[float, float]:
    """Parameter value whose expected statistics are nearest the observed ones.

    Parameters
    ----------
    resp : Response
    q_obs : array_like, shape (P,)
        Observed statistics (quantiles, m/s, for the default distance).
    n_dense : int
        Points of the dense grid over [lo, hi] that brackets the minimum.
    scale : array_like, shape (P,), optional
        Noise of every component: the distance is then :func:`scaled_distance` instead of
        the trimmed quantile distance :func:`quantile_distance`.

    Returns
    -------
    (x_best, distance) : floats
        The minimiser and ``D(x_best)`` (m/s, or dimensionless with ``scale``).
    """
    from scipy.optimize import minimize_scalar

    q_obs = np.asarray(q_obs, dtype=np.float64)

    def dist(pred):
        return quantile_distance(pred, q_obs) if scale is None else scaled_distance(pred, q_obs, scale)

    grid = np.linspace(resp.lo, resp.hi, int(n_dense))
    d = dist(resp.predict(grid))
    i = int(np.argmin(d))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    if b > a:
        r = minimize_scalar(lambda v: float(dist(resp.predict(v))), bounds=(a, b),
                            method="bounded", options={"xatol": 1e-6 * (resp.hi - resp.lo)})
        if r.fun <= d[i]:
            return float(r.x), float(r.fun)
    return float(grid[i]), float(d[i])


def cross_validate(x, q, lo: float, hi: float, degree: int = 3, scaled: bool = False) -> np.ndarray:
    """Leave-one-out estimates: each run plays the experiment against a surface fitted without it.

    Parameters
    ----------
    x, q, lo, hi, degree :
        As in :func:`fit_response`.
    scaled : bool
        Estimate with :func:`scaled_distance`, the noise taken from the reduced fit
        (:func:`residual_scale`), as :func:`compare.calibrate.calibrate` does with several
        statistics; otherwise with the trimmed quantile distance.

    Returns
    -------
    ndarray, shape (n,)
        The estimate of every run's parameter value (NaN where the reduced fit is impossible).
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    q = np.asarray(q, dtype=np.float64)
    out = np.full(x.size, np.nan)
    for i in range(x.size):
        keep = np.arange(x.size) != i
        if np.unique(x[keep]).size <= degree:
            continue
        resp = fit_response(x[keep], q[keep], lo, hi, degree)
        scale = residual_scale(resp, x[keep], q[keep]) if scaled else None
        out[i] = estimate(resp, q[i], scale=scale)[0]
    return out


def cv_interval(best: float, x, x_cv, lo: float, hi: float, *, window: float | None = None,
                k: float = 2.0) -> dict:
    """Interval ``best +- k sigma`` from the leave-one-out errors of the runs near ``best``.

    Parameters
    ----------
    best : float
        The estimate.
    x, x_cv : array_like, shape (n,)
        True parameter value of every run and its leave-one-out estimate.
    lo, hi : float
        Parameter bounds (the interval is clipped to them).
    window : float, optional
        Runs with ``|x - best| <= window`` count; default: the two distinct values of ``x``
        nearest ``best`` on each side (at least one value on each side when there is one).
    k : float
        Width in sigmas.

    Returns
    -------
    dict
        ``interval`` [lo, hi], ``sigma`` (RMS error of the runs used), ``bias`` (their mean
        error, estimate minus truth), ``n_runs``, ``x_used`` (the parameter values used).
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    err = np.asarray(x_cv, dtype=np.float64).ravel() - x
    ok = np.isfinite(err)
    xs = np.unique(x[ok])
    if xs.size == 0:
        raise ValueError("cv_interval: no finite leave-one-out estimate")
    if window is None:
        below = xs[xs <= best][-2:]
        above = xs[xs > best][:2]
        used = np.concatenate([below, above])
    else:
        used = xs[np.abs(xs - best) <= window]
        if used.size == 0:
            used = xs[[int(np.argmin(np.abs(xs - best)))]]
    sel = ok & np.isin(x, used)
    e = err[sel]
    sigma = float(np.sqrt(np.mean(e**2)))
    return {"interval": [float(max(lo, best - k * sigma)), float(min(hi, best + k * sigma))],
            "sigma": sigma, "bias": float(np.mean(e)), "n_runs": int(e.size),
            "x_used": [float(v) for v in used]}
