"""Where the chamber tracker loses a ball it hands to an overlapping neighbour's track.

Run: .venv/bin/python benchmarks/track_chamber_losses.py CLIP [CLIP ...] [--frames N] [--each]

A CLIP is a rendered chamber clip (a folder with ``truth.json`` and ``truth_tracks.csv``).
Each clip is tracked (``track(mode="chamber")``) while the linker's inputs are recorded
frame by frame (the active tracks' predictions, gates and frames since their last
detection, the detections, which track took which).  Each ``overlap_taken`` switch of
``track_chamber_switches.classify`` (ball ``X``'s track ``A`` hands it to track ``B``
between frames ``fa`` and ``fb``) is told by its *loss frame*, the first frame after
``fa`` in which ``A`` has no row within half a radius of ``X``:

``row``
    what ``A`` has there: ``none`` (it took no detection: it coasts), ``other`` (a
    detection within half a radius of another ball), ``filled`` (a row the gap filling
    gave it off the ball) or ``off`` (a detection of no ball);
``det``
    whether ``X`` has a detection within half a radius there (``det``) or none
    (``nodet``);
``taker``
    who took that detection: ``A``, ``track`` (another track, ``B`` or any other),
    ``new`` (it began a track) or ``-`` (no detection);
``pred_r``
    how far ``A``'s prediction was from ``X`` [radii] (above about half a radius its
    velocity had already gone wrong: the last detections were pulled between the balls);
``taker_d_r``, ``a_d_r``
    the taker's and ``A``'s predictions' distances from the detection [radii] (the
    assignment gives it to the nearer unless one of them has nothing else).

Prints, per clip and over all clips, the counts by ``(row, det, taker)`` and the median
``pred_r`` of each; ``--each`` prints every switch.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))


def record_linker(run):
    """Call ``run()`` with every :meth:`tracking.link.Linker.step` recorded.

    Returns ``(result, log)``: ``log[frame]`` is a dict with ``pids`` (the active
    tracks' ids before the step), ``pred`` (m, 2) [px], ``gate`` (m,) [px], ``gaps``
    (m,) [frames], ``det`` (n, >= 2) [px] and ``took`` ({pid: detection index}).
    """
    import tracking.link as link

    log = {}
    orig = link.Linker.step

    def step(self, frame, det, motion=None):
        pids = [t.pid for t in self.active]
        det = np.asarray(det, dtype=float)
        if self.active and len(det):
            pred, speed, gaps, young = self.motion(frame) if motion is None else motion
            gate = self.gate_px + self.gate_speed * speed * gaps
            gate[young] = np.maximum(gate[young], self.gate_new_px * gaps[young])
        else:
            pred, gate, gaps = np.zeros((len(pids), 2)) + np.nan, np.zeros(len(pids)), np.zeros(len(pids), int)
        pairs = orig(self, frame, det, motion)
        log[frame] = {"pids": pids, "pred": np.array(pred, float), "gate": np.array(gate, float),
                      "gaps": np.array(gaps), "det": det.copy(), "took": {t.pid: j for t, j in pairs}}
        return pairs

    link.Linker.step = step
    try:
        return run(), log
    finally:
        link.Linker.step = orig


def particle_pids(df: pd.DataFrame, log: dict) -> dict:
    """The linker's track id of each table ``particle``, from its first detected row."""
    out = {}
    rows = df[~df["filled"]] if "filled" in df else df
    for p, g in rows.groupby("particle"):
        f, x, y = int(g["frame"].iloc[0]), float(g["x_px"].iloc[0]), float(g["y_px"].iloc[0])
        ent = log.get(f)
        if ent is None:
            continue
        for pid, j in ent["took"].items():
            if ent["det"][j, 0] == x and ent["det"][j, 1] == y:
                out[int(p)] = pid
                break
    return out


def loss_kind(switch, df: pd.DataFrame, truth: pd.DataFrame, log: dict, pid_of: dict) -> dict:
    """The loss frame of one switch (a row of ``classify``) and what happened in it (module notes)."""
    r = float(truth["r_px"].median())
    X, A = switch.true, int(switch.A)
    rows_a = df[df["particle"] == A].set_index("frame")
    f = int(switch.fb)
    for f in range(int(switch.fa) + 1, int(switch.fb) + 1):
        tx = truth[(truth["frame"] == f) & (truth["particle"] == X)]
        if len(tx) == 0:
            continue
        x, y = float(tx["x_px"].iloc[0]), float(tx["y_px"].iloc[0])
        if f not in rows_a.index or np.hypot(rows_a.at[f, "x_px"] - x, rows_a.at[f, "y_px"] - y) >= 0.5 * r:
            break
    g = truth[truth["frame"] == f]
    me = g[g["particle"] == X]
    x, y = float(me["x_px"].iloc[0]), float(me["y_px"].iloc[0])
    if f not in rows_a.index:
        row = "none"
    elif "filled" in rows_a and bool(rows_a.at[f, "filled"]):
        row = "filled"
    else:
        o = g[g["particle"] != X]
        d = np.hypot(o["x_px"] - rows_a.at[f, "x_px"], o["y_px"] - rows_a.at[f, "y_px"])
        row = "other" if len(d) and float(d.min()) < 0.5 * r else "off"
    ent = log[f]
    det = ent["det"]
    dx = np.hypot(det[:, 0] - x, det[:, 1] - y) if len(det) else np.zeros(0)
    j = int(np.argmin(dx)) if len(dx) else -1
    has = bool(len(dx)) and dx[j] < 0.5 * r
    pid_a = pid_of.get(A)
    ia = ent["pids"].index(pid_a) if pid_a in ent["pids"] else None
    pred_r = float(np.hypot(*(ent["pred"][ia] - (x, y)))) / r if ia is not None else np.nan
    taker, taker_d, a_d = "-", np.nan, np.nan
    if has:
        tk = [p for p, jj in ent["took"].items() if jj == j]
        if tk and tk[0] == pid_a:
            taker = "A"
        elif tk and tk[0] in ent["pids"]:
            taker = "track"
            taker_d = float(np.hypot(*(ent["pred"][ent["pids"].index(tk[0])] - det[j, :2]))) / r
        else:
            taker = "new"
        if ia is not None:
            a_d = float(np.hypot(*(ent["pred"][ia] - det[j, :2]))) / r
    return {"frame": f, "row": row, "det": "det" if has else "nodet", "taker": taker, "pred_r": pred_r,
            "taker_d_r": taker_d, "a_d_r": a_d}


def main(argv=None):
    from track_chamber import _video, clip_parser, clip_truth
    import track_chamber_switches as sw

    from tracking.track import track

    ap = clip_parser(__doc__)
    ap.add_argument("--each", action="store_true")
    args = ap.parse_args(argv)
    total, preds = Counter(), {}
    for clip in args.clips:
        video = _video(clip)
        df, log = record_linker(lambda: track(video, mode="chamber", max_frames=args.frames, progress=False))
        truth = clip_truth(clip, args.frames)
        switches, n = sw.classify(df, truth)
        pid_of = particle_pids(df, log)
        here = Counter()
        for s in switches[switches["cause"] == "overlap_taken"].itertuples():
            k = loss_kind(s, df, truth, log, pid_of)
            key = (k["row"], k["det"], k["taker"])
            here[key] += 1
            preds.setdefault(key, []).append(k["pred_r"])
            if args.each:
                print(f"  {clip.name} ball {s.true} fa {s.fa} fb {s.fb}: loss frame {k['frame']} {key} "
                      f"pred {k['pred_r']:.2f} r, taker {k['taker_d_r']:.2f} r, A {k['a_d_r']:.2f} r from the detection")
        total.update(here)
        print(f"{clip.name}: {sum(here.values())} overlap_taken of {len(switches)} switches in {n} track-frames: "
              + ", ".join(f"{'/'.join(k)} {v}" for k, v in here.most_common()), flush=True)
    print("all: " + ", ".join(f"{'/'.join(k)} {v} (pred median {np.nanmedian(preds[k]):.2f} r)"
                              for k, v in total.most_common()))


if __name__ == "__main__":
    main()
