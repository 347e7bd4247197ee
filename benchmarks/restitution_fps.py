"""Error of e_n and v_in against frame rate, pixel scale and noise: what camera time buys.

Two sweeps, both scored against exact truth:

* ``rendered``: drop tests rendered (data_samples.render.render_drop), tracked
  by the project's tracker (tracking.track.track, drop mode) and analysed by
  restitution.restitution -- the whole chain a user runs. Sweeps frame rate,
  image scale and sensor noise.
* ``synthetic``: exact bounce trajectories with Gaussian centre noise added
  (no tracker), which isolates the fitting: frame rate x centre noise x scale,
  several seeds each.

Per configuration: impacts above 0.2 m/s (found / missed / invented), mean and
max |e_n error|, max |v_in error| (relative), the fraction of impacts whose
truth lies within the reported 1-sigma e_n_err (coverage), frames per drop
and run times. Prints a table, writes ``results/restitution_fps.json`` and
``results/restitution_fps.png`` next to this script.

Usage::

    python benchmarks/restitution_fps.py            # both sweeps (a few minutes)
    python benchmarks/restitution_fps.py --quick    # fewer configurations
    python benchmarks/restitution_fps.py --synthetic-only
    python benchmarks/restitution_fps.py --replot   # redraw the PNG from the JSON
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
LAWS = ({"model": "viscoelastic", "beta_v": 0.3}, {"model": "power", "v_c_mps": 0.3, "p": 0.15})
DROP_M = 0.08
DURATION_S = 0.7
V_MIN = 0.2


def score(imp, truth, fps, t_end):
    """Match measured impacts to truth; return the metrics dict."""
    t = truth.t_impact_s.to_numpy()
    nxt = np.r_[t[1:], np.inf]
    # scored: impacts above V_MIN whose rebound flight ends inside the clip (a
    # rebound cut by the end of the recording is measured, with a wide error)
    complete = ((truth.v_in_mps > V_MIN) & (truth.v_out_mps > 0) & (nxt < t_end - 5.0 / fps)).to_numpy()
    need = truth[complete]
    j = np.array([int(np.argmin(np.abs(t - x))) for x in imp.t_impact_s], dtype=int)
    dt = np.abs(imp.t_impact_s.to_numpy() - t[j]) if j.size else np.zeros(0)
    real = dt < 1.0 / fps
    invented = int((~real).sum() + (j[real].size - np.unique(j[real]).size))
    found = np.isin(need.index.to_numpy(), truth.index.to_numpy()[j[real]])
    m = truth.iloc[j[real]]
    sel = complete[j[real]]
    de = (imp.e_n.to_numpy()[real] - m.e_n.to_numpy())[sel]
    sig = imp.e_n_err.to_numpy()[real][sel]
    vrel = (imp.v_in_mps.to_numpy()[real] / m.v_in_mps.to_numpy() - 1)[sel]
    return {
        "impacts": int(sel.sum()), "missed": int((~found).sum()), "invented": invented,
        "mean_abs_de": float(np.mean(np.abs(de))) if de.size else float("nan"),
        "max_abs_de": float(np.max(np.abs(de))) if de.size else float("nan"),
        "max_abs_vrel": float(np.max(np.abs(vrel))) if vrel.size else float("nan"),
        "max_dt_frames": float(np.max(dt[real]) * fps) if real.any() else float("nan"),
        "abs_de": np.abs(de).tolist(), "sig": sig.tolist(),
    }


def merge(parts):
    """Pool per-seed scores of one configuration."""
    de = np.concatenate([p["abs_de"] for p in parts]) if parts else np.zeros(0)
    sig = np.concatenate([p["sig"] for p in parts]) if parts else np.zeros(0)
    return {
        "impacts": int(sum(p["impacts"] for p in parts)),
        "missed": int(sum(p["missed"] for p in parts)),
        "invented": int(sum(p["invented"] for p in parts)),
        "mean_abs_de": float(de.mean()) if de.size else float("nan"),
        "max_abs_de": float(de.max()) if de.size else float("nan"),
        "max_abs_vrel": float(max(p["max_abs_vrel"] for p in parts)),
        "max_dt_frames": float(max(p["max_dt_frames"] for p in parts)),
        "coverage_1sigma": float(np.mean(de < sig)) if de.size else float("nan"),
    }


def synthetic_tracks(path, fps, px_per_m, noise_px, seed, t_end):
    """Exact centre positions of a rendered-truth trajectory plus Gaussian noise (px)."""
    frames = np.arange(int(t_end * fps) + 1)
    t = frames / fps
    X, Y = path.state(t)
    rng = np.random.default_rng(seed)
    return pd.DataFrame({
        "frame": frames, "t_s": t, "particle": 0,
        "x_px": 300.0 + X * px_per_m + rng.normal(0, noise_px, t.size),
        "y_px": 700.0 - Y * px_per_m + rng.normal(0, noise_px, t.size),
        "r_px": 0.0025 * px_per_m,
    })


def sweep_synthetic(fps_list, noise_list, scale_list, seeds):
    from data_samples.drop_physics import drop_path
    from data_samples.laws import make_law

    from restitution import restitution

    rows = []
    for fps in fps_list:
        for noise in noise_list:
            for S in scale_list:
                parts, t_run = [], 0.0
                for seed in range(seeds):
                    law = make_law(LAWS[seed % len(LAWS)])
                    path = drop_path(radius_m=0.0025, x0_m=0.0, drop_height_m=DROP_M, vx_mps=0.0,
                                     omega0_radps=0.0, g_mps2=9.81, law=law, e_t=None,
                                     t_end_s=DURATION_S, v_rest_mps=9.81 / (2 * fps))
                    df = synthetic_tracks(path, fps, S, noise, seed, DURATION_S)
                    t0 = time.perf_counter()
                    try:
                        imp = restitution(df, fps, S, progress=False)
                    except ValueError as exc:
                        print(f"  synthetic fps={fps} noise={noise} S={S} seed={seed}: {exc}", file=sys.stderr)
                        continue
                    t_run += time.perf_counter() - t0
                    parts.append(score(imp, pd.DataFrame(path.impacts), fps, DURATION_S))
                if not parts:
                    continue
                r = merge(parts)
                r.update({"sweep": "synthetic", "fps": fps, "px_per_m": S, "noise": noise,
                          "noise_unit": "px (centre)", "runs": len(parts),
                          "frames_per_drop": int(DURATION_S * fps) + 1,
                          "restitution_s_per_drop": t_run / len(parts)})
                rows.append(r)
    return rows


def sweep_rendered(fps_list, noise_list, scale_list, workdir):
    from data_samples.render import render_drop
    from tracking.track import track

    from restitution import restitution

    rows = []
    for fps in fps_list:
        for noise in noise_list:
            for S in scale_list:
                parts, t_track, t_rest, t_render = [], 0.0, 0.0, 0.0
                for k, law in enumerate(LAWS):
                    out = Path(workdir) / f"r_{fps:g}_{noise:g}_{S:g}_{k}"
                    t0 = time.perf_counter()
                    r = render_drop(out, fps=fps, px_per_m=S, width_px=96, height_px=int(0.12 * S) + 40,
                                    drop_height_m=DROP_M, duration_s=DURATION_S, law=law,
                                    noise_sigma=noise, supersample=2, seed=k, progress=False)
                    t1 = time.perf_counter()
                    tracks = track(r.video_path, fps=fps, px_per_m=S, mode="drop", progress=False)
                    t2 = time.perf_counter()
                    try:
                        imp = restitution(tracks, fps, S, progress=False)
                    except ValueError as exc:
                        print(f"  rendered fps={fps} noise={noise} S={S} law={k}: {exc}", file=sys.stderr)
                        shutil.rmtree(out, ignore_errors=True)
                        continue
                    t3 = time.perf_counter()
                    t_render += t1 - t0
                    t_track += t2 - t1
                    t_rest += t3 - t2
                    parts.append(score(imp, pd.DataFrame(r.truth["impacts"]), fps, r.truth["duration_s"]))
                    shutil.rmtree(out, ignore_errors=True)
                if not parts:
                    continue
                res = merge(parts)
                n = len(parts)
                res.update({"sweep": "rendered", "fps": fps, "px_per_m": S, "noise": noise,
                            "noise_unit": "sensor sigma (fraction of full scale)", "runs": n,
                            "frames_per_drop": int(DURATION_S * fps) + 1,
                            "render_s_per_drop": t_render / n, "track_s_per_drop": t_track / n,
                            "restitution_s_per_drop": t_rest / n})
                rows.append(res)
    return rows


def table(rows):
    cols = ["sweep", "fps", "px_per_m", "noise", "runs", "impacts", "missed", "invented",
            "mean_abs_de", "max_abs_de", "max_abs_vrel", "coverage_1sigma", "frames_per_drop",
            "track_s_per_drop", "restitution_s_per_drop"]
    df = pd.DataFrame(rows)
    for c in cols:
        if c not in df:
            df[c] = np.nan
    return df[cols]


def plot(df, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5))
    noises = sorted(df.noise.unique())
    cmap = plt.get_cmap("viridis")
    scales = sorted(df.px_per_m.unique())
    for (sweep, S, noise), g in df.groupby(["sweep", "px_per_m", "noise"]):
        g = g.sort_values("fps")
        if sweep == "synthetic":
            style = dict(marker="o", ms=4, lw=1.2, color=cmap(noises.index(noise) / max(len(noises) - 1, 1)),
                         ls="-" if S == scales[-1] else ":")
            label = f"exact tracks + {noise:g} px noise ({1e6 * noise / S:.0f} um), {S:g} px/m"
        else:
            style = dict(marker="s", ms=6, lw=2.2, ls="--", color="C3" if S == scales[-1] else "C1",
                         alpha=1.0 if noise == min(noises) else 0.55)
            label = f"rendered + tracked, sensor noise {noise:g}, {S:g} px/m"
        a1.plot(g.fps, g.mean_abs_de.clip(lower=1e-8), label=label, **style)
        a2.plot(g.fps, g.max_abs_vrel.clip(lower=1e-9), label=label, **style)
    for a, ttl, lim in ((a1, "mean |e_n error|, impacts above 0.2 m/s", (0.005, "0.005: goal at >= 1500 fps")),
                        (a2, "max |v_in error| / v_in", (0.005, "0.5 %: goal"))):
        a.set_xscale("log")
        a.set_yscale("log")
        a.axhline(lim[0], color="k", lw=0.8, ls=":")
        a.text(260, lim[0] * 1.15, lim[1], fontsize=8)
        a.set_xlabel("frame rate (frames/s)")
        a.xaxis.set_major_locator(FixedLocator([250, 500, 1000, 2000, 5000]))
        a.xaxis.set_major_formatter(ScalarFormatter())
        a.xaxis.set_minor_formatter(NullFormatter())
        a.set_title(ttl, fontsize=10)
        a.grid(True, which="both", alpha=0.3)
    a1.legend(fontsize=6.5, loc="upper right", ncol=1)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer configurations")
    ap.add_argument("--synthetic-only", action="store_true", help="skip the render + track sweep")
    ap.add_argument("--out", default=str(RESULTS), help="folder for the JSON and PNG")
    ap.add_argument("--replot", action="store_true", help="redraw the PNG from the JSON only")
    args = ap.parse_args(argv)
    if args.replot:
        rows = json.loads((Path(args.out) / "restitution_fps.json").read_text())["rows"]
        plot(pd.DataFrame(rows), Path(args.out) / "restitution_fps.png")
        return 0
    fps_all = [250.0, 500.0, 1000.0, 2000.0, 5000.0]
    t0 = time.perf_counter()
    if args.quick:
        syn = sweep_synthetic([250.0, 1000.0, 5000.0], [0.05, 0.2], [5000.0], seeds=4)
    else:
        syn = sweep_synthetic(fps_all + [1500.0, 3000.0], [0.02, 0.05, 0.1, 0.2], [2500.0, 5000.0], seeds=6)
    rend = []
    if not args.synthetic_only:
        work = tempfile.mkdtemp(prefix="restitution_bench_")
        try:
            if args.quick:
                rend = sweep_rendered([500.0, 2000.0], [0.008], [5000.0], work)
            else:
                rend = sweep_rendered(fps_all, [0.008, 0.04], [2500.0, 5000.0], work)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    df = table(syn + rend).sort_values(["sweep", "px_per_m", "noise", "fps"])
    with pd.option_context("display.width", 200, "display.max_rows", 500,
                           "display.float_format", lambda x: f"{x:.3g}"):
        print(df.to_string(index=False))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()
    payload = {
        "benchmark": "restitution_fps",
        "machine": {"cpus": os.cpu_count(), "loadavg_1_5_15": load},
        "wall_s": time.perf_counter() - t0,
        "settings": {"drop_height_m": DROP_M, "duration_s": DURATION_S, "v_min_mps": V_MIN,
                     "laws": LAWS, "ball_radius_m": 0.0025},
        "rows": json.loads(df.to_json(orient="records")),
    }
    (out / "restitution_fps.json").write_text(json.dumps(payload, indent=1))
    plot(df, out / "restitution_fps.png")
    print(f"wrote {out / 'restitution_fps.json'} and {out / 'restitution_fps.png'} "
          f"(load average {load[0]:.1f} on {os.cpu_count()} cpus)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
