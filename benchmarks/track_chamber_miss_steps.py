"""Backlit chamber clips: every missed ball told by the step that lost it, and what the duplicate
merge and the tracks' refused fits had near the truth.

Run: .venv/bin/python benchmarks/track_chamber_miss_steps.py CLIP [CLIP ...] [--frames N]

Each CLIP (a rendered chamber clip: ``truth.json``, ``truth_tracks.csv``) is tracked once with the
fast path's steps recorded (:func:`track_chamber_undetected.record_steps`).  Then, with the truth
read only here:

Misses
    Every miss of :func:`track_chamber_misses_crowd.classify` (a ball at least 60 % visible that
    no detection was matched to) gets the step that lost it.  ``none`` / ``between`` / ``off``
    misses get :func:`track_chamber_undetected.cause` (``no_start_on_X``, ``converged_away``,
    ``refused``, ``merged``, ``pairs``, ``clusters``).  A ``taken`` miss (the one detection near
    the ball went to a nearer, mostly hidden ball ``B``) gets :func:`taken_step`:
    ``coincident`` (the two centres within a tenth of a radius: one disc as far as any fit
    tells), ``no_fit_on_ball`` (no single fit of the frame ended on it), ``refused`` (a fit ended
    on it and did not pass), ``merged`` (it passed, the duplicate merge kept another) or
    ``after_merge`` (it passed the merge; the pair step, the cluster step or the linker lost it).
Merge
    Each fit the duplicate merge dropped (:func:`merge_drops`): on the same true ball as the fit
    that dropped it (a duplicate), or within half a pixel of another ball at least 60 % visible
    (``other_visible``) or less (``other_hidden``), or near no ball centre (``poor``).
Refused track fits
    The tracks' fits that converged but failed the single-ball tests, by the test that failed
    (band pixels, gain, share of the spread, rms limit) and by where they ended: within 0.3 px of
    a missed visible ball (``good``: taking it would add a match), further but within half a
    radius of one (``rough``), on a visible ball matched otherwise (``detected``), on a ball less
    than 60 % visible (``hidden``), or on none (``none``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import collections
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

#: Two true centres closer than this [radii] are one disc to a single fit.
COINCIDENT = 0.1
#: A fit ends on a ball within this share of its distance to the other ball of a pair (at most 1 px).
ON_BALL = 0.3


def _dist(xy, p):
    xy = np.asarray(xy, float).reshape(-1, 2)
    return np.hypot(xy[:, 0] - p[0], xy[:, 1] - p[1])


def taken_step(entry: dict, a: np.ndarray, b: np.ndarray, r: float, passed=None) -> str:
    """The step that lost ball ``a`` whose one detection went to the hidden ball ``b``.

    ``entry``: one frame of :func:`track_chamber_undetected.record_steps` (``fits`` as
    ``(starts_xy, out, from_tracks)``, ``merge`` as ``(xy, kept)``); ``passed(out)``: which rows
    of a batch passed the single-ball tests (default: every fit that reached the merge passed).
    """
    sep = float(np.hypot(*(np.asarray(a, float) - np.asarray(b, float))))
    if sep < COINCIDENT * r:
        return "coincident"
    tol = min(ON_BALL * sep, 1.0)
    mxy, kept = entry["merge"] if entry["merge"] is not None else (np.zeros((0, 2)), np.zeros(0, int))
    dm = _dist(mxy, a) < tol
    if dm.any():
        keep = np.zeros(len(mxy), bool)
        keep[np.asarray(kept, int)] = True
        return "after_merge" if keep[dm].any() else "merged"
    for _, out, _ in entry["fits"]:
        if len(out) and (_dist(out[:, :2], a) < tol).any():
            return "refused"
    return "no_fit_on_ball"


def merge_drops(xy: np.ndarray, kept: np.ndarray, txy: np.ndarray, vis: np.ndarray, min_visible: float = 0.6):
    """What each fit the duplicate merge dropped was on, against the truth of its frame.

    Parameters
    ----------
    xy : ndarray, shape (n, 2)
        Centres [px] of the fits given to the merge; ``kept`` the indices it kept.
    txy, vis : ndarray, shapes (m, 2) and (m,)
        True centres [px] and visible fractions of the frame's balls.

    Returns
    -------
    list of (str, float)
        Per dropped fit: ``same`` (its nearest true ball is that of the nearest kept fit),
        ``other_visible`` / ``other_hidden`` (within 0.5 px of another ball, at least / less
        than ``min_visible`` visible) or ``poor``; and its distance to that kept fit [px].
    """
    xy = np.asarray(xy, float).reshape(-1, 2)
    keep = np.zeros(len(xy), bool)
    keep[np.asarray(kept, int)] = True
    res = []
    if not keep.any() or len(txy) == 0:
        return res
    kxy = xy[keep]
    for j in np.nonzero(~keep)[0]:
        dk = _dist(kxy, xy[j])
        k = int(np.argmin(dk))
        tj = int(np.argmin(_dist(txy, xy[j])))
        tk = int(np.argmin(_dist(txy, kxy[k])))
        if tj == tk:
            kind = "same"
        elif _dist(txy[tj:tj + 1], xy[j])[0] < 0.5:
            kind = "other_visible" if vis[tj] >= min_visible else "other_hidden"
        else:
            kind = "poor"
        res.append((kind, float(dk[k])))
    return res


def refused_kind(end: np.ndarray, txy: np.ndarray, vis: np.ndarray, missed: np.ndarray, r: float,
                 min_visible: float = 0.6) -> str:
    """Where a refused fit ended: ``good``, ``rough``, ``detected``, ``hidden`` or ``none`` (module doc)."""
    d = _dist(txy, end)
    k = int(np.argmin(d))
    if d[k] >= 0.5 * r:
        return "none"
    if vis[k] < min_visible:
        return "hidden"
    if not missed[k]:
        return "detected"
    return "good" if d[k] < 0.3 else "rough"


def main(argv=None):
    from track_chamber import clip_parser, clip_truth
    import track_chamber as tc
    import track_chamber_misses_crowd as mc
    from track_chamber_undetected import cause, record_steps

    import tracking.chamber as ch
    from tracking.chamber_fit import COL, OK
    from tracking.track import track

    ap = clip_parser(__doc__)
    args = ap.parse_args(argv)
    for clip in args.clips:
        info = json.loads((clip / "truth.json").read_text())
        truth = clip_truth(clip, args.frames)
        r = float(truth["r_px"].median())
        limits = {}
        step0 = ch.ChamberTracker._step_fast

        def step(self, frame, frame8, i, _lim=limits):
            out = step0(self, frame, frame8, i)
            _lim[i] = (self._rms_spread, self._band_pix, self.fast_rms_lim)
            return out

        ch.ChamberTracker._step_fast = step
        try:
            df, rec = record_steps(lambda: track(tc._video(clip), mode="chamber", max_frames=args.frames,
                                                 progress=False))
        finally:
            ch.ChamberTracker._step_fast = step0
        m = mc.classify(df, truth, info)
        steps = collections.Counter()
        missed = collections.defaultdict(set)
        for q in m.itertuples():
            missed[q.frame].add(q.ball)
            tg = truth[truth["frame"] == q.frame]
            txy = tg[["x_px", "y_px"]].to_numpy()
            ia = int(np.nonzero(tg["particle"].to_numpy() == q.ball)[0][0])
            if q.cause == "taken":
                d = _dist(txy, txy[ia])
                d[ia] = np.inf
                s = taken_step(rec[q.frame], txy[ia], txy[int(np.argmin(d))], r)
            else:
                s = cause(rec[q.frame], txy[ia], r) or "detected_near"
            steps[(q.cause, s)] += 1
        drops = collections.Counter()
        refused = collections.Counter()
        for f, e in rec.items():
            tg = truth[truth["frame"] == f]
            txy = tg[["x_px", "y_px"]].to_numpy()
            vis = tg["visible_fraction"].to_numpy()
            if e["merge"] is not None:
                for kind, _ in merge_drops(e["merge"][0], e["merge"][1], txy, vis):
                    drops[kind] += 1
            if f == min(rec) or f not in limits or not e["fits"] or not e["fits"][0][2]:
                continue
            spread_k, band, lim = limits[f]
            out = e["fits"][0][1]
            miss = np.isin(tg["particle"].to_numpy(), list(missed[f]))
            tests = {"pixels": out[:, COL["n_pix"]] + out[:, COL["n_front"]] > ch._MIN_PIX_FRAC * band,
                     "gain": (out[:, COL["gain"]] > ch._GAIN_RANGE[0]) & (out[:, COL["gain"]] < ch._GAIN_RANGE[1]),
                     "spread": out[:, COL["rms"]] < spread_k * out[:, COL["spread"]],
                     "rms": out[:, COL["rms"]] < lim}
            for j in np.nonzero(out[:, COL["status"]] == OK)[0]:
                failed = "+".join(k for k, t in tests.items() if not t[j])
                if failed:
                    refused[(failed, refused_kind(out[j, :2], txy, vis, miss, r))] += 1
        print(f"{clip.name}: {len(m)} misses")
        by_step = collections.Counter()
        for (c, s), n in steps.items():
            by_step[s] += n
        print("  by step: " + ", ".join(f"{s} {n}" for s, n in by_step.most_common()))
        print("  by cause/step: " + ", ".join(f"{c}/{s} {n}" for (c, s), n in sorted(steps.items())))
        print("  merge drops: " + ", ".join(f"{k} {n}" for k, n in drops.most_common()))
        kinds = ("good", "rough", "detected", "hidden", "none")
        print("  refused track fits (converged), by failed tests: " + "; ".join(
            f"{t}: " + " ".join(f"{k} {refused[(t, k)]}" for k in kinds)
            for t in sorted({t for t, _ in refused})), flush=True)


if __name__ == "__main__":
    main()
