"""Linking run again on recorded detections (benchmarks/track_chamber_relink.py)."""

import numpy as np
import pandas as pd

from tracking.link import Linker
from tracking.track import tracks_table


def _clip():
    """Two balls crossing (10 px radius) and a third at rest; ball 0 undetected in frames 4-5."""
    F = range(10)
    truth, dets = [], []
    for f in F:
        balls = [(0, 100.0 + 4 * f, 50.0), (1, 140.0 - 4 * f, 52.0), (2, 60.0, 90.0)]
        truth += [{"frame": f, "particle": p, "x_px": x, "y_px": y, "r_px": 10.0, "visible_fraction": 1.0}
                  for p, x, y in balls]
        dets.append(np.array([[x + 0.1, y, 10.0] for p, x, y in balls if not (p == 0 and f in (4, 5))]))
    return pd.DataFrame(truth), dets


def _run(dets, **kw):
    lk = Linker(gate_px=6.0, gate_speed=0.5, max_gap=3, accel=(0.0, 0.0), gate_new_px=12.0, **kw)
    lk.young_max_gap, lk.fit_points = 1, 4  # as the chamber tracker sets them on its first frame
    for f, d in enumerate(dets):
        lk.step(f, d)
    return lk


def test_relinking_a_record_gives_the_linkers_own_tracks_and_changes_take_effect(load_benchmark):
    rl = load_benchmark("track_chamber_relink")
    from tracking.chamber import ChamberTracker
    from types import SimpleNamespace

    truth, dets = _clip()

    def run():
        lk = _run(dets)
        tracks = ChamberTracker.tracks(SimpleNamespace(linker=lk, _last_frame=len(dets) - 1, fill_gaps=True,
                                                        r=10.0))
        return tracks_table(tracks, 1.0, 1, filled_column=True)

    rec = rl.record(run)
    assert sorted(rec["log"]) == list(range(10))
    assert rec["settings"]["gate_px"] == 6.0 and rec["settings"]["young_max_gap"] == 1
    assert rec["settings"]["fit_points"] == 4 and rec["settings"]["accel"] == (0.0, 0.0)
    again = rl.relink(rec)
    pd.testing.assert_frame_equal(again, rec["table"])
    # the gap of ball 0 is filled (straight flight): three tracks of ten rows
    assert again.groupby("particle").size().tolist() == [10, 10, 10]
    # a change is applied: with gaps of one frame bridged only, ball 0's track ends at its gap,
    # too short to keep (4 rows), and a new one begins after it (kept: the clip's end cut it short)
    short = rl.relink(rec, max_gap=1)
    sizes = short.groupby("particle")["frame"].agg(["min", "max", "size"])
    assert sorted(sizes["size"]) == [4, 10, 10]
    assert sizes[sizes["size"] == 4][["min", "max"]].values.tolist() == [[6, 9]]


def test_a_switch_is_undetected_when_its_ball_lacks_a_detection_in_its_span(load_benchmark):
    rl = load_benchmark("track_chamber_relink")
    truth, dets = _clip()
    log = {f: {"det": d} for f, d in enumerate(dets)}
    sw = pd.DataFrame({"true": [0, 0, 1], "fa": [2, 5, 2], "fb": [4, 8, 6], "A": [0, 0, 1], "B": [1, 1, 0]})
    # frame 5: the balls cross and ball 1's detection lies on ball 0 too (it counts)
    assert rl.undetected(sw, truth, log).tolist() == [True, False, False]
    # a detection more than half a radius off does not count as the ball's
    log[3] = {"det": dets[3] + np.array([[6.0, 0.0, 0.0]])}
    assert rl.undetected(sw, truth, log).tolist() == [True, False, True]
