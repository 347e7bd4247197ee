"""Re-labelling the balls of a running system in cell order, so that neighbours stay near in memory.

Contract: :func:`cell_order` gives the order of the balls by cell (the grid's linear cell
index, z fastest, as the cell heads lie; ties by the current label); :func:`permute` relabels
every per-ball array of the engine's state by such an order, in place: internal ball ``k``
becomes the ball that was ``order[k]``. Nothing is re-predicted and no time is touched: each
ball keeps its local time, flight, counters, cell, event and candidate (partner labels
remapped), so the run goes on exactly as it would have; only events at exactly equal times may
be taken in another order (the queue breaks ties by label, a cell list is walked in label
order). The caller keeps the map from internal labels to the user's ball ids
(``simulator.system.System.ids``).

Why: balls are labelled in cell order when a scene is generated (``simulator.driver``), so the
rows a prediction reads (its neighbours') lie near each other in memory; as the balls diffuse
that order is lost. Box N = 1e5, one system (same memory) alternating chunks of 5e5
collisions in the labels of t = 0 and freshly re-sorted (load 4-5): packing 0.3 +1.5-4.5 %
after 5-20 collisions per ball, +3-7 % after 80-100; packing 0.1 +1-3 %. A re-sort costs 11 ms
(0.3) / 21 ms (0.1, more cells). At N = 1e4 (rows in the caches) no gain beyond the noise.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from simulator import queue as _queue
from simulator.cells import insert
from simulator.kinds import K_BALL


@njit(cache=True)
def cell_order(cell, n_cells):
    """Labels sorted by cell, ties by label (a counting sort).

    Parameters
    ----------
    cell : ndarray, shape (N,), int64
        Cell of each ball, ``0 .. n_cells - 1``.
    n_cells : int
        Number of cells.

    Returns
    -------
    ndarray, shape (N,), int64
        ``order``: the label of the ball that comes ``k``-th.
    """
    start = np.zeros(n_cells + 1, dtype=np.int64)
    for i in range(cell.size):
        start[cell[i] + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    order = np.empty(cell.size, dtype=np.int64)
    for i in range(cell.size):
        c = cell[i]
        order[start[c]] = i
        start[c] += 1
    return order


@njit(cache=True)
def _permute_rows(link, width, order, scratch):
    """Rows of ``width`` int64 of the flat block ``link`` reordered in place: row ``k`` <- row ``order[k]``."""
    n = order.size
    for k in range(n):
        src = order[k] * width
        for f in range(width):
            scratch[k * width + f] = link[src + f]
    for q in range(n * width):
        link[q] = scratch[q]


@njit(cache=True)
def _relabel(cand_kind, cand_p, cell, head, nxt, prv, tree, tree_t, leaf_t, order):
    """Partner labels, cell lists and tree leaves of the reordered rows; ``leaf_t`` scratch (N,)."""
    n = order.size
    inv = np.empty(n, dtype=np.int64)
    for k in range(n):
        inv[order[k]] = k
    for i in range(n):
        if cand_kind[i] == K_BALL and cand_p[i] >= 0:
            cand_p[i] = inv[cand_p[i]]
    # cell lists: every list in ascending label
    head[:] = -1
    for i in range(n - 1, -1, -1):
        insert(head, nxt, prv, cell, i, cell[i])
    p = tree.size // 2
    for k in range(n):
        leaf_t[k] = tree_t[p + order[k]]
    for k in range(n):
        tree_t[p + k] = leaf_t[k]


def permute(balls, grid, sched, walls, order):
    """Relabel the balls in place: new ball ``k`` is old ball ``order[k]``.

    Parameters
    ----------
    balls, grid, sched, walls : engine.Balls, cells.Grid, engine.Sched, engine.Walls
        The state of a :class:`simulator.system.System` (its row blocks ``nb_row`` and ``bk_link``
        hold every per-ball field but spin and blade pushes; written in place).
    order : ndarray, shape (N,), int64
        A permutation of ``0 .. N-1``.
    """
    n = order.size
    scratch = np.empty(8 * n, dtype=np.int64)
    for link in (sched.nb_row.view(np.int64), sched.bk_link):
        assert link.size == 8 * n, (link.size, n)
        _permute_rows(link, 8, order, scratch)
    if balls.spin.shape[0] == n:
        balls.spin[...] = balls.spin[order]
    if walls.rot_push.size == n:
        walls.rot_push[...] = walls.rot_push[order]
    _relabel(sched.cand_kind, sched.cand_p, grid.cell, grid.head, grid.nxt, grid.prv, sched.tree, sched.tree_t,
             scratch.view(np.float64)[:n], order)
    _queue.build(sched.tree, sched.tree_t)
