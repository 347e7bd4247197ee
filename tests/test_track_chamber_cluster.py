"""Chamber mode, backlit silhouettes: balls in clusters of three or more overlapping discs."""

import math

import numpy as np
import pytest

from tracking.chamber_cluster import _disc_kernel, add_cluster_balls, fit_cluster, seed_at, seed_centre, seed_distance
from tracking.chamber_fit import build_template

from test_track_chamber_silhouette import BG, FLAT, LEVEL, R, _silhouettes


def _cluster(rng, n_missing):
    """Ten isolated balls and a cluster of four overlapping discs (a heap at the wall), 200 x 200."""
    iso = [np.array([25.0 + 50 * (k % 4), 25.0 + 50 * (k // 4)]) + rng.uniform(-2, 2, 2) for k in range(10)]
    c0 = np.array([122.3, 131.7])
    heap = [c0, c0 + R * np.array([1.1, 0.35]), c0 + R * np.array([0.35, 1.15]), c0 + R * np.array([1.3, 1.45])]
    img = _silhouettes((200, 200), iso + heap, rng)
    return iso, heap, img


def _found(xy):
    xy = np.asarray(xy, float).reshape(-1, 2)
    return np.column_stack([xy, np.full(len(xy), BG), np.ones(len(xy)), np.zeros((len(xy), 2))])


def test_cluster_fit_finds_four_overlapping_balls_from_rough_starts(rng):
    _, heap, img = _cluster(rng, 0)
    tab = build_template(FLAT, shaded=False)
    starts = np.array(heap) + rng.uniform(-2.0, 2.0, (4, 2))
    res = fit_cluster(img, starts, tab, r_px=R, bg=BG, level=LEVEL, noise=0.02)
    assert res is not None
    assert np.hypot(*(res["xy"] - np.array(heap)).T).max() < 0.15
    assert abs(res["bg"] - BG) < 0.02 and abs(res["level"] / LEVEL - 1) < 0.05
    # every ball is needed: without any one of them the rms is several times larger
    assert (res["rms_without"] > 3 * res["rms"]).all()
    assert (res["share_out"] > 0.9).all() and (res["share_own"] > 0.9).all()


@pytest.mark.slow  # compiles the kernel a second time, for a float32 table (~20 s)
def test_cluster_fit_reads_a_float32_table_as_its_float64_copy(rng):
    """The float32 table goes to the cluster kernel widened (chamber_fit's float64 copy of the last
    table): the fit of the float32 table read directly, to rounding."""
    import tracking.chamber_fit as cf
    from tracking.chamber_cluster import fit_cluster_kernel

    _, heap, img = _cluster(rng, 0)
    tab, half, step = build_template(FLAT, shaded=False)
    assert tab.dtype == np.float32
    starts = np.array(heap) + rng.uniform(-2.0, 2.0, (4, 2))
    fixed = np.array([[heap[0][0] - 2.2 * R, heap[0][1]]])
    res = fit_cluster(img, starts, (tab, half, step), r_px=R, fixed=fixed, bg=BG, level=LEVEL, noise=0.02, first=1)
    assert res is not None and cf._WIDE_LAST[0]() is tab
    k = len(starts)
    p = np.empty(2 * k + 4)
    stats = np.full((k, 6), np.nan)
    tc = float(tab[int(round(half / step)), int(round(half / step)), 0])
    ok, rms, sw = fit_cluster_kernel(img, 1.0, np.ones((1, 1), np.uint8), False, tab, float(half), float(step), tc, R,
                                     0.6, 2.5, 0.02, starts, fixed, BG, LEVEL, p, stats, 1)
    assert ok
    assert np.allclose(res["xy"], p[:2 * k].reshape(k, 2), rtol=0, atol=1e-9)
    assert np.isclose(res["rms"], rms, rtol=1e-9, atol=0) and np.isclose(res["n"], sw, rtol=1e-12, atol=0)
    assert np.allclose(res["rms_without"], stats[:, 5], rtol=1e-9, atol=0, equal_nan=True)


def test_seed_centre_puts_a_disc_on_the_uncovered_part_inside_the_dark():
    dark = np.zeros((60, 60), np.uint8)
    yy, xx = np.mgrid[0:60, 0:60]
    a, b = (22.0, 30.0), (36.0, 30.0)
    dark[((xx - a[0]) ** 2 + (yy - a[1]) ** 2 < R * R) | ((xx - b[0]) ** 2 + (yy - b[1]) ** 2 < R * R)] = 1
    free = (dark.astype(bool) & ((xx - a[0]) ** 2 + (yy - a[1]) ** 2 > (R + 0.5) ** 2)).astype(np.uint8)
    x, y, cov = seed_centre(dark, free, R)
    # the disc must lie in the dark (a disc centred on the crescent itself would stick out into the light)
    assert np.hypot(x - b[0], y - b[1]) <= 2.5
    assert cov > 0.8 * free.sum()


def _seed_by_filter(dark, free, r):
    """The seed by brute force: the disc's count at every pixel by a convolution, argmax in the dark."""
    import cv2

    pad = cv2.copyMakeBorder(dark, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=1)
    dt = cv2.distanceTransform(pad, cv2.DIST_L2, 5)[1:-1, 1:-1]
    cover = cv2.filter2D(free.astype(np.float32), -1, _disc_kernel(r), borderType=cv2.BORDER_CONSTANT)
    cover[dt < r - 2.0] = 0.0
    j = int(np.argmax(cover))
    y, x = divmod(j, cover.shape[1])
    return float(x), float(y), float(cover[y, x])


def test_seed_centre_is_the_convolution_argmax(rng):
    # random heaps of discs in windows of several sizes (ties of equal counts included: the first wins)
    for trial in range(40):
        h, w = rng.integers(20, 90, 2)
        r = float(rng.uniform(4.0, 15.0))
        yy, xx = np.mgrid[0:h, 0:w]
        dark = np.zeros((h, w), np.uint8)
        for _ in range(rng.integers(1, 5)):
            cx, cy = rng.uniform(0, w), rng.uniform(0, h)
            dark[(xx - cx) ** 2 + (yy - cy) ** 2 < (r * rng.uniform(0.8, 1.6)) ** 2] = 1
        free = dark & (rng.random((h, w)) < rng.uniform(0.3, 1.0)).astype(np.uint8)
        want = _seed_by_filter(dark, free, r)
        assert seed_centre(dark, free, r) == want
        assert seed_at(seed_distance(dark), free, r) == want
    # the uncovered part a small box of a larger dark window (most centres lie too far from it to
    # cover any of it), or empty
    for trial in range(20):
        h, w = rng.integers(40, 90, 2)
        r = float(rng.uniform(4.0, 12.0))
        yy, xx = np.mgrid[0:h, 0:w]
        dark = np.zeros((h, w), np.uint8)
        for _ in range(rng.integers(2, 6)):
            cx, cy = rng.uniform(0, w), rng.uniform(0, h)
            dark[(xx - cx) ** 2 + (yy - cy) ** 2 < (r * rng.uniform(1.0, 2.0)) ** 2] = 1
        x0, y0 = rng.integers(0, w - 5), rng.integers(0, h - 5)
        box = (xx >= x0) & (xx < x0 + rng.integers(1, 12)) & (yy >= y0) & (yy < y0 + rng.integers(1, 12))
        free = dark & box.astype(np.uint8) if trial % 5 else np.zeros((h, w), np.uint8)
        want = _seed_by_filter(dark, free, r)
        assert seed_at(seed_distance(dark), free, r) == want
    # nothing deep enough in the dark: the first pixel, count 0
    assert seed_centre(np.zeros((30, 30), np.uint8), np.ones((30, 30), np.uint8), 5.0) == (0.0, 0.0, 0.0)


def test_add_cluster_balls_adds_the_missing_balls_of_a_heap(rng):
    iso, heap, img = _cluster(rng, 2)
    tab = build_template(FLAT, shaded=False)
    # the single and pair fits found the isolated balls and two of the heap's four
    found = _found(iso + heap[:2])
    log = []
    out, out_rms = add_cluster_balls(img, found, np.full(len(found), 0.01), tab, r_px=R, scale=1.0, mask=None,
                                     rms_lim=0.05, gain_range=(0.4, 2.5), noise=0.02, log=log)
    assert len(out) == len(found) + 2 and len(out_rms) == len(out)
    np.testing.assert_array_equal(out[:len(found)], found)  # the detections are left where they were
    for c in heap[2:]:
        assert np.hypot(out[len(found):, 0] - c[0], out[len(found):, 1] - c[1]).min() < 0.3
    assert log


def test_add_cluster_balls_adds_nothing_where_every_ball_is_found(rng):
    iso, heap, img = _cluster(rng, 0)
    tab = build_template(FLAT, shaded=False)
    found = _found(iso + heap)
    out, _ = add_cluster_balls(img, found, np.full(len(found), 0.01), tab, r_px=R, scale=1.0, mask=None,
                               rms_lim=0.05, gain_range=(0.4, 2.5), noise=0.02)
    np.testing.assert_array_equal(out, found)


def test_add_cluster_balls_takes_no_ball_on_a_blade(rng):
    """A gray bar (a blade, lighter than a ball) across the edge of a found ball: no ball is added."""
    iso = [np.array([25.0 + 50 * (k % 4), 25.0 + 50 * (k // 4)]) + rng.uniform(-2, 2, 2) for k in range(10)]
    a = np.array([125.4, 130.2])
    img = _silhouettes((200, 200), iso + [a], rng, bars=[(a[0] + 5, a[1] - 14, a[0] + 32, a[1] + 14, 0.8)])
    tab = build_template(FLAT, shaded=False)
    found = _found(iso + [a])
    log = []
    out, _ = add_cluster_balls(img, found, np.full(len(found), 0.01), tab, r_px=R, scale=1.0, mask=None,
                               rms_lim=0.05, gain_range=(0.4, 2.5), noise=0.02, log=log)
    assert len(out) == len(found)
    assert log  # the bar's patch was tried, and turned down


def _heap(rng):
    """Ten isolated balls and a heap of seven overlapping discs in two rows (as against the drum's
    rim): its dark patch is about four discs and six radii long, 260 x 200."""
    iso = [np.array([25.0 + 50 * (k % 5), 25.0 + 40 * (k // 5)]) + rng.uniform(-2, 2, 2) for k in range(10)]
    c0 = np.array([70.3, 141.6])
    heap = [c0 + R * np.array([1.3 * k, 0.0]) for k in range(4)] + \
           [c0 + R * np.array([0.65 + 1.3 * k, 1.1]) for k in range(3)]
    heap = [h + rng.uniform(-0.5, 0.5, 2) for h in heap]
    return iso, heap, _silhouettes((200, 260), iso + heap, rng)


def test_add_cluster_balls_seeds_a_heap_larger_than_two_discs(rng):
    """A heap none of whose balls was found: its patch is searched, its balls fitted together."""
    iso, heap, img = _heap(rng)
    tab = build_template(FLAT, shaded=False)
    found = _found(iso)
    out, _ = add_cluster_balls(img, found, np.full(len(found), 0.01), tab, r_px=R, scale=1.0, mask=None,
                               rms_lim=0.05, gain_range=(0.4, 2.5), noise=0.02)
    new = out[len(found):, :2]
    h = np.array(heap)
    d = np.hypot(new[:, None, 0] - h[None, :, 0], new[:, None, 1] - h[None, :, 1])
    assert len(new) >= 6  # (the patch was left alone when patches over 2.6 discs were taken for blades)
    assert (d.min(axis=1) < 0.3).all()  # each added ball is one of the heap's
    assert len(set(d.argmin(axis=1).tolist())) == len(new)  # ... and a different one


def test_add_cluster_balls_leaves_a_whole_blade_alone(rng):
    """A blade's full length (14 radii of a gray bar two radii wide) among found balls: no ball."""
    iso = [np.array([25.0 + 50 * (k % 5), 25.0 + 40 * (k // 5)]) + rng.uniform(-2, 2, 2) for k in range(10)]
    img = _silhouettes((200, 260), iso, rng, bars=[(30.0, 120.0, 30.0 + 14 * R, 120.0 + 2 * R, 0.8)])
    tab = build_template(FLAT, shaded=False)
    found = _found(iso)
    out, _ = add_cluster_balls(img, found, np.full(len(found), 0.01), tab, r_px=R, scale=1.0, mask=None,
                               rms_lim=0.05, gain_range=(0.4, 2.5), noise=0.02)
    assert len(out) == len(found)
