"""benchmarks/track_chamber_miss_steps.py: the step that lost a hidden ball's neighbour, the merge's drops,
where a refused fit ended."""

import numpy as np

R = 10.0
A = np.array([50.0, 50.0])
B = np.array([53.0, 50.0])  # 0.3 r behind A


def _entry(fits, merge_xy, kept):
    return {"fits": [(np.asarray(s, float).reshape(-1, 2), np.asarray(o, float).reshape(-1, 2), t) for s, o, t in fits],
            "merge": (np.asarray(merge_xy, float).reshape(-1, 2), np.asarray(kept, int)), "pairs": None,
            "clusters": None}


def test_taken_step_tells_each_step(load_benchmark):
    mod = load_benchmark("track_chamber_miss_steps")
    on_a, on_b = A + [0.2, 0.0], B.copy()
    # both fits passed, the merge kept the one on B
    assert mod.taken_step(_entry([([A, B], [on_a, on_b], True)], [on_a, on_b], [1]), A, B, R) == "merged"
    # both passed and were kept: a later step lost A
    assert mod.taken_step(_entry([([A, B], [on_a, on_b], True)], [on_a, on_b], [0, 1]), A, B, R) == "after_merge"
    # a fit ended on A but never reached the merge
    assert mod.taken_step(_entry([([A, B], [on_a, on_b], True)], [on_b], [0]), A, B, R) == "refused"
    # every fit ended on B (or between: 1.5 px from A is not on it, 0.3 of 3 px is the limit)
    assert mod.taken_step(_entry([([A], [A + [1.5, 0.0]], True)], [on_b], [0]), A, B, R) == "no_fit_on_ball"
    # the two balls within a tenth of a radius: one disc
    assert mod.taken_step(_entry([([A], [A], True)], [A], [0]), A, A + [0.5, 0.0], R) == "coincident"


def test_merge_drops_against_the_truth(load_benchmark):
    mod = load_benchmark("track_chamber_miss_steps")
    txy = np.array([A, B, [80.0, 80.0]])
    vis = np.array([1.0, 0.1, 0.9])
    xy = np.array([A + [0.1, 0.0], B + [0.1, 0.1], A + [0.3, 0.0], [80.2, 80.0], [58.0, 50.0]])
    # kept: the fit on A and the one on the third ball; dropped: one on B (hidden), a second on A,
    # one 5 px beyond B, nearest to B but on no ball (a third ball's stray fit beside the kept one
    # on A would be ``same``: its nearest ball is that fit's)
    got = mod.merge_drops(xy, [0, 3], txy, vis)
    assert [k for k, _ in got] == ["other_hidden", "same", "poor"]
    assert np.allclose([d for _, d in got], [np.hypot(3.0, 0.1), 0.2, 7.9])
    # a dropped fit on a visible ball
    vis2 = np.array([1.0, 0.7, 0.9])
    assert [k for k, _ in mod.merge_drops(xy[:2], [0], txy, vis2)] == ["other_visible"]
    assert mod.merge_drops(xy[:2], [0, 1], txy, vis) == []


def test_refused_kind(load_benchmark):
    mod = load_benchmark("track_chamber_miss_steps")
    txy = np.array([A, B])
    vis = np.array([1.0, 0.1])
    missed = np.array([True, False])
    assert mod.refused_kind(A + [0.2, 0.0], txy, vis, missed, R) == "good"
    assert mod.refused_kind(A - [1.0, 0.0], txy, vis, missed, R) == "rough"
    assert mod.refused_kind(A - [1.0, 0.0], txy, vis, ~missed, R) == "detected"
    assert mod.refused_kind(B + [0.5, 0.0], txy, vis, missed, R) == "hidden"
    assert mod.refused_kind(A + [0.0, 8.0], txy, vis, missed, R) == "none"
