"""Where a highlight cut by a ball in front would be whole (the centre of a cut spot).

A broad, clipped highlight is a near-uniform disc of the clip's spot radius ``rho``.
A ball in front (radius ``r`` >> ``rho``) hides a cap of it beyond a chord, and the
centroid of what is left lies away from the hidden cap.  With the area left ``f``
of the whole spot's, the chord is at ``h`` from the disc's centre, where the cap
``rho^2 acos(h / rho) - h sqrt(rho^2 - h^2)`` is ``(1 - f) pi rho^2``; the cap's
first moment ``2/3 (rho^2 - h^2)^(3/2)`` over the area left is how far the centroid
of the rest lies from the disc's centre, on the side away from the ball in front.
"""

from __future__ import annotations

import math

import numpy as np


def cap_shift(frac: np.ndarray, rho_px: float) -> np.ndarray:
    """How far [px] the centroid of a disc of radius ``rho_px`` cut by a chord to ``frac``
    (0 < frac <= 1) of its area lies from the disc's centre (0 for a whole disc)."""
    frac = np.clip(np.asarray(frac, float), 1e-6, 1.0)
    rho = float(rho_px)
    lo = np.full(frac.shape, -rho)
    hi = np.full(frac.shape, rho)
    want = (1.0 - frac) * math.pi * rho * rho
    for _ in range(50):  # the cap's area falls from pi rho^2 (h = -rho) to 0 (h = rho)
        h = 0.5 * (lo + hi)
        cap = rho * rho * np.arccos(h / rho) - h * np.sqrt(rho * rho - h * h)
        big = cap > want
        lo = np.where(big, h, lo)
        hi = np.where(big, hi, h)
    h = 0.5 * (lo + hi)
    return (2.0 / 3.0) * (rho * rho - h * h) ** 1.5 / (frac * math.pi * rho * rho)


def cut_spot_centres(hc: np.ndarray, frac: np.ndarray, front: np.ndarray, rho_px: float) -> np.ndarray:
    """The whole spot's centres [px] (n, 2) of spots cut by a ball in front.

    Parameters
    ----------
    hc : ndarray, shape (n, 2)
        The centroids [px] of what is left of each spot.
    frac : ndarray, shape (n,)
        The area left over the whole spot's.
    front : ndarray, shape (n, 2)
        Centres [px] of the balls in front that cut them.
    rho_px : float
        The whole spot's radius [px].
    """
    hc = np.asarray(hc, float).reshape(-1, 2)
    u = np.asarray(front, float).reshape(-1, 2) - hc
    n = np.hypot(u[:, 0], u[:, 1])
    u = u / np.where(n > 0, n, 1.0)[:, None]
    return hc + cap_shift(frac, rho_px)[:, None] * u


def chord_height(frac: np.ndarray, rho_px: float) -> np.ndarray:
    """Where [px from the disc's centre] the chord lies that cuts a disc of radius ``rho_px`` to ``frac``."""
    frac = np.clip(np.asarray(frac, float), 1e-6, 1.0)
    rho = float(rho_px)
    lo = np.full(frac.shape, -rho)
    hi = np.full(frac.shape, rho)
    want = (1.0 - frac) * math.pi * rho * rho
    for _ in range(50):
        h = 0.5 * (lo + hi)
        cap = rho * rho * np.arccos(h / rho) - h * np.sqrt(rho * rho - h * h)
        big = cap > want
        lo = np.where(big, h, lo)
        hi = np.where(big, hi, h)
    return 0.5 * (lo + hi)


#: Directions tried for the side a spot is cut on.
N_DIRECTIONS = 32


def cut_direction(px: np.ndarray, frac: float, rho_px: float, n_dir: int = N_DIRECTIONS,
                  min_margin: float = 0.0):
    """The side a spot is cut on, from its samples: the whole spot's centre [px] (2,), or None.

    ``px`` (k, 2): the spot's samples [px] (cut to ``frac`` of a disc of radius
    ``rho_px``).  Per direction ``u`` (``n_dir`` of them) the whole spot's
    centre is the samples' centroid plus :func:`cap_shift` along ``u``, and the
    model spot is that disc less its cap beyond the chord across ``u``; the
    direction whose model spot differs from the samples in fewest samples wins
    (the first, on a tie).  None where the opposite direction's model differs
    in fewer than ``min_margin`` times the spot's samples more (the side unsure).
    """
    px = np.asarray(px, float).reshape(-1, 2)
    m = px.mean(axis=0)
    shift = float(cap_shift(np.array([frac]), rho_px)[0])
    h = float(chord_height(np.array([frac]), rho_px)[0])
    a = 2.0 * math.pi * np.arange(n_dir) / n_dir
    u = np.column_stack([np.cos(a), np.sin(a)])
    lo = np.floor(px.min(axis=0) - rho_px - 2 * shift - 1)
    hi = np.ceil(px.max(axis=0) + rho_px + 2 * shift + 1)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    have = np.zeros(len(grid), bool)
    pi = np.round(px - lo).astype(int)
    have[pi[:, 1] * gx.shape[1] + pi[:, 0]] = True
    miss = np.empty(n_dir)
    for k in range(n_dir):
        d = grid - (m + shift * u[k])
        model = ((d ** 2).sum(axis=1) < rho_px * rho_px) & (d @ u[k] < h)
        miss[k] = (model != have).sum()
    k = int(np.argmin(miss))
    if miss[(k + n_dir // 2) % n_dir] - miss[k] < min_margin * len(px):
        return None
    return m + shift * u[k]


__all__ = ["cap_shift", "chord_height", "cut_direction", "cut_spot_centres"]
