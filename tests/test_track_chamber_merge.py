"""Chamber mode: merging fits that ended on one ball, against the plain greedy pass."""

import numpy as np

from tracking.chamber import _merge_duplicates_idx


def _plain(out, tol):
    """Naive: best fit first, each one kept drops every fit closer than ``tol`` not yet dropped."""
    n = len(out)
    dropped = [False] * n
    for j in np.argsort(out[:, 6]):
        if dropped[j]:
            continue
        for k in range(n):
            if k != j and (out[j, 0] - out[k, 0]) ** 2 + (out[j, 1] - out[k, 1]) ** 2 < tol * tol:
                dropped[k] = True
    return np.array([k for k in range(n) if not dropped[k]], dtype=np.int64)


def test_merge_keeps_the_best_of_each_close_group_like_the_plain_pass(rng):
    for trial in range(40):
        n = int(rng.integers(0, 60))
        out = np.zeros((n, 7))
        out[:, :2] = rng.uniform(0, 60, (n, 2))
        # chains and clusters of fits within the tolerance, and tied residuals
        k = n // 3
        if k:
            out[n - k:, :2] = out[:k, :2] + rng.normal(0, 1.5, (k, 2))
        out[:, 6] = rng.integers(0, 8, n) if trial % 2 else rng.uniform(0, 1, n)
        got = _merge_duplicates_idx(out, 2.0)
        assert np.array_equal(got, _plain(out, 2.0))
    # no two close: all kept
    out = np.zeros((5, 7))
    out[:, 0] = np.arange(5) * 10.0
    assert np.array_equal(_merge_duplicates_idx(out, 2.0), np.arange(5))
