"""A ball's later track joined to the part of another track that followed it (tracking/chamber_rejoin.py)."""

import numpy as np

from tracking.chamber_rejoin import rejoin_tracks
from tracking.link import Track

R = 10.0


def _track(pid, rows):
    t = Track(pid)
    for f, x, y in rows:
        t.add(int(f), float(x), float(y), R)
    return t


def _turn_case(rng=None, f_turn=6, f_back=9, n=16):
    """Ball X flies right at 3 px/frame; its track A turns at ``f_turn`` onto ball Z (falling),
    and X is found again at ``f_back`` by a new track B."""
    jit = (lambda: 0.0) if rng is None else (lambda: float(rng.normal(0, 0.05)))
    x = lambda f: (100.0 + 3.0 * f + jit(), 50.0 + jit())  # noqa: E731
    z = lambda f: (115.0 + 1.0 * (f - 5), 50.0 + 4.0 * (f - 5) + jit())  # noqa: E731
    a = _track(0, [(f, *x(f)) for f in range(f_turn)] + [(f, *z(f)) for f in range(f_turn, n)])
    b = _track(1, [(f, *x(f)) for f in range(f_back, n)])
    return a, b


def _rows(tracks):
    return {t.pid: (t.frames, np.round(t.x, 6).tolist(), np.round(t.y, 6).tolist()) for t in tracks}


def test_the_new_track_on_the_line_takes_the_turned_tracks_id_and_its_rest_goes_on_apart():
    a, b = _turn_case()
    other = _track(2, [(f, 300.0, 300.0 - 2.0 * f) for f in range(16)])
    out = _rows(rejoin_tracks([a, b, other], R))
    assert out[0][0] == list(range(6)) + list(range(9, 16))
    assert np.allclose(out[0][1], [100.0 + 3.0 * f for f in out[0][0]])
    assert out[1][0] == list(range(6, 16)) and out[1][1][0] == 116.0  # the rest: ball Z
    assert out[2] == _rows([other])[2]
    assert a.frames == list(range(16)) and b.frames == list(range(9, 16))  # inputs left alone


def test_no_join_when_the_track_stays_on_the_line_or_the_new_one_is_off_it():
    a, b = _turn_case()
    # A goes on along X's line itself: B is a second track on the same ball, left alone
    stay = _track(0, [(f, 100.0 + 3.0 * f, 50.0) for f in range(16)])
    assert _rows(rejoin_tracks([stay, b], R)) == _rows([stay, b])
    # B begins 2 px (0.2 radii) off the line: not the ball A was on
    off = _track(1, [(f, 100.0 + 3.0 * f, 52.0) for f in range(9, 16)])
    assert _rows(rejoin_tracks([a, off], R)) == _rows([a, off])
    # B begins more frames after the turn than the largest gap
    late_a, late_b = _turn_case(f_back=30, n=36)
    assert _rows(rejoin_tracks([late_a, late_b], R)) == _rows([late_a, late_b])
    # and with a larger gap allowed it is joined
    assert _rows(rejoin_tracks([late_a, late_b], R, max_gap=30))[0][0] == list(range(6)) + list(range(30, 36))


def test_a_gradual_turn_is_found_at_the_point_where_it_began():
    # A follows, from frame 6 on, a ball that drifts off X's line by 2 px a frame (0.2 radii)
    a = _track(0, [(f, 100.0 + 3.0 * f, 50.0 + (2.0 * (f - 5) if f > 5 else 0.0)) for f in range(16)])
    b = _track(1, [(f, 100.0 + 3.0 * f, 50.0) for f in range(10, 16)])
    out = _rows(rejoin_tracks([a, b], R))
    assert out[0][0] == list(range(6)) + list(range(10, 16)) and out[1][0] == list(range(6, 16))
    # looking at the next detection only, the turn is not seen (it is 0.2 radii off)
    assert _rows(rejoin_tracks([a, b], R, leave_rows=1)) == _rows([a, b])


def test_a_track_that_ended_on_the_line_is_joined_to_the_one_that_goes_on_along_it():
    a = _track(0, [(f, 100.0 + 3.0 * f, 50.0) for f in range(6)])
    b = _track(1, [(f, 100.0 + 3.0 * f, 50.0) for f in range(10, 16)])
    out = _rows(rejoin_tracks([a, b], R))
    assert list(out) == [0] and out[0][0] == list(range(6)) + list(range(10, 16))


def _naive(tracks, r, window=4, max_gap=15, straight_r=0.1, leave_r=0.3, on_line_r=0.15, apart_r=0.6, leave_rows=2):
    """The module's rule written as plain loops, one candidate cut at a time."""
    def line(f, x, y):
        t = np.asarray(f, float) - f[-1]
        vx, x0 = np.polyfit(t, x, 1)
        vy, y0 = np.polyfit(t, y, 1)
        return lambda q: (x0 + vx * (q - f[-1]), y0 + vy * (q - f[-1]))

    start0 = min(t.frames[0] for t in tracks)
    used, joins = set(), []
    for b in sorted(range(len(tracks)), key=lambda i: tracks[i].frames[0]):
        B = tracks[b]
        if b in used or len(B.frames) < window or B.frames[0] == start0:
            continue
        b0 = B.frames[0]
        best = None
        for a, A in enumerate(tracks):
            if a == b or a in used or A.frames[0] >= b0 - window:
                continue
            for end in range(window, len(A.frames) + 1):
                seg = range(end - window, end)
                fl = A.frames[end - 1]
                if not (fl < b0 and b0 - fl <= max_gap) or fl - A.frames[end - window] > 2 * window:
                    continue
                p = line([A.frames[i] for i in seg], [A.x[i] for i in seg], [A.y[i] for i in seg])
                if max(np.hypot(p(A.frames[i])[0] - A.x[i], p(A.frames[i])[1] - A.y[i]) for i in seg) > straight_r * r:
                    continue
                if end < len(A.frames):
                    off = [np.hypot(p(A.frames[i])[0] - A.x[i], p(A.frames[i])[1] - A.y[i])
                           for i in range(end, min(end + leave_rows, len(A.frames)))]
                    if not (off[0] >= leave_r * r or (off[0] > straight_r * r and max(off) >= leave_r * r)):
                        continue
                miss = max(np.hypot(p(B.frames[i])[0] - B.x[i], p(B.frames[i])[1] - B.y[i]) for i in range(window))
                if miss > on_line_r * r:
                    continue
                if end < len(A.frames):
                    at = {A.frames[i]: (A.x[i], A.y[i]) for i in range(end, len(A.frames))}
                    d = [np.hypot(at[B.frames[i]][0] - B.x[i], at[B.frames[i]][1] - B.y[i])
                         for i in range(window) if B.frames[i] in at]
                    if not d or min(d) < apart_r * r:
                        continue
                if best is None or miss < best[0] - 1e-9:
                    best = (miss, a, end)
        if best is not None:
            used |= {best[1], b}
            joins.append((best[1], best[2], b))
    out = {t.pid: (t.frames, t.x, t.y) for i, t in enumerate(tracks) if i not in used}
    for a, end, b in joins:
        A, B = tracks[a], tracks[b]
        out[A.pid] = (A.frames[:end] + B.frames, A.x[:end] + B.x, A.y[:end] + B.y)
        if end < len(A.frames):
            out[B.pid] = (A.frames[end:], A.x[end:], A.y[end:])
    return {p: (f, np.round(x, 6).tolist(), np.round(y, 6).tolist()) for p, (f, x, y) in out.items()}


def test_matches_the_rule_written_as_plain_loops(rng):
    joined = 0
    for trial in range(30):
        tracks = []
        for k in range(3):  # scenes of turned tracks with jitter, times and places drawn at random
            f_turn = int(rng.integers(5, 9))
            a, b = _turn_case(rng, f_turn=f_turn, f_back=f_turn + int(rng.integers(1, 8)), n=20)
            shift = rng.uniform(-40, 40, 2) + 120.0 * k
            for t in (a, b):
                t.pid += 10 * k
                t.x = (np.asarray(t.x) + shift[0]).tolist()
                t.y = (np.asarray(t.y) + shift[1]).tolist()
                tracks.append(t)
        # distractors: straight and bent flights nearby
        for k in range(4):
            f0 = int(rng.integers(0, 10))
            v = rng.uniform(-4, 4, 2)
            p0 = rng.uniform(60, 400, 2)
            rows = [(f, p0[0] + v[0] * (f - f0), p0[1] + v[1] * (f - f0) + (0.3 * (f - f0) ** 2 if k % 2 else 0)
                     + (2.0 * max(f - f0 - 8, 0) if k == 2 else 0))
                    for f in range(f0, 20)]
            tracks.append(_track(100 + k, rows))
        fast = _rows(rejoin_tracks(tracks, R))
        slow = _naive(tracks, R)
        assert _rows(rejoin_tracks(tracks, R, leave_rows=1)) == _naive(tracks, R, leave_rows=1), trial
        assert fast == slow, trial
        joined += sum(fast[p][0] != next(t.frames for t in tracks if t.pid == p) for p in fast if p < 100)
    assert joined > 20  # the trials do exercise joins
