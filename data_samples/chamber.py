"""Chamber clips: the mill seen along its axis through the transparent end wall.

Geometry defaults are physics.md section 6 (and the simulator's reference rotor): drum radius
0.065 m, length 0.15 m, hub radius 0.015 m, 4 blades 5 mm thick, tip radius 0.05 m, axial width
25 mm, blade centres staggered along the shaft at a pitch of 1.5 widths around x = 0, blade ``k``
at angle ``initial_angle + k * 360 / n_blades + Theta(t)`` (``s_hat = (cos, sin)`` in the y-z plane),
``Theta = Omega t``, or with a start-up ramp the simulator's ``Omega0 t + alpha t^2 / 2`` up to ``ramp_s``
and linear after.

Camera: see :mod:`data_samples.chamber_raster` (optionally rolled by ``roll_deg``). The drum
axis appears at the image centre ``((W - 1) / 2, (H - 1) / 2)``; orthographic by default (``px_per_m`` everywhere), or a pinhole on
the axis ``distance_m`` in front of the wall (scale ``S(x) = px_per_m * D / (L/2 + D - x)``).
A ball's truth position is its projected centre ``x_px = cu + S(x) right``, ``y_px = cv - S(x) up`` with
``r_px = radius * S(x)`` (under perspective the silhouette of a sphere is very slightly larger
and not centred exactly there; the exact silhouette is what is drawn).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from . import checks
from .looks import FRONT_LIGHT, add_noise, vignette_gain
from .raster import blur_weights
from .output import (FrameSink, check_out_dir, check_video_options, quantize, staged_dir,
                     write_truth)
from .result import RenderResult, progress_bar

TRACK_COLUMNS = ("frame", "t_s", "particle", "x_m", "y_m", "z_m")
TILE_PX = 16


class _Scene(NamedTuple):
    """Camera and rotor of a chamber render (see render_chamber for the meaning)."""

    W: int
    H: int
    cu: float
    cv: float
    S: float
    cr: float
    sr: float
    k0: float
    k1: float
    ss: int
    xw: float
    Rd: float
    L: float
    rh: float
    blades0: np.ndarray
    omega: float
    dim: float
    alpha: float = 0.0
    ramp: float = 0.0


def _turned(sc: _Scene, t: float) -> float:
    """Angle the rotor has turned through at ``t`` (s), rad (the simulator's closed form)."""
    r = sc.ramp - min(t, sc.ramp)
    return sc.omega * t + 0.5 * sc.alpha * (r * r - sc.ramp * sc.ramp)


def _project(sc: _Scene, xyz: np.ndarray, rad: np.ndarray):
    """Projected centres (px) and radii (px) of balls at ``xyz`` (n, 3) m."""
    scale = sc.S if sc.k1 == 0.0 else sc.S / (sc.k0 + sc.k1 * xyz[:, 0])
    u = sc.cu + scale * (xyz[:, 1] * sc.cr - xyz[:, 2] * sc.sr)
    v = sc.cv - scale * (xyz[:, 1] * sc.sr + xyz[:, 2] * sc.cr)
    return u, v, rad * scale


def _render_instant(sc: _Scene, t: float, xyz: np.ndarray, rad: np.ndarray, img: np.ndarray):
    """Ray cast the scene at time ``t`` (s) into ``img``; return per-ball visible and total
    sub-sample counts."""
    from .chamber_raster import bin_balls, render_chamber_frame, silhouette_count

    nb = sc.blades0.shape[0]
    blades = np.zeros((nb, 8))
    blades[:, :6] = sc.blades0
    blades[:, 0] += _turned(sc, t)
    blades[:, 6] = np.cos(blades[:, 0])
    blades[:, 7] = np.sin(blades[:, 0])
    balls = np.column_stack([xyz, rad])
    u, v, r_px = _project(sc, xyz, rad)
    # bounding radius: under perspective a sphere's silhouette is an ellipse, longer by up to
    # 1 / cos(angle off the axis), and a near sphere subtends a little more than R / distance
    if sc.k1 == 0.0:
        brad = r_px + 1.5
    else:
        dist_axial = -1.0 / sc.k1 * (sc.k0 + sc.k1 * xyz[:, 0])  # camera to centre along x
        rho = np.hypot(xyz[:, 1], xyz[:, 2])
        dist = np.hypot(dist_axial, rho)
        stretch = dist / dist_axial / np.sqrt(np.clip(1.0 - (rad / dist) ** 2, 1e-6, None))
        brad = r_px * stretch * 1.05 + 1.5
    ntx, nty = (sc.W + TILE_PX - 1) // TILE_PX, (sc.H + TILE_PX - 1) // TILE_PX
    start, items = bin_balls(u, v, brad, TILE_PX, ntx, nty)
    visible = np.zeros(len(u), np.int64)
    total = np.zeros(len(u), np.int64)
    render_chamber_frame(img, visible, total, sc.cu, sc.cv, sc.S, sc.cr, sc.sr, sc.k0, sc.k1,
                         sc.ss, sc.xw, sc.Rd, sc.L, sc.rh, blades, balls, u, v, brad, start,
                         items, TILE_PX, ntx, FRONT_LIGHT, sc.dim)
    # balls reaching beyond the image: count their whole silhouette
    edge = np.flatnonzero((u - brad < 0) | (v - brad < 0) | (u + brad > sc.W - 1)
                          | (v + brad > sc.H - 1))
    for m in edge:
        total[m] = silhouette_count(sc.cu, sc.cv, sc.S, sc.cr, sc.sr, sc.k0, sc.k1, sc.ss,
                                    balls[m], u[m], v[m], brad[m])
    return visible, total


def _motion(df, xyz: np.ndarray):
    """Per row: first and second differences of its particle's position per frame interval.

    The quadratic through the previous, own and next positions gives, at ``f`` frame
    intervals from the row's frame, ``xyz + f * d1 + f**2 * d2``; with one neighbour it is
    linear, with none constant.
    """
    n = len(xyz)
    prv, nxt = np.zeros_like(xyz), np.zeros_like(xyz)
    has_p, has_n = np.zeros(n, bool), np.zeros(n, bool)
    order = np.lexsort((df["frame"].to_numpy(), df["particle"].to_numpy()))
    f, p = df["frame"].to_numpy()[order], df["particle"].to_numpy()[order]
    linked = (p[1:] == p[:-1]) & (f[1:] == f[:-1] + 1)
    early, late = order[:-1][linked], order[1:][linked]
    nxt[early], has_n[early] = xyz[late], True
    prv[late], has_p[late] = xyz[early], True
    both = (has_p & has_n)[:, None]
    d1 = np.where(both, 0.5 * (nxt - prv),
                  np.where(has_n[:, None], nxt - xyz, np.where(has_p[:, None], xyz - prv, 0.0)))
    d2 = np.where(both, 0.5 * (nxt - 2.0 * xyz + prv), 0.0)
    return d1, d2


def _frame_clock(frames: np.ndarray, t: np.ndarray, fps):
    """Frame rate and time of frame 0 from the table: ``t_s = t0 + frame / fps`` for every row.

    Returns
    -------
    fps : float
        Given, or fitted from the table (at least two distinct frames needed).
    t0 : float
        Time of frame 0 (s); the rotor turns with this clock, as in the simulation.
    """
    fu, idx = np.unique(frames, return_index=True)
    tu = t[idx]
    if fps is None:
        if len(fu) < 2:
            raise ValueError("fps = None: cannot infer the frame rate from a single frame; "
                             "give fps")
        dt, _ = np.polyfit(fu.astype(float), tu, 1)
        if not dt > 0:
            raise ValueError("fps = None: t_s does not increase with frame; give fps")
        fps = 1.0 / dt
        if abs(fps - round(fps, 3)) < 1e-9 * fps:  # a fit's round-off of a rate given in mHz
            fps = round(fps, 3)
    fps = checks.positive("fps", fps, "Hz")
    t0 = float(np.median(t - frames / fps))
    resid = np.abs(t - frames / fps - t0).max()
    if resid > 1e-6 / fps:
        raise ValueError(f"tracks: t_s is not t0 + frame / fps for fps = {fps:g} (off by up to "
                         f"{resid:.3g} s); give the right fps or fix t_s")
    return fps, t0


def load_tracks(tracks):
    """Return ``tracks`` (DataFrame, a .csv / .parquet path, or a simulator run folder holding
    ``trajectories.parquet``) as a validated DataFrame."""
    import pandas as pd

    if isinstance(tracks, (str, Path)):
        path = Path(tracks)
        if path.is_dir():  # a simulator run folder
            path = path / "trajectories.parquet"
        if not path.is_file():
            raise FileNotFoundError(f"--tracks {path}: file not found")
        if path.suffix.lower() == ".parquet":
            df = pd.read_parquet(path)
        elif path.suffix.lower() == ".csv":
            df = pd.read_csv(path)
        else:
            raise ValueError(f"--tracks {path}: allowed are .csv and .parquet tables")
    elif isinstance(tracks, pd.DataFrame):
        df = tracks
    else:
        raise ValueError(f"tracks = {type(tracks).__name__}: give a DataFrame or a .csv/.parquet path")
    missing = [c for c in TRACK_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"tracks: missing column(s) {', '.join(missing)}; needed are "
                         f"{', '.join(TRACK_COLUMNS)}")
    if len(df) == 0:
        raise ValueError("tracks: the table has no rows")
    cols = list(TRACK_COLUMNS) + (["radius_m"] if "radius_m" in df.columns else [])
    df = df[cols].copy()
    for c in cols:
        v = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float)
        if not np.all(np.isfinite(v)):
            bad = int(np.flatnonzero(~np.isfinite(v))[0])
            raise ValueError(f"tracks: column {c} row {bad} = {df[c].iloc[bad]!r}: must be a finite number")
        df[c] = v
    for c in ("frame", "particle"):
        v = df[c].to_numpy()
        if np.any(v != np.round(v)) or np.any(v < 0):
            raise ValueError(f"tracks: column {c} must hold integers >= 0")
        df[c] = v.astype(np.int64)
    if df.duplicated(["frame", "particle"]).any():
        raise ValueError("tracks: a (frame, particle) pair appears more than once")
    return df.sort_values(["frame", "particle"], kind="stable").reset_index(drop=True)


def rotor_blades(n_blades, thickness_m, tip_radius_m, width_m, hub_radius_m, centers_m=None,
                 angles_rad=None):
    """Blade table at t = 0: rows (theta0, half thickness, root s, tip radius, x_lo, x_hi).

    Defaults as the simulator's rotor: centres at a pitch of 1.5 widths around x = 0, angles
    ``k * 2 pi / n_blades``.
    """
    if centers_m is None:
        centers = (np.arange(n_blades) - 0.5 * (n_blades - 1)) * 1.5 * width_m
    else:
        centers = np.asarray(centers_m, dtype=float)
    if angles_rad is None:
        angles = 2 * math.pi * np.arange(n_blades) / max(n_blades, 1)
    else:
        angles = np.asarray(angles_rad, dtype=float)
    hb = 0.5 * thickness_m
    s_root = math.sqrt(max(hub_radius_m**2 - hb**2, 0.0))
    rows = [(angles[k], hb, s_root, tip_radius_m,
             centers[k] - 0.5 * width_m, centers[k] + 0.5 * width_m) for k in range(n_blades)]
    return np.array(rows, dtype=float).reshape(n_blades, 6)


def options_from_run(run_dir) -> dict:
    """Chamber render options that match a simulator run: ball radius, drum, rotor.

    Reads ``scene.json`` of the run folder (the simulator's resolved scene) and returns the
    keyword arguments of :func:`render_chamber` it determines: ``radius_m``, ``drum_radius_m``,
    ``drum_length_m`` and, with a ``[rotor]`` table, ``hub_radius_m``, ``n_blades``,
    ``blade_thickness_m``, ``tip_radius_m``, ``blade_width_m``, ``rpm``, ``blade_centers_m``,
    ``blade_angles_deg``, ``ramp_s``, ``rpm_start``; without one, no hub and no blades.

    Raises
    ------
    FileNotFoundError
        If the folder has no ``scene.json``.
    ValueError
        If the scene is not a drum scene.
    """
    import json

    path = Path(run_dir) / "scene.json"
    if not path.is_file():
        raise FileNotFoundError(f"--tracks {run_dir}: no scene.json in this run folder")
    cfg = json.loads(path.read_text())
    if "drum" not in cfg:
        kind = cfg.get("scene", {}).get("type")
        raise ValueError(f"--tracks {run_dir}: scene type {kind!r} has no [drum]; a chamber "
                         f"render needs a mill scene")
    out = {"radius_m": cfg["balls"]["radius_m"], "drum_radius_m": cfg["drum"]["radius_m"],
           "drum_length_m": cfg["drum"]["length_m"]}
    rotor = cfg.get("rotor")
    if not rotor:
        out.update(hub_radius_m=0.0, n_blades=0)
        return out
    keys = {"hub_radius_m": "hub_radius_m", "blades": "n_blades",
            "thickness_m": "blade_thickness_m", "tip_radius_m": "tip_radius_m",
            "axial_width_m": "blade_width_m", "rpm": "rpm", "axial_centers_m": "blade_centers_m",
            "angles_deg": "blade_angles_deg", "ramp_s": "ramp_s", "rpm_start": "rpm_start"}
    out.update({mine: rotor[theirs] for theirs, mine in keys.items() if theirs in rotor})
    return out


def render_chamber(out_dir, tracks, *, radius_m: float = 0.0025, px_per_m: float | None = None,
                   fps: float | None = None, width_px: int = 800, height_px: int = 800,
                   drum_radius_m: float = 0.065, drum_length_m: float = 0.15,
                   hub_radius_m: float = 0.015, n_blades: int = 4, blade_thickness_m: float = 0.005,
                   tip_radius_m: float = 0.05, blade_width_m: float = 0.025,
                   blade_centers_m=None, blade_angles_deg=None, rpm: float = 1300.0,
                   initial_angle_deg: float = 0.0, ramp_s: float = 0.0, rpm_start: float = 0.0,
                   distance_m: float | None = None, roll_deg: float = 0.0,
                   exposure_s: float = 0.0, supersample: int = 3,
                   noise_sigma: float = 0.008, shot_noise_e: float | None = None,
                   vignette: float = 0.1, depth_dimming_per_m: float = 3.0, bit_depth: int = 8,
                   video_format: str = "png", seed: int = 0, force: bool = False,
                   progress: bool | None = None) -> RenderResult:
    """Render the transparent-end-wall view of the mill from a table of ball positions.

    Parameters
    ----------
    out_dir : str or Path
        Output folder; must not exist or be empty unless ``force``.
    tracks : DataFrame or path
        Columns ``frame, t_s, particle, x_m, y_m, z_m`` (sim frame, m; optional ``radius_m``):
        a DataFrame, a .csv or .parquet file, or a simulator run folder (its
        ``trajectories.parquet``).
        Frames ``0 .. max(frame)`` are rendered; a frame without rows shows no balls.
    radius_m : float
        Ball radius (m, > 0) when ``tracks`` has no ``radius_m`` column.
    px_per_m : float or None
        Scale at the wall plane (px/m); None: the drum fills 94 % of the smaller image side.
    fps : float or None
        Frame rate (Hz); None: fitted to ``t_s = t0 + frame / fps`` over the table. Every row
        must follow that clock; the rotor turns with it (blade angles at ``t0 + frame / fps``).
    width_px, height_px : int
        Frame size (px).
    drum_radius_m, drum_length_m, hub_radius_m : float
        Drum inner radius and length, rotor hub radius (m).
    n_blades : int
        Number of blades (0..64).
    blade_thickness_m, tip_radius_m, blade_width_m : float
        Blade thickness, tip radius and axial width (m).
    blade_centers_m : sequence of float or None
        Axial blade centres (m); None: pitch 1.5 widths around x = 0.
    blade_angles_deg : sequence of float or None
        Blade angles at ``t = 0`` before ``initial_angle_deg`` is added (deg); None:
        ``k * 360 / n_blades``.
    rpm : float
        Rotor speed (1/min, counter-clockwise about +x); the final speed with a ramp.
    initial_angle_deg : float
        Angle of blade 0 at ``t = 0`` (deg).
    ramp_s, rpm_start : float
        Start-up ramp as the simulator's ``[rotor]``: from ``rpm_start`` (1/min) at ``t = 0`` to
        ``rpm`` at constant angular acceleration over ``ramp_s`` (s); ``ramp_s = 0``: constant speed.
    distance_m : float or None
        Pinhole distance in front of the wall (m); None: orthographic.
    roll_deg : float
        Camera roll (deg, |roll| <= 45): the sim +y axis appears turned counter-clockwise from
        image right.
    exposure_s : float
        Exposure time (s, 0 .. 1 / fps); > 0 integrates over the exposure (motion blur): balls
        follow the quadratic through their previous, own and next positions, blades turn
        exactly. Visible fractions are those at mid-exposure, the time of the truth positions.
    supersample : int
        Sub-samples per pixel along each axis (1..8).
    noise_sigma, shot_noise_e, vignette :
        Sensor noise (fraction of full scale; electrons at full scale) and vignetting (0..0.9).
    depth_dimming_per_m : float
        Balls get darker by this fraction per metre behind the wall (the light enters there).
    bit_depth, video_format, seed, force, progress :
        As in :func:`data_samples.render.render_drop`.

    Returns
    -------
    RenderResult
    """
    df = load_tracks(tracks)
    W = checks.integer("width_px", width_px, lo=16, hi=8192)
    H = checks.integer("height_px", height_px, lo=16, hi=8192)
    Rd = checks.positive("drum_radius_m", drum_radius_m, "m")
    L = checks.positive("drum_length_m", drum_length_m, "m")
    rh = checks.number("hub_radius_m", hub_radius_m, lo=0.0, hi=Rd, hi_open=True, unit="m")
    nb = checks.integer("n_blades", n_blades, lo=0, hi=64)
    thick = checks.number("blade_thickness_m", blade_thickness_m, lo=0.0, lo_open=True,
                          hi=max(2 * rh, 1e-12), hi_open=True, unit="m") if nb else 0.0
    rt = checks.number("tip_radius_m", tip_radius_m, lo=rh, hi=Rd, lo_open=True,
                       unit="m") if nb else rh
    bw = checks.positive("blade_width_m", blade_width_m, "m") if nb else 0.0
    rpm = checks.number("rpm", rpm, lo=-1e5, hi=1e5, unit="1/min")
    ang0 = checks.number("initial_angle_deg", initial_angle_deg, unit="deg")
    ramp = checks.number("ramp_s", ramp_s, lo=0.0, unit="s")
    rpm0 = checks.number("rpm_start", rpm_start, lo=-1e5, hi=1e5, unit="1/min") if ramp > 0 else rpm
    if px_per_m is None:
        px_per_m = 0.47 * min(W, H) / Rd
    S = checks.positive("px_per_m", px_per_m, "px/m")
    if distance_m is not None:
        distance_m = checks.positive("distance_m", distance_m, "m")
    roll = checks.number("roll_deg", roll_deg, lo=-45.0, hi=45.0, unit="deg")
    ss = checks.integer("supersample", supersample, lo=1, hi=8)
    sigma = checks.number("noise_sigma", noise_sigma, lo=0.0, hi=1.0)
    if shot_noise_e is not None:
        shot_noise_e = checks.positive("shot_noise_e", shot_noise_e, "electrons")
    vig = checks.number("vignette", vignette, lo=0.0, hi=0.9)
    dim = checks.number("depth_dimming_per_m", depth_dimming_per_m, lo=0.0, hi=1e3, unit="1/m")
    bit_depth = check_video_options(video_format, bit_depth)
    seed = checks.integer("seed", seed, lo=0)
    if "radius_m" in df.columns:
        rad = df["radius_m"].to_numpy()
        if np.any(rad <= 0):
            raise ValueError("tracks: column radius_m must be > 0 m")
    else:
        rad = np.full(len(df), checks.positive("radius_m", radius_m, "m"))
    centers = None
    if blade_centers_m is not None and nb:
        centers = [checks.number(f"blade_centers_m[{k}]", c, lo=-L / 2, hi=L / 2, unit="m")
                   for k, c in enumerate(blade_centers_m)]
        if len(centers) != nb:
            raise ValueError(f"blade_centers_m: {len(centers)} values given, n_blades = {nb}")
    angles = None
    if blade_angles_deg is not None and nb:
        angles = [math.radians(checks.number(f"blade_angles_deg[{k}]", a, unit="deg"))
                  for k, a in enumerate(blade_angles_deg)]
        if len(angles) != nb:
            raise ValueError(f"blade_angles_deg: {len(angles)} values given, n_blades = {nb}")
    frames = df["frame"].to_numpy()
    t = df["t_s"].to_numpy()
    fps, t0 = _frame_clock(frames, t, fps)
    tau = checks.number("exposure_s", exposure_s, lo=0.0, hi=(1 + 1e-9) / fps, unit="s")
    n_frames = int(frames.max()) + 1
    if n_frames > 200000:
        raise ValueError(f"tracks: frame {n_frames - 1} is too large (at most 199999)")
    xyz = df[["x_m", "y_m", "z_m"]].to_numpy()
    rho = np.hypot(xyz[:, 1], xyz[:, 2])
    bad = np.flatnonzero((rho > Rd + rad) | (np.abs(xyz[:, 0]) > L / 2 + rad))
    if bad.size:
        b = int(bad[0])
        raise ValueError(f"tracks: row {b} (frame {frames[b]}, particle {df.particle[b]}) at "
                         f"x, y, z = {tuple(np.round(xyz[b], 5))} m lies outside the drum "
                         f"(radius {Rd:g} m, x within +-{L / 2:g} m)")
    out = check_out_dir(out_dir, force)

    # ---- camera and scene
    xw = L / 2
    cu, cv = (W - 1) / 2.0, (H - 1) / 2.0
    if distance_m is None:
        k0, k1 = 1.0, 0.0
    else:
        k0, k1 = (xw + distance_m) / distance_m, -1.0 / distance_m
    cr, sr = math.cos(math.radians(roll)), math.sin(math.radians(roll))
    blades0 = rotor_blades(nb, thick, rt, bw, rh, centers, angles)
    blades0[:, 0] += math.radians(ang0)
    omega = 2 * math.pi * rpm / 60.0
    alpha = 2 * math.pi * (rpm - rpm0) / 60.0 / ramp if ramp > 0 else 0.0
    scene = _Scene(W, H, cu, cv, S, cr, sr, k0, k1, ss, xw, Rd, L, rh, blades0, omega, dim, alpha, ramp)
    omega_max = max(abs(omega), abs(2 * math.pi * rpm0 / 60.0))
    u, v, r_px = _project(scene, xyz, rad)
    gain = vignette_gain(W, H, vig)
    rng = np.random.default_rng(seed)
    bounds = np.searchsorted(frames, np.arange(n_frames + 1))
    d1, d2 = _motion(df, xyz)
    vis_frac = np.zeros(len(df))
    img = np.zeros((H, W))
    with staged_dir(out) as tmp:
        sink = FrameSink(tmp, video_format, fps, (W, H), bit_depth)
        bar = progress_bar(n_frames, progress, "render chamber")
        for k in range(n_frames):
            a, b = bounds[k], bounds[k + 1]
            if tau == 0.0:
                offsets, weights = np.zeros(1), np.ones(1)
            else:
                # sub-steps no more than half a pixel apart for the fastest ball or blade tip
                step = np.abs(d1[a:b]).max(initial=0.0) * S * tau * fps
                step = max(step, omega_max * rt * S * tau)
                n_sub = 2 * max(1, int(math.ceil(step))) + 1  # odd: one sub-step at mid-exposure
                offsets = tau * (np.linspace(0.0, 1.0, n_sub) - 0.5)
                weights = blur_weights(n_sub)
            acc = np.zeros((H, W))
            for off, wgt in zip(offsets, weights):
                f = off * fps
                pos = xyz[a:b] + f * d1[a:b] + f * f * d2[a:b] if f else xyz[a:b]
                visible, total = _render_instant(scene, t0 + k / fps + off, pos, rad[a:b], img)
                acc += wgt * img
                if off == 0.0:  # the truth is the middle of the exposure
                    vis_frac[a:b] = np.where(total > 0, visible / np.maximum(total, 1), 0.0)
            frame = add_noise(acc * gain, rng, sigma, shot_noise_e)
            sink.write(quantize(frame, bit_depth))
            bar.update(1)
        bar.close()
        sink.close()
        import pandas as pd

        rows = pd.DataFrame({"frame": frames, "t_s": t, "particle": df["particle"].to_numpy(),
                             "x_px": u, "y_px": v, "r_px": r_px, "x_m": xyz[:, 0],
                             "y_m": xyz[:, 1], "z_m": xyz[:, 2], "visible_fraction": vis_frac})
        truth = {
            "schema": "ballmill.truth/1", "kind": "chamber", "seed": seed, "fps": fps,
            "t0_s": t0,
            "frame_count": n_frames, "width_px": W, "height_px": H, "px_per_m": S,
            "radius_m": float(rad[0]) if np.all(rad == rad[0]) else None,
            "n_balls": int(df["particle"].nunique()),
            "camera": {
                "model": "orthographic" if distance_m is None else "perspective",
                "px_per_m": S, "centre_px": [cu, cv], "wall_x_m": xw, "distance_m": distance_m,
                "roll_rad": math.radians(roll), "roll_deg": roll, "width_px": W, "height_px": H,
                "axis_mapping": "camera beyond the transparent wall x = +L/2 looking along -x; "
                                "image right = +y, image up = +z",
                "projection": "right = y cos(roll) - z sin(roll), up = y sin(roll) + z cos(roll); "
                              "x_px = cx + S(x) right, y_px = cy - S(x) up; S(x) = px_per_m "
                              "(orthographic) or px_per_m * D / (wall_x_m + D - x)",
                "depth": "wall_x_m - x (nearer balls and blades hide farther ones)",
            },
            "geometry": {
                "drum_radius_m": Rd, "drum_length_m": L, "hub_radius_m": rh,
                "n_blades": nb, "blade_thickness_m": thick, "tip_radius_m": rt,
                "blade_width_m": bw,
                "blade_x_lo_m": blades0[:, 4].tolist(), "blade_x_hi_m": blades0[:, 5].tolist(),
                "blade_angle0_rad": blades0[:, 0].tolist(),
                "blade_angle": "theta_k(t) = blade_angle0_rad[k] + Theta(t) with "
                               "t = t0_s + frame / fps (the tracks' clock), s_hat = (cos, sin) "
                               "in the y-z plane; Theta = 2 pi rpm / 60 t, or with ramp_s > 0 "
                               "Theta = w0 t + a t^2 / 2 up to ramp_s (w0 = 2 pi rpm_start / 60, "
                               "a = 2 pi (rpm - rpm_start) / 60 / ramp_s) and linear after",
                "rpm": rpm, "initial_angle_deg": ang0, "ramp_s": ramp, "rpm_start": rpm0,
            },
            "look": "frontlit", "exposure_s": tau, "supersample": ss, "noise_sigma": sigma,
            "shot_noise_e": shot_noise_e, "vignette": vig, "depth_dimming_per_m": dim,
            "bit_depth": bit_depth, "video": sink.path.name, "video_format": video_format,
            "visible_fraction": "share of the ball's silhouette (sub-sample count) not hidden "
                                "by blades, hub or nearer balls",
            "truth_tracks": "truth_tracks.csv",
        }
        write_truth(tmp, truth, rows, sink, fps, (W, H))
    return RenderResult(out, out / sink.path.name, out / "truth.json", out / "truth_tracks.csv",
                        truth)
