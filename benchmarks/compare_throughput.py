"""Throughput of the compare building blocks, over problem size.

* bootstrap_distances: W1 + KS + JS with 500 resamples, samples of n balls each;
* visible_balls: the observation model for N balls of one frame (4 blades);
* fit_camera_from_image: rim + hub fit on a synthetic 640 x 600 frame;
* write_recording: frames of 500 simulated balls (3-D), 100 tracked (2-D with trails), a 320x300 video.

Prints a table and writes benchmarks/results/compare_throughput.json. Each figure is the median of
``--repeat`` timed calls after one untimed warm-up. Timings on a shared machine are noisy: read
them as rates and ratios, not as absolute promises.

    .venv/bin/python benchmarks/compare_throughput.py [--repeat 5] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from compare.camera import ChamberCamera, fit_camera_from_image
from compare.geometry import MillGeometry
from compare.metrics import bootstrap_distances
from compare.observe import visible_balls
from compare.recording import write_recording


def timed(fn, repeat):
    fn()  # warm-up (imports, caches)
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return float(np.median(out))


def charge(rng, n, geom, r=0.0025):
    phi = rng.uniform(0, 2 * np.pi, n)
    rad = rng.uniform(geom.hub_radius_m + r, geom.drum_radius_m - r, n)
    x = rng.uniform(-geom.wall_x_m + r, geom.wall_x_m - r, n)
    return np.c_[x, rad * np.cos(phi), rad * np.sin(phi)]


def synthetic_frame(cam, geom, h=600, w=640):
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    p = cam.unproject(np.stack([xx, yy], -1))
    rr = np.hypot(p[..., 1], p[..., 2])
    img = np.where(rr <= geom.drum_radius_m, 180.0, 15.0)
    img[rr <= geom.hub_radius_m] = 30.0
    return np.clip(img + np.random.default_rng(0).normal(0, 6, img.shape), 0, 255).astype(np.uint8)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="timed calls per case (median reported)")
    ap.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(1)
    geom = MillGeometry.simple_rotor()
    cam = ChamberCamera(px_per_m=4300.0, cx_px=319.5, cy_px=299.5, wall_x_m=geom.wall_x_m)
    rows = []

    for n in ([200, 1000] if args.quick else [200, 1000, 4000]):
        a, b = rng.rayleigh(1.0, n), rng.rayleigh(1.1, n)
        s = timed(lambda: bootstrap_distances(a, b, n_boot=500, seed=0), args.repeat)
        rows.append({"case": "bootstrap_distances (3 distances, 500 resamples)", "size": n, "seconds": s,
                     "rate": f"{500 / s:.0f} resamples/s"})

    for n in ([1000, 4000] if args.quick else [1000, 4000, 16000]):
        p = charge(rng, n, geom)
        s = timed(lambda: visible_balls(p, 0.0025, cam, geom, 0.01, depth_m=0.02), args.repeat)
        rows.append({"case": "visible_balls (depth 20 mm, 4 blades)", "size": n, "seconds": s,
                     "rate": f"{n / s / 1e6:.2f} M balls/s"})

    frame = synthetic_frame(cam, geom)
    s = timed(lambda: fit_camera_from_image(frame, geom.drum_radius_m, hub_radius_m=geom.hub_radius_m), args.repeat)
    rows.append({"case": "fit_camera_from_image (640x600, rim + hub)", "size": 1, "seconds": s,
                 "rate": f"{1 / s:.1f} frames/s"})

    n_frames = 50 if args.quick else 200
    n_sim, n_trk = 500, 100
    t = np.arange(n_frames) / 1000.0
    pos = charge(rng, n_sim * n_frames, geom)
    traj = pd.DataFrame({"frame": np.repeat(np.arange(n_frames), n_sim), "t_s": np.repeat(t, n_sim),
                         "particle": np.tile(np.arange(n_sim), n_frames), "x_m": pos[:, 0], "y_m": pos[:, 1],
                         "z_m": pos[:, 2], "vx_mps": 1.0, "vy_mps": 0.5, "vz_mps": 0.0})
    tracks = pd.DataFrame({"frame": np.repeat(np.arange(n_frames), n_trk), "t_s": np.repeat(t, n_trk),
                           "particle": np.tile(np.arange(n_trk), n_frames),
                           "x_px": rng.uniform(0, 320, n_trk * n_frames), "y_px": rng.uniform(0, 300, n_trk * n_frames),
                           "r_px": 5.0})
    small = synthetic_frame(ChamberCamera(2150.0, 159.5, 149.5, wall_x_m=geom.wall_x_m), geom, 300, 320)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.rrd"

        def write():
            write_recording(out, video=((tt, small) for tt in t), tracks=tracks, trajectories=traj, geometry=geom,
                            series={"median_speed": {"simulation": (t, np.ones_like(t))}}, overwrite=True)

        s = timed(write, args.repeat)
        size_mb = out.stat().st_size / 1e6
    rows.append({"case": f"write_recording ({n_sim} sim balls, {n_trk} tracks + trails, 320x300 video)",
                 "size": n_frames, "seconds": s, "rate": f"{n_frames / s:.0f} frames/s, {size_mb:.1f} MB"})

    width = max(len(r["case"]) for r in rows)
    print(f"{'case':<{width}}  {'size':>6}  {'median s':>9}  rate")
    for r in rows:
        print(f"{r['case']:<{width}}  {r['size']:>6}  {r['seconds']:>9.4f}  {r['rate']}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"(load average {load:.2f} on {os.cpu_count()} cores; median of {args.repeat} runs)")
    res_dir = Path(__file__).with_name("results")
    res_dir.mkdir(exist_ok=True)
    payload = {"benchmark": "compare_throughput", "python": sys.version.split()[0], "machine": platform.machine(),
               "cpu_count": os.cpu_count(), "load_average_1min": load, "repeat": args.repeat, "quick": args.quick,
               "rows": rows}
    (res_dir / "compare_throughput.json").write_text(json.dumps(payload, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
