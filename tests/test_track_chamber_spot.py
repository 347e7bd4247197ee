"""The highlight's size (tracking.chamber_highlight.spot_radius) and the centroid window it sets."""

import math

import numpy as np
import pytest

from tracking.chamber_highlight import highlight_centroid, spot_radius


def _balls(rng, spot_r, n=6, r=14.0, size=200, bits=8):
    """Dark discs on a grey wall, each with a clipped highlight about ``spot_r`` [px] in radius, up-left."""
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    img = np.full((size, size), 0.45)
    centres = []
    for k in range(n):
        cx, cy = 30.0 + 28.3 * (k % 5) + rng.uniform(-0.5, 0.5), 40.0 + 60.0 * (k // 5) + rng.uniform(-0.5, 0.5)
        d = np.hypot(xx - cx, yy - cy)
        img[d < r] = 0.2 + 0.1 * (1 - d[d < r] / r)
        hx, hy = cx - 3.3, cy - 4.1
        near = d < r
        # the mirror image of the light, clipped at full scale: a plateau with a shoulder
        img[near] = np.minimum(1.0, img[near] + 1.2 * np.exp(-((xx[near] - hx) ** 2 + (yy[near] - hy) ** 2)
                                                             / (2 * (0.8 * spot_r) ** 2)))
        centres.append((cx, cy))
    img = img + rng.normal(0, 0.004, img.shape)
    q = np.clip(np.round(img * (2**bits - 1)), 0, 2**bits - 1).astype(np.uint8 if bits == 8 else np.uint16)
    return q, np.array(centres), r


def _spot_radius_plain(frame, xy, r, scale, inner_frac=0.45, ring_frac=0.75):
    """The same measure written out with whole-array numpy (the brute-force reference)."""
    h, w = frame.shape
    yy, xx = np.mgrid[0:h, 0:w]
    areas = []
    for cx, cy in xy:
        d2 = (xx - cx) ** 2 + (yy - cy) ** 2
        v = frame * scale
        best = v[d2 < (inner_frac * r) ** 2].max()
        ring = v[(d2 >= (inner_frac * r) ** 2) & (d2 < (ring_frac * r) ** 2)]
        half = 0.5 * (best + np.median(ring))
        areas.append(int(((d2 < (ring_frac * r) ** 2) & (v > half)).sum()))
    return math.sqrt(np.median(areas) / math.pi)


@pytest.mark.parametrize("bits", [8, 16])
def test_spot_radius_is_the_plain_count_s(rng, bits):
    frame, xy, r = _balls(rng, 3.5, bits=bits)
    scale = 1.0 / (2**bits - 1)
    assert spot_radius(frame, xy, r, scale=scale) == pytest.approx(_spot_radius_plain(frame, xy, r, scale), abs=1e-12)


def test_spot_radius_follows_the_highlight_s_size(rng):
    small = spot_radius(*_balls(rng, 1.2)[:2], 14.0, scale=1 / 255)
    large = spot_radius(*_balls(rng, 3.0)[:2], 14.0, scale=1 / 255)
    assert small < 2.0 and 3.0 < large < 4.2
    assert math.isnan(spot_radius(np.zeros((50, 50), np.uint8), np.zeros((0, 2)), 14.0))


def test_a_window_as_wide_as_the_spot_finds_its_centre(rng):
    """A clipped highlight: its brightest sample is anywhere on the plateau; a 5 x 5 window round that
    sample misses part of it, one of the spot's radius takes it whole."""
    frame, xy, r = _balls(rng, 3.0, n=10)
    true = xy + [-3.3, -4.1]
    narrow = highlight_centroid(frame, xy, r, scale=1 / 255, reach_px=2)
    wide = highlight_centroid(frame, xy, r, scale=1 / 255, reach_px=int(round(spot_radius(frame, xy, r, scale=1 / 255))))
    err_n = np.hypot(*(narrow - true).T)
    err_w = np.hypot(*(wide - true).T)
    assert np.sqrt(np.mean(err_w**2)) < 0.2 < np.sqrt(np.mean(err_n**2))


def test_alone_whole_refuses_a_ball_near_a_fitted_one_and_a_cut_highlight(rng):
    from tracking.chamber_front import alone_whole

    frame, xy, r = _balls(rng, 3.0, n=5)
    frame = frame.copy()
    # a dark ball in front covers half of ball 2's highlight
    yy, xx = np.mgrid[0:frame.shape[0], 0:frame.shape[1]]
    hx, hy = xy[2] + [-3.3, -4.1]
    frame[np.hypot(xx - (hx - 8.0), yy - hy) < 8.0] = 40
    area = math.pi * spot_radius(frame, xy[[0, 1, 3, 4]], r, scale=1 / 255) ** 2
    keep = alone_whole(frame, xy, np.zeros((0, 2)), r, scale=1 / 255, min_spot_px2=0.7 * area)
    assert keep.tolist() == [True, True, False, True, True]
    # a ball found by its band fit within a radius: the one shown by its highlight alone is behind it
    claims = np.array([xy[0] + [0.9 * r, 0.0], xy[4] + [1.1 * r, 0.0]])
    keep = alone_whole(frame, xy, claims, r, scale=1 / 255, claim_frac=1.0)
    assert keep.tolist() == [False, True, True, True, True]
    # neither test asked for: all kept
    assert alone_whole(frame, xy, claims, r, scale=1 / 255).all()


def test_the_model_table_takes_the_highlight_path_where_the_balls_have_a_broad_one(tmp_path):
    """The own render: the model's table fits its balls (no learned table); they have a broad
    highlight, so its centroid window widens and the highlight path runs with the offset measured
    on the model's fits (up-left, where the renderer's light puts it)."""
    import json

    from data_samples import render, synthetic
    from tracking.chamber import ChamberTracker
    from tracking.video import open_video

    tracks = synthetic.chamber_tracks(60, 1, 2000.0, seed=3)
    res = render.render_chamber(tmp_path / "c", tracks, fps=2000.0, seed=3, progress=False)
    clip = tmp_path / "c"
    with open_video(clip / json.loads((clip / "truth.json").read_text())["video"]) as rd:
        tr = ChamberTracker(bit_depth=rd.info.bit_depth)
        for i, frame in rd:
            tr.step(frame, i)
    assert res is not None and tr.learned is None
    assert tr._hl_reach == 4 and tr._hl_area == pytest.approx(math.pi * 3.6**2, rel=0.15)
    assert tr._hl_off is not None and tr._hl_off[0] < -0.15 * tr.r and tr._hl_off[1] < -0.15 * tr.r
    assert tr._front  # the highlight path's levels were learned
