"""Occupancy maps: where in the drum's cross-section (the y-z plane) the balls are.

An occupancy map is a 2-D histogram of ball centres over a square grid that covers the drum
disk, normalised to sum 1 over the cells, so that a run with 4000 balls and a video in which 300
are tracked can be compared cell by cell. Sim frame (physics.md section 0): drum axis x, gravity
-z; the map's first axis is y (bins ``edges_y_m``), the second z (bins ``edges_z_m``).
"""

from __future__ import annotations

import numpy as np

from compare.divergence import js_from_counts as _js_from_counts

__all__ = ["drum_grid", "occupancy_distance", "occupancy_map", "occupancy_null"]


def drum_grid(drum_radius_m: float, n_bins: int = 32) -> np.ndarray:
    """Square-cell edges from -R to +R, the same for y and z.

    Parameters
    ----------
    drum_radius_m : float
        Inner drum radius R, m.
    n_bins : int
        Cells along each axis.

    Returns
    -------
    edges_m : ndarray, shape (n_bins + 1,)
        Edges in m, used for both axes.
    """
    if not np.isfinite(drum_radius_m) or drum_radius_m <= 0:
        raise ValueError(f"drum_radius_m = {drum_radius_m!r}: must be a positive length in m")
    if int(n_bins) != n_bins or n_bins < 1:
        raise ValueError(f"n_bins = {n_bins!r}: must be a positive integer")
    return np.linspace(-drum_radius_m, drum_radius_m, int(n_bins) + 1)


def occupancy_map(y_m, z_m, edges_y_m, edges_z_m=None, weights=None) -> np.ndarray:
    """Normalised 2-D histogram of ball centres in the drum's y-z plane.

    Parameters
    ----------
    y_m, z_m : array_like, shape (N,)
        Ball centre coordinates, m (sim frame). Points outside the grid are dropped.
    edges_y_m, edges_z_m : array_like, shape (ny + 1,), (nz + 1,)
        Increasing cell edges, m; ``edges_z_m`` defaults to ``edges_y_m``.
    weights : array_like, shape (N,), optional
        Non-negative weight per point (e.g. time spent, or 1 / number of frames).

    Returns
    -------
    occ : ndarray, shape (ny, nz)
        Fraction of (weighted) points per cell; sums to 1.
    """
    y = np.asarray(y_m, dtype=np.float64).ravel()
    z = np.asarray(z_m, dtype=np.float64).ravel()
    if y.shape != z.shape:
        raise ValueError(f"y_m and z_m: lengths differ ({y.size} vs {z.size})")
    ey = np.asarray(edges_y_m, dtype=np.float64)
    ez = ey if edges_z_m is None else np.asarray(edges_z_m, dtype=np.float64)
    for name, e in (("edges_y_m", ey), ("edges_z_m", ez)):
        if e.ndim != 1 or e.size < 2 or not np.all(np.diff(e) > 0):
            raise ValueError(f"{name}: need at least 2 strictly increasing edges in m")
    if weights is not None:
        weights = np.asarray(weights, dtype=np.float64).ravel()
        if weights.shape != y.shape or np.any(weights < 0):
            raise ValueError("weights: need one non-negative weight per point")
    counts, _, _ = np.histogram2d(y, z, bins=(ey, ez), weights=weights)
    total = counts.sum()
    if total <= 0:
        raise ValueError(f"occupancy_map: none of the {y.size} points falls inside the grid")
    return counts / total


def occupancy_distance(p, q, kind: str = "js") -> float:
    """Distance between two occupancy maps on the same grid.

    Parameters
    ----------
    p, q : array_like, shape (ny, nz)
        Occupancy maps (any non-negative weights; they are normalised here).
    kind : {"js", "tv"}
        ``"js"``: Jensen-Shannon distance, base 2, in [0, 1]; ``"tv"``: total variation
        ``0.5 * sum |p - q|``, in [0, 1] (the fraction of balls that would have to move).

    Returns
    -------
    float
        0.0 exactly for a map compared with itself.
    """
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if p.shape != q.shape:
        raise ValueError(f"occupancy maps: shapes differ {p.shape} vs {q.shape}; use the same grid")
    if np.any(p < 0) or np.any(q < 0) or p.sum() <= 0 or q.sum() <= 0:
        raise ValueError("occupancy maps: need non-negative cells with a positive sum")
    if kind == "js":
        return float(_js_from_counts(p.ravel()[None, :], q.ravel()[None, :])[0])
    if kind == "tv":
        return float(0.5 * np.abs(p / p.sum() - q / q.sum()).sum())
    raise ValueError(f"kind = {kind!r}: allowed 'js' or 'tv'")


def _group_counts(y, z, groups, ey, ez):
    """(G, ny * nz) histogram of every group's points, and the group labels' codes."""
    codes = np.unique(np.asarray(groups).ravel(), return_inverse=True)[1].ravel()
    iy = np.searchsorted(ey, y, side="right") - 1
    iz = np.searchsorted(ez, z, side="right") - 1
    iy[y == ey[-1]] = ey.size - 2
    iz[z == ez[-1]] = ez.size - 2
    ok = (iy >= 0) & (iy < ey.size - 1) & (iz >= 0) & (iz < ez.size - 1)
    n_cells = (ey.size - 1) * (ez.size - 1)
    n_groups = int(codes.max()) + 1 if codes.size else 0
    flat = codes[ok] * n_cells + iy[ok] * (ez.size - 1) + iz[ok]
    return np.bincount(flat, minlength=n_groups * n_cells).reshape(n_groups, n_cells).astype(np.float64)


def occupancy_null(y_a, z_a, groups_a, y_b, z_b, groups_b, edges_y_m, edges_z_m=None, *,
                   n_boot: int = 300, seed: int = 0, level: float = 0.95) -> dict:
    """How far apart two occupancy maps get by chance: a pooled bootstrap over whole tracks.

    Both sets of points are grouped (e.g. by track); the null draws as many groups as each side
    has from the pooled groups, with replacement, and measures the distance of the two maps.

    Parameters
    ----------
    y_a, z_a, groups_a : array_like, shape (Na,)
        Points (m) and their group labels of the first set; likewise ``*_b``.
    edges_y_m, edges_z_m : array_like
        The grid (as in :func:`occupancy_map`).
    n_boot, seed, level :
        Number of null draws, seed, and level (the null level is the ``1 - (1 - level) / 2`` quantile).

    Returns
    -------
    dict
        For ``"js"`` and ``"tv"``: ``{"value", "null_high", "p_value", "significant"}``.
    """
    ey = np.asarray(edges_y_m, dtype=np.float64)
    ez = ey if edges_z_m is None else np.asarray(edges_z_m, dtype=np.float64)
    ca = _group_counts(np.asarray(y_a, float), np.asarray(z_a, float), groups_a, ey, ez)
    cb = _group_counts(np.asarray(y_b, float), np.asarray(z_b, float), groups_b, ey, ez)
    if ca.sum() <= 0 or cb.sum() <= 0:
        raise ValueError("occupancy_null: one set has no point inside the grid")
    pool = np.concatenate([ca, cb])
    g_a, g_b = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    ka, kb, kp = ca.shape[0], cb.shape[0], pool.shape[0]

    def draws(g, n):
        idx = g.integers(0, kp, size=(int(n_boot), n))
        mult = np.bincount((np.arange(int(n_boot))[:, None] * kp + idx).ravel(), minlength=int(n_boot) * kp)
        return mult.reshape(int(n_boot), kp).astype(np.float64) @ pool

    ma, mb = draws(g_a, ka), draws(g_b, kb)
    keep = (ma.sum(axis=1) > 0) & (mb.sum(axis=1) > 0)
    ma, mb = ma[keep], mb[keep]
    pa, pb = ma / ma.sum(axis=1, keepdims=True), mb / mb.sum(axis=1, keepdims=True)
    null = {"js": _js_from_counts(pa, pb), "tv": 0.5 * np.abs(pa - pb).sum(axis=1)}
    pa0, pb0 = ca.sum(axis=0), cb.sum(axis=0)
    value = {"js": float(_js_from_counts(pa0[None], pb0[None])[0]),
             "tv": float(0.5 * np.abs(pa0 / pa0.sum() - pb0 / pb0.sum()).sum())}
    q = 1 - (1 - level) / 2
    out = {}
    for k in ("js", "tv"):
        hi = float(np.quantile(null[k], q))
        out[k] = {"value": value[k], "null_high": hi,
                  "p_value": float((1 + np.count_nonzero(null[k] >= value[k])) / (1 + null[k].size)),
                  "significant": bool(value[k] > hi)}
    return out
