"""Event queue: one event per ball, ordered by a complete binary tournament tree.

Contract: leaf ``P + i`` holds ball ``i``'s next event time (``P`` = a power
of two >= N; leaves beyond N hold ``inf``); every inner node holds the
earlier of its two children, as ball index (``tree``) and time (``tree_t``).
The root (node 1) is the next event of the whole system. Changing one ball's
time costs one walk to the root, O(log N), with no allocation; stale events
are never removed but recognised by the engine's collision counters.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def tree_size(n):
    """Number of leaves ``P`` (a power of two >= n, at least 2)."""
    p = 2
    while p < n:
        p *= 2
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


@njit(cache=True)
def build(tree, tree_t):
    """Recompute every inner node from the leaves."""
    p = tree.size // 2
    for node in range(p - 1, 0, -1):
        lft = 2 * node
        if tree_t[lft] <= tree_t[lft + 1]:
            tree[node] = tree[lft]
            tree_t[node] = tree_t[lft]
        else:
            tree[node] = tree[lft + 1]
            tree_t[node] = tree_t[lft + 1]


@njit(cache=True)
def update(tree, tree_t, i, t):
    """Set ball ``i``'s event time to ``t`` (s) and repair the path to the root.

    Ties go to the left child, i.e. to the lower ball index, so the order of
    simultaneous events is deterministic.
    """
    p = tree.size // 2
    node = p + i
    tree_t[node] = t
    node >>= 1
    while node >= 1:
        lft = 2 * node
        if tree_t[lft] <= tree_t[lft + 1]:
            w = tree[lft]
            wt = tree_t[lft]
        else:
            w = tree[lft + 1]
            wt = tree_t[lft + 1]
        if tree[node] == w and tree_t[node] == wt:
            # the rest of the path is unchanged: every ancestor compares the same values
            return
        tree[node] = w
        tree_t[node] = wt
        node >>= 1


@njit(cache=True, inline="always")
def update_rows(rows_t, rows_w, i, t):
    """:func:`update` on the tree's 16-byte nodes as one flat block, without a branch per level.

    ``rows_t`` (float64) and ``rows_w`` (int64) are the same memory: node ``k``'s time at
    ``rows_t[2 k]``, its winner at ``rows_w[2 k + 1]``. Unsigned indices and a fixed row width
    turn every access into base + 16 k (the strided views cost a multiply per level), and the
    winner of each pair is picked by a select, not a jump (the comparison is a coin toss).
    Same result as :func:`update` (ties to the left child).
    """
    u1 = np.uint64(1)
    u2 = np.uint64(2)
    node = np.uint64(rows_t.size // 4 + i)
    rows_t[node << u1] = t
    node >>= u1
    while node >= u1:
        a = node << u2  # the left child's row, 2 (2 node)
        tl = rows_t[a]
        tr = rows_t[a + u2]
        wl = rows_w[a + u1]
        wr = rows_w[a + np.uint64(3)]
        left = tl <= tr
        w = wl if left else wr
        wt = tl if left else tr
        b = node << u1
        if rows_w[b + u1] == w and rows_t[b] == wt:
            # the rest of the path is unchanged: every ancestor compares the same values
            return
        rows_w[b + u1] = w
        rows_t[b] = wt
        node >>= u1
