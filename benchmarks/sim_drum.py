"""Benchmark: the gravity drum without rotor, N = 5000 balls (e_n = 0.8 ball-ball and wall).

The balls start at 1 m/s in random directions and fall into a bed; the table
gives collisions per wall second, events per second and wall seconds per
simulated second over the first simulated second (flight, impact, settling),
plus how many balls rest at the end. Collisions are also counted per CPU second of the process (a shared machine's load
slows the wall clock more than the CPU clock). Writes benchmarks/results/sim_drum.json.

    .venv/bin/python benchmarks/sim_drum.py [--balls 5000] [--duration 1.0] [--speed 1.0]
"""

from __future__ import annotations

import argparse
import json
import time
from _results import write_result


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--balls", type=int, default=5000)
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds")
    ap.add_argument("--speed", type=float, default=1.0, help="initial speed, m/s")
    args = ap.parse_args(argv)
    from simulator.driver import build_system, warm_up
    from simulator.kinds import CONTACT_NAMES, N_CONTACT, N_CROSS, N_EVENTS, N_RESTS, N_STALE, N_WAKES
    from simulator.scene import load_scene

    warm_up()
    sc = load_scene({
        "scene": {"type": "mill", "duration_s": args.duration, "seed": 1},
        "balls": {"count": args.balls, "radius_m": 0.0025, "speed_mps": args.speed},
        "drum": {"radius_m": 0.065, "length_m": 0.15},
        "contact": {"ball_ball": {"e_n": 0.8}},
    })
    system, _ = build_system(sc)
    rows = []
    t_prev = 0.0
    print(f"{'t_s':>5} {'coll/s':>10} {'events/s':>10} {'wall s/sim s':>12} {'resting':>8}")
    step = args.duration / 10
    for k in range(1, 11):
        c0 = int(system.rec.cnt[:N_CONTACT].sum())
        e0 = int(system.rec.cnt[N_EVENTS])
        w0 = time.perf_counter()
        p0 = time.process_time()
        system.run_to(k * step)
        wall = time.perf_counter() - w0
        cpu = time.process_time() - p0
        c = int(system.rec.cnt[:N_CONTACT].sum()) - c0
        e = int(system.rec.cnt[N_EVENTS]) - e0
        r = {"t_s": k * step, "collisions": c, "events": e, "wall_s": wall, "cpu_s": cpu, "collisions_per_s": c / wall if wall else None,
             "events_per_s": e / wall if wall else None, "wall_s_per_sim_s": wall / step,
             "resting": int(system.balls.resting.sum())}
        rows.append(r)
        print(f"{r['t_s']:>5.2f} {c / max(wall, 1e-9):>10.3g} {e / max(wall, 1e-9):>10.3g} {wall / step:>12.3g} {r['resting']:>8}",
              flush=True)
    total_wall = sum(r["wall_s"] for r in rows)
    total_cpu = sum(r["cpu_s"] for r in rows)
    cnt = system.rec.cnt
    total = {
        "collisions_by_type": {CONTACT_NAMES[c]: int(cnt[c]) for c in range(N_CONTACT)},
        "events": int(cnt[N_EVENTS]), "cell_crossings": int(cnt[N_CROSS]), "stale": int(cnt[N_STALE]),
        "rests": int(cnt[N_RESTS]), "wakes": int(cnt[N_WAKES]), "wall_s": total_wall, "cpu_s": total_cpu,
        "collisions_per_cpu_s": int(cnt[:N_CONTACT].sum()) / total_cpu,
        "collisions_per_s": int(cnt[:N_CONTACT].sum()) / total_wall, "events_per_s": int(cnt[N_EVENTS]) / total_wall,
    }
    print("total:", json.dumps(total))
    write_result("sim_drum", {"balls": args.balls, "duration_s": args.duration, "rows": rows, "total": total})


if __name__ == "__main__":
    main()
