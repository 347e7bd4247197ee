"""The tracker's own error on the drum-wall observable, measured through the same render and track.

The calibration compares a *tracked* video with simulator runs seen through the camera model,
so the tracker's error on the statistic (the share of tangential velocity kept at drum-wall
impacts, :func:`compare.wall_impacts.kept_shares`) goes straight into the estimate: a shift of
0.002 in the share moves e_t by about 0.02 on a 600 rpm rotor mill, and two versions of the
chamber tracker gave, on the same 5 s video at e_t 0.5, shares 0.0021 below and 0.0022 above
the camera model's of the same run. That error is not the scatter of one run (which the
response surface's check runs measure) but a property of the tracker on this kind of video.

It is measured here where it matters: short clips of runs at the estimate (the check runs) are
rendered like the experiment, tracked with the same tracker, and the tracked share of each
clip is compared with the camera model's share of the same run over the same time window:

* ``d_j = share_tracked_j - share_camera_model_j``, clip j, ``n_j`` tracked impacts;
* the tracker's bias ``b`` is the impact-weighted mean of ``d_j`` (taken off the observed
  share), and its noise per impact ``v`` the weighted scatter ``sum n_j (d_j - b)**2 / (k - 1)``,
  floored at the clips' own sampling model (tracked impacts a random subset of the camera
  model's, plus the tracker's extra per-impact scatter, :func:`subset_variance`) because a few
  clips estimate a scatter poorly;
* the experiment's own tracker error then has variance ``v / n_obs`` (its ``n_obs`` tracked
  impacts) and the bias correction ``v / sum n_j``: both enter sigma (see
  :func:`compare.calibrate._surface_result`).

The clip pipeline (render + track) is given as a picklable callable, so a user with a real
camera can pass a renderer set up like it; :func:`compare.calibrate_synthetic.render_and_track_clip`
is the one of the synthetic experiment. Clips are run as Dask tasks beside the calibration runs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["subset_variance", "summarise", "clip_window", "clip_record"]


def subset_variance(se_tracked: float, se_model: float, n_tracked: int, n_model: int) -> float:
    """Variance of (tracked share - camera-model share) of one clip for an unbiased tracker.

    If the tracker saw a random subset of ``n_tracked`` of the ``n_model`` impacts and measured
    each exactly, the difference of the two pooled shares would have variance
    ``se_model**2 * (n_model / n_tracked - 1)`` (nested samples); the tracker's own per-impact
    error adds ``se_tracked**2 - se_model**2 * n_model / n_tracked`` when positive. The sum is
    ``max(se_tracked**2 - se_model**2, se_model**2 * (n_model / n_tracked - 1))``.

    Parameters
    ----------
    se_tracked, se_model : float
        Standard errors of the two shares from their own impacts (dimensionless).
    n_tracked, n_model : int
        Impacts counted in the two shares (> 0).

    Returns
    -------
    float
        Variance (share units squared).
    """
    if not (n_tracked > 0 and n_model > 0):
        raise ValueError(f"n_tracked = {n_tracked}, n_model = {n_model}: both clips need impacts (> 0)")
    st, sm = float(se_tracked), float(se_model)
    return max(st * st - sm * sm, sm * sm * max(float(n_model) / float(n_tracked) - 1.0, 0.0), 0.0)


def summarise(clips: list[dict], n_obs: int) -> dict:
    """Tracker bias and noise from clip records, and what they mean for the experiment.

    Parameters
    ----------
    clips : list of dict
        :func:`clip_record` outputs (``d``, ``n_tracked``, ``se_tracked``, ``n_model``,
        ``se_model``); records with ``status`` "failed" are skipped. At least 2 are needed.
    n_obs : int
        Tracked impacts of the experiment (> 0).

    Returns
    -------
    dict
        ``bias`` (impact-weighted mean of d, share), ``v_scatter`` (weighted scatter per
        impact), ``v_model`` (the clips' sampling model per impact, their mean of
        ``n_j * subset_variance``), ``v`` (the larger), ``se_experiment`` (``sqrt(v / n_obs)``:
        the experiment's own tracker error), ``se_bias`` (``sqrt(v / sum n_j)``), ``n_clips``,
        ``d`` (list), ``n_tracked`` (list).
    """
    ok = [c for c in clips if c.get("status") != "failed"]
    if len(ok) < 2:
        raise ValueError(f"tracker check: {len(ok)} clip(s) finished, need at least 2 to measure a scatter")
    if not n_obs > 0:
        raise ValueError(f"n_obs = {n_obs}: the experiment needs tracked impacts (> 0)")
    d = np.array([c["d"] for c in ok], float)
    n = np.array([c["n_tracked"] for c in ok], float)
    if not np.all(n > 0):
        raise ValueError(f"tracker check: every clip needs tracked impacts, got {n.tolist()}")
    b = float(np.sum(n * d) / np.sum(n))
    v_scatter = float(np.sum(n * (d - b) ** 2) / (d.size - 1))
    v_model = float(np.mean([nj * subset_variance(c["se_tracked"], c["se_model"], c["n_tracked"], c["n_model"])
                             for nj, c in zip(n, ok)]))
    v = max(v_scatter, v_model)
    return {"bias": b, "v_scatter": v_scatter, "v_model": v_model, "v": v,
            "se_experiment": math.sqrt(v / float(n_obs)), "se_bias": math.sqrt(v / float(n.sum())),
            "n_clips": int(d.size), "d": d.tolist(), "n_tracked": [int(v) for v in n]}


def clip_window(t_min_s: float, clip_s: float, lead_s: float, dt_s: float) -> tuple[int, int]:
    """First and last frame of a clip: ``lead_s`` before ``t_min_s`` (the tracker settles) to
    ``t_min_s + clip_s``, frames of ``dt_s`` seconds."""
    if not (clip_s > 0 and lead_s >= 0 and dt_s > 0 and t_min_s >= 0):
        raise ValueError(f"clip_s = {clip_s}, lead_s = {lead_s}, dt_s = {dt_s}, t_min_s = {t_min_s}: need "
                         f"clip_s > 0, lead_s >= 0, dt_s > 0, t_min_s >= 0 (s)")
    f0 = max(0, int(round((t_min_s - lead_s) / dt_s)))
    f1 = int(round((t_min_s + clip_s) / dt_s))
    return f0, f1


def clip_record(pipeline, run_dir: str, out_dir: str, camera: dict, t_min_s: float, clip_s: float,
                lead_s: float = 0.05, min_visible: float = 0.0, wall_min_gap_r: float | None = None) -> dict:
    """Render and track a clip of one run and compare its wall share with the camera model's.

    Executed on a Dask worker. ``pipeline(run_dir, out_dir, f0, f1)`` renders frames ``f0 .. f1``
    of the run like the experiment, tracks them and returns the tracks (``frame, t_s, particle,
    x_px, y_px``) in the run's frame numbers and clock. Both shares are taken over
    ``[t_min_s, t_min_s + clip_s]`` with :func:`compare.calibrate._wall_stats` (the camera
    model's with the calibration's visibility and crowding cuts, as for every run).

    Returns
    -------
    dict
        ``tracked`` and ``model`` (the shares), ``d`` (their difference), ``n_tracked``,
        ``n_model``, ``se_tracked``, ``se_model``, ``run``, ``cpu_s`` (of the pipeline);
        never raises: a failure comes back with ``status`` "failed" and ``error``.
    """
    import time

    import pandas as pd

    from compare.calibrate import _mill_geometry, _observe_table, _wall_stats
    from compare.camera import ChamberCamera

    try:
        run = Path(run_dir)
        scene = json.loads((run / "scene.json").read_text())
        dt = float(scene["output"]["frame_interval_s"])
        f0, f1 = clip_window(t_min_s, clip_s, lead_s, dt)
        t1 = t_min_s + clip_s
        c0 = time.process_time()
        trk = pipeline(str(run), str(out_dir), f0, f1)
        cpu = time.process_time() - c0
        cam = ChamberCamera.from_dict(camera)
        radius = float(scene["balls"]["radius_m"])
        geom = _mill_geometry(scene)
        tr = _wall_stats(trk, cam, radius, geom.drum_radius_m - radius, t_min_s, t1)
        traj = pd.read_parquet(run / "trajectories.parquet")
        traj = traj[(traj["frame"] >= f0) & (traj["frame"] <= f1)]
        _, w = _observe_table(traj, scene, camera, t_min_s, t1, None, min_visible, True, wall_min_gap_r)
        if not (tr["n_impacts"] >= 2 and w["n_impacts"] >= 2):
            raise ValueError(f"too few drum-wall impacts in the clip: {tr['n_impacts']} tracked, "
                             f"{w['n_impacts']} seen by the camera model")
        return {"status": "ok", "run": str(run), "frames": [f0, f1], "tracked": tr["tangential"],
                "model": w["tangential"], "d": tr["tangential"] - w["tangential"],
                "n_tracked": int(tr["n_impacts"]), "n_model": int(w["n_impacts"]),
                "se_tracked": tr["tangential_se"], "se_model": w["tangential_se"], "cpu_s": cpu}
    except Exception as exc:  # recorded; the calibration goes on without this clip
        return {"status": "failed", "run": str(run_dir), "error": f"{type(exc).__name__}: {exc}"}
