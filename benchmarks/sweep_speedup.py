"""Sweep throughput: the same 8 runs serially (one worker) and on 2 workers.

Each run is a periodic elastic box sized to take about ``--run-s`` wall seconds
(default 10 s). Prints the two wall times and their ratio and writes
``benchmarks/results/sweep_speedup.json``. The target of issue 8 is a ratio of
at least 1.8 on 2 workers.

Usage: python benchmarks/sweep_speedup.py [--run-s 10] [--runs 8]
"""

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from simulator import simulate
from simulator.sweep import sweep

BOX = """
[scene]
type = "box"
duration_s = {duration}
seed = 1

[balls]
count = 2000
radius_m = 0.0025
density_kg_m3 = 7800.0
speed_mps = 1.0

[box]
packing_fraction = 0.3
periodic = true

[gravity]
g_mps2 = 0.0

[contact.ball_ball]
e_n = 1.0
e_t = 1.0
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run-s", type=float, default=10.0, help="target wall seconds per run")
    ap.add_argument("--runs", type=int, default=8, help="number of runs")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        # calibrate the simulated duration so that one run takes about run_s wall seconds
        (d / "box.toml").write_text(BOX.format(duration=0.2))
        simulate(str(d / "box.toml"), d / "warm", progress=False)  # compile once
        t0 = time.perf_counter()
        simulate(str(d / "box.toml"), d / "probe", progress=False)
        per_sim_s = (time.perf_counter() - t0) / 0.2
        duration = a.run_s / per_sim_s
        (d / "box.toml").write_text(BOX.format(duration=round(duration, 4)))
        seeds = ", ".join(str(i + 1) for i in range(a.runs))
        (d / "sweep.toml").write_text(f'[sweep]\nbase = "box.toml"\nseeds = [{seeds}]\n')
        walls = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            table = sweep(d / "sweep.toml", d / f"out{workers}", n_workers=workers, progress=False)
            walls[workers] = time.perf_counter() - t0
            assert (table["status"] == "ok").all(), table
        run_walls = table["wall_time_s"].tolist()
    res = {
        "runs": a.runs,
        "run_wall_s_mean": sum(run_walls) / len(run_walls),
        "sweep_wall_s_1_worker": walls[1],
        "sweep_wall_s_2_workers": walls[2],
        "speedup_2_workers": walls[1] / walls[2],
        "cores": os.cpu_count(),
    }
    print(f"{a.runs} runs of about {res['run_wall_s_mean']:.1f} s each")
    print(f"  1 worker : {walls[1]:8.1f} s")
    print(f"  2 workers: {walls[2]:8.1f} s   speed-up {res['speedup_2_workers']:.2f}x")
    out = Path(__file__).parent / "results" / "sweep_speedup.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
