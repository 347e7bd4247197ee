"""Chamber-mode tracking: frames per second (decoding included), recall, precision, centre
error and identity switches against truth, side by side with trackpy (locate + link).

Run: .venv/bin/python benchmarks/track_chamber.py [--balls N] [--frames N] [--work DIR]
Writes benchmarks/results/track_chamber.json and prints a table.  Scores count balls at
least 60 % visible; a detection matches a true ball within half a radius (optimal
assignment per frame); an identity switch is a change of the matched track id along a
true ball's life.  The machine is shared: compare ratios from the same run.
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
from scipy.optimize import linear_sum_assignment

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from tracking.track import track  # noqa: E402
from tracking.video import open_video  # noqa: E402


def render(work: Path, n_balls: int, n_frames: int, fps: float, seed: int) -> Path:
    from data_samples.render import render_chamber
    from data_samples.synthetic import chamber_tracks

    out = work / f"chamber_{n_balls}_{n_frames}_{seed}"
    if not (out / "truth.json").exists():
        tr = chamber_tracks(n_balls, n_frames, fps, seed=seed)
        render_chamber(out, tr, fps=fps, force=True, seed=seed, progress=False)
    return out


def score(df: pd.DataFrame, truth: pd.DataFrame, min_visible: float = 0.6) -> dict:
    r = float(truth["r_px"].median())
    tp = fn = fp = 0
    errs, pairs = [], []
    for f, tg in truth.groupby("frame"):
        dg = df[df["frame"] == f]
        vis = tg["visible_fraction"].to_numpy()
        if len(dg) == 0:
            fn += int((vis >= min_visible).sum())
            continue
        d = np.hypot(tg["x_px"].to_numpy()[:, None] - dg["x_px"].to_numpy()[None, :],
                     tg["y_px"].to_numpy()[:, None] - dg["y_px"].to_numpy()[None, :])
        ri, ci = linear_sum_assignment(np.where(d < 0.5 * r, d, 1e6))
        ok = d[ri, ci] < 0.5 * r
        ri, ci = ri[ok], ci[ok]
        seen = vis[ri] >= min_visible
        tp += int(seen.sum())
        fn += int((vis >= min_visible).sum() - seen.sum())
        fp += len(dg) - len(ci)  # detections of no ball at all (partly hidden balls are not false)
        errs.extend(d[ri, ci][seen])
        pairs.extend(zip([f] * len(ri), tg["particle"].to_numpy()[ri], dg["particle"].to_numpy()[ci], seen))
    p = pd.DataFrame(pairs, columns=["frame", "true", "found", "seen"]).sort_values(["true", "frame"])

    def switches(q):
        return int(q.groupby("true")["found"].apply(lambda s: int((s.to_numpy()[1:] != s.to_numpy()[:-1]).sum())).sum())

    # the figure counts balls at least 60 % visible: a change of track id between two
    # frames in which the ball is that visible (a ball hidden behind another in between may
    # come back under a new id: that counts); "all" also counts the frames where a mostly
    # hidden ball happens to be matched to the detection of the ball in front of it
    vis = p[p["seen"]]
    e = np.asarray(errs)
    return {"recall": tp / max(tp + fn, 1), "precision": tp / max(tp + fp, 1),
            "rms_px": float(np.sqrt(np.mean(e**2))) if len(e) else None,
            "median_px": float(np.median(e)) if len(e) else None,
            "id_switches_per_100": 100.0 * switches(vis) / max(len(vis), 1),
            "id_switches_all_per_100": 100.0 * switches(p) / max(len(p), 1),
            "tracks": int(df["particle"].nunique()) if len(df) else 0}


def run_ballmill(clip: Path, n: int):
    video = clip / "frames"
    track(video, mode="chamber", max_frames=3, progress=False)  # warm-up (compile)
    t0 = time.perf_counter()
    df = track(video, mode="chamber", max_frames=n, progress=False)
    return df, n / (time.perf_counter() - t0)


def run_trackpy(clip: Path, n: int, r_px: float):
    import trackpy as tp

    tp.quiet()
    diameter = int(2 * np.ceil(r_px) + 1) | 1
    t0 = time.perf_counter()
    feats = []
    with open_video(clip / "frames") as rd:
        for i, frame in rd:
            if i >= n:
                break
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                f = tp.locate(frame, diameter, separation=diameter * 0.8, minmass=None)
            f["frame"] = i
            feats.append(f)
    feats = pd.concat(feats, ignore_index=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        linked = tp.link(feats, search_range=1.2 * r_px, memory=3)
    dt = time.perf_counter() - t0
    return linked.rename(columns={"x": "x_px", "y": "y_px"})[["frame", "particle", "x_px", "y_px"]], n / dt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--balls", type=int, default=150)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--peer-frames", type=int, default=20)
    ap.add_argument("--fps", type=float, default=2000.0)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--work", default=os.environ.get("BALLMILL_BENCH_WORK", "/tmp/ballmill_bench"))
    args = ap.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    clip = render(work, args.balls, args.frames, args.fps, args.seed)
    truth = pd.read_csv(clip / "truth_tracks.csv")
    r_px = float(truth["r_px"].median())
    rows = []
    df, fps = run_ballmill(clip, args.frames)
    rows.append({"tool": "ballmill", "frames": args.frames, "frames_per_s": fps,
                 **score(df, truth[truth.frame < args.frames])})
    n = min(args.peer_frames, args.frames)
    dfb, fpsb = run_ballmill(clip, n)
    rows.append({"tool": "ballmill", "frames": n, "frames_per_s": fpsb, **score(dfb, truth[truth.frame < n])})
    try:
        dft, fpst = run_trackpy(clip, n, r_px)
        rows.append({"tool": "trackpy", "frames": n, "frames_per_s": fpst, **score(dft, truth[truth.frame < n])})
    except ImportError:
        print("trackpy not installed: pip install trackpy (benchmark peer only)")
    table = pd.DataFrame(rows)
    print(f"\nChamber mode, 800x800, {args.balls} balls (frames/s include reading the video)")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    out = HERE / "results" / "track_chamber.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    out.write_text(json.dumps({"balls": args.balls, "fps": args.fps, "seed": args.seed,
                               "load_avg_1min": load, "results": rows}, indent=1))
    print(f"\nwrote {out} (machine load average {load})")


if __name__ == "__main__":
    main()
