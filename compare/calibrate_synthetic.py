"""A synthetic calibration experiment: a rotor mill run with a known e_t, rendered and tracked.

The mill is physics.md section 6's chamber (drum 0.13 m x 0.15 m, 4 blades staggered along the
shaft) with a few hundred balls: at 600 rpm the charge reaches a driven steady state within
about 0.2 s (at 300 rpm a charge this small settles out of the blades' reach and comes to rest).
e_n is known (0.8 on every contact); e_t is what calibration recovers, set on all three contact
types together (:data:`E_T_PARAM`). Used by ``benchmarks/calibrate_recovery.py`` and the slow
end-to-end test.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["E_T_PARAM", "mill_scene_text", "synthetic_experiment", "render_and_track_clip"]

#: The calibrated keys: e_t of ball-ball, ball-wall and ball-rotor contacts, set to one value.
E_T_PARAM = "contact.ball_ball.e_t,contact.ball_wall.e_t,contact.ball_rotor.e_t"

_SCENE = """\
[scene]
type = "mill"
duration_s = {duration}
seed = 1

[balls]
count = {balls}
radius_m = 0.0025
density_kg_m3 = 7800.0
speed_mps = 1.0

[drum]
radius_m = 0.065
length_m = 0.15

[rotor]
hub_radius_m = 0.015
blades = 4
thickness_m = 0.005
tip_radius_m = 0.050
axial_width_m = 0.025
rpm = {rpm}

[gravity]
g_mps2 = 9.81

[contact.ball_ball]
e_n = 0.8
e_t = 0.6
[contact.ball_wall]
e_n = 0.8
e_t = 0.6
[contact.ball_rotor]
e_n = 0.8
e_t = 0.6

[output]
frame_interval_s = {frame_s}
"""


def mill_scene_text(*, duration_s: float = 2.0, balls: int = 300, rpm: float = 600.0, fps: float = 1000.0) -> str:
    """The scene TOML of the synthetic mill (frames recorded at the video's rate ``fps``, 1/s)."""
    return _SCENE.format(duration=float(duration_s), balls=int(balls), rpm=float(rpm), frame_s=1.0 / float(fps))


def _render(video, source, opts, fps, width_px, height_px):
    """Render ``source`` (a run folder or its trajectory table) as the experiment's chamber video."""
    from data_samples.render import render_chamber

    render_chamber(video, source, fps=fps, width_px=width_px, height_px=height_px, supersample=2, progress=False,
                   force=True, **opts)


def _track(video, truth_doc, opts, fps):
    """Track a video made by :func:`_render` in chamber mode with the ball's radius in pixels given."""
    from tracking.track import track

    return track(video / truth_doc.get("video", "frames"), fps=fps, mode="chamber", progress=False,
                 ball_radius_px=float(opts["radius_m"]) * truth_doc["camera"]["px_per_m"])


def synthetic_experiment(scene, work, truth: float, seed: int, *, fps: float = 1000.0, width_px: int = 560) -> dict:
    """Simulate the mill with e_t = ``truth``, render it as a chamber video and track it.

    Each product is reused when ``work`` already holds it (so a benchmark can be resumed).

    Parameters
    ----------
    scene : path
        Scene TOML (e.g. :func:`mill_scene_text` written to a file).
    work : path
        Folder for the run (``exp_*``), the video (``video_*``) and the tracks (``tracks_*.csv``).
    truth : float
        e_t of the experiment.
    seed : int
        Seed of the experiment (use one no calibration replicate uses).
    fps : float
        Frame rate of the video, 1/s (must match the scene's frame interval).
    width_px : int
        Frame size, px (square).

    Returns
    -------
    dict
        ``run``, ``video`` (frame folder), ``tracks`` (CSV path), ``camera_truth`` (the
        renderer's camera), and the wall times ``sim_s``, ``render_s``, ``track_s``.
    """
    import time

    from data_samples.chamber import options_from_run
    from simulator import simulate

    work = Path(work)
    tag = f"et{truth:g}_seed{seed}"
    run = work / f"exp_{tag}"
    t0 = time.perf_counter()
    if not (run / "summary.json").is_file():
        simulate(scene, run, overrides={k: float(truth) for k in E_T_PARAM.split(",")} | {"scene.seed": int(seed)},
                 progress=False)
    t1 = time.perf_counter()
    video = work / f"video_{tag}"
    opts = options_from_run(run)
    if not (video / "truth.json").is_file():
        _render(video, run, opts, fps, width_px, width_px)
    t2 = time.perf_counter()
    truth_doc = json.loads((video / "truth.json").read_text())
    frames = video / truth_doc.get("video", "frames")
    tracks_path = work / f"tracks_{tag}.csv"
    if not tracks_path.is_file():
        _track(video, truth_doc, opts, fps).to_csv(tracks_path, index=False)
    t3 = time.perf_counter()
    return {"run": run, "video": frames, "tracks": tracks_path, "camera_truth": truth_doc["camera"],
            "sim_s": t1 - t0, "render_s": t2 - t1, "track_s": t3 - t2}


def render_and_track_clip(run_dir, out_dir, f0: int, f1: int, *, fps: float = 1000.0, width_px: int = 560,
                          height_px: int | None = None):
    """Frames ``f0 .. f1`` of a run rendered and tracked like :func:`synthetic_experiment`.

    The clip pipeline of :func:`compare.tracker_check.clip_record` (bind ``fps`` and
    the frame size with :func:`functools.partial`). The frames are deleted once tracked; the
    tracks are kept as ``out_dir/tracks.csv`` and reused.

    Parameters
    ----------
    run_dir : path
        Simulator run folder (``trajectories.parquet``, ``scene.json``; frames at ``1 / fps``).
    out_dir : path
        Folder of the clip.
    f0, f1 : int
        First and last frame of the run to render (0 <= f0 < f1).
    fps : float
        Frame rate, 1/s.
    width_px, height_px : int
        Frame size, px (``height_px`` defaults to ``width_px``).

    Returns
    -------
    DataFrame
        Tracks (``frame, t_s, particle, x_px, y_px, r_px``) in the run's frame numbers and clock.
    """
    import shutil

    import pandas as pd

    from data_samples.chamber import options_from_run

    if not 0 <= int(f0) < int(f1):
        raise ValueError(f"f0 = {f0}, f1 = {f1}: need 0 <= f0 < f1 (frames of the run)")
    run, out = Path(run_dir), Path(out_dir)
    cached = out / "tracks.csv"
    if cached.is_file():
        return pd.read_csv(cached)
    traj = pd.read_parquet(run / "trajectories.parquet")
    traj = traj[(traj["frame"] >= int(f0)) & (traj["frame"] <= int(f1))].copy()
    traj["frame"] -= int(f0)  # the renderer draws frames 0 .. max; t_s keeps the rotor's clock
    opts = options_from_run(run)
    video = out / "video"
    _render(video, traj, opts, fps, width_px, height_px or width_px)
    tr = _track(video, json.loads((video / "truth.json").read_text()), opts, fps)
    tr["frame"] = tr["frame"].astype(int) + int(f0)
    tr["t_s"] = tr["frame"] / float(fps)
    out.mkdir(parents=True, exist_ok=True)
    tr.to_csv(cached, index=False)
    shutil.rmtree(video)
    return tr
