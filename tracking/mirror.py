"""Does a ball mirror the plate it bounces on: the brightness its lower half shows beyond the shading.

A polished ball above a polished plate shows the plate in its lower half (the
half on the plate's side of the line through its centre parallel to the plate):
a reflected view ray that leaves the ball downwards meets the plate.  That band
is brighter (or darker) than the shading model of :mod:`tracking.refine` (a
function of the light direction alone) can describe, and its reach in from the
lower limb depends on the ball's height (just inside the limb the grazing
reflections pass over the plate's far edge to the wall behind when the ball is
high).  A fit that takes it in tilts the shading and reads the centre high.

:func:`plate_side_residual` measures it on a fit that kept it out
(``fit_disks(lower_rim_px=...)``): the mean residual, data minus model, of the
pixels it left out, the lower half's band from ``inner_frac r`` to
``r - lower_rim_px``.  A ball that mirrors the plate leaves a residual there
several times the fit's own rms; a ball whose lower half the model describes
(no reflection, or a rendering with the model's own shading) about none.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .refine import _NP, _eval


@njit(cache=True)
def _plate_side_residual(img, scale, p, plate, sectors, inner_frac, lower_in):
    """(sum of residuals, pixels) over the left-out lower band of the fit ``p``."""
    n_sec = sectors.shape[0]
    h, w = img.shape
    cx, cy, r = p[0], p[1], p[2]
    x_lo = max(0, int(math.floor(cx - r)))
    x_hi = min(w - 1, int(math.ceil(cx + r)))
    y_lo = max(0, int(math.floor(cy)))
    y_hi = min(h - 1, int(math.ceil(cy + r)))
    ri = inner_frac * r
    ro = r - lower_in
    jm = np.empty((1, _NP))
    s = 0.0
    n = 0
    for y in range(y_lo, y_hi + 1):
        dy = y - cy
        for x in range(x_lo, x_hi + 1):
            dx = x - cx
            if dy - plate[2] * dx <= 0.0 or y > plate[1] + plate[2] * x - 0.5:
                continue
            d = math.sqrt(dx * dx + dy * dy)
            if d < ri or d >= ro:
                continue
            if n_sec > 0:
                j = int((math.atan2(dy, dx) / (2.0 * math.pi) + 1.0) * n_sec) % n_sec
                if sectors[j] == 0:
                    continue
            s += img[y, x] * scale - _eval(p, float(x), float(y), cx, cy, True, jm, 0, False)
            n += 1
    return s, n


def plate_side_residual(frame: np.ndarray, params: np.ndarray, *, scale: float,
                        plate_line: tuple[float, float], inner_frac: float, lower_rim_px: float,
                        sectors: np.ndarray | None = None) -> float:
    """Mean residual (data minus shaded model) of the lower band a fit left out.

    Parameters
    ----------
    frame : ndarray, shape (H, W), uint8, uint16 or float32
    params : ndarray, shape (12,)
        The shaded fit's parameter vector (``fit_disks(..., model="shaded", return_params=True)``),
        fitted with ``lower_rim_px``.
    scale : float
        Multiplies sample values (as in the fit).
    plate_line : (y0_px, slope)
        The plate's top edge; the lower half is the plate's side of the parallel through the centre.
    inner_frac, lower_rim_px : float
        The band left out: ``inner_frac r`` to ``r - lower_rim_px`` from the centre [px].
    sectors : ndarray of bool, shape (m,), optional
        The fit's rim sectors (``fit_disks(sectors=...)``); only their pixels count.

    Returns
    -------
    float
        Mean residual in scaled sample units; NaN if the band holds no pixel.
    """
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    p = np.ascontiguousarray(params, dtype=np.float64)
    if p.shape != (_NP,):
        raise ValueError(f"params of shape {p.shape}: need ({_NP},), a shaded fit's parameter vector")
    plate = np.array([1.0, float(plate_line[0]), float(plate_line[1])])
    sec = np.zeros(0, np.uint8) if sectors is None else np.ascontiguousarray(sectors, dtype=np.uint8)
    s, n = _plate_side_residual(frame, float(scale), p, plate, sec, float(inner_frac), float(lower_rim_px))
    return s / n if n > 0 else float("nan")


__all__ = ["plate_side_residual"]
