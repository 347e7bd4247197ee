"""POV-Ray export: one self-contained scene file per trajectory frame of a mill run.

Contract
--------
:func:`export_povray` turns a trajectories table (design.md: ``frame, t_s, particle, x_m, y_m, z_m,
vx_mps, vy_mps, vz_mps``) into ``frame_NNNNN.pov`` files, one per chosen frame, each of which
``povray`` renders as it is (no include files; the optional legend uses the ``timrom.ttf`` font that
ships with every POV-Ray), plus ``animation.pov`` and ``animation.ini`` that render all of them in
one animation run (``povray animation.ini``). :func:`export_run` does the same from a simulator run
folder (``scene.json`` + ``trajectories.parquet``). The output folder is written under a temporary
name and renamed at the end, so a failure never leaves a folder that looks complete.

A scene holds: the drum (a transparent tube, radius ``drum_radius_m``, axis x, from ``-L/2`` to
``+L/2``), an opaque far end wall at ``x = -L/2`` and a transparent end wall at ``x = +L/2`` (the
chamber's window, as in the experiment and in ``compare.camera``), the rotor hub and its blades as
boxes turned to the rotor angle at the frame's time, the balls as spheres coloured by speed
(:func:`speed_colours`), a camera, two lights and (optional) a colour-bar legend with the frame time.

Coordinates
-----------
The simulator frame is right-handed: drum axis x, gravity along -z (physics.md section 0). POV-Ray is
left-handed with y up. Swapping the last two axes turns one into the other (a reflection, which is
what a left-handed renderer needs to show a right-handed scene unmirrored), and the scene is written
in millimetres so that POV-Ray's fixed intersection tolerances stay far below every feature::

    POV <X, Y, Z> = 1000 * <x_m, z_m, y_m>        (:data:`POV_UNITS_PER_M`, :func:`sim_to_pov`)

so POV +Y is up (against gravity). The ``"end"`` camera sits on the drum axis beyond the transparent
wall and looks along -x: image right is sim +y and image up is sim +z, the same view as
``compare.camera.ChamberCamera``. The ``"oblique"`` camera looks at the drum centre from in front of
the transparent wall, from the -y side and from above.

Blades follow ``simulator.rotor_geometry``: blade ``k`` at ``theta = theta0_k + omega * (t_s -
t0_rotor_s)`` is the box ``x_lo <= x <= x_hi``, ``s_root <= s <= r_tip``, ``|w| <= h_b`` in the
coordinates along ``s_hat = (cos theta, sin theta)`` and ``w_hat = (-sin theta, cos theta)`` of the
y-z plane. It is written as ``box { <x_lo, s_root, -h_b>, <x_hi, r_tip, h_b> matrix <...> }`` whose
matrix is a proper rotation taking the box's local axes to ``e_x``, ``s_hat`` and ``-w_hat`` (mapped
to POV coordinates); the box is symmetric in ``w``, so it is exactly the simulator's blade.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile

import numpy as np

__all__ = ["POV_UNITS_PER_M", "export_povray", "export_run", "frame_scene", "sim_to_pov",
           "speed_colours"]

#: POV-Ray units (millimetres) per metre.
POV_UNITS_PER_M = 1000.0

_COLUMNS = ("frame", "t_s", "particle", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps")
_CAMERAS = ("end", "oblique")
#: Direction (sim frame) from the drum centre to the oblique camera.
_OBLIQUE_DIR = np.array([0.8, -0.55, 0.45])
_HUE_SLOW = 2.0 / 3.0  # blue, as a fraction of the colour circle
_LEGEND_STEPS = 40


def sim_to_pov(points_m) -> np.ndarray:
    """Map simulator points (m, right-handed, z up) to POV-Ray coordinates (mm, left-handed, y up).

    Parameters
    ----------
    points_m : array_like, (..., 3)
        Points ``(x, y, z)`` in the simulator frame, m.

    Returns
    -------
    ndarray, (..., 3)
        ``POV_UNITS_PER_M * (x, z, y)``.
    """
    p = np.asarray(points_m, dtype=np.float64)
    return POV_UNITS_PER_M * p[..., [0, 2, 1]]


def speed_colours(speed_mps, speed_range_mps) -> np.ndarray:
    """Colour map of the export: speed to RGB through the hue circle, blue (slow) to red (fast).

    With ``u = (speed - lo) / (hi - lo)`` clipped to [0, 1], the colour is the fully saturated,
    full-value HSV colour of hue ``(1 - u) * 240`` degrees: blue, cyan, green, yellow, red. The hue
    falls monotonically with speed; speeds outside the range take the end colours.

    Parameters
    ----------
    speed_mps : array_like, (N,)
        Speeds, m/s.
    speed_range_mps : (float, float)
        ``(lo, hi)``, m/s, ``lo < hi``.

    Returns
    -------
    ndarray, (N, 3)
        RGB in [0, 1].
    """
    lo, hi = float(speed_range_mps[0]), float(speed_range_mps[1])
    u = np.clip((np.asarray(speed_mps, dtype=np.float64) - lo) / (hi - lo), 0.0, 1.0)
    h6 = 6.0 * _HUE_SLOW * (1.0 - u)  # 0 = red ... 4 = blue
    r = np.clip(2.0 - h6, 0.0, 1.0)
    g = np.clip(np.minimum(h6, 4.0 - h6), 0.0, 1.0)
    b = np.clip(h6 - 2.0, 0.0, 1.0)
    return np.stack([r, g, b], axis=-1)


def _v(p) -> str:
    return "<%.6f, %.6f, %.6f>" % (p[0], p[1], p[2])


def _camera_frame(camera, drum_radius_m, drum_length_m, width_px, height_px):
    """Camera location, look-at point (POV units), horizontal angle (deg) and its basis (POV)."""
    aspect = width_px / height_px
    half_l = 0.5 * drum_length_m
    if camera == "end":
        dist = 2.5 * drum_radius_m
        loc = np.array([half_l + dist, 0.0, 0.0])
        target = np.array([0.0, 0.0, 0.0])
        tan_h = 1.08 * drum_radius_m * max(1.0, aspect) / dist
        near = dist
    else:
        reach = math.hypot(drum_radius_m, half_l)
        half_short = math.radians(14.0)
        dist = 1.08 * reach / math.sin(half_short)
        target = np.zeros(3)
        loc = target + dist * _OBLIQUE_DIR / np.linalg.norm(_OBLIQUE_DIR)
        tan_h = math.tan(half_short) * max(1.0, aspect)
        near = dist - reach
    ploc, ptgt = sim_to_pov(loc), sim_to_pov(target)
    f = (ptgt - ploc) / np.linalg.norm(ptgt - ploc)
    # POV-Ray's look_at with sky +Y: right = sky x direction, up = direction x right (plain cross
    # products in its left-handed coordinates)
    r = np.cross([0.0, 1.0, 0.0], f)
    r /= np.linalg.norm(r)
    u = np.cross(f, r)
    return {"location": ploc, "look_at": ptgt, "angle_deg": math.degrees(2.0 * math.atan(tan_h)),
            "tan_h": tan_h, "tan_v": tan_h / aspect, "right": r, "up": u, "forward": f,
            "near": near * POV_UNITS_PER_M, "aspect": aspect}


def _screen_point(cam, sx, sy, depth):
    """POV point at screen position (sx, sy) in [-0.5, 0.5] (right, up) at ``depth`` along the view."""
    return cam["location"] + depth * (cam["forward"] + 2.0 * sx * cam["tan_h"] * cam["right"]
                                      + 2.0 * sy * cam["tan_v"] * cam["up"])


def _screen_matrix(cam, scale, origin):
    """POV ``matrix`` for a flat object drawn in camera axes (x right, y up) at ``origin``."""
    rows = [scale * cam["right"], scale * cam["up"], scale * cam["forward"], origin]
    return "matrix <" + ", ".join("%.6f" % v for row in rows for v in row) + ">"


def _legend(cam, speed_range_mps, t_s, frame):
    """Colour bar with labels and the frame time, drawn just in front of the camera."""
    depth = 0.5 * cam["near"]
    lo, hi = speed_range_mps
    # size of one screen unit (full image height) at that depth, POV units
    px = 2.0 * cam["tan_v"] * depth
    out = ["// legend: colour bar (speed, m/s) and frame time; drawn in front of the camera",
           "#declare LegendFinish = finish { ambient 1 diffuse 0 specular 0 }"]
    x0 = 0.5 - 0.06 / cam["aspect"] - 0.035  # screen x of the bar's left edge
    bw = 0.025
    y0, y1 = -0.3, 0.3
    n = _LEGEND_STEPS
    cols = speed_colours(lo + (np.arange(n) + 0.5) / n * (hi - lo), (lo, hi))
    for k in range(n):
        a = _screen_point(cam, x0, y0 + (y1 - y0) * k / n, depth)
        b = _screen_point(cam, x0 + bw, y0 + (y1 - y0) * (k + 1) / n, depth)
        # thin slab around the screen plane
        a = a - 0.001 * depth * cam["forward"]
        b = b + 0.001 * depth * cam["forward"]
        out.append("box { %s, %s pigment { rgb %s } finish { LegendFinish } no_shadow }  // legend bar %d"
                   % (_v(a), _v(b), _v(cols[k]), k))
    th = 0.045 * px  # label height, POV units

    def label(text, sx, sy):
        org = _screen_point(cam, sx, sy, depth)
        return ('text { ttf "timrom.ttf" "%s" 0.01, 0 pigment { rgb <0.05, 0.05, 0.05> } '
                'finish { LegendFinish } no_shadow %s }' % (text, _screen_matrix(cam, th, org)))

    lx = x0 - 0.005
    out.append(label("%.3g m/s" % hi, lx - 0.09 / cam["aspect"], y1 + 0.02))
    out.append(label("%.3g m/s" % lo, lx - 0.09 / cam["aspect"], y0 - 0.06))
    out.append(label("t = %.5f s  (frame %d)" % (t_s, frame), -0.48, 0.44))
    return out


def frame_scene(pos_m, vel_mps, *, t_s, frame, drum_radius_m, drum_length_m, radius_m, rotor=None,
                t0_rotor_s=0.0, camera="end", width_px=640, height_px=480, speed_range_mps=(0.0, 1.0),
                legend=True) -> str:
    """Text of one self-contained POV-Ray scene (see the module docstring for the conventions).

    Parameters
    ----------
    pos_m, vel_mps : ndarray, (N, 3)
        Ball centres (m) and velocities (m/s), simulator frame.
    t_s : float
        The frame's simulation time, s (sets the rotor angle).
    frame : int
        Frame number (for the label only).
    drum_radius_m, drum_length_m, radius_m : float
        Drum inner radius and length, ball radius, m.
    rotor : simulator.rotor_geometry.Rotor, optional
    t0_rotor_s : float
        Time at which the blades stand at ``theta0``, s (0 for simulator runs).
    camera : {"end", "oblique"}
    width_px, height_px : int
        Image size the camera's aspect ratio is set for, px.
    speed_range_mps : (float, float)
        Speeds of the colour map's ends, m/s.
    legend : bool
        Draw the colour bar and the frame time.

    Returns
    -------
    str
    """
    cam = _camera_frame(camera, drum_radius_m, drum_length_m, width_px, height_px)
    mm = POV_UNITS_PER_M
    half_l = 0.5 * drum_length_m * mm
    rd = drum_radius_m * mm
    wall = max(0.02 * rd, 0.5)  # wall thickness, POV units
    lines = [
        "// ballmill POV-Ray scene: frame %d, t = %.9g s, %d balls, camera %s" % (frame, t_s, len(pos_m), camera),
        "// units: mm; POV <X, Y, Z> = 1000 * <x_m, z_m, y_m> (sim frame: drum axis x, gravity -z; POV y up)",
        "// balls coloured by speed: hue from blue (%.6g m/s) to red (%.6g m/s)" % tuple(speed_range_mps),
        "// render: povray +I<this file> +W%d +H%d -D" % (width_px, height_px),
        "#version 3.6;",
        "global_settings { assumed_gamma 1.0 max_trace_level 12 }",
        "background { rgb <0.93, 0.94, 0.96> }",
        "camera { perspective location %s look_at %s right x*%.6f up y angle %.6f }"
        % (_v(cam["location"]), _v(cam["look_at"]), cam["aspect"], cam["angle_deg"]),
    ]
    # lights: a key light above and behind the camera, a shadowless fill light from the other side
    key = sim_to_pov(np.array([drum_length_m * 3.0, -drum_radius_m * 2.0, drum_radius_m * 5.0]))
    fill = sim_to_pov(np.array([drum_length_m * 2.0, drum_radius_m * 4.0, drum_radius_m * 1.0]))
    lines += [
        "light_source { %s color rgb <1.0, 1.0, 1.0> }" % _v(key),
        "light_source { %s color rgb <0.45, 0.45, 0.5> shadowless }" % _v(fill),
        "// drum: transparent tube, opaque far end wall (x = -L/2), transparent window (x = +L/2)",
        "#declare Glass = texture { pigment { rgbt <0.85, 0.92, 1.0, 0.88> } "
        "finish { ambient 0 diffuse 0.2 specular 0.4 roughness 0.01 reflection 0.03 } }",
        "difference { cylinder { <%.6f, 0, 0>, <%.6f, 0, 0>, %.6f } cylinder { <%.6f, 0, 0>, <%.6f, 0, 0>, %.6f } "
        "texture { Glass } no_shadow }  // drum tube"
        % (-half_l, half_l, rd + wall, -half_l - 1.0, half_l + 1.0, rd),
        "cylinder { <%.6f, 0, 0>, <%.6f, 0, 0>, %.6f pigment { rgb <0.55, 0.56, 0.6> } "
        "finish { ambient 0.15 diffuse 0.7 specular 0.1 } }  // far end wall"
        % (-half_l - wall, -half_l, rd + wall),
        "cylinder { <%.6f, 0, 0>, <%.6f, 0, 0>, %.6f texture { Glass } no_shadow }  // window end wall"
        % (half_l, half_l + wall, rd + wall),
    ]
    for xr in (-half_l, half_l):
        lines.append("torus { %.6f, %.6f rotate z*90 translate <%.6f, 0, 0> pigment { rgb <0.25, 0.27, 0.3> } "
                     "no_shadow }  // rim" % (rd + 0.5 * wall, 0.5 * wall, xr))
    if rotor is not None:
        from simulator.rotor_geometry import blade_root_s

        steel = "pigment { rgb <0.33, 0.35, 0.4> } finish { ambient 0.15 diffuse 0.6 specular 0.5 roughness 0.02 metallic }"
        hub = rotor.hub_radius_m * mm
        # the hub stops 0.01 mm short of the end walls: coincident faces render as speckle
        lines.append("cylinder { <%.6f, 0, 0>, <%.6f, 0, 0>, %.6f %s }  // hub"
                     % (-half_l + 0.01, half_l - 0.01, hub, steel))
        for k in range(rotor.n_blades):
            if hasattr(rotor, "blade_angle"):  # a Rotor: follows a start-up ramp too
                theta = rotor.blade_angle(k, t_s - t0_rotor_s)
            else:
                theta = float(rotor.theta0_rad[k] + rotor.omega_radps * (t_s - t0_rotor_s))
            c, s = math.cos(theta), math.sin(theta)
            hb = float(rotor.half_thickness_m[k])
            s_lo = float(blade_root_s(hb, float(rotor.root_radius_m[k])))
            lo = (rotor.x_lo_m[k] * mm, s_lo * mm, -hb * mm)
            hi = (rotor.x_hi_m[k] * mm, rotor.tip_radius_m[k] * mm, hb * mm)
            # local axes -> e_x, s_hat, -w_hat (sim), mapped to POV: a proper rotation
            ex, s_hat, mw_hat = (1.0, 0.0, 0.0), (0.0, c, s), (0.0, s, -c)
            rows = [sim_to_pov(ex) / mm, sim_to_pov(s_hat) / mm, sim_to_pov(mw_hat) / mm, np.zeros(3)]
            mat = ", ".join("%.12f" % v for row in rows for v in row)
            lines.append("box { %s, %s matrix <%s> %s }  // blade %d theta_rad=%.12f"
                         % (_v(lo), _v(hi), mat, steel, k, theta))
    speed = np.sqrt((np.asarray(vel_mps, dtype=np.float64) ** 2).sum(axis=1))
    cols = speed_colours(speed, speed_range_mps)
    pp = sim_to_pov(pos_m)
    rb = radius_m * mm
    lines.append("#declare BallFinish = finish { ambient 0.2 diffuse 0.7 specular 0.6 roughness 0.01 }")
    lines.append("// balls (one sphere each, in particle order)")
    # no union: POV-Ray warns about a CSG of fewer than two objects
    lines += ["sphere { <%.5f, %.5f, %.5f>, %.6f pigment { rgb <%.4f, %.4f, %.4f> } finish { BallFinish } }"
              % (p[0], p[1], p[2], rb, q[0], q[1], q[2]) for p, q in zip(pp, cols)]
    if legend:
        lines += _legend(cam, speed_range_mps, t_s, frame)
    return "\n".join(lines) + "\n"


def _positive(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} = {value!r}: must be a positive, finite number in metres")
    return float(value)


def _table(trajectories):
    import pandas as pd

    if isinstance(trajectories, (str, os.PathLike)):
        path = os.fspath(trajectories)
        if not os.path.exists(path):
            raise FileNotFoundError(f"trajectories {path!r}: no such file (a simulator run's trajectories.parquet)")
        df = pd.read_parquet(path) if path.endswith(".parquet") else pd.read_csv(path)
    elif isinstance(trajectories, pd.DataFrame):
        df = trajectories
    else:
        raise ValueError(f"trajectories = {type(trajectories).__name__}: must be a DataFrame or a .parquet/.csv path")
    missing = [c for c in _COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"trajectories: missing column(s) {', '.join(missing)}; needs {', '.join(_COLUMNS)}")
    if len(df) == 0:
        raise ValueError("trajectories: the table has no rows (record frames with [output] frame_times_s "
                         "or frame_interval_s)")
    vals = df[list(_COLUMNS[1:])].to_numpy(dtype=np.float64)
    if not np.isfinite(vals).all():
        bad = df.index[~np.isfinite(vals).all(axis=1)][0]
        raise ValueError(f"trajectories: row {bad} has a non-finite time, position or velocity")
    return df


def _choose_frames(df, frames):
    available = np.unique(df["frame"].to_numpy())
    if frames is None:
        return [int(f) for f in available]
    if isinstance(frames, (int, np.integer)):
        frames = [frames]
    chosen = []
    for f in frames:
        if isinstance(f, bool) or not isinstance(f, (int, np.integer)) or f not in available:
            raise ValueError(f"frames: {f!r} is not a frame of the trajectories table; available are "
                             f"{int(available[0])} to {int(available[-1])} ({available.size} frames)")
        if int(f) not in chosen:
            chosen.append(int(f))
    if not chosen:
        raise ValueError("frames = []: choose at least one frame (or None for all)")
    return chosen


def export_povray(trajectories, out_dir, *, drum_radius_m, drum_length_m, radius_m, rotor=None,
                  frames=None, t0_rotor_s=0.0, camera="end", width_px=640, height_px=480,
                  speed_range_mps=None, legend=True, force=False) -> list:
    """Write POV-Ray scene files for chosen frames of a trajectories table.

    Parameters
    ----------
    trajectories : pandas.DataFrame or path
        Columns ``frame, t_s, particle, x_m, y_m, z_m, vx_mps, vy_mps, vz_mps`` (design.md; the
        simulator's ``trajectories.parquet``), or a .parquet/.csv file of it.
    out_dir : str or os.PathLike
        Folder to create.
    drum_radius_m, drum_length_m : float
        Drum inner radius and length, m (axis x, end walls at ``x = -+L/2``).
    radius_m : float
        Ball radius, m.
    rotor : simulator.rotor_geometry.Rotor, optional
        Hub and blades; blade angles at ``theta0 + omega * (t_s - t0_rotor_s)``.
    frames : int or sequence of int, optional
        Values of the ``frame`` column to export (default: all).
    t0_rotor_s : float
        Time at which the blades stand at ``theta0``, s (0 for simulator runs).
    camera : {"end", "oblique"}
        ``"end"``: on the axis beyond the transparent wall (x = +L/2), looking along -x (image right
        = sim +y, up = sim +z); ``"oblique"``: the whole drum from the window side, above and -y.
    width_px, height_px : int
        Image size (sets the camera's aspect ratio and the ``.ini``), px.
    speed_range_mps : (float, float), optional
        Speeds at the blue and red ends of the colour map (:func:`speed_colours`), m/s; default
        ``(0, largest speed in the chosen frames)``, so colours compare across frames.
    legend : bool
        Draw a colour bar (needs the ``timrom.ttf`` font shipped with POV-Ray) and the frame time.
    force : bool
        Replace ``out_dir`` if it exists and is not empty.

    Returns
    -------
    list of str
        Paths of the frame files ``frame_NNNNN.pov`` (in the order of ``frames``), then
        ``animation.pov`` and ``animation.ini`` (``povray animation.ini`` renders every frame to
        ``render_*.png``, in that order).

    Raises
    ------
    ValueError
        A bad option (the message names it, its value and what is allowed).
    FileNotFoundError
        ``trajectories`` names a missing file.
    FileExistsError
        ``out_dir`` exists, is not empty and ``force`` is False.
    """
    rd = _positive("drum_radius_m", drum_radius_m)
    length = _positive("drum_length_m", drum_length_m)
    r = _positive("radius_m", radius_m)
    if camera not in _CAMERAS:
        raise ValueError(f"camera = {camera!r}: must be one of {', '.join(map(repr, _CAMERAS))}")
    for name, v in (("width_px", width_px), ("height_px", height_px)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= 20000:
            raise ValueError(f"{name} = {v!r}: must be an integer number of pixels from 1 to 20000")
    if isinstance(t0_rotor_s, bool) or not isinstance(t0_rotor_s, (int, float, np.floating)) \
            or not math.isfinite(t0_rotor_s):
        raise ValueError(f"t0_rotor_s = {t0_rotor_s!r}: must be a finite time in seconds")
    if rotor is not None and not all(hasattr(rotor, a) for a in (
            "omega_radps", "hub_radius_m", "theta0_rad", "half_thickness_m", "root_radius_m",
            "tip_radius_m", "x_lo_m", "x_hi_m")):
        raise ValueError(f"rotor = {type(rotor).__name__}: must be a simulator.rotor_geometry.Rotor "
                         "(see rotor_geometry.rotor_from_dict)")
    out_dir = os.fspath(out_dir)
    if os.path.exists(out_dir) and (not os.path.isdir(out_dir) or os.listdir(out_dir)) and not force:
        raise FileExistsError(f"out_dir {out_dir!r}: exists and is not empty (use force=True to replace it)")
    df = _table(trajectories)
    chosen = _choose_frames(df, frames)
    groups = {int(f): g.sort_values("particle") for f, g in df[df["frame"].isin(chosen)].groupby("frame")}
    if speed_range_mps is None:
        vmax = 0.0
        for g in groups.values():
            v = g[["vx_mps", "vy_mps", "vz_mps"]].to_numpy(dtype=np.float64)
            vmax = max(vmax, float(np.sqrt((v * v).sum(axis=1)).max()))
        speed_range_mps = (0.0, vmax if vmax > 0 else 1.0)
    else:
        try:
            lo, hi = (float(x) for x in speed_range_mps)
        except (TypeError, ValueError):
            raise ValueError(f"speed_range_mps = {speed_range_mps!r}: must be two speeds (lo, hi) in m/s") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
            raise ValueError(f"speed_range_mps = {speed_range_mps!r}: must be finite with 0 <= lo < hi (m/s)")
        speed_range_mps = (lo, hi)

    parent = os.path.dirname(os.path.abspath(out_dir)) or "."
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".tmp-povray-", dir=parent)
    names = []
    try:
        for f in chosen:
            g = groups[f]
            t_s = float(g["t_s"].iloc[0])
            text = frame_scene(
                g[["x_m", "y_m", "z_m"]].to_numpy(dtype=np.float64),
                g[["vx_mps", "vy_mps", "vz_mps"]].to_numpy(dtype=np.float64),
                t_s=t_s, frame=f, drum_radius_m=rd, drum_length_m=length, radius_m=r, rotor=rotor,
                t0_rotor_s=float(t0_rotor_s), camera=camera, width_px=int(width_px),
                height_px=int(height_px), speed_range_mps=speed_range_mps, legend=legend)
            name = "frame_%05d.pov" % f
            with open(os.path.join(tmp, name), "w", encoding="ascii") as fh:
                fh.write(text)
            names.append(name)
        _write_animation(tmp, names, int(width_px), int(height_px))
        _replace(tmp, out_dir, force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return [os.path.join(out_dir, n) for n in names + ["animation.pov", "animation.ini"]]


def _write_animation(folder, names, width_px, height_px):
    """``animation.pov`` (includes frame k's file at POV-Ray frame k + 1) and ``animation.ini``."""
    arr = ",\n  ".join('"%s"' % n for n in names)
    with open(os.path.join(folder, "animation.pov"), "w", encoding="ascii") as fh:
        fh.write("// ballmill POV-Ray animation driver: POV-Ray frame k renders the k-th file below\n"
                 "#version 3.6;\n"
                 "#declare Frames = array[%d] {\n  %s\n}\n"
                 "// a one-frame run is not an animation for POV-Ray (frame_number 0): render the first file\n"
                 "#include Frames[max(frame_number - 1, 0)]\n" % (len(names), arr))
    with open(os.path.join(folder, "animation.ini"), "w", encoding="ascii") as fh:
        fh.write("; ballmill POV-Ray animation: povray animation.ini (from this folder)\n"
                 "Input_File_Name=animation.pov\n"
                 "Output_File_Name=render_\n"
                 "Output_File_Type=N\n"
                 "Width=%d\nHeight=%d\n"
                 "Antialias=On\nAntialias_Threshold=0.3\n"
                 "Display=Off\n"
                 "Initial_Frame=1\nFinal_Frame=%d\n"
                 "Initial_Clock=1\nFinal_Clock=%d\n" % (width_px, height_px, len(names), len(names)))


def _replace(tmp, out_dir, force):
    """Put the finished temporary folder in place of ``out_dir``.

    An existing ``out_dir`` (only with ``force``) is first renamed to ``<tmp>.old`` and deleted once
    the new folder is in place, so at every moment ``out_dir`` is either the old or the new export.
    """
    aside = None
    if os.path.lexists(out_dir):
        if not force and (not os.path.isdir(out_dir) or os.listdir(out_dir)):
            raise FileExistsError(f"out_dir {out_dir!r}: exists and is not empty (use force=True to replace it)")
        aside = tmp + ".old"
        os.rename(out_dir, aside)
    os.rename(tmp, out_dir)
    if aside is not None:
        if os.path.isdir(aside) and not os.path.islink(aside):
            shutil.rmtree(aside, ignore_errors=True)
        else:
            os.remove(aside)


def export_run(run_dir, out_dir, frames=None, **options) -> list:
    """Write POV-Ray scene files for frames of a simulator run folder.

    Reads ``RUN/scene.json`` (drum radius and length, ball radius, the ``[rotor]`` table if any) and
    ``RUN/trajectories.parquet``, then calls :func:`export_povray` (``t0_rotor_s = 0``: the
    simulator's blades stand at ``theta0`` at t = 0).

    Parameters
    ----------
    run_dir : str or os.PathLike
        A mill run folder written by ``ballmill simulate``.
    out_dir : str or os.PathLike
        Folder to create.
    frames : int or sequence of int, optional
        Frames to export (default: all recorded frames).
    **options
        ``camera``, ``width_px``, ``height_px``, ``speed_range_mps``, ``legend``, ``force`` as in
        :func:`export_povray`.

    Returns
    -------
    list of str
        As :func:`export_povray`.
    """
    allowed = {"camera", "width_px", "height_px", "speed_range_mps", "legend", "force"}
    for k in options:
        if k not in allowed:
            raise ValueError(f"export_run: unknown option {k!r}; allowed are {', '.join(sorted(allowed))}")
    run_dir = os.fspath(run_dir)
    scene_path = os.path.join(run_dir, "scene.json")
    traj_path = os.path.join(run_dir, "trajectories.parquet")
    if not os.path.isdir(run_dir):
        raise FileNotFoundError(f"run_dir {run_dir!r}: no such folder (a run folder of ballmill simulate)")
    if not os.path.exists(scene_path):
        raise FileNotFoundError(f"run_dir {run_dir!r}: has no scene.json (is it a simulator run folder?)")
    if not os.path.exists(traj_path):
        raise FileNotFoundError(f"run_dir {run_dir!r}: has no trajectories.parquet (record frames with "
                                "[output] frame_times_s or frame_interval_s in the scene)")
    with open(scene_path, encoding="utf-8") as fh:
        cfg = json.load(fh)
    stype = cfg.get("scene", {}).get("type")
    if stype != "mill" or "drum" not in cfg:
        raise ValueError(f"run_dir {run_dir!r}: scene type {stype!r}; POV-Ray export needs a mill scene "
                         "(a [drum] table)")
    rotor = None
    if cfg.get("rotor"):
        from simulator.rotor_geometry import rotor_from_dict

        try:
            rotor = rotor_from_dict(cfg["rotor"])
        except ValueError as exc:
            raise ValueError(f"{scene_path}: {exc}") from None
    return export_povray(traj_path, out_dir, drum_radius_m=cfg["drum"]["radius_m"],
                         drum_length_m=cfg["drum"]["length_m"], radius_m=cfg["balls"]["radius_m"],
                         rotor=rotor, frames=frames, t0_rotor_s=0.0, **options)
