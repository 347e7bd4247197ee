"""The event loop's prefetch: the runner-up search is right, and prefetching changes no result."""

import numpy as np
import pytest
from numba import njit

from simulator import queue
from simulator.kinds import F_PREFETCH, N_CNT
from simulator.system import ContactLaw, System


@njit(cache=True)
def _runner_up(rows_t, rows_w, j, levels):
    return queue.runner_up_rows(rows_t, rows_w, j, levels)


def _rows(tree, tree_t):
    block = np.zeros((tree.size, 2))
    block[:, 0] = tree_t
    block.view(np.int64)[:, 1] = tree
    return block.reshape(-1), block.view(np.int64).reshape(-1)


def test_runner_up_is_the_earliest_other_event_but_the_partner():
    rng = np.random.default_rng(3)
    for trial in range(300):
        n = int(rng.integers(2, 400))
        tree, tree_t = queue.new_tree(n)
        times = rng.random(n) if trial % 2 else rng.integers(0, 6, n).astype(float)  # odd: ties
        times[rng.random(n) < 0.2] = np.inf
        for i in range(n):
            queue.update(tree, tree_t, i, times[i])
        rows_t, rows_w = _rows(tree, tree_t)
        w = int(tree[1])
        j = int(rng.integers(-1, n))
        others = np.ones(n, bool)
        others[w] = False
        if j >= 0:
            others[j] = False
        left = np.flatnonzero(others & np.isfinite(times))
        t2, w2 = _runner_up(rows_t, rows_w, j, 30)  # the whole tree
        if left.size == 0:
            assert w2 == -1 and t2 == np.inf
        else:
            assert t2 == times[left].min()
            assert w2 in left and times[w2] == t2
        # the top levels only: some other ball's event, never earlier than the true runner-up
        t3, w3 = _runner_up(rows_t, rows_w, j, 1)
        if w3 >= 0:
            assert w3 != w and w3 != j and times[w3] == t3 and t3 >= t2


def _box(n, seed):
    rng = np.random.default_rng(seed)
    side = 0.05
    radius = 0.0008
    k = int(np.ceil(n ** (1 / 3)))
    g = (np.arange(k) + 0.5) * side / k
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)[:n]
    pos = pos + rng.uniform(-0.1, 0.1, pos.shape) * (side / k - 2 * radius)
    vel = rng.normal(0.0, 1.0, (n, 3))
    laws = [ContactLaw.constant(1.0) for _ in range(5)]
    return System(pos, vel, radius, 1e-5, [0, 0, 0], [side] * 3, [True] * 3, [], laws)


# Slow: it compiles the event loop's prefetch version (run only from 50,000 balls on), minutes in a
# fresh checkout; the runner-up search above is its fast check.
@pytest.mark.slow
def test_prefetch_changes_no_trajectory_and_no_count():
    runs = []
    for mode in (0, 1, 2, 3):
        s = _box(3000, 5)
        s.rec.flg[F_PREFETCH] = mode
        s.run_to(0.02)
        pos, vel = s.snapshot()
        runs.append((pos, vel, s.rec.cnt.copy(), s.balls.count.copy()))
    assert runs[0][2][:N_CNT].sum() > 0
    for pos, vel, cnt, count in runs[1:]:
        np.testing.assert_array_equal(pos, runs[0][0])
        np.testing.assert_array_equal(vel, runs[0][1])
        np.testing.assert_array_equal(cnt, runs[0][2])
        np.testing.assert_array_equal(count, runs[0][3])
