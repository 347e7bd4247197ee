"""Event queue: one event per ball, ordered by a complete 4-ary tournament tree.

Contract: leaf ``P + i`` holds ball ``i``'s next event time (``P`` = a power
of four >= N; leaves beyond N hold ``inf``); every inner node ``k`` holds the
earliest of its four children ``4 k .. 4 k + 3``, as ball index (``tree``) and
time (``tree_t``), ties to the lowest index. The root (node 1) is the next event
of the whole system: the earliest time, and of equal times the lowest ball index
(the order does not depend on the tree's shape). Level ``L`` of the tree holds
nodes ``4^L .. 2 4^L - 1``; the other slots are never read. The four children of
a node are one 64-byte line of the engine's node block (16 bytes per node), so a
walk to the root touches ``log4 P`` lines instead of ``log2 P``. Changing one
ball's time costs one walk to the root, O(log N), with no allocation; stale
events are never removed but recognised by the engine's collision counters.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def tree_size(n):
    """Number of leaves ``P`` (a power of four >= n, at least 4)."""
    p = 4
    while p < n:
        p *= 4
    return p


def new_tree(n):
    """Allocate a tree for ``n`` balls with every time ``inf``.

    Returns
    -------
    tree : ndarray, shape (2P,), int64
        Winner ball index per node.
    tree_t : ndarray, shape (2P,), float64
        Winner time per node, s.
    """
    p = tree_size(n)
    tree = np.zeros(2 * p, dtype=np.int64)
    tree[p:] = np.arange(p)
    tree_t = np.full(2 * p, np.inf)
    build(tree, tree_t)
    return tree, tree_t


@njit(cache=True, inline="always")
def _pick(t0, w0, t1, w1):
    """The earlier of two (time, ball), ties to the first."""
    if t0 <= t1:
        return t0, w0
    return t1, w1


@njit(cache=True)
def _node(tree, tree_t, node):
    """The winner (time, ball) of ``node``'s four children."""
    a = 4 * node
    ta, wa = _pick(tree_t[a], tree[a], tree_t[a + 1], tree[a + 1])
    tb, wb = _pick(tree_t[a + 2], tree[a + 2], tree_t[a + 3], tree[a + 3])
    return _pick(ta, wa, tb, wb)


@njit(cache=True)
def build(tree, tree_t):
    """Recompute every inner node from the leaves, level by level from the bottom."""
    p = tree.size // 2
    lo = p // 4
    while lo >= 1:
        for node in range(lo, 2 * lo):
            tree_t[node], tree[node] = _node(tree, tree_t, node)
        lo //= 4


@njit(cache=True)
def update(tree, tree_t, i, t):
    """Set ball ``i``'s event time to ``t`` (s) and repair the path to the root.

    Ties go to the lower ball index, so the order of simultaneous events is
    deterministic.
    """
    p = tree.size // 2
    node = p + i
    tree_t[node] = t
    node >>= 2
    while node >= 1:
        wt, w = _node(tree, tree_t, node)
        if tree[node] == w and tree_t[node] == wt:
            # the rest of the path is unchanged: every ancestor compares the same values
            return
        tree[node] = w
        tree_t[node] = wt
        node >>= 2


@njit(cache=True, inline="always")
def _sel(left, a, b):
    """``a`` if ``left`` else ``b``, written as a select."""
    return a if left else b


@njit(cache=True, inline="always")
def update_rows(rows_t, rows_w, i, t):
    """:func:`update` on the tree's 16-byte nodes as one flat block, without a branch per level.

    ``rows_t`` (float64) and ``rows_w`` (int64) are the same memory: node ``k``'s time at
    ``rows_t[2 k]``, its winner at ``rows_w[2 k + 1]``. Unsigned indices and a fixed row width
    turn every access into base + 16 k (strided views cost a multiply per access), and the
    winner of the four children is picked by selects, not jumps (each comparison is a coin
    toss). The child on the path is not read back from the node just written: its (time,
    winner) is carried from the level below in registers and put in its place among the three
    siblings read from memory (the same values, so the same comparisons), so a level waits
    only on the selects of the one below, not on a store and the load after it (the walk of a
    collision's balls goes to the root). Same result as :func:`update`.
    """
    u1 = np.uint64(1)
    u2 = np.uint64(2)
    u3 = np.uint64(3)
    node = np.uint64(rows_t.size // 4 + i)
    ct = np.float64(t)
    rows_t[node << u1] = ct
    cw = rows_w[(node << u1) + u1]
    while node > u1:
        c = node & u3  # the place of the path's child among its parent's four
        node >>= u2
        a = node << u3  # the first child's row, 2 (4 node)
        t0 = _sel(c == np.uint64(0), ct, rows_t[a])
        t1 = _sel(c == u1, ct, rows_t[a + u2])
        t2 = _sel(c == u2, ct, rows_t[a + np.uint64(4)])
        t3 = _sel(c == u3, ct, rows_t[a + np.uint64(6)])
        w0 = _sel(c == np.uint64(0), cw, rows_w[a + u1])
        w1 = _sel(c == u1, cw, rows_w[a + u3])
        w2 = _sel(c == u2, cw, rows_w[a + np.uint64(5)])
        w3 = _sel(c == u3, cw, rows_w[a + np.uint64(7)])
        l01 = t0 <= t1
        ta = _sel(l01, t0, t1)
        wa = _sel(l01, w0, w1)
        l23 = t2 <= t3
        tb = _sel(l23, t2, t3)
        wb = _sel(l23, w2, w3)
        lab = ta <= tb
        wt = _sel(lab, ta, tb)
        w = _sel(lab, wa, wb)
        b = node << u1
        if rows_w[b + u1] == w and rows_t[b] == wt:
            # the rest of the path is unchanged: every ancestor compares the same values
            return
        rows_w[b + u1] = w
        rows_t[b] = wt
        ct = wt
        cw = w



@njit(cache=True, inline="always")
def _path_best(rows_t, rows_w, node, w, j, t2, w2, stop):
    """Down ``w``'s path from ``node`` to the nodes below ``stop``: the best sibling winner that is
    not ``j``, and the node where ``j``'s path leaves (0: not met). See :func:`runner_up_rows`."""
    u1 = np.uint64(1)
    u2 = np.uint64(2)
    u3 = np.uint64(3)
    jnode = np.uint64(0)
    while node < stop:
        a = node << u3  # the first child's row
        first = node << u2
        nxt = first
        for c in range(4):
            cu = np.uint64(c)
            wc = rows_w[a + (cu << u1) + u1]
            tc = rows_t[a + (cu << u1)]
            mine = wc == w
            nxt = _sel(mine, first + cu, nxt)
            other = wc == j
            jnode = _sel(other, first + cu, jnode)
            better = (not mine) and (not other) and tc < t2
            t2 = _sel(better, tc, t2)
            w2 = _sel(better, wc, w2)
        node = nxt
    return t2, w2, jnode


@njit(cache=True, inline="always")
def runner_up_rows(rows_t, rows_w, j, levels):
    """The earliest event of every ball but the root's winner and ball ``j``: (time, ball).

    On the tree's flat node block (see :func:`update_rows`). The runner-up of a collision is
    mostly its partner, whose event is replaced at once, so ``j`` (the partner, or -1) is left
    out: the best sibling along the winner's path, and where ``j`` is such a sibling, along
    ``j``'s path below it. ``(inf, -1)`` if no other ball has a finite time. Only the top
    ``levels`` levels below the root are searched (the whole tree if ``levels >= log4 P``):
    they are the few lines that stay cached, and the runner-up lies deeper, in the winner's own
    subtree of that level, only with probability about ``4**-levels``; then a later event is
    returned. Writes nothing; a hint for a prefetch, nothing depends on it.
    """
    p = np.uint64(rows_t.size // 4)
    stop = min(np.uint64(1) << np.uint64(2 * levels), p)  # the first node whose children are not read
    w = rows_w[np.uint64(3)]  # the root's winner (node 1's winner at 2 * 1 + 1)
    t2, w2, jnode = _path_best(rows_t, rows_w, np.uint64(1), w, j, np.inf, np.int64(-1), stop)
    if jnode > 0:
        t2, w2, _ = _path_best(rows_t, rows_w, jnode, j, -2, t2, w2, stop)
    return t2, w2
