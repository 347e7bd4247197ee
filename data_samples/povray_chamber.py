"""Chamber clips ray-traced by POV-Ray: footage the chamber tracker was not tuned on, with exact truth.

The project's own chamber renderer (:mod:`data_samples.chamber`) shades every ball
with the same sphere model the tracker was developed against.  This module films the
*same* scene (ball positions from a table or a simulator run, the same drum, hub and
rotating blades) with a different image formation: POV-Ray ray-traces polished steel
spheres (Phong highlight, metallic reflection of the surroundings and of each other,
cast shadows, anti-aliased edges) behind a glass end wall, in one of these looks:

``frontlit``
    Lit through the window by a key and a fill light, with a ring light behind the
    camera that the balls mirror; matt grey far end wall, brushed-steel hub and blades.
``backlit``
    The far end wall is a diffuse, slightly mottled light panel; a weak fill light from
    the camera side.  Balls are dark with a bright limb (they mirror the panel at grazing
    angles); hub and blades are dark too.
``flat``
    For checking the camera mapping and the visibility truth: matt surfaces of fixed
    luminance (far wall 1, balls 0, or the ball's ``flat_grey`` value), no lights.

Camera
------
Orthographic along the drum axis (the view of ``render_chamber`` without ``distance_m``):
the simulator's right-handed frame (axis x, gravity -z) goes to POV-Ray units (mm) as
``POV <X, Y, Z> = 1000 <x, z, y>`` (:func:`simulator.povray.sim_to_pov`); the camera
looks along -X from beyond the window; its ``right`` vector is +Z (sim +y) and ``up``
+Y (sim +z).  POV-Ray puts pixel column ``i`` at ``u = (i + 0.5) / W - 0.5`` of ``right``
(rows likewise from the top), so with the pixel-centre convention of design.md

    x_px = (W - 1) / 2 + S y,    y_px = (H - 1) / 2 - S z,    r_px = R S,

the mapping of :mod:`data_samples.chamber` (``tests/test_render_povray_chamber.py``
checks it on a flat-shaded ball to a few hundredths of a pixel).

Truth
-----
Exact projected centres and radii; the visible fraction of each ball (share of its
silhouette not hidden by blades, hub or nearer balls) is counted by the project's ray
caster (:func:`data_samples.chamber._render_instant`, ``truth_supersample`` sub-samples
per pixel along each axis) on the same geometry, which the flat look checks against
POV-Ray's own image.  Outputs are those of :func:`data_samples.chamber.render_chamber`
(frame folder or video, ``truth.json`` of kind ``chamber`` with ``renderer: povray``,
``truth_tracks.csv``, ``video.json``), written into a staged folder.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import checks
from .chamber import _frame_clock, _project, _render_instant, _Scene, _turned, load_tracks, options_from_run, rotor_blades
from .output import FrameSink, check_out_dir, check_video_options, staged_dir, write_truth
from .povray_drop import povray_available
from .povray_run import povray_frames_to_sink
from .result import RenderResult, progress_bar

POV_CHAMBER_LOOKS = ("frontlit", "backlit", "flat")
_MM = 1000.0  # POV-Ray units (mm) per metre


def _arr(name: str, values) -> str:
    vals = ",\n".join(f"{v:.8e}" for v in values)
    return f"#declare {name} = array[{max(len(values), 1)}] {{ {vals if len(values) else '0'} }};\n"


def _scene_text(look: str, sc: _Scene, starts: np.ndarray, xyz: np.ndarray, rad: np.ndarray,
                turned: np.ndarray, flat_grey: np.ndarray) -> str:
    """POV-Ray scene of the whole clip; frame ``k`` shows rows ``starts[k]:starts[k + 1]``."""
    W, H, S = sc.W, sc.H, sc.S
    xw, Rd, L, rh = sc.xw * _MM, sc.Rd * _MM, sc.L * _MM, sc.rh * _MM
    nf = len(turned)
    p = xyz * _MM
    head = "#version 3.7;\n"
    head += "global_settings { assumed_gamma 1.0 max_trace_level 5 }\n"
    head += f"#declare NF = {nf};\n"
    head += _arr("START", starts) + _arr("PX", p[:, 0]) + _arr("PY", p[:, 2]) + _arr("PZ", p[:, 1])
    head += _arr("PR", rad * _MM) + _arr("PG", flat_grey) + _arr("TH", turned)
    head += "#declare K = min(frame_number, NF - 1);\n"
    # orthographic camera beyond the window looking along -X: image right = +Z (sim y), up = +Y (sim z)
    head += f"""camera {{
  orthographic
  location <{xw + 150.0:.6f}, 0, 0>
  direction <-1, 0, 0>
  up <0, {H / (S / _MM):.10e}, 0>
  right <0, 0, {W / (S / _MM):.10e}>
}}
"""
    if look == "flat":
        ball_tex = "pigment { rgb PG[I] } finish { ambient 1 diffuse 0 }"
        wall = "texture { pigment { rgb 1 } finish { ambient 1 diffuse 0 } }"
        steel = "texture { pigment { rgb 0.5 } finish { ambient 1 diffuse 0 } }"
        hub_t = "texture { pigment { rgb 0.25 } finish { ambient 1 diffuse 0 } }"
        world = ""
        window = ""
    else:
        if look == "frontlit":
            # a key light close to the lens (the balls' shadows on the far wall fall mostly behind
            # them: at most about 3 mm aside), a weak shadowless fill, and an emissive ring behind
            # the camera for the balls to mirror
            world = ("light_source { <3000, 45, -45> color rgb <1.0, 0.98, 0.95> * 1.25 }\n"
                     "light_source { <900, -150, 150> color rgb 0.3 shadowless }\n")
            world += ("torus { 95, 18 rotate z * 90 translate <480, 0, 0> texture { pigment { rgb 1 } "
                      "finish { ambient 1.6 diffuse 0 } } no_shadow }\n")
            wall = ("texture { pigment { granite color_map { [0 rgb 0.40] [1 rgb 0.46] } scale 30 } "
                    "finish { ambient 0.05 diffuse 0.75 } }")
            ball_fin = "finish { ambient 0 diffuse 0.22 specular 0.85 roughness 0.003 metallic reflection { 0.55 metallic } }"
            ball_pig = "pigment { rgb <0.62, 0.62, 0.64> }"
        else:
            world = """
light_source { <900, 150, -150> color rgb 0.5 shadowless }
"""
            wall = ("texture { pigment { bozo color_map { [0 rgb 0.84] [1 rgb 0.96] } scale 12 } "
                    "finish { ambient 1.0 diffuse 0 } }")
            ball_fin = "finish { ambient 0 diffuse 0.25 specular 0.6 roughness 0.004 metallic reflection { 0.35 metallic } }"
            ball_pig = "pigment { rgb <0.45, 0.45, 0.47> }"
        ball_tex = f"{ball_pig} {ball_fin}"
        steel = ("texture { pigment { rgb <0.36, 0.37, 0.40> } finish { ambient 0.02 diffuse 0.6 specular 0.3 "
                 "roughness 0.03 metallic reflection { 0.08 metallic } } }")
        hub_t = ("texture { pigment { rgb <0.22, 0.23, 0.25> } finish { ambient 0.02 diffuse 0.5 specular 0.5 "
                 "roughness 0.01 metallic reflection { 0.15 metallic } } }")
        # the glass end wall is left out (the rays meet it at normal incidence: no refraction, a few
        # per cent of reflection); the dark flange around it; the drum tube behind (seen only in the balls' reflections)
        window = f"""
difference {{ cylinder {{ <{xw + 4.5:.6f}, 0, 0>, <{xw + 12:.6f}, 0, 0>, {3 * Rd:.6f} }}
             cylinder {{ <{xw:.6f}, 0, 0>, <{xw + 20:.6f}, 0, 0>, {Rd:.6f} }}
             texture {{ pigment {{ rgb 0.03 }} finish {{ ambient 0 diffuse 0.3 specular 0.2 }} }} }}
difference {{ cylinder {{ <{-xw - 0.01:.6f}, 0, 0>, <{xw + 0.01:.6f}, 0, 0>, {Rd + 3:.6f} }}
             cylinder {{ <{-xw - 1:.6f}, 0, 0>, <{xw + 1:.6f}, 0, 0>, {Rd:.6f} }}
             texture {{ pigment {{ rgb 0.5 }} finish {{ ambient 0.02 diffuse 0.6 reflection 0.05 }} }} }}
"""
    text = head + world + window
    text += (f"box {{ <{-xw - 3:.6f}, {-3 * Rd:.6f}, {-3 * Rd:.6f}>, <{-xw:.6f}, {3 * Rd:.6f}, {3 * Rd:.6f}> "
             f"{wall} }}  // far end wall\n")
    if rh > 0:
        # the hub reaches the window, as the ray caster has it
        text += f"cylinder {{ <{-xw:.6f}, 0, 0>, <{xw - 0.001:.6f}, 0, 0>, {rh:.6f} {hub_t} }}  // hub\n"
    for k in range(sc.blades0.shape[0]):
        th0, hb, s_root, r_tip, x_lo, x_hi = sc.blades0[k]
        # local x -> sim e_x, local y -> s_hat = (0, cos, sin), local z -> (0, sin, -cos); in POV <x, z, y>
        text += (f"#declare C = cos({th0:.12e} + TH[K]); #declare SN = sin({th0:.12e} + TH[K]);\n"
                 f"box {{ <{x_lo * _MM:.6f}, {s_root * _MM:.6f}, {-hb * _MM:.6f}>, "
                 f"<{x_hi * _MM:.6f}, {r_tip * _MM:.6f}, {hb * _MM:.6f}> "
                 f"matrix <1, 0, 0, 0, SN, C, 0, -C, SN, 0, 0, 0> {steel} }}  // blade {k}\n")
    text += f"""#declare I = START[K];
#while (I < START[K + 1])
  sphere {{ <PX[I], PY[I], PZ[I]>, PR[I] texture {{ {ball_tex} }} }}
  #declare I = I + 1;
#end
"""
    return text


def render_povray_chamber(out_dir, tracks, *, look: str = "frontlit", radius_m: float | None = None,
                          px_per_m: float | None = None, fps: float | None = None,
                          width_px: int = 800, height_px: int = 800, first_frame: int = 0,
                          n_frames: int | None = None, antialias: float = 0.3,
                          noise_sigma: float = 0.006, truth_supersample: int = 4,
                          flat_grey=None, threads: int = 1, video_format: str = "png",
                          seed: int = 0, force: bool = False, progress: bool | None = None,
                          **geometry) -> RenderResult:
    """Ray-trace a chamber clip with POV-Ray and write it with its exact truth.

    Parameters
    ----------
    out_dir : str or Path
        Output folder; must not exist or be empty unless ``force``.
    tracks : DataFrame or path
        As :func:`data_samples.chamber.render_chamber`: columns ``frame, t_s, particle,
        x_m, y_m, z_m`` (optional ``radius_m``), a table file, or a simulator run folder
        (whose ``scene.json`` then gives ball radius, drum and rotor unless given).
    look : {"frontlit", "backlit", "flat"}
        See the module notes.
    radius_m : float, optional
        Ball radius (m) when ``tracks`` has no ``radius_m`` (default 0.0025, or the run's).
    px_per_m : float, optional
        Image scale (px/m); None: the drum fills 94 % of the smaller image side.
    fps : float, optional
        Frame rate (Hz); None: fitted to the table's clock.
    width_px, height_px : int
        Frame size (px, 16..4096).
    first_frame, n_frames : int
        Render table frames ``first_frame .. first_frame + n_frames - 1`` (written as
        frames 0..; the rotor keeps the table's clock); ``n_frames`` None: to the last.
    antialias : float
        POV-Ray's adaptive anti-aliasing threshold (0 < a < 1; smaller is finer; 1: off).
    noise_sigma : float
        Gaussian read noise added after ray tracing, fraction of full scale (>= 0).
    truth_supersample : int
        Sub-samples per pixel along each axis of the visible-fraction count (1..8).
    flat_grey : array_like, optional
        ``flat`` look: luminance of each ball (one per row of the rendered frames);
        default 0.
    threads : int
        POV-Ray render threads (1..64).
    video_format : {"png", "tiff", "mp4", "avi", "mkv"}
        As :func:`data_samples.chamber.render_chamber` (8 bit).
    seed : int
        Seed of the noise.
    force : bool
        Replace a non-empty ``out_dir``.
    progress : bool or None
        Progress bar on stderr; None: only when stderr is a terminal.
    **geometry
        ``drum_radius_m, drum_length_m, hub_radius_m, n_blades, blade_thickness_m,
        tip_radius_m, blade_width_m, blade_centers_m, blade_angles_deg, rpm,
        initial_angle_deg, ramp_s, rpm_start`` as :func:`render_chamber` (same defaults).

    Returns
    -------
    RenderResult
    """
    allowed = ("drum_radius_m", "drum_length_m", "hub_radius_m", "n_blades", "blade_thickness_m",
               "tip_radius_m", "blade_width_m", "blade_centers_m", "blade_angles_deg", "rpm",
               "initial_angle_deg", "ramp_s", "rpm_start")
    bad = sorted(set(geometry) - set(allowed))
    if bad:
        raise ValueError(f"render_povray_chamber: unknown option(s) {', '.join(bad)}; allowed are "
                         f"{', '.join(allowed)}")
    geo = {"drum_radius_m": 0.065, "drum_length_m": 0.15, "hub_radius_m": 0.015, "n_blades": 4,
           "blade_thickness_m": 0.005, "tip_radius_m": 0.05, "blade_width_m": 0.025, "rpm": 1300.0,
           "initial_angle_deg": 0.0, "ramp_s": 0.0, "rpm_start": 0.0}
    run = Path(tracks) if isinstance(tracks, (str, Path)) else None
    if run is not None and run.is_dir() and (run / "scene.json").is_file():
        from_run = options_from_run(run)
        if radius_m is None:
            radius_m = from_run.pop("radius_m")
        geo.update(from_run)
    geo.update(geometry)
    df = load_tracks(tracks)
    checks.choice("look", look, POV_CHAMBER_LOOKS)
    W = checks.integer("width_px", width_px, lo=16, hi=4096)
    H = checks.integer("height_px", height_px, lo=16, hi=4096)
    Rd = checks.positive("drum_radius_m", geo["drum_radius_m"], "m")
    L = checks.positive("drum_length_m", geo["drum_length_m"], "m")
    rh = checks.number("hub_radius_m", geo["hub_radius_m"], lo=0.0, hi=Rd, hi_open=True, unit="m")
    nb = checks.integer("n_blades", geo["n_blades"], lo=0, hi=64)
    thick = checks.number("blade_thickness_m", geo["blade_thickness_m"], lo=0.0, lo_open=True,
                          hi=max(2 * rh, 1e-12), hi_open=True, unit="m") if nb else 0.0
    rt = checks.number("tip_radius_m", geo["tip_radius_m"], lo=rh, hi=Rd, lo_open=True, unit="m") if nb else rh
    bw = checks.positive("blade_width_m", geo["blade_width_m"], "m") if nb else 0.0
    rpm = checks.number("rpm", geo["rpm"], lo=-1e5, hi=1e5, unit="1/min")
    ang0 = checks.number("initial_angle_deg", geo["initial_angle_deg"], unit="deg")
    ramp = checks.number("ramp_s", geo["ramp_s"], lo=0.0, unit="s")
    rpm0 = checks.number("rpm_start", geo["rpm_start"], lo=-1e5, hi=1e5, unit="1/min") if ramp > 0 else rpm
    S = checks.positive("px_per_m", 0.47 * min(W, H) / Rd if px_per_m is None else px_per_m, "px/m")
    aa = checks.number("antialias", antialias, lo=1e-4, hi=1.0)
    sigma = checks.number("noise_sigma", noise_sigma, lo=0.0, hi=1.0)
    tss = checks.integer("truth_supersample", truth_supersample, lo=1, hi=8)
    nthr = checks.integer("threads", threads, lo=1, hi=64)
    check_video_options(video_format, 8)
    seed = checks.integer("seed", seed, lo=0)
    if "radius_m" in df.columns:
        rad_all = df["radius_m"].to_numpy()
    else:
        rad_all = np.full(len(df), checks.positive("radius_m", 0.0025 if radius_m is None else radius_m, "m"))
    if not povray_available():
        raise FileNotFoundError("povray is not on PATH: install POV-Ray 3.7 (Debian: apt install povray)")
    fps, t0 = _frame_clock(df["frame"].to_numpy(), df["t_s"].to_numpy(), fps)
    last = int(df["frame"].max())
    f0 = checks.integer("first_frame", first_frame, lo=0, hi=last)
    nf = last - f0 + 1 if n_frames is None else checks.integer("n_frames", n_frames, lo=1, hi=last - f0 + 1)
    sel = (df["frame"].to_numpy() >= f0) & (df["frame"].to_numpy() < f0 + nf)
    df = df[sel].reset_index(drop=True)
    rad = rad_all[sel]
    frames = df["frame"].to_numpy() - f0
    xyz = df[["x_m", "y_m", "z_m"]].to_numpy()
    rho = np.hypot(xyz[:, 1], xyz[:, 2])
    outside = np.flatnonzero((rho > Rd - rad + 1e-9) | (np.abs(xyz[:, 0]) > L / 2 - rad + 1e-9))
    if outside.size:
        b = int(outside[0])
        raise ValueError(f"tracks: row {b} (frame {frames[b] + f0}) at x, y, z = {tuple(np.round(xyz[b], 5))} m "
                         f"is not inside the drum (radius {Rd:g} m, length {L:g} m)")
    if flat_grey is None:
        grey = np.zeros(len(df))
    else:
        grey = np.asarray(flat_grey, dtype=float).reshape(-1)
        if grey.shape != (len(df),) or np.any((grey < 0) | (grey > 1)):
            raise ValueError(f"flat_grey: need {len(df)} values in 0..1 (one per rendered row), got {grey.shape}")
    out = check_out_dir(out_dir, force)

    blades0 = rotor_blades(nb, thick, rt, bw, rh,
                           geo.get("blade_centers_m") if nb else None,
                           [math.radians(a) for a in geo["blade_angles_deg"]]
                           if nb and geo.get("blade_angles_deg") is not None else None)
    blades0[:, 0] += math.radians(ang0)
    omega = 2 * math.pi * rpm / 60.0
    alpha = 2 * math.pi * (rpm - rpm0) / 60.0 / ramp if ramp > 0 else 0.0
    sc = _Scene(W, H, (W - 1) / 2.0, (H - 1) / 2.0, S, 1.0, 0.0, 1.0, 0.0, tss, L / 2, Rd, L, rh, blades0,
                omega, 0.0, alpha, ramp)
    times = t0 + (f0 + np.arange(nf)) / fps
    turned = np.array([_turned(sc, t) for t in times])
    order = np.argsort(frames, kind="stable")
    frames, xyz, rad, grey = frames[order], xyz[order], rad[order], grey[order]
    df = df.iloc[order].reset_index(drop=True)
    starts = np.searchsorted(frames, np.arange(nf + 1))
    u, v, r_px = _project(sc, xyz, rad)
    vis = np.zeros(len(df))
    img = np.zeros((H, W))
    for k in range(nf):
        a, b = starts[k], starts[k + 1]
        visible, total = _render_instant(sc, times[k], xyz[a:b], rad[a:b], img)
        vis[a:b] = np.where(total > 0, visible / np.maximum(total, 1), 0.0)
    text = _scene_text(look, sc, starts, xyz, rad, turned, grey)

    rng = np.random.default_rng(seed)
    with staged_dir(out) as tmp:
        aa_opts = [f"+A{aa:.4f}", "+AM2", "+R3"] if aa < 1.0 else ["-A"]
        sink = FrameSink(tmp, video_format, fps, (W, H), 8)
        bar = progress_bar(nf, progress, "povray chamber")
        povray_frames_to_sink(text, W, H, nf, [*aa_opts, f"+WT{nthr}"], sink, rng, sigma, bar)
        bar.close()
        sink.close()
        import pandas as pd

        rows = pd.DataFrame({"frame": frames, "t_s": times[frames], "particle": df["particle"].to_numpy(),
                             "x_px": u, "y_px": v, "r_px": r_px, "x_m": xyz[:, 0], "y_m": xyz[:, 1],
                             "z_m": xyz[:, 2], "visible_fraction": vis})
        truth = {
            "schema": "ballmill.truth/1", "kind": "chamber", "renderer": "povray", "look": look,
            "seed": seed, "fps": fps, "t0_s": float(times[0]), "first_table_frame": f0,
            "frame_count": nf, "width_px": W, "height_px": H, "px_per_m": S,
            "radius_m": float(rad[0]) if len(rad) and np.all(rad == rad[0]) else None,
            "n_balls": int(df["particle"].nunique()),
            "camera": {"model": "orthographic", "px_per_m": S, "centre_px": [sc.cu, sc.cv],
                       "wall_x_m": L / 2, "distance_m": None, "roll_rad": 0.0, "roll_deg": 0.0,
                       "width_px": W, "height_px": H,
                       "axis_mapping": "camera beyond the transparent wall x = +L/2 looking along -x; "
                                       "image right = +y, image up = +z",
                       "projection": "x_px = cx + S y, y_px = cy - S z"},
            "geometry": {"drum_radius_m": Rd, "drum_length_m": L, "hub_radius_m": rh, "n_blades": nb,
                         "blade_thickness_m": thick, "tip_radius_m": rt, "blade_width_m": bw,
                         "blade_x_lo_m": blades0[:, 4].tolist(), "blade_x_hi_m": blades0[:, 5].tolist(),
                         "blade_angle0_rad": blades0[:, 0].tolist(), "rpm": rpm,
                         "initial_angle_deg": ang0, "ramp_s": ramp, "rpm_start": rpm0},
            "antialias": aa, "noise_sigma": sigma, "truth_supersample": tss, "exposure_s": 0.0,
            "bit_depth": 8, "video": sink.path.name, "video_format": video_format,
            "visible_fraction": "share of the ball's silhouette (sub-sample count) not hidden "
                                "by blades, hub or nearer balls",
            "truth_tracks": "truth_tracks.csv",
        }
        write_truth(tmp, truth, rows, sink, fps, (W, H))
    return RenderResult(out, out / sink.path.name, out / "truth.json", out / "truth_tracks.csv", truth)


__all__ = ["POV_CHAMBER_LOOKS", "render_povray_chamber"]
