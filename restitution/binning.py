"""The e_n(v) (or e_t(v)) table: impacts binned by normal impact speed."""

from __future__ import annotations

import numpy as np
import pandas as pd


def _column_names(quantity):
    if quantity not in ("e_n", "e_t"):
        raise ValueError(f"quantity = {quantity!r}: must be 'e_n' or 'e_t'")
    return quantity, f"{quantity}_err"


def usable(impacts, quantity="e_n"):
    """Rows of ``impacts`` with a finite value, a positive error and a positive speed."""
    val, err = _column_names(quantity)
    for c in ("v_in_mps", val, err):
        if c not in impacts.columns:
            raise ValueError(f"impacts: column {c!r} missing (an impacts table from restitution() has it)")
    v = impacts["v_in_mps"].to_numpy(float)
    e = impacts[val].to_numpy(float)
    s = impacts[err].to_numpy(float)
    ok = np.isfinite(v) & np.isfinite(e) & np.isfinite(s) & (s > 0) & (v > 0)
    return impacts[ok]


def bin_impacts(impacts, edges=None, n_bins=8, quantity="e_n", trend=None):
    """Weighted means of the coefficient in bins of impact speed.

    Parameters
    ----------
    impacts : DataFrame
        Impacts table (``v_in_mps``, ``e_n``, ``e_n_err`` or the ``e_t`` pair).
    edges : array_like, optional
        Bin edges in m/s, increasing. Default: ``n_bins`` bins holding about the
        same number of impacts each.
    n_bins : int
        Number of bins when ``edges`` is not given (fewer if there are few impacts).
    quantity : {"e_n", "e_t"}
        Which coefficient.
    trend : callable, optional
        ``trend(v) -> value``, e.g. a fitted law: the scatter within a bin is
        then measured about it, so a steep e_n(v) does not count as scatter.

    Returns
    -------
    DataFrame
        One row per non-empty bin: ``v_lo_mps``, ``v_hi_mps``, ``v_mps``
        (weighted mean speed), the coefficient (inverse-variance weighted mean),
        its error ``<quantity>_err`` (1 sigma; inflated by the scatter within the
        bin when that exceeds the measurement errors), ``n``.
    """
    val, err = _column_names(quantity)
    d = usable(impacts, quantity)
    v = d["v_in_mps"].to_numpy(float)
    e = d[val].to_numpy(float)
    s = d[err].to_numpy(float)
    if v.size == 0:
        raise ValueError(f"impacts: no row with a finite {val}, {err} > 0 and v_in_mps > 0 to bin")
    if edges is None:
        nb = int(max(1, min(n_bins, v.size // 3)))
        edges = np.quantile(v, np.linspace(0, 1, nb + 1))
        edges[0] = np.nextafter(edges[0], -np.inf)
        edges = np.unique(edges)
    edges = np.asarray(edges, dtype=float)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError(f"edges = {edges.tolist()}: must be at least two increasing speeds (m/s)")
    which = np.searchsorted(edges, v, side="left") - 1
    rows = []
    for b in range(edges.size - 1):
        m = which == b
        if not np.any(m):
            continue
        w = 1.0 / s[m] ** 2
        mean = float(np.sum(w * e[m]) / np.sum(w))
        var = 1.0 / float(np.sum(w))
        if m.sum() > 1:
            r = e[m] - (mean if trend is None else np.asarray(trend(v[m]), dtype=float))
            if trend is not None:
                r = r - np.sum(w * r) / np.sum(w)
            chi2 = float(np.sum(w * r**2)) / (m.sum() - 1)
            var *= max(1.0, chi2)
        rows.append({
            "v_lo_mps": float(edges[b]), "v_hi_mps": float(edges[b + 1]),
            "v_mps": float(np.sum(w * v[m]) / np.sum(w)), val: mean, err: float(np.sqrt(var)),
            "n": int(m.sum()),
        })
    return pd.DataFrame(rows, columns=["v_lo_mps", "v_hi_mps", "v_mps", val, err, "n"])
