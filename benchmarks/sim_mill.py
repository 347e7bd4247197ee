"""Benchmark: the reference mill with its rotor (scenes/reference_mill.toml), 5000 balls.

For each rotor speed the run starts from the shipped scene (balls at 1 m/s in random
directions, rotor turning from t = 0) and is timed in ten equal slices of the simulated
duration: collisions per wall second, events per wall second, wall seconds per simulated
second and the share of ball-rotor collisions; at the end, the share of a full
re-prediction's time spent searching the rotor. Collisions are also counted per CPU second of the process (a shared machine's load
slows the wall clock more than the CPU clock). Writes benchmarks/results/sim_mill.json (or ``--out``).

Two rates are reported per speed, labelled: ``collisions_per_cpu_s`` over the whole run (the figure a
user sees for a run of that length from the shipped start) and ``collisions_per_cpu_s_second_half``
over the second half of the simulated time only. The start is a transient (balls in free flight from
equal speeds: more events per collision), so for a run of a second or more, the usual length of a
study (``--duration 1``), the two agree more closely. The rotor share is measured on a re-prediction
compiled as the event loop is (without reference counting); ``rotor_prediction_share_refcounted`` is
that of ``engine.predict_all``, the figure of earlier runs.

    .venv/bin/python benchmarks/sim_mill.py [--rpm 1300 ...] [--duration 0.2] [--balls 5000] [--out sim_mill]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import time
from _results import write_result

HERE = os.path.dirname(os.path.abspath(__file__))


def run_one(rpm, balls, duration):
    from simulator.driver import build_system
    from simulator.kinds import CONTACT_NAMES, N_CONTACT, N_CROSS, N_EVENTS, N_RESTS, N_STALE, N_WAKES, Contact
    from simulator.scene import load_scene

    sc = load_scene(os.path.join(HERE, "..", "scenes", "reference_mill.toml"),
                    {"rotor.rpm": rpm, "balls.count": balls, "scene.duration_s": duration})
    system, _ = build_system(sc)
    cnt = system.rec.cnt
    rows = []
    step = duration / 10
    print(f"rpm {rpm:g}, {balls} balls")
    print(f"{'t_s':>6} {'coll/s':>10} {'coll/cpu s':>10} {'events/s':>10} {'wall s/sim s':>12} {'rotor %':>8}")
    for k in range(1, 11):
        c0 = int(cnt[:N_CONTACT].sum())
        r0 = int(cnt[int(Contact.BALL_ROTOR)])
        e0 = int(cnt[N_EVENTS])
        w0 = time.perf_counter()
        p0 = time.process_time()
        system.run_to(k * step)
        wall = time.perf_counter() - w0
        cpu = time.process_time() - p0
        c = int(cnt[:N_CONTACT].sum()) - c0
        e = int(cnt[N_EVENTS]) - e0
        rot = int(cnt[int(Contact.BALL_ROTOR)]) - r0
        r = {"t_s": k * step, "collisions": c, "events": e, "rotor_collisions": rot, "wall_s": wall, "cpu_s": cpu,
             "collisions_per_s": c / wall if wall else None, "events_per_s": e / wall if wall else None,
             "collisions_per_cpu_s": c / cpu if cpu else None,
             "wall_s_per_sim_s": wall / step}
        rows.append(r)
        print(f"{r['t_s']:>6.3f} {c / max(wall, 1e-9):>10.3g} {c / max(cpu, 1e-9):>10.3g} {e / max(wall, 1e-9):>10.3g} {wall / step:>12.3g} "
              f"{100.0 * rot / max(c, 1):>8.1f}", flush=True)
    total_wall = sum(r["wall_s"] for r in rows)
    total_cpu = sum(r["cpu_s"] for r in rows)
    total = {
        "collisions_by_type": {CONTACT_NAMES[c]: int(cnt[c]) for c in range(N_CONTACT)},
        "events": int(cnt[N_EVENTS]), "cell_crossings": int(cnt[N_CROSS]), "stale": int(cnt[N_STALE]),
        "rests": int(cnt[N_RESTS]), "wakes": int(cnt[N_WAKES]), "wall_s": total_wall, "cpu_s": total_cpu,
        "collisions_per_cpu_s": int(cnt[:N_CONTACT].sum()) / total_cpu,
        "collisions_per_s": int(cnt[:N_CONTACT].sum()) / total_wall, "events_per_s": int(cnt[N_EVENTS]) / total_wall,
        "wall_s_per_sim_s": total_wall / duration,
        "max_overlap_m": float(system.rec.led[N_CONTACT + 3]),
        "collisions_per_cpu_s_second_half": sum(r["collisions"] for r in rows[5:]) / sum(r["cpu_s"] for r in rows[5:]),
        "events_per_collision": int(cnt[N_EVENTS]) / max(int(cnt[:N_CONTACT].sum()), 1),
    }
    total["rotor_prediction_share"] = rotor_share(system)
    total["rotor_prediction_share_refcounted"] = rotor_share(system, as_run_until=False)
    print("total:", json.dumps(total), flush=True)
    return {"rpm": rpm, "rows": rows, "total": total}


@functools.lru_cache(maxsize=None)
def _predict_all_as_run_until():
    """``engine.predict_all`` compiled as ``engine.run_until`` is, without reference counting.

    ``predict_all`` itself keeps numba's reference counts, which the inlined prediction pays on
    every array it fetches from the state tuples (the rotor search's more than the rest), so its
    time overstates the rotor's share of the event loop's predictions.
    """
    from numba import njit

    from simulator import engine

    @njit(_nrt=False)
    def run(b, gr, s, walls, rec, t):
        for i in range(b.pos.shape[0]):
            if not b.resting[i]:
                engine.predict(b, gr, s, walls, rec, i, t, False, 0, 0)
        for i in range(b.pos.shape[0]):
            if b.resting[i]:
                engine.predict_resting(b, gr, s, walls, rec, i, t)

    return run


def rotor_share(system, repeats=5, as_run_until=True):
    """Share of a full re-prediction's time (at the final state) spent on the rotor search.

    Times a full re-prediction on the state as it is and on a copy of the walls without blades
    or hub (same numba types, no recompilation); the schedule is rebuilt with the rotor last.
    ``as_run_until``: compiled without reference counting, as in the event loop
    (:func:`_predict_all_as_run_until`); else ``engine.predict_all`` (the figure of earlier runs).
    """
    import numpy as np

    from simulator.engine import predict_all

    pa = _predict_all_as_run_until() if as_run_until else predict_all

    def best(walls):
        ts = []
        for _ in range(repeats):
            w0 = time.process_time()  # CPU time: wall time on a loaded machine made the share noise
            pa(system.balls, system.grid, system.sched, walls, system.rec, system.time)
            ts.append(time.process_time() - w0)
        return min(ts)

    bare = system.walls._replace(rot_bl=np.zeros((6, 0)))
    best(system.walls)  # compiled outside the timing
    t_bare = best(bare)
    t_rot = best(system.walls)
    return 1.0 - t_bare / t_rot if t_rot > 0 else None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rpm", type=float, nargs="+", default=[1300.0], help="rotor speeds, rpm")
    ap.add_argument("--balls", type=int, default=5000)
    ap.add_argument("--duration", type=float, default=0.2, help="simulated seconds per speed")
    ap.add_argument("--out", default="sim_mill", help="name of the results file (benchmarks/results/<out>.json)")
    args = ap.parse_args(argv)
    from simulator.driver import warm_up

    warm_up()
    runs = [run_one(rpm, args.balls, args.duration) for rpm in args.rpm]
    write_result(args.out, {"balls": args.balls, "duration_s": args.duration, "runs": runs})


if __name__ == "__main__":
    main()
