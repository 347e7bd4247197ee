"""The drop variants benchmark (benchmarks/track_drop_variants.py): its score against a hand count."""

import numpy as np
import pandas as pd


def test_score_counts_only_frames_with_the_ball_in_view(load_benchmark):
    mod = load_benchmark("track_drop_variants")
    truth = pd.DataFrame({"frame": [0, 1, 2, 3], "x_px": [10.0, 11.0, 12.0, 13.0], "y_px": [5.0] * 4,
                          "visible_fraction": [1.0, 1.0, 0.61, 0.2]})
    # frame 3 (20 % in view) is off by 9 px and must not count; frame 2 is missed
    df = pd.DataFrame({"frame": [0, 1, 3], "particle": [0, 0, 0], "x_px": [10.3, 11.0, 4.0],
                       "y_px": [5.4, 5.0, 5.0]})
    s = mod.score(df, truth)
    assert s["tracks"] == 1 and s["frames_in_view"] == 3 and s["frames_tracked"] == 2
    assert np.isclose(s["rms_px"], np.sqrt(0.5**2 / 2)) and np.isclose(s["max_px"], 0.5)
    assert set(mod.VARIANTS) >= {"base", "b12", "exp", "b10mp4"} and mod.VARIANTS["base"] == {}
