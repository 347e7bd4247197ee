"""Candidate detection, plate line, drum rim, and linking against naive references."""

import itertools

import numpy as np
import pytest

from tracking.chamber import drum_mask, find_drum
from tracking.detect import _grouped_median, _grouped_median_abs, find_candidates, find_plate_line, noise_sigma, split_blob
from tracking.link import Linker, Track, assign, estimate_accel
from tracking.synth import ball_image


def _match(found, truth, tol):
    d = np.hypot(found[:, None, 0] - truth[None, :, 0], found[:, None, 1] - truth[None, :, 1])
    return (d.min(axis=0) < tol).all() and len(found) == len(truth)


def test_dark_and_bright_balls_on_uneven_light(rng):
    balls = np.array([(40.3, 50.2, 8.0), (120.7, 60.1, 12.0), (200.2, 150.6, 6.0), (90.5, 160.4, 15.0)])
    dark = ball_image((220, 260), balls, background=0.75, ball_level=0.1, gradient=(0.001, 0.0008),
                      noise_sigma=0.02, rng=rng)
    c = find_candidates(dark, downscale=2)
    assert _match(c, balls, 2.0)
    assert np.all(np.abs(np.sort(c[:, 2]) - np.sort(balls[:, 2])) < 2.5)
    bright = ball_image((220, 260), balls, background=0.15, ball_level=0.5, highlight=0.5, rim_dark=0.5,
                        noise_sigma=0.02, rng=rng)
    assert _match(find_candidates(bright, downscale=1), balls, 2.0)


def test_noise_estimate_follows_the_noise_smoothly_through_one_to_two_levels():
    # integer images of Gaussian noise 0.8..2.4 levels: the plain median of integer levels
    # gives 1.48 or 2.97 and nothing between; the grouped one tracks the noise (plus the
    # rounding's own 1/12 level^2) and grows with it
    rng = np.random.default_rng(5)
    sig = np.linspace(0.8, 2.4, 9)
    est = []
    for s in sig:
        img = np.clip(np.rint(100.0 + rng.normal(0.0, s, (400, 400))), 0, 255).astype(np.uint8)
        est.append(noise_sigma(img))
    est = np.array(est)
    assert np.all(np.abs(est / np.sqrt(sig ** 2 + 1 / 12) - 1.0) < 0.08), est  # integer medians: up to 0.45
    assert np.all(np.diff(est) > 0), est
    assert noise_sigma(np.full((40, 40), 7, np.uint8)) == pytest.approx(1.4826 * 0.25)


def test_grouped_medians_match_densely_sampled_bins(rng):
    # each integer sample spread evenly over its unit bin, sampled densely: the naive medians
    counts = rng.integers(0, 30, 12).astype(float)
    counts[[0, 5]] = 0.0  # empty bins on the way
    k = np.repeat(np.arange(counts.size), counts.astype(int))
    u = (np.arange(400) + 0.5) / 400 - 0.5
    x = (k[:, None] + u[None, :]).ravel()
    med = _grouped_median(counts)
    assert med == pytest.approx(np.median(x), abs=2e-3)
    for c in (med, 3.3, 0.0, 11.7):
        assert _grouped_median_abs(counts, c) == pytest.approx(np.median(np.abs(x - c)), abs=2e-3)


def test_plate_line_with_slope(rng):
    h, w = 300, 320
    yy, xx = np.mgrid[0:h, 0:w]
    y0, slope = 240.3, -0.004
    d = yy - (y0 + slope * xx)
    img = np.where(d > 0.5, 0.15, np.where(d < -0.5, 0.8, 0.8 - 0.65 * (d + 0.5)))
    img = np.clip(np.round((img + rng.normal(0, 0.01, img.shape)) * 255), 0, 255).astype(np.uint8)
    line = find_plate_line(img)
    assert line is not None
    assert abs(line[0] - y0) < 0.1 and abs(line[1] - slope) < 5e-4
    assert find_plate_line(np.full((200, 200), 90, np.uint8)) is None


def test_split_touching_blob():
    yy, xx = np.mgrid[0:40, 0:70]
    blob = (np.hypot(xx - 20, yy - 20) < 10) | (np.hypot(xx - 40, yy - 20) < 10)
    parts = split_blob(blob, 10.0)
    assert len(parts) == 2
    xs = sorted(p[0] for p in parts)
    assert abs(xs[0] - 20) < 2 and abs(xs[1] - 40) < 2


def test_drum_rim_found():
    h = w = 300
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.where(np.hypot(xx - 151.2, yy - 148.7) < 130.0, 140, 10).astype(np.uint8)
    img[np.hypot(xx - 151.2, yy - 148.7) < 25] = 20  # hub
    drum = find_drum(img)
    assert drum is not None
    assert abs(drum[0] - 151.2) < 0.5 and abs(drum[1] - 148.7) < 0.5 and abs(drum[2] - 130.0) < 1.0
    assert drum_mask((h, w), drum)[150, 150] == 1 and drum_mask((h, w), drum)[5, 5] == 0


def test_drum_found_with_half_its_rim_in_shadow(rng):
    """Front-lit: a blade in front and its shadow darken a wedge holding more than half of the rim."""
    import cv2

    h = w = 400
    img = np.full((h, w), 10, np.uint8)
    cv2.circle(img, (16 * 201, 16 * 198), 16 * 180, 150, -1, cv2.LINE_AA, shift=4)
    cv2.circle(img, (201, 198), 30, 20, -1)  # hub
    # the dark wedge: from the hub out past the rim, over 190 degrees
    a = np.linspace(np.radians(-60), np.radians(130), 60)
    poly = np.vstack([[201, 198], np.column_stack([201 + 260 * np.cos(a), 198 + 260 * np.sin(a)])])
    cv2.fillPoly(img, [np.round(poly).astype(np.int32)], 25)
    img = np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    drum = find_drum(img)
    assert drum is not None
    assert abs(drum[0] - 201) < 0.7 and abs(drum[1] - 198) < 0.7 and abs(drum[2] - 180) < 0.7


def _naive_assign(pred, det, gate):
    """Best matching by brute force: most pairs first, then least total squared distance."""
    m, n = len(pred), len(det)
    best = (0, 0.0, [])
    for k in range(min(m, n), 0, -1):
        for rows in itertools.combinations(range(m), k):
            for cols in itertools.permutations(range(n), k):
                d2 = [((pred[i] - det[j]) ** 2).sum() for i, j in zip(rows, cols)]
                if any(d > gate[i] ** 2 for d, i in zip(d2, rows)):
                    continue
                cand = (k, -sum(d2), list(zip(rows, cols)))
                if cand[:2] > best[:2]:
                    best = cand
        if best[0] == k:
            break
    return best


def test_assignment_matches_brute_force(rng):
    for _ in range(30):
        m, n = rng.integers(1, 5), rng.integers(1, 5)
        pred = rng.uniform(0, 10, (m, 2))
        det = rng.uniform(0, 10, (n, 2))
        gate = rng.uniform(2, 6, m)
        got = assign(pred, det, gate)
        k, neg_cost, _ = _naive_assign(pred, det, gate)
        assert len(got) == k
        if k:
            cost = sum(((pred[i] - det[j]) ** 2).sum() for i, j in got)
            assert cost <= -neg_cost + 1e-9


def test_linker_keeps_ids_through_crossing_flights_and_gaps():
    # two balls on parabolas (gravity 0.05 px/frame^2) passing close; one hidden 3 frames
    frames = np.arange(60)
    a = np.column_stack([10 + 2.0 * frames, 50 - 1.5 * frames + 0.025 * frames**2])
    b = np.column_stack([130 - 2.0 * frames, 48 - 1.5 * frames + 0.025 * frames**2])
    lk = Linker(gate_px=4.0, gate_speed=1.0, max_gap=4, accel=(0.0, 0.05))
    for f in frames:
        det = [np.r_[a[f], 5.0]]
        if not 20 <= f < 23:
            det.append(np.r_[b[f], 5.0])
        lk.step(int(f), np.array(det))
    tracks = [t for t in lk.tracks() if len(t.frames) > 3]
    assert len(tracks) == 2
    for t in tracks:
        xy = np.column_stack([t.x, t.y])
        truth = a if abs(xy[0, 0] - a[0, 0]) < 1 else b
        assert np.allclose(xy, truth[t.frames])


def test_plate_line_on_a_narrow_noisy_frame():
    """A 96 px wide frame (6 columns a strip) with noise 13 DN and a 50 DN plate step.

    Naive reference: the line the frame was drawn with.
    """
    rng = np.random.default_rng(7)
    h, w = 560, 96
    yy = np.mgrid[0:h, 0:w][0].astype(float)
    img = np.where(yy >= 503.0, 102.0, 50.0) + rng.normal(0, 12.75, (h, w))
    line = find_plate_line(np.clip(img, 0, 255).astype(np.uint8))
    assert line is not None
    assert abs(line[0] - 502.5) < 0.5 and abs(line[1]) < 0.01
    # pure noise of the same strength: no plate
    noise = np.clip(70 + rng.normal(0, 12.75, (h, w)), 0, 255).astype(np.uint8)
    assert find_plate_line(noise) is None


def test_estimate_accel_is_the_median_second_difference_of_runs_without_gaps():
    # tracks under a known acceleration, with gaps (a second difference across a gap is not
    # one), tracks too short to count and one long track (only its last 60 detections count)
    rng = np.random.default_rng(3)
    acc = (0.07, -0.4)
    tracks = []
    for k in range(40):
        t = Track(k)
        f = int(rng.integers(0, 20))
        x0, y0, vx, vy = rng.uniform(50, 500), rng.uniform(50, 500), rng.normal(0, 3), rng.normal(0, 3)
        for _ in range(int(rng.integers(1, 8)) if k % 5 == 0 else 200 if k == 7 else int(rng.integers(3, 70))):
            f += 1 if rng.random() > 0.15 else 3
            t.add(f, x0 + vx * f + 0.5 * acc[0] * f * f, y0 + vy * f + 0.5 * acc[1] * f * f, 8.0)
        tracks.append(t)
    # the last 60 detections of track 7 are clean; before them it jumps (would spoil a mean)
    tracks[7].x[:140] = [v + 1e3 * (i % 2) for i, v in enumerate(tracks[7].x[:140])]
    ax, ay = estimate_accel(tracks)
    assert abs(ax - acc[0]) < 1e-6 and abs(ay - acc[1]) < 1e-6
    # the same as the differences taken track by track
    ref_x, ref_y = [], []
    for t in tracks:
        f, x, y = (np.asarray(v[-60:], float) for v in (t.frames, t.x, t.y))
        for j in range(len(f) - 2):
            if f[j + 1] - f[j] == 1 and f[j + 2] - f[j + 1] == 1:
                ref_x.append(x[j + 2] - 2 * x[j + 1] + x[j])
                ref_y.append(y[j + 2] - 2 * y[j + 1] + y[j])
    assert (ax, ay) == (float(np.median(ref_x)), float(np.median(ref_y)))
    # too few points, or only short tracks: no estimate
    assert estimate_accel(tracks[:1], min_points=10 ** 6) is None
    assert estimate_accel([t for t in tracks if len(t.frames) < 3]) is None


def _young_case(young_max_gap):
    """A ball seen once at frame 0 (then lost in a heap) and a neighbour 9 px away found from frame 3."""
    r = 14.5
    lk = Linker(gate_px=0.6 * r, gate_speed=0.5, max_gap=6, gate_new_px=1.2 * r, pass_px=4.0 * r,
                young_max_gap=young_max_gap)
    lk.step(0, np.array([[100.0, 100.0, r]]))
    lk.step(1, np.zeros((0, 3)))
    lk.step(2, np.zeros((0, 3)))
    for f in range(3, 10):
        lk.step(f, np.array([[109.0 + 2.0 * (f - 3), 100.0, r]]))
    return {t.frames[0]: t.frames for t in lk.tracks()}


def test_a_track_seen_once_does_not_take_a_neighbour_after_two_missed_frames():
    # a track with no velocity gates 1.2 radii per frame of gap: after three frames it reaches
    # the neighbour (9 px), which then carries the lost ball's id
    assert _young_case(None) == {0: [0, 3, 4, 5, 6, 7, 8, 9]}
    # ended after its second missed frame: the neighbour is a track of its own
    assert _young_case(1) == {0: [0], 3: [3, 4, 5, 6, 7, 8, 9]}


def test_a_track_seen_once_still_bridges_one_missed_frame():
    r = 14.5
    lk = Linker(gate_px=0.6 * r, gate_speed=0.5, max_gap=6, gate_new_px=1.2 * r, young_max_gap=1)
    lk.step(0, np.array([[100.0, 100.0, r]]))
    lk.step(1, np.zeros((0, 3)))
    for f in range(2, 6):
        lk.step(f, np.array([[104.0 + 3.0 * (f - 2), 100.0, r]]))
    assert [t.frames for t in lk.tracks()] == [[0, 2, 3, 4, 5]]
    with pytest.raises(ValueError, match="young_max_gap"):
        Linker(gate_px=1.0, young_max_gap=-1)


def test_fitted_velocity_is_the_least_squares_slope_of_the_last_detections(rng):
    lk = Linker(gate_px=5.0, accel=(0.01, 0.3), fit_points=4)
    lk.accel = (0.01, 0.3)
    for n in (1, 2, 3, 4, 7):
        t = lk.new_track()
        f = np.cumsum(rng.integers(1, 3, n))  # gaps of one frame now and then
        for q in f.tolist():
            t.add(q, float(rng.uniform(0, 100)), float(rng.uniform(0, 100)), 10.0)
        lk.active.append(t)
    vx0, vy0 = rng.normal(size=5), rng.normal(size=5)
    vx, vy = lk._fit_velocity(vx0, vy0)
    for i, t in enumerate(lk.active):
        if len(t.frames) < 3:  # the two-detection velocity is kept
            assert (vx[i], vy[i]) == (vx0[i], vy0[i])
            continue
        tt = np.asarray(t.frames[-4:], float) - t.frames[-1]
        for v, c, a in ((vx[i], t.x, 0.01), (vy[i], t.y, 0.3)):
            ref = np.polyfit(tt, np.asarray(c[-4:]) - 0.5 * a * tt**2, 1)[0]
            assert v == pytest.approx(ref, abs=1e-9)
    with pytest.raises(ValueError, match="fit_points"):
        Linker(gate_px=1.0, fit_points=1)


def _pulled_case(fit_points):
    """A ball at 3 px/frame whose last detection is pulled 2 px towards a ball that then shows up."""
    lk = Linker(gate_px=6.0, gate_speed=0.5, max_gap=3, accel=(0.0, 0.0), fit_points=fit_points)
    for f, (x, y) in enumerate([(100.0, 50.0), (103.0, 50.0), (106.0, 50.0), (109.0, 50.0), (112.0, 52.0)]):
        lk.step(f, np.array([[x, y, 10.0]]))
    # the ball at (115, 50), its neighbour (found for the first time) at (113, 56)
    lk.step(5, np.array([[113.0, 56.0, 10.0], [115.0, 50.0, 10.0]]))
    first = [t for t in lk.tracks() if t.frames[0] == 0][0]
    return first.x[-1], first.y[-1]


def test_a_pulled_detection_does_not_send_the_track_onto_the_neighbour():
    # from the last two detections the prediction is (115, 54): 2.8 px from the neighbour, 4 from the ball
    assert _pulled_case(2) == (113.0, 56.0)
    # a line through the last four: (115, 52.6), 2.6 px from the ball
    assert _pulled_case(4) == (115.0, 50.0)


def test_a_frame_whose_detections_are_beyond_every_gate_only_starts_tracks():
    # the tracked ball vanishes and another appears far away: no pair within a gate
    lk = Linker(gate_px=2.0, max_gap=1)
    lk.step(0, np.array([[10.0, 10.0, 3.0]]))
    lk.step(1, np.array([[11.0, 10.0, 3.0]]))
    pairs = lk.step(2, np.array([[100.0, 100.0, 3.0], [150.0, 20.0, 3.0]]))
    assert [(t.pid, j) for t, j in pairs] == [(1, 0), (2, 1)]
    old = lk.active[0]
    assert old.pid == 0 and old.frames == [0, 1] and old.misses == 1
    lk.step(3, np.array([[100.5, 100.0, 3.0], [150.0, 20.5, 3.0]]))
    assert [t.pid for t in lk.finished] == [0]  # missed twice with max_gap 1: ended
    assert sorted(t.frames for t in lk.active) == [[2, 3], [2, 3]]


def _plain_history(tracks, k):
    """Each track's last k detections (frame, x, y), padded on the left with its first: one track at a time."""
    rows = []
    for t in tracks:
        pad = max(k - len(t.frames), 0)
        rows.append([[float(c[0])] * pad + [float(v) for v in c[-k:]] for c in (t.frames, t.x, t.y)])
    return np.array(rows, dtype=np.float64).reshape(len(tracks), 3, k)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_kept_history_is_that_of_the_tracks_and_gives_their_fitted_velocities(seed):
    # balls in free flight, some detections missed, some balls leaving and new ones coming:
    # the history the linker keeps from frame to frame equals the tracks' own last detections,
    # and the velocities from it are each track's least-squares slope
    rng = np.random.default_rng(seed)
    k = 4
    lk = Linker(gate_px=3.0, gate_speed=0.5, max_gap=2, accel=(0.0, 0.2), fit_points=k, young_max_gap=1)
    pos = rng.uniform(20, 480, (25, 2))
    vel = rng.normal(0, 2, (25, 2))
    for f in range(40):
        vel[:, 1] += 0.2
        pos += vel
        seen = rng.random(len(pos)) > 0.15
        det = np.column_stack([pos[seen] + rng.normal(0, 0.2, (seen.sum(), 2)), np.full(seen.sum(), 5.0)])
        lk.step(f, det)
        if f % 7 == 6:  # a few balls leave, others come
            pos[:3] = rng.uniform(20, 480, (3, 2))
            vel[:3] = rng.normal(0, 2, (3, 2))
        hf, hx, hy, n = lk._hist
        ref = _plain_history(lk.active, k)
        np.testing.assert_array_equal(hf, ref[:, 0])
        np.testing.assert_array_equal(hx, ref[:, 1])
        np.testing.assert_array_equal(hy, ref[:, 2])
        assert n.tolist() == [len(t.frames) for t in lk.active]
    vx0, vy0 = np.zeros(len(lk.active)), np.zeros(len(lk.active))
    vx, vy = lk._fit_velocity(vx0, vy0)
    checked = 0
    for i, t in enumerate(lk.active):
        if len(t.frames) < 3:
            assert (vx[i], vy[i]) == (0.0, 0.0)
            continue
        tt = np.asarray(t.frames[-k:], float) - t.frames[-1]
        for v, c, a in ((vx[i], t.x, 0.0), (vy[i], t.y, 0.2)):
            assert v == pytest.approx(np.polyfit(tt, np.asarray(c[-k:]) - 0.5 * a * tt**2, 1)[0], abs=1e-9)
        checked += 1
    assert checked >= 10
    # built again from the tracks (as after a change made outside step): the same arrays, bit for bit
    kept = lk._hist
    lk._hist = None
    for a, b in zip(kept, lk._history()):
        np.testing.assert_array_equal(a, b)


def test_uint8_view_of_16_bit_frames_is_the_numpy_expression():
    from tracking.detect import _to_uint8_plain, to_uint8

    rng = np.random.default_rng(11)
    full = rng.integers(0, 65536, (37, 53)).astype(np.uint16)  # values beyond the depth clip at 255
    for bits in (8, 10, 12, 14, 16):
        for frame in (full, full[::2, 1::3], np.asfortranarray(full)):
            got = to_uint8(frame, bits)
            assert got.dtype == np.uint8 and got.shape == frame.shape
            assert np.array_equal(got, _to_uint8_plain(frame, bits)), bits
    small = rng.integers(0, 256, (5, 6)).astype(np.uint8)
    assert to_uint8(small, 8) is small
