"""Drop tests ray-traced by POV-Ray: footage the tracker was not tuned on, with exact truth.

The project's own drop renderer (:mod:`data_samples.drop`) draws the ball with
the same disc and shading models the tracker was developed against. This module
films the *same* physics (:func:`data_samples.drop_physics.drop_path`) with a
different image formation: POV-Ray ray-traces a polished steel sphere (Phong
highlight, metallic reflection of its surroundings, anti-aliased edges) above
a polished plate that mirrors it, lit from the front or from behind. The
tracker meets highlights, reflections and edge profiles it has never been
fitted to, while the truth stays exact.

Camera
------
Orthographic, looking along +z (POV-Ray is left-handed: x right, y up, z into
the picture) and tilted down by ``tilt_deg`` so that the plate's top surface
and the mirror image of the ball show below the plate line. An orthographic
projection images a sphere as an exact circle of radius ``R S`` whatever the
tilt, and maps the ball's plane of motion (z = 0) linearly:

    x_px = (W - 1) / 2 + X S
    y_px = plate_y_px - Y S cos(tilt)

POV-Ray puts pixel column ``i`` at ``u = (i + 0.5) / W - 0.5`` of the
``right`` vector (rows likewise, from the top), which with the pixel-centre
convention of design.md gives the two lines above; ``tests/test_render_povray_drop.py``
checks the mapping on a flat-shaded sphere to a few thousandths of a pixel.
The vertical image scale is ``S cos(tilt)``: ``truth.json`` gives it as
``px_per_m_vertical`` (0.03 % below ``S`` at the default 1.5 degrees).

Outputs are those of :func:`data_samples.drop.render_drop`: the video (frame
folder or file), ``truth.json`` (schema ``ballmill.truth/1``, kind ``drop``),
``truth_tracks.csv`` and ``video.json``, written into a staged folder so an
interrupted render leaves nothing that looks complete.
"""

from __future__ import annotations

import math
import shutil

import numpy as np

from . import checks
from .drop_physics import drop_path
from .laws import make_law
from .output import FrameSink, check_out_dir, check_video_options, staged_dir, write_truth
from .povray_run import povray_frames_to_sink
from .result import RenderResult, progress_bar

TRUTH_SCHEMA = "ballmill.truth/1"
POV_LOOKS = ("frontlit", "backlit", "flat")
FILL_SIDES = ("right", "left")


def povray_available() -> bool:
    """True when the ``povray`` executable is on PATH."""
    return shutil.which("povray") is not None


def _scene_text(look: str, R: float, xs: np.ndarray, ys: np.ndarray, W: int, H: int, S: float,
                yc: float, tilt: float, light_deg: float, fill_side: str = "right",
                plate_reflected: bool = True) -> str:
    """POV-Ray scene for the whole clip; frame ``k`` puts the ball at ``(xs[k], ys[k], 0)`` m."""
    ca, sa = math.cos(tilt), math.sin(tilt)
    # camera: looks along (0, -sin, cos) at the point (0, yc, 0); up (0, cos, sin)
    dist = 1.0
    loc = (0.0, yc + dist * sa, -dist * ca)
    arr_x = ",\n".join(f"{x:.10e}" for x in xs)
    arr_y = ",\n".join(f"{y:.10e}" for y in ys)
    lx = math.cos(math.radians(light_deg))
    ly = math.sin(math.radians(light_deg))
    head = f"""#version 3.7;
global_settings {{ assumed_gamma 1.0 max_trace_level 6 }}
#declare NF = {len(xs)};
#declare BX = array[NF] {{ {arr_x} }};
#declare BY = array[NF] {{ {arr_y} }};
#declare K = min(frame_number, NF - 1);
camera {{
  orthographic
  location <{loc[0]:.10e}, {loc[1]:.10e}, {loc[2]:.10e}>
  direction <0, {-sa:.12e}, {ca:.12e}>
  up <0, {ca * H / S:.12e}, {sa * H / S:.12e}>
  right <{W / S:.12e}, 0, 0>
}}
#declare Steel = texture {{
  pigment {{ rgb <0.55, 0.56, 0.58> }}
  finish {{ ambient 0.02 diffuse 0.35 specular 0.9 roughness 0.004 metallic reflection {{ 0.45 metallic }} }}
}}
"""
    ball = f"sphere {{ <BX[K], BY[K], 0>, {R:.10e} texture {{ Steel }} }}\n"
    if look == "flat":
        # calibration look: a black disc on a uniform white panel, nothing else
        return head + f"""
sphere {{ <BX[K], BY[K], 0>, {R:.10e} pigment {{ rgb 0 }} finish {{ ambient 0 diffuse 0 }} }}
plane {{ z, 0.12 pigment {{ rgb 1 }} finish {{ ambient 1 diffuse 0 }} }}
"""
    if look == "frontlit":
        world = f"""
light_source {{ <{-0.6 * lx:.4f}, {0.6 * ly:.4f}, -0.8> color rgb <1.0, 0.98, 0.95> * 2.2 }}
light_source {{ <{0.5 if fill_side == "right" else -0.5}, 0.3, -0.9> color rgb 0.25 shadowless }}
// dark lab behind: a matt wall with a faint vertical gradient
plane {{ z, 0.12 pigment {{ gradient y color_map {{ [0 rgb 0.05] [1 rgb 0.12] }} scale 0.5 translate -0.1 * y }}
        finish {{ ambient 0.6 diffuse 0.2 }} }}
// polished steel plate, its top face at y = 0
box {{ <-1, -0.03, -0.1>, <1, 0, 0.12>
       pigment {{ rgb 0.35 }} finish {{ ambient 0.15 diffuse 0.4 specular 0.3 reflection 0.35 }}{"" if plate_reflected else " no_reflection"} }}
// something bright for the ball to mirror: a window above and behind the camera
box {{ <-0.3, 0.25, -1.5>, <0.3, 0.6, -1.45> pigment {{ rgb 1 }} finish {{ ambient 1.5 diffuse 0 }} }}
"""
    else:
        world = """
light_source { <-0.4, 0.5, -0.8> color rgb 0.15 shadowless }
// diffuse backlight panel behind the ball, slightly uneven
plane { z, 0.12 pigment { bozo color_map { [0 rgb 0.86] [1 rgb 0.96] } scale 0.03 }
        finish { ambient 1.0 diffuse 0 } }
// the plate: dark, matt, a little reflective
box { <-1, -0.03, -0.005>, <1, 0, 0.005> pigment { rgb 0.06 } finish { ambient 0.1 diffuse 0.3 reflection 0.08 } }
"""
    return head + ball + world


def render_povray_drop(out_dir, *, radius_m: float = 0.0025, px_per_m: float = 4000.0,
                       fps: float = 1000.0, width_px: int = 320, height_px: int = 640,
                       drop_height_m: float = 0.05, vx_mps: float = 0.0, law="constant",
                       e_n: float = 0.8, g_mps2: float = 9.81, duration_s: float = 0.3,
                       look: str = "frontlit", tilt_deg: float = 1.5, light_deg: float = 50.0,
                       fill_side: str = "right", plate_reflected: bool = True,
                       antialias: float = 0.05, noise_sigma: float = 0.006,
                       video_format: str = "png", seed: int = 0, force: bool = False,
                       progress: bool | None = None) -> RenderResult:
    """Ray-trace a drop test with POV-Ray and write it with its exact truth.

    Parameters
    ----------
    out_dir : str or Path
        Output folder; must not exist or be empty unless ``force``.
    radius_m : float
        Ball radius (m, > 0).
    px_per_m : float
        Horizontal image scale S (px/m); vertically ``S cos(tilt_deg)``.
    fps : float
        Frame rate (Hz, > 0). Exposure is instantaneous (no motion blur).
    width_px, height_px : int
        Frame size (px, 16..4096).
    drop_height_m : float
        Height of the ball's lowest point above the plate at release (m, >= 0).
    vx_mps : float
        Launch speed along the plate (m/s).
    law, e_n :
        Normal restitution as in :func:`data_samples.drop.render_drop`.
    g_mps2 : float
        Gravity (m/s^2, > 0).
    duration_s : float
        Clip length (s, > 0).
    look : {"frontlit", "backlit", "flat"}
        Shiny ball lit from the front over a dark wall and a polished plate that
        mirrors it; a silhouette before a diffuse, slightly mottled light panel
        with a thin plate seen edge-on; or (for checking the camera mapping) a
        black disc on a uniform white panel without plate.
    tilt_deg : float
        Downward tilt of the camera (deg, 0..10): shows the plate's face and the
        mirror image in it.
    light_deg : float
        Elevation of the key light seen from the ball (deg, 0..180), front-lit only: from the
        camera's left at 0, overhead at 90, from the right past 90.
    fill_side : {"right", "left"}
        Side of the weak fill light (a tenth of the key's strength, shadowless), front-lit
        only.  "right" (the default) is opposite a key light below 90 degrees and on the
        same side as one past 90; "left" mirrors it.
    plate_reflected : bool
        Whether the ball mirrors the plate (front-lit only; the plate is always seen directly
        and mirrors the ball).  False takes the plate out of the ball's reflections: the lower
        limb then mirrors the wall only, whatever the ball's height above the plate.
    antialias : float
        POV-Ray's adaptive anti-aliasing threshold (0 < a <= 1; smaller is finer).
    noise_sigma : float
        Gaussian read noise added after ray tracing, fraction of full scale (>= 0).
    video_format : {"png", "tiff", "mp4", "avi", "mkv"}
        As :func:`data_samples.drop.render_drop` (8 bit).
    seed : int
        Seed of the noise.
    force : bool
        Replace a non-empty ``out_dir``.
    progress : bool or None
        Progress bar on stderr; None: only when stderr is a terminal.

    Returns
    -------
    RenderResult
    """
    R, S, fps, W, H, h0, vx, e_n, g = checks.drop_basics(
        radius_m=radius_m, px_per_m=px_per_m, fps=fps, width_px=width_px, height_px=height_px,
        drop_height_m=drop_height_m, vx_mps=vx_mps, e_n=e_n, g_mps2=g_mps2, max_px=4096)
    dur = checks.positive("duration_s", duration_s, "s")
    checks.choice("look", look, POV_LOOKS)
    checks.choice("fill_side", fill_side, FILL_SIDES)
    tilt_d = checks.number("tilt_deg", tilt_deg, lo=0.0, hi=10.0, unit="deg")
    light_d = checks.number("light_deg", light_deg, lo=0.0, hi=180.0, unit="deg")
    aa = checks.number("antialias", antialias, lo=1e-4, hi=1.0)
    sigma = checks.number("noise_sigma", noise_sigma, lo=0.0, hi=1.0)
    check_video_options(video_format, 8)
    seed = checks.integer("seed", seed, lo=0)
    law_obj = make_law(law, e_n)
    if not povray_available():
        raise FileNotFoundError("povray is not on PATH: install POV-Ray 3.7 (Debian: apt install povray)")
    if R * S < 2.0:
        raise ValueError(f"radius_m = {R:g}: the ball is {R * S:.2f} px in radius at px_per_m = {S:g}; "
                         "at least 2 px is needed")
    tilt = math.radians(tilt_d)
    sv = S * math.cos(tilt)
    plate_y_px = (H - 1) - round(0.1 * H)
    x0_m = 0.0 if vx == 0 else -math.copysign(0.3 * W / S, vx)
    top = plate_y_px - (R + h0) * sv
    if top - R * S < 0 or abs(x0_m) * S + R * S > (W - 1) / 2:
        raise ValueError(f"drop_height_m = {h0:g}: the ball at release is not inside the "
                         f"{W}x{H} px frame; lower the drop or the scale, or enlarge height_px")
    out = check_out_dir(out_dir, force)

    v_rest = g / (2.0 * fps)
    path = drop_path(radius_m=R, x0_m=x0_m, drop_height_m=h0, vx_mps=vx, omega0_radps=0.0,
                     g_mps2=g, law=law_obj, e_t=None, t_end_s=dur, v_rest_mps=v_rest)
    n_frames = int(math.floor(dur * fps + 1e-9)) + 1
    t = np.arange(n_frames) / fps
    X, Y = path.state(t)
    x_px = (W - 1) / 2.0 + X * S
    y_px = plate_y_px - Y * sv
    # the view's centre row maps to this height in the ball's plane (see the module notes)
    yc = (plate_y_px - (H - 1) / 2.0) / sv
    text = _scene_text(look, R, X, Y, W, H, S, yc, tilt, light_d, fill_side, bool(plate_reflected))

    rng = np.random.default_rng(seed)
    with staged_dir(out) as tmp:
        sink = FrameSink(tmp, video_format, fps, (W, H), 8)
        bar = progress_bar(n_frames, progress, "povray drop")
        povray_frames_to_sink(text, W, H, n_frames, [f"+A{aa:g}", "+AM2", "+R3"], sink, rng, sigma, bar)
        bar.close()
        sink.close()
        import pandas as pd

        tracks = pd.DataFrame({"frame": np.arange(n_frames), "t_s": t, "particle": 0,
                               "x_px": x_px, "y_px": y_px, "r_px": R * S,
                               "x_m": x_px / S, "y_m": (H - 1 - y_px) / S, "visible_fraction": 1.0})
        impacts = []
        for imp in path.impacts:
            if imp["t_impact_s"] > (n_frames - 1) / fps:
                break
            d = {k: v for k, v in imp.items() if k != "rest"}
            xi = (W - 1) / 2.0 + imp["X_m"] * S
            yi = plate_y_px - R * sv
            d.update(x_m=float(xi / S), y_m=float((H - 1 - yi) / S))
            impacts.append(d)
        truth = {
            "schema": TRUTH_SCHEMA, "kind": "drop", "renderer": "povray", "seed": seed,
            "fps": fps, "frame_count": n_frames, "duration_s": (n_frames - 1) / fps,
            "px_per_m": S, "px_per_m_vertical": sv, "tilt_deg": tilt_d,
            "width_px": W, "height_px": H, "radius_m": R, "radius_px": R * S, "g_mps2": g,
            "roll_deg": 0.0, "exposure_s": 0.0, "look": look, "reflection": look == "frontlit",
            "bit_depth": 8, "video": sink.path.name, "video_format": video_format,
            "noise_sigma": sigma, "antialias": aa, "plate_y_px": float(plate_y_px),
            "release": {"t_s": 0.0, "X_m": x0_m, "Y_m": R + h0, "drop_height_m": h0,
                        "vx_mps": vx, "omega_radps": 0.0},
            "law": law_obj.to_json(), "e_t": None,
            "rest_speed_mps": v_rest, "impacts": impacts,
            "rest_time_s": path.rest_time_s if (path.rest_time_s is not None
                                                and path.rest_time_s <= (n_frames - 1) / fps) else None,
            "truth_tracks": "truth_tracks.csv",
        }
        write_truth(tmp, truth, tracks, sink, fps, (W, H))
    return RenderResult(out, out / sink.path.name, out / "truth.json", out / "truth_tracks.csv", truth)
