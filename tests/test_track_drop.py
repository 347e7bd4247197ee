"""Drop mode end to end on rendered clips (rendered on the fly, small) and on the command line."""

import json

import numpy as np
import pandas as pd
import pytest

import ballmill
from tracking.track import COLUMNS, track

render = pytest.importorskip("data_samples.render")

SMALL = dict(radius_m=0.002, px_per_m=4000.0, fps=1500.0, width_px=200, height_px=300,
             drop_height_m=0.03, vx_mps=0.1, e_n=0.8, roll_deg=0.4, duration_s=0.16, seed=3)


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    out = {}
    base = tmp_path_factory.mktemp("drop")
    for look in ("backlit", "frontlit"):
        res = render.render_drop(base / look, look=look, progress=False, **SMALL)
        out[look] = res
    return out


def _errors(df, res):
    truth = pd.read_csv(res.truth_tracks_path)
    m = df.merge(truth, on="frame", suffixes=("", "_t"))
    return truth, np.hypot(m.x_px - m.x_px_t, m.y_px - m.y_px_t)


@pytest.mark.parametrize("look", ["backlit", "frontlit"])
def test_drop_tracks_every_frame_once_to_sub_tenth_pixel(clips, look):
    res = clips[look]
    df = track(res.video_path, px_per_m=SMALL["px_per_m"], progress=False)
    assert list(df.columns) == COLUMNS + ["x_m", "y_m"]
    truth, err = _errors(df, res)
    assert df["particle"].nunique() == 1  # no spurious track, the reflection included
    assert set(df["frame"]) == set(truth["frame"])  # release to rest
    assert np.sqrt(np.mean(err**2)) < 0.05
    assert np.allclose(df["t_s"], df["frame"] / SMALL["fps"])
    assert np.allclose(df["y_m"], (SMALL["height_px"] - 1 - df["y_px"]) / SMALL["px_per_m"])
    tj = json.loads(open(res.truth_path).read())
    plate = df.attrs["plate_line_px"]
    assert plate is not None and abs(plate[0] - tj["plate"]["y_px_at_x0"]) < 0.3
    roll = df.attrs["roll"]
    assert roll is not None and abs(roll["roll_deg"] - SMALL["roll_deg"]) < 0.1


def test_drop_without_calibration_estimates_gravity(clips):
    df = track(clips["backlit"].video_path, progress=False)
    assert "x_m" not in df.columns and df["particle"].nunique() == 1
    g = df.attrs["roll"]["g_px_s2"]
    assert abs(g / SMALL["px_per_m"] - 9.81) < 0.1


def test_cli_writes_csv_and_parquet_and_refuses_to_overwrite(clips, tmp_path, capsys):
    video = str(clips["backlit"].video_path)
    out = tmp_path / "t.csv"
    assert ballmill.main(["track", video, "--out", str(out), "--no-progress",
                          "--preview", str(tmp_path / "p.mp4")]) == 0
    df = pd.read_csv(out)
    assert list(df.columns) == COLUMNS and df["frame"].dtype.kind == "i"
    assert (tmp_path / "p.mp4").stat().st_size > 0
    assert ballmill.main(["track", video, "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    pq = tmp_path / "t.parquet"
    assert ballmill.main(["track", video, "--out", str(pq), "--no-progress", "--px-per-m", "4000"]) == 0
    assert list(pd.read_parquet(pq).columns) == COLUMNS + ["x_m", "y_m"]


def test_cli_bad_input_leaves_nothing(tmp_path, capsys):
    out = tmp_path / "t.csv"
    folder = tmp_path / "frames"
    folder.mkdir()
    import cv2

    cv2.imwrite(str(folder / "f_000.png"), np.zeros((20, 20), np.uint8))
    cv2.imwrite(str(folder / "f_001.png"), np.zeros((21, 20), np.uint8))
    assert ballmill.main(["track", str(folder), "--out", str(out)]) == 2
    assert "--fps" in capsys.readouterr().err
    assert ballmill.main(["track", str(folder), "--out", str(out), "--fps", "100"]) == 2
    assert "same size" in capsys.readouterr().err
    assert ballmill.main(["track", str(tmp_path / "missing.mp4"), "--out", str(out)]) == 2
    assert ballmill.main(["track", str(folder), "--out", str(tmp_path / "t.txt"), "--fps", "1"]) == 2
    assert list(tmp_path.iterdir()) == [folder]


def test_a_smeared_silhouette_is_tracked_on_the_streak_centre(tmp_path):
    """250 fps, exposure half a frame: the falling ball smears over up to half its radius.

    Naive reference: the renderer's exact centres. A disk of the known radius
    fitted to the streak settles at one of its ends (errors up to 1.5 px
    before); the fit free to grow stays on the centre.
    """
    res = render.render_drop(tmp_path / "fast", fps=250.0, px_per_m=2500.0, width_px=96, height_px=240,
                             radius_m=0.0025, drop_height_m=0.06, duration_s=0.11, look="backlit",
                             supersample=2, seed=0, progress=False)
    df = track(res.video_path, px_per_m=2500.0, progress=False)
    truth, err = _errors(df, res)
    speed = np.hypot(*np.gradient(truth[["x_px", "y_px"]].to_numpy(), axis=0).T)
    assert df["particle"].nunique() == 1
    fast = speed[df["frame"].to_numpy()] > 2.0  # px per frame, smear > 1 px
    assert fast.sum() >= 5
    assert np.max(err.to_numpy()[fast]) < 0.25


def test_frontlit_ball_in_strong_noise_on_a_narrow_frame(tmp_path):
    """Sensor noise 5 % of full scale, a 96 px wide frame: the plate is found, the ball kept.

    Before: the plate step was judged against noise a 6-column strip cannot
    average away (no plate: tracks in the plate's noise), and the flat model
    was chosen for the shaded ball (a disk 3-4 px off on its lit part, a dozen
    tracks). Naive reference: the renderer's exact centres and plate line.
    """
    res = render.render_drop(tmp_path / "noisy", fps=500.0, px_per_m=5000.0, width_px=96, height_px=400,
                             radius_m=0.0025, drop_height_m=0.05, duration_s=0.12, look="frontlit",
                             noise_sigma=0.05, supersample=2, seed=4, progress=False)
    df = track(res.video_path, px_per_m=5000.0, progress=False)
    truth, err = _errors(df, res)
    tj = json.loads(open(res.truth_path).read())
    plate = df.attrs["plate_line_px"]
    assert plate is not None and abs(plate[0] - tj["plate"]["y_px_at_x0"]) < 0.5
    assert df["particle"].nunique() == 1
    assert len(df) == len(truth)
    # what this condition gives now: the radius comes out ~10 % small and the
    # centre ~0.5 px off (away from the light); before, the ball was lost
    assert np.median(err) < 0.8 and np.max(err) < 1.5


def test_early_frames_of_a_shaded_ball_are_fitted_again_once_the_track_settles(clips):
    """The first frames are refitted backwards, warm-started, with the anchored radius.

    Before: a shaded ball's first frames kept their cold-start fits (on ray-traced
    front-lit footage 0.2-0.4 px off in the first 5-10 frames, the rest of the
    track within 0.05-0.1 px). Here the early positions are spoilt by 0.5 px
    just before the refit; the refit must bring every one back onto the ball
    (naive reference: the renderer's exact centres).
    """
    from tracking.drop import _REFIT_EARLY, DropTracker
    from tracking.video import open_video

    res = clips["frontlit"]
    truth = pd.read_csv(res.truth_tracks_path).set_index("frame")
    tr = DropTracker(accel=(0.0, 9.81 * SMALL["px_per_m"] / SMALL["fps"] ** 2))
    with open_video(res.video_path) as rd:
        for i, frame in rd:
            if tr.active and len(tr.active[0].frames) == _REFIT_EARLY - 1:
                t = tr.active[0]
                assert t.model == "shaded" and t.pid in tr._early
                for j in range(len(t.frames)):
                    t.x[j] += 0.5  # what a fit in another minimum would leave
            tr.step(frame, i)
            if tr.active and len(tr.active[0].frames) >= _REFIT_EARLY:
                break
    t = tr.active[0]
    assert tr.n_refits == _REFIT_EARLY - 1 and t.pid not in tr._early
    f = np.asarray(t.frames)
    err = np.hypot(np.asarray(t.x) - truth.x_px[f].to_numpy(), np.asarray(t.y) - truth.y_px[f].to_numpy())
    # the last frame was fitted normally (from a spoilt velocity); the refitted ones are back
    assert err[:-1].max() < 0.15, err


@pytest.mark.parametrize("look,seed", [("frontlit", 1), ("frontlit", 3), ("backlit", 3), ("backlit", 0)])
def test_light_falling_off_into_the_corners_starts_no_track(tmp_path, look, seed):
    """Strong vignetting (half the light gone at the corners) on a small frame: a corner's dip
    in the light passes the candidate search and a shaded disk fits it, but its rim shows no
    edge. Naive reference: the one rendered ball. Without the rim test, front-lit seeds 1 and 3
    and backlit seed 3 started one to three tracks in corners."""
    res = render.render_drop(tmp_path / "v", fps=1000.0, px_per_m=2000.0, width_px=160, height_px=200,
                             vignette=0.5, duration_s=0.25, drop_height_m=0.04, supersample=1, seed=seed,
                             look=look, progress=False)
    df = track(res.video_path, fps=1000.0, px_per_m=2000.0, mode="drop", progress=False)
    assert df["particle"].nunique() == 1
    truth, err = _errors(df, res)
    assert len(df) >= 0.95 * len(truth) and err.max() < 0.5


def test_young_tracks_keep_only_the_window_their_refit_reads(clips, monkeypatch):
    """A young shaded track keeps of its frames only the pixels around its detection
    (``_window_copy``): the tracks equal those made with whole frames kept (naive reference),
    with the early refit and the radius check run."""
    import tracking.drop as drop

    window_copy = drop._window_copy
    res = clips["frontlit"]
    kw = dict(mode="drop", px_per_m=SMALL["px_per_m"], progress=False)
    runs = {}
    for name in ("window", "whole"):
        if name == "whole":
            monkeypatch.setattr(drop, "_window_copy", lambda frame, x, y, r: frame.copy())
        made = []
        real = drop.DropTracker._refit_early

        def spy(self, t, real=real, made=made):
            made.append(len(self._early.get(t.pid, {})))
            return real(self, t)

        monkeypatch.setattr(drop.DropTracker, "_refit_early", spy)
        runs[name] = track(res.video_path, **kw)
        assert made and made[0] >= 10  # the refit ran on its stored frames
    pd.testing.assert_frame_equal(runs["window"], runs["whole"], check_exact=True)
    frame = np.arange(60 * 80, dtype=np.uint16).reshape(60, 80)
    w = window_copy(frame, 40.0, 30.0, 2.0)
    half = drop._EARLY_REACH_R * 2.0 + drop._EARLY_REACH_PX
    yy, xx = np.mgrid[0:60, 0:80]
    reach = np.maximum(np.abs(xx - 40.0), np.abs(yy - 30.0))
    assert w.dtype == frame.dtype
    assert np.array_equal(w[reach <= half], frame[reach <= half])  # all it must keep
    assert not w[reach > half + 2].any()  # and not much more


def test_silhouette_at_a_bounce_keeps_the_fit_on_the_ball(tmp_path):
    """Backlit ball at its first bounce (the frame after the contact): within 0.05 px in every frame.

    Before: in the frame after the impact the fit started at the prediction (still at the
    plate) settled 3.4 px below the ball, its band half on the ball and the pixels that
    disagreed weighted out, and its rms came out lower than that of the window search's
    fit on the ball; the two are now judged on the same pixels. Naive reference: the
    renderer's exact centres.
    """
    res = render.render_drop(tmp_path / "bounce", width_px=64, height_px=760, duration_s=0.15, seed=3,
                             look="backlit", progress=False)
    df = track(res.video_path, progress=False)
    truth, err = _errors(df, res)
    assert df["particle"].nunique() == 1 and len(df) == len(truth)
    y = truth["y_px"].to_numpy()
    hit = int(np.argmax(y))  # the frame nearest the contact; the ball rises after it
    assert 5 < hit < len(y) - 5 and y[hit + 1] < y[hit] - 2.0
    assert err.max() < 0.05, f"worst {err.max():.3f} px in frame {int(np.argmax(err.to_numpy()))}"


def test_ball_leaving_the_view_is_followed_until_a_sliver_remains(tmp_path):
    """A ball launched sideways out of a narrow frame: no centre reported farther than half a
    radius outside the frame (such slivers gave fits 1-2 px off), and the frames before are kept."""
    res = render.render_drop(tmp_path / "out", width_px=120, height_px=400, px_per_m=4000.0,
                             drop_height_m=0.03, vx_mps=0.6, duration_s=0.12, fps=1500.0, seed=5,
                             progress=False)
    df = track(res.video_path, progress=False)
    truth = pd.read_csv(res.truth_tracks_path)
    r = float(truth["r_px"].iloc[0])
    assert df["particle"].nunique() == 1
    assert df["x_px"].max() <= 120 - 1 + 0.5 * r
    inside = truth[truth["x_px"] < 120 - 1 - 0.5 * r]  # at least about four fifths of the disk in view
    assert set(inside["frame"]) <= set(df["frame"])
    m = df.merge(truth, on="frame", suffixes=("", "_t"))
    assert np.hypot(m.x_px - m.x_px_t, m.y_px - m.y_px_t).max() < 0.5


def test_streaked_silhouette_is_not_fitted_behind_its_streak(tmp_path):
    """Backlit ball exposed over a whole frame period (streaks up to 3.4 px): every centre within
    0.05 px of the truth (the middle of the exposure).

    Before: each frame's fit started warm from the last frame's levels and took its robust
    weights there, so the streak's leading edge was weighted out; the fits fell up to 0.57 px
    behind (rms 0.20 px) and each prediction carried the lag on. Naive reference: the renderer's
    exact centres.
    """
    res = render.render_drop(tmp_path / "streak", width_px=64, height_px=760, duration_s=0.14, seed=3,
                             look="backlit", exposure_s=1 / 2000, progress=False)
    df = track(res.video_path, progress=False)
    truth, err = _errors(df, res)
    assert df["particle"].nunique() == 1 and len(df) == len(truth)
    assert np.abs(np.diff(truth["y_px"])).max() > 3.0  # the ball does streak
    assert err.max() < 0.05 and np.sqrt(np.mean(err**2)) < 0.02
