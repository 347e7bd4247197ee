"""Drop-mode tracking: frames per second (decoding included) and centre error against truth,
per look and video format, side by side with trackpy (locate + link); and a run time against
error curve for the tracker's knobs.

Run: .venv/bin/python benchmarks/track_drop.py [--frames N] [--work DIR] [--quick]
Writes benchmarks/results/track_drop.json and prints tables.  Timings are whole calls of
``tracking.track`` (reading the video included) after a warm-up that pays the numba compile,
as CPU time of this process (``frames_per_s``; everything here runs on one core) and as wall
time (``frames_per_s_wall``, which depends on the machine's load, recorded with the results).
trackpy runs ``locate`` (diameter a little over the ball's, ``invert`` for silhouettes, the two
brightest features per frame) and ``link`` (search range one radius, memory 3).
Formats: frame folders of PNG (lossless, deflated) and TIFF (uncompressed, as high-speed cameras
export them), mp4 (mp4v, lossy) and mkv (FFV1, lossless).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from tracking.track import track  # noqa: E402
from tracking.video import open_video  # noqa: E402

SCENE = dict(radius_m=0.0025, px_per_m=5000.0, fps=2000.0, width_px=640, height_px=800,
             drop_height_m=0.1, vx_mps=0.2, roll_deg=0.3, seed=11)


def render(work: Path, look: str, fmt: str, n_frames: int) -> Path:
    from data_samples.render import render_drop

    out = work / f"drop_{look}_{fmt}_{n_frames}"
    if not (out / "truth.json").exists():
        render_drop(out, look=look, video_format=fmt, duration_s=n_frames / SCENE["fps"], force=True,
                    progress=False, **SCENE)
    return out


def video_of(clip: Path) -> Path:
    return clip / json.loads((clip / "truth.json").read_text())["video"]


def errors(df: pd.DataFrame, truth: pd.DataFrame, r_px: float):
    """RMS centre error of the detection nearest to the truth in each frame, recall, extra tracks."""
    err = []
    found = 0
    for f, row in truth.set_index("frame").iterrows():
        d = df[df["frame"] == f]
        if len(d) == 0:
            continue
        e = np.hypot(d["x_px"].to_numpy() - row.x_px, d["y_px"].to_numpy() - row.y_px).min()
        if e < r_px:
            found += 1
            err.append(e)
    err = np.asarray(err)
    return {"rms_px": float(np.sqrt(np.mean(err**2))) if len(err) else None,
            "max_px": float(err.max()) if len(err) else None,
            "frames_found": found / len(truth),
            "tracks": int(df["particle"].nunique()) if len(df) else 0}


def run_ballmill(clip: Path, n: int, **kw):
    video = video_of(clip)
    track(video, max_frames=20, progress=False, **kw)  # warm-up (compile, caches)
    t0, c0 = time.perf_counter(), time.process_time()
    df = track(video, max_frames=n, progress=False, **kw)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    return df, n / dc, n / dt


def run_trackpy(clip: Path, n: int, look: str, r_px: float):
    import trackpy as tp

    tp.quiet()
    diameter = int(2 * np.ceil(r_px) + 3) | 1  # odd, a little larger than the ball
    t0, c0 = time.perf_counter(), time.process_time()
    feats = []
    with open_video(video_of(clip)) as rd:
        for i, frame in rd:
            if i >= n:
                break
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                f = tp.locate(frame, diameter, invert=(look == "backlit"), minmass=None, topn=2,
                              separation=diameter)
            f["frame"] = i
            feats.append(f)
    feats = pd.concat(feats, ignore_index=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        linked = tp.link(feats, search_range=r_px, memory=3)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    df = linked.rename(columns={"x": "x_px", "y": "y_px"})[["frame", "particle", "x_px", "y_px"]]
    return df, n / dc, n / dt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=600, help="frames per clip (default 600)")
    ap.add_argument("--peer-frames", type=int, default=80, help="frames trackpy gets (it is slow)")
    ap.add_argument("--work", default=os.environ.get("BALLMILL_BENCH_WORK", "/tmp/ballmill_bench"),
                    help="folder for the rendered clips (reused)")
    ap.add_argument("--quick", action="store_true", help="one look and format, no knob curve")
    args = ap.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    r_px = SCENE["radius_m"] * SCENE["px_per_m"]
    looks = ["backlit"] if args.quick else ["backlit", "frontlit"]
    fmts = ["mp4"] if args.quick else ["png", "tiff", "mp4", "mkv"]
    rows = []
    for look in looks:
        for fmt in fmts:
            clip = render(work, look, fmt, args.frames)
            truth = pd.read_csv(clip / "truth_tracks.csv")
            df, fps, fpsw = run_ballmill(clip, args.frames, px_per_m=SCENE["px_per_m"])
            rows.append({"look": look, "format": fmt, "tool": "ballmill", "frames": args.frames,
                         "frames_per_s": fps, "frames_per_s_wall": fpsw,
                         **errors(df, truth[truth.frame < args.frames], r_px)})
            n = min(args.peer_frames, args.frames)
            dfb, fpsb, fpsbw = run_ballmill(clip, n, px_per_m=SCENE["px_per_m"])
            rows.append({"look": look, "format": fmt, "tool": "ballmill", "frames": n,
                         "frames_per_s": fpsb, "frames_per_s_wall": fpsbw,
                         **errors(dfb, truth[truth.frame < n], r_px)})
            try:
                dft, fpst, fpstw = run_trackpy(clip, n, look, r_px)
                rows.append({"look": look, "format": fmt, "tool": "trackpy", "frames": n,
                             "frames_per_s": fpst, "frames_per_s_wall": fpstw,
                             **errors(dft, truth[truth.frame < n], r_px)})
            except ImportError:
                print("trackpy not installed: pip install trackpy (benchmark peer only)")
    table = pd.DataFrame(rows)
    print("\nDrop mode, 640x800, per look and format (frames per CPU second, reading the video included)")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))

    knobs = []
    if not args.quick:
        clip = render(work, "frontlit", "mp4", args.frames)
        truth = pd.read_csv(clip / "truth_tracks.csv")
        settings = [("default", {}), ("no refinement", {"refine": False}),
                    ("inner_frac 0.3", {"inner_frac": 0.3}), ("inner_frac 0.8", {"inner_frac": 0.8}),
                    ("scan downscale 1", {"downscale": 1}), ("scan downscale 4", {"downscale": 4})]
        for name, kw in settings:
            df, fps, _ = run_ballmill(clip, args.frames, px_per_m=SCENE["px_per_m"], **kw)
            knobs.append({"setting": name, "frames_per_s": fps,
                          **errors(df, truth[truth.frame < args.frames], r_px)})
        for scale in (1.5, 4.0):  # search window half-size, in radii
            df, fps, _ = run_ballmill(clip, args.frames, px_per_m=SCENE["px_per_m"], window_scale=scale)
            knobs.append({"setting": f"window {scale} r", "frames_per_s": fps,
                          **errors(df, truth[truth.frame < args.frames], r_px)})
        kt = pd.DataFrame(knobs)
        print("\nKnobs (front-lit mp4): run time against error")
        print(kt.to_string(index=False, float_format=lambda v: f"{v:.4g}"))

    out = HERE / "results" / "track_drop.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    out.write_text(json.dumps({"scene": SCENE, "load_avg_1min": load, "load_avg_1min_start": load0,
                               "timing": "frames_per_s: CPU time of the process; frames_per_s_wall: wall time",
                               "results": rows, "knobs": knobs},
                              indent=1))
    print(f"\nwrote {out} (machine load average {load})")


if __name__ == "__main__":
    main()
