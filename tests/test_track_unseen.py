"""Drop tracking on footage unlike the project's renderer: a camera looking down onto the plate.

With the camera tilted down, the plate's top face shows as a band that reaches
above the contact line, brighter than the wall behind the ball; the contact
line itself has no edge, and the strongest step (the plate's front edge) lies
below it. Near the bounce the ball is seen in front of that band. The slow
test runs the tracker and the restitution analysis on ray-traced clips
(``data_samples.povray_drop``) and is the one that caught the track jumping
onto the plate face at the first bounce; the default test builds a similar
layout from ``tracking.synth`` in a second and checks the ball is followed
through the bounce.
"""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from tracking.drop import DropTracker
from tracking.synth import ball_layer


def _tilted_plate_clip(n=70, r=10.0, fps=500.0, s=4000.0, e=0.8, seed=4):
    """Frames (uint8) and truth centres of a shiny ball bouncing in front of a plate band."""
    h, w = 360, 160
    y_contact = 300.0  # row of the contact line; centre at contact: y_contact - r
    band_top, front_edge = y_contact - 12.0, y_contact + 10.0
    g = 9.81 * s / fps**2  # px per frame^2
    y0, v = 150.0, 0.0
    ys, y = [], y0
    for _ in range(n):
        ys.append(y)
        v += g
        y += v - 0.5 * g
        if y > y_contact - r:  # reflect the overshoot, as a bounce with restitution e
            over = y - (y_contact - r)
            y = y_contact - r - e * over
            v = -e * abs(v)
    rng = np.random.default_rng(seed)
    yy = np.mgrid[0:h, 0:w][0].astype(float)
    bg = np.where(yy < band_top, 0.04, np.where(yy < front_edge, 0.14, 0.27))
    frames = []
    for yc in ys:
        cover, shade = ball_layer((h, w), [[80.3, yc, r]], highlight=0.6, rim_dark=0.6,
                                  highlight_offset=(-0.3, -0.35))
        img = bg * (1 - cover) + 0.22 * shade + rng.normal(0, 0.006, (h, w))
        frames.append(np.clip(np.rint(img * 255), 0, 255).astype(np.uint8))
    return frames, np.array(ys), (front_edge, 0.0), g


def test_ball_followed_through_a_bounce_in_front_of_the_plate_face():
    frames, ys, plate, g = _tilted_plate_clip()
    # the plate line a detector finds here is the front edge, 10 px below the contact line
    tr = DropTracker(accel=(0.0, g), plate_line=plate)
    for i, f in enumerate(frames):
        tr.step(f, i)
    tracks = tr.tracks()
    assert len(tracks) == 1, [(t.frames[0], t.frames[-1]) for t in tracks]
    t = tracks[0]
    fr = np.asarray(t.frames)
    err = np.hypot(np.asarray(t.x) - 80.3, np.asarray(t.y) - ys[fr])
    assert len(fr) >= len(frames) - 1, "frames lost"
    # a ball astride the band's edge is fitted against one background level, which
    # costs up to ~1 px there; losing the ball costs tens of pixels
    assert err.max() < 2.0, (fr[np.argmax(err)], err.max())
    assert np.median(err) < 0.15, np.median(err)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("povray") is None, reason="povray is not on PATH")
@pytest.mark.parametrize("clip", ["frontlit-level", "frontlit-tilted", "backlit-level"])
def test_ray_traced_drop_is_tracked_and_analysed(tmp_path, clip):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import track_unseen

    folder, truth = track_unseen.render(tmp_path, clip, 0.3)
    row = track_unseen.evaluate(folder, truth)
    assert row["tracks"] == 1, row
    assert row["frames_tracked"] == 1.0, row
    assert row["rows_off_ball"] == 0, row
    assert row["rms_px"] < 0.2, row
    assert row["impacts_matched"] == row["impacts_true"] >= 2, row
    assert row["e_n_max_abs_err"] < 0.02, row
    assert math.isfinite(row["v_in_max_rel_err"]) and row["v_in_max_rel_err"] < 0.005, row


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("povray") is None, reason="povray is not on PATH")
def test_ray_traced_front_lit_ball_is_on_target_from_its_first_frame(tmp_path):
    """The first frames of a ray-traced front-lit drop are as good as the rest of the track.

    Before the early refit (``tracking.drop._REFIT_EARLY``) frames 1-8 of this
    clip were 0.29-0.39 px off (cold-start shading, radius still free) while
    the rest was within 0.1 px. Reference: the exact centres of the render.
    """
    import json

    import pandas as pd

    from data_samples.povray_drop import render_povray_drop
    from tracking.track import track

    scene = {"radius_m": 0.0025, "px_per_m": 4000.0, "fps": 1000.0, "width_px": 320, "height_px": 640,
             "drop_height_m": 0.05, "e_n": 0.8, "noise_sigma": 0.006, "seed": 3}
    res = render_povray_drop(tmp_path / "clip", duration_s=0.03, look="frontlit", tilt_deg=0.0,
                             video_format="png", progress=False, **scene)
    truth = json.loads(open(res.truth_path).read())
    df = track(tmp_path / "clip" / truth["video"], px_per_m=scene["px_per_m"], progress=False)
    tt = pd.read_csv(res.truth_tracks_path)
    m = df.merge(tt, on="frame", suffixes=("", "_t"))
    err = np.hypot(m.x_px - m.x_px_t, m.y_px - m.y_px_t)
    assert df["particle"].nunique() == 1 and len(m) == len(tt)
    assert err.max() < 0.2, err.to_numpy().round(3)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("povray") is None, reason="povray is not on PATH")
def test_ray_traced_ball_mirroring_the_plate_is_not_read_high(tmp_path):
    """A ray-traced ball high above a polished plate, lit from the upper right, shows the plate in
    its lower half; fitted on the whole band there the centres came out 0.059 px high on average
    (rms 0.068 px) over these 30 frames, with that band left out (tracking/mirror.py) 0.023 px
    (rms 0.040). Reference: the exact centres of the render."""
    import json

    import pandas as pd

    from data_samples.povray_drop import render_povray_drop
    from tracking.track import track

    scene = {"radius_m": 0.0025, "px_per_m": 4000.0, "fps": 1000.0, "width_px": 320, "height_px": 640,
             "drop_height_m": 0.05, "e_n": 0.8, "noise_sigma": 0.006, "seed": 12}
    res = render_povray_drop(tmp_path / "clip", duration_s=0.029, look="frontlit", tilt_deg=0.0,
                             light_deg=135.0, vx_mps=0.1, video_format="png", progress=False, **scene)
    truth = json.loads(open(res.truth_path).read())
    df = track(tmp_path / "clip" / truth["video"], px_per_m=scene["px_per_m"], progress=False)
    m = df.merge(pd.read_csv(res.truth_tracks_path), on="frame", suffixes=("", "_t"))
    dx, dy = m.x_px - m.x_px_t, m.y_px - m.y_px_t
    assert df["particle"].nunique() == 1 and len(m) == 30
    assert abs(dy.mean()) < 0.035, dy.to_numpy().round(3)
    assert np.sqrt(np.mean(dx**2 + dy**2)) < 0.05, np.hypot(dx, dy).to_numpy().round(3)
