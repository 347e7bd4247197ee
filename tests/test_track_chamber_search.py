"""Chamber mode's vote peaks: the bounded scan against the plain one, and the kept arrays."""

import math

import numpy as np

from tracking.chamber_search import _peaks, _peaks_bounded, _votes, search_unclaimed
from tracking.synth import ball_image


def _both(acc, min_votes, min_sep, cap=64):
    a = np.full((cap, 3), np.nan)
    b = np.full((cap, 3), np.nan)
    na = _peaks(acc, min_votes, min_sep, a)
    nb = _peaks_bounded(acc, min_votes, min_sep, b)
    return na, a[:na], nb, b[:nb]


def test_bounded_peaks_equal_the_plain_scan(rng):
    """Sparse votes with planted peaks, plateaus (equal neighbours) and sums right at the threshold."""
    for trial in range(40):
        h, w = rng.integers(8, 90, 2)
        acc = np.zeros((h, w))
        m = rng.random((h, w)) < rng.uniform(0.02, 0.5)
        acc[m] = rng.random(m.sum()) * rng.uniform(0.5, 4.0)
        for _ in range(rng.integers(0, 12)):
            y, x = rng.integers(0, h), rng.integers(0, w)
            acc[y, x] += rng.uniform(5.0, 40.0)
            if rng.random() < 0.5 and x + 1 < w:
                acc[y, x + 1] = acc[y, x]  # a plateau: two equal box sums side by side
        # thresholds: typical, and exactly a pixel's box sum as the plain scan adds it
        thr = [rng.uniform(3.0, 30.0)]
        ys, xs = np.nonzero(acc[2:-2, 2:-2] > 0)
        if len(ys):
            k = rng.integers(len(ys))
            y, x = ys[k] + 2, xs[k] + 2
            s = 0.0
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    s += acc[y + dy, x + dx]
            thr += [s, math.nextafter(s, np.inf), math.nextafter(s, -np.inf)]
        for t in thr:
            na, a, nb, b = _both(acc, t, float(rng.uniform(0.5, 8.0)), cap=int(rng.integers(1, 40)))
            assert na == nb
            assert np.array_equal(a, b)


def test_bounded_peaks_rounding_of_tenths():
    """Sums of tenths differ with the order of the adds: the margin keeps the plain scan's answer."""
    acc = np.zeros((9, 9))
    acc[3:6, 3:6] = 0.1
    acc[4, 4] = 0.7
    s = 0.0
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            s += acc[4 + dy, 4 + dx]
    for t in (s, math.nextafter(s, np.inf), math.nextafter(s, -np.inf), 1.5):
        na, a, nb, b = _both(acc, t, 1.0)
        assert na == nb and np.array_equal(a, b)
    assert _both(acc, s, 1.0)[0] == 1  # the peak is found at its exact sum, as the plain scan does
    assert _both(acc, math.nextafter(s, np.inf), 1.0)[0] == 0


def test_search_kept_arrays_do_not_carry_over(rng):
    """Frames of two sizes in turn: each call's answer is that of a first call."""
    def frame(shape, balls):
        img = ball_image(shape, balls, background=0.7, ball_level=0.2, blur_px=0.5, noise_sigma=0.01, rng=rng)
        return np.clip(np.round(img * 255), 0, 255).astype(np.uint8)

    a = frame((160, 170), np.array([(40.0, 40.0, 10.0), (100.0, 45.0, 10.0), (60.0, 110.0, 10.0)]))
    b = frame((120, 200), np.array([(50.0, 60.0, 10.0), (150.0, 50.0, 10.0)]))
    none = np.zeros((0, 2))
    first_a = search_unclaimed(a, 10.0, none)
    first_b = search_unclaimed(b, 10.0, none)
    claimed_a = search_unclaimed(a, 10.0, np.array([[40.0, 40.0]]))
    assert len(first_a) >= 3 and len(first_b) >= 2
    for _ in range(2):
        assert np.array_equal(search_unclaimed(b, 10.0, none), first_b)
        assert np.array_equal(search_unclaimed(a, 10.0, none), first_a)
        assert np.array_equal(search_unclaimed(a, 10.0, np.array([[40.0, 40.0]])), claimed_a)
    assert len(claimed_a) == len(first_a) - 1


def _votes_plain(small, cnt, r_s, thr):
    """Naive: every unclaimed pixel's gradient in floats, its two votes split bilinearly."""
    h, w = small.shape
    acc = np.zeros((h, w))
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            if cnt[y, x] != 0:
                continue
            gx = 0.5 * (float(small[y, x + 1]) - float(small[y, x - 1]))
            gy = 0.5 * (float(small[y + 1, x]) - float(small[y - 1, x]))
            m2 = gx * gx + gy * gy
            if m2 < thr * thr:
                continue
            m = math.sqrt(m2)
            ux, uy = gx / m * r_s, gy / m * r_s
            for sgn in (-1.0, 1.0):
                vx, vy = x + sgn * ux, y + sgn * uy
                ix, iy = math.floor(vx), math.floor(vy)
                if ix < 0 or iy < 0 or ix >= w - 1 or iy >= h - 1:
                    continue
                ax, ay = vx - ix, vy - iy
                acc[iy, ix] += (1.0 - ax) * (1.0 - ay)
                acc[iy, ix + 1] += ax * (1.0 - ay)
                acc[iy + 1, ix] += (1.0 - ax) * ay
                acc[iy + 1, ix + 1] += ax * ay
    return acc


def test_votes_equal_the_plain_float_test(rng):
    """The whole-level gradient test decides as the float one, at the threshold too."""
    for thr in (6.0, 5.0, math.sqrt(18.0), 0.5):
        small = rng.integers(0, 256, (40, 50)).astype(np.uint8)
        small[10:20] = rng.integers(100, 108, (10, 50))  # gradients near the threshold
        small[25:30, 5:45] = np.arange(40, dtype=np.uint8) * 6  # a ramp: |gx| exactly 6
        cnt = (rng.random((40, 50)) < 0.2).astype(np.uint8) * 3
        acc = np.zeros((40, 50))
        _votes(small, cnt, 4.5, thr, acc)
        assert np.array_equal(acc, _votes_plain(small, cnt, 4.5, thr))
        assert acc.sum() > 0


def test_claims_of_their_own_radii(rng):
    """Each claim its own radius: the scalar radius's answer where all are equal; a ball of 7 px
    claimed with a disc of 7 px (not the searched 11 px) leaves its larger neighbour to be found."""
    img = ball_image((120, 160), np.array([(40.0, 60.0, 7.0), (64.0, 60.0, 11.0), (120.0, 60.0, 11.0)]),
                     background=0.7, ball_level=0.2, blur_px=0.5, noise_sigma=0.01, rng=rng)
    img = np.clip(np.round(img * 255), 0, 255).astype(np.uint8)
    cl = np.array([[40.0, 60.0], [120.0, 60.0]])
    same = search_unclaimed(img, 11.0, cl, claims_r=np.full(2, 11.0))
    assert np.array_equal(same, search_unclaimed(img, 11.0, cl))
    own = search_unclaimed(img, 11.0, cl, claims_r=np.array([7.0, 11.0]))
    near = lambda c: len(c) and np.hypot(c[:, 0] - 64.0, c[:, 1] - 60.0).min() < 2.0  # noqa: E731
    assert near(own)
    # a claim reaching over its whole rim hides it
    assert not near(search_unclaimed(img, 11.0, cl, claims_r=np.array([35.0, 11.0])))
