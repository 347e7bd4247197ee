"""Benchmark: the elastic periodic box at N = 1e3, 1e4, 1e5 and packing 0.1, 0.3.

Prints a table and writes benchmarks/results/sim_box.json: ball-ball collisions
per wall second and per CPU second of the process (other jobs on a shared machine slow the
wall clock more than the CPU clock; cell crossings and stale events counted apart), events per
second, wall seconds per simulated second, and the cost per collision against
N. Kernels are compiled (or loaded from cache) before any timing. Usage:

    .venv/bin/python benchmarks/sim_box.py [--collisions 2e6] [--sizes 1000 10000 100000]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from _results import write_result


def box_scene(n, phi, seed=1):
    """The benchmark's scene: ``n`` balls of 2.5 mm at 1 m/s in a periodic box of packing ``phi``,
    elastic, no gravity."""
    return {
        "scene": {"type": "box", "duration_s": 1.0, "seed": seed},
        "balls": {"count": n, "radius_m": 0.0025, "speed_mps": 1.0},
        "box": {"packing_fraction": phi, "periodic": True},
        "collapse": {"tc_s": 0.0},
    }


def one(n, phi, n_coll, seed=1, cell_width=None):
    from simulator.driver import build_system, warm_up
    from simulator.kinds import C_BALL_BALL, N_CROSS, N_EVENTS, N_STALE
    from simulator.scene import load_scene

    warm_up()
    sc = load_scene(box_scene(n, phi, seed))
    system, _ = build_system(sc, cell_width_factor=cell_width)
    # equilibrate (5 collisions per ball), untimed
    t = 0.0
    while system.rec.cnt[C_BALL_BALL] < 5 * n:
        t += 0.002
        system.run_to(t)
    c0 = int(system.rec.cnt[C_BALL_BALL])
    e0 = int(system.rec.cnt[N_EVENTS])
    x0 = int(system.rec.cnt[N_CROSS])
    s0 = int(system.rec.cnt[N_STALE])
    t_sim0 = system.time
    # one chunk sized from the measured rate, so the driver loop costs nothing
    rate_sim = c0 / t_sim0
    w0 = time.perf_counter()
    p0 = time.process_time()
    system.run_to(t_sim0 + n_coll / rate_sim)
    wall = time.perf_counter() - w0
    cpu = time.process_time() - p0
    coll = int(system.rec.cnt[C_BALL_BALL]) - c0
    ev = int(system.rec.cnt[N_EVENTS]) - e0
    return {
        "n": n,
        "phi": phi,
        "collisions": coll,
        "events": ev,
        "cell_crossings": int(system.rec.cnt[N_CROSS]) - x0,
        "stale": int(system.rec.cnt[N_STALE]) - s0,
        "wall_s": wall,
        "cpu_s": cpu,
        "sim_s": system.time - t_sim0,
        "collisions_per_s": coll / wall,
        "collisions_per_cpu_s": coll / cpu,
        "events_per_s": ev / wall,
        "wall_s_per_sim_s": wall / (system.time - t_sim0),
        "ns_per_collision": wall / coll * 1e9,
        "cpu_ns_per_collision": cpu / coll * 1e9,
        "cell_width_factor": system.cell_width_factor,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--collisions", type=float, default=2e6, help="timed collisions per case")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000, 100_000])
    ap.add_argument("--phis", type=float, nargs="+", default=[0.1, 0.3])
    ap.add_argument("--cell-width", type=float, default=None,
                    help="cell width in ball diameters (default: simulator.cells.DEFAULT_WIDTH_FACTOR)")
    args = ap.parse_args(argv)
    rows = []
    print("load average before:", os.getloadavg())
    print(f"{'N':>7} {'phi':>4} {'coll/s':>10} {'coll/cpu s':>10} {'events/s':>10} {'cross/coll':>10} "
          f"{'stale/coll':>10} {'ns/coll':>8} {'cpu ns/coll':>11} {'wall s/sim s':>12}")
    for phi in args.phis:
        for n in args.sizes:
            r = one(n, phi, int(args.collisions), cell_width=args.cell_width)
            rows.append(r)
            print(f"{n:>7} {phi:>4} {r['collisions_per_s']:>10.3g} {r['collisions_per_cpu_s']:>10.3g} "
                  f"{r['events_per_s']:>10.3g} "
                  f"{r['cell_crossings'] / r['collisions']:>10.2f} {r['stale'] / r['collisions']:>10.2f} "
                  f"{r['ns_per_collision']:>8.0f} {r['cpu_ns_per_collision']:>11.0f} {r['wall_s_per_sim_s']:>12.3g}", flush=True)
    # cost per collision against N: slope of log(ns/coll) vs log N per packing fraction
    # (wall and CPU), and the CPU cost ratio from one size to the next (a log law gives
    # log(10 N) / log(N) per decade: x1.25 from 1e4 to 1e5)
    growth = {}
    growth_cpu = {}
    steps = {}
    for phi in args.phis:
        sel = [r for r in rows if r["phi"] == phi]
        if len(sel) >= 2:
            x = np.log([r["n"] for r in sel])
            growth[str(phi)] = float(np.polyfit(x, np.log([r["ns_per_collision"] for r in sel]), 1)[0])
            growth_cpu[str(phi)] = float(np.polyfit(x, np.log([r["cpu_ns_per_collision"] for r in sel]), 1)[0])
            steps[str(phi)] = {f"{a['n']}->{b['n']}": b["cpu_ns_per_collision"] / a["cpu_ns_per_collision"]
                               for a, b in zip(sel, sel[1:])}
    print("cost per collision ~ N^k, k =", {k: round(v, 3) for k, v in growth.items()},
          "(wall),", {k: round(v, 3) for k, v in growth_cpu.items()}, "(CPU)")
    print("CPU cost ratio per step:", {k: {a: round(b, 2) for a, b in v.items()} for k, v in steps.items()})
    print("load average after:", os.getloadavg())
    write_result("sim_box", {"rows": rows, "cost_exponent_vs_n": growth, "cpu_cost_exponent_vs_n": growth_cpu,
                             "cpu_cost_ratio_per_step": steps})


if __name__ == "__main__":
    main()
