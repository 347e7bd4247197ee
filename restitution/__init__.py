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
:mod:`restitution.curves` (``curve_value``).
"""

from restitution.binning import bin_impacts
from restitution.curves import Curve, constant_curve, load_curve, make_curve, save_curve
from restitution.fitting import CurveFit, fit_curve
from restitution.impacts import restitution
from restitution.run import restitution_files

restitution_from_tracks = restitution

__all__ = [
    "Curve", "CurveFit", "bin_impacts", "constant_curve", "fit_curve", "load_curve", "make_curve",
    "restitution", "restitution_files", "save_curve",
]
