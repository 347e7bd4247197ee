"""Fits of e_n(v) laws to measured impacts, chosen by an information criterion.

Each law of :mod:`restitution.models` is fitted to the individual impacts
(speed ``v_in_mps``, value ``e_n``, 1-sigma ``e_n_err``) by weighted least
squares. Real impacts scatter more than their measurement errors (surface
spots, small spin, plate modes), so every law gets an intrinsic scatter
``s``: the weights are ``1 / (err^2 + s^2)`` with ``s`` set so that the
reduced chi-square is 1 (``s = 0`` when the errors already explain the
scatter). Laws are compared by AIC or BIC computed from the Gaussian
likelihood with these weights (``s`` counts as a parameter when it is
non-zero); parameter errors come from the Jacobian at the optimum.

Fitted laws (``label``: curve model and parameters):

* ``constant``: ``value``;
* ``power``: ``v_c_mps``, ``p``;
* ``viscoelastic``: ``beta_v``;
* ``thornton``: ``v_y_mps`` with ``e_el = 1``;
* ``thornton+e_el``: ``v_y_mps`` and ``e_el``;
* ``exponential``: ``e0``, ``e_inf``, ``v_star_mps`` (not fitted by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import brentq, least_squares

from restitution.binning import bin_impacts, usable
from restitution.curves import make_curve
from restitution.models import MODEL_IDS, PARAM_NAMES, evaluate_array

DEFAULT_MODELS = ("constant", "power", "viscoelastic", "thornton", "thornton+e_el")
ALL_MODELS = DEFAULT_MODELS + ("exponential",)
CRITERIA = ("bic", "aic")
#: Laws that may be evaluated beyond the measured speeds (physics.md 2.4).
PHYSICAL = ("viscoelastic", "thornton")


@dataclass(frozen=True)
class ModelFit:
    """Result of fitting one law.

    Attributes
    ----------
    label : str
        Fit name (see module docstring).
    model : str
        Curve-file model name.
    params, param_err : dict
        Parameters (SI) and their 1-sigma errors.
    n, k : int
        Impacts used; parameters counted for the criteria (incl. ``s``).
    scatter : float
        Intrinsic scatter ``s`` added to the errors.
    chi2 : float
        Chi-square with the measurement errors alone.
    aic, bic : float
        Criteria (lower is better).
    success : bool
        False if the fit failed; ``message`` says why.
    """

    label: str
    model: str
    params: dict
    param_err: dict
    n: int
    k: int
    scatter: float
    chi2: float
    aic: float
    bic: float
    success: bool = True
    message: str = ""

    def __bool__(self):
        return self.success

    def evaluate(self, v_mps):
        """The fitted law at speeds ``v_mps`` (m/s)."""
        mid = MODEL_IDS[self.model]
        return evaluate_array(mid, [self.params[n] for n in PARAM_NAMES[mid]], v_mps)


@dataclass(frozen=True)
class CurveFit:
    """All fits of one call and the chosen one.

    Attributes
    ----------
    curve : restitution.curves.Curve
        The chosen law as a curve (``table`` = the binned measurements).
    chosen : str
        Label of the chosen fit.
    criterion : str
        ``"bic"`` or ``"aic"``.
    fits : list of ModelFit
        Every law tried, failed ones included.
    table : DataFrame
        The binned table (:func:`restitution.binning.bin_impacts`) with the
        chosen law's value at each bin speed (column ``<quantity>_fit``).
    """

    curve: object
    chosen: str
    criterion: str
    fits: list = field(default_factory=list)
    table: pd.DataFrame | None = None

    def summary(self):
        """One row per law: label, parameters, errors, scatter, criteria, delta to the best."""
        rows = []
        best = min((getattr(f, self.criterion) for f in self.fits if f), default=np.nan)
        for f in self.fits:
            rows.append({
                "label": f.label, "success": f.success,
                "params": ", ".join(f"{k}={v:.5g}±{f.param_err.get(k, np.nan):.2g}" for k, v in f.params.items()),
                "scatter": f.scatter, "chi2": f.chi2, "n": f.n, "k": f.k, "aic": f.aic, "bic": f.bic,
                f"delta_{self.criterion}": getattr(f, self.criterion) - best if f else np.nan,
                "chosen": f.label == self.chosen, "message": f.message,
            })
        return pd.DataFrame(rows)


# --------------------------------------------------------------------------- laws in fit form


def _spec(label):
    """(curve model, fit-parameter names, bounds, to_params(x) -> dict, starts(v, e) -> list of x)."""
    if label == "constant":
        return ("constant", ("value",), ([0.0], [1.0]), lambda x: {"value": x[0]},
                lambda v, e: [[float(np.clip(np.median(e), 0, 1))]])
    if label == "power":
        # fitted as min(1, A v^-p) (A = v_c^p) which stays well posed as p -> 0
        def to_params(x):
            a, p = x
            return {"v_c_mps": float(math.exp(math.log(a) / p)), "p": float(p)}

        return ("power", ("A", "p"), ([1e-3, 5e-3], [10.0, 3.0]), to_params,
                lambda v, e: [[float(np.clip(np.median(e), 0.01, 1)), 0.05], [0.9, 0.3], [0.7, 0.1]])
    if label == "viscoelastic":
        def starts(v, e):
            b = float(np.median((1 - np.clip(e, 0, 0.999)) / (1.15345 * v**0.2)))
            return [[max(b, 1e-4)], [0.05], [0.5]]

        return ("viscoelastic", ("beta_v",), ([0.0], [100.0]), lambda x: {"beta_v": x[0]}, starts)
    if label == "thornton":
        def starts(v, e):
            vy = float(np.median(v * (np.clip(e, 0.05, 1) / 1.185) ** 4))
            return [[max(vy, 1e-5)], [0.01], [0.3]]

        return ("thornton", ("v_y_mps",), ([1e-7], [1e3]), lambda x: {"v_y_mps": x[0], "e_el": 1.0}, starts)
    if label == "thornton+e_el":
        def starts(v, e):
            vy = float(np.median(v * (np.clip(e, 0.05, 1) / 1.185) ** 4))
            return [[max(vy, 1e-5), 1.0], [0.01, 0.95], [0.3, 0.9], [float(np.min(v)) * 0.5, 0.9]]

        return ("thornton", ("v_y_mps", "e_el"), ([1e-7, 1e-3], [1e3, 1.0]),
                lambda x: {"v_y_mps": x[0], "e_el": x[1]}, starts)
    if label == "exponential":
        def starts(v, e):
            return [[float(np.max(e)), float(np.min(e)), float(np.median(v))]]

        return ("exponential", ("e0", "e_inf", "v_star_mps"), ([0, 0, 1e-4], [1, 1, 1e3]),
                lambda x: {"e0": x[0], "e_inf": x[1], "v_star_mps": x[2]}, starts)
    raise ValueError(f"models: {label!r} is not a law that can be fitted; allowed: {', '.join(ALL_MODELS)}")


def _law(model, params):
    mid = MODEL_IDS[model]
    vec = [params[n] for n in PARAM_NAMES[mid]]
    return lambda v: evaluate_array(mid, vec, v)


def _fit_one(label, v, e, s):
    model, names, bounds, to_params, starts = _spec(label)
    lo, hi = np.array(bounds[0], float), np.array(bounds[1], float)

    def predict(x):
        return _law(model, to_params(x))(v)

    def solve(sig):
        best = None
        for x0 in starts(v, e):
            x0 = np.clip(np.array(x0, float), lo + 1e-12 * (hi - lo), hi - 1e-12 * (hi - lo))
            try:
                r = least_squares(lambda x: (predict(x) - e) / sig, x0, bounds=(lo, hi), x_scale="jac")
            except ValueError:
                continue
            if best is None or r.cost < best.cost:
                best = r
        return best

    scatter = 0.0
    res = solve(s)
    if res is None:
        return _failed(label, model, v.size, "no start value gave a fit")
    dof = v.size - len(names)
    for _ in range(4):  # intrinsic scatter so that chi2 / dof = 1
        r = predict(res.x) - e
        if dof <= 0 or np.sum((r / np.sqrt(s**2 + scatter**2)) ** 2) <= dof * (1 + 1e-6):
            break
        f = lambda q: np.sum(r**2 / (s**2 + q * q)) - dof  # noqa: E731
        top = float(np.max(np.abs(r))) * math.sqrt(v.size) + 1e-12
        scatter = brentq(f, 0.0, top) if f(0.0) > 0 else 0.0
        res = solve(np.sqrt(s**2 + scatter**2))
    sig = np.sqrt(s**2 + scatter**2)
    r = predict(res.x) - e
    chi2 = float(np.sum((r / s) ** 2))
    k = len(names) + (1 if scatter > 0 else 0)
    m2lnl = float(np.sum((r / sig) ** 2 + np.log(2 * math.pi * sig**2)))
    n = v.size
    # parameter errors: Jacobian of the fit parameters, then to curve parameters
    J = res.jac
    try:
        cov_x = np.linalg.pinv(J.T @ J)
    except np.linalg.LinAlgError:
        cov_x = np.full((len(names), len(names)), np.nan)
    params = to_params(res.x)
    err = _param_errors(to_params, res.x, cov_x, lo, hi)
    return ModelFit(label=label, model=model, params={k_: float(v_) for k_, v_ in params.items()},
                    param_err=err, n=n, k=k, scatter=float(scatter), chi2=chi2,
                    aic=m2lnl + 2 * k, bic=m2lnl + k * math.log(n), success=bool(res.success),
                    message="" if res.success else str(res.message))


def _param_errors(to_params, x, cov_x, lo, hi):
    """1-sigma errors of the curve parameters by a numerical Jacobian of ``to_params``."""
    p0 = to_params(x)
    keys = list(p0)
    grad = np.zeros((len(keys), x.size))
    for j in range(x.size):
        h = 1e-6 * max(abs(x[j]), 1e-6)
        xp = x.copy()
        xm = x.copy()
        xp[j] = min(x[j] + h, hi[j])
        xm[j] = max(x[j] - h, lo[j])
        if xp[j] == xm[j]:
            continue
        pp, pm = to_params(xp), to_params(xm)
        for i, k in enumerate(keys):
            grad[i, j] = (pp[k] - pm[k]) / (xp[j] - xm[j])
    cov = grad @ cov_x @ grad.T
    return {k: float(np.sqrt(max(cov[i, i], 0.0))) for i, k in enumerate(keys)}


def _failed(label, model, n, msg):
    return ModelFit(label=label, model=model, params={}, param_err={}, n=n, k=0, scatter=np.nan,
                    chi2=np.nan, aic=np.inf, bic=np.inf, success=False, message=msg)


# --------------------------------------------------------------------------- public


def fit_curve(impacts, models=DEFAULT_MODELS, criterion="bic", quantity="e_n", pair="ball-plate",
              bins=None, n_bins=8, source=None):
    """Fit e_n(v) laws to impacts and return the best as a curve.

    Parameters
    ----------
    impacts : DataFrame or path
        Impacts table (``v_in_mps``, ``e_n``, ``e_n_err``; for ``quantity="e_t"``
        the columns ``e_t``, ``e_t_err``), or its CSV file.
    models : sequence of str
        Laws to try (labels of the module docstring). ``e_t`` curves are
        fitted with ``constant`` only unless given.
    criterion : {"bic", "aic"}
        Information criterion for the choice (lower wins).
    quantity : {"e_n", "e_t"}
        Which coefficient.
    pair : str
        Written into the curve (``"ball-plate"``).
    bins : array_like, optional
        Speed bin edges (m/s) of the table; default equal-count bins.
    n_bins : int
        Number of bins without ``bins``.
    source : dict, optional
        Extra provenance for the curve's ``source``.

    Returns
    -------
    CurveFit

    Raises
    ------
    ValueError
        Unknown law or criterion, or fewer usable impacts than parameters.
    """
    if isinstance(impacts, (str, bytes)) or hasattr(impacts, "__fspath__"):
        impacts = pd.read_csv(impacts)
    if criterion not in CRITERIA:
        raise ValueError(f"criterion = {criterion!r}: must be one of {', '.join(CRITERIA)}")
    if quantity == "e_t" and tuple(models) == DEFAULT_MODELS:
        models = ("constant",)
    models = tuple(models)
    for m in models:
        _spec(m)
    d = usable(impacts, quantity)
    v = d["v_in_mps"].to_numpy(float)
    e = d[quantity].to_numpy(float)
    s = d[f"{quantity}_err"].to_numpy(float)
    if v.size < 2:
        raise ValueError(
            f"impacts: {v.size} usable {quantity} value(s); a fit needs at least 2 "
            f"(rows need finite {quantity}, {quantity}_err > 0, v_in_mps > 0)"
        )
    if quantity == "e_t":
        e_bounds_ok = np.all(np.abs(e) <= 1)
        if not e_bounds_ok:
            e = np.clip(e, -1, 1)
    fits = []
    for label in models:
        n_par = len(_spec(label)[1])
        if v.size <= n_par:
            fits.append(_failed(label, _spec(label)[0], v.size, f"{v.size} impacts for {n_par} parameters"))
            continue
        if quantity == "e_t" and label != "constant":
            fits.append(_failed(label, _spec(label)[0], v.size, "e_t is fitted with a constant only"))
            continue
        fits.append(_fit_one(label, v, e, s) if quantity == "e_n" else _fit_constant_et(v, e, s))
    good = [f for f in fits if f]
    if not good:
        raise ValueError(f"impacts: no law could be fitted ({'; '.join(f'{f.label}: {f.message}' for f in fits)})")
    best = min(good, key=lambda f: getattr(f, criterion))
    table = bin_impacts(d, edges=bins, n_bins=n_bins, quantity=quantity, trend=best.evaluate)
    table[f"{quantity}_fit"] = best.evaluate(table["v_mps"].to_numpy())
    src = {
        "created_by": "ballmill restitution", "impacts": int(v.size), "fit": best.label,
        "criterion": criterion, "param_err": best.param_err, "scatter": best.scatter,
        "scores": {f.label: (getattr(f, criterion) if f else None) for f in fits},
    }
    if source:
        src.update(source)
    curve = make_curve(
        best.model, best.params, quantity=quantity, pair=pair,
        v_range_mps=(float(v.min()), float(v.max())),
        extrapolation="model" if best.model in PHYSICAL else "clamp",
        table={"v_mps": table["v_mps"], "value": np.clip(table[quantity], -1 if quantity == "e_t" else 0, 1),
               "err": table[f"{quantity}_err"]},
        source=src,
    )
    return CurveFit(curve=curve, chosen=best.label, criterion=criterion, fits=fits, table=table)


def _fit_constant_et(v, e, s):
    """Weighted mean e_t with intrinsic scatter (e_t may be negative, so no [0, 1] bound)."""
    w = 1.0 / s**2
    mean = float(np.sum(w * e) / np.sum(w))
    dof = v.size - 1
    r = e - mean
    scatter = 0.0
    if dof > 0 and np.sum(w * r * r) > dof:
        scatter = brentq(lambda q: np.sum(r * r / (s**2 + q * q)) - dof, 0.0, float(np.max(np.abs(r))) * v.size)
        w = 1.0 / (s**2 + scatter**2)
        mean = float(np.sum(w * e) / np.sum(w))
    sig = np.sqrt(s**2 + scatter**2)
    r = e - mean
    m2lnl = float(np.sum((r / sig) ** 2 + np.log(2 * math.pi * sig**2)))
    k = 1 + (1 if scatter > 0 else 0)
    return ModelFit(label="constant", model="constant", params={"value": mean},
                    param_err={"value": float(1 / np.sqrt(np.sum(w)))}, n=v.size, k=k,
                    scatter=float(scatter), chi2=float(np.sum((r / s) ** 2)),
                    aic=m2lnl + 2 * k, bic=m2lnl + k * math.log(v.size))
