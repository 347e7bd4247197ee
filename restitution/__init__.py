"""ballmill: restitution coefficients from drop tests, e_n(v) laws and curve files.

Public functions
----------------
restitution(tracks, fps, px_per_m, ...) -> DataFrame
    One row per impact (design.md columns) from tracks tables or files.
fit_curve(impacts, models=..., criterion="bic") -> CurveFit
    Fit e_n(v) laws, choose one, return it as a curve (+ the binned table).
bin_impacts(impacts, edges=None, n_bins=8) -> DataFrame
    The e_n(v) table binned by impact speed.
load_curve(path) / save_curve(path, curve) / make_curve(model, params, ...)
    ``ballmill.curve/1`` files; ``Curve.evaluate``, ``Curve.covers``, ``Curve.to_kernel``.
restitution_files(tracks, fps, px_per_m, out, curve=..., plot=..., table=...)
    Files in, files out (the ``ballmill restitution`` command).

Numba-callable laws live in :mod:`restitution.models` (``evaluate``) and
:mod:`restitution.curves` (``curve_value``). Names are imported on first use,
so that ``import restitution.cli`` (the command line's help) stays light.
"""

import importlib

_WHERE = {
    "bin_impacts": "restitution.binning",
    "Curve": "restitution.curves",
    "constant_curve": "restitution.curves",
    "load_curve": "restitution.curves",
    "make_curve": "restitution.curves",
    "save_curve": "restitution.curves",
    "CurveFit": "restitution.fitting",
    "fit_curve": "restitution.fitting",
    "restitution": "restitution.impacts",
    "restitution_files": "restitution.run",
}
__all__ = sorted(_WHERE)


def __getattr__(name):
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module 'restitution' has no attribute {name!r}")
