"""Chamber-mode tracking: frames per second (decoding included), recall, precision, centre
error and identity switches against truth, side by side with trackpy (locate + link).

Run: .venv/bin/python benchmarks/track_chamber.py [--balls N] [--frames N] [--pov-frames N] [--work DIR]
Writes benchmarks/results/track_chamber.json and prints a table.  With ``--variants [NAME ...]``
only the own renders of the POV-Ray clips' simulated run are scored (``VARIANTS``: 12-bit, noise
0.03 of full scale, motion blur over a frame period, mp4, roll; ``--variant-run DIR`` renders
another run), into benchmarks/results/track_chamber_variants.json.

Clips: the own render (``ballmill render chamber`` has one look, shaded front-lit steel balls)
of synthetic lanes (balls that never overlap) as a PNG frame folder and as an mp4 file, and of
the simulated mill run below (``own-mill-run-s7``: orthographic, balls heaped at the rim); and footage the tracker was not built on: POV-Ray
renders (``data_samples.povray_chamber``, front-lit and backlit) of a simulated 150-ball mill
run at 5000 fps (``POV_RUN``), 40 frames each (rendering both takes about 5 CPU minutes the first
time; everything is cached in ``--work``).  The tracker's drum finder and start correlation, its
pixel share of overlapping balls, the highlight test against shadows, the learned ball table,
the front-lit highlight search of ``tracking.chamber_front``, the linker's passing-behind bridge
and the backlit clip's pair fits of overlapping silhouettes were mended or added after looking at
these clips' failures, so they are no longer unseen footage.  The own look of the same run through
a pinhole 0.6 m and 0.3 m in front of the wall (``PERSPECTIVE_M``; balls farther back look smaller,
down to 0.8 and 0.67 of the nearest) shows the tracker's balls of different radii.  Scores count balls at
least 60 % visible; a detection matches a true ball within half a radius (optimal
assignment per frame); an identity switch is a change of the matched track id along a
true ball's life (between frames where it is at least 60 % visible; ``_all`` counts every
matched frame).  One core: OpenCV and BLAS are held to one thread, trackpy runs with
``processes=1``; frames/s are given from the wall clock and from the process's CPU time
(the machine is shared, so the CPU figure is the steadier one).  Each tool's time is the
median of ``--repeats`` runs after a warm-up.

trackpy runs on the full clip with its documented settings for this kind of image:
``diameter`` the odd number just above the ball's diameter, ``separation`` a little under
a diameter (the balls touch), ``minmass`` from the histogram of the first frame's feature
masses (Otsu's split of log mass), ``tp.batch`` then ``tp.link`` with ``search_range`` the
largest displacement of a ball between frames in the truth and ``memory=3``; both
polarities (``invert``) are shown, since a front-lit ball is darker than the drum's far
wall but its lit side is brighter.
"""

from __future__ import annotations

import os

# one core: no BLAS or OpenCV worker threads (set before numpy and cv2 are imported)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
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


def render(work: Path, n_balls: int, n_frames: int, fps: float, seed: int, video_format: str = "png") -> Path:
    """The own render (``ballmill render chamber``'s one look, shaded front-lit steel), cached."""
    from data_samples.render import render_chamber
    from data_samples.synthetic import chamber_tracks

    out = work / f"chamber_{n_balls}_{n_frames}_{seed}" if video_format == "png" else \
        work / f"chamber_{n_balls}_{n_frames}_{seed}_{video_format}"
    if not (out / "truth.json").exists():
        tr = chamber_tracks(n_balls, n_frames, fps, seed=seed)
        render_chamber(out, tr, fps=fps, force=True, seed=seed, progress=False, video_format=video_format)
    return out


def match_frame(txy: np.ndarray, dxy: np.ndarray, r: float):
    """One frame's matching of detections to true balls, as :func:`score` counts it.

    Parameters
    ----------
    txy, dxy : ndarray, shape (n, 2) and (m, 2), m >= 1
        True and detected centres [px].
    r : float
        Ball radius [px]; a pair farther apart than ``r / 2`` is no match.

    Returns
    -------
    d : ndarray, shape (n, m)
        Distances [px].
    ri, ci : ndarray of int
        The matched pairs (true row, detection row) of the optimal assignment.
    """
    d = np.hypot(txy[:, None, 0] - dxy[None, :, 0], txy[:, None, 1] - dxy[None, :, 1])
    ri, ci = linear_sum_assignment(np.where(d < 0.5 * r, d, 1e6))
    ok = d[ri, ci] < 0.5 * r
    return d, ri[ok], ci[ok]


def score(df: pd.DataFrame, truth: pd.DataFrame, min_visible: float = 0.6) -> dict:
    """Recall, precision, centre error and identity switches of ``df`` against ``truth``.

    ``recall_seen_first`` (a diagnostic, not the issue's figure) is the recall when the
    balls at least ``min_visible`` visible take the detections first: in a backlit view
    a ball in front of another a few pixels behind it is one dark patch with one
    detection, which the plain assignment gives to whichever centre is nearer, often
    the hidden ball's (then the ball in front counts as missed).
    """
    r = float(truth["r_px"].median())
    tp = fn = fp = 0
    tp_first = 0
    errs, pairs = [], []
    for f, tg in truth.groupby("frame"):
        dg = df[df["frame"] == f]
        vis = tg["visible_fraction"].to_numpy()
        if len(dg) == 0:
            fn += int((vis >= min_visible).sum())
            continue
        d, ri, ci = match_frame(tg[["x_px", "y_px"]].to_numpy(), dg[["x_px", "y_px"]].to_numpy(), r)
        seen = vis[ri] >= min_visible
        tp += int(seen.sum())
        # the same, the balls seen enough taking the detections first (one radius costlier otherwise)
        rf, cf = linear_sum_assignment(np.where(d < 0.5 * r, d + np.where(vis >= min_visible, 0.0, r)[:, None], 1e6))
        tp_first += int((vis[rf] >= min_visible)[d[rf, cf] < 0.5 * r].sum())
        fn += int((vis >= min_visible).sum() - seen.sum())
        fp += len(dg) - len(ci)  # detections of no ball at all (partly hidden balls are not false)
        errs.extend(d[ri, ci][seen])
        pairs.extend(zip([f] * len(ri), tg["particle"].to_numpy()[ri], dg["particle"].to_numpy()[ci], seen))
    p = pd.DataFrame(pairs, columns=["frame", "true", "found", "seen"]).sort_values(["true", "frame"])

    def switches(q):
        if len(q) == 0:
            return 0
        return int(q.groupby("true")["found"].apply(lambda s: int((s.to_numpy()[1:] != s.to_numpy()[:-1]).sum())).sum())

    # the figure counts balls at least 60 % visible: a change of track id between two
    # frames in which the ball is that visible (a ball hidden behind another in between may
    # come back under a new id: that counts); "all" also counts the frames where a mostly
    # hidden ball happens to be matched to the detection of the ball in front of it
    vis = p[p["seen"]]
    e = np.asarray(errs)
    return {"recall": tp / max(tp + fn, 1), "recall_seen_first": tp_first / max(tp + fn, 1),
            "precision": tp / max(tp + fp, 1),
            "rms_px": float(np.sqrt(np.mean(e**2))) if len(e) else None,
            "median_px": float(np.median(e)) if len(e) else None,
            "id_switches_per_100": 100.0 * switches(vis) / max(len(vis), 1),
            "id_switches_all_per_100": 100.0 * switches(p) / max(len(p), 1),
            "tracks": int(df["particle"].nunique()) if len(df) else 0}


def _timed(fn, repeats):
    """Median wall and CPU seconds of ``repeats`` calls of ``fn`` (and its last result)."""
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        res = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return res, float(np.median(walls)), float(np.median(cpus))


def _video(clip: Path) -> Path:
    """The clip's video (frame folder or file), as its truth.json names it."""
    return clip / json.loads((clip / "truth.json").read_text())["video"]


def clip_parser(doc: str) -> argparse.ArgumentParser:
    """The command line the chamber diagnostics share: rendered CLIPs and ``--frames`` (their first N)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("clips", nargs="+", type=Path)
    ap.add_argument("--frames", type=int, default=40)
    return ap


def clip_truth(clip: Path, frames: int) -> pd.DataFrame:
    """The clip's ``truth_tracks.csv`` rows of its first ``frames`` frames."""
    truth = pd.read_csv(clip / "truth_tracks.csv")
    return truth[truth["frame"] < frames]


def run_ballmill(clip: Path, n: int, repeats: int = 3):
    video = _video(clip)
    track(video, mode="chamber", max_frames=3, progress=False)  # warm-up (compile)
    df, wall, cpu = _timed(lambda: track(video, mode="chamber", max_frames=n, progress=False), repeats)
    return df, n / wall, n / cpu


def _otsu_log_mass(mass: np.ndarray) -> float:
    """minmass from the histogram of feature masses: Otsu's split of log mass."""
    lm = np.log(mass[mass > 0])
    h, e = np.histogram(lm, 64)
    c = 0.5 * (e[:-1] + e[1:])
    best, split = -1.0, e[0]
    for k in range(1, len(h)):
        w0, w1 = h[:k].sum(), h[k:].sum()
        if w0 == 0 or w1 == 0:
            continue
        m0, m1 = (h[:k] * c[:k]).sum() / w0, (h[k:] * c[k:]).sum() / w1
        v = w0 * w1 * (m0 - m1) ** 2
        if v > best:
            best, split = v, e[k]
    return float(np.exp(split))


def run_trackpy(clip: Path, n: int, r_px: float, search_range: float, invert: bool, repeats: int = 1):
    import trackpy as tp

    tp.quiet()
    diameter = int(2 * np.ceil(r_px) + 1) | 1
    separation = 2 * r_px - 4
    with open_video(_video(clip)) as rd, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        first = next(iter(rd))[1]
        minmass = _otsu_log_mass(tp.locate(first, diameter, minmass=0, separation=separation,
                                           invert=invert)["mass"].to_numpy())

    def run():
        with open_video(_video(clip)) as rd, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            frames = [f for i, f in rd if i < n]
            feats = tp.batch(frames, diameter, minmass=minmass, separation=separation, invert=invert,
                             processes=1)
            return tp.link(feats, search_range=search_range, memory=3)

    linked, wall, cpu = _timed(run, repeats)
    settings = (f"diameter={diameter} separation={separation:.1f} minmass={minmass:.0f} invert={invert} "
                f"search_range={search_range:.1f} memory=3")
    return (linked.rename(columns={"x": "x_px", "y": "y_px"})[["frame", "particle", "x_px", "y_px"]],
            n / wall, n / cpu, settings)


#: The simulated mill run the POV-Ray clips show (scene as scenes/reference_mill.toml with fewer
#: balls): recorded from ``t_start_s`` at ``fps`` once the rotor has flung the balls about.
POV_RUN = {"balls": 150, "fps": 5000.0, "t_start_s": 0.15, "seed": 7}
#: POV-Ray clips of that run (data_samples.povray_chamber): footage the tracker was not tuned on.
POV_CLIPS = {"povray-frontlit": {"look": "frontlit"}, "povray-backlit": {"look": "backlit"}}


def simulate_run(work: Path, n_frames: int) -> Path:
    """The simulator run behind the POV-Ray clips (cached in ``work``)."""
    from simulator.driver import simulate

    out = work / f"mill_run_{POV_RUN['balls']}_{POV_RUN['seed']}_{n_frames}"
    if (out / "trajectories.parquet").exists():
        return out
    fps, t0 = POV_RUN["fps"], POV_RUN["t_start_s"]
    scene = {
        "scene": {"type": "mill", "duration_s": t0 + (n_frames - 1) / fps + 1e-6, "seed": POV_RUN["seed"]},
        "balls": {"count": POV_RUN["balls"], "radius_m": 0.0025, "density_kg_m3": 7800.0, "speed_mps": 1.0},
        "drum": {"radius_m": 0.065, "length_m": 0.15},
        "rotor": {"hub_radius_m": 0.015, "blades": 4, "thickness_m": 0.005, "tip_radius_m": 0.05,
                  "axial_width_m": 0.025, "rpm": 1300.0},
        "contact": {"ball_ball": {"e_n": 0.8}, "ball_rotor": {"e_n": 0.7}},
        "collapse": {"tc_s": 1.5e-5, "v_rest_mps": 0.005},
        "output": {"frame_times_s": [t0 + k / fps for k in range(n_frames)]},
    }
    simulate(scene, out, progress=False, force=True)
    return out


#: Name of the own render of the simulated run (``render_own_run``), seed appended.
OWN_RUN_PREFIX = "own-s"


def render_own_run(work: Path, run: Path, n_frames: int, seed: int, name: str | None = None, **options) -> Path:
    """The own render (``ballmill render chamber``'s look, orthographic) of a simulated run, cached.

    Unlike :func:`render` (synthetic lanes of balls that never overlap), the balls here are
    the simulator's: heaped at the drum rim, in front of and behind each other.  Ball radius,
    drum and rotor come from the run's ``scene.json`` as ``ballmill render chamber --tracks RUN``
    takes them.

    Parameters
    ----------
    work : Path
        Cache folder; the clip is ``work / f"own-s{seed}"``.
    run : Path
        Simulator run folder (``trajectories.parquet``, ``scene.json``).
    n_frames : int
        Frames rendered (the run's first ``n_frames``; >= 1).
    seed : int
        Seed of the render's sensor noise (the run's simulator seed, by convention).
    name : str, optional
        The clip's folder name in ``work`` (default ``own-s<seed>``).
    **options
        Further :func:`data_samples.chamber.render_chamber` options (bit depth, noise, a pinhole
        ``distance_m`` ...).

    Returns
    -------
    Path
        The clip folder; re-rendered only when missing or shorter than ``n_frames`` (or than the run).
    """
    from data_samples.chamber import options_from_run, render_chamber

    out = work / (name or f"{OWN_RUN_PREFIX}{seed}")
    tracks = pd.read_parquet(run / "trajectories.parquet")
    tracks = tracks[tracks["frame"] < n_frames]
    if len(tracks) == 0:
        raise ValueError(f"{run}: no trajectory rows in the first {n_frames} frames")
    truth = out / "truth.json"
    # a run shorter than n_frames renders all its frames
    if truth.exists() and json.loads(truth.read_text())["frame_count"] >= int(tracks["frame"].max()) + 1:
        return out
    t0 = time.time()
    render_chamber(out, tracks, force=True, seed=seed, progress=False, **{**options_from_run(run), **options})
    print(f"rendered {out.name}: {n_frames} frames in {time.time() - t0:.0f} s (wall)", flush=True)
    return out


def render_pov(work: Path, name: str, run: Path, n_frames: int) -> Path:
    """POV-Ray clip ``name`` of ``run`` (cached: re-rendered only if missing or of another length)."""
    from data_samples.povray_chamber import render_povray_chamber

    out = work / name
    truth = out / "truth.json"
    if truth.exists() and json.loads(truth.read_text())["frame_count"] == n_frames:
        return out
    t0 = time.time()
    render_povray_chamber(out, run, n_frames=n_frames, seed=POV_RUN["seed"], force=True, progress=False,
                          **POV_CLIPS[name])
    print(f"rendered {name}: {n_frames} frames in {time.time() - t0:.0f} s (wall)", flush=True)
    return out


#: Own renders (``data_samples.chamber.render_chamber``, its one look) of the simulated run behind
#: the POV-Ray clips, at other bit depths, noise, motion blur, codec and roll (``--variants``):
#: name -> render options beside the defaults.  "blur" exposes for a whole frame period.
VARIANTS = {
    "default": {},
    "12-bit": {"bit_depth": 12},
    "noise-0.03": {"noise_sigma": 0.03},
    "blur": {"exposure_s": 1.0 / POV_RUN["fps"]},
    "mp4": {"video_format": "mp4"},
    "roll-20": {"roll_deg": 20.0},
}


def render_variant(work: Path, run: Path, name: str, n_frames: int, seed: int = POV_RUN["seed"]) -> Path:
    """The own render of the simulator ``run`` with the options ``VARIANTS[name]`` (cached in ``work``)."""
    return render_own_run(work, run, n_frames, seed, name=f"own-{run.name}-{name}", **VARIANTS[name])


def run_variants(work: Path, names, repeats: int, run: Path | None = None, frames: int = 40) -> list:
    """ballmill's score rows on the own renders ``names`` of ``run`` (default: the POV-Ray clips' run)."""
    run = simulate_run(work, frames) if run is None else Path(run)
    rows = []
    for name in names:
        clip = render_variant(work, run, name, frames)
        truth = pd.read_csv(clip / "truth_tracks.csv")
        n = int(truth["frame"].max()) + 1
        df, fps, fps_cpu = run_ballmill(clip, n, repeats)
        rows.append({"clip": f"own-{run.name}", "variant": name, "frames": n, "frames_per_s": fps,
                     "frames_per_s_cpu": fps_cpu, **score(df, truth)})
        print(rows[-1], flush=True)
    return rows


#: Pinhole distances [m] of the perspective own renders of that run (``ballmill render chamber
#: --distance-m``): a ball at the far wall looks D / (D + 0.15 m) as large as one at the near wall.
PERSPECTIVE_M = (0.6, 0.3)


def render_perspective(work: Path, run: Path, distance_m: float, n_frames: int) -> Path:
    """The own render of ``run`` through a pinhole ``distance_m`` in front of the wall (cached)."""
    return render_own_run(work, run, n_frames, POV_RUN["seed"], name=f"own_persp_{distance_m:g}_{run.name}",
                          distance_m=distance_m)


def compare_on(clip: Path, n: int, repeats: int) -> list:
    """ballmill and trackpy (both polarities) on the first ``n`` frames of ``clip``: score rows."""
    truth = pd.read_csv(clip / "truth_tracks.csv")
    truth = truth[truth.frame < n]
    r_px = float(truth["r_px"].median())
    rows = []
    df, fps, fps_cpu = run_ballmill(clip, n, repeats)
    rows.append({"tool": "ballmill", "frames": n, "frames_per_s": fps, "frames_per_s_cpu": fps_cpu,
                 **score(df, truth), "settings": "defaults"})
    step = truth.sort_values(["particle", "frame"]).groupby("particle")[["x_px", "y_px"]].diff()
    search_range = float(np.ceil(np.nanmax(np.hypot(step["x_px"], step["y_px"]))))
    for invert in (False, True):
        try:
            dft, fpst, fpst_cpu, settings = run_trackpy(clip, n, r_px, search_range, invert)
        except ImportError:
            print("trackpy not installed: pip install trackpy (benchmark peer only)")
            break
        rows.append({"tool": "trackpy", "frames": n, "frames_per_s": fpst, "frames_per_s_cpu": fpst_cpu,
                     **score(dft, truth), "settings": settings})
    return rows


#: Knobs of the chamber tracker for the run time against error curve (label, ChamberTracker options).
KNOBS = [
    ("fast, every pixel", {"subsample": 1}),
    ("fast, every 2nd pixel (default)", {}),
    ("fast, every 3rd pixel", {"subsample": 3}),
    ("fast, no robust refits", {"robust": False}),
    ("full disk fit every frame", {"fast": False}),
    ("no refinement (circle centres)", {"refine": False}),
]


def run_knobs(clip: Path, n: int, truth: pd.DataFrame) -> list:
    """Run time against error of the chamber tracker's knobs on the first ``n`` frames."""
    from tracking.chamber import ChamberTracker
    from tracking.track import tracks_table

    def run(kw):
        with open_video(_video(clip)) as rd:
            tr = ChamberTracker(bit_depth=rd.info.bit_depth, **kw)
            for i, f in rd:
                if i >= n:
                    break
                tr.step(f, i)
            return tracks_table(tr.tracks(min_length=5), rd.info.fps, rd.info.height_px)

    rows = []
    for label, kw in KNOBS:
        df, wall, cpu = _timed(lambda: run(kw), 1)
        rows.append({"knobs": label, "frames": n, "frames_per_s": n / wall, "frames_per_s_cpu": n / cpu,
                     **score(df, truth[truth.frame < n])})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--balls", type=int, default=150)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--peer-frames", type=int, default=20,
                    help="frames of the short clip (second ballmill row and the knob curve); trackpy runs "
                         "on all --frames")
    ap.add_argument("--fps", type=float, default=2000.0)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of ballmill per clip (median)")
    ap.add_argument("--no-knobs", dest="knobs", action="store_false",
                    help="skip the run time against error curve of the tracker's knobs")
    ap.add_argument("--pov-frames", type=int, default=40,
                    help="frames of each POV-Ray clip of the simulated run (0: skip them)")
    ap.add_argument("--work", default=os.environ.get("BALLMILL_BENCH_WORK", "/tmp/ballmill_bench"))
    ap.add_argument("--variants", nargs="*", metavar="NAME", choices=list(VARIANTS),
                    help="only the own renders of the POV-Ray clips' simulated run at other bit depths, noise, "
                         f"blur ... ({', '.join(VARIANTS)}; none named: all), ballmill alone: writes "
                         "results/track_chamber_variants.json")
    ap.add_argument("--variant-run", type=Path, default=None,
                    help="with --variants: render this simulator run folder instead (e.g. a held-out seed)")
    args = ap.parse_args(argv)
    import cv2

    cv2.setNumThreads(1)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    if args.variants is not None:
        load0 = os.getloadavg()[0]
        rows = run_variants(work, args.variants or list(VARIANTS), args.repeats, args.variant_run, args.pov_frames)
        cols = ["clip", "variant", "frames", "frames_per_s_cpu", "recall", "precision", "rms_px", "median_px",
                "id_switches_per_100", "tracks"]
        print(pd.DataFrame(rows)[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        out = HERE / "results" / "track_chamber_variants.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        load = os.getloadavg()[0]
        out.write_text(json.dumps({"load_avg_1min_start": load0, "load_avg_1min": load, "cores": os.cpu_count(),
                                   "variants": VARIANTS, "results": rows}, indent=1))
        print(f"\nwrote {out} (machine load average {load0:.1f} at the start, {load:.1f} at the end)")
        return
    clip = render(work, args.balls, args.frames, args.fps, args.seed)
    truth = pd.read_csv(clip / "truth_tracks.csv")
    load0 = os.getloadavg()[0]
    # the own render: ballmill on the full clip and its first --peer-frames, the peer on the full clip
    rows = compare_on(clip, args.frames, args.repeats)
    n = min(args.peer_frames, args.frames)
    df, fps, fps_cpu = run_ballmill(clip, n, args.repeats)
    rows.insert(1, {"tool": "ballmill", "frames": n, "frames_per_s": fps, "frames_per_s_cpu": fps_cpu,
                    **score(df, truth[truth.frame < n]), "settings": "defaults"})
    for r in rows:
        r["clip"] = "own-frontlit"
    # the same clip as an mp4 file (lossy, decoded by a video codec): the peer on the same frames
    mp4 = render(work, args.balls, args.frames, args.fps, args.seed, video_format="mp4")
    rows += [{"clip": "own-frontlit-mp4", **r} for r in compare_on(mp4, args.frames, args.repeats)]
    # the own look on the simulated run the POV-Ray clips show (heaps and overlaps, unlike the lanes)
    if args.pov_frames > 0:
        run = simulate_run(work, args.pov_frames)
        own = render_own_run(work, run, args.pov_frames, POV_RUN["seed"])
        rows += [{"clip": f"own-mill-run-s{POV_RUN['seed']}", **r}
                 for r in compare_on(own, args.pov_frames, args.repeats)]
    knobs = run_knobs(clip, min(args.peer_frames, args.frames), truth) if args.knobs else []
    unseen = []
    perspective = []
    if args.pov_frames > 0:
        # the own look through a pinhole near the wall: balls of different image radii in one clip
        # (score's match gate is half the clip's median radius: at 0.3 m still more than a third of
        # the smallest ball's radius)
        run = simulate_run(work, args.pov_frames)
        for d in PERSPECTIVE_M:
            clip_d = render_perspective(work, run, d, args.pov_frames)
            perspective += [{"clip": f"own-perspective-{d:g}m", **r}
                            for r in compare_on(clip_d, args.pov_frames, args.repeats)]
        from data_samples.povray_drop import povray_available

        if not povray_available():
            print("povray is not on PATH: the POV-Ray clips are skipped")
        else:
            run = simulate_run(work, args.pov_frames)
            for name in POV_CLIPS:
                pov = render_pov(work, name, run, args.pov_frames)
                for r in compare_on(pov, args.pov_frames, args.repeats):
                    unseen.append({"clip": name, **r})
    cols = ["clip", "tool", "frames", "frames_per_s", "frames_per_s_cpu", "recall", "precision", "rms_px",
            "median_px", "id_switches_per_100", "id_switches_all_per_100", "tracks"]
    print(f"\nChamber mode, 800x800, {args.balls} balls (frames/s include reading the video)")
    print(pd.DataFrame(rows)[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    for r in rows:
        if r["tool"] == "trackpy":
            print("trackpy:", r["settings"])
    if unseen:
        print(f"\nPOV-Ray clips of a simulated run ({POV_RUN['balls']} balls, {POV_RUN['fps']:g} fps), "
              "(their failures were looked at while mending the tracker)")
        print(pd.DataFrame(unseen)[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        for r in unseen:
            if r["tool"] == "trackpy":
                print(f"trackpy {r['clip']}:", r["settings"])
    if perspective:
        print(f"\nOwn render of the simulated run through a pinhole {', '.join(f'{d:g}' for d in PERSPECTIVE_M)} m "
              "in front of the wall (each ball its own image radius)")
        print(pd.DataFrame(perspective)[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    if knobs:
        print("\nRun time against error, chamber tracker knobs (same clip)")
        print(pd.DataFrame(knobs).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    out = HERE / "results" / "track_chamber.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()[0]
    out.write_text(json.dumps({"balls": args.balls, "fps": args.fps, "seed": args.seed,
                               "load_avg_1min": load, "load_avg_1min_start": load0,
                               "cores": os.cpu_count(), "results": rows, "knobs": knobs,
                               "povray_run": POV_RUN, "povray_clips": POV_CLIPS, "unseen": unseen,
                               "perspective_m": PERSPECTIVE_M, "perspective": perspective}, indent=1))
    print(f"\nwrote {out} (machine load average {load0:.1f} at the start, {load:.1f} at the end, "
          f"{os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
