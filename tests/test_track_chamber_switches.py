"""The identity-switch causes of the chamber benchmark (benchmarks/track_chamber_switches.py)."""


import pandas as pd


def _rows(frames, particle, xy, vis=None, r=10.0):
    return [{"frame": f, "particle": particle, "x_px": x, "y_px": y, "r_px": r,
             "visible_fraction": 1.0 if vis is None else vis[k]} for k, (f, (x, y)) in enumerate(zip(frames, xy))]


def test_each_cause_is_told_apart(load_benchmark):
    mod = load_benchmark("track_chamber_switches")
    F = range(6)
    truth = pd.DataFrame(
        _rows(F, 0, [(100.0, 50.0 + 3 * f) for f in F])                      # alone: its track breaks
        + _rows(F, 1, [(300.0, 50.0)] * 6) + _rows(F, 2, [(303.0, 50.0)] * 6, [0.1] * 6)   # 0.3 r apart
        + _rows(F, 3, [(500.0, 50.0)] * 6) + _rows(F, 4, [(502.0, 50.0)] * 6, [0.2] * 6)   # 0.2 r apart
        + _rows(F, 5, [(700.0, 50.0 + 4 * f) for f in F], [1, 1, 0.3, 0.3, 1, 1])          # hidden, comes back
        + _rows(F, 6, [(900.0, 50.0)] * 6))
    det = pd.DataFrame(
        _rows(range(3), 10, [(100.0, 50.0 + 3 * f) for f in range(3)])
        + _rows(range(3, 6), 11, [(100.0, 50.0 + 3 * f) for f in range(3, 6)])
        # ball 1's track loses it; the hidden ball 2's track ends up on the one silhouette
        + _rows(range(3), 20, [(300.0, 50.0)] * 3) + _rows(F, 21, [(303.0, 50.0)] * 3 + [(300.0, 50.0)] * 3)
        # both tracks stay on the pair; from frame 3 the hidden ball's track is nearer the front ball
        + _rows(F, 30, [(500.0, 50.0)] * 3 + [(502.5, 50.0)] * 3) + _rows(F, 31, [(502.0, 50.0)] * 3 + [(500.0, 50.0)] * 3)
        # ball 5 comes back from behind under track 41, which was on ball 6 before
        + _rows(range(2), 40, [(700.0, 50.0 + 4 * f) for f in range(2)])
        + _rows(range(2), 41, [(900.0, 50.0)] * 2) + _rows(range(4, 6), 41, [(700.0, 50.0 + 4 * f) for f in range(4, 6)])
        + _rows(range(2, 6), 42, [(900.0, 50.0)] * 4))
    sw, n = mod.classify(det, truth)
    got = {int(t): c for t, c in zip(sw["true"], sw["cause"])}
    assert got == {0: "break", 1: "overlap_taken", 3: "overlap_kept", 5: "pass_behind", 6: "other"}
    # matched rows of balls at least 60 % visible: 0, 1, 3, 6 in every frame, 5 in four
    assert n == 4 * 6 + 4
    assert sw.set_index("true").loc[1, "near_r"] == 0.3
