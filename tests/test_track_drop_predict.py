"""Drop-mode prediction: the free-flight parabola through the current flight's detections."""

import numpy as np

from tracking.drop import _PRED_POINTS, DropTracker
from tracking.link import Track

ACC = (0.002, 0.05)  # px / frame^2


def _flight(frames, x0, y0, vx, vy, noise=None):
    f = np.asarray(frames, float)
    x = x0 + vx * f + 0.5 * ACC[0] * f * f
    y = y0 + vy * f + 0.5 * ACC[1] * f * f
    if noise is not None:
        x, y = x + noise, y - noise
    return x, y


def _track(frames, x, y):
    t = Track(pid=0)
    for f, a, b in zip(frames, x, y):
        t.add(int(f), float(a), float(b), 10.0)
    return t


def test_prediction_averages_the_scatter_of_the_flight():
    # alternating +-0.05 px scatter: from the last two points alone the next centre
    # is 0.15 px off per axis; a parabola through eight is within a third of that
    frames = np.arange(20)
    noise = 0.05 * (-1.0) ** frames
    x, y = _flight(frames, 50.0, 40.0, 0.7, -1.2, noise)
    trk = DropTracker(accel=ACC, plate_line=None)
    t = _track(frames, x, y)
    tx, ty = _flight([20], 50.0, 40.0, 0.7, -1.2)
    px, py = trk._predict(t, 20)
    two_x, two_y = t.predict(20, ACC)
    assert abs(two_x - tx[0]) > 0.14 and abs(two_y - ty[0]) > 0.14  # the scatter the test is about
    assert abs(px - tx[0]) < 0.05 and abs(py - ty[0]) < 0.05
    # exact on a clean flight, two frames ahead too (the known acceleration is used)
    xc, yc = _flight(frames, 50.0, 40.0, 0.7, -1.2)
    px, py = trk._predict(_track(frames, xc, yc), 21)
    tx, ty = _flight([21], 50.0, 40.0, 0.7, -1.2)
    assert abs(px - tx[0]) < 1e-9 and abs(py - ty[0]) < 1e-9


def test_a_kick_off_the_parabola_starts_a_new_flight():
    # ten frames falling, then (unforeseen) moving up: the points before the kick
    # must not enter the prediction
    f1 = np.arange(10)
    x1, y1 = _flight(f1, 50.0, 40.0, 0.5, 2.0)
    f2 = np.arange(10, 14)
    x2, y2 = _flight(f2 - 10, x1[-1] + 0.5, y1[-1] - 1.5, 0.45, -1.6)
    t = _track(np.r_[f1, f2], np.r_[x1, x2], np.r_[y1, y2])
    trk = DropTracker(accel=ACC, plate_line=None)
    for k in range(11, 15):  # as the tracker calls it, frame by frame
        tt = _track(t.frames[:k], t.x[:k], t.y[:k])
        tt.pid = 0
        px, py = trk._predict(tt, k)
    tx, ty = _flight([4], x1[-1] + 0.5, y1[-1] - 1.5, 0.45, -1.6)
    assert abs(px - tx[0]) < 1e-6 and abs(py - ty[0]) < 1e-6
    assert trk._flight[0] == 10  # the flight starts at the kick


def test_without_a_known_acceleration_the_last_two_points_predict():
    # before gravity is known (accel None, nothing estimated yet) a parabola with a
    # zero acceleration would lag a falling ball; the two-point prediction is kept
    frames = np.arange(_PRED_POINTS + 4)
    x, y = _flight(frames, 50.0, 40.0, 0.7, 0.3)
    t = _track(frames, x, y)
    trk = DropTracker(accel=None, plate_line=None)
    assert trk._predict(t, len(frames)) == t.predict(len(frames), trk.accel)


def test_accel_of_tracks_is_link_estimate_accel_exactly():
    """The gravity estimate's plain-Python form (a drop test's few tracks) gives its numpy form's
    numbers, bit for bit: tracks with gaps, shorter than 3, longer than 60, several at once, too few points."""
    from tracking.link import Track, _accel_arrays, _accel_plain

    def estimate_accel(tracks):
        tails = [t for t in tracks if len(t.frames) >= 3]
        return _accel_arrays(tails, 6) if tails else None

    def _accel_of_tracks(tracks):
        return _accel_plain([t for t in tracks if len(t.frames) >= 3], 6)

    rng = np.random.default_rng(5)
    for trial in range(40):
        tracks = []
        for pid in range(int(rng.integers(1, 5))):
            t = Track(pid)
            f = int(rng.integers(0, 50))
            for _ in range(int(rng.integers(1, 90))):
                f += 1 if rng.random() < 0.9 else int(rng.integers(2, 4))
                t.add(f, float(rng.normal(300, 50)), float(200 + 0.02 * f * f + rng.normal(0, 0.05)), 12.5)
            tracks.append(t)
        want = estimate_accel(tracks)
        got = _accel_of_tracks(tracks)
        assert (want is None) == (got is None)
        if want is not None:
            assert got[0] == want[0] and got[1] == want[1]
            assert type(got[0]) is float
    assert _accel_of_tracks([Track(0)]) is None
