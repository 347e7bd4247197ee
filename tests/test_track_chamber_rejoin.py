"""A ball's later track joined to the part of another track that followed it (tracking/chamber_rejoin.py)."""

import numpy as np

from tracking.chamber_rejoin import join_bounces, rejoin_tracks, swap_crossings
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


def _naive(tracks, r, window=4, max_gap=15, straight_r=0.1, leave_r=0.3, on_line_r=0.15, apart_r=0.6, leave_rows=2,
           turns=True):
    """The module's rule written as plain loops, one candidate cut at a time."""
    def line(f, x, y):
        t = np.asarray(f, float) - f[-1]
        vx, x0 = np.polyfit(t, x, 1)
        vy, y0 = np.polyfit(t, y, 1)
        return lambda q: (x0 + vx * (q - f[-1]), y0 + vy * (q - f[-1]))

    def off(T, i, p):
        return np.hypot(p(T.frames[i])[0] - T.x[i], p(T.frames[i])[1] - T.y[i])

    start0 = min(t.frames[0] for t in tracks)
    # where a B may begin: its first row, and (turns) a straight run entered from off its line
    entries = [(t.frames[0], False, b, 0) for b, t in enumerate(tracks)]
    for b, B in enumerate(tracks):
        for s0 in range(1, len(B.frames) - window + 1) if turns else ():
            seg = range(s0, s0 + window)
            if B.frames[s0 + window - 1] - B.frames[s0] > 2 * window:
                continue
            p = line([B.frames[i] for i in seg], [B.x[i] for i in seg], [B.y[i] for i in seg])
            if max(off(B, i, p) for i in seg) > straight_r * r:
                continue
            before = [off(B, i, p) for i in range(s0 - 1, max(s0 - 1 - leave_rows, -1), -1)]
            if before[0] >= leave_r * r or (before[0] > straight_r * r and max(before) >= leave_r * r):
                entries.append((B.frames[s0], True, b, s0))
    used, joins, runs = set(), [], {}
    for _, _, b, s0 in sorted(entries):
        B = tracks[b]
        if b in used or len(B.frames) < s0 + window or (s0 == 0 and B.frames[0] == start0):
            continue
        b0 = B.frames[s0]
        best = None
        for a, A in enumerate(tracks):
            if a == b or a in used or A.frames[0] >= b0 - window:
                continue
            for end in range(window, len(A.frames) + 1):
                seg = range(end - window, end)
                fl = A.frames[end - 1]
                if not (fl < b0 and b0 - fl <= max_gap) or fl - A.frames[end - window] > 2 * window:
                    continue
                if (a, end) not in runs:
                    p = line([A.frames[i] for i in seg], [A.x[i] for i in seg], [A.y[i] for i in seg])
                    runs[a, end] = p, max(off(A, i, p) for i in seg)
                p, res = runs[a, end]
                if res > straight_r * r:
                    continue
                if end < len(A.frames):
                    o = [off(A, i, p) for i in range(end, min(end + leave_rows, len(A.frames)))]
                    if not (o[0] >= leave_r * r or (o[0] > straight_r * r and max(o) >= leave_r * r)):
                        continue
                miss = max(off(B, i, p) for i in range(s0, s0 + window))
                if miss > on_line_r * r:
                    continue
                if end < len(A.frames):
                    at = {A.frames[i]: (A.x[i], A.y[i]) for i in range(end, len(A.frames))}
                    d = [np.hypot(at[B.frames[i]][0] - B.x[i], at[B.frames[i]][1] - B.y[i])
                         for i in range(s0, s0 + window) if B.frames[i] in at]
                    if not d or min(d) < apart_r * r:
                        continue
                if best is None or miss < best[0] - 1e-9:
                    best = (miss, a, end)
        if best is not None:
            used |= {best[1], b}
            joins.append((best[1], best[2], b, s0))
    out = {t.pid: (t.frames, t.x, t.y) for i, t in enumerate(tracks) if i not in used}
    extra = max(t.pid for t in tracks) + 1
    for a, end, b, s0 in joins:
        A, B = tracks[a], tracks[b]
        out[A.pid] = (A.frames[:end] + B.frames[s0:], A.x[:end] + B.x[s0:], A.y[:end] + B.y[s0:])
        rest = (A.frames[end:], A.x[end:], A.y[end:])
        if s0 == 0:
            if end < len(A.frames):
                out[B.pid] = rest
            continue
        head = (B.frames[:s0], B.x[:s0], B.y[:s0])
        if end < len(A.frames) and head[0][-1] < rest[0][0]:
            # B's part before its turn goes on with A's rest where B's last motion leads there
            k = rest[0][0] - head[0][-1]
            v = ((B.x[s0 - 1] - B.x[s0 - 2]) / (B.frames[s0 - 1] - B.frames[s0 - 2]),
                 (B.y[s0 - 1] - B.y[s0 - 2]) / (B.frames[s0 - 1] - B.frames[s0 - 2])) if s0 >= 2 else (0.0, 0.0)
            if np.hypot(B.x[s0 - 1] + v[0] * k - rest[1][0], B.y[s0 - 1] + v[1] * k - rest[2][0]) \
                    <= 0.5 * r + 0.5 * k * np.hypot(*v):
                out[B.pid] = tuple(h + q for h, q in zip(head, rest))
                continue
        out[B.pid] = head
        if end < len(A.frames):
            out[extra] = rest
            extra += 1
    return {p: (f, np.round(x, 6).tolist(), np.round(y, 6).tolist()) for p, (f, x, y) in out.items()}


def test_matches_the_rule_written_as_plain_loops(rng):
    joined = turned = 0
    for trial in range(30):
        tracks = []
        for k in range(3):  # scenes of turned tracks with jitter, times and places drawn at random
            f_turn = int(rng.integers(5, 9))
            a, b = _turn_case(rng, f_turn=f_turn, f_back=f_turn + int(rng.integers(1, 8)), n=20)
            if rng.random() < 0.5:
                # B was on another ball W (falling) before it came onto X's line
                w0 = rng.uniform(-30, 30, 2) + (160.0, 20.0)
                b = _track(b.pid, [(f, w0[0], w0[1] + 2.0 * f) for f in range(b.frames[0])]
                           + list(zip(b.frames, b.x, b.y)))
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
        assert _rows(rejoin_tracks(tracks, R, turns=False)) == _naive(tracks, R, turns=False), trial
        assert fast == slow, trial
        turned += sum(len(fast[p][0]) != len(next(t.frames for t in tracks if t.pid == p))
                      for p in fast if p < 100 and p % 10 == 1 and next(t.frames for t in tracks if t.pid == p)[0] == 0)
        joined += sum(fast[p][0] != next(t.frames for t in tracks if t.pid == p) for p in fast if p < 100)
    assert joined > 20 and turned > 5  # the trials do exercise joins, of turned tracks too


def _crossing(exchange=True, f_merge=(8, 12), n=22, shift=(0.0, 0.0), rng=None):
    """Ball X flies right at 3 px/frame past ball Z (almost still, behind it); their images are one
    in ``f_merge`` (one detection: X's track has it, Z's has none).  With ``exchange`` the tracks
    go on each with the other ball."""
    jit = (lambda: 0.0) if rng is None else (lambda: float(rng.normal(0, 0.05)))
    sx, sy = shift
    x = lambda f: (100.0 + 3.0 * f + sx + jit(), 50.0 + 0.5 * f + sy + jit())  # noqa: E731
    z = lambda f: (130.0 + 0.1 * f + sx + jit(), 55.0 + sy + jit())  # noqa: E731
    m0, m1 = f_merge
    a = _track(0, [(f, *x(f)) for f in range(m0)] + [(f, *((np.add(x(f), z(f))) / 2)) for f in range(m0, m1)]
               + [(f, *(z(f) if exchange else x(f))) for f in range(m1, n)])
    b = _track(1, [(f, *z(f)) for f in range(m0 - 1)] + [(f, *(x(f) if exchange else z(f))) for f in range(m1, n)])
    return a, b


def test_tracks_exchanged_at_a_crossing_get_their_balls_back():
    a, b = _crossing()
    out = _rows(swap_crossings([a, b], R))
    assert out[0][0] == list(range(22)) and np.allclose(out[0][1][12:], [100.0 + 3.0 * f for f in range(12, 22)])
    assert np.allclose(out[1][1][-10:], [130.0 + 0.1 * f for f in range(12, 22)])
    assert a.frames == list(range(22)) and a.x[-1] == 130.0 + 0.1 * 21  # inputs left alone
    # where each track goes on with its own ball nothing changes
    a, b = _crossing(exchange=False)
    assert _rows(swap_crossings([a, b], R)) == _rows([a, b])


def test_a_track_that_ends_in_the_contact_takes_the_other_ones_part_on_its_line():
    # both balls detected up to frame 9 (X passing Z, 0.35 radii apart), then X's track ends
    # and Z's track goes on with X
    x = lambda f: (100.0 + 3.0 * f, 50.0 + 0.5 * f)  # noqa: E731
    a = _track(0, [(f, *x(f)) for f in range(10)])
    b = _track(1, [(f, 130.0 + 0.1 * f, 55.0) for f in range(10)] + [(f, *x(f)) for f in range(10, 22)])
    out = _rows(swap_crossings([a, b], R))
    assert out[0][0] == list(range(22)) and np.allclose(out[0][1], [100.0 + 3.0 * f for f in range(22)])
    assert out[1][0] == list(range(10))


def test_each_crossing_of_a_scene_is_settled_as_it_would_be_alone(rng):
    changed = 0
    for trial in range(10):
        scene, alone = [], {}
        for k in range(4):
            pair = _crossing(exchange=bool(rng.integers(0, 2)), f_merge=(int(rng.integers(6, 9)), int(rng.integers(10, 14))),
                             shift=(200.0 * k, float(rng.uniform(-20, 20))), rng=rng)
            for i, t in enumerate(pair):
                t.pid = 2 * k + i
            alone.update(_rows(swap_crossings(list(pair), R)))
            scene += list(pair)
        got = _rows(swap_crossings(scene, R))
        assert got == alone, trial
        changed += sum(got[t.pid] != _rows([t])[t.pid] for t in scene)
    assert changed > 10


def test_a_track_turning_onto_the_line_of_one_that_left_it_takes_that_id():
    # X flies right; its track A turns at frame 6 onto ball Z; track B, on ball W until then,
    # comes onto X's line at frame 9 (the two tracks crossed): B's part from there is X's
    a, _ = _turn_case()
    w = [(f, 160.0, 20.0 + 1.0 * f) for f in range(9)]
    b = _track(1, w + [(f, 100.0 + 3.0 * f, 50.0) for f in range(9, 16)])
    out = _rows(rejoin_tracks([a, b], R))
    assert out[0][0] == list(range(6)) + list(range(9, 16))
    assert out[1][0] == list(range(9))  # B's own part (A's rest is elsewhere: not where W went)
    assert out[2][0] == list(range(6, 16))
    # without turns B is not tried there
    assert _rows(rejoin_tracks([a, b], R, turns=False)) == _rows([a, b])


def test_a_track_that_slows_onto_the_line_of_one_that_left_it_is_tried_from_there():
    # S rests at (100, 50); its track A goes away with a ball passing over it at frame 5; track B
    # comes in on another ball and slows onto S's place over two frames: from frame 10 it is S
    a = _track(0, [(f, 100.0, 50.0) for f in range(5)] + [(f, 100.0 + 4.0 * (f - 4), 50.0 + 3.0 * (f - 4)) for f in range(5, 16)])
    inbound = [(4, 76.0, 50.0), (5, 80.0, 50.0), (6, 84.0, 50.0), (7, 88.0, 50.0), (8, 95.0, 50.0), (9, 98.5, 50.0)]
    b = _track(1, inbound + [(f, 100.0, 50.0) for f in range(10, 16)])
    # (straight runs within 0.05 radii: the run from frame 9 is not one)
    out = _rows(rejoin_tracks([a, b], R, straight_r=0.05))
    assert out[0][0] == list(range(5)) + list(range(10, 16))
    # with only the detection just before looked at (1.5 px = 0.15 radii off), B is not tried there
    assert _rows(rejoin_tracks([a, b], R, straight_r=0.05, leave_rows=1)) == _rows([a, b])


def _bounce(f_hit=11, f_back=12, off=0.0, n=21):
    """Ball X flies right at 3 px/frame (track A, frames 0-9), bounces at ``f_hit`` out of sight
    and comes back on another straight path (track B from ``f_back``), ``off`` px off it."""
    hit = (100.0 + 3.0 * f_hit, 50.0)
    a = _track(0, [(f, 100.0 + 3.0 * f, 50.0) for f in range(10)])
    b = _track(1, [(f, hit[0] - 2.0 * (f - f_hit), hit[1] - 3.0 * (f - f_hit) + off) for f in range(f_back, n)])
    return a, b


def test_a_track_that_ends_is_joined_to_the_one_that_begins_where_their_paths_meet():
    a, b = _bounce()
    # another ball far off, flying all along: not a partner
    other = _track(2, [(f, 300.0, 300.0 - 2.0 * f) for f in range(21)])
    out = _rows(join_bounces([a, b, other], R))
    assert sorted(out) == [0, 2] and out[0][0] == list(range(10)) + list(range(12, 21))
    assert out[2] == _rows([other])[2]
    assert a.frames == list(range(10)) and b.frames == list(range(12, 21))  # inputs left alone
    # the paths 4 px (0.4 radii) apart where they come closest: not joined
    a, b = _bounce(off=4.0)
    assert _rows(join_bounces([a, b], R)) == _rows([a, b])
    # B begins more frames after A's end than the largest gap
    a, b = _bounce(f_hit=26, f_back=27, n=35)
    assert _rows(join_bounces([a, b], R)) == _rows([a, b])
    assert _rows(join_bounces([a, b], R, max_gap=20))[0][0] == list(range(10)) + list(range(27, 35))


def test_no_bounce_join_where_a_track_has_two_partners():
    a, b = _bounce()
    # a second track begins on a path through the same point: which one is X cannot be told
    c = _track(2, [(f, 133.0 + 1.0 * (f - 11), 50.0 + 3.0 * (f - 11)) for f in range(13, 21)])
    assert _rows(join_bounces([a, b, c], R)) == _rows([a, b, c])
