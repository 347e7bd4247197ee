"""The loss frames of the chamber benchmark's switches (benchmarks/track_chamber_losses.py)."""


import numpy as np
import pandas as pd
import pytest

from tracking.link import Linker
from tracking.track import tracks_table


def test_a_track_whose_ball_reaches_a_resting_neighbour_loses_it_to_the_neighbours_track(load_benchmark):
    losses, switches = load_benchmark("track_chamber_losses"), load_benchmark("track_chamber_switches")
    F = range(6)
    # ball 0 runs at 3 px/frame towards ball 1, resting (10 % visible) at x = 113, r = 10 px
    xs = [100.0 + 3 * f for f in F]
    truth = pd.DataFrame([{"frame": f, "particle": 0, "x_px": xs[f], "y_px": 50.0, "r_px": 10.0,
                           "visible_fraction": 1.0} for f in F]
                         + [{"frame": f, "particle": 1, "x_px": 113.0, "y_px": 50.0, "r_px": 10.0,
                             "visible_fraction": 0.1} for f in F])
    # its detection in frame 3 is pulled 1 px towards the neighbour (its track's velocity drops
    # to 2 px/frame); in frame 4 the two give one detection, 0.2 px from ball 0
    det0 = [100.0, 103.0, 106.0, 108.0, 112.2, 115.0]
    dets = [np.array([[det0[f], 50.0, 10.0]] + ([[113.0, 50.0, 10.0]] if f != 4 else [])) for f in F]

    def run():
        lk = Linker(gate_px=6.0, gate_speed=0.5, max_gap=3, accel=(0.0, 0.0))
        for f in F:
            lk.step(f, dets[f])
        return tracks_table(lk.tracks(), 1.0, 200, filled_column=True)

    df, log = losses.record_linker(run)
    assert sorted(log) == list(F) and log[4]["det"].shape == (1, 3)
    pid_of = losses.particle_pids(df, log)
    assert pid_of == {0: 0, 1: 1}
    sw, _ = switches.classify(df, truth)
    first = sw.iloc[0]
    assert (first.true, first.fa, first.fb, first.A, first.B, first.cause) == (0, 3, 4, 0, 1, "overlap_taken")
    k = losses.loss_kind(first, df, truth, log, pid_of)
    assert (k["frame"], k["row"], k["det"], k["taker"]) == (4, "none", "det", "track")
    assert k["pred_r"] == pytest.approx(0.2)  # predicted at 110 px, the ball at 112
    assert k["taker_d_r"] == pytest.approx(0.08) and k["a_d_r"] == pytest.approx(0.22)
    # a recorded step leaves the linker as it was
    import tracking.link as link
    assert link.Linker.step.__name__ == "step" and link.Linker.step.__qualname__ == "Linker.step"
