"""A figure for a person: e_n against impact speed, fitted laws, residuals."""

from __future__ import annotations

import os

import numpy as np


def plot_fit(impacts, curve_fit, path, quantity="e_n", title=None):
    """Write a PNG (or any matplotlib format) of the measurements and the fits.

    Parameters
    ----------
    impacts : DataFrame
        Impacts table (``v_in_mps``, the coefficient and its ``_err`` column).
    curve_fit : restitution.fitting.CurveFit
        Result of :func:`restitution.fitting.fit_curve`.
    path : str or os.PathLike
        Output file; written through a temporary file renamed at the end.
    quantity : {"e_n", "e_t"}
        Which coefficient.
    title : str, optional
        Figure title.

    Returns
    -------
    str
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from restitution.binning import usable

    d = usable(impacts, quantity)
    v = d["v_in_mps"].to_numpy(float)
    e = d[quantity].to_numpy(float)
    s = d[f"{quantity}_err"].to_numpy(float)
    chosen = next(f for f in curve_fit.fits if f.label == curve_fit.chosen)
    fig, (ax, axr) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1.3]})
    ax.errorbar(v, e, yerr=s, fmt="o", ms=3, color="0.55", ecolor="0.75", lw=0.8,
                label=f"impacts ({v.size})", zorder=2)
    tab = curve_fit.table
    if tab is not None and len(tab):
        ax.errorbar(tab["v_mps"], tab[quantity], yerr=tab[f"{quantity}_err"], fmt="s", ms=6,
                    color="k", mfc="white", capsize=3, label="binned", zorder=4)
    lo, hi = float(v.min()), float(v.max())
    grid = np.geomspace(lo * 0.8, hi * 1.2, 300) if lo > 0 else np.linspace(0, hi * 1.2, 300)
    crit = curve_fit.criterion
    for f in curve_fit.fits:
        if not f:
            continue
        best = f.label == curve_fit.chosen
        ax.plot(grid, f.evaluate(grid), lw=2.4 if best else 1.0, ls="-" if best else "--",
                label=f"{f.label} ({crit.upper()} {getattr(f, crit):.1f})" + (" - chosen" if best else ""),
                zorder=5 if best else 3)
    ax.set_ylabel(quantity)
    ax.set_xscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(title or f"{quantity} against normal impact speed")
    res = e - chosen.evaluate(v)
    axr.axhline(0, color="k", lw=0.8)
    axr.errorbar(v, res, yerr=s, fmt="o", ms=3, color="0.4", ecolor="0.75", lw=0.8)
    axr.set_xlabel("normal impact speed v_in (m/s)")
    axr.set_ylabel(f"residual ({curve_fit.chosen})")
    axr.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    from restitution.tables import atomic_write

    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120), os.path.splitext(os.fspath(path))[1] or ".png")
    finally:
        plt.close(fig)
