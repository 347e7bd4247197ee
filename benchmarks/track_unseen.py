"""Benchmark: drop tracking and restitution on footage the tracker was not built against.

The clips are ray-traced by POV-Ray (``data_samples.povray_drop``): a polished
steel ball with highlights and environment reflection, a plate that mirrors it,
anti-aliased edges, for a level camera and one tilted down so the plate's top
face and the mirror image show, and with the key light at 20, 50 (default) and
80 degrees of elevation, and two clips held out while the radius check by the bounces
(tracking/contact.py) was made: the key light at 45 and at 135 degrees (from the
right), other seeds, a lower drop and a sideways launch, 201 frames each. The physics and the truth are those of the
project's own renderer, the image formation is not. Per clip it prints and
writes to benchmarks/results/track_unseen.json:

* tracks found (1 is right: no mirror, no spurious track) and the fraction of
  frames with the ball tracked;
* centre error against the truth: rms, mean (bias) along x and y, worst, px;
* restitution: impacts found against the truth's impacts above 0.2 m/s, and
  the mean and worst |e_n error|.

Renders are kept under ``--cache`` (default /tmp/ballmill_unseen) and reused.
Usage::

    .venv/bin/python benchmarks/track_unseen.py [--cache DIR] [--frames 301] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
from _results import write_result

CLIPS = {
    "frontlit-level": {"look": "frontlit", "tilt_deg": 0.0, "video_format": "png"},
    "frontlit-level-mp4": {"look": "frontlit", "tilt_deg": 0.0, "video_format": "mp4"},
    "frontlit-tilted": {"look": "frontlit", "tilt_deg": 1.5, "video_format": "png"},
    "backlit-level": {"look": "backlit", "tilt_deg": 0.0, "video_format": "png"},
    # the key light lower and higher than the default 50 degrees of elevation
    "frontlit-light20": {"look": "frontlit", "tilt_deg": 0.0, "video_format": "png", "light_deg": 20.0},
    "frontlit-light80": {"look": "frontlit", "tilt_deg": 0.0, "video_format": "png", "light_deg": 80.0},
    # held out while the radius estimate for oblique light was made (rendered first, scored once
    # at the end): other lights, the second one from the right, other seeds, drops and a sideways launch
    "frontlit-light45-s11": {"look": "frontlit", "tilt_deg": 0.0, "video_format": "png", "light_deg": 45.0,
                             "seed": 11, "drop_height_m": 0.04, "frames": 201},
    "frontlit-light135-s12": {"look": "frontlit", "tilt_deg": 0.0, "video_format": "png",
                              "light_deg": 135.0, "seed": 12, "vx_mps": 0.1, "frames": 201},
    # held out while the plate's reflection in the ball's lower half was dealt with (tracking/mirror.py;
    # rendered first, scored once at the end): key light from the right at 110 degrees, another
    # seed, a lower drop, a launch to the left
    "frontlit-light110-s13": {"look": "frontlit", "tilt_deg": 0.0, "video_format": "png",
                              "light_deg": 110.0, "seed": 13, "drop_height_m": 0.035, "vx_mps": -0.08,
                              "frames": 151},
}
SCENE = {"radius_m": 0.0025, "px_per_m": 4000.0, "fps": 1000.0, "width_px": 320, "height_px": 640,
         "drop_height_m": 0.05, "e_n": 0.8, "noise_sigma": 0.006, "seed": 3}


def render(cache: Path, name: str, duration_s: float):
    from data_samples.povray_drop import render_povray_drop

    out = cache / name
    truth = out / "truth.json"
    if truth.exists():
        t = json.loads(truth.read_text())
        if abs(t["duration_s"] - duration_s) < 1e-9:
            return out, t
    opts = {**SCENE, **CLIPS[name]}
    opts.pop("frames", None)
    res = render_povray_drop(out, duration_s=duration_s, force=True, **opts)
    return out, res.truth


def evaluate(folder: Path, truth: dict) -> dict:
    from restitution import restitution
    from tracking.track import track

    video = folder / truth["video"]
    track(video, mode="drop", px_per_m=truth["px_per_m"], progress=False, max_frames=10)  # warm-up
    c0 = time.process_time()
    df = track(video, mode="drop", px_per_m=truth["px_per_m"], progress=False)
    cpu = time.process_time() - c0
    tt = pd.read_csv(folder / "truth_tracks.csv")
    m = df.merge(tt, on="frame", suffixes=("", "_t"))
    dx, dy = m.x_px - m.x_px_t, m.y_px - m.y_px_t
    err = np.hypot(dx, dy)
    good = err < 2.0  # rows on the ball; the rest are lost or spurious
    row = {
        "tracks": int(df.particle.nunique()),
        "frames": int(truth["frame_count"]),
        "frames_tracked": float(m[good].frame.nunique() / truth["frame_count"]),
        "frames_per_s": float(truth["frame_count"] / cpu),  # CPU time, reading included
        "rms_px": float(np.sqrt(np.mean(err[good] ** 2))) if good.any() else None,
        "bias_x_px": float(dx[good].mean()) if good.any() else None,
        "bias_y_px": float(dy[good].mean()) if good.any() else None,
        "max_px": float(err.max()) if len(err) else None,
        "rows_off_ball": int((~good).sum()),
    }
    true_imp = [i for i in truth["impacts"] if i["v_in_mps"] > 0.2]
    try:
        imp = restitution(df, fps=truth["fps"], px_per_m=truth["px_per_m"])
    except ValueError as exc:  # no flight long enough, and the like
        imp, row["restitution_error"] = pd.DataFrame(), str(exc)
    matched = []
    for ti in true_imp:
        if len(imp) == 0:
            break
        k = int(np.argmin(np.abs(imp.t_impact_s - ti["t_impact_s"])))
        if abs(imp.t_impact_s.iloc[k] - ti["t_impact_s"]) < 2.0 / truth["fps"]:
            matched.append((float(imp.e_n.iloc[k]) - ti["e_n"],
                            float(imp.v_in_mps.iloc[k]) / ti["v_in_mps"] - 1))
    row.update({
        "impacts_true": len(true_imp), "impacts_found": int(len(imp)), "impacts_matched": len(matched),
        "e_n_mean_abs_err": float(np.mean([abs(a) for a, _ in matched])) if matched else None,
        "e_n_max_abs_err": float(np.max([abs(a) for a, _ in matched])) if matched else None,
        "v_in_max_rel_err": float(np.max([abs(b) for _, b in matched])) if matched else None,
    })
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=Path("/tmp/ballmill_unseen"), help="render folder")
    ap.add_argument("--frames", type=int, default=301, help="frames per clip (at 1000 fps; "
                    "the held-out clips at most 201)")
    ap.add_argument("--only", nargs="+", choices=sorted(CLIPS), help="clips to run")
    args = ap.parse_args(argv)
    rows = []
    hdr = (f"{'clip':<20} {'tracks':>6} {'tracked':>7} {'rms px':>7} {'bias x':>7} {'bias y':>7} "
           f"{'max px':>7} {'frames/s':>8} {'impacts':>8} {'|de_n|':>7} {'max':>7}")
    print(hdr)
    for name in args.only or CLIPS:
        frames = min(args.frames, CLIPS[name].get("frames", args.frames))
        folder, truth = render(args.cache, name, (frames - 1) / SCENE["fps"])
        r = {"clip": name, **CLIPS[name], **evaluate(folder, truth)}
        rows.append(r)

        def f(v, fmt):
            return format(v, fmt) if v is not None else "-"
        print(f"{name:<20} {r['tracks']:>6} {r['frames_tracked']:>7.3f} {f(r['rms_px'], '7.3f')} "
              f"{f(r['bias_x_px'], '7.3f')} {f(r['bias_y_px'], '7.3f')} {f(r['max_px'], '7.2f')} "
              f"{r['frames_per_s']:>8.0f} {r['impacts_matched']:>3}/{r['impacts_true']:<4} "
              f"{f(r['e_n_mean_abs_err'], '7.4f')} {f(r['e_n_max_abs_err'], '7.4f')}", flush=True)
    write_result("track_unseen", {"scene": SCENE, "rows": rows})


if __name__ == "__main__":
    main()
