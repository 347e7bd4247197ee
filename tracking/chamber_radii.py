"""Chamber mode with balls of different image radii (a camera close to the wall: perspective).

A pinhole camera in front of the transparent end wall images a ball at depth
``x`` with the scale ``S(x) = S0 * D / (L / 2 + D - x)``: a ball at the far wall
looks ``D / (D + L)`` as large as one at the near wall.  One table of the
typical ball (:mod:`tracking.chamber_fit`) then fits only the balls of its
radius; a ball a pixel smaller is fitted with its lit edge and its dark edge
pulled different ways, and its centre comes out a pixel off.

Here the typical ball is tabulated for a grid of radii (a constant ratio
``step`` between neighbours, so that the relative mismatch is the same at
every size), each table built the first time a ball needs it and all of one
size and spacing (a stack the fit kernel indexes per ball).  Which radius a
ball has is found by :class:`tracking.chamber.ChamberTracker` (the full disk
model's fit with the radius free: the table's residual barely changes with
the radius, since the centre and the background gradient make up for it).
"""

from __future__ import annotations

import math

import numpy as np

from .chamber_fit import _template_kernel

#: Ratio of neighbouring radii of the grid: a ball is fitted with a table at most half a step
#: (0.5 %) off its radius (a table 1 px too large moved the fitted centres of the shaded balls of
#: the perspective render by about 1.3 px, so 0.5 % of 13 px is some 0.08 px).
STEP = 1.01


class RadiusTables:
    """The typical ball tabulated for a grid of radii ``r_ref * step**j``, ``j_lo <= j <= j_hi``.

    Parameters
    ----------
    params : ndarray, shape (12,)
        The typical ball's full disk-model parameters (:func:`tracking.refine.fit_disks`);
        its radius (index 2) is replaced by each grid radius.
    r_lo_px, r_hi_px, r_ref_px : float
        The radius range to cover and a radius of the grid [px].
    shaded : bool
        Shaded-sphere model (else a flat disk).
    margin_px, step_px : float
        As :func:`tracking.chamber_fit.build_template` (the tables reach the largest radius
        plus ``margin_px``: all have one size).
    step : float
        Ratio of neighbouring grid radii.
    """

    def __init__(self, params, r_lo_px, r_hi_px, r_ref_px, *, shaded=True, margin_px=4.0, step_px=0.125,
                 step=STEP):
        if not 0 < r_lo_px <= r_ref_px <= r_hi_px:
            raise ValueError(f"radii {r_lo_px!r} <= {r_ref_px!r} <= {r_hi_px!r} px: need 0 < lo <= ref <= hi")
        self.params = np.array(params, np.float64).copy()
        self.params[0] = self.params[1] = 0.0
        self.params[4] = self.params[5] = self.params[6] = 0.0
        self.shaded = bool(shaded)
        self.step = float(step)
        ls = math.log(self.step)
        self.j_lo = int(math.floor(math.log(r_lo_px / r_ref_px) / ls))
        self.j_hi = int(math.ceil(math.log(r_hi_px / r_ref_px) / ls))
        self.r_ref = float(r_ref_px)
        self.radii = self.r_ref * self.step ** np.arange(self.j_lo, self.j_hi + 1)
        self.step_px = float(step_px)
        self.half = float(math.ceil((self.radii[-1] + margin_px) / step_px) * step_px)
        n = int(round(2 * self.half / step_px)) + 1
        # untouched pages of an empty array cost no memory: only the tables built are paid for
        self.tables = np.empty((len(self.radii), n, n, 3), np.float64)
        self.built = np.zeros(len(self.radii), bool)

    def __len__(self):
        return len(self.radii)

    def index(self, r_px) -> np.ndarray:
        """The grid index nearest (in ratio) each radius ``r_px`` (n,), clipped to the grid."""
        r = np.asarray(r_px, np.float64)
        j = np.rint(np.log(np.maximum(r, 1e-9) / self.r_ref) / math.log(self.step)).astype(np.int64) - self.j_lo
        return np.clip(j, 0, len(self.radii) - 1)

    def template(self, idx) -> tuple:
        """``(tables, half_px, step_px)`` for :func:`tracking.chamber_fit.fit_balls`, the tables
        ``idx`` built (those not yet built are tabulated now)."""
        for k in np.unique(np.asarray(idx, np.int64)):
            if not self.built[k]:
                p = self.params.copy()
                p[2] = self.radii[k]
                _template_kernel(p, self.shaded, self.half, self.step_px, self.tables[k])
                self.built[k] = True
        return self.tables, self.half, self.step_px


__all__ = ["RadiusTables", "STEP"]
