"""Which of two fits of one ball explains the image better, judged on the same pixels.

:func:`tracking.refine.fit_disks` reports the rms of a fit over the pixels of
its own edge band, Tukey-weighted: pixels the model cannot explain get no
weight.  Two fits of one ball started at different places (a prediction and
a detection) have different bands and different weights, so their rms values
are not comparable: a fit caught next to the ball (its band half on the ball,
the disagreeing pixels weighted out) can report a lower rms than the fit on
the ball.  This happens to a silhouette just after a bounce, when the
prediction still lies at the plate.

:func:`common_rms` evaluates both parameter sets, unweighted, on one pixel
set: the union of the two edge bands (``inner_frac * r`` to ``r + outer`` of
each centre) less the inside of either inner circle (a highlight there is in
neither model), less the pixels below the plate line.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .refine import _NO_PLATE, _NP, _eval, _plate_array


@njit(cache=True)
def _common_rms_kernel(img, scale, plate, pa, xa0, ya0, pb, xb0, yb0, inner_frac, outer, shaded, out):
    """Unweighted rms of the models ``pa`` and ``pb`` over the union of their bands (see module notes).

    ``xa0, ya0`` (``xb0, yb0``) are the reference point of ``pa``'s (``pb``'s) background
    gradient (the fit's start).  Writes ``out[0], out[1]`` (rms in scaled units) and
    ``out[2]`` (the number of pixels); both rms are NaN if no pixel qualifies.
    """
    h, w = img.shape
    jm = np.empty((1, _NP))
    roa = pa[2] + outer
    rob = pb[2] + outer
    ria = inner_frac * pa[2]
    rib = inner_frac * pb[2]
    x_lo = max(0, int(math.floor(min(pa[0] - roa, pb[0] - rob))))
    x_hi = min(w - 1, int(math.ceil(max(pa[0] + roa, pb[0] + rob))))
    y_lo = max(0, int(math.floor(min(pa[1] - roa, pb[1] - rob))))
    y_hi = min(h - 1, int(math.ceil(max(pa[1] + roa, pb[1] + rob))))
    sa = 0.0
    sb = 0.0
    n = 0
    for y in range(y_lo, y_hi + 1):
        for x in range(x_lo, x_hi + 1):
            if plate[0] != 0.0 and y > plate[1] + plate[2] * x - 0.5:
                continue
            da = math.hypot(x - pa[0], y - pa[1])
            db = math.hypot(x - pb[0], y - pb[1])
            if da < ria or db < rib:
                continue
            if da > roa and db > rob:
                continue
            v = img[y, x] * scale
            ea = v - _eval(pa, float(x), float(y), xa0, ya0, shaded, jm, 0, False)
            eb = v - _eval(pb, float(x), float(y), xb0, yb0, shaded, jm, 0, False)
            sa += ea * ea
            sb += eb * eb
            n += 1
    if n == 0:
        out[0] = np.nan
        out[1] = np.nan
    else:
        out[0] = math.sqrt(sa / n)
        out[1] = math.sqrt(sb / n)
    out[2] = n


def common_rms(frame: np.ndarray, params_a: np.ndarray, start_a, params_b: np.ndarray, start_b, *,
               scale: float = 1.0, plate_line=None, inner_frac: float = 0.5, outer_px: float = 3.0,
               model: str = "flat") -> tuple[float, float, int]:
    """Rms of two fits of one ball on the same pixels, unweighted.

    Parameters
    ----------
    frame : ndarray, shape (H, W)
        The frame both fits were made on.
    params_a, params_b : ndarray, shape (12,)
        Full disk-model parameters of each fit (``fit_disks(..., return_params=True)``).
    start_a, start_b : (x_px, y_px)
        Each fit's start: the reference point of its background gradient [px].
    scale : float
        Multiplies sample values (as in the fits).
    plate_line : (y0_px, slope), optional
        Pixels below it are left out (the mirror image in the plate).
    inner_frac, outer_px : float
        The band of each fit: from ``inner_frac * r`` to ``r + outer_px`` [px].
    model : {"flat", "shaded"}
        The model both parameter sets belong to.

    Returns
    -------
    rms_a, rms_b : float
        Rms of each model's residuals over the common pixels (in units of ``scale``).
    n_pix : int
        Pixels compared.
    """
    pa = np.ascontiguousarray(params_a, dtype=np.float64)
    pb = np.ascontiguousarray(params_b, dtype=np.float64)
    if pa.shape != (_NP,) or pb.shape != (_NP,):
        raise ValueError(f"params of shapes {pa.shape} and {pb.shape}: need ({_NP},) each")
    if model not in ("flat", "shaded"):
        raise ValueError(f"model = {model!r}: must be 'flat' or 'shaded'")
    plate = _NO_PLATE if plate_line is None else _plate_array(plate_line)
    out = np.empty(3)
    _common_rms_kernel(frame, float(scale), plate, pa, float(start_a[0]), float(start_a[1]), pb,
                       float(start_b[0]), float(start_b[1]), float(inner_frac), float(outer_px),
                       model == "shaded", out)
    return float(out[0]), float(out[1]), int(out[2])


__all__ = ["common_rms"]
