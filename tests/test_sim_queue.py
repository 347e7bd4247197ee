"""The tournament tree: both update paths against a naive argmin, ties to the lower ball index."""

import numpy as np

from simulator import queue


def _rows(tree, tree_t):
    """The tree as the engine holds it: 16-byte nodes (time, winner) in one block."""
    block = np.zeros((tree.size, 2))
    block[:, 0] = tree_t
    block.view(np.int64)[:, 1] = tree
    return block


def test_update_rows_matches_update_and_a_naive_argmin():
    rng = np.random.default_rng(7)
    n = 37
    tree, tree_t = queue.new_tree(n)
    block = _rows(tree, tree_t)
    rows_t = block.reshape(-1)
    rows_w = block.view(np.int64).reshape(-1)
    times = np.full(n, np.inf)
    # coarse times so that ties are common; some set to inf (a ball with no event)
    for _ in range(3000):
        i = int(rng.integers(n))
        t = float(rng.integers(0, 8)) if rng.random() < 0.9 else np.inf
        times[i] = t
        queue.update(tree, tree_t, i, t)
        queue.update_rows(rows_t, rows_w, i, t)
        np.testing.assert_array_equal(block[:, 0], tree_t)
        np.testing.assert_array_equal(block.view(np.int64)[:, 1], tree)
        if np.isfinite(times).any():
            assert tree[1] == int(np.argmin(times))  # argmin: the first (lowest index) of equal times
            assert tree_t[1] == times.min()


def test_update_rows_matches_update_at_every_size_with_nan_and_signed_zeros():
    """The carried path child of update_rows gives update's nodes bit for bit: trees of one to four
    levels, each leaf position among its siblings, times with ties, inf, nan, 0.0 and -0.0."""
    rng = np.random.default_rng(11)
    values = [0.0, -0.0, 1.0, 2.0, 3.0, np.inf, np.nan]
    for n in (1, 4, 5, 16, 17, 64, 65, 200):
        tree, tree_t = queue.new_tree(n)
        block = _rows(tree, tree_t)
        rows_t = block.reshape(-1)
        rows_w = block.view(np.int64).reshape(-1)
        for _ in range(600):
            i = int(rng.integers(n))
            t = values[int(rng.integers(len(values)))]
            queue.update(tree, tree_t, i, t)
            queue.update_rows(rows_t, rows_w, i, t)
            assert block[:, 0].tobytes() == tree_t.tobytes()
            np.testing.assert_array_equal(block.view(np.int64)[:, 1], tree)
