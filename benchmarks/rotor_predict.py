"""Ball-rotor contact prediction: predictions per second, cheap-rejection share, and oracle agreement.

Prints two tables and writes benchmarks/results/rotor_predict.json.

1. Throughput: random flights in the reference drum (0.065 m radius, 0.15 m long; balls of 2.5 mm
   radius anywhere between hub and drum, speeds up to 15 m/s in random directions) against the reference
   rotor, for fixed search horizons t_hi - t0 (the engine passes the ball's next other event, typically
   well below a millisecond in a dense mill). Compile time is kept out of the timed region.
2. Agreement with the brute-force oracle of tests/test_rotor_oracle.py on --flights random flights
   (default 125,000) over five rotors (reference, 3000 rpm, 1 mm blades, reversed 3-blade, still):
   random, near-tip, grazing (tip, edges, corners, faces), and touching starts.

Usage: .venv/bin/python benchmarks/rotor_predict.py [--flights N] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from simulator.rotor_predict import (  # noqa: E402
    OUT_ITER, OUT_SEARCHED, OUT_SIZE, STATUS_HIT, STATUS_RECHECK, predict_rotor)
from test_rotor_oracle import (  # noqa: E402
    G, RADIUS, ROTORS, failures, make_flights, rotor_arrays, run_check, N_KINDS)


@njit  # not cached: numba's cache would not notice changes in the predictor it calls
def _predict_all(r0s, v0s, t0s, this, radius, g, omega, hub_r, th0, hb, rr, rt, xlo, xhi, stats):
    out = np.zeros(OUT_SIZE)
    for i in range(r0s.shape[0]):
        st = predict_rotor(r0s[i], v0s[i], t0s[i], this[i], radius, g, omega[0], hub_r, th0, hb, rr, rt,
                           xlo, xhi, out, omega[1], omega[2])
        stats[i, 0] = st
        stats[i, 1] = out[OUT_SEARCHED]
        stats[i, 2] = out[OUT_ITER]


def _drum_flights(n, horizon, seed):
    rng = np.random.default_rng(seed)
    hub, drum, half = 0.015, 0.065, 0.075
    rho = np.sqrt(rng.uniform((hub + RADIUS) ** 2, (drum - RADIUS) ** 2, n))
    ang = rng.uniform(0, 2 * np.pi, n)
    r0 = np.column_stack([rng.uniform(-half + RADIUS, half - RADIUS, n), rho * np.cos(ang),
                          rho * np.sin(ang)])
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    v0 = d * (15.0 * rng.random(n) ** 1.5)[:, None]
    t0 = rng.uniform(0, 1.0, n)
    return r0, v0, t0, t0 + horizon


def throughput(n, rotor_name="reference_1300rpm"):
    rotor = rotor_arrays(ROTORS[rotor_name])
    rows = []
    warm = _drum_flights(100, 1e-3, 0)
    stats = np.zeros((100, 3))
    t = time.perf_counter()
    _predict_all(*warm, RADIUS, G, *rotor, stats)
    compile_s = time.perf_counter() - t
    for horizon in (1e-4, 1e-3, 1e-2):
        fl = _drum_flights(n, horizon, 1)
        stats = np.zeros((n, 3))
        best = np.inf
        for _ in range(3):
            t = time.perf_counter()
            _predict_all(*fl, RADIUS, G, *rotor, stats)
            best = min(best, time.perf_counter() - t)
        searched = stats[:, 1]
        rows.append({
            "rotor": rotor_name,
            "horizon_s": horizon,
            "flights": n,
            "predictions_per_s": n / best,
            "us_per_prediction": 1e6 * best / n,
            "rejected_cheaply_share": float(np.mean(searched == 0)),
            "blades_searched_per_flight": float(searched.mean()),
            "steps_per_searched_blade": float(stats[:, 2].sum() / max(searched.sum(), 1)),
            "hit_share": float(np.mean(stats[:, 0] == STATUS_HIT)),
            "recheck_share": float(np.mean(stats[:, 0] == STATUS_RECHECK)),
        })
    return compile_s, rows


def agreement(n_total):
    per = int(math.ceil(n_total / len(ROTORS)))
    rows = []
    for k, (name, table) in enumerate(ROTORS.items()):
        rotor = rotor_arrays(table)
        flights = make_flights(rotor, per, seed=1000 + k)
        t = time.perf_counter()
        res = run_check(rotor, flights)
        dt = time.perf_counter() - t
        fail = failures(res, flights[2], flights[3])
        hit = res[:, 0] == STATUS_HIT
        start = np.minimum(res[:, 8], 0.0)
        rows.append({
            "rotor": name,
            "flights": int(len(res)),
            "hits": int(hit.sum()),
            "hits_by_kind": [int(hit[flights[4] == j].sum()) for j in range(N_KINDS)],
            "rechecks": int((res[:, 0] == STATUS_RECHECK).sum()),
            "failures": {key: int(len(v)) for key, v in fail.items()},
            "deepest_penetration_beyond_start_R": float(-(res[:, 4] - start).min()),
            "largest_gap_at_hit_R": float(res[hit, 3].max()) if hit.any() else 0.0,
            "check_wall_s": dt,
        })
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=125_000,
                    help="flights judged by the oracle, in all (default 125000)")
    ap.add_argument("--throughput-flights", type=int, default=200_000,
                    help="flights per horizon for the throughput table (default 200000)")
    ap.add_argument("--quick", action="store_true", help="small sizes, for a smoke run")
    args = ap.parse_args(argv)
    if args.quick:
        args.flights, args.throughput_flights = 5000, 20000
    load = os.getloadavg()
    compile_s, thr = throughput(args.throughput_flights)
    print(f"machine load (1/5/15 min): {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"{os.cpu_count()} cores; compile {compile_s:.2f} s")
    print(f"{'horizon':>9} {'pred/s':>10} {'us/pred':>8} {'rejected':>9} {'blades':>7} "
          f"{'steps/bl':>9} {'hits':>6} {'recheck':>8}")
    for r in thr:
        print(f"{r['horizon_s']:9.0e} {r['predictions_per_s']:10.3g} {r['us_per_prediction']:8.3f} "
              f"{r['rejected_cheaply_share']:9.3f} {r['blades_searched_per_flight']:7.3f} "
              f"{r['steps_per_searched_blade']:9.1f} {r['hit_share']:6.3f} {r['recheck_share']:8.1e}")
    agr = agreement(args.flights)
    print()
    print(f"{'rotor':>18} {'flights':>8} {'hits':>6} {'fails':>6} {'recheck':>8} "
          f"{'pen>start/R':>12} {'gap@hit/R':>10}")
    for r in agr:
        print(f"{r['rotor']:>18} {r['flights']:8d} {r['hits']:6d} {sum(r['failures'].values()):6d} "
              f"{r['rechecks']:8d} {r['deepest_penetration_beyond_start_R']:12.2e} "
              f"{r['largest_gap_at_hit_R']:10.2e}")
    total = sum(r["flights"] for r in agr)
    fails = sum(sum(r["failures"].values()) for r in agr)
    print(f"oracle agreement: {total} flights, {fails} failures")
    result = {
        "benchmark": "rotor_predict",
        "load_avg_1_5_15": list(load),
        "cores": os.cpu_count(),
        "compile_s": compile_s,
        "throughput": thr,
        "agreement": agr,
        "agreement_flights": total,
        "agreement_failures": fails,
    }
    out = HERE / "results" / "rotor_predict.json"
    out.parent.mkdir(exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(out)
    print(f"wrote {out.relative_to(HERE.parent)}")
    return 0 if fails == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
