"""One rerun recording (.rrd) that shows experiment and simulation side by side, written without a viewer.

Entity layout (one timeline, ``time``, in seconds; static data has no time)::

    camera/video               EncodedImage   video frames, JPEG
    camera/tracked             Points2D       tracked balls (x_px, y_px, r_px)
    camera/tracked/trails      LineStrips2D   the last ``trail_frames`` positions of every track
    camera/simulated           Points2D       simulated balls projected by the camera model
    camera/model/rim, /hub     LineStrips2D   static: drum rim and hub as the camera model maps them
    camera/model/blades        LineStrips2D   blade outlines (near face) at the rotor angle over time
    mill/drum                  LineStrips3D   static: rims and axial lines of the drum
    mill/rotor                 Transform3D    rotation about +x at the rotor angle
    mill/rotor/hub, /blades    LineStrips3D, Boxes3D   static, in the rotor frame
    mill/balls                 Points3D       simulated balls, coloured by speed
    series/<name>/<source>     Scalars        e.g. series/median_speed/experiment

The default blueprint puts the 2-D camera view and the 3-D mill side by side and the time series
below. Everything time-varying goes through ``send_columns`` in blocks of ``block_frames`` frames
(one call per block, not one ``log`` per frame), so no ``log_time`` timeline is created.

This module is the only place in ballmill that talks to rerun; each ``log_*`` function takes an
open ``rerun.RecordingStream`` and plain arrays or DataFrames, so callers can compose their own.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb

from compare.geometry import MillGeometry

__all__ = [
    "TIMELINE",
    "default_blueprint",
    "log_balls_3d",
    "log_camera_overlay",
    "log_mill",
    "log_points_2d",
    "log_series",
    "log_trails_2d",
    "log_video",
    "write_recording",
]

#: The one timeline of every recording, in seconds.
TIMELINE = "time"

EXPERIMENT_RGB = (255, 140, 0)  # tracked balls: orange
SIMULATION_RGB = (40, 170, 255)  # simulated balls: blue


def _time(t_s) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=np.asarray(t_s, dtype=np.float64))


def _blocks(n: int, size: int):
    for start in range(0, n, max(1, int(size))):
        yield start, min(n, start + max(1, int(size)))


def _frames_of(df: pd.DataFrame, times_s=None):
    """Row order by frame, the frame times, and the number of rows of every frame.

    With ``times_s`` the frames are those times (frames without rows get 0 rows, which clears the
    previous points in the viewer); otherwise the frames present in ``df``.
    """
    df = df.sort_values(["t_s", "particle"] if "particle" in df.columns else ["t_s"], kind="stable")
    t = df["t_s"].to_numpy(dtype=np.float64)
    if times_s is None:
        times, counts = np.unique(t, return_counts=True)
    else:
        times = np.unique(np.asarray(times_s, dtype=np.float64))
        idx = np.searchsorted(times, t)
        ok = (idx < times.size) & (times[np.minimum(idx, times.size - 1)] == t)
        df, idx = df[ok], idx[ok]
        counts = np.bincount(idx, minlength=times.size)
    return df, times, counts


def log_points_2d(
    rec: rr.RecordingStream,
    entity: str,
    points: pd.DataFrame,
    *,
    color=EXPERIMENT_RGB,
    times_s=None,
    block_frames: int = 100,
    default_radius_px: float = 3.0,
) -> int:
    """Per-frame 2-D points (``t_s, x_px, y_px`` and optionally ``r_px``, ``particle``).

    Returns
    -------
    int
        Number of frames logged.
    """
    df, times, counts = _frames_of(points, times_s)
    xy = df[["x_px", "y_px"]].to_numpy(dtype=np.float32)
    r = df["r_px"].to_numpy(dtype=np.float32) if "r_px" in df.columns else np.full(len(df), default_radius_px, np.float32)
    ends = np.concatenate([[0], np.cumsum(counts)])
    for a, b in _blocks(times.size, block_frames):
        rows = slice(ends[a], ends[b])
        cols = rr.Points2D.columns(positions=xy[rows], radii=r[rows]).partition(counts[a:b])
        rec.send_columns(entity, indexes=[_time(times[a:b])], columns=cols)
    rec.log(entity, rr.Points2D.from_fields(colors=[color]), static=True)
    return int(times.size)


def log_trails_2d(
    rec: rr.RecordingStream,
    entity: str,
    tracks: pd.DataFrame,
    *,
    trail_frames: int = 10,
    color=EXPERIMENT_RGB,
    block_frames: int = 100,
) -> int:
    """Trails: at every frame, each track present as a line through its last ``trail_frames`` frames.

    Parameters
    ----------
    tracks : DataFrame
        ``frame, t_s, particle, x_px, y_px``.
    """
    df = tracks.sort_values(["particle", "frame"], kind="stable")
    part = df["particle"].to_numpy()
    frame = df["frame"].to_numpy()
    xy = df[["x_px", "y_px"]].to_numpy(dtype=np.float32)
    # Row i's trail: rows of the same particle with frame in [frame_i - trail_frames, frame_i].
    _, code = np.unique(part, return_inverse=True)  # ascending, like the sort above
    key = code.astype(np.float64) * (frame.max() - frame.min() + trail_frames + 2) + (frame - frame.min())
    first = np.searchsorted(key, key - trail_frames, side="left")
    by_time = np.argsort(df["t_s"].to_numpy(), kind="stable")
    t_sorted = df["t_s"].to_numpy()[by_time]
    times, counts = np.unique(t_sorted, return_counts=True)
    ends = np.concatenate([[0], np.cumsum(counts)])
    for a, b in _blocks(times.size, block_frames):
        rows = by_time[ends[a] : ends[b]]
        strips = [xy[first[i] : i + 1] for i in rows]
        cols = rr.LineStrips2D.columns(strips=strips).partition(counts[a:b])
        rec.send_columns(entity, indexes=[_time(times[a:b])], columns=cols)
    rec.log(entity, rr.LineStrips2D.from_fields(colors=[color], radii=[0.5]), static=True)
    return int(times.size)


def log_video(
    rec: rr.RecordingStream,
    entity: str,
    frames: Iterable,
    *,
    jpeg_quality: int = 85,
    block_frames: int = 50,
    progress=None,
) -> int:
    """Video frames as JPEG-compressed images.

    Parameters
    ----------
    frames : iterable of (float, ndarray)
        ``(t_s, image)`` pairs; images (H, W) gray or (H, W, 3) RGB, uint8 or uint16 (16-bit data
        is scaled to 8 bits by its own maximum per frame). Consumed lazily, one block at a time.
    progress : callable, optional
        Called with the number of frames done after every block.
    """
    import cv2

    if not 1 <= int(jpeg_quality) <= 100:
        raise ValueError(f"jpeg_quality = {jpeg_quality!r}: must be within 1..100")
    params = [int(cv2.IMWRITE_JPEG_QUALITY), int(jpeg_quality)]
    done = 0
    t_buf, blob_buf = [], []

    def flush():
        nonlocal done
        if t_buf:
            cols = rr.EncodedImage.columns(blob=blob_buf, media_type=["image/jpeg"] * len(blob_buf))
            rec.send_columns(entity, indexes=[_time(t_buf)], columns=cols)
            done += len(t_buf)
            t_buf.clear()
            blob_buf.clear()
            if progress is not None:
                progress(done)

    for t, img in frames:
        a = np.asarray(img)
        if a.dtype != np.uint8:
            top = float(a.max()) or 1.0
            a = np.clip(np.round(a.astype(np.float64) * (255.0 / top)), 0, 255).astype(np.uint8)
        if a.ndim == 3:
            a = np.ascontiguousarray(a[..., 2::-1])  # RGB in, OpenCV encodes BGR
        ok, buf = cv2.imencode(".jpg", a, params)
        if not ok:
            raise ValueError(f"frame at t = {t} s: could not be JPEG-encoded (shape {a.shape})")
        t_buf.append(float(t))
        blob_buf.append(buf.tobytes())
        if len(t_buf) >= block_frames:
            flush()
    flush()
    return done


def _circle(radius_m: float, x_m: float, n: int = 96) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, n + 1)
    return np.column_stack([np.full(a.size, x_m), radius_m * np.cos(a), radius_m * np.sin(a)])


def log_mill(rec: rr.RecordingStream, geometry: MillGeometry, times_s, *, entity: str = "mill") -> None:
    """The drum (static), the rotor (static parts in its own frame) and its angle over time.

    Blade k is logged at its t = 0 angle; ``mill/rotor`` carries the rotation ``omega * t`` about +x.
    """
    g = geometry
    half = 0.5 * g.drum_length_m
    strips = [_circle(g.drum_radius_m, -half), _circle(g.drum_radius_m, half)]
    for a in np.linspace(0, 2 * np.pi, 8, endpoint=False):
        y, z = g.drum_radius_m * np.cos(a), g.drum_radius_m * np.sin(a)
        strips.append(np.array([[-half, y, z], [half, y, z]]))
    rec.log(f"{entity}/drum", rr.LineStrips3D(strips, colors=[(160, 160, 160)], radii=[0.0004]), static=True)
    if g.hub_radius_m > 0:
        hub = [_circle(g.hub_radius_m, -half, 32), _circle(g.hub_radius_m, half, 32)]
        rec.log(f"{entity}/rotor/hub", rr.LineStrips3D(hub, colors=[(120, 120, 120)], radii=[0.0004]), static=True)
    if g.n_blades:
        th = g.blade_angle0_rad
        s_mid = 0.5 * (g.hub_radius_m + g.tip_radius_m)
        centers = np.column_stack([0.5 * (g.blade_x_lo_m + g.blade_x_hi_m), s_mid * np.cos(th), s_mid * np.sin(th)])
        half_sizes = np.column_stack(
            [0.5 * (g.blade_x_hi_m - g.blade_x_lo_m), 0.5 * (g.tip_radius_m - g.hub_radius_m), g.blade_half_thickness_m]
        )
        # A box's local axes are (x, s, w); turning it by theta about +x maps local y onto s_hat.
        quats = np.column_stack([np.sin(th / 2), np.zeros_like(th), np.zeros_like(th), np.cos(th / 2)])
        rec.log(
            f"{entity}/rotor/blades",
            rr.Boxes3D(half_sizes=half_sizes, centers=centers, quaternions=quats, colors=[(90, 90, 110)],
                       fill_mode="solid"),
            static=True,
        )
    t = np.unique(np.asarray(times_s, dtype=np.float64))
    if t.size:
        ang = g.rotor_angle(t)
        q = np.column_stack([np.sin(ang / 2), np.zeros_like(ang), np.zeros_like(ang), np.cos(ang / 2)])
        rec.send_columns(f"{entity}/rotor", indexes=[_time(t)], columns=rr.Transform3D.columns(quaternion=q))


def log_camera_overlay(rec: rr.RecordingStream, camera, geometry: MillGeometry, times_s, *,
                       entity: str = "camera/model", block_frames: int = 100) -> None:
    """Drum rim, hub and blade outlines drawn with the camera model over the video.

    Where the overlay sits on the recorded rim shows at a glance whether the camera fit is right.
    Blades are drawn at the axial position of their face nearest the camera.
    """
    g = geometry
    a = np.linspace(0, 2 * np.pi, 181)
    ring = lambda r: camera.project(np.column_stack([np.full(a.size, g.wall_x_m), r * np.cos(a), r * np.sin(a)]))
    color = [(255, 255, 0)]
    rec.log(f"{entity}/rim", rr.LineStrips2D([ring(g.drum_radius_m)], colors=color, radii=[0.5]), static=True)
    if g.hub_radius_m > 0:
        rec.log(f"{entity}/hub", rr.LineStrips2D([ring(g.hub_radius_m)], colors=color, radii=[0.5]), static=True)
    t = np.unique(np.asarray(times_s, dtype=np.float64))
    if not g.n_blades or not t.size:
        return
    theta = g.blade_angles(t)  # (T, K)
    s_lo, s_hi = g.hub_radius_m, g.tip_radius_m[None, :]
    h = g.blade_half_thickness_m[None, :]
    c, sn = np.cos(theta), np.sin(theta)
    corners = []
    for s_, w_ in ((s_lo, -h), (s_hi, -h), (s_hi, h), (s_lo, h), (s_lo, -h)):
        y = s_ * c - w_ * sn
        z = s_ * sn + w_ * c
        x = np.broadcast_to(np.minimum(g.blade_x_hi_m, g.wall_x_m)[None, :], y.shape)
        corners.append(camera.project(np.stack([x, y, z], axis=-1)))
    outline = np.stack(corners, axis=2).astype(np.float32)  # (T, K, 5, 2)
    for a0, b0 in _blocks(t.size, block_frames):
        strips = [outline[i, k] for i in range(a0, b0) for k in range(g.n_blades)]
        cols = rr.LineStrips2D.columns(strips=strips).partition([g.n_blades] * (b0 - a0))
        rec.send_columns(f"{entity}/blades", indexes=[_time(t[a0:b0])], columns=cols)
    rec.log(f"{entity}/blades", rr.LineStrips2D.from_fields(colors=color, radii=[0.5]), static=True)


def speed_colors(speed_mps: np.ndarray, vmax_mps: float) -> np.ndarray:
    """RGB uint8 (N, 3) from a viridis-like ramp, 0 m/s dark blue to ``vmax_mps`` yellow."""
    from matplotlib import colormaps

    u = np.clip(np.asarray(speed_mps, dtype=np.float64) / max(vmax_mps, 1e-12), 0.0, 1.0)
    return (colormaps["viridis"](u)[:, :3] * 255).astype(np.uint8)


def log_balls_3d(
    rec: rr.RecordingStream,
    entity: str,
    trajectories: pd.DataFrame,
    *,
    radius_m: float,
    vmax_mps: float | None = None,
    block_frames: int = 100,
) -> int:
    """Simulated balls in 3-D, coloured by speed.

    Parameters
    ----------
    trajectories : DataFrame
        ``frame, t_s, particle, x_m, y_m, z_m`` and, for colours, ``vx_mps, vy_mps, vz_mps``.
    radius_m : float
        Ball radius, m.
    vmax_mps : float, optional
        Speed at the top of the colour ramp, m/s (default: the 99th percentile).
    """
    df, times, counts = _frames_of(trajectories)
    pos = df[["x_m", "y_m", "z_m"]].to_numpy(dtype=np.float32)
    if {"vx_mps", "vy_mps", "vz_mps"} <= set(df.columns):
        speed = np.sqrt(np.sum(df[["vx_mps", "vy_mps", "vz_mps"]].to_numpy(dtype=np.float64) ** 2, axis=1))
        if vmax_mps is None:
            vmax_mps = float(np.quantile(speed, 0.99)) if speed.size else 1.0
        colors = speed_colors(speed, vmax_mps)
    else:
        colors = np.tile(np.array(SIMULATION_RGB, np.uint8), (len(df), 1))
    ends = np.concatenate([[0], np.cumsum(counts)])
    for a, b in _blocks(times.size, block_frames):
        rows = slice(ends[a], ends[b])
        cols = rr.Points3D.columns(positions=pos[rows], colors=colors[rows]).partition(counts[a:b])
        rec.send_columns(entity, indexes=[_time(times[a:b])], columns=cols)
    rec.log(entity, rr.Points3D.from_fields(radii=[float(radius_m)]), static=True)
    return int(times.size)


def log_series(rec: rr.RecordingStream, entity: str, t_s, values, *, name: str | None = None, color=None) -> int:
    """One scalar time series (e.g. median speed in m/s, motor power in W)."""
    t = np.asarray(t_s, dtype=np.float64).ravel()
    v = np.asarray(values, dtype=np.float64).ravel()
    if t.shape != v.shape:
        raise ValueError(f"{entity}: t_s has {t.size} values but values has {v.size}")
    keep = np.isfinite(v)
    rec.send_columns(entity, indexes=[_time(t[keep])], columns=rr.Scalars.columns(scalars=v[keep]))
    style = {"names": [name or entity.rsplit("/", 1)[-1]]}
    if color is not None:
        style["colors"] = [color]
    rec.log(entity, rr.SeriesLines(**style), static=True)
    return int(keep.sum())


def default_blueprint(series_groups=("median_speed", "motor_power")) -> rrb.Blueprint:
    """2-D camera view and 3-D mill side by side, one time-series view per group below."""
    top = rrb.Horizontal(
        rrb.Spatial2DView(origin="/camera", name="camera: video, tracked (orange), simulated (blue)"),
        rrb.Spatial3DView(origin="/mill", name="simulated mill"),
        column_shares=[1, 1],
    )
    bottom = rrb.Horizontal(*[rrb.TimeSeriesView(origin=f"/series/{g}", name=g.replace("_", " ")) for g in series_groups])
    return rrb.Blueprint(rrb.Vertical(top, bottom, row_shares=[3, 1]), collapse_panels=True)


def write_recording(
    path,
    *,
    video=None,
    tracks: pd.DataFrame | None = None,
    simulated_2d: pd.DataFrame | None = None,
    trajectories: pd.DataFrame | None = None,
    geometry: MillGeometry | None = None,
    camera=None,
    ball_radius_m: float = 0.0025,
    series: dict | None = None,
    trail_frames: int = 10,
    block_frames: int = 100,
    jpeg_quality: int = 85,
    app_id: str = "ballmill",
    recording_id: str | None = None,
    overwrite: bool = False,
) -> Path:
    """Write the side-by-side recording to ``path`` (an .rrd file), without a viewer.

    Parameters
    ----------
    path : str or Path
        Output ``.rrd``; written under a temporary name and renamed when complete.
    video : iterable of (float, ndarray), optional
        ``(t_s, frame)`` pairs of the recorded video (see :func:`log_video`).
    tracks : DataFrame, optional
        Tracked balls (design.md tracks table: ``frame, t_s, particle, x_px, y_px, r_px``).
    simulated_2d : DataFrame, optional
        Simulated balls in image pixels, e.g. from :func:`compare.observe.observe_trajectories`.
    trajectories : DataFrame, optional
        Simulator ``trajectories.parquet`` table for the 3-D view.
    geometry : MillGeometry, optional
        Drum and rotor for the 3-D view.
    camera : ChamberCamera, optional
        With ``geometry``: draw rim, hub and blades over the 2-D view (:func:`log_camera_overlay`).
    ball_radius_m : float
        Ball radius for the 3-D view, m.
    series : dict, optional
        ``{group: {source: (t_s, values)}}``, e.g. ``{"median_speed": {"experiment": (t, m),
        "simulation": (t2, m2)}, "motor_power": {"simulation": (t2, p)}}``; logged under
        ``series/<group>/<source>``; units in the group name's docs (m/s, W).
    trail_frames : int
        Frames in each track's trail (0: no trails).
    recording_id : str, optional
        Fixed recording id (default: derived from the file name, so reruns are reproducible).
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    Path
        The written file.
    """
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"path = {str(path)!r}: the recording must end in .rrd")
    if path.exists() and not overwrite:
        raise FileExistsError(f"path = {str(path)!r} exists; pass overwrite=True or choose another name")
    if int(trail_frames) < 0:
        raise ValueError(f"trail_frames = {trail_frames!r}: must be >= 0")
    series = series or {}
    tmp = path.with_name(f".{path.name}.{os.getpid()}.partial")
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(app_id, recording_id=recording_id or path.stem)
    try:
        rec.save(str(tmp), default_blueprint=default_blueprint(tuple(series) or ("median_speed",)))
        if video is not None:
            log_video(rec, "camera/video", video, jpeg_quality=jpeg_quality, block_frames=min(block_frames, 50))
        if tracks is not None and len(tracks):
            log_points_2d(rec, "camera/tracked", tracks, color=EXPERIMENT_RGB, block_frames=block_frames)
            if trail_frames:
                log_trails_2d(rec, "camera/tracked/trails", tracks, trail_frames=trail_frames, block_frames=block_frames)
        if simulated_2d is not None and len(simulated_2d):
            log_points_2d(rec, "camera/simulated", simulated_2d, color=SIMULATION_RGB, block_frames=block_frames)
        if trajectories is not None and len(trajectories):
            log_balls_3d(rec, "mill/balls", trajectories, radius_m=ball_radius_m, block_frames=block_frames)
        if geometry is not None:
            times = trajectories["t_s"].to_numpy() if trajectories is not None else []
            log_mill(rec, geometry, times)
            if camera is not None:
                cam_times = [df["t_s"].to_numpy() for df in (tracks, simulated_2d) if df is not None and len(df)]
                log_camera_overlay(rec, camera, geometry, np.concatenate(cam_times) if cam_times else times,
                                   block_frames=block_frames)
        colors = {"experiment": EXPERIMENT_RGB, "simulation": SIMULATION_RGB}
        for group, sources in series.items():
            for source, (t, v) in sources.items():
                log_series(rec, f"series/{group}/{source}", t, v, name=source, color=colors.get(source))
        rec.flush()
        rec.disconnect()
        os.replace(tmp, path)
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise
    return path
