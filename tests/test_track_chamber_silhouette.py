"""Chamber mode, backlit silhouettes: overlapping pairs fitted as the union of two discs."""

import math

import numpy as np
import pytest

from tracking.chamber_fit import build_template
from tracking.chamber_silhouette import PAIR_COLUMNS, fit_pairs, silhouette_look, split_pairs

R = 12.0
BG = 0.85
LEVEL = -0.8  # a dark ball on the bright light
# the full fit's parameters: cx, cy, r, s, bg, gx, gy, a, lx, ly, q, k
FLAT = np.array([0.0, 0.0, R, 0.3, 0.0, 0.0, 0.0, LEVEL, 0.0, 0.0, 0.0, 0.0])
SHADED = np.array([0.0, 0.0, R, 0.5, 0.0, 0.0, 0.0, -0.35, -0.2, -0.25, 0.5, 0.5])
C = {name: k for k, name in enumerate(PAIR_COLUMNS)}


def _silhouettes(shape, centres, rng, noise=0.01, sub=6, bars=()):
    """Naive: dark discs (hard edges, ``sub`` x ``sub`` samples a pixel), their union; gray bars.

    ``bars``: ``(x0, y0, x1, y1, darkness)`` rectangles (a blade, lighter than a ball).
    """
    h, w = shape
    o = (np.arange(sub) + 0.5) / sub - 0.5
    ys = np.arange(h)[:, None, None, None] + o[None, None, :, None]
    xs = np.arange(w)[None, :, None, None] + o[None, None, None, :]
    inside = np.zeros((h, w, sub, sub), bool)
    for cx, cy in centres:
        inside |= (xs - cx) ** 2 + (ys - cy) ** 2 < R * R
    cover = inside.mean(axis=(2, 3))
    img = BG + LEVEL * cover
    for x0, y0, x1, y1, dk in bars:
        part = (xs >= x0) & (xs < x1) & (ys >= y0) & (ys < y1)
        img = np.minimum(img, BG + LEVEL * dk * part.mean(axis=(2, 3)) + (1 - part.mean(axis=(2, 3))) * 10)
    return np.clip(img + rng.normal(0, noise, shape), 0, 1).astype(np.float32)


def test_silhouette_look_tells_a_backlit_ball_from_a_shaded_one():
    assert silhouette_look(build_template(FLAT, shaded=False), R)
    assert not silhouette_look(build_template(SHADED, shaded=True), R)
    # a bright flat disc (a lit ball on a dark wall) is no silhouette either
    bright = FLAT.copy()
    bright[7] = 0.6
    assert not silhouette_look(build_template(bright, shaded=False), R)


@pytest.mark.parametrize("offset_r, angle", [(0.3, 0.4), (0.55, 2.0), (0.9, -1.2)])
def test_pair_fit_finds_both_centres_of_an_overlapping_pair(rng, offset_r, angle):
    a = np.array([40.3, 41.6])
    b = a + offset_r * R * np.array([math.cos(angle), math.sin(angle)])
    img = _silhouettes((84, 84), [a, b], rng)
    tab = build_template(FLAT, shaded=False)
    # rough starts: A nearer the middle of the two (where one disc's fit lands), B off
    start = np.array([[*(a + 0.3 * (b - a)), *(b + np.array([1.2, -0.9])), BG, LEVEL]])
    out = fit_pairs(img, start, tab, r_px=R, noise=0.02)[0]
    assert out[C["ok"]] == 1.0
    assert np.hypot(*(out[0:2] - a)) < 0.1
    assert np.hypot(*(out[2:4] - b)) < 0.1
    assert abs(out[C["bg"]] - BG) < 0.02 and abs(out[C["level"]] / LEVEL - 1) < 0.05
    # one disc cannot explain the union: its rms on the same pixels is several times the pair's
    assert out[C["rms_single"]] > 3 * out[C["rms"]]
    # both balls' own bands and outlines are explained
    for k in ("share", "share_a", "share_b", "share_out_a", "share_out_b"):
        assert out[C[k]] > 0.9, k


@pytest.mark.slow  # compiles the kernel a second time, for a float32 table (~20 s)
def test_pair_fit_reads_a_float32_table_as_its_float64_copy(rng):
    """The float32 table goes to the pair kernel widened (chamber_fit's float64 copy of the last
    table): the fits of the float32 table read directly, to rounding."""
    import tracking.chamber_fit as cf
    from tracking.chamber_silhouette import _centre_level, fit_pairs_kernel

    a = np.array([40.3, 41.6])
    b = a + 0.6 * R * np.array([math.cos(0.7), math.sin(0.7)])
    img = _silhouettes((84, 84), [a, b], rng)
    tab, half, step = build_template(FLAT, shaded=False)
    assert tab.dtype == np.float32
    starts = np.array([[*(a + 0.3 * (b - a)), *(b + np.array([1.2, -0.9])), BG, LEVEL],
                       [*(a - 0.4), *(b + 0.8), BG, LEVEL]])
    wide = fit_pairs(img, starts, (tab, half, step), r_px=R, noise=0.02)
    assert cf._WIDE_LAST[0]() is tab
    narrow = np.full_like(wide, np.nan)
    fit_pairs_kernel(img, 1.0, np.ones((1, 1), np.uint8), False, tab, float(half), float(step),
                     _centre_level((tab, half, step)), R, 0.6, 2.5, 1.0, 0.02, starts, np.zeros((0, 2)), narrow,
                     False)
    assert (wide[:, C["ok"]] == 1.0).all()
    assert np.array_equal(np.isnan(wide), np.isnan(narrow))
    assert np.allclose(wide, narrow, rtol=1e-12, atol=1e-12, equal_nan=True)


def test_pair_fit_of_one_ball_puts_the_second_on_it(rng):
    """A single silhouette: the pair fit cannot separate two centres (the tracker's minimum separation)."""
    a = np.array([40.5, 39.8])
    img = _silhouettes((84, 84), [a], rng)
    tab = build_template(FLAT, shaded=False)
    out = fit_pairs(img, np.array([[a[0] - 0.5, a[1], a[0] + 1.5, a[1] + 0.5, BG, LEVEL]]), tab, r_px=R,
                    noise=0.02)[0]
    assert np.hypot(*(out[0:2] - out[2:4])) < 1.0 or out[C["rms_single"]] < 1.5 * out[C["rms"]]


def _scene(rng, bars=()):
    """Ten isolated balls and a pair (the second 0.5 r behind the first), 200 x 200."""
    iso = [np.array([25.0 + 50 * (k % 4), 25.0 + 50 * (k // 4)]) + rng.uniform(-2, 2, 2) for k in range(10)]
    a = np.array([125.4, 130.2])
    b = a + 0.5 * R * np.array([0.8, 0.6])
    return iso, a, b, _silhouettes((200, 200), iso + [a, b], rng, bars=bars)


def test_split_pairs_adds_the_ball_behind_and_moves_the_one_in_front(rng):
    iso, a, b, img = _scene(rng)
    tab = build_template(FLAT, shaded=False)
    # the frame's detections: the isolated balls, and one fit between the pair's two centres
    between = a + 0.3 * (b - a)
    xy = np.vstack(iso + [between])
    found = np.column_stack([xy, np.full(len(xy), BG), np.ones(len(xy)), np.zeros((len(xy), 2))])
    rms = np.full(len(xy), 0.01)
    log = []
    out, out_rms = split_pairs(img, found, rms, np.zeros((0, 2)), tab, r_px=R, scale=1.0, mask=None,
                               rms_lim=0.05, gain_range=(0.4, 2.5), noise=0.02, log=log)
    assert len(out) == len(found) + 1 and len(out_rms) == len(out)
    np.testing.assert_array_equal(out[:10], found[:10])  # the isolated balls are left alone
    for c in (a, b):
        assert np.hypot(out[:, 0] - c[0], out[:, 1] - c[1]).min() < 0.15
    assert any(kept for _, _, kept, _ in log)


def test_split_pairs_takes_no_ball_on_a_blade_or_at_a_lost_tracks_empty_place(rng):
    """A short gray bar (a blade's end, lighter than a ball) beside a ball; a lost track on the light."""
    iso = [np.array([25.0 + 50 * (k % 4), 25.0 + 50 * (k // 4)]) + rng.uniform(-2, 2, 2) for k in range(10)]
    a = np.array([125.4, 130.2])
    img = _silhouettes((200, 200), iso + [a], rng, bars=[(a[0] + 8, a[1] - 15, a[0] + 30, a[1] + 15, 0.8)])
    tab = build_template(FLAT, shaded=False)
    xy = np.vstack(iso + [a])
    found = np.column_stack([xy, np.full(len(xy), BG), np.ones(len(xy)), np.zeros((len(xy), 2))])
    lost = np.array([[a[0] - 20.0, a[1] - 14.0]])
    log = []
    out, _ = split_pairs(img, found, np.full(len(xy), 0.01), lost, tab, r_px=R, scale=1.0, mask=None,
                         rms_lim=0.05, gain_range=(0.4, 2.5), noise=0.02, log=log)
    assert len(out) == len(found)
    assert np.hypot(*(out[-1, :2] - a)) < 0.15
    kinds = [k for _, k, _, _ in log]
    assert 0 in kinds  # the bar's patch beside the ball was tried, and turned down
    assert 1 not in kinds  # the lost track is on the light: no ball there to pair


def test_tracker_follows_an_overlapping_pair_in_a_backlit_clip(rng):
    """A clip of silhouettes: with the pair fits the tracker reports both balls of a pair, without them not."""
    from tracking.chamber import ChamberTracker

    iso = [np.array([30.0 + 45 * (k % 5), 30.0 + 45 * (k // 5)]) for k in range(15)]
    a0 = np.array([120.0, 160.0])
    off = 0.45 * R * np.array([0.6, 0.8])
    found = {True: [], False: []}
    frames = []
    for i in range(8):
        a = a0 + np.array([0.7 * i, 0.2 * i])
        img = _silhouettes((200, 260), [c + 0.3 * i for c in iso] + [a, a + off], rng, sub=4)
        frames.append((np.round(img * 255).astype(np.uint8), a))
    for pairs in (True, False):
        tr = ChamberTracker(bit_depth=8, drum=None, pairs=pairs, r_px=R)
        for i, (img, a) in enumerate(frames):
            tr.step(img, i)
        ok = 0
        for i, (img, a) in enumerate(frames):
            pts = [(t.x[t.frames.index(i)], t.y[t.frames.index(i)]) for t in tr.linker.tracks() if i in t.frames]
            pts = np.array(pts).reshape(-1, 2)
            hit_a = np.hypot(pts[:, 0] - a[0], pts[:, 1] - a[1]).min() < 0.2 * R
            hit_b = np.hypot(pts[:, 0] - a[0] - off[0], pts[:, 1] - a[1] - off[1]).min() < 0.2 * R
            ok += hit_a and hit_b
        found[pairs].append(ok)
        assert tr._pairs is pairs
    assert found[True][0] >= 7
    assert found[False][0] <= 2


def test_second_outline_a_lost_tracks_ball_may_have_its_outline_hidden():
    from tracking.chamber_silhouette import second_outline_ok

    share = np.array([np.nan, 0.2, 0.6, 1.0, 0.7, 0.5])
    n = np.array([0, 4, 4, 4, 12, 30])
    # a lost track's ball: no outline pixels, or a few mostly explained, will do; a few mostly not will not
    assert second_outline_ok(share, n, np.ones(6, bool)).tolist() == [True, False, True, True, True, True]
    # a new ball needs enough outline pixels, most of them explained
    assert second_outline_ok(share, n, np.zeros(6, bool)).tolist() == [False, False, False, False, True, False]


def test_nearest_detection_matches_numpy_with_ties_and_duplicates():
    from tracking.chamber_silhouette import _nearest

    rng = np.random.default_rng(3)
    for t in range(40):
        p = rng.uniform(0, 800, (int(rng.integers(1, 60)), 2))
        q = rng.uniform(0, 800, (int(rng.integers(1, 60)), 2))
        if t % 2:
            p, q = np.round(p / 10), np.round(q / 10)  # many equal distances
            q = np.vstack([q, q])  # exact duplicates: the first one wins
        d = np.hypot(p[:, None, 0] - q[None, :, 0], p[:, None, 1] - q[None, :, 1])
        d_min, d_arg = _nearest(p, q)
        assert np.array_equal(d_min, d.min(axis=1))
        assert np.array_equal(d_arg, d.argmin(axis=1))


def test_ball_shares_one_pass_equals_four_masked_sums():
    # each ball's own band and outline (counts, weight and residual sums) of a pair fit's pixels,
    # one pass against the masks one at a time; pixels on the band edges included
    from tracking.chamber_silhouette import _ball_shares

    rng = np.random.default_rng(5)
    r, r_out = 11.5, 14.0
    out = np.empty((2, 5))
    for t in range(30):
        a = rng.uniform(30, 40, 2)
        b = a + rng.uniform(-1.5, 1.5, 2) * r
        yy, xx = np.mgrid[0:80, 0:80]
        xs, ys = xx.ravel().astype(float), yy.ravel().astype(float)
        if t % 3 == 0:  # centres on the grid: distances exactly at the band edges occur
            a, b = np.round(a), np.round(b) + 0.5
        wt, res = rng.uniform(0, 1, xs.size), rng.normal(0, 1, xs.size)
        n = int(rng.integers(xs.size // 2, xs.size))
        _ball_shares(xs, ys, wt, res, n, a[0], a[1], b[0], b[1], r, r_out, out)
        for c, (p, o) in enumerate(((a, b), (b, a))):
            d = (xs[:n] - p[0]) ** 2 + (ys[:n] - p[1]) ** 2
            do = (xs[:n] - o[0]) ** 2 + (ys[:n] - o[1]) ** 2
            own = (d < (r - 0.5) ** 2) & (do > (r + 0.5) ** 2)
            ring = (d > (r + 0.5) ** 2) & (d < r_out * r_out) & (do > (r + 0.5) ** 2)
            assert out[c, 0] == own.sum() and out[c, 3] == ring.sum()
            # the sums in pixel order, as a plain loop adds them
            for col, vals in ((1, wt[:n][own]), (2, res[:n][own]), (4, wt[:n][ring])):
                acc = 0.0
                for v in vals.tolist():
                    acc += v
                assert out[c, col] == acc
