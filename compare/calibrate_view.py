"""What of a simulated ball a tracker needs to see: the unhidden share of its image disk.

:func:`compare.observe.observe_trajectories` keeps a ball when its centre is in view. A chamber
tracker finds a ball only when most of its silhouette is (measured on rendered runs: balls with
less than 60 % of the disk visible are found a few times in ten, balls with more than 90 % about
half the time or more), and balls half hidden in a packed bed are mostly slow ones, so counting
them makes the simulated speeds slower than the tracked ones. :func:`visible_share` estimates
the visible share of every seen ball from the disks of nearer balls, so that calibration can keep
only balls a tracker would find.

Crowding matters too, and most at the drum wall: on a rendered 600 rpm run (560 px, 1000 fps)
the chamber tracker found 22 % of the well-visible balls within 4.5 mm of the wall whose nearest
other ball image was less than 1.5 image radii away, 37 % at 1.5-2 radii, 51-68 % at 2-3 and
74-94 % beyond (in the middle of the drum 65 % and 80-87 %). :func:`neighbour_gaps` gives that
distance for every seen ball, so that a comparison can drop the crowded ones the tracker mostly
misses.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["lens_area", "visible_share", "keep_well_visible", "neighbour_gaps"]


def lens_area(d, r1, r2) -> np.ndarray:
    """Area of the intersection of two disks, same unit squared.

    Parameters
    ----------
    d : array_like
        Distance between the centres.
    r1, r2 : array_like
        Radii (broadcast with ``d``).
    """
    d, r1, r2 = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (d, r1, r2)))
    out = np.zeros(d.shape)
    inside = d <= np.abs(r1 - r2)
    out[inside] = np.pi * np.minimum(r1, r2)[inside] ** 2
    part = (d < r1 + r2) & ~inside
    dd, a, b = d[part], r1[part], r2[part]
    ca = np.clip((dd**2 + a**2 - b**2) / (2 * dd * a), -1.0, 1.0)
    cb = np.clip((dd**2 + b**2 - a**2) / (2 * dd * b), -1.0, 1.0)
    k = np.sqrt(np.clip((-dd + a + b) * (dd + a - b) * (dd - a + b) * (dd + a + b), 0.0, None))
    out[part] = a**2 * np.arccos(ca) + b**2 * np.arccos(cb) - 0.5 * k
    return out


def visible_share(px, r_px, x_m) -> np.ndarray:
    """Share of every ball's image disk not covered by the disks of nearer balls (one instant).

    Parameters
    ----------
    px : array_like, shape (N, 2)
        Image centres, px.
    r_px : array_like, shape (N,)
        Image radii, px.
    x_m : array_like, shape (N,)
        Axial positions, m (larger is nearer the camera, which looks along -x).

    Returns
    -------
    ndarray, shape (N,)
        ``1 - (sum of lens areas with nearer disks) / (disk area)``, clipped to [0, 1]; where
        several nearer disks overlap each other the hidden part is over-counted.
    """
    from scipy.spatial import cKDTree

    px = np.asarray(px, dtype=np.float64)
    r = np.asarray(r_px, dtype=np.float64)
    x = np.asarray(x_m, dtype=np.float64)
    n = x.size
    hidden = np.zeros(n)
    if n >= 2:
        pairs = cKDTree(px).query_pairs(2.0 * float(r.max()), output_type="ndarray")
        if pairs.size:
            i, j = pairs[:, 0], pairs[:, 1]
            far = np.where(x[i] < x[j], i, j)
            near = np.where(x[i] < x[j], j, i)
            d = np.hypot(*(px[far] - px[near]).T)
            a = lens_area(d, r[far], r[near])
            a[x[i] == x[j]] = 0.0  # side by side at the same depth: neither hides the other
            np.add.at(hidden, far, a)
    return np.clip(1.0 - hidden / (np.pi * r**2), 0.0, 1.0)


def keep_well_visible(seen: pd.DataFrame, min_visible: float) -> pd.DataFrame:
    """Rows of an observed table whose ball is at least ``min_visible`` unhidden.

    Parameters
    ----------
    seen : DataFrame
        :func:`compare.observe.observe_trajectories` output (``frame, x_px, y_px, r_px, x_m``).
    min_visible : float
        Least visible share, 0 .. 1 (0 keeps every row).
    """
    if not 0.0 <= min_visible <= 1.0:
        raise ValueError(f"min_visible = {min_visible!r}: must be a share between 0 and 1")
    if min_visible == 0.0 or len(seen) == 0:
        return seen
    df = seen.sort_values("frame", kind="stable").reset_index(drop=True)
    frames = df["frame"].to_numpy()
    px = df[["x_px", "y_px"]].to_numpy(np.float64)
    r = df["r_px"].to_numpy(np.float64)
    x = df["x_m"].to_numpy(np.float64)
    share = np.empty(len(df))
    bounds = np.flatnonzero(np.diff(frames)) + 1
    for a, b in zip(np.r_[0, bounds], np.r_[bounds, len(df)]):
        share[a:b] = visible_share(px[a:b], r[a:b], x[a:b])
    return df[share >= min_visible].reset_index(drop=True)


def neighbour_gaps(seen: pd.DataFrame) -> np.ndarray:
    """Distance from every ball's image centre to the nearest other one of its frame, in image radii.

    Parameters
    ----------
    seen : DataFrame
        ``frame, x_px, y_px, r_px`` (e.g. :func:`compare.observe.observe_trajectories` output):
        every ball seen at each frame, whether or not it is kept later.

    Returns
    -------
    ndarray, shape (len(seen),)
        ``min_j |c_i - c_j| / r_i`` over the other balls ``j`` of the same frame (``inf`` for a
        ball alone in its frame), in the row order of ``seen``.
    """
    from scipy.spatial import cKDTree

    missing = [c for c in ("frame", "x_px", "y_px", "r_px") if c not in seen.columns]
    if missing:
        raise ValueError(f"seen: missing columns {missing}; have {list(seen.columns)}")
    out = np.full(len(seen), np.inf)
    if len(seen) == 0:
        return out
    frames = seen["frame"].to_numpy()
    order = np.argsort(frames, kind="stable")
    f = frames[order]
    px = seen[["x_px", "y_px"]].to_numpy(np.float64)[order]
    r = seen["r_px"].to_numpy(np.float64)[order]
    gap = np.full(len(seen), np.inf)
    bounds = np.flatnonzero(np.diff(f)) + 1
    for a, b in zip(np.r_[0, bounds], np.r_[bounds, len(f)]):
        if b - a >= 2:
            d, _ = cKDTree(px[a:b]).query(px[a:b], k=2)
            gap[a:b] = d[:, 1] / r[a:b]
    out[order] = gap
    return out
