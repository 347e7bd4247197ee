"""Files in, files out: the function behind ``ballmill restitution``."""

from __future__ import annotations

import os

from restitution.curves import save_curve
from restitution.fitting import DEFAULT_MODELS, fit_curve
from restitution.impacts import restitution
from restitution.tables import expand_track_paths, write_csv_atomic


def restitution_files(tracks, fps, px_per_m, out, *, curve=None, plot=None, table=None,
                      models=DEFAULT_MODELS, criterion="bic", force=False, **options):
    """Analyse tracks files and write the impacts table, and optionally curve, bins and plot.

    Parameters
    ----------
    tracks : sequence of path
        Tracks files (``.csv``/``.parquet``) or folders holding ``*track*`` files;
        each file is one drop-test video.
    fps, px_per_m : float
        Frame rate (Hz) and image scale (px/m).
    out : path
        Impacts CSV (design.md columns first).
    curve : path, optional
        Curve file (``ballmill.curve/1`` JSON) of the law chosen for e_n(v).
    plot : path, optional
        Figure of e_n against v with the fits and residuals (PNG).
    table : path, optional
        CSV of the e_n(v) table binned by impact speed, with the chosen law's values.
    models : sequence of str
        Laws to fit (see :mod:`restitution.fitting`).
    criterion : {"bic", "aic"}
        Choice among the laws.
    force : bool
        Replace outputs that exist.
    **options
        Passed to :func:`restitution.impacts.restitution` (``g_mps2``,
        ``gravity``, ``g_tolerance``, ``guard_intervals``, ``min_points``, ...).

    Returns
    -------
    dict
        ``impacts`` (the DataFrame), ``fit`` (CurveFit or None) and the paths written.

    Raises
    ------
    FileExistsError
        An output exists and ``force`` is false (nothing is written).
    """
    outputs = {"--out": out, "--curve": curve, "--plot": plot, "--table": table}
    for opt, path in outputs.items():
        if path is None:
            continue
        if os.path.exists(path) and not force:
            raise FileExistsError(f"{opt} {path}: exists; use --force to replace it")
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise FileNotFoundError(f"{opt} {path}: folder {folder} does not exist")
    paths = expand_track_paths(tracks)
    impacts = restitution(paths, fps, px_per_m, **options)
    fit = None
    if curve or plot or table:
        fit = fit_curve(impacts, models=models, criterion=criterion,
                        source={"tracks": [str(p) for p in paths], "fps": float(fps),
                                "px_per_m": float(px_per_m)})
    # everything is computed: now write, each file atomically
    written = {"impacts": impacts, "fit": fit, "out": write_csv_atomic(impacts, out)}
    if curve:
        save_curve(curve, fit.curve)
        written["curve"] = os.fspath(curve)
    if table:
        written["table"] = write_csv_atomic(fit.table, table)
    if plot:
        from restitution.plot import plot_fit

        written["plot"] = plot_fit(impacts, fit, plot)
    return written
