"""Profile of the event loop's pieces on the elastic periodic box (not run by make bench).

Times (CPU seconds of this process, so that other jobs on the machine matter less), inside numba, a full prediction of every ball, a partial (post-crossing) one,
one queue update and one collision response, and counts the pair tests per
prediction, on an equilibrated box. Usage:

    .venv/bin/python benchmarks/_profile_engine.py [--n 10000] [--phi 0.3] [--reps 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from simulator import engine
from simulator import queue as _queue
from simulator.response import ball_ball


# compiled like engine.run_until, without reference counting: with it, every array fetched from the
# state tuples inside the inlined prediction pays atomic counts, which doubled the figures below
@njit(cache=True, _nrt=False)
def _full(b, gr, s, walls, rec, t, reps):
    for _ in range(reps):
        for i in range(b.pos.shape[0]):
            engine.predict(b, gr, s, walls, rec, i, t, False, 0, 0)


@njit(cache=True, _nrt=False)
def _full_of(b, gr, s, walls, rec, t, idx):
    for i in idx:
        engine.predict(b, gr, s, walls, rec, i, t, False, 0, 0)


@njit(cache=True, _nrt=False)
def _partial(b, gr, s, walls, rec, t, reps):
    for _ in range(reps):
        for i in range(b.pos.shape[0]):
            engine.predict(b, gr, s, walls, rec, i, t, True, i % 3, 1 - 2 * (i % 2))


@njit(cache=True)
def _queue_updates(tree, tree_t, idx, tt):
    for k in range(idx.size):
        _queue.update(tree, tree_t, idx[k], tt[k])


@njit(cache=True)
def _queue_row_updates(rows_t, rows_w, idx, tt):
    for k in range(idx.size):
        _queue.update_rows(rows_t, rows_w, idx[k], tt[k])


@njit(cache=True)
def _responses(vel, spin, ii, jj, reps, tprm):
    acc = 0.0
    for _ in range(reps):
        for k in range(ii.size):
            gn, gt, d, jn = ball_ball(vel, spin, ii[k], jj[k], 1.0, 0.0, 0.0, 1.0, 0, tprm, 1.0, 1.0, 0.4)
            acc += jn
    return acc


def pair_tests(system):
    """Mean number of other balls in the 27-cell stencil of a ball (pair tests per full prediction)."""
    gr = system.grid
    n = gr.n
    occ = np.bincount(gr.cell, minlength=int(np.prod(n))).reshape(tuple(n))
    tot = np.zeros_like(occ)
    for ox in (-1, 0, 1):
        for oy in (-1, 0, 1):
            for oz in (-1, 0, 1):
                tot += np.roll(occ, (ox, oy, oz), axis=(0, 1, 2))
    cx, cy, cz = np.unravel_index(gr.cell, tuple(n))
    return float(tot[cx, cy, cz].mean() - 1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--phi", type=float, default=0.3)
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args(argv)
    from simulator.driver import build_system, warm_up
    from simulator.kinds import C_BALL_BALL, N_CROSS, N_EVENTS, N_STALE
    from simulator.scene import load_scene

    warm_up()
    sc = load_scene({"scene": {"type": "box", "duration_s": 1.0, "seed": 1},
                     "balls": {"count": args.n, "radius_m": 0.0025, "speed_mps": 1.0},
                     "box": {"packing_fraction": args.phi, "periodic": True}, "collapse": {"tc_s": 0.0}})
    sy, _ = build_system(sc)
    t = 0.0
    while sy.rec.cnt[C_BALL_BALL] < 5 * args.n:
        t += 0.002
        sy.run_to(t)
    b, gr, s, w, rec = sy.balls, sy.grid, sy.sched, sy.walls, sy.rec
    n = args.n
    _full(b, gr, s, w, rec, sy.time, 1)
    _partial(b, gr, s, w, rec, sy.time, 1)
    _full(b, gr, s, w, rec, sy.time, 1)
    t0 = time.process_time()
    _full(b, gr, s, w, rec, sy.time, args.reps)
    full = (time.process_time() - t0) / (args.reps * n)
    t0 = time.process_time()
    _partial(b, gr, s, w, rec, sy.time, args.reps)
    part = (time.process_time() - t0) / (args.reps * n)
    # the same in random order, as events come: each ball's and its neighbours' rows are misses
    shuffled = np.random.default_rng(1).permutation(np.repeat(np.arange(n), args.reps))
    _full_of(b, gr, s, w, rec, sy.time, shuffled[:10])
    t0 = time.process_time()
    _full_of(b, gr, s, w, rec, sy.time, shuffled)
    full_rand = (time.process_time() - t0) / shuffled.size
    _full(b, gr, s, w, rec, sy.time, 1)
    rng = np.random.default_rng(0)
    m = 1_000_000
    idx = rng.integers(0, n, m)
    tt = sy.time + rng.exponential(1e-3, m)
    tree, tree_t = s.tree.copy(), s.tree_t.copy()
    _queue_updates(tree, tree_t, idx[:10], tt[:10])
    t0 = time.process_time()
    _queue_updates(tree, tree_t, idx, tt)
    qu = (time.process_time() - t0) / m
    # the engine's path (flat node rows): random times, and ever earlier ones (each a new winner:
    # a walk to the root, as for the two balls of a collision)
    nodes = np.zeros((s.tree.size, 2))
    nodes[:, 0] = s.tree_t
    nodes.view(np.int64)[:, 1] = s.tree
    rows_t, rows_w = nodes.reshape(-1), nodes.view(np.int64).reshape(-1)
    _queue_row_updates(rows_t, rows_w, idx[:10], tt[:10])
    t0 = time.process_time()
    _queue_row_updates(rows_t, rows_w, idx, tt)
    qu_rows = (time.process_time() - t0) / m
    t_root = sy.time - 1.0 - np.arange(m) * 1e-9
    t0 = time.process_time()
    _queue_row_updates(rows_t, rows_w, idx, t_root)
    qu_root = (time.process_time() - t0) / m
    vel = rng.normal(size=(n, 3))
    ii = rng.integers(0, n, m)
    jj = (ii + 1) % n
    _responses(vel, np.zeros((n, 3)), ii[:10], jj[:10], 1, np.zeros(3))
    t0 = time.process_time()
    _responses(vel, np.zeros((n, 3)), ii, jj, 1, np.zeros(3))
    resp = (time.process_time() - t0) / m
    # a timed run of the loop itself
    c0, e0, x0, s0 = (int(rec.cnt[k]) for k in (C_BALL_BALL, N_EVENTS, N_CROSS, N_STALE))
    rate = c0 / sy.time
    t0 = time.process_time()
    sy.run_to(sy.time + 5e5 / rate)
    wall = time.process_time() - t0
    c, e, x, st = (int(rec.cnt[k]) - v for k, v in zip((C_BALL_BALL, N_EVENTS, N_CROSS, N_STALE), (c0, e0, x0, s0)))
    print(f"N = {n}, phi = {args.phi}")
    print(f"pair tests per full prediction      {pair_tests(sy):8.1f}")
    print(f"full prediction of one ball        {full * 1e9:8.0f} ns")
    print(f"partial prediction (after crossing) {part * 1e9:8.0f} ns")
    print(f"full prediction, balls in random order {full_rand * 1e9:5.0f} ns")
    print(f"queue update (random ball)          {qu * 1e9:8.0f} ns")
    print(f"  on the engine's node rows          {qu_rows * 1e9:8.0f} ns")
    print(f"  the same, each a new earliest time {qu_root * 1e9:8.0f} ns (a walk to the root)")
    print(f"ball-ball response (smooth)         {resp * 1e9:8.0f} ns")
    print(f"loop: {wall / c * 1e9:.0f} ns per collision; per collision {e / c:.2f} events, "
          f"{x / c:.2f} crossings, {st / c:.2f} stale")
    est = (2 + st / c) * full + x / c * part
    print(f"predictions account for about {est / (wall / c) * 100:.0f} % of the loop")
    est = (2 + st / c) * full_rand + x / c * part * full_rand / full
    print(f"  in random order (partial scaled alike): about {est / (wall / c) * 100:.0f} %")


if __name__ == "__main__":
    main()
