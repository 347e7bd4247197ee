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
"""

from __future__ import annotations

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
                  apart_r: float = _APART_R, leave_rows: int = _LEAVE_ROWS) -> list:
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
    for b in np.argsort(first, kind="stable").tolist():
        fb, xb, yb = cols[b]
        if used[b] or len(fb) < window or fb[0] == start0:
            continue
        b0 = fb[0]
        lo, hi = np.searchsorted(W[:, 2], [b0 - max_gap, b0], side="left")
        cand = W[lo:hi]
        ia = cand[:, 0].astype(np.int64)
        cand = cand[(ia != b) & (first[ia] < b0 - window) & ~used[ia]]
        if len(cand) == 0:
            continue
        fq, xq, yq = fb[:window], xb[:window], yb[:window]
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
        joins.append((a, end, b))
    out = [t for t, u in zip(tracks, used) if not u]
    for a, end, b in joins:
        A, B = tracks[a], tracks[b]
        joined = Track(pid=A.pid, s=A.s, model=A.model, bg=A.bg, params=B.params)
        joined.frames, joined.x, joined.y, joined.r = (A.frames[:end] + B.frames, A.x[:end] + B.x,
                                                       A.y[:end] + B.y, A.r[:end] + B.r)
        out.append(joined)
        if end < len(A.frames):
            rest = Track(pid=B.pid, s=A.s, model=A.model, bg=A.bg, params=A.params)
            rest.frames, rest.x, rest.y, rest.r = A.frames[end:], A.x[end:], A.y[end:], A.r[end:]
            out.append(rest)
    return out


__all__ = ["rejoin_tracks"]
