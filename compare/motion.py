"""Simulated against tracked ball motion in the camera's view: one JSON-ready comparison.

Both inputs are tracks-like tables in image pixels (``frame, t_s, particle, x_px, y_px``): the
tracked video, and the simulated balls the camera would see (:func:`compare.observe.observe_trajectories`,
or a rendered run tracked by the same tracker). Treating both the same way is the point: each is
unprojected by the same camera at the same depth behind the wall to drum coordinates (y, z) in m,
speeds are central differences along tracks in that plane (what a camera can measure), and then

* ``speed``: W1, KS, JS between the in-plane speed samples, with bootstrap intervals and null levels;
* ``impacts``: the velocity changes at kinks of the tracks (:func:`compare.impacts.velocity_jumps`),
  the camera's view of impact velocities, with the same distances;
* ``occupancy``: the normalised y-z maps of both, their JS and total-variation distances, and
  the null level of each from a pooled bootstrap over tracks;
* ``median_speed``: the per-frame median speed of both, and each one's time to steady state.

Notes
-----
Speeds of one ball in consecutive frames are correlated (a ball keeps its speed between
collisions). Treating every speed as independent makes bootstrap intervals far too narrow and
calls noise a difference; by default whole tracks are resampled instead (``bootstrap_by="track"``,
a cluster bootstrap). ``frame_stride`` additionally keeps only every k-th frame's speeds.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from compare.camera import ChamberCamera
from compare.impacts import velocity_jumps
from compare.metrics import bootstrap_distances
from compare.occupancy import drum_grid, occupancy_distance, occupancy_map, occupancy_null
from compare.steady import median_speed_series, time_to_steady_state, track_speeds

__all__ = ["compare_motion", "to_drum_plane"]


def to_drum_plane(tracks: pd.DataFrame, camera: ChamberCamera, depth_m: float) -> pd.DataFrame:
    """Add drum-plane coordinates ``y_m, z_m`` (m) to a pixel tracks table.

    Parameters
    ----------
    tracks : DataFrame
        ``frame, t_s, particle, x_px, y_px``.
    camera : ChamberCamera
    depth_m : float
        Depth behind the transparent wall at which to unproject, m (e.g. one ball radius).
    """
    missing = [c for c in ("frame", "t_s", "particle", "x_px", "y_px") if c not in tracks.columns]
    if missing:
        raise ValueError(f"tracks: missing columns {missing}; have {list(tracks.columns)}")
    p = camera.unproject(tracks[["x_px", "y_px"]].to_numpy(dtype=np.float64), depth_m)
    out = tracks[["frame", "t_s", "particle", "x_px", "y_px"]].copy()
    out["y_m"] = p[:, 1]
    out["z_m"] = p[:, 2]
    return out


def compare_motion(
    simulated: pd.DataFrame,
    tracked: pd.DataFrame,
    camera: ChamberCamera,
    drum_radius_m: float,
    *,
    depth_m: float = 0.0,
    n_boot: int = 500,
    seed: int = 0,
    level: float = 0.95,
    occupancy_bins: int = 24,
    frame_stride: int = 1,
    steady_window_s: float = 1.0,
    bootstrap_by: str = "track",
    min_jump_mps: float = 0.2,
) -> dict:
    """Compare simulated and tracked balls as the camera sees them.

    Parameters
    ----------
    simulated, tracked : DataFrame
        Tracks-like pixel tables (``frame, t_s, particle, x_px, y_px``).
    camera : ChamberCamera
        Maps both to the drum plane.
    drum_radius_m : float
        Drum radius, m (occupancy grid).
    depth_m : float
        Unprojection depth behind the wall, m.
    n_boot, seed, level :
        Bootstrap settings (:func:`compare.metrics.bootstrap_distances`).
    occupancy_bins : int
        Cells along y and z of the occupancy grid.
    frame_stride : int
        Keep speeds of every ``frame_stride``-th frame only (see Notes of the module).
    steady_window_s : float
        Window of the steady-state test, s.
    bootstrap_by : {"track", "speed"}
        Resample whole tracks (default; see Notes of the module) or single speeds.
    min_jump_mps : float
        Smallest velocity change counted as an impact, m/s.

    Returns
    -------
    dict
        JSON-ready: ``speed`` (``n_simulated``, ``n_tracked``, medians in m/s, percentiles 0..100
        of both as ``quantiles``, and one entry per distance), ``occupancy`` (``js``, ``tv``, ``bins``, ``edges_m`` and both maps as nested
        lists indexed [y][z]), ``median_speed`` per source (``t_s``, ``median_speed_mps`` lists,
        ``steady_time_s`` or None with ``steady_reason``).
    """
    if bootstrap_by not in ("track", "speed"):
        raise ValueError(f"bootstrap_by = {bootstrap_by!r}: allowed 'track' or 'speed'")
    if int(frame_stride) != frame_stride or frame_stride < 1:
        raise ValueError(f"frame_stride = {frame_stride!r}: must be a positive integer")
    sim = to_drum_plane(simulated, camera, depth_m)
    trk = to_drum_plane(tracked, camera, depth_m)
    out: dict = {"camera": camera.to_dict(), "depth_m": float(depth_m)}

    speeds = {name: track_speeds(df, pos_cols=("y_m", "z_m")) for name, df in (("simulated", sim), ("tracked", trk))}
    thinned = {k: v[v["frame"] % int(frame_stride) == 0] for k, v in speeds.items()}
    a = thinned["simulated"]["speed_mps"].to_numpy()
    b = thinned["tracked"]["speed_mps"].to_numpy()
    if a.size < 2 or b.size < 2:
        raise ValueError(
            f"too few speeds to compare ({a.size} simulated, {b.size} tracked): tracks need runs of at "
            f"least 3 consecutive frames"
        )
    groups = {}
    if bootstrap_by == "track":
        groups = {"groups_a": thinned["simulated"]["particle"].to_numpy(),
                  "groups_b": thinned["tracked"]["particle"].to_numpy()}
    dist = bootstrap_distances(a, b, n_boot=n_boot, seed=seed, level=level, **groups)
    out["speed"] = {
        "quantity": "in-plane speed (y-z), m/s",
        "bootstrap_by": bootstrap_by,
        "n_simulated": int(a.size),
        "n_tracked": int(b.size),
        "median_simulated_mps": float(np.median(a)),
        "median_tracked_mps": float(np.median(b)),
        "quantiles": {
            "p": np.linspace(0, 1, 101).tolist(),
            "simulated_mps": np.quantile(a, np.linspace(0, 1, 101)).tolist(),
            "tracked_mps": np.quantile(b, np.linspace(0, 1, 101)).tolist(),
        },
        **{k: r.to_dict() for k, r in dist.items()},
    }

    jumps = {name: velocity_jumps(df, ("y_m", "z_m"), min_jump_mps=min_jump_mps)
             for name, df in (("simulated", sim), ("tracked", trk))}
    ja, jb = jumps["simulated"], jumps["tracked"]
    out["impacts"] = {
        "quantity": "velocity change across a kink of a track (y-z), m/s",
        "min_jump_mps": float(min_jump_mps),
        "n_simulated": int(len(ja)),
        "n_tracked": int(len(jb)),
    }
    if len(ja) >= 5 and len(jb) >= 5:
        groups = {}
        if bootstrap_by == "track":
            groups = {"groups_a": ja["particle"].to_numpy(), "groups_b": jb["particle"].to_numpy()}
        dist = bootstrap_distances(ja["dv_mps"].to_numpy(), jb["dv_mps"].to_numpy(), n_boot=n_boot, seed=seed,
                                   level=level, **groups)
        out["impacts"].update({
            "median_simulated_mps": float(ja["dv_mps"].median()),
            "median_tracked_mps": float(jb["dv_mps"].median()),
            **{k: r.to_dict() for k, r in dist.items()},
        })
    else:
        out["impacts"]["note"] = "fewer than 5 impacts on a side: no distances"

    edges = drum_grid(drum_radius_m, occupancy_bins)
    occ_s = occupancy_map(sim["y_m"], sim["z_m"], edges)
    occ_t = occupancy_map(trk["y_m"], trk["z_m"], edges)
    out["occupancy"] = {
        "bins": int(occupancy_bins),
        "edges_m": edges.tolist(),
        "js": occupancy_distance(occ_s, occ_t, "js"),
        "tv": occupancy_distance(occ_s, occ_t, "tv"),
    }
    # the null level over whole tracks (or single positions with bootstrap_by="speed")
    g_s = sim["particle"].to_numpy() if bootstrap_by == "track" else np.arange(len(sim))
    g_t = trk["particle"].to_numpy() if bootstrap_by == "track" else np.arange(len(trk))
    null = occupancy_null(sim["y_m"], sim["z_m"], g_s, trk["y_m"], trk["z_m"], g_t, edges,
                          n_boot=n_boot, seed=seed, level=level)
    out["occupancy"]["null"] = {k: {kk: vv for kk, vv in v.items() if kk != "value"} for k, v in null.items()}

    med = {}
    for name, v in speeds.items():
        series = median_speed_series(v)
        steady = time_to_steady_state(series["t_s"], series["median_speed_mps"], window_s=steady_window_s)
        med[name] = {
            "t_s": series["t_s"].tolist(),
            "median_speed_mps": series["median_speed_mps"].tolist(),
            "steady_time_s": steady.t_steady_s if steady else None,
            "steady_reason": steady.reason,
        }
    out["median_speed"] = med
    out["occupancy"]["map_simulated"] = occ_s.tolist()
    out["occupancy"]["map_tracked"] = occ_t.tolist()
    return out
