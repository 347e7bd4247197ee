"""Chamber linking run again on a clip's recorded detections: what the linker's settings change.

Run: .venv/bin/python benchmarks/track_chamber_relink.py CLIP [CLIP ...] [--frames N] [--work DIR]
     [--fresh] [--set KEY=VALUE ...]

A CLIP is a rendered chamber clip (a folder with ``truth.json`` and ``truth_tracks.csv``).
Each clip is tracked once (``track(mode="chamber")``) with the linker's inputs recorded
frame by frame (``track_chamber_losses.record_linker``) and the linker's settings at its
first step; the record is kept in ``--work`` (a pickle per clip and frame count; ``--fresh``
tracks again, as is needed after a change of the detection code).  Then the linker is run
again on the recorded detections, with the same settings and the tracker's own ending
(``ChamberTracker.tracks``: short tracks dropped, gaps filled): with no ``--set`` this gives
the tracker's tables exactly (the line says ``identical``), and each ``--set KEY=VALUE``
(a :class:`tracking.link.Linker` attribute; a value ending in ``r`` is in ball radii, e.g.
``gate_px=0.5r``) is scored as a variant, taking seconds instead of a tracking run.  In the
tracker the detections depend on the tracks (fits start from their predictions); here they
are held fixed, so a variant's figures are those of its linking and must be confirmed by
tracking.

Each identity switch of ``track_chamber_switches.classify`` (ball ``X`` from track ``A`` to
``B`` between frames ``fa`` and ``fb``) is also told by what the linker had: ``linked`` when
some detection lay within half a radius of ``X`` in every frame from ``fa`` to ``fb`` (the
linker had the ball's detection throughout and it ended on another track), ``undetected``
when ``X`` had none in some frame of that span (a silhouette of two overlapping balls gave
one detection, or none: the detection stage's part).

Prints per clip and variant: recall / precision / rms px / id switches per 100, and the
switches as ``linked + undetected``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pickle
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

#: The linker's settings a record keeps (its constructor's arguments and the two the
#: chamber tracker sets on its first frame).
SETTINGS = ("gate_px", "gate_speed", "max_gap", "gate_new_px", "pass_px", "max_gap_long",
            "young_max_gap", "fit_points")


def linker_settings(lk) -> dict:
    """The settings of a :class:`tracking.link.Linker` that :func:`relink` needs to build it again."""
    out = {k: getattr(lk, k) for k in SETTINGS}
    out["accel"] = lk._fixed_accel
    return out


def record(run) -> dict:
    """Call ``run()`` (which links with one :class:`tracking.link.Linker`) and record its inputs.

    Returns a dict with ``table`` (what ``run`` returned), ``log`` (per frame, as
    ``track_chamber_losses.record_linker``) and ``settings`` (:func:`linker_settings`
    at the first step).
    """
    import tracking.link as link
    from track_chamber_losses import record_linker

    settings = {}

    def wrapped():
        inner = link.Linker.step

        def step(self, frame, det, motion=None):
            if not settings:
                settings.update(linker_settings(self))
            return inner(self, frame, det, motion)

        link.Linker.step = step
        try:
            return run()
        finally:
            link.Linker.step = inner

    table, log = record_linker(wrapped)
    return {"table": table, "log": log, "settings": settings}


def relink(rec: dict, fps: float = 1.0, height_px: int = 1, min_length: int = 5, **changes) -> pd.DataFrame:
    """The tracks table of the linker run again on ``rec``'s detections, with ``changes`` to its settings.

    Parameters
    ----------
    rec : dict
        A :func:`record`.
    fps, height_px : float, int
        Passed to ``tracks_table`` (only ``t_s`` and the metric columns use them).
    min_length : int
        As ``track(min_length=)``.
    **changes
        Linker attributes to set [px, frames] before the first step.
    """
    from tracking.chamber import ChamberTracker
    from tracking.link import Linker
    from tracking.track import tracks_table

    s = dict(rec["settings"])
    s.update(changes)
    young, fit = s.pop("young_max_gap"), s.pop("fit_points")
    lk = Linker(**s, young_max_gap=young, fit_points=fit)
    frames = sorted(rec["log"])
    for f in frames:
        det = np.asarray(rec["log"][f]["det"], float)
        lk.step(f, det[:, :3] if len(det) else np.zeros((0, 3)))
    # the tracker's own ending: it reads only these attributes (its ball radius is the detections')
    radii = [np.asarray(e["det"], float)[:, 2] for e in rec["log"].values() if len(e["det"])]
    r_px = float(np.median(np.concatenate(radii))) if radii else 1.0
    end = SimpleNamespace(linker=lk, _last_frame=frames[-1] if frames else -1, fill_gaps=True, r=r_px)
    tracks = ChamberTracker.tracks(end, min_length=min_length)
    return tracks_table(tracks, fps, height_px, filled_column=True)


def undetected(switches: pd.DataFrame, truth: pd.DataFrame, log: dict) -> np.ndarray:
    """Per switch (rows of ``classify``), whether its ball lacked a detection in a frame from ``fa`` to ``fb``.

    A detection counts when it lies within half the median true radius of the ball.
    """
    r = float(truth["r_px"].median())
    xy = {(f, p): (x, y) for f, p, x, y in zip(truth["frame"], truth["particle"], truth["x_px"], truth["y_px"])}
    out = np.zeros(len(switches), bool)
    for k, s in enumerate(switches.itertuples()):
        for f in range(int(s.fa), int(s.fb) + 1):
            if (f, s.true) not in xy or f not in log:
                continue
            det = np.asarray(log[f]["det"], float)
            x, y = xy[(f, s.true)]
            if len(det) == 0 or np.hypot(det[:, 0] - x, det[:, 1] - y).min() >= 0.5 * r:
                out[k] = True
                break
    return out


def _value(text: str, r_px: float):
    if text.lower() == "none":
        return None
    if text.endswith("r"):
        return float(text[:-1]) * r_px
    v = float(text)
    return int(v) if v.is_integer() and "." not in text else v


def main(argv=None):
    from track_chamber import _video, clip_parser, clip_truth
    import track_chamber as tc
    import track_chamber_switches as sw

    from tracking.track import track

    ap = clip_parser(__doc__)
    ap.add_argument("--work", type=Path, default=Path(os.environ.get("BALLMILL_BENCH_WORK", "bench_work")) / "relink")
    ap.add_argument("--fresh", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a variant (several KEY=VALUE joined by commas); may be given more than once")
    args = ap.parse_args(argv)
    args.work.mkdir(parents=True, exist_ok=True)
    for clip in args.clips:
        key = args.work / f"{clip.resolve().as_posix().strip('/').replace('/', '_')}_{args.frames}.pkl"
        if key.exists() and not args.fresh:
            rec = pickle.loads(key.read_bytes())
        else:
            video = _video(clip)
            rec = record(lambda: track(video, mode="chamber", max_frames=args.frames, progress=False))
            key.write_bytes(pickle.dumps(rec))
        truth = clip_truth(clip, args.frames)
        r_px = float(truth["r_px"].median())
        base = rec["table"]
        fps = float((base["frame"] / base["t_s"]).median()) if (base["t_s"] > 0).any() else 1.0
        for spec in [""] + args.set:
            changes = {}
            for item in filter(None, spec.split(",")):
                k, v = item.split("=", 1)
                if k not in SETTINGS:
                    raise SystemExit(f"--set {item}: {k!r} is not one of {', '.join(SETTINGS)}")
                changes[k] = _value(v, r_px)
            df = relink(rec, fps=fps, **changes)
            s = tc.score(df, truth)
            switches, _ = sw.classify(df, truth)
            und = int(undetected(switches, truth, rec["log"]).sum())
            same = ""
            if not spec:
                a, b = base.drop(columns=["t_s"]), df.drop(columns=["t_s"])
                same = ", identical" if a.shape == b.shape and np.array_equal(a.to_numpy(float), b.to_numpy(float)) \
                    else ", NOT identical to the tracker's table"
            print(f"{clip.name} {spec or 'as tracked'}: {s['recall']:.4f} / {s['precision']:.4f} / "
                  f"{s['rms_px']:.3f} px / {s['id_switches_per_100']:.3f} per 100; switches "
                  f"{len(switches) - und} linked + {und} undetected{same}", flush=True)


if __name__ == "__main__":
    main()
