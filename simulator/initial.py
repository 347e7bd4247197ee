"""Initial state as in the founding paper: balls without overlap, equal speeds, random directions.

Contract: pure functions of (geometry, count, radius, seed). Sites come from an
fcc lattice fitted to the region with the largest spacing that still gives
enough sites; a random subset of them is taken and each site is jittered by
less than half the spare distance, so no two balls overlap and none touches
a wall. Directions are uniform on the sphere (normalised Gaussian triples).
"""

from __future__ import annotations

import numpy as np

_FCC = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]])


def _lattice(lo, cell, n):
    idx = np.stack(np.meshgrid(np.arange(n[0]), np.arange(n[1]), np.arange(n[2]), indexing="ij"), -1).reshape(-1, 3)
    pts = (idx[:, None, :] + _FCC[None, :, :]).reshape(-1, 3)
    return lo + pts * cell


def _nn(cell):
    """Smallest distance between fcc sites with cell edges ``cell`` (3,)."""
    c = np.asarray(cell)
    return min(c.min(), 0.5 * np.sqrt(c[0] ** 2 + c[1] ** 2), 0.5 * np.sqrt(c[0] ** 2 + c[2] ** 2),
               0.5 * np.sqrt(c[1] ** 2 + c[2] ** 2))


def box_positions(size, periodic, count, radius, rng):
    """Ball centres in the box ``[0, size]`` (m), shape (count, 3).

    Raises
    ------
    ValueError
        If the balls cannot be placed without overlap.
    """
    size = np.asarray(size, dtype=np.float64)
    per = np.asarray(periodic, dtype=bool)
    sigma = 2.0 * radius
    # room for centres: whole period along periodic axes, [R, L - R] otherwise
    span = np.where(per, size, size - sigma)
    a = (4.0 * np.prod(span) / count) ** (1.0 / 3.0)
    for _ in range(200):
        n = np.maximum(np.floor(span / a + 1e-9).astype(int), 1)
        if 4 * np.prod(n) >= count:
            break
        a *= 0.98
    cell = span / n
    nn = _nn(cell)
    # a non-periodic axis also has the spare of half a cell at its far end
    if nn < sigma * (1.0 + 1e-9) or 4 * np.prod(n) < count:
        raise ValueError(
            f"[balls] count = {count}: {count} balls of radius {radius:g} m do not fit without overlap "
            f"in a box of {size[0]:g} x {size[1]:g} x {size[2]:g} m (use fewer or smaller balls, or a bigger box)"
        )
    lo = np.where(per, 0.0, radius)
    sites = _lattice(lo, cell, n)
    pick = np.sort(rng.choice(len(sites), size=count, replace=False))
    pos = sites[pick]
    delta = 0.4999 * (nn - sigma)
    jit = rng.uniform(-1.0, 1.0, size=pos.shape) * delta / np.sqrt(3.0)
    # keep non-periodic axes inside [R, L - R]
    for ax in range(3):
        if not per[ax]:
            jit[:, ax] = np.abs(jit[:, ax])  # sites start at R, the far end has a half-cell spare
            jit[:, ax] = np.minimum(jit[:, ax], size[ax] - radius - pos[:, ax])
    pos = pos + jit
    for ax in range(3):
        if per[ax]:
            pos[:, ax] = np.mod(pos[:, ax], size[ax])
    return pos


def drum_positions(drum_radius, length, count, radius, rng):
    """Ball centres inside a drum on the x axis (ends at -+ length/2), shape (count, 3)."""
    sigma = 2.0 * radius
    rc = drum_radius - radius
    half = 0.5 * length - radius

    def sites_for(a):
        n = np.array([int(2 * half / a) + 2, int(2 * rc / a) + 2, int(2 * rc / a) + 2])
        pts = _lattice(np.array([-half, -rc, -rc]), np.array([a, a, a]), n)
        spare = 0.4999 * (a / np.sqrt(2.0) - sigma)
        ok = (np.abs(pts[:, 0]) <= half - spare) & (pts[:, 1] ** 2 + pts[:, 2] ** 2 <= (rc - spare) ** 2)
        return pts[ok], spare

    lo, hi = sigma * np.sqrt(2.0) * (1.0 + 1e-9), 4.0 * rc
    if len(sites_for(lo)[0]) < count:
        raise ValueError(
            f"[balls] count = {count}: that many balls of radius {radius:g} m do not fit without overlap "
            f"in a drum of radius {drum_radius:g} m and length {length:g} m"
        )
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if len(sites_for(mid)[0]) >= count:
            lo = mid
        else:
            hi = mid
    sites, spare = sites_for(lo)
    pick = np.sort(rng.choice(len(sites), size=count, replace=False))
    pos = sites[pick]
    jit = rng.normal(size=pos.shape)
    jit *= (spare * rng.uniform(0.0, 1.0, size=(count, 1)) ** (1.0 / 3.0)) / np.linalg.norm(jit, axis=1, keepdims=True)
    return pos + jit


def random_directions(count, speed, rng):
    """Velocities of equal ``speed`` (m/s) in uniformly random directions, shape (count, 3)."""
    d = rng.normal(size=(count, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return speed * d
