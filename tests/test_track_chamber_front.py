"""Chamber mode, front-lit balls found by their highlight (tracking.chamber_front), and the
linker's bridge for a ball passing behind another (tracking.link.Linker's pass_px)."""

import math

import numpy as np
import pytest

from tracking.chamber_front import (combine_centres, edge_circles, highlight_balls, highlight_offset,
                                    highlight_peaks, offsets_from, ring_level)
from tracking.link import Linker

R = 12.0
HL = np.array([-0.8, -1.1])  # highlight from the centre [px]
WALL, BALL, SHADOW = 0.5, 0.1, 0.08


def _render(shape, balls, shadows=(), spots=(), rims=True, ss=4, noise=0.003, seed=0, hl=None, wall=WALL,
            hl_level=None, spot_level=0.95):
    """Supersampled frame: wall, shadows (dark discs), balls in the order given (later in front),
    each ball with a bright rim just inside its edge and a highlight (at ``HL`` from its centre,
    or at ``hl`` (n, 2) per ball; 0.9 bright, or ``hl_level`` (n,) per ball); extra ``spots``
    (``spot_level`` bright) on the wall.  Returns float32 in 0..1."""
    h, w = shape
    g = (np.arange(ss) + 0.5) / ss - 0.5
    yy, xx = np.mgrid[0:h, 0:w]
    X = (xx[..., None, None] + g[None, None, None, :]).reshape(h, w, -1)
    Y = (yy[..., None, None] + g[None, None, :, None]).reshape(h, w, -1)
    img = np.full(X.shape, wall)
    for sx, sy in shadows:
        img[(X - sx) ** 2 + (Y - sy) ** 2 < R * R] = SHADOW
    offs = np.broadcast_to(HL, np.shape(balls)) if hl is None else np.asarray(hl, float)
    levels = np.full(len(offs), 0.9) if hl_level is None else np.asarray(hl_level, float)
    for (cx, cy), off, lev in zip(balls, offs, levels):
        d = np.hypot(X - cx, Y - cy)
        img = np.where(d < R, BALL + 0.05 * np.sqrt(np.clip(1 - (d / R) ** 2, 0, 1)), img)
        if rims:
            img = np.where((d < R) & (d > R - 1.0), 0.35, img)  # grazing reflection at the limb
        img = np.where(np.hypot(X - cx - off[0], Y - cy - off[1]) < 1.8, lev, img)
    for sx, sy in spots:
        img = np.where(np.hypot(X - sx, Y - sy) < 1.8, spot_level, img)
    img = img.mean(axis=2) + np.random.default_rng(seed).normal(0, noise, (h, w))
    return np.clip(img, 0, 1).astype(np.float32)


def _u8(img):
    return np.round(img * 255).astype(np.uint8)


LEVELS = {"peak_level": 40.0, "ring_max": 0.2, "hl_off": HL, "fit_off": np.zeros(2), "w_hl": 0.0}


def test_highlight_peaks_at_the_highlights_not_on_the_limbs():
    balls = np.array([[40.3, 40.6], [100.7, 45.2], [70.1, 100.4]])
    img = _render((150, 150), balls)
    pk = highlight_peaks(_u8(img), R, min_level=40.0)
    want = balls + HL
    d = np.hypot(pk[:, None, 0] - want[None, :, 0], pk[:, None, 1] - want[None, :, 1])
    assert (d.min(axis=0) < 1.5).all()  # every highlight
    # the bright limbs are too faint and too long for the top-hat at this level
    assert (d.min(axis=1) < 2.5).all()


def test_highlight_peaks_are_the_plain_scan_s(rng):
    """The thresholded candidates' peaks against every pixel tested in turn (:func:`_peak_kernel`),
    with and without a mask, levels between grey levels and plateaus of equal samples."""
    import cv2

    from tracking.chamber_front import _MAX_PEAKS, _peak_kernel, _tophat

    img = (rng.uniform(0, 1, (90, 110)) ** 6 * 255).astype(np.uint8)
    img = cv2.GaussianBlur(img, (3, 3), 0.8)
    img[20:23, 30:33] = 200  # a plateau: every sample of it ties
    mask = np.zeros(img.shape, np.uint8)
    mask[10:80, 5:100] = 1
    for level, m in ((3.0, None), (3.5, mask), (12.2, mask), (300.0, None)):
        got = highlight_peaks(img, 9.0, min_level=level, mask=m)
        sm, k = _tophat(img, 9.0, 0.45)
        out = np.empty((_MAX_PEAKS, 2))
        n = _peak_kernel(sm, max(1.0, level), k // 2, np.ones((1, 1), np.uint8) if m is None else m, m is not None,
                         out)
        assert np.array_equal(got, out[:n]), level
        assert (n > 5) == (level < 100)  # the levels leave peaks to compare (but the last)


def test_highlight_balls_in_a_heap_skip_claims_shadows_and_wall_spots():
    # a heap: b1 in front of b0 (centres 1.1 radii apart), b2 touching b1; b3 alone, claimed
    balls = np.array([[60.2, 60.7], [73.3, 63.4], [87.0, 78.1], [30.4, 120.3]])
    shadows = [(110.0, 40.0), (118.0, 110.0)]  # dark discs with nothing in the middle
    spots = [(40.0, 30.0)]  # a bright speck on the wall
    img = _render((150, 150), balls[[0, 1, 2, 3]], shadows=shadows, spots=spots)
    got = highlight_balls(img, _u8(img), balls[3:4], R, HL, LEVELS, scale=1.0, min_signature=0.3)
    want = balls[:3]
    assert len(got) == 3
    d = np.hypot(got[:, None, 0] - want[None, :, 0], got[:, None, 1] - want[None, :, 1])
    assert d.min(axis=1).max() < 0.35  # each at one of the heap's balls (none at the claim, shadow or speck)
    assert sorted(d.argmin(axis=1).tolist()) == [0, 1, 2]


def test_highlight_balls_take_a_lighter_ball_on_the_wall_but_no_lighter_patch():
    """A ball lighter than the clip's first balls (the wall mirrored in it) is still darker than the
    wall round it; a grey patch as light as that ball, on a patch of its own grey, is no ball."""
    lit = np.array([50.3, 49.2])
    img = _render((150, 150), [lit, (110.0, 110.0)], rims=False)
    yy, xx = np.mgrid[0:150, 0:150]
    d = np.hypot(xx - lit[0], yy - lit[1])
    img = np.where((d < R - 1.0) & (img < 0.8), img + 0.15, img).astype(np.float32)  # ring ~0.29 > ring_max
    # a blade-like grey patch with a bright speck on it, as grey as the lighter ball all round
    grey = (np.abs(xx - 110.0) < 30) & (np.abs(yy - 40.0) < 25)
    img = np.where(grey, 0.3 + 0.05 * np.sqrt(np.clip(1 - (np.hypot(xx - 110, yy - 40) / R) ** 2, 0, 1)), img)
    img = np.where(np.hypot(xx - 110.0 - HL[0], yy - 40.0 - HL[1]) < 1.8, 0.9, img).astype(np.float32)
    got = highlight_balls(img, _u8(img), np.array([[110.0, 110.0]]), R, HL, LEVELS, scale=1.0, min_signature=0.3)
    assert len(got) == 1
    assert np.hypot(*(got[0] - lit)) < 0.5
    # both highlights pass the signature test: a rule blind to the level round them takes both
    blind = dict(LEVELS, ring_max=1.0)
    assert len(highlight_balls(img, _u8(img), np.array([[110.0, 110.0]]), R, HL, blind, scale=1.0,
                               min_signature=0.3)) == 2


def test_ring_level_quantile_sees_the_wall_on_one_side():
    # a spot on a ball's limb: its ring is half ball, half wall; the ball's own highlight is dark all round
    img = _render((100, 100), [(50.0, 50.0)], rims=False)
    ball = ring_level(img, [(50.0, 50.0)], R, q=0.9)[0]
    limb = ring_level(img, [(50.0 + R, 50.0)], R, q=0.9)[0]
    assert ball < BALL + 0.1 < limb
    with pytest.raises(ValueError, match="q="):
        ring_level(img, [(50.0, 50.0)], R, q=1.5)


@pytest.mark.parametrize("centre", [(50.3, 49.6), (47.8, 52.45)])
def test_edge_circles_recover_the_outline_and_leave_the_shadow_side_out(centre):
    cx, cy = centre
    # the shadow touches the ball on its lower right: its edge is a step too, further out
    img = _render((100, 100), [centre], shadows=[(cx + 4.0, cy + 4.0)], rims=False)
    start = np.array([[cx + 0.6, cy - 0.5]])
    arc = (1.0, 1.0, math.radians(85))  # the shadow shows beyond the ball within 76 degrees of (1, 1)
    circ, n_used = edge_circles(img, start, R + 0.4, min_step=0.2, shadow_arc=arc)
    assert n_used[0] >= 24
    assert np.hypot(circ[0, 0] - cx, circ[0, 1] - cy) < 0.15  # half the rays: the pixel grid's errors add up
    assert abs(circ[0, 2] - R) < 0.15
    # without leaving the shadow's side out, its step pulls the circle towards it
    circ2, _ = edge_circles(img, start, R + 0.4, min_step=0.2)
    assert np.hypot(circ2[0, 0] - cx, circ2[0, 1] - cy) > np.hypot(circ[0, 0] - cx, circ[0, 1] - cy)


def test_offsets_and_weights_from_pooled_samples():
    rng = np.random.default_rng(3)
    n = 4000
    off_h, off_f = np.array([-0.2, -0.1]), np.array([0.1, 0.15])
    s_h, s_f_iso, s_f_all = 0.15, 0.1, 0.3
    d_hl = off_h + rng.normal(0, s_h, (n, 2))
    d_fit = off_f + rng.normal(0, s_f_iso, (n, 2))
    # over all balls (in heaps too) the fit scatters more; the highlight as much as before
    d_all = (off_h - off_f) + rng.normal(0, math.hypot(s_h, s_f_all), (n, 2))
    out = offsets_from(dict(LEVELS), d_hl, d_fit, d_all)
    assert np.allclose(out["hl_off"], off_h, atol=0.02)
    assert np.allclose(out["fit_off"], off_f, atol=0.02)
    want = s_f_all**2 / (s_f_all**2 + s_h**2)
    assert abs(out["w_hl"] - want) < 0.05
    assert out["n_outline"] == n
    # in a heap the highlight sits 0.12 px further along x than on the isolated balls: the
    # offset follows all balls (through their fits); the weight stays as it was
    shift = np.array([0.12, 0.0])
    out2 = offsets_from(dict(LEVELS), d_hl, d_fit, d_all + shift)
    assert np.allclose(out2["hl_off"], off_h + shift, atol=0.02)
    assert np.allclose(out2["fit_off"], off_f, atol=0.02)
    assert abs(out2["w_hl"] - want) < 0.05
    # too few samples: unchanged
    assert offsets_from(LEVELS, d_hl[:3], d_fit[:3], d_all[:3]) is LEVELS


def test_combine_centres_weights_fit_and_highlight():
    balls = np.array([[40.0, 40.0], [100.0, 60.0]])
    img = _render((150, 150), balls, rims=False)
    lev = dict(LEVELS, fit_off=np.array([0.3, -0.2]), w_hl=0.25)
    fits = balls + np.array([[0.3 + 0.8, -0.2], [0.3, -0.2 + 0.8]])  # fits off by 0.8 px (after fit_off)
    out = combine_centres(img, fits, np.array([True, False]), R, lev, scale=1.0)
    # fitted: 3/4 fit (less its offset) and 1/4 highlight (less its offset, at the centre)
    assert np.allclose(out[0], balls[0] + 0.75 * np.array([0.8, 0.0]), atol=0.08)
    # not fitted: the highlight's centre alone
    from tracking.chamber_highlight import highlight_centroid

    assert np.allclose(out[1], highlight_centroid(img, fits[1:], R)[0] - HL, atol=1e-9)
    assert np.allclose(out[1], balls[1], atol=0.3)


def _field_samples(rng, n, grad, a=np.array([-0.3, -0.2]), noise=0.25, centre=400.0):
    """Pooled samples of :func:`outline_samples`' form whose highlight offset is ``a + grad (x - centre)``."""
    pos = rng.uniform(centre - 300, centre + 300, (n, 2))
    off = a + (pos - centre) @ np.asarray(grad).T
    d_all = np.column_stack([off + rng.normal(0, noise, (n, 2)), pos])
    d_hl = a + rng.normal(0, 0.1, (n // 4, 2))
    return d_hl, np.zeros((n // 4, 2)), d_all


def test_highlight_offset_follows_the_light_across_the_field():
    """A light at a finite distance: the highlight's offset turns with the ball's place."""
    rng = np.random.default_rng(5)
    grad = np.array([[-5e-4, 0.0], [0.0, -6e-4]])  # 0.15-0.18 px over 300 px
    d_hl, d_fit, d_all = _field_samples(rng, 1500, grad)
    out = offsets_from(dict(LEVELS), d_hl, d_fit, d_all)
    assert np.allclose(out["hl_grad"], grad, atol=1e-4)
    for place in ([120.0, 130.0], [400.0, 400.0], [680.0, 650.0]):
        want = np.array([-0.3, -0.2]) + (np.array(place) - 400.0) @ grad.T
        assert np.allclose(highlight_offset(out, np.array([place]))[0], want, atol=0.03), place
    # the offset and weight of the fitted balls' average are those of the plain samples
    plain = offsets_from(dict(LEVELS), d_hl, d_fit, d_all[:, :2])
    for key in ("hl_off", "fit_off", "w_hl"):
        assert np.array_equal(out[key], plain[key]), key
    # no gradient in the samples: none fitted (each term under three standard errors)
    flat = offsets_from(dict(LEVELS), *_field_samples(np.random.default_rng(6), 1500, np.zeros((2, 2))))
    assert np.array_equal(flat["hl_grad"], np.zeros((2, 2)))
    assert np.allclose(flat["hl_at"], [-0.3, -0.2], atol=0.03)
    # samples without their places (two columns), or too few: one offset, as before
    for lev in (plain, offsets_from(dict(LEVELS), d_hl, d_fit, d_all[:30])):
        assert np.array_equal(lev["hl_grad"], np.zeros((2, 2)))
        assert np.allclose(highlight_offset(lev, np.array([[0.0, 0.0], [700.0, 700.0]])), lev["hl_off"])


def test_least_absolute_deviations_against_a_linear_program(rng):
    from scipy.optimize import linprog

    from tracking.chamber_front import _lad

    n = 60
    cols = np.column_stack([np.ones(n), rng.uniform(-50, 50, (n, 2))])
    y = cols @ np.array([0.2, 0.01, -0.02]) + rng.standard_t(2, n) * 0.3
    got = _lad(cols, y)
    # min sum(u + v) with cols @ b + u - v = y, u, v >= 0
    k = cols.shape[1]
    res = linprog(np.r_[np.zeros(k), np.ones(2 * n)], A_eq=np.column_stack([cols, np.eye(n), -np.eye(n)]), b_eq=y,
                  bounds=[(None, None)] * k + [(0, None)] * (2 * n))
    best = np.abs(y - cols @ res.x[:k]).sum()
    assert np.abs(y - cols @ got).sum() <= best * (1 + 1e-3)


def test_combine_centres_take_the_highlight_offset_where_the_ball_is():
    """Balls shown by their highlight alone, far from the samples' middle: the offset there, not the
    middle's (one offset for the field puts them 0.3 px off)."""
    grad = np.array([[-2e-3, 0.0], [0.0, -2e-3]])
    ref = np.array([75.0, 75.0])
    balls = np.array([[25.3, 24.6], [125.2, 124.7], [30.4, 121.1]])
    offs = HL + (balls - ref) @ grad.T  # 0.1 px each way from HL
    img = _render((150, 150), balls, hl=offs * 3.0, rims=False)  # three times: 0.3 px each way
    lev = dict(LEVELS, hl_grad=3.0 * grad, hl_ref=ref, hl_at=HL * 3.0, hl_off=HL * 3.0)
    start = balls + np.array([0.4, -0.3])
    out = combine_centres(img, start, np.zeros(3, bool), R, lev, scale=1.0)
    from tracking.chamber_highlight import highlight_centroid

    hc = highlight_centroid(img, start, R)
    assert np.allclose(out, hc - (HL * 3.0 + (hc - ref) @ (3.0 * grad).T), atol=1e-12)
    # the spot's centroid on the pixel grid is good to about 0.15 px
    assert np.hypot(*(out - balls).T).max() < 0.2
    flat = combine_centres(img, start, np.zeros(3, bool), R, dict(LEVELS, hl_off=HL * 3.0), scale=1.0)
    assert np.hypot(*(flat - balls).T).min() > 0.3
    # fitted balls average with the one offset, as before
    both = combine_centres(img, start, np.ones(3, bool), R, dict(lev, w_hl=0.5), scale=1.0)
    assert np.allclose(both, 0.5 * (hc - HL * 3.0) + 0.5 * start, atol=1e-12)


def _linker_run(speed, hidden, pass_px):
    lk = Linker(gate_px=3.0, gate_speed=0.5, max_gap=6, pass_px=pass_px, max_gap_long=30, gate_new_px=6.0)
    for f in range(60):
        det = [(10.0 + speed * f, 50.0, 5.0), (300.0, 10.0 + 0.5 * f, 5.0)]
        if hidden[0] <= f < hidden[1]:
            det = det[1:]
        lk.step(f, np.array(det))
    return [t for t in lk.tracks() if abs(t.y[0] - 50.0) < 1]


def test_linker_bridges_a_ball_passing_behind_another():
    # 1 px/frame, hidden 15 frames (> max_gap): travels 15 px, within pass_px = 2 diameters of 12 px balls
    assert len(_linker_run(1.0, (20, 35), pass_px=24.0)) == 1
    assert len(_linker_run(1.0, (20, 35), pass_px=None)) == 2
    # 4 px/frame hidden as long: 60 px, further than pass_px: a new track
    assert len(_linker_run(4.0, (20, 35), pass_px=24.0)) == 2
    # a track seen once has no speed: it gets max_gap alone
    lk = Linker(gate_px=3.0, max_gap=6, pass_px=24.0)
    lk.step(0, np.array([[10.0, 10.0, 5.0]]))
    for f in range(1, 9):
        lk.step(f, np.zeros((0, 3)))
    assert not lk.active and len(lk.finished) == 1
    with pytest.raises(ValueError, match="pass_px"):
        Linker(gate_px=3.0, pass_px=-1.0)


def test_linker_motion_state_matches_the_tracks(rng):
    lk = Linker(gate_px=4.0, gate_speed=1.0, max_gap=2, pass_px=10.0)
    pos = rng.uniform(0, 400, (30, 2))
    vel = rng.normal(0, 1.5, (30, 2))
    for f in range(40):
        pos += vel
        seen = rng.random(30) > 0.2
        det = np.column_stack([pos[seen], np.full(seen.sum(), 5.0)])
        if f % 7 == 3:  # spurious detections start tracks of their own
            det = np.vstack([det, [rng.uniform(0, 400), rng.uniform(0, 400), 5.0]])
        lk.step(f, det)
        if lk.active:
            pred, speed, gaps, young = lk.motion(f + 1)
            want = np.array([t.predict(f + 1, lk.accel) for t in lk.active])
            assert np.allclose(pred, want)
            assert np.array_equal(gaps, [f + 1 - t.frames[-1] for t in lk.active])
            assert np.array_equal(young, [len(t.frames) < 2 for t in lk.active])


def test_front_centres_take_no_gap_of_wall_between_dark_discs_for_a_highlight():
    """Four dark discs round a small gap of lit wall (a bright spot on a dark ring, as bright as the
    wall): no band fit passes there, and it is no ball; a ball whose band fit fails is kept."""
    from tracking.chamber_front import front_centres

    g = 0.82 * R
    balls = [(40.0 - g, 40.0 - g), (40.0 + g, 40.0 + g), (110.3, 60.2)]
    shadows = [(40.0 + g, 40.0 - g), (40.0 - g, 40.0 + g)]
    img = _render((120, 150), balls, shadows=shadows, rims=False)
    gap = np.array([40.0, 40.0]) - HL
    levels = dict(LEVELS, ring_med=BALL + 0.04, spot_min=WALL + 0.05 * (0.9 - WALL),
                  inner_max=BALL + 0.04 + 0.25 * (WALL - BALL - 0.04))
    claims = np.array(balls[:2])

    def fail(starts, others):  # no band fit passes anywhere
        from tracking.chamber_fit import N_FAST

        return np.full((len(starts), N_FAST), np.nan)

    def no(rows):
        return np.zeros(len(rows), bool)

    # the gap passes the highlight tests on its own ...
    blind = {k: v for k, v in levels.items() if k not in ("spot_min", "inner_max")}
    xy0, _, _ = front_centres(img, _u8(img), claims, R, HL, blind, scale=1.0, min_signature=0.2, mask=None,
                              fit=fail, good=no, cold=np.array([WALL, 1.0, 0.0, 0.0]))
    assert np.hypot(xy0[:, 0] - gap[0], xy0[:, 1] - gap[1]).min() < 3.0
    # ... but is turned down by its brightness and the lit wall round it; the lone ball is kept
    xy, lev, rms = front_centres(img, _u8(img), claims, R, HL, levels, scale=1.0, min_signature=0.2, mask=None,
                                 fit=fail, good=no, cold=np.array([WALL, 1.0, 0.0, 0.0]))
    assert len(xy) == 1 and len(lev) == 1 and np.isnan(rms).all()
    assert np.hypot(*(xy[0] - balls[2])) < 0.5


def test_ring_statistics_of_uint8_frames_by_grey_level_counts_match_the_sorted_ones():
    """uint8 frames take the ring's median / quantile from grey-level counts: the same values as
    the float path (the samples sorted), for the signature, the centroid and the ring level."""
    from tracking.chamber_front import ring_level
    from tracking.chamber_highlight import highlight_centroid, highlight_signature

    rng = np.random.default_rng(11)
    for top in (3, 40, 256):  # many ties, some, few
        img = rng.integers(0, top, (90, 110)).astype(np.uint8)
        xy = np.column_stack([rng.uniform(-5, 115, 60), rng.uniform(-5, 95, 60)])  # some off the frame
        f32 = img.astype(np.float32)
        s = 1.0 / 255.0
        for r in (4.0, 9.5):
            a, b = highlight_signature(img, xy, r, scale=s), highlight_signature(f32, xy, r, scale=s)
            assert np.array_equal(a, b, equal_nan=True) and np.isfinite(a).sum() > 30
            a, b = highlight_centroid(img, xy, r, scale=s), highlight_centroid(f32, xy, r, scale=s)
            assert np.array_equal(a, b, equal_nan=True)
            for q in (0.0, 0.5, 0.9, 1.0):
                a, b = ring_level(img, xy, r, scale=s, q=q), ring_level(f32, xy, r, scale=s, q=q)
                assert np.array_equal(a, b, equal_nan=True)


def test_tracker_remembers_each_centres_highlight_centroid_within_a_frame(monkeypatch):
    """The tracker's centroids equal highlight_centroid's, each centre computed once per frame."""
    import tracking.chamber_highlight as chl
    from tracking.chamber import ChamberTracker

    rng = np.random.default_rng(2)
    frame = rng.integers(0, 256, (80, 90)).astype(np.uint8)
    tr = ChamberTracker(bit_depth=8)
    tr.r, tr._hc_memo = 6.0, None  # as step() empties it for a new frame
    xy = np.column_stack([rng.uniform(5, 85, 12), rng.uniform(5, 75, 12)])
    want = chl.highlight_centroid(frame, xy, 6.0, scale=tr.scale)
    asked = []
    real = chl.highlight_centroid
    monkeypatch.setattr(chl, "highlight_centroid", lambda f, c, r, **k: asked.append(len(c)) or real(f, c, r, **k))
    a = tr._centroids(frame, xy[:8])
    b = tr._centroids(frame, xy)  # 8 remembered, 4 new
    assert np.array_equal(a, want[:8], equal_nan=True) and np.array_equal(b, want, equal_nan=True)
    assert asked == [8, 4]


def _disc_samples(img, cx, cy, r_in, r_out):
    """Brute force: the samples with r_in^2 <= d^2 < r_out^2 of (cx, cy), row by row."""
    yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
    d2 = (xx - cx) ** 2 + (yy - cy) ** 2
    return img[(d2 >= r_in**2) & (d2 < r_out**2)]


def test_ring_kernels_take_exactly_the_ring_samples():
    """ring_level, highlight_signature and shadow_sides (each scans only the rows' runs of its ring)
    against every pixel tested, at fractional centres, near the frame's edges too."""
    from tracking.chamber_fit import shadow_sides
    from tracking.chamber_highlight import highlight_signature

    rng = np.random.default_rng(11)
    img8 = rng.integers(0, 256, (70, 90)).astype(np.uint8)
    img16 = img8.astype(np.uint16) * 7
    r = 10.3
    xy = np.column_stack([rng.uniform(-3, 93, 60), rng.uniform(-3, 73, 60)])
    xy[:4] = [(0.5, 0.5), (89.2, 35.0), (45.0, 69.7), (44.0, 35.0)]  # corners, edges, exact centre
    for img, scale in ((img8, 1 / 255), (img16, 1 / 4095)):
        got = ring_level(img, xy, r, scale=scale, inner_frac=0.45, ring_frac=0.75, q=0.9)
        sig = highlight_signature(img, xy, r, scale=scale)
        for k, (cx, cy) in enumerate(xy):
            ring = _disc_samples(img, cx, cy, 0.45 * r, 0.75 * r) * scale
            mid = _disc_samples(img, cx, cy, 0.0, 0.45 * r) * scale
            if len(ring) == 0:
                assert np.isnan(got[k])
                continue
            assert got[k] == pytest.approx(np.quantile(ring, 0.9), abs=1e-12)
            if len(mid):
                assert sig[k] == pytest.approx(mid.max() - np.median(ring), abs=1e-12)
    # shadow side: the mean direction of the dark ring pixels r + 1 .. r + 3.5 out
    img = np.full((70, 90), 0.8, np.float32)
    yy, xx = np.mgrid[:70, :90]
    for cx, cy in ((40.3, 30.6), (3.2, 66.1)):
        img[:] = 0.8
        img[(xx - cx) + 0.3 * (yy - cy) > 4] = 0.3  # a dark side
        ux, uy, _ = shadow_sides(img, [(cx, cy)], r, wall=0.8, thr=0.2, half_angle=0.7)[0]
        d2 = (xx - cx) ** 2 + (yy - cy) ** 2
        sel = (d2 >= (r + 1) ** 2) & (d2 <= (r + 3.5) ** 2) & (img < 0.5)
        d = np.sqrt(d2[sel])
        v = np.array([((xx[sel] - cx) / d).sum(), ((yy[sel] - cy) / d).sum()])
        assert (ux, uy) == pytest.approx(tuple(v / np.hypot(*v)), abs=1e-9)


def test_spot_level_is_the_brightest_sample_of_the_square():
    from tracking.chamber_front import spot_level

    rng = np.random.default_rng(12)
    img = rng.integers(0, 256, (50, 60)).astype(np.uint8)
    xy = np.column_stack([rng.uniform(-3, 63, 300), rng.uniform(-3, 53, 300)])
    xy[:5] = [(2.5, 2.5), (3.5, 10.5), (np.nan, 3.0), (57.5, 47.5), (1.5, 5.0)]  # halves round to even
    got = spot_level(img, xy, scale=0.5, reach_px=2)
    for k, (x, y) in enumerate(xy):
        if not np.isfinite(x):
            assert np.isnan(got[k])
            continue
        xi, yi = int(round(x)), int(round(y))
        if 2 <= xi < 58 and 2 <= yi < 48:
            assert got[k] == 0.5 * img[yi - 2:yi + 3, xi - 2:xi + 3].max()
        else:
            assert np.isnan(got[k])


def test_signature_and_centroid_from_one_scan_are_the_separate_ones():
    from tracking.chamber_highlight import highlight_centroid, highlight_signature, highlight_signature_centroid

    rng = np.random.default_rng(13)
    img8 = rng.integers(0, 256, (60, 80)).astype(np.uint8)
    xy = np.column_stack([rng.uniform(-2, 82, 80), rng.uniform(-2, 62, 80)])
    xy[:3] = [(-20.0, 5.0), (100.0, 30.0), (40.0, -15.0)]  # discs wholly outside the frame
    for img in (img8, img8.astype(np.uint16) * 5, img8.astype(np.float32) / 3):
        z, hc = highlight_signature_centroid(img, xy, 9.7, scale=0.01)
        assert np.array_equal(z, highlight_signature(img, xy, 9.7, scale=0.01), equal_nan=True)
        assert np.array_equal(hc, highlight_centroid(img, xy, 9.7, scale=0.01), equal_nan=True)
        assert np.isfinite(z).sum() > 40 and np.isnan(z).sum() > 0  # inside and outside the frame


def test_signature_and_ring_from_one_scan_are_the_separate_ones():
    from tracking.chamber_front import signature_and_ring
    from tracking.chamber_highlight import highlight_signature

    rng = np.random.default_rng(14)
    img8 = rng.integers(0, 256, (60, 80)).astype(np.uint8)
    xy = np.column_stack([rng.uniform(-2, 82, 80), rng.uniform(-2, 62, 80)])
    xy[:2] = [(-20.0, 5.0), (40.0, -5.0)]  # wholly outside; the middle outside, part of the ring in
    for img in (img8, img8.astype(np.uint16) * 5, img8.astype(np.float32) / 3):
        for q in (0.5, 0.9):
            z, ring = signature_and_ring(img, xy, 9.7, scale=0.01, q=q)
            assert np.array_equal(z, highlight_signature(img, xy, 9.7, scale=0.01), equal_nan=True)
            assert np.array_equal(ring, ring_level(img, xy, 9.7, scale=0.01, q=q), equal_nan=True)
    assert np.isnan(z[0]) and np.isnan(z[1]) and np.isfinite(ring[1])


def test_ring_tolerance_of_grey_levels_is_not_zero_where_the_balls_rings_tie():
    """8-bit balls alike: their rings' quantiles are one grey level, their median absolute
    deviation 0; the largest ring allowed is still above it by the rounding of a level, so a ball
    one level lighter (the noise of another frame) is found by its highlight."""
    from tracking.chamber_front import learn_levels

    balls = np.array([[30.0 + 45.0 * (k % 4), 30.0 + 45.0 * (k // 4)] for k in range(12)])
    img = _u8(_render((170, 200), balls, rims=False, noise=0.0))
    levels = learn_levels(img, img, balls, R, HL, scale=1.0 / 255, wall=WALL)
    assert levels["ring_max"] > levels["ring_med"]
    assert levels["ring_max"] - levels["ring_med"] < 4.0 / 255  # a few levels, not the wall's share
    # another frame: one ball a grey level lighter all over (not its highlight), the rest as before
    lit = img.copy()
    d = np.hypot(*(np.mgrid[0:170, 0:200][::-1] - balls[5][:, None, None]))
    lit[(d < R) & (img < 200)] += 1
    ring = ring_level(lit, balls[5:6], R, scale=1.0 / 255, q=0.9)[0]
    assert ring > levels["ring_med"]
    got = highlight_balls(lit, lit, np.delete(balls, 5, axis=0), R, HL, levels, scale=1.0 / 255,
                          min_signature=0.3)
    assert len(got) == 1 and np.hypot(*(got[0] - balls[5])) < 0.5


def test_unlit_fits_keep_a_shadowed_ball_a_track_predicts_and_no_other_ball():
    """Band fits that passed and failed only the highlight test (its centroid more than the tracker's
    1 px from its place): a ball in shadow, its dim highlight's centroid 1.8 px off, is kept; one
    hidden behind a nearer ball (the centroid is that ball's highlight's), a dark shadow disc
    with no highlight, and a shadowed ball another detection already shows are not."""
    from tracking.chamber_front import unlit_fits
    from tracking.chamber_highlight import highlight_centroid

    dim = HL + np.array([1.8, 0.0])  # a dim highlight, its centroid pulled by the shadow's edge
    behind, front = (40.0, 40.0), (40.0 + 0.7 * R, 40.0 + 0.2 * R)
    balls = [(120.0, 40.0), (40.0, 110.0), behind, front]
    img = _render((150, 170), balls, shadows=[(125.0, 110.0)], hl=[dim, dim, HL, HL])
    fits = np.array([balls[0], balls[1], behind, (125.0, 110.0)])
    hc = highlight_centroid(img, fits, R, scale=1.0)
    off = np.hypot(*(hc - fits - HL).T)
    # the highlight test refuses the shadowed balls' fits (more than 1 px off) ...
    assert (off[:2] > 1.0).all() and (off[:2] < 0.2 * R).all()
    found = np.array([front, (40.5, 110.2)])  # the ball in front and the second shadowed ball are shown
    keep = unlit_fits(found, fits, hc, R, HL)
    # ... the first is kept: no other shows it; the others are another's highlight, none, or shown
    assert keep.tolist() == [True, False, False, False]
    # without the other detections the second shadowed ball is kept too
    assert unlit_fits(np.zeros((0, 2)), fits, hc, R, HL).tolist() == [True, True, False, False]


def test_brightest_reads_the_runs_of_the_plain_scan(rng):
    """The disc scan behind the signature and centroid kernels (each row's runs of the disc and of
    its middle found from their ends) against the plain scan testing every pixel in turn: the same
    brightest sample and pixel, the same ring samples in the same order, the same grey-level counts."""
    from numba import njit

    from tracking.chamber_highlight import _brightest

    @njit
    def scan(img, scale, cx, cy, ri2, ro, ring, hist):
        return _brightest(img, scale, cx, cy, ri2, ro, ring, hist)

    def plain(img, scale, cx, cy, ri2, ro):
        h, w = img.shape
        ro2 = ro * ro
        best, bx, by, ring = -np.inf, 0, 0, []
        for y in range(max(0, math.ceil(cy - ro)), min(h - 1, math.floor(cy + ro)) + 1):
            dy = y - cy
            half = math.sqrt(max(ro2 - dy * dy, 0.0))
            for x in range(max(0, math.ceil(cx - half) - 1), min(w - 1, math.floor(cx + half) + 1) + 1):
                dx = x - cx
                d2 = dx * dx + dy * dy
                if d2 >= ro2:
                    continue
                v = img[y, x] * scale
                if d2 < ri2:
                    if v > best:
                        best, bx, by = v, x, y
                else:
                    ring.append(v)
        return best, bx, by, ring

    n_ring = 0
    for t in range(400):
        h, w = (int(v) for v in rng.integers(1, 30, 2))
        img = rng.integers(0, 4 if t % 4 == 0 else 256, (h, w)).astype(np.uint8)  # ties too
        img16 = img.astype(np.uint16) * 3
        ro = float(rng.choice([0.5, 1.0, math.sqrt(2.0), 2.0, 3.3, 5.0, 7.5, math.sqrt(41.0)]))
        ri = ro * float(rng.choice([0.0, 0.3, 0.45, 0.6, 1.0, 1.2]))
        for cx, cy in [(rng.uniform(-4, w + 4), rng.uniform(-4, h + 4)),
                       (float(rng.integers(-2, w + 2)), float(rng.integers(-2, h + 2))),  # distances exactly ro
                       (rng.integers(0, w) + 0.5, rng.integers(0, h) + 0.5)]:
            for im, scale in ((img, 1 / 255), (img16, 1 / 765)):
                ring = np.empty(int(4 * (ro + 2) ** 2) + 16)
                hist = np.zeros(256 if im.dtype == np.uint8 else 0, np.int64)
                best, bx, by, n = scan(im, scale, cx, cy, ri * ri, ro, ring, hist)
                want = plain(im, scale, cx, cy, ri * ri, ro)
                assert (best, bx, by) == want[:3] and n == len(want[3])
                if im.dtype == np.uint8:
                    got = np.repeat(np.arange(256), hist) * scale
                    assert np.array_equal(got, np.sort(np.round(np.array(want[3]) / scale).astype(int)) * scale)
                else:
                    assert np.array_equal(ring[:n], np.array(want[3]))
                n_ring += n
    assert n_ring > 10000


def test_peak_values_are_the_highlight_peaks_and_their_top_hat(rng):
    """The peaks down to a low level, those at least a higher level (rounded up) kept, are the
    peaks at that level in the same order; each value is the smoothed top-hat at its pixel."""
    import cv2

    from tracking.chamber_front import _tophat, peak_values

    img = cv2.GaussianBlur((rng.uniform(0, 1, (90, 110)) ** 6 * 255).astype(np.uint8), (3, 3), 0.8)
    pk, val = peak_values(img, 9.0, min_level=3.0)
    sm, _ = _tophat(img, 9.0, 0.45)
    assert np.array_equal(val, sm[pk[:, 1].astype(int), pk[:, 0].astype(int)])
    for level in (3.0, 7.5, 12.0, 30.2):
        hi = highlight_peaks(img, 9.0, min_level=level)
        assert len(hi) > 0
        assert np.array_equal(hi, pk[val >= math.ceil(level)]), level


def _dim_scene():
    """In a shadow (dark wall): a lit ball A (claimed), a ball B in shadow whose highlight is dim,
    and a dim spot on A's limb (a neighbour's highlight mirrored in it), one radius from A."""
    a, b = np.array([40.2, 40.6]), np.array([95.3, 47.8])
    limb = a + np.array([0.95 * R, 0.0])
    img = _render((100, 140), [a, b], spots=[limb], rims=False, wall=SHADOW, hl_level=[0.9, 0.25],
                  spot_level=0.25)
    levels = dict(LEVELS, ring_med=BALL + 0.04, spot_min=WALL + 0.05 * (0.9 - WALL),
                  inner_max=BALL + 0.04 + 0.25 * (WALL - BALL - 0.04), dim_level=8.0,
                  dim_spot=BALL + 0.04 + 0.12 * (0.9 - BALL - 0.04), dim_at=HL.copy(), dim_grad=np.zeros((2, 2)),
                  dim_ref=np.zeros(2))
    return img, a, b, levels


def test_dim_balls_take_a_ball_in_shadow_and_no_spot_on_a_found_balls_limb():
    from tracking.chamber_front import dim_balls, peak_values

    img, a, b, levels = _dim_scene()
    pk, val = peak_values(_u8(img), R, min_level=levels["dim_level"])
    dim = pk[val < levels["peak_level"]]
    # neither dim highlight reaches the lit balls' level: highlight_balls sees neither
    assert len(highlight_balls(img, _u8(img), a[None, :], R, HL, levels, scale=1.0, min_signature=0.15)) == 0
    got = dim_balls(img, dim, a[None, :], R, HL, levels, scale=1.0, min_signature=0.15)
    assert len(got) == 1 and np.hypot(*(got[0] - b)) < 0.5
    # the limb's spot passes every test of its own: only its distance from A turns it down
    near = dim_balls(img, dim, a[None, :], R, HL, levels, scale=1.0, min_signature=0.15, found_frac=0.6)
    assert len(near) == 2 and np.hypot(near[:, 0] - a[0] - 0.95 * R, near[:, 1] - a[1]).min() < 2.0
    # a spot as dim as a lit ball's surface is none
    assert len(dim_balls(img, dim, a[None, :], R, HL, dict(levels, dim_spot=0.3), scale=1.0,
                         min_signature=0.15)) == 0


def test_front_centres_find_a_ball_in_shadow_only_with_dim_highlights():
    from tracking.chamber_front import front_centres

    img, a, b, levels = _dim_scene()

    def fail(starts, others):  # no band fit passes anywhere
        from tracking.chamber_fit import N_FAST

        return np.full((len(starts), N_FAST), np.nan)

    def no(rows):
        return np.zeros(len(rows), bool)

    kw = dict(scale=1.0, min_signature=0.15, mask=None, fit=fail, good=no, cold=np.array([WALL, 1.0, 0.0, 0.0]))
    xy, lev, rms, dim = front_centres(img, _u8(img), a[None, :], R, HL, levels, with_dim=True, dim_highlights=True,
                                      **kw)
    assert len(xy) == 1 and dim.all() and np.isnan(rms).all() and np.hypot(*(xy[0] - b)) < 0.5
    # without them (the default of the tracker) the ball is not seen, and nothing else is
    xy0, _, _ = front_centres(img, _u8(img), a[None, :], R, HL, levels, **kw)
    assert len(xy0) == 0
    # the centres of dim highlights are kept as they are when combined
    out = combine_centres(img, xy, np.zeros(1, bool), R, dict(levels, hl_at=HL + 1.0, hl_grad=np.zeros((2, 2)),
                                                            hl_ref=np.zeros(2)), scale=1.0, final=dim)
    assert np.array_equal(out, xy)


def test_dim_offsets_from_pooled_fits_follow_the_field(rng):
    from tracking.chamber_front import dim_offset, dim_offsets_from

    grad = np.array([[-0.004, 0.0], [0.0, -0.003]])
    pos = rng.uniform(20, 780, (300, 2))
    a = np.array([0.1, 0.2])
    ref = np.median(pos, axis=0)
    d = a + (pos - ref) @ grad.T + rng.normal(0, 0.2, pos.shape)
    lv = dim_offsets_from({"x": 1}, d, pos)
    assert np.allclose(dim_offset(lv, pos), a + (pos - ref) @ grad.T, atol=0.1)
    assert dim_offsets_from({"x": 1}, d[:10], pos[:10]) == {"x": 1}  # too few: unchanged


def test_tracker_takes_dim_highlights_only_when_asked():
    from tracking.chamber import ChamberTracker

    assert ChamberTracker.dim_highlights is False
    assert ChamberTracker().dim_highlights is False
    assert ChamberTracker(dim_highlights=True).dim_highlights is True


class _Stop(Exception):
    """Raised by the stand-ins below once they have seen their arguments."""


def _two_frames(tmp_path):
    import cv2

    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(2):
        cv2.imwrite(str(folder / f"f{k:03d}.png"), np.full((48, 64), 120, np.uint8))
    return folder


@pytest.mark.parametrize("flag", [False, True])
def test_track_hands_dim_highlights_to_the_chamber_tracker(tmp_path, monkeypatch, flag):
    import tracking.chamber as ch
    from tracking.track import track

    seen = {}

    class Recording:
        def __init__(self, **kw):
            seen.update(kw)
            raise _Stop

    monkeypatch.setattr(ch, "ChamberTracker", Recording)
    with pytest.raises(_Stop):
        track(_two_frames(tmp_path), fps=100.0, mode="chamber", dim_highlights=flag, progress=False)
    assert seen["dim_highlights"] is flag


@pytest.mark.parametrize("argv, flag", [([], False), (["--dim-highlights"], True)])
def test_cli_track_dim_highlights_flag(tmp_path, monkeypatch, argv, flag):
    import ballmill
    import tracking.track as tt

    seen = {}

    def recording(video, **kw):
        seen.update(kw)
        raise _Stop

    monkeypatch.setattr(tt, "track", recording)
    out = tmp_path / "tracks.csv"
    with pytest.raises(_Stop):
        ballmill.main(["track", str(_two_frames(tmp_path)), "--out", str(out), "--mode", "chamber",
                       "--fps", "100", *argv])
    assert seen["dim_highlights"] is flag and seen["mode"] == "chamber"
    assert not out.exists()


def test_outline_score_is_the_sum_of_the_positive_steps_round_the_circle(rng):
    """The compiled score equals a plain loop over the rays (bilinear samples, the shadow's side
    left out, a ray leaving the frame counting nothing)."""
    from tracking.chamber_front import outline_score

    img = rng.uniform(0, 1, (40, 50)).astype(np.float32)

    def bil(x, y):
        h, w = img.shape
        if not (0 <= x < w - 1 and 0 <= y < h - 1):
            return math.nan
        ix, iy = int(x), int(y)
        fx, fy = x - ix, y - iy
        return ((img[iy, ix] * (1 - fx) + img[iy, ix + 1] * fx) * (1 - fy)
                + (img[iy + 1, ix] * (1 - fx) + img[iy + 1, ix + 1] * fx) * fy)

    pts = np.column_stack([rng.uniform(-5, 55, 30), rng.uniform(-5, 45, 30)])
    for arc in (None, (1.0, 2.0, 0.9)):
        got = outline_score(img, pts, 7.3, scale=2.0, shadow_arc=arc, n_rays=24)
        for (cx, cy), g in zip(pts, got):
            want = 0.0
            for k in range(24):
                c, s = math.cos(2 * math.pi * k / 24), math.sin(2 * math.pi * k / 24)
                if arc is not None and (c * 1.0 + s * 2.0) / math.sqrt(5.0) > math.cos(0.9):
                    continue
                v = 2.0 * (bil(cx + 7.8 * c, cy + 7.8 * s) - bil(cx + 6.8 * c, cy + 6.8 * s))
                want += v if v > 0 else 0.0
            assert g == pytest.approx(want, abs=1e-9)


def _shadowed_ball(theta, rho=0.9):
    """A dark ball in shadow on the wall, its dim highlight ``rho`` px from its centre at angle
    ``theta``; the wall beside it on the side of a neighbour is in that neighbour's shadow."""
    b = np.array([50.3, 44.6])
    hl = rho * np.array([math.cos(theta), math.sin(theta)])
    img = _render((90, 100), [b], shadows=[b + np.array([-0.9 * R, -0.5 * R])], rims=False, hl=hl[None, :],
                  hl_level=[0.3])
    return img, b, hl


@pytest.mark.parametrize("theta", [0.3, 1.9, 3.5, 5.0])
def test_refine_dim_puts_a_ball_in_shadow_on_its_outline(theta):
    """The old centre (the dim highlight less a field that does not know which side the shadow
    left lit) is ~0.9 px off; on the outline it is within 0.3 px."""
    from tracking.chamber_front import refine_dim

    img, b, hl = _shadowed_ball(theta)
    hc = b + hl  # where the highlight's centroid is; the field says 0
    assert np.hypot(*(hc - b)) > 0.5
    got = refine_dim(img, hc[None, :], hc[None, :], R, scale=1.0, contrast=WALL - BALL)
    assert np.hypot(*(got[0] - b)) < 0.3
    # no outline anywhere (a flat frame): the centre is left as it was
    flat = np.full_like(img, BALL)
    assert np.array_equal(refine_dim(flat, hc[None, :], hc[None, :], R, scale=1.0, contrast=WALL - BALL), hc[None, :])


def test_front_centres_move_a_dim_highlights_ball_onto_its_outline_given_the_contrast():
    from tracking.chamber_front import front_centres

    img, b, hl = _shadowed_ball(1.9)
    levels = dict(LEVELS, ring_med=BALL + 0.04, spot_min=WALL + 0.05 * (0.9 - WALL),
                  inner_max=BALL + 0.04 + 0.25 * (WALL - BALL - 0.04), dim_level=8.0,
                  dim_spot=BALL + 0.04 + 0.12 * (0.9 - BALL - 0.04), dim_at=np.zeros(2), dim_grad=np.zeros((2, 2)),
                  dim_ref=np.zeros(2))

    def fail(starts, others):
        from tracking.chamber_fit import N_FAST

        return np.full((len(starts), N_FAST), np.nan)

    kw = dict(scale=1.0, min_signature=0.15, mask=None, fit=fail, good=lambda rows: np.zeros(len(rows), bool),
              cold=np.array([WALL, 1.0, 0.0, 0.0]), with_dim=True, dim_highlights=True)
    old, _, _, dim0 = front_centres(img, _u8(img), np.zeros((0, 2)), R, HL, levels, **kw)
    new, _, _, dim1 = front_centres(img, _u8(img), np.zeros((0, 2)), R, HL, levels, contrast=WALL - BALL, **kw)
    assert len(old) == len(new) == 1 and dim0.all() and dim1.all()
    assert np.hypot(*(old[0] - b)) > 0.5 and np.hypot(*(new[0] - b)) < 0.3


def test_best_on_grid_is_the_first_best_of_the_outline_scores(rng):
    """The compiled search equals scoring every candidate with outline_score and taking numpy's
    argmax of the score less the penalty (nan where the best has no outline)."""
    import cv2

    from tracking.chamber_front import _disc_grid, best_on_grid, outline_score

    img = cv2.GaussianBlur(rng.uniform(0, 1, (60, 70)).astype(np.float32), (5, 5), 1.5)
    img[20:40, 25:45] = 0.0  # a flat patch: no outline for a small disc inside it
    starts = np.vstack([np.column_stack([rng.uniform(5, 65, 20), rng.uniform(5, 55, 20)]), [[35.0, 30.0]]])
    grid = np.asarray(_disc_grid(0.25, 1.3, 0.4))
    for pen, arc in ((None, None), (rng.uniform(0, 0.5, len(grid)), (0.3, -1.0, 1.2))):
        got = best_on_grid(img, starts, grid, 3.0, scale=1.5, shadow_arc=arc, pen=pen)
        for st, g in zip(starts, got):
            sc = outline_score(img, st + grid, 3.0, scale=1.5, shadow_arc=arc)
            k = int(np.argmax(sc - (0.0 if pen is None else pen)))
            if sc[k] > 0:
                assert np.array_equal(g, st + grid[k])
            else:
                assert np.isnan(g).all()
    assert np.isnan(best_on_grid(img, [[35.0, 30.0]], grid, 3.0)).all()
