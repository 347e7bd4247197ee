"""Renderer speed against accuracy: drop-test frames and chamber frames.

Prints three tables and writes ``benchmarks/results/render_speed.json``:

1. drop tests: ms per frame by frame size, look and output format (noise on);
2. anti-aliasing: sub-samples per pixel against the worst centroid error of a noise-free
   backlit ball (12-bit TIFF, uniform light) and ms per frame;
3. chamber clips: ms per frame by number of balls, frame size and camera model.

Compile time is kept out: every configuration is rendered once (short) before it is timed.
Run: ``.venv/bin/python benchmarks/render_speed.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from data_samples.render import render_chamber, render_drop
from data_samples.synthetic import chamber_tracks

OUT = Path(__file__).resolve().parent / "results" / "render_speed.json"


def timed(fn, n_frames):
    t = time.perf_counter()
    fn()
    return (time.perf_counter() - t) / n_frames * 1e3


def drop_speed(tmp, quick):
    rows = []
    dur = 0.05 if quick else 0.2
    for (w, h), look, fmt in [((160, 400), "backlit", "png"), ((640, 800), "backlit", "png"),
                              ((640, 800), "frontlit", "png"), ((640, 800), "backlit", "mkv"),
                              ((640, 800), "backlit", "mp4")]:
        kw = dict(width_px=w, height_px=h, look=look, video_format=fmt, progress=False,
                  force=True, px_per_m=5000.0 * h / 800)
        render_drop(tmp / "warm", duration_s=0.002, **kw)
        n = int(dur * 2000) + 1
        ms = timed(lambda: render_drop(tmp / "d", duration_s=dur, **kw), n)
        rows.append({"size": f"{w}x{h}", "look": look, "format": fmt, "frames": n,
                     "ms_per_frame": ms})
    return rows


def centroid_errors(res):
    tr = pd.read_csv(res.truth_tracks_path)
    r = res.truth["radius_px"]
    errs = []
    t_imp = [i["t_impact_s"] for i in res.truth["impacts"]]
    for k, f in enumerate(sorted(res.video_path.glob("frame_*.tiff"))):
        if k == 0 or any(abs(tr.t_s[k] - t) < 2e-3 for t in t_imp):
            continue
        img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED).astype(float)
        x, y = tr.x_px[k], tr.y_px[k]
        x0, y0 = int(x - r - 4), int(y - r - 4)
        win = img[y0:y0 + int(2 * r + 9), x0:x0 + int(2 * r + 9)]
        dark = np.clip(0.82 * 4095 - win, 0, None)
        yy, xx = np.mgrid[y0:y0 + win.shape[0], x0:x0 + win.shape[1]]
        m = dark.sum()
        errs.append(math.hypot((dark * xx).sum() / m - x, (dark * yy).sum() / m - y))
    return np.array(errs)


def antialias(tmp, quick):
    rows = []
    for ss in (1, 2, 4, 8):
        kw = dict(radius_m=0.002, px_per_m=4000.0, fps=1000.0, width_px=200, height_px=260,
                  drop_height_m=0.04, vx_mps=0.1, e_n=0.8, noise_sigma=0.0, vignette=0.0,
                  unevenness=0.0, bit_depth=12, video_format="tiff", supersample=ss,
                  progress=False, force=True)
        render_drop(tmp / "warm", duration_s=0.002, **kw)
        dur = 0.08 if quick else 0.2
        t = time.perf_counter()
        res = render_drop(tmp / "aa", duration_s=dur, **kw)
        ms = (time.perf_counter() - t) / res.truth["frame_count"] * 1e3
        e = centroid_errors(res)
        rows.append({"supersample": ss, "frames": len(e), "max_err_px": float(e.max()),
                     "rms_err_px": float(np.sqrt((e**2).mean())), "ms_per_frame": ms})
    return rows


def chamber_speed(tmp, quick):
    rows = []
    n_frames = 3 if quick else 10
    for n_balls, size, dist in [(20, 400, None), (100, 400, None), (100, 800, None),
                                (500, 800, None), (100, 800, 0.3)]:
        tracks = chamber_tracks(n_balls, n_frames, 5000.0, seed=1)
        kw = dict(width_px=size, height_px=size, distance_m=dist, progress=False, force=True)
        render_chamber(tmp / "warm", tracks[tracks.frame == 0], fps=5000.0, **kw)
        ms = timed(lambda: render_chamber(tmp / "c", tracks, **kw), n_frames)
        rows.append({"balls": n_balls, "size": f"{size}x{size}",
                     "camera": "orthographic" if dist is None else f"pinhole {dist} m",
                     "frames": n_frames, "ms_per_frame": ms})
    return rows


def show(title, rows):
    print(f"\n{title}")
    keys = list(rows[0])
    print("  ".join(f"{k:>14s}" for k in keys))
    for r in rows:
        print("  ".join(f"{r[k]:>14.4g}" if isinstance(r[k], float) else f"{str(r[k]):>14s}"
                        for k in keys))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer frames (a smoke run)")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        result = {"cpu_count": os.cpu_count(), "load_avg_1min": os.getloadavg()[0],
                  "quick": args.quick,
                  "drop": drop_speed(tmp, args.quick),
                  "antialias": antialias(tmp, args.quick),
                  "chamber": chamber_speed(tmp, args.quick)}
    show("drop tests (ms per frame, written to disk)", result["drop"])
    show("anti-aliasing against centroid accuracy (noise-free backlit ball, r = 8 px)",
         result["antialias"])
    show("chamber clips (ms per frame, written to disk)", result["chamber"])
    print(f"\nload average at start: {result['load_avg_1min']:.2f} on {result['cpu_count']} cores")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
