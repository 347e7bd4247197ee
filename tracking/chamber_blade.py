"""Chamber mode, silhouettes (backlit balls): a tracked ball in front of a blade.

A blade seen against the light is a grey silhouette, lighter than a ball.  A
ball passing in front of one keeps its dark middle, but the background of its
band is the light on one side and the blade on the other: the fit's flat
background with a gradient cannot follow the blade's edge across the band,
its robust weights leave one side out (too few pixels explained), and the
ball's contrast against the mean of the two is small (a low gain).  The
single-ball tests (:meth:`tracking.chamber.ChamberTracker._good_fast`) then drop
the fit and the track is lost while the ball crosses the blade.

:func:`on_blade` keeps such a fit of a *tracked* ball (one with a velocity,
the fit started at its prediction) where it converged near the prediction
with a residual below the tracker's limit (not a share of the pixels' spread:
in front of a blade the ball's contrast, and so the spread, is small), a
contrast of a few times the noise, explains a fair share of the band,
its background is clearly darker than the light (something grey behind the
ball) and its middle is as dark as the typical ball's: a silhouette's middle
blocks the light whatever lies behind it.  No constant is set per clip: the
levels are the tracker's typical ball's.
"""

from __future__ import annotations

import numpy as np

#: A kept fit explains at least this share of a free ball's band (after its robust weights).
_PIX_FRAC = 0.25
#: ... a contrast against its background (gain times the typical level) of at least this many
#: times the noise (a ball wholly in front of a blade stands out of it by little) ...
_NOISE_K = 3.0
#: ... a middle (background plus the level there) within this fraction of the typical ball's
#: level of the typical ball's middle ...
_MID_TOL = 0.15
#: ... a background darker than the typical ball's by at least this fraction of its level ...
_BG_DROP = 0.15
#: ... and its centre within this many radii of where the track was expected.
_SHIFT = 0.3


def on_blade(out, starts, *, centre_level, background, rms_lim, band_pix, r_px, gain_max, noise):
    """Which fast fits of tracked silhouettes show a ball in front of a blade.

    Parameters
    ----------
    out : ndarray, shape (n, N_FAST)
        Rows of :func:`tracking.chamber_fit.fit_balls` (columns ``FAST_COLUMNS``).
    starts : ndarray, shape (n, >= 2)
        Where each fit started (the tracks' predictions) [px].
    centre_level : float
        The typical ball's level above the background in its middle (scaled units, < 0).
    background : float
        The typical ball's background (the light; scaled units).
    rms_lim : float or None
        The tracker's largest rms of a fit (scaled units; None: not yet known, nothing is kept).
    band_pix : float
        Pixels of a free ball's band.
    r_px : float
        Ball radius [px].
    gain_max : float
        Largest gain of a fit.
    noise : float
        Noise of the samples (scaled units).

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    from .chamber_fit import COL, OK

    out = np.asarray(out, float).reshape(-1, len(COL))
    if rms_lim is None or not centre_level < 0.0 or len(out) == 0:
        return np.zeros(len(out), bool)
    lv = abs(float(centre_level))
    gain = out[:, COL["gain"]]
    bg = out[:, COL["bg"]]
    mid = bg + gain * centre_level
    moved = np.hypot(out[:, COL["x_px"]] - starts[:, 0], out[:, COL["y_px"]] - starts[:, 1])
    with np.errstate(invalid="ignore"):
        return (out[:, COL["status"]] == OK) & (out[:, COL["rms"]] < rms_lim) \
            & (out[:, COL["n_pix"]] + out[:, COL["n_front"]] > _PIX_FRAC * band_pix) \
            & (gain * lv > _NOISE_K * noise) & (gain < gain_max) \
            & (np.abs(mid - (background + centre_level)) < _MID_TOL * lv) \
            & (bg < background - _BG_DROP * lv) & (moved < _SHIFT * r_px)


__all__ = ["on_blade"]
