"""``ballmill render drop|chamber``: sample videos with exact ground truth.

Light at import time: the renderer (numba, OpenCV) is imported inside the handlers.
"""

from __future__ import annotations

import argparse


def _bool(text: str) -> bool:
    t = text.strip().lower()
    if t in ("1", "true", "yes", "on"):
        return True
    if t in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"{text!r}: allowed are true/false")


def _opt_float(text: str):
    return None if text.strip().lower() == "none" else float(text)


def _common_look(p) -> None:
    p.add_argument("--out", required=True, help="output folder (must not exist or be empty, "
                   "unless --force)")
    p.add_argument("--force", action="store_true", help="replace a non-empty output folder")
    p.add_argument("--px-per-m", type=float, help="image scale (px/m)")
    p.add_argument("--fps", type=float, help="frame rate (frames/s)")
    p.add_argument("--width-px", type=int, help="frame width (px)")
    p.add_argument("--height-px", type=int, help="frame height (px)")
    p.add_argument("--supersample", type=int, help="sub-samples per pixel along each axis "
                   "(anti-aliasing, 1..16)")
    p.add_argument("--noise-sigma", type=float, help="Gaussian sensor noise, fraction of full "
                   "scale (e.g. 0.008)")
    p.add_argument("--shot-noise-e", type=float, help="electrons at full scale for Poisson "
                   "shot noise (default: none)")
    p.add_argument("--vignette", type=float, help="brightness loss in the corners, 0..0.9")
    p.add_argument("--bit-depth", type=int, choices=(8, 12), help="8-bit, or 12-bit data in "
                   "16-bit samples (png, tiff, mkv)")
    p.add_argument("--video-format", choices=("png", "tiff", "mp4", "avi", "mkv"),
                   help="numbered frame folder (png, tiff) or video file (mp4 = mp4v, "
                   "avi = MJPG, mkv = FFV1 lossless); the true fps goes to video.json")
    p.add_argument("--seed", type=int, help="random seed (noise, backlight pattern)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def register(subparsers) -> None:
    """Add ``render`` with its ``drop`` and ``chamber`` subcommands."""
    render = subparsers.add_parser(
        "render", help="render sample videos (drop tests, chamber clips) with exact ground truth",
        description="Render videos whose ground truth is known exactly: drop tests of one ball "
                    "bouncing on a plate, and views of the mill chamber through its transparent "
                    "end wall. Each writes the video (or frame folder), truth.json, "
                    "truth_tracks.csv and video.json (true fps) into --out.")
    sub = render.add_subparsers(dest="what", metavar="WHAT", required=True)

    d = sub.add_parser("drop", help="a ball dropped onto a plate, filmed from the side",
                       description="Render a drop test: a ball falls under gravity onto a plate "
                                   "and bounces (analytic impacts) until rest or the clip ends.")
    _common_look(d)
    d.add_argument("--radius-m", type=float, help="ball radius (m, default 0.0025)")
    d.add_argument("--drop-height-m", type=float, help="height of the ball's lowest point "
                   "above the plate at release (m, default 0.1)")
    d.add_argument("--vx-mps", type=float, help="launch speed along the plate (m/s)")
    d.add_argument("--omega0-radps", type=float, help="initial spin (rad/s, counter-clockwise)")
    d.add_argument("--law", help="normal restitution law: 'constant' (uses --e-n), a curve "
                   "file *.json (schema ballmill.curve/1), or inline JSON such as "
                   "'{\"model\": \"power\", \"v_c_mps\": 0.5, \"p\": 0.25}' (models: constant, "
                   "viscoelastic beta_v, power v_c_mps p, thornton v_y_mps e_el, exponential "
                   "e0 e_inf v_star_mps, table v_mps value; speeds in m/s)")
    d.add_argument("--beta-v", type=float, help="viscoelastic law e_n(v) of physics.md 2.2 with "
                   "this beta_v ((s/m)^0.2); overrides --law")
    d.add_argument("--e-n", type=float, help="constant normal restitution, 0..1 (default 0.9)")
    d.add_argument("--e-t", type=_opt_float, help="tangential restitution of the contact "
                   "point, -1..1 (1 = frictionless; default none = frictionless, no spin change)")
    d.add_argument("--g-mps2", type=float, help="gravity (m/s^2, default 9.81)")
    d.add_argument("--duration-s", type=float, help="clip length (s; default: until rest + "
                   "0.05 s, at most --max-duration-s)")
    d.add_argument("--max-duration-s", type=float, help="cap of the automatic clip length (s, "
                   "default 0.5)")
    d.add_argument("--rest-speed-mps", type=float, help="rebound speed below which the ball "
                   "is at rest (m/s; at least g / (2 fps))")
    d.add_argument("--look", choices=("backlit", "frontlit"),
                   help="dark silhouette on a backlight, or a shaded shiny ball")
    d.add_argument("--reflection", type=_bool, help="front-lit: mirror image in the polished "
                   "plate (true/false, default true)")
    d.add_argument("--reflectivity", type=float, help="plate mirror reflectivity, 0..1")
    d.add_argument("--blur", type=_bool, help="motion blur over the exposure (true/false)")
    d.add_argument("--exposure-s", type=float, help="exposure time (s, <= 1/fps; default "
                   "half the frame interval)")
    d.add_argument("--unevenness", type=float, help="backlight non-uniformity, 0..0.5")
    d.add_argument("--roll-deg", type=float, help="camera roll (deg): the scene appears turned "
                   "counter-clockwise")
    d.add_argument("--x0-m", type=float, help="release position along the plate from the "
                   "image centre column (m)")
    d.add_argument("--plate-y-px", type=float, help="row of the plate surface at the centre "
                   "column (px)")
    d.set_defaults(func=_drop_handler)

    c = sub.add_parser("chamber", help="the mill seen through its transparent end wall",
                       description="Render the view along the drum axis through the transparent "
                                   "end wall: shaded balls from a table of positions (sim frame: "
                                   "axis x, gravity -z), the hub and rotating blades, the drum "
                                   "rim; blades and nearer balls occlude, and truth_tracks.csv "
                                   "records each ball's visible fraction.")
    src = c.add_mutually_exclusive_group(required=True)
    src.add_argument("--tracks", help="table of ball positions (.csv or .parquet) with columns "
                     "frame, t_s, particle, x_m, y_m, z_m (m, sim frame), or a simulator run "
                     "folder: its trajectories.parquet, and ball radius, drum and rotor from its "
                     "scene.json unless given here")
    src.add_argument("--synthetic", type=int, metavar="N", help="make plausible tracks of N "
                     "balls on non-overlapping circular lanes near the drum wall instead")
    _common_look(c)
    c.add_argument("--frames", type=int, default=20, help="--synthetic: number of frames "
                   "(default 20)")
    c.add_argument("--radius-m", type=float, help="ball radius (m, default 0.0025)")
    c.add_argument("--drum-radius-m", type=float, help="drum inner radius (m, default 0.065)")
    c.add_argument("--drum-length-m", type=float, help="drum length (m, default 0.15)")
    c.add_argument("--hub-radius-m", type=float, help="rotor hub radius (m, default 0.015)")
    c.add_argument("--n-blades", type=int, help="number of blades (default 4)")
    c.add_argument("--blade-thickness-m", type=float, help="blade thickness (m, default 0.005)")
    c.add_argument("--tip-radius-m", type=float, help="blade tip radius (m, default 0.05)")
    c.add_argument("--blade-width-m", type=float, help="blade axial width (m, default 0.025)")
    c.add_argument("--rpm", type=float, help="rotor speed (1/min, default 1300)")
    c.add_argument("--initial-angle-deg", type=float, help="angle of blade 0 at t = 0 (deg)")
    c.add_argument("--distance-m", type=float, help="pinhole camera distance in front of the "
                   "wall (m; default: orthographic)")
    c.add_argument("--exposure-s", type=float, help="exposure time for motion blur (s, 0 .. "
                   "1/fps; default 0 = sharp)")
    c.add_argument("--roll-deg", type=float, help="camera roll (deg): sim +y appears turned "
                   "counter-clockwise from image right")
    c.add_argument("--depth-dimming-per-m", type=float, help="ball darkening per metre behind "
                   "the wall (1/m)")
    c.set_defaults(func=_chamber_handler)


# options whose CLI name maps 1:1 onto a keyword of render_drop
_DROP_KEYS = ("px_per_m", "fps", "width_px", "height_px", "supersample", "noise_sigma",
              "shot_noise_e", "vignette", "bit_depth", "video_format", "seed", "radius_m",
              "drop_height_m", "vx_mps", "omega0_radps", "e_n", "e_t", "g_mps2", "duration_s",
              "max_duration_s", "rest_speed_mps", "look", "reflection", "reflectivity", "blur",
              "exposure_s", "unevenness", "roll_deg", "x0_m", "plate_y_px")


def _kwargs(args, keys) -> dict:
    kw = {}
    for k in keys:
        v = getattr(args, k, None)
        if v is not None:
            kw[k] = v
    return kw


def _report(res) -> None:
    t = res.truth
    print(f"rendered {t['kind']}: {t['frame_count']} frames at {t['fps']:g} fps "
          f"-> {res.video_path}")
    print(f"truth: {res.truth_path}, {res.truth_tracks_path}")


def _drop_handler(args) -> int:
    from .render import render_drop

    kw = _kwargs(args, _DROP_KEYS)
    if args.beta_v is not None:
        kw["law"] = {"model": "viscoelastic", "beta_v": args.beta_v}
    elif args.law is not None:
        kw["law"] = args.law
    if "e_t" in kw and kw["e_t"] is None:
        del kw["e_t"]
    res = render_drop(args.out, force=args.force, progress=False if args.quiet else None, **kw)
    _report(res)
    return 0


_CHAMBER_KEYS = ("px_per_m", "fps", "width_px", "height_px", "supersample", "noise_sigma",
                 "shot_noise_e", "vignette", "bit_depth", "video_format", "seed", "radius_m",
                 "drum_radius_m", "drum_length_m", "hub_radius_m", "n_blades",
                 "blade_thickness_m", "tip_radius_m", "blade_width_m", "rpm",
                 "initial_angle_deg", "distance_m", "roll_deg", "exposure_s",
                 "depth_dimming_per_m")


def _chamber_handler(args) -> int:
    from .render import render_chamber

    kw = _kwargs(args, _CHAMBER_KEYS)
    if args.synthetic is not None:
        from .synthetic import chamber_tracks

        geo = {k: kw[k] for k in ("radius_m", "drum_radius_m", "drum_length_m", "tip_radius_m")
               if k in kw}
        tracks = chamber_tracks(args.synthetic, args.frames, kw.get("fps", 5000.0),
                                seed=kw.get("seed", 0), **geo)
        kw.setdefault("fps", 5000.0)
    else:
        tracks = args.tracks
        from pathlib import Path

        if Path(tracks).is_dir() and (Path(tracks) / "scene.json").is_file():
            from .chamber import options_from_run

            for key, value in options_from_run(tracks).items():  # options given win
                kw.setdefault(key, value)
    res = render_chamber(args.out, tracks, force=args.force,
                         progress=False if args.quiet else None, **kw)
    _report(res)
    return 0
