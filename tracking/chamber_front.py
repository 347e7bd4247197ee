"""Chamber mode, front-lit balls with a highlight: finding them by the highlight.

A ray-traced (or real) front-lit steel ball is dark, with a bright spot, the
mirror image of the light near the camera, at one offset from its centre.  In
a heap the ball's edge band lies on its neighbours and their shadows, so the
band fit of :mod:`tracking.chamber_fit` often fails there (its background is
not the wall) and the gradient vote of :mod:`tracking.chamber_search` does not
see the ball at all; the highlight is still there, small and bright on a dark
disc.  Here every frame's highlights are found (a white top-hat of about the
highlight's size, its local maxima), and each highlight no accepted ball
claims gives a ball centre (its centroid less the offset the tracker learned),
if

* it is as bright against its ring as the clip's clear balls' highlights are
  (``min_signature``), and the ring round it is as dark as their rings are
  (not a bright spot on the wall, a blade or the hub), and
* the centre is not one of a ball already found.

The centre is then refined by the band fit where that succeeds and agrees
with the highlight (within ``agree_px``); else the highlight's centre is kept.

Everything compared against is learned from the clip's own confident balls
(:func:`learn_levels`); no level is fixed per clip.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


#: The ring round a highlight is judged by this quantile of its samples: a ball's own
#: surface is dark all round its highlight, a bright spot on a ball's limb has the wall
#: (or a blade) on one side.
_RING_Q = 0.9


@njit(cache=True)
def _ring_kernel(img, scale, xy, r_in, r_out, q, out, ring):
    """The ``q`` quantile of the samples between ``r_in`` and ``r_out`` of each centre (nan: none)."""
    h, w = img.shape
    ri2 = r_in * r_in
    ro2 = r_out * r_out
    for i in range(xy.shape[0]):
        cx, cy = xy[i, 0], xy[i, 1]
        n = 0
        for y in range(max(0, int(math.ceil(cy - r_out))), min(h - 1, int(math.floor(cy + r_out))) + 1):
            dy = y - cy
            for x in range(max(0, int(math.ceil(cx - r_out))), min(w - 1, int(math.floor(cx + r_out))) + 1):
                dx = x - cx
                d2 = dx * dx + dy * dy
                if ri2 <= d2 < ro2 and n < ring.shape[0]:
                    ring[n] = img[y, x] * scale
                    n += 1
        out[i] = np.quantile(ring[:n], q) if n > 0 else np.nan


def ring_level(frame: np.ndarray, xy: np.ndarray, r_px: float, *, scale: float = 1.0,
               inner_frac: float = 0.45, ring_frac: float = 0.75, q: float = 0.5) -> np.ndarray:
    """The ``q`` quantile of the samples of the ring ``inner_frac .. ring_frac`` radii round each centre.

    Parameters
    ----------
    frame : ndarray, shape (H, W), uint8, uint16 or float32
    xy : ndarray, shape (n, 2)
        Centres [px].
    r_px : float
        Ball radius [px].
    scale : float
        Multiplies sample values.

    Returns
    -------
    ndarray, shape (n,)
        Quantiles in scaled units (nan where the ring is outside the frame).
    """
    if not 0.0 <= inner_frac < ring_frac:
        raise ValueError(f"inner_frac={inner_frac!r}, ring_frac={ring_frac!r}: need 0 <= inner_frac < ring_frac")
    if not r_px > 0:
        raise ValueError(f"r_px={r_px!r}: need a radius > 0 px")
    xy = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
    if frame.dtype not in (np.uint8, np.uint16, np.float32):
        frame = frame.astype(np.float32)
    out = np.empty(len(xy))
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"q={q!r}: need a quantile in 0 .. 1")
    ring = np.empty(int(4 * (ring_frac * r_px + 2) ** 2) + 16)
    _ring_kernel(frame, float(scale), xy, float(inner_frac * r_px), float(ring_frac * r_px), float(q), out, ring)
    return out


def highlight_peaks(frame8: np.ndarray, r_px: float, *, min_level: float, mask: np.ndarray | None = None,
                    size_frac: float = 0.45) -> np.ndarray:
    """Pixels ``(n, 2)`` (x, y) where a small bright spot peaks.

    The white top-hat with a disc of about ``size_frac * r_px`` (odd, at least
    3 px) keeps what is brighter than its surroundings and smaller than that
    disc (a ball's highlight; not the wall, a blade's face or a ball's lit
    side); smoothed over 3 x 3 pixels, its local maxima over a
    ``size_frac * r_px`` square of at least ``min_level`` grey levels are
    returned (inside ``mask`` where given).
    """
    import cv2

    if frame8.dtype != np.uint8 or frame8.ndim != 2:
        raise ValueError(f"frame8 of dtype {frame8.dtype} and shape {frame8.shape}: need a 2-d uint8 frame")
    k = max(3, int(round(size_frac * r_px)) | 1)
    th = cv2.morphologyEx(frame8, cv2.MORPH_TOPHAT, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    sm = cv2.blur(th, (3, 3))
    peak = (sm == cv2.dilate(sm, np.ones((k, k), np.uint8))) & (sm >= max(1.0, float(min_level)))
    if mask is not None:
        peak &= mask.astype(bool)
    ys, xs = np.nonzero(peak)
    return np.column_stack([xs, ys]).astype(np.float64)


def learn_levels(frame: np.ndarray, frame8: np.ndarray, xy: np.ndarray, r_px: float, hl_off: np.ndarray, *,
                 scale: float, wall: float, size_frac: float = 0.45) -> dict | None:
    """What a confident ball's highlight and ring look like in this clip.

    Parameters
    ----------
    frame, frame8 : ndarray, shape (H, W)
        The frame (its own depth, and as uint8).
    xy : ndarray, shape (n, 2)
        Centres [px] of balls the tracker accepted (at least 8).
    hl_off : ndarray, shape (2,)
        Highlight offset from the centre [px].
    wall : float
        The far wall's level (scaled units).

    Returns
    -------
    dict or None
        ``peak_level`` (top-hat level, grey levels, a third of the balls'
        median: what :func:`highlight_peaks` needs), ``ring_max`` (scaled:
        the largest ring median of a ball: the balls' median plus six of their
        median absolute deviations, at most a quarter of the way to the
        wall), or None with fewer than 8 balls.
    """
    import cv2

    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    if len(xy) < 8:
        return None
    k = max(3, int(round(size_frac * r_px)) | 1)
    th = cv2.blur(cv2.morphologyEx(frame8, cv2.MORPH_TOPHAT, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))),
                  (3, 3))
    h, w = th.shape
    lev = []
    for x, y in xy + np.asarray(hl_off, float):
        xi, yi = int(round(x)), int(round(y))
        if 2 <= xi < w - 2 and 2 <= yi < h - 2:
            lev.append(float(th[yi - 2:yi + 3, xi - 2:xi + 3].max()))
    ring = ring_level(frame, xy, r_px, scale=scale, q=_RING_Q)
    ring = ring[np.isfinite(ring)]
    if len(lev) < 8 or len(ring) < 8:
        return None
    med = float(np.median(ring))
    mad = 1.4826 * float(np.median(np.abs(ring - med)))
    ring_max = med + max(6.0 * mad, 0.0)
    ring_max = min(ring_max, med + 0.25 * (wall - med)) if wall > med else ring_max
    return {"peak_level": float(np.median(lev)) / 3.0, "ring_max": ring_max}


def highlight_balls(frame: np.ndarray, frame8: np.ndarray, claims: np.ndarray, r_px: float, hl_off: np.ndarray,
                    levels: dict, *, scale: float, min_signature: float, mask: np.ndarray | None = None,
                    claim_frac: float = 0.6) -> np.ndarray:
    """Ball centres ``(n, 2)`` [px] from the highlights no ball in ``claims`` has.

    A highlight (:func:`highlight_peaks` at ``levels["peak_level"]``) gives
    the centre ``centroid - hl_off``; it is kept if no claim (nor a kept
    centre) lies within ``claim_frac * r_px`` of it, its signature
    (:func:`tracking.chamber_highlight.highlight_signature`) is at least
    ``min_signature`` and its ring median at most ``levels["ring_max"]``.
    Brighter highlights are taken first.
    """
    from .chamber_highlight import highlight_centroid, highlight_signature

    pk = highlight_peaks(frame8, r_px, min_level=levels["peak_level"], mask=mask)
    if len(pk) == 0:
        return np.zeros((0, 2))
    claims = np.asarray(claims, np.float64).reshape(-1, 2)
    lim2 = (claim_frac * r_px) ** 2
    if len(claims):
        d2 = ((pk[:, None, :] - claims[None, :, :]) ** 2).sum(-1).min(axis=1)
        pk = pk[d2 > lim2]
    if len(pk) == 0:
        return np.zeros((0, 2))
    # the centroid of the spot: the brightest sample near the peak and its neighbours
    hc = highlight_centroid(frame, pk, 0.2 * r_px / 0.45 if r_px > 0 else 1.0, scale=scale)
    fine = np.isfinite(hc).all(axis=1)
    c = hc[fine] - np.asarray(hl_off, float)
    if len(c) == 0:
        return c
    z = highlight_signature(frame, c, r_px, scale=scale)
    ring = ring_level(frame, c, r_px, scale=scale, q=_RING_Q)
    ok = (z >= min_signature) & (ring <= levels["ring_max"])
    c, z = c[ok], z[ok]
    kept = []
    for j in np.argsort(-z):
        p = c[j]
        if len(claims) and (((claims - p) ** 2).sum(1) <= lim2).any():
            continue
        if kept and (((np.array(kept) - p) ** 2).sum(1) <= lim2).any():
            continue
        kept.append(p)
    return np.array(kept).reshape(-1, 2)





def front_centres(frame, frame8, claims, r_px, hl_off, levels, *, scale, min_signature, mask, fit, good, cold,
                  agree_px=1.0):
    """The balls of :func:`highlight_balls`, each refined by the band fit where it can be.

    Parameters
    ----------
    fit : callable
        ``fit(starts (n, 6), others (m, 2)) -> rows`` as
        :func:`tracking.chamber_fit.fit_balls` returns them.
    good : callable
        ``good(rows) -> bool (n,)``: the fits that found a ball.
    cold : ndarray, shape (4,)
        Levels ``bg, gain, bx, by`` a new ball's fit starts from.
    agree_px : float
        A passing fit is taken if its highlight (centroid less ``hl_off``) is
        within this distance [px] of its centre.

    Returns
    -------
    xy : ndarray, shape (n, 2)
        Centres [px].
    lev : ndarray, shape (n, 4)
        Levels (the fit's, else ``cold``).
    rms : ndarray, shape (n,)
        The fit's rms, nan where the highlight's centre is kept.
    """
    from .chamber_fit import COL
    from .chamber_highlight import highlight_centroid

    c = highlight_balls(frame, frame8, claims, r_px, hl_off, levels, scale=scale, min_signature=min_signature,
                        mask=mask)
    if len(c) == 0:
        return c, np.zeros((0, 4)), np.zeros(0)
    cold = np.asarray(cold, float)
    out = fit(np.column_stack([c, np.repeat(cold[None, :], len(c), axis=0)]), np.asarray(claims).reshape(-1, 2))
    ok = good(out)
    hc = highlight_centroid(frame, out[:, :2], r_px, scale=scale)
    ok &= np.hypot(*(hc - out[:, :2] - np.asarray(hl_off, float)).T) <= agree_px
    xy = np.where(ok[:, None], out[:, :2], c)
    lev = np.where(ok[:, None], out[:, [COL["bg"], COL["gain"], COL["bx"], COL["by"]]], cold[None, :])
    return xy, lev, np.where(ok, out[:, COL["rms"]], np.nan)

__all__ = ["highlight_peaks", "ring_level", "learn_levels", "highlight_balls", "front_centres"]
