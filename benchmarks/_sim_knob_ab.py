"""A/B of one knob of the elastic periodic box, inside one process (not run by make bench).

On a shared machine two runs in turn differ by 10-30 % whatever they run; here the same box is
built once per value of the knob, all are equilibrated side by side, then they take turns
(order rotated every round) at chunks of the same simulated time, each timed in CPU seconds.
Only knobs that change no result can be compared so, and the script checks that: every copy
must end in the same state (positions, velocities and counters). Knobs:

- ``prefetch``: ``Record.flg[F_PREFETCH]``, the mode of ``simulator.prefetch.prefetch_event``
  (0 = the loop compiled without prefetch);
- ``hugepages``: 1/0, numpy's transparent-huge-page advice on or off while the system is built
  (the engine's buffer, see ``simulator.system._one_buffer``);
- ``resort``: re-sort every this many events per ball (0 = never, ``simulator.resort``);
- ``class_tables``: 1/0, a face, edge or corner cell's stencil from its class's offset table
  (``Sched.cls_off``) or listed by ``engine.stencil`` (the tables dropped after the build);
- ``cell_width``: the cell width in ball diameters (``System(cell_width_factor=...)``). This one
  changes the floating-point path (positions are kept relative to cells), so the copies end in
  different states; they are still the same box, equilibrated alike, and their cost per
  collision is compared as a statistic. Also printed per value: events, cell crossings and stale
  events per collision, and balls per stencil (27 cells: the pair tests of a full prediction,
  from the cell occupancy at the end).

Usage:

    .venv/bin/python benchmarks/_sim_knob_ab.py --knob prefetch --values 0 3 [--n 100000]
        [--phi 0.1] [--chunk 2e5] [--rounds 12]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import time

import numpy as np


def _advise_huge_pages(on):
    """Switch numpy's huge-page advice for large allocations (returns False where there is none)."""
    try:
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:  # numpy < 2
        try:
            from numpy.core.multiarray import _set_madvise_hugepage
        except ImportError:
            return False
    _set_madvise_hugepage(bool(on))
    return True


def _state_hash(s):
    pos, vel = s.snapshot()
    return hashlib.sha1(pos.tobytes() + vel.tobytes() + s.rec.cnt.tobytes()).hexdigest()[:12]


def stencil_balls(grid):
    """Mean number of balls in the 27 cells around a ball's cell (itself included), from the occupancy.

    Along a non-periodic axis the cells beyond the grid count as empty.
    """
    n = tuple(int(k) for k in grid.n)
    occ = np.bincount(np.asarray(grid.cell), minlength=int(np.prod(n))).reshape(n).astype(np.float64)
    tot = np.zeros_like(occ)
    for ox in (-1, 0, 1):
        for oy in (-1, 0, 1):
            for oz in (-1, 0, 1):
                sh = np.roll(occ, (ox, oy, oz), axis=(0, 1, 2))
                for ax, o in enumerate((ox, oy, oz)):
                    if o and not grid.periodic[ax]:
                        idx = [slice(None)] * 3
                        idx[ax] = 0 if o > 0 else -1
                        sh[tuple(idx)] = 0.0
                tot += sh
    return float((occ * tot).sum() / occ.sum())


def run(knob, values, n, phi, chunk, rounds, seed=1):
    """Build one box per knob value, equilibrate, time alternating chunks.

    Returns
    -------
    dict
        Per value: CPU ns per ball-ball collision of every chunk (list) and the end state's hash.
    """
    from simulator.driver import build_system, warm_up
    from simulator.kinds import C_BALL_BALL, F_PREFETCH, N_CROSS, N_EVENTS, N_STALE
    from simulator.scene import load_scene
    from sim_box import box_scene  # the same box as benchmarks/sim_box.py

    warm_up()
    sc = load_scene(box_scene(n, phi, seed))
    systems = {}
    for v in values:
        if knob == "hugepages" and not _advise_huge_pages(v):
            raise SystemExit("this numpy cannot switch its huge-page advice")
        s, _ = build_system(sc, cell_width_factor=v if knob == "cell_width" else None)
        if knob == "prefetch":
            s.rec.flg[F_PREFETCH] = int(v)
        elif knob == "resort":
            s.resort_events = int(v * n)
        elif knob == "class_tables" and not v:
            s.sched = s.sched._replace(cls_off=np.zeros(0, dtype=np.int64), cls_shift=np.zeros(0))
        systems[v] = s
    if knob == "hugepages":
        _advise_huge_pages(True)
    first = systems[values[0]]
    t = 0.0
    while first.rec.cnt[C_BALL_BALL] < 5 * n:  # 5 collisions per ball, untimed
        t += 0.002
        for s in systems.values():
            s.run_to(t)
    dt = chunk / (first.rec.cnt[C_BALL_BALL] / t)
    ns = {v: [] for v in values}
    tally = {v: np.zeros(4, dtype=np.int64) for v in values}  # collisions, events, crossings, stale
    for r in range(rounds):
        k = r % len(values)
        for v in values[k:] + values[:k]:
            s = systems[v]
            c0 = s.rec.cnt[[C_BALL_BALL, N_EVENTS, N_CROSS, N_STALE]].copy()
            p0 = time.process_time()
            s.run_to(t + dt)
            dc = s.rec.cnt[[C_BALL_BALL, N_EVENTS, N_CROSS, N_STALE]] - c0
            ns[v].append((time.process_time() - p0) / int(dc[0]) * 1e9)
            tally[v] += dc
        t += dt
    return {v: {"ns_per_collision": ns[v], "state": _state_hash(systems[v]),
                "events_per_collision": tally[v][1] / tally[v][0],
                "crossings_per_collision": tally[v][2] / tally[v][0],
                "stale_per_collision": tally[v][3] / tally[v][0],
                "stencil_balls": stencil_balls(systems[v].grid),
                "cells": int(systems[v].grid.head.size)} for v in values}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--knob", choices=("prefetch", "hugepages", "resort", "class_tables", "cell_width"), required=True)
    ap.add_argument("--values", type=float, nargs="+", required=True)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--phi", type=float, default=0.1)
    ap.add_argument("--chunk", type=float, default=2e5, help="collisions per timed chunk")
    ap.add_argument("--rounds", type=int, default=12)
    args = ap.parse_args(argv)
    values = [int(v) if v == int(v) else v for v in args.values]
    print("load average before:", os.getloadavg())
    res = run(args.knob, values, args.n, args.phi, args.chunk, args.rounds)
    for v, r in res.items():
        x = np.array(r["ns_per_collision"])
        print(f"{args.knob} = {v}: N = {args.n}, phi = {args.phi}: CPU ns per collision median {np.median(x):.0f}, "
              f"min {x.min():.0f} ({x.size} chunks); end state {r['state']}")
        print(f"    per collision: events {r['events_per_collision']:.3f}, crossings {r['crossings_per_collision']:.3f}, "
              f"stale {r['stale_per_collision']:.3f}; {r['cells']} cells, {r['stencil_balls']:.2f} balls per stencil")
    if len(values) > 1:
        base = np.array(res[values[0]]["ns_per_collision"])
        for v in values[1:]:
            ratio = np.array(res[v]["ns_per_collision"]) / base
            print(f"{args.knob} = {v} / {values[0]}: paired ratio of chunks of one round, median {np.median(ratio):.3f}, "
                  f"quartiles {np.percentile(ratio, 25):.3f}-{np.percentile(ratio, 75):.3f}")
    print("load average after:", os.getloadavg())
    if args.knob != "cell_width" and len({r["state"] for r in res.values()}) != 1:
        raise SystemExit("the copies ended in different states: this knob changes results")


if __name__ == "__main__":
    main()
