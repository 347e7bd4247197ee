"""Chamber mode's fast per-ball fit and unclaimed-pixel search, against naive references."""

import math

import numpy as np
import pytest

from tracking.chamber_fit import (COL, OK, _claims, _solve6, build_template, claim_map, fit_balls)
from tracking.chamber_search import search_unclaimed
from tracking.refine import _NP, _eval
from tracking.synth import ball_image

R = 12.0
# a shaded ball as the full fit describes it: cx, cy, r, s, bg, gx, gy, a, lx, ly, q, k
PARAMS = np.array([0.0, 0.0, R, 0.5, 0.0, 0.0, 0.0, -0.35, -0.2, -0.25, 0.5, 0.5])


def _render_model(shape, centres, gains, bg, rng, noise):
    """Naive: the disk model evaluated pixel by pixel (later balls in front)."""
    h, w = shape
    img = np.full(shape, bg)
    jm = np.zeros((1, _NP))
    for (cx, cy), g in zip(centres, gains):
        p = PARAMS.copy()
        p[0], p[1] = cx, cy
        for y in range(max(0, int(cy - R - 4)), min(h, int(cy + R + 5))):
            for x in range(max(0, int(cx - R - 4)), min(w, int(cx + R + 5))):
                if np.hypot(x - cx, y - cy) < R + 3:
                    img[y, x] = bg + g * _eval(p, float(x), float(y), 0.0, 0.0, True, jm, 0, False)
    return np.clip(img + rng.normal(0, noise, shape), 0, 1).astype(np.float32)


def test_template_matches_the_model_between_grid_points(rng):
    tab, half, step = build_template(PARAMS, step_px=0.125)
    jm = np.zeros((1, _NP))
    for dx, dy in rng.uniform(-R - 2, R + 2, (200, 2)):
        fx, fy = (dx + half) / step, (dy + half) / step
        ix, iy = int(fx), int(fy)
        ax, ay = fx - ix, fy - iy
        val = ((1 - ax) * (1 - ay) * tab[iy, ix, 0] + ax * (1 - ay) * tab[iy, ix + 1, 0]
               + (1 - ax) * ay * tab[iy + 1, ix, 0] + ax * ay * tab[iy + 1, ix + 1, 0])
        exact = _eval(PARAMS, dx, dy, 0.0, 0.0, True, jm, 0, True)
        assert abs(val - exact) < 0.01 * abs(PARAMS[7]) + 2e-3
    assert tab.dtype == np.float32 and tab.shape[2] == 3
    # at grid points the gradient is the model's central difference (away from the edge's
    # steepest part, where the difference itself is inexact)
    h = 1e-4
    for iy, ix in rng.integers(0, tab.shape[0], (200, 2)):
        x, y = -half + ix * step, -half + iy * step
        d = (_eval(PARAMS, x + h, y, 0.0, 0.0, True, jm, 0, False)
             - _eval(PARAMS, x - h, y, 0.0, 0.0, True, jm, 0, False)) / (2 * h)
        e = (_eval(PARAMS, x, y + h, 0.0, 0.0, True, jm, 0, False)
             - _eval(PARAMS, x, y - h, 0.0, 0.0, True, jm, 0, False)) / (2 * h)
        assert abs(tab[iy, ix, 1] - d) < 1e-3 * (1 + abs(d))
        assert abs(tab[iy, ix, 2] - e) < 1e-3 * (1 + abs(e))


def test_solve_matches_numpy(rng):
    for _ in range(20):
        m = rng.normal(size=(10, 6))
        a = m.T @ m
        b = rng.normal(size=6)
        out = np.zeros(6)
        assert _solve6(a, b, 0.0, out, np.empty((6, 7)))
        assert np.allclose(out, np.linalg.solve(a, b), rtol=1e-8, atol=1e-10)
    assert not _solve6(np.zeros((6, 6)), np.ones(6), 0.0, np.zeros(6), np.empty((6, 7)))


def test_claim_map_counts_like_numpy(rng):
    h, w = 60, 80
    cur = rng.uniform([0, 0], [w, h], (12, 2))
    mask = (rng.uniform(size=(h, w)) > 0.1).astype(np.uint8)
    cnt = np.empty((h, w), np.uint8)
    claim_map(h, w, cur, 7.5, mask, True, cnt)
    yy, xx = np.mgrid[0:h, 0:w]
    naive = sum(((xx - x) ** 2 + (yy - y) ** 2 < 7.5**2).astype(int) for x, y in cur)
    naive = np.where(mask == 0, 255, naive)
    assert np.array_equal(cnt, naive)


def test_claims_of_starts_and_others_count_like_numpy(rng):
    # the fit's claim maps: every disc of the starts and of the balls found otherwise in
    # one map, those of the others alone in the second (where the mask is set)
    h, w = 60, 80
    cur = rng.uniform([0, 0], [w, h], (9, 2))
    others = rng.uniform([0, 0], [w, h], (7, 2))
    mask = (rng.uniform(size=(h, w)) > 0.1).astype(np.uint8)
    yy, xx = np.mgrid[0:h, 0:w]

    def naive(pts):
        return sum(((xx - x) ** 2 + (yy - y) ** 2 < 7.5**2).astype(int) for x, y in pts)

    for use_mask in (True, False):
        cnt = np.empty((h, w), np.uint8)
        cnt_o = np.full((h, w), 77, np.uint8)
        _claims(cur, others, np.full(len(cur), 7.5), np.full(len(others), 7.5), mask, use_mask, True, cnt, cnt_o)
        inside = mask != 0 if use_mask else np.ones((h, w), bool)
        assert np.array_equal(cnt, np.where(inside, naive(np.vstack([cur, others])), 255))
        assert np.array_equal(cnt_o[inside], naive(others)[inside])
        kept = np.full((h, w), 77, np.uint8)
        _claims(cur, others, np.full(len(cur), 7.5), np.full(len(others), 7.5), mask, use_mask, False, cnt,
                kept)
        assert np.all(kept == 77)
        assert np.array_equal(cnt, np.where(inside, naive(np.vstack([cur, others])), 255))


def test_paint_adds_and_takes_back_like_numpy(rng):
    # a fit that moves takes its disc back (-1) and paints it at the new place (+1): counts of
    # discs reaching past the image's edges, pixels outside the mask (255) left as they are
    from tracking.chamber_fit import _paint

    h, w = 50, 70
    mask = rng.uniform(size=(h, w)) > 0.15
    cnt = np.where(mask, 0, 255).astype(np.uint8)
    want = cnt.astype(np.int64)
    yy, xx = np.mgrid[0:h, 0:w]
    for _ in range(150):
        x, y = rng.uniform([-8, -8], [w + 8, h + 8])
        rad = rng.uniform(0.3, 12.0)
        _paint(cnt, x, y, rad, 1)
        disc = ((xx - x) ** 2 + (yy - y) ** 2 < rad**2) & mask
        want[disc] += 1
        if rng.uniform() < 0.5:
            _paint(cnt, x, y, rad, -1)
            want[disc] -= 1
    assert want[mask].max() >= 3
    assert np.array_equal(cnt, want.astype(np.uint8))


def test_free_balls_from_offset_starts(rng):
    truth = np.array([(40.3, 42.7), (100.6, 45.2), (70.1, 100.4), (130.8, 110.9)])
    gains = [1.0, 0.8, 1.2, 0.9]
    img = _render_model((150, 170), truth, gains, 0.45, rng, 0.01)
    tpl = build_template(PARAMS)
    starts = truth + rng.uniform(-2.5, 2.5, truth.shape)
    out = fit_balls(img, starts, tpl, r_px=R, noise=0.01)
    assert np.all(out[:, COL["status"]] == OK)
    assert np.max(np.hypot(*(out[:, :2] - truth).T)) < 0.03
    assert np.allclose(out[:, COL["gain"]], gains, atol=0.03)
    assert np.allclose(out[:, COL["bg"]], 0.45, atol=0.01)


def test_partly_hidden_ball_fitted_on_its_crescent(rng):
    # ball 1 in front of ball 0, their centres 0.8 r apart: without the exclusion the
    # hidden ball's fit is dragged into the front ball
    truth = np.array([(60.0, 60.0), (69.6, 60.0)])
    img = _render_model((120, 130), truth, [1.0, 1.0], 0.45, rng, 0.005)
    tpl = build_template(PARAMS)
    out = fit_balls(img, truth + 0.7, tpl, r_px=R, noise=0.005)
    err = np.hypot(*(out[:, :2] - truth).T)
    assert out[1, COL["status"]] == OK and err[1] < 0.05  # the front ball
    assert out[0, COL["status"]] == OK and err[0] < 0.3  # its crescent alone
    blind = fit_balls(img, truth + 0.7, tpl, r_px=R, noise=0.005, excl_margin_px=-R, robust=False)
    assert np.hypot(*(blind[:, :2] - truth).T).max() > 3 * err.max()


def test_front_ball_owns_the_overlap_the_hidden_one_does_not(rng):
    # ball 1 in front of ball 0, centres 0.8 r apart: each fit leaves out the other's disc,
    # but inside its own disc the front ball shows itself (its model predicts those pixels)
    # while the hidden ball's edge there is covered
    truth = np.array([(60.0, 60.0), (69.6, 60.0)])
    img = _render_model((120, 130), truth, [1.0, 1.0], 0.45, rng, 0.005)
    tpl = build_template(PARAMS)
    starts = truth + 0.7
    out = fit_balls(img, starts, tpl, r_px=R, noise=0.005, front_k=2.5)
    yy, xx = np.mgrid[0:120, 0:130]
    lens = []
    for i in (0, 1):
        d = np.hypot(xx - out[i, 0], yy - out[i, 1])
        d_other = np.hypot(xx - starts[1 - i, 0], yy - starts[1 - i, 1])
        lens.append(int(((d >= 0.6 * R) & (d <= R - 1.0) & (d_other < R + 1.0)).sum()))
    assert min(lens) > 60
    assert out[1, COL["n_front"]] > 0.85 * lens[1]  # the front ball
    assert out[0, COL["n_front"]] < 0.15 * lens[0]  # the hidden one
    # not asked for: no count
    assert np.all(fit_balls(img, starts, tpl, r_px=R, noise=0.005)[:, COL["n_front"]] == 0)
    # only pixels that balls found otherwise claim: the front ball against the hidden one
    # given as found, but not against another start
    alone = fit_balls(img, starts[1:], tpl, r_px=R, noise=0.005, front_k=2.5, others=starts[:1],
                      front_only_others=True)
    assert alone[0, COL["n_front"]] > 0.85 * lens[1]
    both = fit_balls(img, starts, tpl, r_px=R, noise=0.005, front_k=2.5, others=np.zeros((0, 2)),
                     front_only_others=True)
    assert np.all(both[:, COL["n_front"]] == 0)


def test_neighbour_claims_its_pixels(rng):
    # two touching flat balls: each fit must keep out of the other's disc
    balls = np.array([(50.2, 50.0, 12.0), (74.6, 50.3, 12.0)])
    img = ball_image((100, 130), balls, background=0.8, ball_level=0.2, blur_px=0.5, noise_sigma=0.005,
                     rng=rng).astype(np.float32)
    flat = np.array([0, 0, 12.0, 0.6, 0, 0, 0, -0.6, 0, 0, 0, 0])
    tpl = build_template(flat, shaded=False)
    out = fit_balls(img, balls[:, :2] + 1.0, tpl, r_px=12.0, excl_margin_px=1.0)
    assert np.all(out[:, COL["status"]] == OK)
    assert np.max(np.hypot(*(out[:, :2] - balls[:, :2]).T)) < 0.1


def test_search_finds_only_the_unclaimed_ball(rng):
    balls = np.array([(40.0, 40.0, 10.0), (100.0, 45.0, 10.0), (60.0, 110.0, 10.0), (130.0, 120.0, 10.0)])
    img = ball_image((160, 170), balls, background=0.7, ball_level=0.2, blur_px=0.5, noise_sigma=0.01, rng=rng)
    img8 = np.clip(np.round(img * 255), 0, 255).astype(np.uint8)
    found = search_unclaimed(img8, 10.0, balls[[0, 1, 3], :2])
    assert len(found) >= 1
    assert np.hypot(*(found[0, :2] - balls[2, :2])) < 1.5
    # nothing left once all are claimed
    rest = search_unclaimed(img8, 10.0, balls[:, :2])
    assert len(rest) == 0


def test_bad_starts_shape():
    with pytest.raises(ValueError, match="starts of shape"):
        fit_balls(np.zeros((10, 10), np.float32), np.zeros((3, 4)), build_template(PARAMS), r_px=R)


def test_normal_equations_match_numpy(rng):
    """The per-pass sums (look-ups with shared bilinear weights, then the sums) against numpy.

    Pixels partly beyond the table (the look-up tested per pixel) and all inside it (the
    flat look-up by the pixels' offsets, :func:`tracking.chamber_fit._index_pixels`).
    """
    from tracking.chamber_fit import _index_pixels, _normal

    tab, half, step = build_template(PARAMS, step_px=0.125)
    n_tab = tab.shape[0]
    p = np.array([40.37, 51.82, 0.3, 0.9, 0.002, -0.001])  # cx, cy, b, g, bx, by
    for reach, beyond in ((6.0, True), (2.0, False)):
        ang, rad = rng.uniform(0, 2 * np.pi, 300), rng.uniform(0.5 * R, R + reach, 300)
        xs = np.round(p[0] + rad * np.cos(ang))
        ys = np.round(p[1] + rad * np.sin(ang))
        vs = rng.uniform(0, 1, 300)
        wt = rng.uniform(0.2, 1.0, 300)
        x0, y0 = 40.0, 52.0
        off, box = np.empty(300, np.int64), np.empty(4, np.int64)
        _index_pixels(xs, ys, 300, int(round(1.0 / step)), n_tab, off, box)
        assert list(box) == [xs.min(), xs.max(), ys.min(), ys.max()]
        for stride in (1, 2):
            a, b, lk, rb = np.empty((6, 6)), np.empty(6), np.empty((3, 300)), np.full(300, np.nan)
            ss = _normal(p, xs, ys, vs, wt, 300, stride, x0, y0, tab, half, 1.0 / step, a, b, lk, rb,
                         tab.reshape(-1), off, box)
            # naive: bilinear look-up of each pixel's own table position
            t = np.arange(0, 300, stride)
            fx, fy = (xs[t] - p[0] + half) / step, (ys[t] - p[1] + half) / step
            ix, iy = np.floor(fx).astype(int), np.floor(fy).astype(int)
            inside = (fx >= 0) & (fy >= 0) & (ix < n_tab - 1) & (iy < n_tab - 1)
            ixc, iyc = np.clip(ix, 0, n_tab - 2), np.clip(iy, 0, n_tab - 2)
            ax, ay = (fx - ix)[:, None], (fy - iy)[:, None]
            val = ((1 - ax) * (1 - ay) * tab[iyc, ixc] + ax * (1 - ay) * tab[iyc, ixc + 1]
                   + (1 - ax) * ay * tab[iyc + 1, ixc] + ax * ay * tab[iyc + 1, ixc + 1]) * inside[:, None]
            ux, uy = xs[t] - x0, ys[t] - y0
            res = vs[t] - (p[2] + p[4] * ux + p[5] * uy + p[3] * val[:, 0])
            jac = np.column_stack([-p[3] * val[:, 1], -p[3] * val[:, 2], np.ones(len(t)), val[:, 0], ux, uy])
            w = wt[t]
            assert inside.all() != beyond  # the zero outside the table is exercised, and the flat path
            assert ss == pytest.approx(np.sum(w * res**2), rel=1e-9)
            assert np.allclose(rb[t], res, rtol=0, atol=1e-12)
            assert np.allclose(a, jac.T @ (w[:, None] * jac), rtol=1e-9, atol=1e-12)
            assert np.allclose(b, jac.T @ (w * res), rtol=1e-9, atol=1e-12)


def _shadowed_ball(half_deg, direction_deg, r=10.0, size=61):
    """A dark ball on a bright wall with a shadow crescent of ``half_deg`` round ``direction_deg``."""
    yy, xx = np.mgrid[:size, :size].astype(float)
    c = (size - 1) / 2.0
    d = np.hypot(xx - c, yy - c)
    ang = np.degrees(np.arctan2(yy - c, xx - c))
    off = np.abs((ang - direction_deg + 180.0) % 360.0 - 180.0)
    img = np.full((size, size), 0.8, np.float32)
    img[(d > r) & (d < r + 6.0) & (off <= half_deg)] = 0.3
    img[d <= r] = 0.1
    return img, np.array([[c, c]])


def test_shadow_side_widens_to_the_share_of_the_ring_in_shadow():
    from tracking.chamber_fit import shadow_sides

    given = math.radians(30.0)
    # a wide shadow (75 degrees either side of 40 degrees): the side left out is about as wide
    img, xy = _shadowed_ball(75.0, 40.0)
    ux, uy, ch = shadow_sides(img, xy, 10.0, wall=0.8, thr=0.2, half_angle=given)[0]
    assert abs(math.degrees(math.atan2(uy, ux)) - 40.0) < 3.0
    assert 68.0 < math.degrees(math.acos(ch)) < 82.0
    # a narrow one (20 degrees): the clip's half angle stays
    img, xy = _shadowed_ball(20.0, -120.0)
    ux, uy, ch = shadow_sides(img, xy, 10.0, wall=0.8, thr=0.2, half_angle=given)[0]
    assert abs(math.degrees(math.atan2(uy, ux)) + 120.0) < 3.0
    assert ch == pytest.approx(math.cos(given))
    # none: no side
    img, xy = _shadowed_ball(0.0, 0.0)
    img[img == 0.3] = 0.8
    assert shadow_sides(img, xy, 10.0, wall=0.8, thr=0.2, half_angle=given)[0, 2] == 2.0
    with pytest.raises(ValueError, match="half_angle"):
        shadow_sides(img, xy, 10.0, wall=0.8, thr=0.2, half_angle=2.0)



def test_gauss_newton_reuses_the_last_passes_look_ups_when_only_the_weights_change(rng):
    """A weighted refit at the same centre sums the last pass's table look-ups again: the same
    steps, parameters and residuals as looking them up anew, and it says when they are stale."""
    from tracking.chamber_fit import _gn, _gn_work

    tab, half, step = build_template(PARAMS, step_px=0.125)
    img = _render_model((80, 80), [(40.3, 39.6)], [1.0], 0.6, rng, 0.01)
    yy, xx = np.mgrid[:80, :80]
    band = (np.hypot(xx - 40.3, yy - 39.6) > 0.6 * R) & (np.hypot(xx - 40.3, yy - 39.6) < R + 2.5)
    xs, ys = xx[band].astype(float), yy[band].astype(float)
    vs = img[band].astype(float)
    n = len(xs)
    runs = []
    for reuse in (False, True):
        p = np.array([40.9, 39.2, 0.6, 1.0, 0.0, 0.0])
        wt, res, rtmp = np.ones(n), np.empty(n), np.empty(n)
        work = _gn_work(n)
        _, ok, looked_up = _gn(p, xs, ys, vs, wt, n, 1, 40.0, 40.0, tab, half, 8.0, 2, 3.0, 1e-9, res, rtmp, work)
        assert ok and looked_up  # one step from 0.7 px off, checked and taken: the look-ups are at p
        wt = np.exp(-(res / 0.02) ** 2)  # new weights, same p
        it, ok, _ = _gn(p, xs, ys, vs, wt, n, 1, 40.0, 40.0, tab, half, 8.0, 2, 3.0, 1e-9, res, rtmp, work,
                        reuse)
        runs.append((p.copy(), res.copy(), it))
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2] == 2
    # a step taken unchecked leaves the look-ups behind
    p = np.array([40.3, 39.6, 0.6, 1.0, 0.0, 0.0])
    _, _, looked_up = _gn(p, xs, ys, vs, np.ones(n), n, 1, 40.0, 40.0, tab, half, 8.0, 6, 3.0, 10.0, res, rtmp,
                          _gn_work(n))
    assert not looked_up


def test_a_widened_table_fits_the_same_and_a_new_table_is_widened_anew(rng):
    """The float32 table is read through a float64 copy kept for the last table: the same fits as
    the float64 table given directly, and a second table (not the first's copy) gives its own."""
    import tracking.chamber_fit as cf

    centres = [(30.3, 31.6), (62.8, 35.1), (45.2, 66.4)]
    img = _render_model((100, 100), centres, [1.0, 0.9, 1.1], 0.6, rng, 0.01)
    starts = np.array(centres) + rng.uniform(-0.7, 0.7, (3, 2))
    tab, half, step = build_template(PARAMS)
    a = fit_balls(img, starts, (tab, half, step), r_px=R)
    b = fit_balls(img, starts, (tab.astype(np.float64), half, step), r_px=R)
    assert np.array_equal(a, b) and (a[:, COL["status"]] == OK).all()
    assert cf._WIDE_LAST[0]() is tab
    other = build_template(PARAMS * np.r_[1, 1, 1, 1, 1, 1, 1, 0.5, 1, 1, 1, 1])  # half the shading
    c = fit_balls(img, starts, other, r_px=R)
    d = fit_balls(img, starts, (other[0].astype(np.float64), other[1], other[2]), r_px=R)
    assert np.array_equal(c, d) and not np.array_equal(a, c)
    assert cf._WIDE_LAST[0]() is other[0]
