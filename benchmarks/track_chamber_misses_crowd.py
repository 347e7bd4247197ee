"""Missed balls of chamber tracking in any look, sorted by cause, crowd and place.

Run: .venv/bin/python benchmarks/track_chamber_misses_crowd.py CLIP [CLIP ...] [--csv OUT]

A CLIP is a rendered chamber clip (a folder with ``truth.json`` and ``truth_tracks.csv``).
Each clip is tracked (``track(mode="chamber")``) and matched to the truth as
``track_chamber.score`` does (optimal assignment per frame, a match within half a radius).
A miss is a true ball at least 60 % visible that no detection was matched to.  Each
miss gets one cause, the first that fits:

``taken``
    A detection lies within half a radius of the ball, but the assignment gave it to
    another true ball that is nearer to it (one detection for two nearly coincident
    balls, most often the other one mostly hidden behind this one).
``between``
    The nearest detection is within one radius of the ball and within one radius of a
    neighbour's centre too: one fit sits between two balls.
``off``
    The nearest detection is within one radius, and near no neighbour.
``none``
    No detection within one radius.

Each miss also gets a place: ``blade`` (a blade's or the hub's outline within a radius
and a pixel of the centre, from the clip's rotor geometry), ``edge`` (within a radius
and two pixels of the drum's rim as the tracker found it) or
``open``; and a crowd: how many other balls (of any visibility) have their centres
within one radius of the ball's (0 ``single``, 1 ``pair``, 2 or more ``cluster``).

Prints, per clip and for all, the misses by cause and by cause x crowd x place, and per
cause the distance to the nearest neighbour [radii] (quartiles) and the median
visible fractions of the ball and of that neighbour.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from track_chamber import _video, clip_parser, clip_truth, match_frame  # noqa: E402  (the score's matching, one definition)

CAUSES = ("taken", "between", "off", "none")


def blade_distance_px(truth_info: dict, frame: int, x_px: float, y_px: float) -> float:
    """Distance [px] from an image point to the nearest blade (a rectangle in the image) or the hub."""
    g = truth_info["geometry"]
    cam = truth_info["camera"]
    s = float(truth_info["px_per_m"])
    cx, cy = cam["centre_px"]
    t = truth_info["t0_s"] + frame / truth_info["fps"]
    if g.get("ramp_s", 0.0):
        raise ValueError("blade_distance_px: clips with a rotor ramp are not handled")
    theta = 2 * math.pi * g["rpm"] / 60 * t
    y = (x_px - cx) / s  # image right = +y, image up = +z
    z = (cy - y_px) / s
    best = math.hypot(y, z) - g["hub_radius_m"]
    half = 0.5 * g["blade_thickness_m"]
    for a0 in g["blade_angle0_rad"]:
        a = a0 + theta
        along = y * math.cos(a) + z * math.sin(a)
        across = -y * math.sin(a) + z * math.cos(a)
        d_along = max(0.0, along - g["tip_radius_m"], -along)
        d_across = max(0.0, abs(across) - half)
        best = min(best, math.hypot(d_along, d_across))
    return best * s


def classify(df: pd.DataFrame, truth: pd.DataFrame, truth_info: dict, min_visible: float = 0.6) -> pd.DataFrame:
    """One row per missed ball: frame, ball, visible, cause, crowd, place, nn_r, nn_visible.

    The drum's rim is the tracker's (``df.attrs["drum_px"]``, X, Y, R in px), if it has one.
    """
    drum = df.attrs.get("drum_px")
    r = float(truth["r_px"].median())
    rows = []
    for f, tg in truth.groupby("frame"):
        dg = df[df["frame"] == f]
        tx = tg["x_px"].to_numpy()
        ty = tg["y_px"].to_numpy()
        vis = tg["visible_fraction"].to_numpy()
        dx = dg["x_px"].to_numpy()
        dy = dg["y_px"].to_numpy()
        d = np.hypot(tx[:, None] - dx[None, :], ty[:, None] - dy[None, :])
        owner = -np.ones(len(dg), int)
        matched = np.zeros(len(tg), bool)
        if len(dg):
            _, ri, ci = match_frame(np.column_stack([tx, ty]), np.column_stack([dx, dy]), r)
            matched[ri] = True
            owner[ci] = ri
        dt = np.hypot(tx[:, None] - tx[None, :], ty[:, None] - ty[None, :])
        np.fill_diagonal(dt, np.inf)
        for b in np.nonzero((vis >= min_visible) & ~matched)[0]:
            nb = int(np.argmin(dt[b])) if len(tg) > 1 else b
            j = int(np.argmin(d[b])) if len(dg) else -1
            dj = d[b, j] if j >= 0 else np.inf
            if dj < 0.5 * r and owner[j] >= 0:
                cause = "taken"
            elif dj < r:
                near = (dt[b] < 2.2 * r) & (np.hypot(tx - dx[j], ty - dy[j]) < r)
                cause = "between" if near.any() else "off"
            else:
                cause = "none"
            n_deep = int((dt[b] < r).sum())
            crowd = ("single", "pair")[n_deep] if n_deep < 2 else "cluster"
            if blade_distance_px(truth_info, int(f), tx[b], ty[b]) < r + 1.0:
                place = "blade"
            elif drum is not None and drum[2] - math.hypot(tx[b] - drum[0], ty[b] - drum[1]) < r + 2.0:
                place = "edge"
            else:
                place = "open"
            rows.append({"frame": int(f), "ball": int(tg["particle"].iloc[b]), "visible": float(vis[b]),
                         "cause": cause, "crowd": crowd, "place": place, "nn_r": float(dt[b, nb] / r),
                         "nn_visible": float(vis[nb]),
                         "det_to_other_r": float(d[owner[j], j] / r) if cause == "taken" else np.nan})
    return pd.DataFrame(rows, columns=["frame", "ball", "visible", "cause", "crowd", "place", "nn_r",
                                       "nn_visible", "det_to_other_r"])


def report(name: str, m: pd.DataFrame) -> None:
    counts = m["cause"].value_counts()
    print(f"{name}: {len(m)} misses: " + ", ".join(f"{c} {int(counts.get(c, 0))}" for c in CAUSES))
    if not len(m):
        return
    tab = m.groupby(["cause", "crowd", "place"]).size()
    print("  by cause, crowd, place: " + ", ".join(f"{c}/{w}/{p} {n}" for (c, w, p), n in tab.items()))
    for c in CAUSES:
        q = m[m["cause"] == c]
        if len(q):
            qs = np.round(q["nn_r"].quantile([0.25, 0.5, 0.75]).to_numpy(), 2)
            extra = f", detection to the other ball median {q['det_to_other_r'].median():.3f} r" if c == "taken" else ""
            print(f"  {c}: nearest neighbour at {qs[0]} / {qs[1]} / {qs[2]} r (quartiles), visible "
                  f"{q['visible'].median():.2f}, neighbour visible {q['nn_visible'].median():.2f} (medians){extra}")


def main(argv=None):
    ap = clip_parser(__doc__)
    ap.add_argument("--csv", type=Path, default=None, help="write every miss, one row each")
    args = ap.parse_args(argv)
    from tracking.track import track

    allm = []
    for clip in args.clips:
        info = json.loads((clip / "truth.json").read_text())
        truth = clip_truth(clip, args.frames)
        df = track(_video(clip), mode="chamber", progress=False, max_frames=args.frames)
        m = classify(df, truth, info)
        m.insert(0, "clip", clip.name)
        report(clip.name, m)
        allm.append(m)
    m = pd.concat(allm, ignore_index=True)
    if len(args.clips) > 1:
        report("all", m)
    if args.csv is not None:
        m.to_csv(args.csv, index=False)


if __name__ == "__main__":
    main()
