"""Identity switches of chamber tracking, sorted by cause.

Run: .venv/bin/python benchmarks/track_chamber_switches.py CLIP [CLIP ...] [--frames N]

A CLIP is a rendered chamber clip (a folder with ``truth.json`` and ``truth_tracks.csv``).
Each clip is tracked (``track(mode="chamber")``) and matched to the truth as
``track_chamber.score`` does (one detection per true ball within half a radius, optimal
assignment per frame); a switch is a change of the matched track id along a true ball's
life between two frames where the ball is at least 60 % visible.  Each switch, from track
``A`` to track ``B`` between frames ``fa`` and ``fb``, gets one cause, the first that fits:

``break``
    ``A`` ends before ``fb`` and ``B`` starts after ``fa``: the ball's track was lost and a
    new one began on it.
``overlap_kept``
    Another ball's centre lies within ``overlap_r`` radii of the ball's in the image at ``fa``
    or ``fb`` (one ball in front of the other: one silhouette for two balls), and ``A`` still
    has a row within half a radius of the ball at ``fb``: both tracks sit on the silhouette and
    the matching to the truth took the other one.
``overlap_taken``
    As above, but ``A`` has no row on the ball at ``fb``: the other ball's track took the
    detection and ``A`` lost it.
``pass_behind``
    No such neighbour, and the ball is less than 60 % visible in a frame between ``fa`` and
    ``fb`` (it went behind another ball or a blade and came back under another id).
``other``
    Everything else.

Prints one line per clip with the counts and the switches per 100 track-frames.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from track_chamber import _video, clip_parser, clip_truth, match_frame  # noqa: E402  (the score's matching, one definition)

CAUSES = ("break", "overlap_kept", "overlap_taken", "pass_behind", "other")


def matches(df: pd.DataFrame, truth: pd.DataFrame) -> pd.DataFrame:
    """Per frame, the true ball each detection is matched to (as ``track_chamber.score``).

    Returns a DataFrame with columns ``frame, true, found, visible`` (one row per matched pair).
    """
    r = float(truth["r_px"].median())
    rows = []
    for f, tg in truth.groupby("frame"):
        dg = df[df["frame"] == f]
        if len(dg) == 0:
            continue
        _, ri, ci = match_frame(tg[["x_px", "y_px"]].to_numpy(), dg[["x_px", "y_px"]].to_numpy(), r)
        rows.extend(zip([f] * len(ri), tg["particle"].to_numpy()[ri], dg["particle"].to_numpy()[ci],
                        tg["visible_fraction"].to_numpy()[ri]))
    return pd.DataFrame(rows, columns=["frame", "true", "found", "visible"])


def classify(df: pd.DataFrame, truth: pd.DataFrame, min_visible: float = 0.6, overlap_r: float = 0.5):
    """Every identity switch of ``df`` against ``truth`` with its cause (see the module notes).

    Returns
    -------
    DataFrame
        One row per switch: ``true, fa, fb, A, B, cause, near_r`` (the nearest other ball's
        distance in the image [radii], smaller of ``fa`` and ``fb``).
    int
        Track-frames counted (matched rows of balls at least ``min_visible`` visible).
    """
    r = float(truth["r_px"].median())
    m = matches(df, truth)
    seen = m[m["visible"] >= min_visible].sort_values(["true", "frame"])
    span = df.groupby("particle")["frame"].agg(["min", "max"])
    xy = {(f, p): (x, y) for f, p, x, y in zip(truth["frame"], truth["particle"], truth["x_px"], truth["y_px"])}
    vis = {(f, p): v for f, p, v in zip(truth["frame"], truth["particle"], truth["visible_fraction"])}
    rows_of = {(f, p): (x, y) for f, p, x, y in zip(df["frame"], df["particle"], df["x_px"], df["y_px"])}
    by_frame = {f: g[["x_px", "y_px"]].to_numpy() for f, g in truth.groupby("frame")}
    out = []
    for tb, g in seen.groupby("true"):
        fr, fo = g["frame"].to_numpy(), g["found"].to_numpy()
        for k in np.nonzero(fo[1:] != fo[:-1])[0].tolist():
            fa, fb, a, b = int(fr[k]), int(fr[k + 1]), fo[k], fo[k + 1]
            near = np.inf
            for f in (fa, fb):
                me = np.array(xy[(f, tb)])
                d = np.hypot(*(by_frame[f] - me).T) / r
                d = d[d > 0]  # not the ball itself
                if len(d):
                    near = min(near, float(d.min()))
            a_row = rows_of.get((fb, a))
            a_kept = a_row is not None and np.hypot(a_row[0] - xy[(fb, tb)][0], a_row[1] - xy[(fb, tb)][1]) < 0.5 * r
            dip = any(vis.get((f, tb), 1.0) < min_visible for f in range(fa + 1, fb))
            if span.loc[a, "max"] < fb and span.loc[b, "min"] > fa:
                cause = "break"
            elif near <= overlap_r:
                cause = "overlap_kept" if a_kept else "overlap_taken"
            elif dip:
                cause = "pass_behind"
            else:
                cause = "other"
            out.append((tb, fa, fb, a, b, cause, near))
    return pd.DataFrame(out, columns=["true", "fa", "fb", "A", "B", "cause", "near_r"]), len(seen)


def main(argv=None):
    from tracking.track import track

    ap = clip_parser(__doc__)
    args = ap.parse_args(argv)
    for clip in args.clips:
        video = _video(clip)
        df = track(video, mode="chamber", max_frames=args.frames, progress=False)
        sw, n = classify(df, clip_truth(clip, args.frames))
        counts = {c: int((sw["cause"] == c).sum()) for c in CAUSES}
        print(f"{clip.name}: {len(sw)} switches in {n} track-frames ({100.0 * len(sw) / max(n, 1):.3f} per 100): "
              + ", ".join(f"{c} {v}" for c, v in counts.items()), flush=True)


if __name__ == "__main__":
    main()
