"""The chamber benchmark's score: the seen balls take the detections first in ``recall_seen_first``."""


import pandas as pd
import pytest


def test_a_ball_in_front_keeps_the_detection_its_hidden_neighbour_is_nearer_to(load_benchmark):
    score = load_benchmark("track_chamber").score
    # frame 0: a ball in plain view and one 2 px behind it (5 % visible); the one detection
    # lies 1.5 px from the front ball, 0.5 px from the hidden one.  Frame 1: a lone ball, found.
    truth = pd.DataFrame({"frame": [0, 0, 1], "particle": [0, 1, 2], "x_px": [100.0, 102.0, 200.0],
                          "y_px": [50.0, 50.0, 80.0], "r_px": [10.0] * 3, "visible_fraction": [1.0, 0.05, 1.0]})
    det = pd.DataFrame({"frame": [0, 1], "particle": [0, 1], "x_px": [101.5, 200.2], "y_px": [50.0, 80.0]})
    s = score(det, truth)
    assert s["recall"] == pytest.approx(0.5)  # the plain assignment gives it to the hidden ball
    assert s["recall_seen_first"] == pytest.approx(1.0)
    assert s["precision"] == pytest.approx(1.0)  # a detection of a hidden ball is no false one
    # a detection beyond half a radius of every ball is matched to none, seen first or not
    far = det.assign(x_px=[106.0, 200.2])
    assert score(far, truth)["recall_seen_first"] == pytest.approx(0.5)
