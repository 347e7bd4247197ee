"""Benchmark: chamber tracking on POV-Ray clips of many simulated mill runs (one per simulator seed).

``benchmarks/track_chamber.py`` scores one POV-Ray clip per look; the tracker
was mended looking at it.  Here the same scene (``track_chamber.POV_RUN``: 150
balls, rotor at 1300 rpm, 5000 fps from 0.15 s) is simulated with other seeds,
so every clip shows other heaps, overlaps and shadows, and each is rendered by
POV-Ray (``data_samples.povray_chamber``) in one look, or (``--look own``) by the own
renderer (``data_samples.chamber.render_chamber``, orthographic: the look of
``ballmill render chamber``, whose benchmark clip otherwise shows only lanes of balls
that never overlap).  Per seed it prints
recall, precision, centre rms, identity switches per 100 track-frames
(``track_chamber.score``: balls at least 60 % visible) and frames per CPU
second, then how many seeds meet each of the chamber bars of the tracking
issue (recall >= 0.97, precision >= 0.98, rms < 0.3 px, switches < 0.5).

Seeds looked at while the tracker was tuned: 7 (both looks), 101 and 102 (both),
103 (backlit), 106 and 108 (front-lit); 109 and 110 (front-lit) when the first
frame's learning was mended.  The others were only scored.

Clips are cached in ``--work`` as ``povray-<look>-s<seed>`` (a clip takes 3-5
CPU minutes to render; the simulated runs too, ``mill_run_150_<seed>_<frames>``) or
``own-s<seed>`` (well under a CPU minute).

Own-look seeds looked at while the tracker was mended for balls in front of nearly
hidden ones: 7, 101, 102, 106, 108; held out (scored once): 104, 105, 107 and 53.

Usage::

    .venv/bin/python benchmarks/track_chamber_seeds.py [--seeds 101-113] [--look frontlit|backlit]
        [--frames 40] [--dim-highlights] [--work DIR]
    .venv/bin/python benchmarks/track_chamber_seeds.py --look own --seeds 7,101,102,106,108
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import track_chamber as tc  # noqa: E402
from _results import write_result  # noqa: E402

#: The chamber bars of the tracking issue: (score key, bound, "min" or "max").
BARS = (("recall", 0.97, "min"), ("precision", 0.98, "min"), ("rms_px", 0.3, "max"),
        ("id_switches_per_100", 0.5, "max"))


def parse_seeds(text: str) -> list:
    """``"101-105,7"`` -> [101, 102, 103, 104, 105, 7]; a clear error for anything else."""
    seeds = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-"))
                if hi < lo:
                    raise ValueError
                seeds += list(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise SystemExit(f"--seeds {text!r}: expected numbers and ranges like 101-113,7") from None
    return seeds


def run_for(work: Path, seed: int, n_frames: int) -> Path:
    """The simulated run of ``tc.POV_RUN``'s scene with simulator seed ``seed`` (cached in ``work``)."""
    saved = tc.POV_RUN["seed"]
    tc.POV_RUN["seed"] = seed
    try:
        return tc.simulate_run(work, n_frames)
    finally:
        tc.POV_RUN["seed"] = saved


def clip_for(work: Path, seed: int, look: str, n_frames: int) -> Path:
    """The clip of simulator seed ``seed`` in ``look`` (rendered once, then cached).

    ``look`` "frontlit" or "backlit": a POV-Ray clip ``povray-<look>-s<seed>``; "own": the
    own render (``track_chamber.render_own_run``, orthographic) ``own-s<seed>``.
    """
    if look == "own":
        out = work / f"{tc.OWN_RUN_PREFIX}{seed}"
        truth = out / "truth.json"
        if truth.exists() and json.loads(truth.read_text())["frame_count"] >= n_frames:
            return out
        return tc.render_own_run(work, run_for(work, seed, n_frames), n_frames, seed)
    from data_samples.povray_chamber import render_povray_chamber

    out = work / f"povray-{look}-s{seed}"
    truth = out / "truth.json"
    if truth.exists() and json.loads(truth.read_text())["frame_count"] >= n_frames:
        return out
    run = run_for(work, seed, n_frames)
    t0 = time.time()
    render_povray_chamber(out, run, n_frames=n_frames, seed=seed, force=True, progress=False, look=look)
    print(f"rendered {out.name}: {n_frames} frames in {time.time() - t0:.0f} s (wall)", flush=True)
    return out


def score_clip(clip: Path, n_frames: int, dim_highlights: bool) -> dict:
    """Track the first ``n_frames`` of ``clip`` once; its scores and frames per CPU second."""
    from tracking.track import track

    truth = pd.read_csv(clip / "truth_tracks.csv")
    truth = truth[truth.frame < n_frames]
    c0 = time.process_time()
    df = track(tc._video(clip), mode="chamber", max_frames=n_frames, progress=False, dim_highlights=dim_highlights)
    cpu = time.process_time() - c0
    s = tc.score(df, truth)
    return {"recall": s["recall"], "precision": s["precision"], "rms_px": s["rms_px"],
            "id_switches_per_100": s["id_switches_per_100"], "frames_per_s_cpu": n_frames / cpu}


def meets(row: dict) -> dict:
    """Per bar of :data:`BARS`: whether ``row`` meets it."""
    return {k: (row[k] >= v if kind == "min" else row[k] < v) for k, v, kind in BARS}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="101-113", help="simulator seeds, e.g. 101-113,7 (default 101-113)")
    ap.add_argument("--look", choices=("frontlit", "backlit", "own"), default="frontlit",
                    help="POV-Ray front-lit or backlit, or the own render (ballmill render chamber)")
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--dim-highlights", action="store_true", help="track with dim_highlights=True")
    ap.add_argument("--work", type=Path, default=Path(os.environ.get("BALLMILL_BENCH_WORK", "/tmp/ballmill_bench")))
    args = ap.parse_args(argv)
    if args.frames < 2:
        raise SystemExit(f"--frames {args.frames}: need at least 2")
    from data_samples.povray_drop import povray_available

    if args.look != "own" and not povray_available():
        raise SystemExit("povray is not on PATH: the clips cannot be rendered (apt-get install povray)")
    args.work.mkdir(parents=True, exist_ok=True)
    rows = []
    for k, seed in enumerate(parse_seeds(args.seeds)):
        clip = clip_for(args.work, seed, args.look, args.frames)
        if k == 0:
            score_clip(clip, 3, args.dim_highlights)  # compiles (or loads) the kernels outside the timing
        row = {"seed": seed, **score_clip(clip, args.frames, args.dim_highlights)}
        rows.append(row)
        print(f"seed {seed}: " + " ".join(f"{k} {row[k]:.4f}" for k, _, _ in BARS)
              + f" frames/CPU s {row['frames_per_s_cpu']:.1f}", flush=True)
    table = pd.DataFrame(rows)
    kind = "own-render" if args.look == "own" else f"POV-Ray {args.look}"
    print(f"\n{kind} clips, {args.frames} frames, dim_highlights={args.dim_highlights}")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    ok = pd.DataFrame([meets(r) for r in rows])
    print("seeds meeting each bar: " + ", ".join(f"{k} {int(ok[k].sum())}/{len(ok)}" for k, _, _ in BARS)
          + f"; all four {int(ok.all(axis=1).sum())}/{len(ok)}")
    print("median: " + ", ".join(f"{k} {np.median(table[k]):.4f}" for k, _, _ in BARS))
    write_result(f"track_chamber_seeds_{args.look}" + ("_dim" if args.dim_highlights else ""),
                 {"look": args.look, "frames": args.frames, "dim_highlights": args.dim_highlights,
                  "povray_run": tc.POV_RUN, "rows": rows})


if __name__ == "__main__":
    main()
