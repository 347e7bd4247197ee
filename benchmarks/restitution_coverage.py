"""Do the reported e_n_err cover the truth? Coverage over many rendered and tracked impacts.

Drop tests are rendered with exact truth (data_samples.render.render_drop),
tracked by the project's tracker (tracking.track.track, drop mode) and
analysed by restitution.restitution with its default error model. For every
impact above 0.2 m/s whose rebound is inside the clip the pull
``z = (e_n - truth) / e_n_err`` is recorded; per condition (look x sensor
noise x frame rate) the table gives the fraction with ``|z| < 1`` (a 1-sigma
error should give about 0.68) and ``|z| < 2`` (about 0.95), and the median
``|z|`` (0.67 for a Gaussian).

The tracks are cached (``--cache``, default a folder under the system's temp
dir) so that the error model can be re-scored without rendering again.
Writes ``results/restitution_coverage.json`` next to this script.

Usage::

    python benchmarks/restitution_coverage.py              # all conditions, 4 drops each
    python benchmarks/restitution_coverage.py --drops 2    # fewer impacts
    python benchmarks/restitution_coverage.py --centre-bias-gradient 0   # score another setting
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
LAWS = ({"model": "viscoelastic", "beta_v": 0.3}, {"model": "power", "v_c_mps": 0.3, "p": 0.15}, "constant")
LOOKS = ("backlit", "frontlit")
NOISES = (0.008, 0.05)
FPS = (500.0, 1500.0, 3000.0)
PX_PER_M = 5000.0
DROP_M = 0.08
DURATION_S = 0.7
V_MIN = 0.2


def drop(cache, look, noise, fps, k):
    """Tracks and truth of drop ``k`` of one condition (rendered and tracked once, then cached)."""
    from data_samples.render import render_drop
    from tracking.track import track

    name = f"{look}_{noise:g}_{fps:g}_{k}"
    tp, jp = cache / f"{name}.parquet", cache / f"{name}.json"
    if tp.exists() and jp.exists():
        return pd.read_parquet(tp), json.loads(jp.read_text())
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        r = render_drop(Path(tmp) / "v", fps=fps, px_per_m=PX_PER_M, width_px=96, height_px=560,
                        drop_height_m=DROP_M, duration_s=DURATION_S, law=LAWS[k % len(LAWS)],
                        e_n=0.8, look=look, noise_sigma=noise, supersample=2,
                        seed=1000 + k, progress=False)
        tracks = track(r.video_path, fps=fps, px_per_m=PX_PER_M, mode="drop", progress=False)
        truth = {"impacts": pd.DataFrame(r.truth["impacts"]).to_dict("list"),
                 "duration_s": r.truth["duration_s"]}
        exact = pd.read_csv(Path(r.video_path).parent / r.truth["truth_tracks"])
    exact.to_parquet(cache / f"{name}.truth.parquet")
    tracks.to_parquet(tp.with_suffix(".tmp"))
    os.replace(tp.with_suffix(".tmp"), tp)
    jp.write_text(json.dumps(truth))
    return tracks, truth


def pulls(imp, truth, fps):
    """Pulls (e_n - truth) / e_n_err of the scored impacts, and the count of missed ones."""
    tr = pd.DataFrame(truth["impacts"])
    t = tr.t_impact_s.to_numpy()
    nxt = np.r_[t[1:], np.inf]
    ok = ((tr.v_in_mps > V_MIN) & (tr.v_out_mps > 0) & (nxt < truth["duration_s"] - 5.0 / fps)).to_numpy()
    j = np.array([int(np.argmin(np.abs(t - x))) for x in imp.t_impact_s], dtype=int)
    real = np.abs(imp.t_impact_s.to_numpy() - t[j]) < 1.0 / fps
    sel = real & ok[j]
    z = ((imp.e_n.to_numpy() - tr.e_n.to_numpy()[j]) / imp.e_n_err.to_numpy())[sel]
    return z, int(ok.sum() - np.unique(j[sel]).size)


def summary(z):
    a = np.abs(np.asarray(z))
    return {"impacts": int(a.size), "within_1sigma": float(np.mean(a < 1)) if a.size else np.nan,
            "within_2sigma": float(np.mean(a < 2)) if a.size else np.nan,
            "median_abs_pull": float(np.median(a)) if a.size else np.nan}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drops", type=int, default=4, help="drops per condition")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "restitution_coverage_cache",
                    help="folder for the cached tracks")
    ap.add_argument("--centre-sys-px", type=float, default=None,
                    help="override restitution's centre systematic (px); default: its default")
    ap.add_argument("--centre-bias-gradient", type=float, default=None,
                    help="override restitution's centre bias gradient (px per px); default: its default")
    ap.add_argument("--no-write", action="store_true", help="print only, do not write the JSON")
    args = ap.parse_args(argv)
    from restitution import restitution

    args.cache.mkdir(parents=True, exist_ok=True)
    kw = {} if args.centre_sys_px is None else {"centre_sys_px": args.centre_sys_px}
    if args.centre_bias_gradient is not None:
        kw["centre_bias_gradient"] = args.centre_bias_gradient
    rows, allz, t0 = [], [], time.perf_counter()
    for look in LOOKS:
        for noise in NOISES:
            for fps in FPS:
                zs, missed, failed = [np.zeros(0)], 0, []
                for k in range(args.drops):
                    tracks, truth = drop(args.cache, look, noise, fps, k)
                    try:
                        imp = restitution(tracks, fps, PX_PER_M, progress=False, **kw)
                    except ValueError as exc:  # the tracks are unusable: say so, score the rest
                        failed.append(f"drop {k}: {exc}")
                        print(f"  {look} noise={noise:g} fps={fps:g} drop {k}: {exc}", file=sys.stderr)
                        continue
                    z, m = pulls(imp, truth, fps)
                    zs.append(z)
                    missed += m
                z = np.concatenate(zs)
                allz.append(z)
                row = {"look": look, "noise": noise, "fps": fps, "drops": args.drops,
                       "failed_drops": len(failed), "missed": missed}
                row.update(summary(z))
                row["failures"] = failed
                rows.append(row)
                print(f"{look:9s} noise={noise:<6g} fps={fps:<6g} n={row['impacts']:3d} missed={missed} "
                      f"1s={row['within_1sigma']:.2f} 2s={row['within_2sigma']:.2f} "
                      f"med|z|={row['median_abs_pull']:.2f}", file=sys.stderr, flush=True)
    total = summary(np.concatenate(allz))
    df = pd.DataFrame(rows).drop(columns="failures")
    print(df.to_string(index=False, float_format=lambda x: f"{x:.3g}"))
    print(f"all: {total}")
    if not args.no_write:
        RESULTS.mkdir(exist_ok=True)
        out = {"benchmark": "restitution_coverage", "machine": {"cpus": os.cpu_count(),
               "loadavg_1_5_15": list(os.getloadavg())}, "wall_s": time.perf_counter() - t0,
               "settings": {"px_per_m": PX_PER_M, "drop_height_m": DROP_M, "duration_s": DURATION_S,
                            "v_min_mps": V_MIN, "laws": list(LAWS), "restitution_kwargs": kw},
               "all": total, "rows": rows}
        tmp = RESULTS / "restitution_coverage.json.tmp"
        tmp.write_text(json.dumps(out, indent=1))
        os.replace(tmp, RESULTS / "restitution_coverage.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
