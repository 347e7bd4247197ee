"""Backlit chamber clips: which detection step loses a ball in the frames of an identity switch.

Run: .venv/bin/python benchmarks/track_chamber_undetected.py CLIP [CLIP ...] [--frames N] [--verbose]

Each CLIP (a rendered chamber clip: ``truth.json``, ``truth_tracks.csv``) is tracked once with
the fast path's steps recorded frame by frame: every batch of fits (starts and result rows),
the fits the duplicate merge took and kept, the detections before and after the pair fits and
after the cluster step.  For each identity switch (``track_chamber_switches.classify``: ball
``X`` from track ``A`` to ``B`` between frames ``fa`` and ``fb``) every frame of that span in
which ``X`` had no detection within half a radius is given one cause:

``no_start_on_X``
    no track's prediction lay within 0.6 r of ``X`` (the tracks were elsewhere);
``converged_away``
    a track's fit started on ``X`` but no fit of the frame ended within 0.5 r of it;
``refused``
    a fit ended on ``X`` but did not pass (the fits' tests: converged, gain, share of the
    spread, band pixels, rms limit);
``merged``
    a fit on ``X`` passed but the duplicate merge (0.5 r) kept another;
``pairs`` / ``clusters``
    the detection on ``X`` was there before the pair fits / the cluster step and not after.

Prints per clip the counts (and with ``--verbose`` one line per frame).  The truth is read only
here, after tracking.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import collections
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))


def record_steps(run):
    """Call ``run()`` with the fast path's steps recorded; returns ``(run's result, record)``.

    ``record[frame]`` is a dict: ``fits`` (list of ``(starts_xy, out, from_tracks)``), ``merge``
    (``(xy, kept indices)``), ``pairs`` (``(xy before, xy after)``), ``clusters`` (the same).
    """
    import tracking.chamber as ch
    import tracking.chamber_cluster as clu
    import tracking.chamber_silhouette as sil

    rec = collections.defaultdict(lambda: {"fits": [], "merge": None, "pairs": None, "clusters": None})
    cur = {"i": -1}
    saved = (ch.ChamberTracker._step_fast, ch.ChamberTracker._fit_fast, ch._merge_duplicates_idx,
             sil.split_pairs, clu.add_cluster_balls)
    step0, fit0, merge0, pairs0, clus0 = saved

    def step(self, frame, frame8, i):
        cur["i"] = i
        return step0(self, frame, frame8, i)

    def fit(self, frame, starts, others=None, cold=True, front=True):
        out = fit0(self, frame, starts, others=others, cold=cold, front=front)
        rec[cur["i"]]["fits"].append((np.array(starts[:, :2]), out.copy(), others is None))
        return out

    def merge(out, tol):
        keep = merge0(out, tol)
        rec[cur["i"]]["merge"] = (np.array(out[:, :2]), keep)
        return keep

    def pairs(frame, found, *a, **k):
        res = pairs0(frame, found, *a, **k)
        rec[cur["i"]]["pairs"] = (np.array(found[:, :2]), np.array(res[0][:, :2]))
        return res

    def clusters(frame, found, *a, **k):
        res = clus0(frame, found, *a, **k)
        rec[cur["i"]]["clusters"] = (np.array(found[:, :2]), np.array(res[0][:, :2]))
        return res

    ch.ChamberTracker._step_fast, ch.ChamberTracker._fit_fast, ch._merge_duplicates_idx = step, fit, merge
    sil.split_pairs, clu.add_cluster_balls = pairs, clusters
    try:
        return run(), rec
    finally:
        (ch.ChamberTracker._step_fast, ch.ChamberTracker._fit_fast, ch._merge_duplicates_idx,
         sil.split_pairs, clu.add_cluster_balls) = saved


def _near(xy, p, tol):
    xy = np.asarray(xy, float).reshape(-1, 2)
    return bool(len(xy)) and float(np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1]).min()) < tol


def cause(entry: dict, x: np.ndarray, r: float) -> str | None:
    """The step that lost ball ``x`` (image position [px]) in one frame's ``entry``; None if it was detected."""
    if entry["clusters"] is not None:
        final = entry["clusters"][1]
    elif entry["pairs"] is not None:
        final = entry["pairs"][1]
    else:
        final = entry["merge"][0][entry["merge"][1]] if entry["merge"] is not None else np.zeros((0, 2))
    if _near(final, x, 0.5 * r):
        return None
    tracks = [c for c in entry["fits"] if c[2]]
    if not tracks or not _near(tracks[0][0], x, 0.6 * r):
        return "no_start_on_X"
    ends = np.vstack([c[1][:, :2] for c in entry["fits"]])
    merged_xy = entry["merge"][0] if entry["merge"] is not None else np.zeros((0, 2))
    if not _near(merged_xy, x, 0.5 * r):
        return "refused" if _near(ends, x, 0.5 * r) else "converged_away"
    if not _near(merged_xy[entry["merge"][1]], x, 0.5 * r):
        return "merged"
    if entry["pairs"] is not None and not _near(entry["pairs"][1], x, 0.5 * r):
        return "pairs"
    return "clusters"


def main(argv=None):
    from track_chamber import clip_parser, clip_truth
    import track_chamber as tc
    import track_chamber_switches as sw

    from tracking.track import track

    ap = clip_parser(__doc__)
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args(argv)
    for clip in args.clips:
        df, rec = record_steps(lambda: track(tc._video(clip), mode="chamber", max_frames=args.frames,
                                             progress=False))
        truth = clip_truth(clip, args.frames)
        r = float(truth["r_px"].median())
        xy = {(f, p): np.array((x, y)) for f, p, x, y in
              zip(truth["frame"], truth["particle"], truth["x_px"], truth["y_px"])}
        switches, _ = sw.classify(df, truth)
        counts = collections.Counter()
        for s in switches.itertuples():
            for f in range(int(s.fa), int(s.fb) + 1):
                if (f, s.true) not in xy or f not in rec:
                    continue
                c = cause(rec[f], xy[(f, s.true)], r)
                if c is not None:
                    counts[c] += 1
                    if args.verbose:
                        print(f"  ball {s.true} frame {f}: {c}")
        sc = tc.score(df, truth)
        print(f"{clip.name}: {sc['recall']:.4f} / {sc['precision']:.4f} / {sc['rms_px']:.3f} px / "
              f"{sc['id_switches_per_100']:.3f} per 100; {len(switches)} switches; frames without the "
              f"ball's detection: " + ", ".join(f"{k} {v}" for k, v in counts.most_common()), flush=True)


if __name__ == "__main__":
    main()
