"""The observation model: which simulated balls the chamber camera can see.

A ball counts as seen when

1. its centre is within ``depth_m`` of the transparent end wall (``wall_x - x <= depth_m``);
   light and focus reach only the first layers of the charge;
2. the line of sight from its centre to the camera is not blocked by a rotor blade or the shaft
   (blades as in :mod:`compare.geometry`, at their angle at that time);
3. its centre is not covered, in the image, by the disk of a ball nearer to the camera;
4. (if the camera knows its image size) its centre projects inside the image.

The line of sight is exact for both camera models: orthographic rays are parallel to the axis;
a pinhole on the axis sees along rays whose (y, z) shrink linearly towards the camera.
:func:`observe_trajectories` applies this per frame to a simulator ``trajectories.parquet``
table and returns a tracks-like table (``frame, t_s, particle, x_px, y_px, r_px``) of the seen
balls, so that simulated and tracked balls can be compared like with like.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from compare.camera import ChamberCamera
from compare.geometry import MillGeometry

__all__ = ["observe_trajectories", "visible_balls"]


def _blocked_by_blades(p_yz: np.ndarray, x: np.ndarray, geom: MillGeometry, theta: np.ndarray,
                       camera: ChamberCamera) -> np.ndarray:
    """True where the centre's line of sight to the camera crosses a blade.

    Parameters
    ----------
    p_yz : (N, 2) ball centres' (y, z), m; x : (N,) their axial positions, m.
    theta : (K,) blade angles at this time, rad.
    """
    n = x.size
    if geom.n_blades == 0 or n == 0:
        return np.zeros(n, dtype=bool)
    rho = np.hypot(p_yz[:, 0], p_yz[:, 1])[:, None]
    phi = np.arctan2(p_yz[:, 1], p_yz[:, 0])[:, None]
    delta = phi - theta[None, :]
    cos_d, sin_d = np.cos(delta), np.sin(delta)
    x_lo = np.maximum(geom.blade_x_lo_m[None, :], x[:, None])  # only the part nearer the camera
    x_hi = np.minimum(geom.blade_x_hi_m[None, :], geom.wall_x_m)
    in_slab = x_hi > x_lo
    # Ray point at axial position xe is lam(xe) * p, lam = 1 for orthographic.
    if camera.distance_m is None:
        lam_lo = lam_hi = np.ones_like(x_lo)
    else:
        xc = camera.wall_x_m + camera.distance_m
        xb = x[:, None]
        lam_lo = (xc - x_hi) / (xc - xb)  # nearer the camera -> smaller
        lam_hi = (xc - x_lo) / (xc - xb)
    # Blade rectangle in lam: hub <= lam rho cos_d <= tip and lam rho |sin_d| <= h_b.
    with np.errstate(divide="ignore", invalid="ignore"):
        rc = rho * cos_d
        lo = np.where(rc > 0, geom.hub_radius_m / rc, np.inf)
        hi = np.where(rc > 0, geom.tip_radius_m[None, :] / rc, -np.inf)
        rs = rho * np.abs(sin_d)
        hi = np.minimum(hi, np.where(rs > 0, geom.blade_half_thickness_m[None, :] / rs, np.inf))
    lo = np.maximum(lo, lam_lo)
    hi = np.minimum(hi, lam_hi)
    return np.any(in_slab & (lo <= hi), axis=1)


def _blocked_by_shaft(p_yz, x, geom: MillGeometry, camera: ChamberCamera) -> np.ndarray:
    if camera.distance_m is None or geom.hub_radius_m <= 0:
        return np.zeros(x.size, dtype=bool)  # parallel rays never meet the shaft from outside it
    xc = camera.wall_x_m + camera.distance_m
    lam_wall = (xc - geom.wall_x_m) / (xc - x)
    return lam_wall * np.hypot(p_yz[:, 0], p_yz[:, 1]) < geom.hub_radius_m


def _covered_by_nearer(px: np.ndarray, r_px: np.ndarray, x: np.ndarray) -> np.ndarray:
    """True where a ball's centre lies inside the image disk of a ball nearer the camera."""
    from scipy.spatial import cKDTree

    hidden = np.zeros(x.size, dtype=bool)
    if x.size < 2:
        return hidden
    pairs = cKDTree(px).query_pairs(float(r_px.max()), output_type="ndarray")
    if pairs.size == 0:
        return hidden
    i, j = pairs[:, 0], pairs[:, 1]
    near_is_j = x[j] > x[i]
    near = np.where(near_is_j, j, i)
    far = np.where(near_is_j, i, j)
    d = np.hypot(*(px[far] - px[near]).T)
    cover = (d < r_px[near]) & (x[near] != x[far])
    hidden[far[cover]] = True
    return hidden


def visible_balls(
    positions_m,
    radius_m,
    camera: ChamberCamera,
    geometry: MillGeometry,
    t_s: float = 0.0,
    *,
    depth_m: float,
) -> np.ndarray:
    """Which balls of one instant the chamber camera sees.

    Parameters
    ----------
    positions_m : array_like, shape (N, 3)
        Ball centres, m (sim frame).
    radius_m : float or array_like, shape (N,)
        Ball radii, m.
    camera : ChamberCamera
        The camera (its ``wall_x_m`` should equal ``geometry.wall_x_m``).
    geometry : MillGeometry
        Drum and rotor; blade angles are taken at ``t_s``.
    t_s : float
        Time, s (sets the blade angles).
    depth_m : float
        Largest distance of a seen ball's centre behind the transparent wall, m.

    Returns
    -------
    visible : ndarray of bool, shape (N,)
    """
    p = np.asarray(positions_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"positions_m: need shape (N, 3) in m, got {p.shape}")
    if not depth_m >= 0:
        raise ValueError(f"depth_m = {depth_m!r}: must be a distance >= 0 m behind the wall")
    n = p.shape[0]
    r = np.broadcast_to(np.asarray(radius_m, dtype=np.float64), (n,))
    vis = (geometry.wall_x_m - p[:, 0]) <= depth_m
    idx = np.flatnonzero(vis)
    if idx.size == 0:
        return vis
    q = p[idx]
    yz = q[:, 1:]
    theta = geometry.blade_angles(np.float64(t_s))
    blocked = _blocked_by_blades(yz, q[:, 0], geometry, theta, camera)
    blocked |= _blocked_by_shaft(yz, q[:, 0], geometry, camera)
    px = camera.project(q)
    r_px = camera.project_radius(r[idx], q[:, 0])
    blocked |= _covered_by_nearer(px, r_px, q[:, 0])
    if camera.width_px is not None and camera.height_px is not None:
        blocked |= ~camera.in_image(px)
    vis[idx[blocked]] = False
    return vis


def observe_trajectories(
    trajectories: pd.DataFrame,
    camera: ChamberCamera,
    geometry: MillGeometry,
    radius_m: float,
    *,
    depth_m: float,
) -> pd.DataFrame:
    """Project a simulator trajectories table and keep the balls the camera sees.

    Parameters
    ----------
    trajectories : DataFrame
        ``frame, t_s, particle, x_m, y_m, z_m`` (design.md run folder); velocity columns, if
        present, are carried over.
    camera, geometry, radius_m, depth_m :
        As in :func:`visible_balls`.

    Returns
    -------
    DataFrame
        Tracks-like table of the seen balls: ``frame, t_s, particle, x_px, y_px, r_px``, then
        the sim-frame ``x_m, y_m, z_m`` (and velocities) of each, sorted by frame and particle.
    """
    need = ["frame", "t_s", "particle", "x_m", "y_m", "z_m"]
    missing = [c for c in need if c not in trajectories.columns]
    if missing:
        raise ValueError(f"trajectories: missing columns {missing}; have {list(trajectories.columns)}")
    df = trajectories.sort_values(["frame", "particle"], kind="stable").reset_index(drop=True)
    pos = df[["x_m", "y_m", "z_m"]].to_numpy(dtype=np.float64)
    frames = df["frame"].to_numpy()
    t = df["t_s"].to_numpy(dtype=np.float64)
    keep = np.zeros(len(df), dtype=bool)
    bounds = np.flatnonzero(np.diff(frames)) + 1
    for start, stop in zip(np.r_[0, bounds], np.r_[bounds, len(df)]):
        keep[start:stop] = visible_balls(pos[start:stop], radius_m, camera, geometry, t[start], depth_m=depth_m)
    seen = df[keep]
    px = camera.project(pos[keep])
    out = pd.DataFrame(
        {
            "frame": seen["frame"].to_numpy(),
            "t_s": seen["t_s"].to_numpy(),
            "particle": seen["particle"].to_numpy(),
            "x_px": px[:, 0],
            "y_px": px[:, 1],
            "r_px": camera.project_radius(radius_m, pos[keep, 0]),
        }
    )
    extra = [c for c in ("x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps") if c in seen.columns]
    for c in extra:
        out[c] = seen[c].to_numpy()
    return out
