"""Which part of a ball's rim shows an edge: contrast of the rim against the background, per direction.

A front-lit shiny ball need not stand out from the background all round: on
the side turned away from the light its limb can reflect surroundings as dark
as the wall behind it, and the image shows a smooth ramp with no edge at the
silhouette.  Any disk model fitted there settles on where the ramp starts,
inside the true edge, and pulls the centre towards the light and the radius
down (on ray-traced footage by about 0.1 px at r = 10 px).  A brightness model
cannot tell the ramp from an edge without knowing the lighting; the image can:
a real edge is a jump between the ring just inside the rim and the ring just
outside it.  :func:`rim_contrast` measures that jump in ``m`` directions and
:func:`edge_sectors` leaves out a side (90 degrees or more) whose jump is well
below the strongest, for ``fit_disks(..., sectors=...)``.  A dark rim on a bright
background (contrast of the other sign) is as good an edge as a bright one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Rings (offsets from the radius, px) compared: inside ``[r - 1.6, r - 0.6]``,
#: outside ``[r + 0.7, r + 2.2]``; both clear of the blurred edge itself.
_IN = (-1.6, -0.6)
_OUT = (0.7, 2.2)


@njit(cache=True)
def _rim_contrast(img, scale, cx, cy, r, n_sec, plate, out, err):
    h, w = img.shape
    ro = r + _OUT[1]
    x_lo = max(0, int(math.floor(cx - ro)))
    x_hi = min(w - 1, int(math.ceil(cx + ro)))
    y_lo = max(0, int(math.floor(cy - ro)))
    y_hi = min(h - 1, int(math.ceil(cy + ro)))
    s_in = np.zeros(n_sec)
    n_in = np.zeros(n_sec)
    s_out = np.zeros(n_sec)
    n_out = np.zeros(n_sec)
    q_in = np.zeros(n_sec)
    q_out = np.zeros(n_sec)
    for y in range(y_lo, y_hi + 1):
        dy = y - cy
        for x in range(x_lo, x_hi + 1):
            if plate[0] != 0.0 and y > plate[1] + plate[2] * x - 0.5:
                continue
            dx = x - cx
            e = math.sqrt(dx * dx + dy * dy) - r
            if e < _IN[0] or e > _OUT[1] or (_IN[1] < e < _OUT[0]):
                continue
            j = int((math.atan2(dy, dx) / (2.0 * math.pi) + 1.0) * n_sec) % n_sec
            v = img[y, x] * scale
            if e < 0.0:
                s_in[j] += v
                q_in[j] += v * v
                n_in[j] += 1.0
            else:
                s_out[j] += v
                q_out[j] += v * v
                n_out[j] += 1.0
    # pixel noise: the scatter about the ring means, pooled over the sectors
    # (shading along the inner ring counts as noise: it only makes the test stricter)
    ss = 0.0
    dof = 0.0
    for j in range(n_sec):
        if n_in[j] > 1:
            ss += q_in[j] - s_in[j] * s_in[j] / n_in[j]
            dof += n_in[j] - 1.0
        if n_out[j] > 1:
            ss += q_out[j] - s_out[j] * s_out[j] / n_out[j]
            dof += n_out[j] - 1.0
    sig = math.sqrt(max(ss, 0.0) / dof) if dof > 0 else np.nan
    for j in range(n_sec):
        if n_in[j] > 0 and n_out[j] > 0:
            out[j] = s_in[j] / n_in[j] - s_out[j] / n_out[j]
            err[j] = sig * math.sqrt(1.0 / n_in[j] + 1.0 / n_out[j])
        else:
            out[j] = np.nan
            err[j] = np.nan


def rim_contrast(frame: np.ndarray, cx: float, cy: float, r: float, *, n_sectors: int = 16,
                 scale: float = 1.0, plate_line: tuple[float, float] | None = None) -> np.ndarray:
    """Brightness just inside the rim minus just outside it, per direction.

    Parameters
    ----------
    frame : ndarray, shape (H, W), uint8, uint16 or float32
    cx, cy, r : float
        The ball's disk [px].
    n_sectors : int
        Directions: sector ``j`` spans ``2 pi j / m`` to ``2 pi (j + 1) / m``
        from +x towards +y (the convention of ``fit_disks(sectors=...)``).
    scale : float
        Multiplies sample values.
    plate_line : (y0_px, slope), optional
        Pixels below ``y = y0 + slope x`` are left out (the mirror image).

    Returns
    -------
    contrast, stderr : ndarray, shape (n_sectors,)
        Contrast in scaled sample units and its standard error (from the
        scatter of the pixels about their ring means); NaN where a ring has
        no pixel.
    """
    if n_sectors < 4:
        raise ValueError(f"n_sectors {n_sectors}: need at least 4")
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    plate = np.zeros(3) if plate_line is None else np.array([1.0, plate_line[0], plate_line[1]])
    out = np.empty(int(n_sectors))
    err = np.empty(int(n_sectors))
    _rim_contrast(frame, float(scale), float(cx), float(cy), float(r), int(n_sectors), plate, out, err)
    return out, err


@njit(cache=True)
def _weak_runs(c, se, frac, min_run, min_keep, keep):
    """Fill ``keep``; return False when the whole rim should be used (see :func:`edge_sectors`)."""
    m = c.shape[0]
    cmax = 0.0
    n_known = 0
    for j in range(m):
        if math.isfinite(c[j]):
            n_known += 1
            cmax = max(cmax, abs(c[j]))
    if n_known == 0:
        return False
    weak = np.zeros(m, np.bool_)
    first_strong = -1
    for j in range(m):
        e = se[j] if math.isfinite(se[j]) else 0.0
        weak[j] = math.isfinite(c[j]) and abs(c[j]) + 2.0 * e < frac * cmax
        if not weak[j] and first_strong < 0:
            first_strong = j
        keep[j] = True
    if first_strong < 0:
        return False
    # circular runs of weak sectors, walking round from a strong one
    dropped = False
    j = 0
    while j < m:
        if not weak[(first_strong + j) % m]:
            j += 1
            continue
        j0 = j
        while j < m and weak[(first_strong + j) % m]:
            j += 1
        if j - j0 >= min_run:
            dropped = True
            for q in range(j0, j):
                keep[(first_strong + q) % m] = False
    if not dropped:
        return False
    n_keep = 0
    for j in range(m):
        if keep[j] and math.isfinite(c[j]):
            n_keep += 1
    return n_keep >= min_keep


def edge_sectors(contrast: np.ndarray, stderr: np.ndarray | None = None, frac: float = 0.5,
                 min_run: int = 4, min_keep: int = 6) -> np.ndarray | None:
    """Sectors to fit: all but runs of ``min_run`` or more neighbours with a weak rim.

    A sector is weak when its rim contrast is below ``frac`` of the strongest
    (either sign) by more than twice its standard error ``stderr`` (in strong
    noise no sector is weak and the whole rim is used).  Only a run of weak
    sectors is left out: that is a side with no edge (a limb as dark as the
    wall); one or two weak sectors are where the rim turns from brighter than
    the background to darker, which the shaded model describes, and leaving
    them out would make the fitted rim lopsided for no gain.  Sectors without
    a measurement (NaN: cut off by the plate or the frame) count as strong,
    their pixels are left out anyway.  Returns None (use the whole rim) when
    nothing is left out or fewer than ``min_keep`` measured sectors remain.
    """
    c = np.ascontiguousarray(contrast, dtype=np.float64)
    se = np.zeros(len(c)) if stderr is None else np.ascontiguousarray(stderr, dtype=np.float64)
    keep = np.empty(len(c), np.bool_)
    return keep if _weak_runs(c, se, float(frac), int(min_run), int(min_keep), keep) else None


__all__ = ["rim_contrast", "edge_sectors"]
