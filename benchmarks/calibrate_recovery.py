"""Calibration end to end: recover a known e_t from a rendered and tracked rotor-mill video.

For every true value of e_t (all three contact types together; e_n = 0.8 known):

1. simulate the "experiment": a rotor mill (drum 0.13 m x 0.15 m, 4 blades at ``--rpm``,
   ``--balls`` balls) with a seed that no calibration run uses;
2. render it as a chamber video (1000 fps) and track it (chamber mode); the camera is fitted on
   frame 0 of the video, as a user would;
3. ``compare.calibrate.calibrate`` over e_t in [0.2, 1.0]: a grid of runs with replicate seeds
   (2 local Dask workers, 1 thread each), the response surface of the observable after the
   start-up transient (``--observable wall``, the default: the share of tangential velocity kept
   at drum-wall impacts; ``speeds``: the trimmed speed quantiles), and its leave-one-out interval;
   with ``--tracker-clips N`` (wall only; default 6) the first N check runs at the estimate are
   rendered over ``--clip-s`` after the transient and tracked like the experiment, and the
   tracker's bias and noise on the share measured there correct the estimate and widen sigma
   (:mod:`compare.tracker_check`).

The calibration runs do not depend on the true value, so the second calibration reuses them.
As a diagnostic, the same surface also estimates e_t from the experiment observed through the
camera model (no rendering, no tracking): the gap between the two is the tracker's share of the
error. Prints a table; writes ``benchmarks/results/calibrate_recovery.json`` and ``.png``.

Usage: python benchmarks/calibrate_recovery.py [--truth 0.5 0.8] [--seeds 1000 1001] [--balls 300]
       [--rpm 600] [--duration 5.0] [--t-min 0.2] [--grid 9] [--replicates 4] [--check-runs 8] [--width 560]
       [--observable wall] [--roi 0.045] [--min-visible 0.9] [--tracker-clips 6] [--clip-s 1.0] [--keep DIR]
"""

import argparse
import functools
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _results import RESULTS, write_result  # noqa: E402

from compare.calibrate_synthetic import E_T_PARAM as PARAM  # noqa: E402
from compare.calibrate_synthetic import mill_scene_text, render_and_track_clip, synthetic_experiment  # noqa: E402


def ideal_estimate(doc: dict, run: Path, t_min: float, t_max: float, roi: float, min_visible: float) -> tuple:
    """e_t estimated from the experiment observed through the fitted camera (no tracker), and
    the observed statistic (the tangential share for ``wall``, else None)."""
    import pandas as pd

    from compare import calibrate_surface as cs
    from compare.calibrate import _mill_geometry, _speeds, _wall_stats
    from compare.calibrate_view import keep_well_visible
    from compare.camera import ChamberCamera
    from compare.observe import observe_trajectories

    cam = ChamberCamera.from_dict(doc["camera"])
    scene = json.loads((run / "scene.json").read_text())
    geom = _mill_geometry(scene)
    seen = observe_trajectories(pd.read_parquet(run / "trajectories.parquet"), cam, geom, 0.0025,
                                depth_m=geom.drum_length_m)
    gap = doc.get("wall_min_gap_r")
    if gap is not None:
        from compare.calibrate_view import neighbour_gaps

        seen["gap_r"] = neighbour_gaps(seen)
    seen = keep_well_visible(seen, min_visible)
    r = doc["parameters"][PARAM]
    x = np.array(r["leave_one_out"]["x"])
    if doc["observable"] == "wall":
        w = _wall_stats(seen, cam, 0.0025, geom.drum_radius_m - 0.0025, t_min, t_max, min_gap_r=gap)
        ws = np.array([s["wall"] for h in doc["evaluations"] for s in h["seeds"] if "wall" in s])
        resp = cs.fit_response(x, ws, *r["bounds"], r["degree"])
        est = cs.estimate(resp, [w["tangential"]], scale=cs.residual_scale(resp, x, ws))[0]
        bias = (r.get("check") or {}).get("bias", 0.0)  # the check runs' correction (the tracker's is not for this)
        return est - bias, w
    q = cs.speed_quantiles(_speeds(seen, cam, 0.0025, t_min, t_max, roi), doc["p"])
    qs = np.array([s["quantiles"] for h in doc["evaluations"] for s in h["seeds"] if "quantiles" in s])
    resp = cs.fit_response(x, qs, *r["bounds"], r["degree"])
    return cs.estimate(resp, q)[0], None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--truth", type=float, nargs="+", default=[0.5, 0.8], help="true e_t values")
    ap.add_argument("--balls", type=int, default=300)
    ap.add_argument("--rpm", type=float, default=600.0, help="rotor speed, 1/min")
    ap.add_argument("--duration", type=float, default=5.0, help="simulated (and filmed) time, s")
    ap.add_argument("--observable", choices=("wall", "speeds"), default="wall", help="what runs are compared by")
    ap.add_argument("--t-min", type=float, default=0.2, help="start-up transient left out, s")
    ap.add_argument("--grid", type=int, default=9)
    ap.add_argument("--replicates", type=int, default=4)
    ap.add_argument("--check-runs", type=int, default=8, help="runs at the first estimate (bias and interval)")
    ap.add_argument("--seeds", type=int, nargs="+", help="experiment seed of every truth (default 1000, 1001, ...)")
    ap.add_argument("--width", type=int, default=560, help="video frame size, px (square)")
    ap.add_argument("--fps", type=float, default=1000.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--roi", type=float, default=0.045, help="compared region: radius about the axis, m")
    ap.add_argument("--min-visible", type=float, default=0.9, help="least unhidden share of a simulated ball")
    ap.add_argument("--tracker-clips", type=int, default=6,
                    help="check runs rendered and tracked to measure the tracker's error (wall only; 0: none)")
    ap.add_argument("--clip-s", type=float, default=1.0, help="length of every tracker-check clip after --t-min, s")
    ap.add_argument("--run-timeout", type=float, default=150.0, help="abandon a calibration run after this, s")
    ap.add_argument("--keep", help="work folder to keep (default: a temporary one)")
    ap.add_argument("--merge", action="store_true",
                    help="keep the other truths' rows of the existing results file (a run of some truths only)")
    a = ap.parse_args()

    from compare.calibrate import calibrate

    work = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="calib_recovery_"))
    work.mkdir(parents=True, exist_ok=True)
    scene = work / "mill.toml"
    scene.write_text(mill_scene_text(duration_s=a.duration, balls=a.balls, rpm=a.rpm, fps=a.fps))
    rows, docs = [], []
    seeds = a.seeds or [1000 + k for k in range(len(a.truth))]
    if len(seeds) != len(a.truth):
        raise SystemExit(f"--seeds: give one seed per --truth ({len(a.truth)}), got {len(seeds)}")
    for k, truth in enumerate(a.truth):
        exp = synthetic_experiment(scene, work, truth, seeds[k], fps=a.fps, width_px=a.width)
        t0, c0 = time.perf_counter(), time.process_time()
        doc = calibrate(scene, exp["tracks"], work / "calibration", params=[f"{PARAM}=0.2:1.0"],
                        video=exp["video"], replicates=a.replicates, n_grid=a.grid, t_min_s=a.t_min,
                        roi_radius_m=a.roi, min_visible=a.min_visible, run_timeout_s=a.run_timeout,
                        n_workers=a.workers, force=True, observable=a.observable, check_runs=a.check_runs,
                        progress=False, tracker_clips=max(a.tracker_clips, 2), tracker_clip_s=a.clip_s,
                        tracker_check=(functools.partial(render_and_track_clip, fps=a.fps, width_px=a.width)
                                       if a.tracker_clips and a.observable == "wall" else None))
        t_cal, cpu_cal = time.perf_counter() - t0, time.process_time() - c0
        shutil.copy(work / "calibration" / "calibration.json", work / f"calibration_et{truth:g}.json")
        r = doc["parameters"][PARAM]
        ideal, ideal_wall = ideal_estimate(doc, exp["run"], a.t_min, doc["t_max_s"], a.roi, a.min_visible)
        lo, hi = r["interval"]
        rows.append({"truth": truth, "best": r["best"], "interval": [lo, hi], "width": hi - lo,
                     "error": r["best"] - truth, "covered": bool(lo <= truth <= hi), "sigma": r["sigma"],
                     "bias_loo": r["bias"], "estimate_camera_model": ideal, "grid_best": r["grid_best"],
                     "n_tracked_speeds": doc["n_tracked_speeds"], "runs": r["n_runs"],
                     "sim_s": exp["sim_s"], "render_s": exp["render_s"], "track_s": exp["track_s"],
                     "calibrate_s": t_cal, "calibrate_cpu_s_main": cpu_cal, "curve": r["curve"],
                     "observable": doc["observable"], "tracked_wall": doc.get("tracked_wall"),
                     "camera_model_wall": ideal_wall, "experiment_noise": r.get("experiment_noise"),
                     "seed": seeds[k], "check": r.get("check"), "tracker": r.get("tracker"),
                     "load_avg_after": list(os.getloadavg()),
                     "grid": [{"x": h["x"][0], "mean": h["mean"], "se": h["se"]} for h in doc["evaluations"]],
                     "runs": [{"x": h["x"][0], "seed": sd["seed"], "wall": sd.get("wall"),
                               "n_impacts": sd.get("n_impacts")} for h in doc["evaluations"] for sd in h["seeds"]]})
        docs.append(doc)
        _write(a, scene, rows)  # after every truth, so a stopped run keeps what it measured
        tk = r.get("tracker") or {}
        tk_txt = (f"tracker bias {tk['bias']:+.4f} +- {tk['se_bias']:.4f} (clips {', '.join(f'{v:+.4f}' for v in tk['d'])}); "
                  if tk else "")
        print(f"e_t {truth:.2f}: best {r['best']:.3f} [{lo:.3f}, {hi:.3f}] (error {r['best'] - truth:+.3f}, "
              f"sigma {r['sigma']:.3f}); {tk_txt}camera model without tracker {ideal:.3f}; "
              f"render {exp['render_s']:.0f} s, track {exp['track_s']:.0f} s, calibrate {t_cal:.0f} s; "
              f"load {os.getloadavg()[0]:.1f}", flush=True)

    print()
    print(f"{'true e_t':>8} {'best':>7} {'interval':>16} {'width':>6} {'error':>7} {'covered':>8} {'no tracker':>10}")
    for r in rows:
        print(f"{r['truth']:8.2f} {r['best']:7.3f} [{r['interval'][0]:6.3f}, {r['interval'][1]:6.3f}] "
              f"{r['width']:6.3f} {r['error']:+7.3f} {str(r['covered']):>8} {r['estimate_camera_model']:10.3f}")
    _plot(_write(a, scene, rows), os.path.join(RESULTS, "calibrate_recovery.png"))
    return 0


def _write(a, scene, rows) -> list:
    """Write the results file (with ``--merge``, beside the earlier rows of other truths); return its rows."""
    path = Path(RESULTS) / "calibrate_recovery.json"
    out = list(rows)
    if a.merge and path.is_file():
        old = json.loads(path.read_text()).get("results", [])
        mine = {r["truth"] for r in rows}
        out = sorted([r for r in old if r["truth"] not in mine] + out, key=lambda r: r["truth"])
    write_result("calibrate_recovery", {
        "settings": vars(a) | {"param": PARAM, "scene": scene.read_text()},
        "goal": "|best - truth| <= 0.05, truth inside the interval, width <= 0.2",
        "results": out,
    })
    return out


def _plot(rows, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(rows), figsize=(5 * len(rows), 3.6), squeeze=False)
    for ax, r in zip(axes[0], rows):
        if r["observable"] == "wall":
            runs = [u for u in r["runs"] if u["wall"]]
            ax.plot([u["x"] for u in runs], [u["wall"][0] for u in runs], "o", ms=3, alpha=0.6,
                    label="runs (each seed)")
            ax.plot(r["curve"]["x"], np.asarray(r["curve"]["expected"])[:, 0], "-", color="C2",
                    label="response surface")
            c = r.get("check")
            if c and c.get("statistics"):
                ax.plot([c["x"]] * len(c["statistics"]), [v[0] for v in c["statistics"]], "x", ms=4, color="C4",
                        label=f"check runs (mean error {c.get('bias', float('nan')):+.3f})")
            tw = r["tracked_wall"]
            ax.axhspan(tw["tangential"] - 2 * tw["tangential_se"], tw["tangential"] + 2 * tw["tangential_se"],
                       color="C3", alpha=0.15)
            ax.axhline(tw["tangential"], color="C3", label=f"tracked video ({tw['n_impacts']} impacts) +- 2 se")
            ax.set_ylabel("tangential share kept at drum-wall impacts")
        else:
            g = r["grid"]
            ax.errorbar([h["x"] for h in g], [h["mean"] for h in g], yerr=[h["se"] for h in g], fmt="o", ms=4,
                        capsize=2, label="runs (mean over seeds +- se)")
            ax.plot(r["curve"]["x"], r["curve"]["distance_mps"], "-", color="C2", label="response surface")
            ax.set_ylabel("trimmed quantile distance, m/s")
        ax.axvspan(*r["interval"], color="C1", alpha=0.2, label="interval")
        ax.axvline(r["best"], color="C1", label=f"best {r['best']:.3f}")
        ax.axvline(r["truth"], color="k", ls="--", label=f"truth {r['truth']:g}")
        ax.set_xlabel("e_t (all contacts)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print("wrote", path)


if __name__ == "__main__":
    raise SystemExit(main())
