"""Drop-mode tracking on the renderer's default drop test under one change at a time.

``ballmill render drop`` as a user would first call it (640x800, 2000 fps, a 0.1 m drop of
a 2.5 mm ball, e_n 0.9, 0.5 s: two bounces), in both looks, and the same scene with one
option changed: 12 bits in 16-bit PNG, sensor noise 0.03 of full scale, shot noise,
camera roll, uneven light, a sideways launch with spin (the ball leaves the view), e_n 0.5,
an exposure of a whole frame period (motion blur of up to 3.5 px), mp4.  Per clip: tracks
(1 is right), frames tracked against frames with the ball at least 60 % in view, centre
error against the truth (rms and worst over the frames with the ball at least 60 % in view),
and frames per CPU second of the whole ``track`` call.

Clips are rendered once into ``--work`` as ``drop_<look>_<variant>`` (about a CPU minute each).

Run: .venv/bin/python benchmarks/track_drop_variants.py [--work DIR] [--only NAME ...]
Writes benchmarks/results/track_drop_variants.json.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from _results import write_result  # noqa: E402
from tracking.track import track  # noqa: E402

#: One change each to render_drop's defaults (seed 3).
VARIANTS = {
    "base": {},
    "b12": {"bit_depth": 12},
    "noisy": {"noise_sigma": 0.03},
    "shot": {"shot_noise_e": 2000.0},
    "roll": {"roll_deg": 3.0},
    "uneven": {"unevenness": 0.3},
    "oblique": {"vx_mps": 0.3, "omega0_radps": 50.0},
    "lowe": {"e_n": 0.5},
    "exp": {"exposure_s": 1 / 2000},
    "b10mp4": {"video_format": "mp4"},
}
LOOKS = ("backlit", "frontlit")
#: Frames count where the ball is at least this much in view.
MIN_VISIBLE = 0.6


def clip(work: Path, look: str, name: str) -> Path:
    """The rendered clip (cached)."""
    from data_samples.drop import render_drop

    out = work / f"drop_{look}_{name}"
    if not (out / "truth.json").exists():
        t0 = time.time()
        render_drop(out, force=True, seed=3, progress=False, look=look, **VARIANTS[name])
        print(f"rendered {out.name} in {time.time() - t0:.0f} s", flush=True)
    return out


def _video(path: Path) -> Path:
    return path / "frames" if (path / "frames").exists() else next(path.glob("*.mp4"))


def score(df: pd.DataFrame, truth: pd.DataFrame) -> dict:
    """Tracks, frames and centre error of ``df`` against the truth (see the module notes)."""
    seen = truth[truth["visible_fraction"] >= MIN_VISIBLE]
    m = df.merge(seen, on="frame", suffixes=("", "_t"))
    e = np.hypot(m["x_px"] - m["x_px_t"], m["y_px"] - m["y_px_t"]).to_numpy()
    return {"tracks": int(df["particle"].nunique()), "frames_in_view": int(len(seen)),
            "frames_tracked": int(len(m)), "rms_px": float(np.sqrt(np.mean(e**2))) if len(e) else None,
            "max_px": float(e.max()) if len(e) else None}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path,
                    default=Path(os.environ.get("BALLMILL_BENCH_WORK", "/tmp/ballmill_bench")))
    ap.add_argument("--only", nargs="*", choices=sorted(VARIANTS), help="variants to run (default: all)")
    args = ap.parse_args(argv)
    import cv2

    cv2.setNumThreads(1)
    args.work.mkdir(parents=True, exist_ok=True)
    rows = []
    for look in LOOKS:
        for name in args.only or VARIANTS:
            c = clip(args.work, look, name)
            truth = pd.read_csv(c / "truth_tracks.csv")
            t0 = time.process_time()
            df = track(str(_video(c)), mode="drop", progress=False)
            cpu = time.process_time() - t0
            row = {"look": look, "variant": name, **VARIANTS[name], **score(df, truth),
                   "frames_per_cpu_s": len(truth) / cpu}
            rows.append(row)
            print(f"{look:9s} {name:8s} tracks {row['tracks']} frames {row['frames_tracked']}/"
                  f"{row['frames_in_view']} rms {row['rms_px']:.4f} max {row['max_px']:.3f} px "
                  f"{row['frames_per_cpu_s']:.0f} frames/CPU s", flush=True)
    write_result("track_drop_variants", {"min_visible": MIN_VISIBLE, "rows": rows})


if __name__ == "__main__":
    main()
