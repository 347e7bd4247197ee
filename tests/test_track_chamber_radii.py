"""Chamber mode with a pinhole camera near the wall: each ball tracked with its own image radius."""

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import linear_sum_assignment

from tracking.chamber_radii import RadiusTables
from tracking.chamber_fit import build_template, fit_balls
from tracking.track import track, tracks_table

render = pytest.importorskip("data_samples.render")
synthetic = pytest.importorskip("data_samples.synthetic")


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    # balls in lanes near the drum's rim, each at a depth of its own: at 0.3 m from the wall the
    # nearest look 1.45 times as large as the farthest (6.1 .. 8.8 px)
    tracks = synthetic.chamber_tracks(30, 6, 2000.0, seed=3)
    depth = np.random.default_rng(3).uniform(-0.07, 0.07, 30)
    tracks["x_m"] = depth[tracks["particle"].to_numpy()]
    return render.render_chamber(tmp_path_factory.mktemp("persp") / "c", tracks, fps=2000.0, width_px=500,
                                 height_px=500, seed=3, progress=False, distance_m=0.3)


def _matched(df, truth):
    """Rows (true r_px, found r_px, centre error) of the balls at least 90 % visible."""
    rows = []
    for f, tg in truth.groupby("frame"):
        dg = df[df["frame"] == f]
        d = np.hypot(tg.x_px.to_numpy()[:, None] - dg.x_px.to_numpy()[None, :],
                     tg.y_px.to_numpy()[:, None] - dg.y_px.to_numpy()[None, :])
        ri, ci = linear_sum_assignment(np.where(d < 3.0, d, 1e6))
        ok = (d[ri, ci] < 3.0) & (tg.visible_fraction.to_numpy()[ri] >= 0.9)
        rows.append(np.column_stack([tg.r_px.to_numpy()[ri[ok]], dg.r_px.to_numpy()[ci[ok]], d[ri[ok], ci[ok]]]))
    return np.vstack(rows), int((truth.visible_fraction >= 0.9).sum())


def test_each_ball_keeps_its_own_radius(clip):
    df = track(clip.video_path, mode="chamber", progress=False)
    truth = pd.read_csv(clip.truth_tracks_path)
    m, n_seen = _matched(df, truth)
    rel = np.abs(m[:, 1] / m[:, 0] - 1.0)
    # one radius for all would be at least 15 % off the smallest or the largest ball
    spread = truth.r_px.max() / truth.r_px.min()
    assert spread > 1.35
    assert len(m) >= 0.95 * n_seen
    assert np.median(rel) < 0.012 and rel.max() < 0.04
    assert float(np.sqrt(np.mean(m[:, 2] ** 2))) < 0.3
    # the found radii follow the true ones across the range
    assert np.corrcoef(m[:, 0], m[:, 1])[0, 1] > 0.98


def test_stacked_tables_fit_like_single_tables(rng):
    # a frame with two balls of different radii, each drawn from its own table: one call with the
    # stack (each ball its table and radius) gives what two calls with one table each give
    # when each ball's neighbour claims the disc of its own radius
    params = np.array([0.0, 0.0, 9.0, 0.8, 0.0, 0.0, 0.0, -0.35, 0.3, 0.2, 0.4, 0.1])
    rt = RadiusTables(params, 6.0, 10.0, 9.0)
    k = rt.index(np.array([6.6, 9.4]))
    tabs, half, step = rt.template(k)
    assert rt.built[k].all() and rt.built.sum() == 2
    h = w = 60
    img = np.full((h, w), 0.5)
    yy, xx = np.mgrid[0:h, 0:w]
    centres = np.array([[20.3, 24.6], [38.8, 33.1]])
    n = tabs.shape[1]
    for (cx, cy), kk in zip(centres, k):
        ix = np.clip(np.rint((xx - cx + half) / step).astype(int), 0, n - 1)
        iy = np.clip(np.rint((yy - cy + half) / step).astype(int), 0, n - 1)
        img += tabs[kk][iy, ix, 0]
    img = (img + rng.normal(0, 0.002, img.shape)).astype(np.float32)
    rad = rt.radii[k]
    starts = centres + [[0.3, -0.2], [-0.25, 0.3]]
    both = fit_balls(img, starts, (tabs, half, step), r_px=9.0, radii=rad, table_index=k, cold=True)
    for i, other in ((0, starts[1:]), (1, both[:1, :2])):  # (the first ball's claim moves with its fit)
        one = fit_balls(img, starts[i:i + 1], (tabs[k[i]], half, step), r_px=rad[i], cold=True, others=other,
                        others_r=rad[1 - i:2 - i])
        assert np.allclose(both[i, :2], one[0, :2], atol=1e-6)
        assert np.hypot(*(both[i, :2] - centres[i])) < 0.1  # (the image: the nearest table samples)
    # the single-table call of a one-radius clip is the stack of one
    tab1 = build_template(params, shaded=True)
    a = fit_balls(img, starts, tab1, r_px=9.0, cold=True)
    b = fit_balls(img, starts, (tab1[0][None], tab1[1], tab1[2]), r_px=9.0, radii=np.full(2, 9.0),
                  table_index=np.zeros(2, int), others_r=np.zeros(0), cold=True)
    assert np.array_equal(a, b)


def test_radii_follow_their_balls_through_the_pair_and_cluster_fits():
    # the silhouettes' pair and cluster fits move, split and add detections; each keeps its
    # ball's radius (the nearest one before, within reach), a new one the clip's; only an unmoved
    # one keeps its sample.  Naive reference: a loop over the pairs.
    from tracking.chamber import _radii_after

    rng = np.random.default_rng(5)
    before = rng.uniform(0, 200, (12, 2))
    radii = rng.uniform(8, 12, 12)
    samples = np.where(rng.random(12) < 0.5, radii + 0.1, np.nan)
    after = np.vstack([before[:8], before[8:10] + 1.5, rng.uniform(400, 500, (3, 2))])  # 2 moved, 3 new
    got_r, got_s = _radii_after(after, before, radii, samples, 10.0, 5.0)
    for k, p in enumerate(after):
        d = [np.hypot(*(p - q)) for q in before]
        j = int(np.argmin(d))
        assert got_r[k] == (radii[j] if d[j] < 5.0 else 10.0)
        want = samples[j] if d[j] == 0.0 else np.nan
        assert (np.isnan(got_s[k]) and np.isnan(want)) or got_s[k] == want
    assert (got_r[10:] == 10.0).all() and np.isnan(got_s[8:]).all()
    empty_r, empty_s = _radii_after(after, np.zeros((0, 2)), np.zeros(0), np.zeros(0), 10.0, 5.0)
    assert (empty_r == 10.0).all() and np.isnan(empty_s).all()


def test_pinhole_clip_with_the_silhouettes_pair_fits_keeps_each_balls_radius(clip, monkeypatch):
    # a backlit clip through a pinhole takes the pair fits with balls of different radii.  Forced
    # here on the front-lit clip, with the pair fit standing in for one that splits a detection
    # (it adds a second detection 0.2 px beside the first): every detection keeps a radius (before,
    # the radii no longer lined up with the detections) and the added one takes its ball's
    import tracking.chamber_silhouette as sil
    from tracking.chamber import ChamberTracker
    from tracking.video import open_video

    def split(frame, found, rms, *a, **k):
        extra = found[:1].copy()
        extra[:, 0] += 0.2
        return np.vstack([found, extra]), np.concatenate([rms, rms[:1]])

    monkeypatch.setattr(sil, "split_pairs", split)
    with open_video(clip.video_path) as rd:
        tr = ChamberTracker(bit_depth=rd.info.bit_depth, clusters=False)
        for i, frame in rd:
            if i == 1:
                assert tr.radius_tables is not None
                tr._pairs = True
            tr.step(frame, i)
        df = tracks_table(tr.tracks(min_length=3), rd.info.fps, rd.info.height_px)
    truth = pd.read_csv(clip.truth_tracks_path)
    assert df["particle"].nunique() >= 0.8 * truth["particle"].nunique()
    # the radii stay the balls' own, not the clip's one
    assert df["r_px"].max() / df["r_px"].min() > 1.25
