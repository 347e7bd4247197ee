"""Chamber mode: a track that begins on another track's straight path, where that track left it, takes its id.

In a chamber two balls one behind the other give one dark patch (backlit) or one
highlight, and the linker (:class:`tracking.link.Linker`) cannot tell which of the two
its track follows: a track ``A`` on ball ``X`` may go on with the ball that was hidden
behind ``X`` (or with a neighbour) while ``X`` itself is not detected, and when ``X`` is
found again a new track ``B`` begins on it.  Once the clip is tracked this shows in the
tracks: ``B``'s first detections lie on the straight line of ``A``'s detections before the
moment ``A`` turned away from that line, while ``A`` after it is somewhere else at the same
frames.  Then ``A``'s part up to the turn and ``B`` are one ball (``A``'s id), and ``A``'s
part after the turn is another (``B``'s id).

The tests, all in pixels of the image and radii of the ball (nothing tuned per clip):

- ``A``'s last ``window`` detections before the turn lie on a straight line (free flight:
  at a high-speed camera's frame rate gravity bends it by thousandths of a pixel), each
  within ``straight_r`` radii of it;
- ``A``'s next detection is at least ``leave_r`` radii off that line, or (a gradual turn:
  ``A`` follows a ball that drifts away from ``X``) it is off the line by more than
  ``straight_r`` and one of the next ``leave_rows`` is ``leave_r`` off; or ``A`` ends there;
- ``B`` begins at most ``max_gap`` frames after that last detection on the line, and its
  first ``window`` detections each lie within ``on_line_r`` radii of the line;
- in the frames where both have a detection among ``B``'s first ``window``, ``A`` is at
  least ``apart_r`` radii from ``B`` (two places at once: ``A`` follows another ball);
- a track ``A`` that ends on the line and a ``B`` that goes on along it are joined too.

Of several candidates the one whose line passes closest to ``B`` is taken; each track
takes part in one join at most, ``B``'s taken in the order they begin.

``B`` need not be new: a track that comes onto ``A``'s line from another ball (a straight
run of ``window`` detections whose previous detection lies ``leave_r`` off the run's line)
is tried as well; ``B``'s part before it keeps ``B``'s id, and goes on with ``A``'s part
after the turn where that lies where ``B``'s motion leads (the two balls crossed).

:func:`swap_crossings` then exchanges the parts of two tracks after a contact (their
centres within a radius: one image for two balls) where the straight paths on either side
say that each track went on with the other ball, and :func:`join_bounces` joins a track that
ends to the one track that begins where the two straight paths meet (a ball that bounced
while out of sight).
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from .link import Track

#: Detections per straight segment (before the turn, and at ``B``'s start).
_WINDOW = 4
#: Largest frames from ``A``'s last detection on the line to ``B``'s first.
_MAX_GAP = 15
#: Each of the segment's detections within this distance [radii] of its line.
_STRAIGHT_R = 0.1
#: ``A``'s next detection at least this far [radii] off the line: it turned away.
_LEAVE_R = 0.3
#: ... or the next detection more than ``_STRAIGHT_R`` off and one of the next this many ``_LEAVE_R`` off.
_LEAVE_ROWS = 2
#: ``B``'s first detections each within this distance [radii] of the line.
_ON_LINE_R = 0.15
#: ``A`` at least this far [radii] from ``B`` where both are detected in ``B``'s first frames.
_APART_R = 0.6


def _segments(f, x, y, tid, window):
    """Least-squares lines through every run of ``window`` consecutive detections of each track.

    ``f, x, y`` are all tracks' detections end to end (shape ``(n,)``), ``tid`` the track of
    each.  Returns, per run: ``start`` (its first row), the line at its last frame
    ``(x0, y0)``, its velocity ``(vx, vy)`` [px/frame] and the largest distance [px] of
    the run's detections from it.
    """
    n = len(f) - window + 1
    if n <= 0:
        return (np.zeros(0, np.int64),) + tuple(np.zeros(0) for _ in range(5))
    start = np.nonzero(tid[window - 1:] == tid[:n])[0]
    idx = start[:, None] + np.arange(window)[None, :]
    ff, xx, yy = f[idx], x[idx], y[idx]
    t = ff - ff[:, -1:]
    tm = t.mean(axis=1, keepdims=True)
    dt = t - tm
    den = (dt * dt).sum(axis=1)
    vx = (dt * (xx - xx.mean(axis=1, keepdims=True))).sum(axis=1) / den
    vy = (dt * (yy - yy.mean(axis=1, keepdims=True))).sum(axis=1) / den
    x0 = xx.mean(axis=1) - vx * tm[:, 0]
    y0 = yy.mean(axis=1) - vy * tm[:, 0]
    res = np.hypot(xx - (x0[:, None] + vx[:, None] * t), yy - (y0[:, None] + vy[:, None] * t)).max(axis=1)
    return start, x0, y0, vx, vy, res


def rejoin_tracks(tracks, r_px: float, window: int = _WINDOW, max_gap: int = _MAX_GAP,
                  straight_r: float = _STRAIGHT_R, leave_r: float = _LEAVE_R, on_line_r: float = _ON_LINE_R,
                  apart_r: float = _APART_R, leave_rows: int = _LEAVE_ROWS, turns: bool = True) -> list:
    """Tracks with each ball's later track joined to the part of another that followed it (module notes).

    Parameters
    ----------
    tracks : list of :class:`tracking.link.Track`
        Linked tracks, detections only (before gaps are filled; left unchanged).
    r_px : float
        Ball radius [px].
    window, max_gap, leave_rows : int
        Detections per straight segment; largest frames from the segment's end to ``B``'s
        start; detections after the segment within which a gradual turn leaves the line.
    straight_r, leave_r, on_line_r, apart_r : float
        The distances of the module notes [radii].

    Returns
    -------
    list of Track
        The tracks not joined, in their order, then per join the joined track (``A``'s
        ``pid``: ``A``'s detections up to the turn, then ``B``'s) and ``A``'s rest (``B``'s
        ``pid``), if any.
    """
    if not tracks:
        return []
    cols = [(np.asarray(t.frames, np.float64), np.asarray(t.x, np.float64), np.asarray(t.y, np.float64))
            for t in tracks]
    first = np.array([c[0][0] for c in cols])
    # every track's straight runs of `window` detections whose next detection (if any) is off the line
    lens = np.fromiter((len(c[0]) for c in cols), np.int64, len(cols))
    tid = np.repeat(np.arange(len(cols)), lens)
    f_all, x_all, y_all = (np.concatenate([c[k] for c in cols]) for k in range(3))
    offs = np.concatenate([[0], np.cumsum(lens)])
    st, x0, y0, vx, vy, res = _segments(f_all, x_all, y_all, tid, window)
    last = st + window - 1
    ok = (res <= straight_r * r_px) & (f_all[last] - f_all[st] <= 2 * window)
    nxt = np.minimum(last + 1, len(f_all) - 1)
    has_next = (last + 1 < len(f_all)) & (tid[nxt] == tid[last])
    dtn = f_all[nxt] - f_all[last]
    off = np.hypot(x_all[nxt] - (x0 + vx * dtn), y_all[nxt] - (y0 + vy * dtn))
    leave = off >= leave_r * r_px
    if leave_rows > 1:
        # a gradual turn: off the line from the next detection on, by leave_r within leave_rows
        far = np.zeros(len(st), bool)
        for j in range(1, leave_rows + 1):
            q = np.minimum(last + j, len(f_all) - 1)
            same = (last + j < len(f_all)) & (tid[q] == tid[last])
            dq = f_all[q] - f_all[last]
            far |= same & (np.hypot(x_all[q] - (x0 + vx * dq), y_all[q] - (y0 + vy * dq)) >= leave_r * r_px)
        leave |= far & (off > straight_r * r_px)
    ok &= ~has_next | leave
    k = np.nonzero(ok)[0]
    # rows: track, row index after the run (in the track), frame of its last detection, line, velocity
    W = np.column_stack([tid[last[k]], last[k] + 1 - offs[tid[last[k]]], f_all[last[k]], x0[k], y0[k], vx[k], vy[k]])
    # ordered by the frame of their last detection: each B looks at the runs ending just before it
    W = W[np.argsort(W[:, 2], kind="stable")]
    used = np.zeros(len(tracks), bool)
    joins = []
    start0 = first.min()
    for b, s0 in _entries(st, x0, y0, vx, vy, res, f_all, x_all, y_all, tid, offs, first, window,
                          straight_r * r_px, leave_r * r_px, leave_rows, turns):
        fb, xb, yb = cols[b]
        if used[b] or len(fb) < s0 + window or (s0 == 0 and fb[0] == start0):
            continue
        b0 = fb[s0]
        lo, hi = np.searchsorted(W[:, 2], [b0 - max_gap, b0], side="left")
        cand = W[lo:hi]
        ia = cand[:, 0].astype(np.int64)
        cand = cand[(ia != b) & (first[ia] < b0 - window) & ~used[ia]]
        if len(cand) == 0:
            continue
        fq, xq, yq = fb[s0:s0 + window], xb[s0:s0 + window], yb[s0:s0 + window]
        t = fq[None, :] - cand[:, 2:3]
        miss = np.hypot(cand[:, 3:4] + cand[:, 5:6] * t - xq[None, :], cand[:, 4:5] + cand[:, 6:7] * t - yq[None, :]).max(axis=1)
        best = None
        for j in np.argsort(miss, kind="stable").tolist():
            if miss[j] > on_line_r * r_px:
                break
            a, end = int(cand[j, 0]), int(cand[j, 1])
            fa, xa, ya = cols[a]
            if end < len(fa):
                # A went on: at B's first frames it must be elsewhere (and be there at all)
                both, ia, ib = np.intersect1d(fa[end:], fq, return_indices=True)
                if len(both) == 0 or np.hypot(xa[end:][ia] - xq[ib], ya[end:][ia] - yq[ib]).min() < apart_r * r_px:
                    continue
            best = (a, end)
            break
        if best is None:
            continue
        a, end = best
        used[a] = used[b] = True
        joins.append((a, end, b, s0))
    out = [t for t, u in zip(tracks, used) if not u]
    next_pid = max(t.pid for t in tracks) + 1
    for a, end, b, s0 in joins:
        A, B = tracks[a], tracks[b]
        out.append(_piece(A, A.pid, A, 0, end, B, s0, len(B.frames), B.params))
        if s0 == 0:
            if end < len(A.frames):
                out.append(_piece(A, B.pid, A, end, len(A.frames), None, 0, 0, A.params))
            continue
        # B turned onto A's line from another ball: B's part before the turn keeps B's id and
        # takes A's part after the turn where that goes on from it (the two balls crossed)
        if end < len(A.frames) and B.frames[s0 - 1] < A.frames[end] and _goes_on(B, s0, A, end, r_px):
            out.append(_piece(A, B.pid, B, 0, s0, A, end, len(A.frames), A.params))
            continue
        out.append(_piece(A, B.pid, B, 0, s0, None, 0, 0, B.params))
        if end < len(A.frames):
            out.append(_piece(A, next_pid, A, end, len(A.frames), None, 0, 0, A.params))
            next_pid += 1
    return out


def _piece(like, pid, P, p0, p1, Q, q0, q1, params):
    """A track ``pid`` of rows ``p0:p1`` of ``P`` then rows ``q0:q1`` of ``Q`` (None: none)."""
    t = Track(pid=pid, s=like.s, model=like.model, bg=like.bg, params=params)
    t.frames, t.x, t.y, t.r = (list(P.frames[p0:p1]), list(P.x[p0:p1]), list(P.y[p0:p1]), list(P.r[p0:p1]))
    if Q is not None:
        t.frames += Q.frames[q0:q1]
        t.x += Q.x[q0:q1]
        t.y += Q.y[q0:q1]
        t.r += Q.r[q0:q1]
    return t


def _goes_on(B, s0, A, end, r_px):
    """Whether ``A``'s detection ``end`` lies where ``B``'s motion before its row ``s0`` leads.

    Within half a radius plus half the distance ``B`` travels at its last speed (from its
    last two detections before ``s0``; a track seen once there: not moving) in the frames between.
    """
    k = A.frames[end] - B.frames[s0 - 1]
    vx = vy = 0.0
    if s0 >= 2:
        dt = B.frames[s0 - 1] - B.frames[s0 - 2]
        vx, vy = (B.x[s0 - 1] - B.x[s0 - 2]) / dt, (B.y[s0 - 1] - B.y[s0 - 2]) / dt
    miss = np.hypot(B.x[s0 - 1] + vx * k - A.x[end], B.y[s0 - 1] + vy * k - A.y[end])
    return bool(miss <= 0.5 * r_px + 0.5 * k * np.hypot(vx, vy))


def _entries(st, x0, y0, vx, vy, res, f, x, y, tid, offs, first, window, straight_px, leave_px, leave_rows, turns):
    """Where a track ``B`` may begin on another's line: ``(b, row)`` pairs, ordered by their frame.

    Every track's first row; with ``turns``, also each row that begins a straight run of
    ``window`` detections (each within ``straight_px`` of its line) while the detection before
    lies at least ``leave_px`` off that line (the track came onto it from another ball), or
    more than ``straight_px`` off it with one of the ``leave_rows`` before at least ``leave_px``
    off (a gradual turn onto it, as ``A``'s turn away is found).
    """
    out = [(float(first[b]), b, 0) for b in range(len(first))]
    if turns:
        prev = st - 1
        ok = (prev >= 0) & (res <= straight_px)
        ok &= tid[np.maximum(prev, 0)] == tid[st]
        last = st + window - 1
        ok &= f[last] - f[st] <= 2 * window
        k = np.nonzero(ok)[0]

        def back(j):
            # distance of the detection j rows before the run from the run's line (inf: another track's)
            q = st[k] - j
            same = (q >= 0) & (tid[np.maximum(q, 0)] == tid[st[k]])
            q = np.maximum(q, 0)
            dq = f[q] - f[last[k]]
            return np.where(same, np.hypot(x[q] - (x0[k] + vx[k] * dq), y[q] - (y0[k] + vy[k] * dq)), -np.inf)

        b1 = back(1)
        came = b1 >= leave_px
        # a gradual turn onto the line: the detection before off it, one of the leave_rows before far off
        far = np.zeros(len(k), bool)
        for j in range(1, leave_rows + 1):
            far |= back(j) >= leave_px
        came |= far & (b1 > straight_px)
        k = k[came]
        out += [(float(f[st[j]]), int(tid[st[j]]), int(st[j] - offs[tid[st[j]]])) for j in k.tolist()]
    out.sort(key=lambda e: (e[0], e[2] > 0, e[1]))
    return [(b, s0) for _, b, s0 in out]



#: :func:`swap_crossings`: two tracks are in contact where their centres are closer than this [radii] ...
_CONTACT_R = 1.0
#: ... in frames at most this many apart (one contact), and a contact lasts at most this many frames.
_CONTACT_GAP = 6
_CONTACT_MAX = 15
#: A track's part before (after) a contact joins one after (before) it where the line through
#: the last (first) ``_WINDOW`` detections of each passes the other's within this mean distance [radii] ...
_JOIN_R = 0.3
#: The parts are cut after the contact's last frame where the two are closer than this [radii]
#: or one has no detection (one detection for two balls), else after the two are closest.
_MERGED_R = 0.3
#: ... and the two parts' tails exchanged only where that is less than this fraction of the cost as they are.
_SWAP_RATIO = 0.5


def _line_miss(fh, xh, yh, ft, xt, yt):
    """Mean distance [px] of ``(ft, xt, yt)`` from the least-squares line through ``(fh, xh, yh)``.

    Plain Python floats (lists of a few rows: numpy's calls would cost more than the sums).
    """
    n = len(fh)
    fm, xm, ym = sum(fh) / n, sum(xh) / n, sum(yh) / n
    den = sum((f - fm) ** 2 for f in fh)
    vx = sum((f - fm) * (x - xm) for f, x in zip(fh, xh)) / den
    vy = sum((f - fm) * (y - ym) for f, y in zip(fh, yh)) / den
    return sum(math.hypot(xm + vx * (f - fm) - x, ym + vy * (f - fm) - y) for f, x, y in zip(ft, xt, yt)) / len(ft)


def _merged_until(ca, cb, c0, c1, merged_px):
    """The last frame in ``c0 .. c1`` where tracks ``ca``, ``cb`` (rows ``f, x, y``) look merged (see ``_MERGED_R``)."""
    pa = {f: (x, y) for f, x, y in zip(*(v.tolist() for v in ca)) if c0 <= f <= c1}
    pb = {f: (x, y) for f, x, y in zip(*(v.tolist() for v in cb)) if c0 <= f <= c1}
    best, best_d, last = c0, np.inf, None
    for f in np.arange(c0, c1 + 1).tolist():
        if f not in pa or f not in pb:
            last = f
            continue
        d = float(np.hypot(pa[f][0] - pb[f][0], pa[f][1] - pb[f][1]))
        if d < merged_px:
            last = f
        if d < best_d:
            best, best_d = f, d
    return last if last is not None else best


def _join_cost(head, tail):
    """How badly a head and a tail (rows ``f, x, y``) continue one straight path [px]; 0 without a tail."""
    if tail is None:
        return 0.0
    return max(_line_miss(*head, *tail), _line_miss(*tail, *head))


def swap_crossings(tracks, r_px: float, window: int = _WINDOW, contact_r: float = _CONTACT_R,
                   contact_gap: int = _CONTACT_GAP, contact_max: int = _CONTACT_MAX, join_r: float = _JOIN_R,
                   ratio: float = _SWAP_RATIO, merged_r: float = _MERGED_R, extend: bool = True) -> list:
    """Tracks whose parts after a contact are exchanged where each goes on the other's straight path.

    Two balls whose images overlap (one in front of the other) leave one detection for two
    tracks, and the linker may send each track on with the other ball.  For every contact of
    two tracks (their centres closer than ``contact_r`` radii, in frames at most
    ``contact_gap`` apart, lasting fewer than ``contact_max`` frames), in time order, the
    lines through each track's last ``window`` detections before the contact and its first
    ``window`` after it are compared (the contact's own detections, of the merged image, are
    left out).  Where one track's part before joins the other's part after on one line
    within ``join_r`` radii (mean distance, either part's line against the other's rows) and
    that join misses by less than ``ratio`` times each track's own join, the parts after the
    last merged frame (see ``merged_r``) are exchanged; where one track ends in the contact,
    its part after is empty.  Nothing else is used: no image, no radius (the balls of an
    orthographic view all look alike in size).

    Parameters
    ----------
    tracks : list of :class:`tracking.link.Track`
        Linked tracks (left unchanged).
    r_px : float
        Ball radius [px].
    window : int
    contact_r, join_r, ratio, merged_r : float
    contact_gap, contact_max : int
        See above and the module's constants.

    Returns
    -------
    list of Track
        The tracks in their order, those exchanged replaced by their new versions (same ``pid``).
    """
    from scipy.spatial import cKDTree

    if len(tracks) < 2:
        return list(tracks)
    cols = [(np.asarray(t.frames, np.float64), np.asarray(t.x, np.float64), np.asarray(t.y, np.float64))
            for t in tracks]
    f = np.concatenate([c[0] for c in cols])
    xy = np.column_stack([np.concatenate([c[1] for c in cols]), np.concatenate([c[2] for c in cols])])
    tid = np.repeat(np.arange(len(cols)), [len(c[0]) for c in cols])
    # the pairs of detections of one frame closer than contact_r radii: one search over all frames,
    # the frames spread along a third axis farther apart than that
    sep = 2.0 * contact_r * r_px
    pts = np.column_stack([xy, f * sep])
    ij = cKDTree(pts).query_pairs(contact_r * r_px, output_type="ndarray")
    ta, tb = np.minimum(tid[ij[:, 0]], tid[ij[:, 1]]), np.maximum(tid[ij[:, 0]], tid[ij[:, 1]])
    close = {}
    for a, b, fr in zip(ta.tolist(), tb.tolist(), f[ij[:, 0]].tolist()):
        if a != b:
            close.setdefault((a, b), []).append(fr)
    contacts = []
    for (a, b), frames in close.items():
        frames = np.sort(np.asarray(frames))
        cuts = np.nonzero(np.diff(frames) > contact_gap)[0] + 1
        contacts += [(float(g[-1]), float(g[0]), a, b) for g in np.split(frames, cuts) if g[-1] - g[0] < contact_max]
    # in time order; an exchange moves the rows after it, so later contacts are of the tracks now holding them
    contacts.sort()
    out = list(tracks)
    fsets = [set(t.frames) for t in tracks]
    swaps = []

    def holder(k, frame):
        for c, a, b in swaps:
            if frame > c and k in (a, b):
                k = b if k == a else a
        return k

    for c1, c0, a, b in contacts:
        a, b = holder(a, c0), holder(b, c0)
        if (a, b) != (holder(a, c1), holder(b, c1)) or a == b:
            continue  # an earlier exchange within this contact
        if extend:
            # the contact goes on over the frames next to it where one of the two has no detection
            fa, fb = cols[a][0], cols[b][0]
            both = fsets[a] & fsets[b]
            lo, hi = max(fa[0], fb[0]), min(fa[-1], fb[-1])
            while c0 - 1 >= lo and c0 - 1 not in both and c1 - c0 < contact_max:
                c0 -= 1
            while c1 + 1 <= hi and c1 + 1 not in both and c1 - c0 < contact_max:
                c1 += 1
        heads, tails = [], []
        for k in (a, b):
            fk, xk, yk = cols[k]
            i0 = np.searchsorted(fk, c0, side="left")
            i1 = np.searchsorted(fk, c1, side="right")
            h = slice(i0 - window, i0) if i0 >= window else None
            n_after = len(fk) - i1
            tl = slice(i1, i1 + window) if n_after >= window else None
            if h is None or (tl is None and n_after > 0) or fk[i0 - 1] < c0 - 2 * window:
                break
            heads.append((fk[h].tolist(), xk[h].tolist(), yk[h].tolist()))
            tails.append(None if tl is None else (fk[tl].tolist(), xk[tl].tolist(), yk[tl].tolist()))
        if len(heads) < 2 or (tails[0] is None and tails[1] is None):
            continue
        # one sure join across decides: it lies on a line, and neither track as it is does
        # (each own join costs more than 1 / ratio times it; a track without a part after: none)
        own = min(_join_cost(heads[k], tails[k]) if tails[k] is not None else np.inf for k in (0, 1))
        best = min(_join_cost(heads[0], tails[1]) if tails[1] is not None else np.inf,
                   _join_cost(heads[1], tails[0]) if tails[0] is not None else np.inf)
        ok = best <= join_r * r_px and best < ratio * own
        if not ok:
            continue
        A, B = out[a], out[b]
        cut = _merged_until(cols[a], cols[b], c0, c1, merged_r * r_px)
        ea = int(np.searchsorted(cols[a][0], cut, side="right"))
        eb = int(np.searchsorted(cols[b][0], cut, side="right"))
        out[a] = _piece(A, A.pid, A, 0, ea, B, eb, len(B.frames), B.params)
        out[b] = _piece(B, B.pid, B, 0, eb, A, ea, len(A.frames), A.params)
        for k in (a, b):
            cols[k] = tuple(np.asarray(v, np.float64) for v in (out[k].frames, out[k].x, out[k].y))
            fsets[k] = set(out[k].frames)
        swaps.append((cut, a, b))
    return out



#: :func:`join_bounces`: the lines of a track's end and of a later track's start meet within this distance [radii].
_MEET_R = 0.3


def _fit_line(f, x, y):
    """Least-squares line through rows ``f, x, y`` (arrays): ``(fm, xm, ym, vx, vy, largest residual [px])``."""
    fm, xm, ym = f.mean(), x.mean(), y.mean()
    t = f - fm
    den = (t * t).sum()
    vx, vy = (t * (x - xm)).sum() / den, (t * (y - ym)).sum() / den
    return fm, xm, ym, vx, vy, float(np.hypot(xm + vx * t - x, ym + vy * t - y).max())


def join_bounces(tracks, r_px: float, window: int = _WINDOW, max_gap: int = _MAX_GAP, straight_r: float = _STRAIGHT_R,
                 meet_r: float = _MEET_R) -> list:
    """Tracks with a track that ends joined to one that begins where its ball bounced out of sight.

    A ball that hits another while hidden behind it comes out on another straight path, too far
    from its track's prediction for the linker: a new track begins.  A track ``A`` that ends before
    the clip does and a track ``B`` that begins at most ``max_gap`` frames later are joined where
    the lines through ``A``'s last and ``B``'s first ``window`` detections (each straight within
    ``straight_r`` radii) pass within ``meet_r`` radii of each other at a frame from ``A``'s last
    detection to ``B``'s first (the bounce), and each is the only such partner of the other.

    Parameters
    ----------
    tracks : list of :class:`tracking.link.Track`
        Linked tracks (left unchanged).
    r_px : float
        Ball radius [px].
    window, max_gap : int
    straight_r, meet_r : float
        See above.

    Returns
    -------
    list of Track
        The tracks in their order, each joined ``A`` replaced by ``A`` then ``B`` (``A``'s
        ``pid``), its ``B`` left out.
    """
    if len(tracks) < 2:
        return list(tracks)
    f_lo = min(t.frames[0] for t in tracks)
    f_hi = max(t.frames[-1] for t in tracks)
    ends, starts = [], []
    for i, t in enumerate(tracks):
        if len(t.frames) < window:
            continue
        if t.frames[-1] < f_hi:
            s = slice(len(t.frames) - window, len(t.frames))
            ln = _fit_line(*(np.asarray(v[s], np.float64) for v in (t.frames, t.x, t.y)))
            if ln[5] <= straight_r * r_px and t.frames[-1] - t.frames[-window] <= 2 * window:
                ends.append((i, t.frames[-1], ln))
        if t.frames[0] > f_lo:
            s = slice(0, window)
            ln = _fit_line(*(np.asarray(v[s], np.float64) for v in (t.frames, t.x, t.y)))
            if ln[5] <= straight_r * r_px and t.frames[window - 1] - t.frames[0] <= 2 * window:
                starts.append((i, t.frames[0], ln))
    starts.sort(key=lambda e: e[1])
    first = [e[1] for e in starts]
    pairs = []
    for a, fa, la in ends:
        for b, fb, lb in starts[bisect.bisect_left(first, fa + 1):bisect.bisect_right(first, fa + max_gap)]:
            if a == b:
                continue
            k = np.arange(fa, fb + 1, dtype=np.float64)
            d = np.hypot(la[1] + la[3] * (k - la[0]) - lb[1] - lb[3] * (k - lb[0]),
                         la[2] + la[4] * (k - la[0]) - lb[2] - lb[4] * (k - lb[0]))
            if d.min() <= meet_r * r_px:
                pairs.append((a, b))
    n_a, n_b = {}, {}
    for a, b in pairs:
        n_a[a] = n_a.get(a, 0) + 1
        n_b[b] = n_b.get(b, 0) + 1
    out = list(tracks)
    gone = set()
    for a, b in pairs:
        if n_a[a] == 1 and n_b[b] == 1:
            A, B = tracks[a], tracks[b]
            out[a] = _piece(A, A.pid, A, 0, len(A.frames), B, 0, len(B.frames), B.params)
            gone.add(b)
    return [t for i, t in enumerate(out) if i not in gone]


__all__ = ["rejoin_tracks", "swap_crossings", "join_bounces"]
