"""benchmarks/track_chamber_undetected.py: the step a frame's record says lost a ball."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from track_chamber_undetected import cause  # noqa: E402

R = 10.0
X = np.array([50.0, 50.0])


def _entry(track_starts, track_ends, merge_xy, kept, pairs_after=None, clusters_after=None):
    e = {"fits": [(np.array(track_starts, float).reshape(-1, 2), np.array(track_ends, float).reshape(-1, 2), True)],
         "merge": (np.array(merge_xy, float).reshape(-1, 2), np.array(kept, int)), "pairs": None, "clusters": None}
    if pairs_after is not None:
        e["pairs"] = (e["merge"][0][e["merge"][1]], np.array(pairs_after, float).reshape(-1, 2))
    if clusters_after is not None:
        e["clusters"] = (e["pairs"][1], np.array(clusters_after, float).reshape(-1, 2))
    return e


def test_each_step_is_told():
    far = [90.0, 90.0]
    assert cause(_entry([X], [X], [X], [0], [X], [X]), X, R) is None
    assert cause(_entry([far], [far], [far], [0], [far], [far]), X, R) == "no_start_on_X"
    assert cause(_entry([X], [[58.0, 50.0]], [[58.0, 50.0]], [0], [[58.0, 50.0]], [[58.0, 50.0]]), X, R) \
        == "converged_away"
    assert cause(_entry([X], [X], np.zeros((0, 2)), [], np.zeros((0, 2)), np.zeros((0, 2))), X, R) == "refused"
    # two fits 5 px apart, 1 and 6 px from X: the merge kept the one off X
    assert cause(_entry([X, [56.0, 50.0]], [[51.0, 50.0], [56.0, 50.0]], [[51.0, 50.0], [56.0, 50.0]], [1],
                        [[56.0, 50.0]], [[56.0, 50.0]]), X, R) == "merged"
    assert cause(_entry([X], [X], [X], [0], [[57.0, 50.0]], [[57.0, 50.0]]), X, R) == "pairs"
    assert cause(_entry([X], [X], [X], [0], [X], [far]), X, R) == "clusters"
