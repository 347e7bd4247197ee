"""Drop-test renders: a ball falling onto a plate and bouncing, filmed from the side.

Frames
------
Frame ``k`` is exposed over ``[t_k - exposure_s / 2, t_k + exposure_s / 2]``
with ``t_k = k / fps``; the ball is released at rest (vertically; with
``vx_mps`` along the plate) at ``t = 0`` and is stationary before.

Frames of reference: see :mod:`data_samples.drop_camera` (physical frame, image metres,
pixels, camera roll).
"""

from __future__ import annotations

import math

import numpy as np

from . import checks
from .drop_camera import DropCamera
from .drop_physics import drop_path
from .laws import make_law
from .looks import BALL_TRANSMISSION, FRONT_LIGHT, add_noise, drop_background, vignette_gain
from .result import RenderResult, progress_bar
from .output import (FrameSink, check_out_dir, check_video_options, quantize, staged_dir,
                     write_truth)

LOOKS = ("backlit", "frontlit")
TRUTH_SCHEMA = "ballmill.truth/1"


def render_drop(out_dir, *, radius_m: float = 0.0025, px_per_m: float = 5000.0,
                fps: float = 2000.0, width_px: int = 640, height_px: int = 800,
                drop_height_m: float = 0.1, vx_mps: float = 0.0, omega0_radps: float = 0.0,
                law="constant", e_n: float = 0.9, e_t: float | None = None,
                g_mps2: float = 9.81, duration_s: float | None = None,
                max_duration_s: float = 0.5, rest_speed_mps: float = 0.0,
                look: str = "backlit", reflection: bool = True, reflectivity: float = 0.6,
                blur: bool = True, exposure_s: float | None = None, supersample: int = 4,
                noise_sigma: float = 0.008, shot_noise_e: float | None = None,
                vignette: float = 0.15, unevenness: float = 0.08, roll_deg: float = 0.0,
                x0_m: float | None = None, plate_y_px: float | None = None,
                bit_depth: int = 8, video_format: str = "png", seed: int = 0,
                force: bool = False, progress: bool | None = None) -> RenderResult:
    """Render a drop test with exact ground truth.

    Parameters
    ----------
    out_dir : str or Path
        Output folder; must not exist or be empty unless ``force``.
    radius_m : float
        Ball radius (m, > 0).
    px_per_m : float
        Image scale S (px/m, > 0).
    fps : float
        Frame rate (Hz, > 0).
    width_px, height_px : int
        Frame size (px, 16..8192).
    drop_height_m : float
        Height of the ball's lowest point above the plate at release (m, >= 0).
    vx_mps : float
        Launch speed along the plate (m/s).
    omega0_radps : float
        Initial spin about the axis towards the camera (rad/s, counter-clockwise positive).
    law : str, dict or path
        Normal restitution: ``"constant"`` (uses ``e_n``), a dict such as
        ``{"model": "viscoelastic", "beta_v": 0.05}`` or ``{"model": "power",
        "v_c_mps": 0.5, "p": 0.25}``, or a curve file (``ballmill.curve/1``).
    e_n : float
        Constant normal restitution, [0, 1].
    e_t : float or None
        Tangential restitution of the contact point, [-1, 1] (``beta = -e_t``; 1 =
        frictionless); None: frictionless, spin untouched.
    g_mps2 : float
        Gravity (m/s^2, > 0).
    duration_s : float or None
        Clip length (s). None: until rest plus 0.05 s, at most ``max_duration_s``.
    max_duration_s : float
        Cap of the automatic duration (s).
    rest_speed_mps : float
        Rebound speeds below ``max(rest_speed_mps, g / (2 fps))`` end the bouncing (m/s).
    look : {"backlit", "frontlit"}
        Dark silhouette on an uneven backlight, or a shaded shiny ball.
    reflection : bool
        Front-lit only: draw the ball's mirror image in the polished plate.
    reflectivity : float
        Plate mirror reflectivity, [0, 1].
    blur : bool
        Integrate over the exposure (motion blur).
    exposure_s : float or None
        Exposure time (s, <= 1 / fps); None: half the frame interval. Ignored if not ``blur``.
    supersample : int
        Sub-samples per pixel along each axis (1..16).
    noise_sigma : float
        Gaussian read noise, fraction of full scale (>= 0).
    shot_noise_e : float or None
        Electrons at full scale for Poisson shot noise; None: no shot noise.
    vignette : float
        Brightness loss in the image corners, [0, 0.9].
    unevenness : float
        Relative amplitude of the smooth backlight non-uniformity, [0, 0.5].
    roll_deg : float
        Camera roll (deg, |roll| <= 45): the physical frame appears turned counter-clockwise.
    x0_m : float or None
        Release position along the plate (m) relative to the origin (image centre
        column on the plate line). None: 0, or 30 % of the width upstream if ``vx_mps``.
    plate_y_px : float or None
        Row of the plate surface at the image centre column (px). None: 10 % above the bottom.
    bit_depth : {8, 12}
        8-bit, or 12-bit data in 16-bit samples (png, tiff, mkv only).
    video_format : {"png", "tiff", "mp4", "avi", "mkv"}
        Frame folder or video file (see :mod:`data_samples.output`).
    seed : int
        Seed of the backlight pattern and of the noise.
    force : bool
        Replace a non-empty ``out_dir``.
    progress : bool or None
        Progress bar on stderr; None: only when stderr is a terminal.

    Returns
    -------
    RenderResult
    """
    # ---- validate everything before touching the disk
    R, S, fps, W, H, h0, vx, e_n, g = checks.drop_basics(
        radius_m=radius_m, px_per_m=px_per_m, fps=fps, width_px=width_px, height_px=height_px,
        drop_height_m=drop_height_m, vx_mps=vx_mps, e_n=e_n, g_mps2=g_mps2)
    om0 = checks.number("omega0_radps", omega0_radps, lo=-1e5, hi=1e5, unit="rad/s")
    if e_t is not None:
        e_t = checks.number("e_t", e_t, lo=-1.0, hi=1.0)
    max_dur = checks.positive("max_duration_s", max_duration_s, "s")
    if duration_s is not None:
        duration_s = checks.positive("duration_s", duration_s, "s")
    v_rest = max(checks.number("rest_speed_mps", rest_speed_mps, lo=0.0, unit="m/s"),
                 g / (2.0 * fps))
    checks.choice("look", look, LOOKS)
    rho = checks.number("reflectivity", reflectivity, lo=0.0, hi=1.0)
    if blur:
        tau = 0.5 / fps if exposure_s is None else checks.number(
            "exposure_s", exposure_s, lo=0.0, hi=1.0 / fps * (1 + 1e-9), unit="s")
    else:
        tau = 0.0
    ss = checks.integer("supersample", supersample, lo=1, hi=16)
    sigma = checks.number("noise_sigma", noise_sigma, lo=0.0, hi=1.0)
    if shot_noise_e is not None:
        shot_noise_e = checks.positive("shot_noise_e", shot_noise_e, "electrons")
    vig = checks.number("vignette", vignette, lo=0.0, hi=0.9)
    unev = checks.number("unevenness", unevenness, lo=0.0, hi=0.5)
    roll = checks.number("roll_deg", roll_deg, lo=-45.0, hi=45.0, unit="deg")
    bit_depth = check_video_options(video_format, bit_depth)
    seed = checks.integer("seed", seed, lo=0)
    law_obj = make_law(law, e_n)
    r_px = R * S
    if r_px < 1.0:
        raise ValueError(f"radius_m = {R:g}: the ball is {r_px:.2f} px in radius at "
                         f"px_per_m = {S:g}; at least 1 px is needed")
    if plate_y_px is None:
        plate_y_px = (H - 1) - round(0.1 * H)
    plate_y_px = checks.number("plate_y_px", plate_y_px, lo=0.0, hi=H - 1.0, unit="px")
    if x0_m is None:
        x0_m = 0.0 if vx == 0 else -math.copysign(0.3 * W / S, vx)
    x0_m = checks.number("x0_m", x0_m, unit="m")
    out = check_out_dir(out_dir, force)

    # ---- geometry: physical frame -> image
    cam = DropCamera(S, H, ((W - 1) / 2.0, plate_y_px), roll)
    sx, sy, _, _ = cam.to_image(x0_m, R + h0)
    if not (r_px <= sx <= W - 1 - r_px and r_px <= sy <= H - 1 - r_px):
        raise ValueError(f"drop_height_m = {h0:g} (x0_m = {x0_m:g}): the ball at release "
                         f"(centre at {sx:.0f}, {sy:.0f} px) is not inside the {W}x{H} px "
                         f"frame; lower the drop or the scale, or enlarge height_px")

    t_cap = duration_s if duration_s is not None else max_dur
    path = drop_path(radius_m=R, x0_m=x0_m, drop_height_m=h0, vx_mps=vx, omega0_radps=om0,
                     g_mps2=g, law=law_obj, e_t=e_t, t_end_s=t_cap + tau, v_rest_mps=v_rest)
    if duration_s is None:
        duration_s = min(max_dur, path.rest_time_s + 0.05) if path.rest_time_s else max_dur
    n_frames = int(math.floor(duration_s * fps + 1e-9)) + 1

    rng = np.random.default_rng(seed)
    bg, _, plate = drop_background(look, W, H, cam.origin_px, cam.plate_dir_px,
                                   unevenness=unev, vignette=vig, rng=rng)
    gain = vignette_gain(W, H, vig)
    mirror_a, mirror_b = cam.mirror()
    ident_a, zero_b = np.eye(2), np.zeros(2)
    front = look == "frontlit"
    from .raster import blur_weights, sphere_window

    # ---- render into a temporary folder beside the target
    rows = {k: [] for k in ("frame", "t_s", "particle", "x_px", "y_px", "r_px", "x_m", "y_m",
                            "visible_fraction")}
    with staged_dir(out) as tmp:
        sink = FrameSink(tmp, video_format, fps, (W, H), bit_depth)
        bar = progress_bar(n_frames, progress, "render drop")
        for k in range(n_frames):
            t = k / fps
            # sub-steps across the exposure, fine enough that the streak is continuous
            vX, vY = path.velocity(t)
            speed_px = math.hypot(float(vX), float(vY)) * S + g * tau * S
            n_sub = 1 if tau == 0 else max(2, int(math.ceil(speed_px * tau * 2 * ss)) + 1)
            ts = t + tau * (np.linspace(0.0, 1.0, n_sub) - 0.5) if n_sub > 1 else np.array([t])
            wts = blur_weights(n_sub)
            X, Y = path.state(ts)
            cx, cy, _, _ = cam.to_image(X, Y)
            frame = bg.copy()
            vis = _draw(frame, cx, cy, wts, r_px, ss, ident_a, zero_b, front, gain, plate,
                        None, sphere_window)
            if front and reflection and rho > 0:
                mx = mirror_a[0, 0] * cx + mirror_a[0, 1] * cy + mirror_b[0]
                my = mirror_a[1, 0] * cx + mirror_a[1, 1] * cy + mirror_b[1]
                _draw(frame, mx, my, wts, r_px, ss, mirror_a, mirror_b, front, gain, plate,
                      rho, sphere_window)
            frame = add_noise(frame, rng, sigma, shot_noise_e)
            sink.write(quantize(frame, bit_depth))
            Xc, Yc = path.state(t)
            xp, yp, xm, ym = (float(q) for q in cam.to_image(float(Xc), float(Yc)))
            for key, val in (("frame", k), ("t_s", t), ("particle", 0), ("x_px", xp),
                             ("y_px", yp), ("r_px", r_px), ("x_m", xm), ("y_m", ym),
                             ("visible_fraction", vis)):
                rows[key].append(val)
            bar.update(1)
        bar.close()
        sink.close()
        impacts = []
        for imp in path.impacts:
            if imp["t_impact_s"] > (n_frames - 1) / fps:
                break
            _, _, xm, ym = cam.to_image(imp["X_m"], R)
            d = {k: v for k, v in imp.items() if k != "rest"}
            d.update(x_m=float(xm), y_m=float(ym))
            impacts.append(d)
        rest_time = path.rest_time_s if (path.rest_time_s is not None
                                         and path.rest_time_s <= (n_frames - 1) / fps) else None
        truth = {
            "schema": TRUTH_SCHEMA, "kind": "drop", "seed": seed,
            "fps": fps, "frame_count": n_frames, "duration_s": (n_frames - 1) / fps,
            "px_per_m": S, "width_px": W, "height_px": H,
            "radius_m": R, "radius_px": r_px, "g_mps2": g, "roll_deg": roll,
            "exposure_s": tau, "look": look, "reflection": bool(front and reflection and rho > 0),
            "reflectivity": rho if front else 0.0, "bit_depth": bit_depth,
            "video": sink.path.name, "video_format": video_format,
            "supersample": ss, "noise_sigma": sigma, "shot_noise_e": shot_noise_e,
            "vignette": vig, "unevenness": unev,
            "release": {"t_s": 0.0, "X_m": x0_m, "Y_m": R + h0, "drop_height_m": h0,
                        "vx_mps": vx, "omega_radps": om0},
            **cam.truth(),
            "law": law_obj.to_json(), "e_t": e_t, "tangential_model": "consistent",
            "rest_definition": ("at rest from the first impact whose rebound speed is below "
                                f"v_rest = max(rest_speed_mps, g / (2 fps)) = {v_rest:.6g} m/s; "
                                "then the ball stays in contact without motion"),
            "rest_speed_mps": v_rest,
            "impacts": impacts,
            "rest_time_s": rest_time,
            "truth_tracks": "truth_tracks.csv",
        }
        import pandas as pd

        write_truth(tmp, truth, pd.DataFrame(rows), sink, fps, (W, H))
    return RenderResult(out, out / sink.path.name, out / "truth.json",
                        out / "truth_tracks.csv", truth)


def _draw(frame, cx, cy, wts, r_px, ss, amat, bvec, front, gain, plate, mirror_rho, kernel):
    """Composite the ball (or its mirror image) into ``frame`` in place; return its visible fraction."""
    H, W = frame.shape
    pad = r_px + 2.0
    x0 = int(math.floor(cx.min() - pad))
    x1 = int(math.ceil(cx.max() + pad))
    y0 = int(math.floor(cy.min() - pad))
    y1 = int(math.ceil(cy.max() + pad))
    cov = np.zeros((y1 - y0 + 1, x1 - x0 + 1))
    lum = np.zeros_like(cov)
    # a mirror window is evaluated at mirrored sub-sample points against the real centres
    if mirror_rho is None:
        kernel(cx, cy, wts, r_px, x0, y0, ss, amat, bvec, FRONT_LIGHT, front, cov, lum)
    else:
        rx = amat[0, 0] * cx + amat[0, 1] * cy + bvec[0]
        ry = amat[1, 0] * cx + amat[1, 1] * cy + bvec[1]
        kernel(rx, ry, wts, r_px, x0, y0, ss, amat, bvec, FRONT_LIGHT, front, cov, lum)
    total = cov.sum()
    ax0, ay0 = max(x0, 0), max(y0, 0)
    ax1, ay1 = min(x1, W - 1), min(y1, H - 1)
    if ax1 < ax0 or ay1 < ay0:
        return 0.0
    sl = (slice(ay0, ay1 + 1), slice(ax0, ax1 + 1))
    c = cov[ay0 - y0:ay1 - y0 + 1, ax0 - x0:ax1 - x0 + 1]
    lm = lum[ay0 - y0:ay1 - y0 + 1, ax0 - x0:ax1 - x0 + 1]
    f = frame[sl]
    if mirror_rho is not None:
        p = plate[sl] * mirror_rho
        f += p * (lm * gain[sl] - f * c)
    elif front:
        f *= 1.0 - c
        f += lm * gain[sl]
    else:
        f *= 1.0 - (1.0 - BALL_TRANSMISSION) * c
    return float(c.sum() / total) if total > 0 else 0.0
