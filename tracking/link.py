"""Linking detections into tracks: motion model, gating, optimal assignment.

Motion model: free flight with a constant acceleration (gravity, in px per
frame squared, known from the calibration or estimated from the tracks), so
the next position is ``p1 + v1 k + a k^2 / 2`` from the last detection ``p1``
``k`` frames ago, with ``v1`` from the last two detections.  Only the last two
detections are used, so one frame after a bounce (a sudden velocity change)
the prediction is good again; a bounce itself is absorbed by the gate.

Assignment between predicted tracks and new detections minimises the total
squared distance (``scipy.optimize.linear_sum_assignment``) among pairs
within the gate; a track may go unmatched for up to ``max_gap`` frames (a ball
hidden behind a blade, a missed detection) and keeps its id when it is found
again near its predicted position.
"""

from __future__ import annotations

import math
from itertools import chain
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Track:
    """State of one track while linking (positions in px, frames as indices)."""

    pid: int
    frames: list = field(default_factory=list)
    x: list = field(default_factory=list)
    y: list = field(default_factory=list)
    r: list = field(default_factory=list)
    s: float = 0.7
    misses: int = 0
    model: str = "flat"
    bg: float | None = None
    uncertain: int = 0
    params: np.ndarray | None = None
    #: per row, whether it was filled in a bridged gap (:mod:`tracking.chamber_gaps`) rather than
    #: detected; None = every row is a detection
    filled: list | None = None
    _r_anchor: float | None = None

    def filled_flags(self) -> list:
        """Per row, whether it was filled in a bridged gap (True) or detected (False)."""
        return self.filled if self.filled is not None else [False] * len(self.frames)

    def add(self, frame: int, x: float, y: float, r: float) -> None:
        self.frames.append(frame)
        self.x.append(x)
        self.y.append(y)
        self.r.append(r)
        self.misses = 0

    @property
    def radius(self) -> float:
        """The ball's radius [px]: median of the first 15 detections once there are 5.

        Anchored early so that a run of poor fits cannot walk it away.
        """
        if self._r_anchor is not None:
            return self._r_anchor
        if len(self.r) >= 15:
            self._r_anchor = float(np.median(self.r[:15]))
            return self._r_anchor
        if len(self.r) >= 5:
            return float(np.median(self.r[:15]))
        return float(np.median(self.r))

    def velocity(self, accel=(0.0, 0.0)) -> tuple[float, float]:
        """Velocity at the last detection [px/frame] from the last two detections."""
        if len(self.frames) < 2:
            return 0.0, 0.0
        dt = self.frames[-1] - self.frames[-2]
        vx = (self.x[-1] - self.x[-2]) / dt + accel[0] * dt / 2.0
        vy = (self.y[-1] - self.y[-2]) / dt + accel[1] * dt / 2.0
        return vx, vy

    def predict(self, frame: int, accel=(0.0, 0.0)) -> tuple[float, float]:
        """Predicted centre [px] at ``frame`` under constant acceleration ``accel`` [px/frame^2]."""
        k = frame - self.frames[-1]
        if len(self.frames) < 2:
            return self.x[-1], self.y[-1]
        vx, vy = self.velocity(accel)
        return (self.x[-1] + vx * k + 0.5 * accel[0] * k * k,
                self.y[-1] + vy * k + 0.5 * accel[1] * k * k)


#: Up to this many detections (the last 60 of each track) the gravity estimate runs in plain
#: Python floats (a drop test's few tracks: about a tenth of the numpy calls' cost); above it
#: in numpy (a chamber's hundreds of tracks).  Both give the same numbers bit for bit.
_ACCEL_PLAIN_MAX = 400


def estimate_accel(tracks, min_points: int = 6) -> tuple[float, float] | None:
    """Median second difference over consecutive detections of all tracks [px/frame^2].

    Second differences across a bounce are outliers; the median ignores them.
    Returns None when there are too few.
    """
    tails = [t for t in tracks if len(t.frames) >= 3]
    if not tails:
        return None
    if sum(min(len(t.frames), 60) for t in tails) <= _ACCEL_PLAIN_MAX:
        return _accel_plain(tails, min_points)
    return _accel_arrays(tails, min_points)


def _accel_arrays(tails, min_points):
    """:func:`estimate_accel` of tracks of 3 detections or more, in numpy."""
    # every track's last 60 detections end to end, in one array per column (one pass of
    # numpy over all tracks instead of several per track; the same differences)
    lens = np.fromiter((min(len(t.frames), 60) for t in tails), np.int64, len(tails))
    tot = int(lens.sum())
    f = np.fromiter(chain.from_iterable(t.frames[-60:] for t in tails), np.float64, tot)
    x = np.fromiter(chain.from_iterable(t.x[-60:] for t in tails), np.float64, tot)
    y = np.fromiter(chain.from_iterable(t.y[-60:] for t in tails), np.float64, tot)
    tid = np.repeat(np.arange(len(tails)), lens)
    ok = (f[2:] - f[1:-1] == 1) & (f[1:-1] - f[:-2] == 1) & (tid[2:] == tid[:-2])
    ax = (x[2:] - 2 * x[1:-1] + x[:-2])[ok]
    ay = (y[2:] - 2 * y[1:-1] + y[:-2])[ok]
    if len(ax) < min_points:
        return None
    return float(np.median(ax)), float(np.median(ay))


def _median_sorted(v):
    """Median of a sorted list as numpy's: the middle value, or the mean of the two middle ones."""
    m = len(v)
    return v[m // 2] if m % 2 else (v[m // 2 - 1] + v[m // 2]) / 2


def _accel_plain(tails, min_points):
    """:func:`estimate_accel` of tracks of 3 detections or more, in plain Python floats."""
    ax, ay = [], []
    for t in tails:
        f, x, y = t.frames[-60:], t.x[-60:], t.y[-60:]
        for k in range(len(f) - 2):
            if f[k + 2] - f[k + 1] == 1 and f[k + 1] - f[k] == 1:
                ax.append(x[k + 2] - 2 * x[k + 1] + x[k])
                ay.append(y[k + 2] - 2 * y[k + 1] + y[k])
    if len(ax) < min_points:
        return None
    ax.sort()
    ay.sort()
    return float(_median_sorted(ax)), float(_median_sorted(ay))


def assign(pred: np.ndarray, det: np.ndarray, gate: np.ndarray):
    """Optimal one-to-one matching of predictions to detections within per-track gates.

    Parameters
    ----------
    pred : ndarray, shape (m, 2)
        Predicted positions [px].
    det : ndarray, shape (n, 2)
        Detected positions [px].
    gate : ndarray, shape (m,)
        Largest distance [px] at which track i may take a detection.

    Returns
    -------
    list of (i, j)
        Matched track and detection indices.
    """
    from scipy.optimize import linear_sum_assignment

    if len(pred) == 0 or len(det) == 0:
        return []
    # written out per axis: a sum over a trailing axis of length 2 costs ten times more
    d2 = (pred[:, 0:1] - det[None, :, 0]) ** 2 + (pred[:, 1:2] - det[None, :, 1]) ** 2
    allowed = d2 <= (gate[:, None] ** 2)
    if not allowed.any():
        return []
    big = 1e12
    # a track with a single detection in reach that no other track can reach is matched
    # to it in every optimal assignment: only the rest need the assignment solver
    n_row = allowed.sum(axis=1)
    n_col = allowed.sum(axis=0)
    single = np.nonzero(n_row == 1)[0]
    j_single = allowed[single].argmax(axis=1)
    mutual = n_col[j_single] == 1
    pairs = list(zip(single[mutual].tolist(), j_single[mutual].tolist()))
    row_left = n_row > 0
    row_left[single[mutual]] = False
    col_left = n_col > 0
    col_left[j_single[mutual]] = False
    rows = np.nonzero(row_left)[0]
    cols = np.nonzero(col_left)[0]
    if len(rows) and len(cols):
        sub = np.where(allowed[np.ix_(rows, cols)], d2[np.ix_(rows, cols)], big)
        ri, ci = linear_sum_assignment(sub)
        pairs += [(int(rows[a]), int(cols[b])) for a, b in zip(ri, ci) if sub[a, b] < big]
    pairs.sort()
    return pairs


class Linker:
    """Frame-by-frame linker with gap bridging; see the module notes.

    Parameters
    ----------
    gate_px : float
        Base gate [px]; a track's gate is ``gate_px + gate_speed * |v|``.
    gate_speed : float
        Gate growth with the track's speed [px per px/frame].
    max_gap : int
        Frames a track may go undetected and still continue.
    accel : (ax, ay) or None
        Acceleration [px/frame^2]; None: estimated from the tracks as they grow.
    gate_new_px : float, optional
        Gate [px per frame of gap] of a track seen only once (its speed is
        unknown); default ``gate_px``.
    pass_px : float, optional
        A moving track may also go undetected for as many frames as it takes
        to travel this far [px] at its last speed (a ball passing behind
        another), up to ``max_gap_long`` frames (not a track seen once: its
        speed is not known); None: only ``max_gap``.
    max_gap_long : int
        See ``pass_px``.
    young_max_gap : int, optional
        Frames a track seen only once may go undetected and still continue;
        None: ``max_gap``, as any other.  Its speed is not known, so its gate
        grows by ``gate_new_px`` per frame of gap (after three frames it takes
        a detection several radii away, a neighbour's as likely as its own).
    fit_points : int
        The velocity of a track with at least three detections is the slope of a
        straight line fitted to its last ``fit_points`` detections (after the
        known acceleration is taken out; see :meth:`_fit_velocity`); 2 (default):
        from the last two, as :meth:`Track.velocity`.
    """

    def __init__(self, gate_px: float, gate_speed: float = 1.0, max_gap: int = 5, accel=None,
                 gate_new_px: float | None = None, pass_px: float | None = None, max_gap_long: int = 30,
                 young_max_gap: int | None = None, fit_points: int = 2):
        self.gate_px = float(gate_px)
        self.gate_new_px = float(gate_new_px) if gate_new_px is not None else float(gate_px)
        self.gate_speed = float(gate_speed)
        self.max_gap = int(max_gap)
        if pass_px is not None and not pass_px > 0:
            raise ValueError(f"pass_px={pass_px!r}: need a distance > 0 px, or None")
        self.pass_px = None if pass_px is None else float(pass_px)
        self.max_gap_long = max(int(max_gap_long), self.max_gap)
        if young_max_gap is not None and not int(young_max_gap) >= 0:
            raise ValueError(f"young_max_gap={young_max_gap!r}: need a number of frames >= 0, or None")
        self.young_max_gap = None if young_max_gap is None else int(young_max_gap)
        if not int(fit_points) >= 2:
            raise ValueError(f"fit_points={fit_points!r}: need a number of detections >= 2")
        self.fit_points = int(fit_points)
        self._fixed_accel = accel
        self.accel = accel if accel is not None else (0.0, 0.0)
        self.active: list[Track] = []
        self.finished: list[Track] = []
        self._next_id = 0
        self._frames_seen = 0
        # the active tracks' last two detections (rows as self.active; see _state)
        self._last = np.zeros((0, 7))
        # the active tracks' last fit_points detections and numbers of detections (see _history)
        self._hist = None

    def _state(self) -> np.ndarray:
        """Rows ``f1, x1, y1, f0, x0, y0, young`` of the active tracks' last two detections.

        Kept up to date by :meth:`step`; built again from the tracks if they
        were changed otherwise (another length).
        """
        if len(self._last) != len(self.active):
            self._last = np.array([(t.frames[-1], t.x[-1], t.y[-1],
                                    t.frames[-2] if len(t.frames) > 1 else t.frames[-1] - 1,
                                    t.x[-2] if len(t.frames) > 1 else t.x[-1],
                                    t.y[-2] if len(t.frames) > 1 else t.y[-1], len(t.frames) < 2)
                                   for t in self.active], dtype=np.float64).reshape(len(self.active), 7)
        return self._last

    def _history(self):
        """The active tracks' last ``fit_points`` detections, for :meth:`_fit_velocity`.

        Returns
        -------
        f, x, y : ndarray, shape (m, fit_points)
            Frame, x [px] and y [px] of each track's last ``fit_points``
            detections, oldest first; a track with fewer is padded on the left
            with its first detection.
        n : ndarray, shape (m,), int
            Each track's number of detections.

        Kept up to date by :meth:`step`; built again from the tracks if they
        were changed otherwise (another length, or ``fit_points`` changed).
        """
        k, act = self.fit_points, self.active
        h = self._hist
        if h is None or len(h[3]) != len(act) or h[0].shape[1] != k:
            size = len(act) * k

            def rows(col):
                return np.fromiter(chain.from_iterable(getattr(t, col)[:1] * max(k - len(t.frames), 0)
                                                       + getattr(t, col)[-k:] for t in act),
                                   np.float64, size).reshape(len(act), k)

            n = np.fromiter((len(t.frames) for t in act), np.int64, len(act))
            h = self._hist = (rows("frames"), rows("x"), rows("y"), n)
        return h

    def new_track(self) -> Track:
        t = Track(self._next_id)
        self._next_id += 1
        return t

    def motion(self, frame: int):
        """Where the active tracks are expected in ``frame``, in one pass over them.

        Returns
        -------
        pred : ndarray, shape (m, 2)
            Predicted centres [px] (as :meth:`Track.predict`).
        speed : ndarray, shape (m,)
            Speed at the last detection [px/frame].
        gaps : ndarray, shape (m,), int
            Frames since the last detection.
        young : ndarray, shape (m,), bool
            Seen once (no velocity yet).
        """
        m = len(self.active)
        ax, ay = self.accel
        last = self._state()
        f1, x1, y1, f0, x0, y0 = (last[:, k] for k in range(6))
        young = last[:, 6] != 0.0
        k = frame - f1
        gaps = k.astype(np.int64)
        dt = f1 - f0
        vx = (x1 - x0) / dt + ax * dt / 2.0
        vy = (y1 - y0) / dt + ay * dt / 2.0
        if self.fit_points > 2:
            vx, vy = self._fit_velocity(vx, vy)
        speed = (vx * vx + vy * vy) ** 0.5
        pred = np.empty((m, 2))
        pred[:, 0] = x1 + vx * k + 0.5 * ax * k * k
        pred[:, 1] = y1 + vy * k + 0.5 * ay * k * k
        # seen once: no velocity, the prediction is where it was
        speed[young] = 0.0
        pred[young, 0] = x1[young]
        pred[young, 1] = y1[young]
        return pred, speed, gaps, young

    def _fit_velocity(self, vx: np.ndarray, vy: np.ndarray):
        """Velocities [px/frame] at the active tracks' last detections, fitted to their last detections.

        For each track with ``n = min(fit_points, len)`` >= 3 detections, the
        slope of the least-squares line through ``x - a t^2 / 2`` against ``t``
        (frames before the last detection, ``a`` the acceleration) over its last
        ``n``; the others keep ``vx``, ``vy`` (shape ``(m,)``, from the last two).
        In a backlit view the detection of two overlapping silhouettes often lies
        between the two balls: a velocity from two detections, one of them pulled,
        sends the prediction onto the neighbour, a fit over a few is pulled less.
        """
        k = self.fit_points
        hf, hx, hy, count = self._history()
        n = np.minimum(count, k)
        idx = np.nonzero(n >= 3)[0]
        if len(idx) == 0:
            return vx, vy
        # each track's last k detections, rows padded on the left (weight 0) with its first
        f, x, y = hf[idx], hx[idx], hy[idx]
        w = (np.arange(k)[None, :] >= (k - n[idx])[:, None]).astype(np.float64)
        t = (f - f[:, -1:]) * w
        ax, ay = self.accel
        x = x - 0.5 * ax * t * t
        y = y - 0.5 * ay * t * t
        s0, st, stt = w.sum(axis=1), (w * t).sum(axis=1), (w * t * t).sum(axis=1)
        den = s0 * stt - st * st
        vx, vy = vx.copy(), vy.copy()
        vx[idx] = (s0 * (w * t * x).sum(axis=1) - st * (w * x).sum(axis=1)) / den
        vy[idx] = (s0 * (w * t * y).sum(axis=1) - st * (w * y).sum(axis=1)) / den
        return vx, vy

    def step(self, frame: int, det: np.ndarray, motion=None) -> list:
        """Link the detections ``det`` (rows ``x_px, y_px, r_px, ...``) of ``frame``.

        ``motion``: what :meth:`motion` returned for this frame, if already
        computed (the tracks must not have changed since).  Returns the
        ``(track, j)`` pairs of this frame: each track that took detection
        ``j``, continued or new.
        """
        self._frames_seen += 1
        if self._fixed_accel is None and self._frames_seen % 25 == 0:
            a = estimate_accel(self.active)
            if a is not None:
                self.accel = a
        det = np.asarray(det, dtype=float).reshape(-1, det.shape[1] if np.ndim(det) == 2 else 3)
        m = len(self.active)
        taken = np.zeros(len(det), bool)
        pairs = []
        last = self._state()
        hist = self._history() if self.fit_points > 2 else None
        if m and len(det):
            pred, speed, gaps, young = self.motion(frame) if motion is None else motion
            gate = self.gate_px + self.gate_speed * speed * gaps
            # a track seen once has no velocity yet: allow the largest plausible step
            gate[young] = np.maximum(gate[young], self.gate_new_px * gaps[young])
            matched = assign(pred, det[:, :2], gate)
            ii = jj = np.zeros(0, np.int64)  # no detection within any track's gate: every track misses
            if matched:
                ii, jj = np.array(matched).T
                # the last two detections move on by one (a track seen once has a velocity now)
                last[ii, 3:6] = last[ii, 0:3]
                last[ii, 0] = frame
                last[ii, 1] = det[jj, 0]
                last[ii, 2] = det[jj, 1]
                last[ii, 6] = 0.0
                if hist is not None:
                    # and so do the last fit_points
                    hf, hx, hy, count = hist
                    for a in (hf, hx, hy):
                        a[ii, :-1] = a[ii, 1:]
                    hf[ii, -1] = frame
                    hx[ii, -1] = det[jj, 0]
                    hy[ii, -1] = det[jj, 1]
                    count[ii] += 1
            # the detections' values as Python floats, read once (not a numpy scalar per track)
            xs, ys, rs = det[jj, 0].tolist(), det[jj, 1].tolist(), det[jj, 2].tolist()
            act = self.active
            for i, j, x, y, r in zip(ii.tolist(), jj.tolist(), xs, ys, rs):
                t = act[i]
                # Track.add written out (one call less per track and frame)
                t.frames.append(frame)
                t.x.append(x)
                t.y.append(y)
                t.r.append(r)
                t.misses = 0
                pairs.append((t, j))
            taken[jj] = True
        keep = np.ones(m, bool)
        # only the tracks that took no detection miss this frame (and may end)
        for k in np.nonzero(last[:m, 0] != frame)[0].tolist() if m else ():
            t = self.active[k]
            t.misses += 1
            if len(t.frames) == 1 and self.young_max_gap is not None and t.misses > self.young_max_gap:
                self.finished.append(t)
                keep[k] = False
            elif t.misses > self.max_gap and not (self.pass_px is not None and t.misses <= self.max_gap_long
                                                and len(t.frames) > 1
                                                and t.misses * math.hypot(*t.velocity(self.accel)) <= self.pass_px):
                self.finished.append(t)
                keep[k] = False
        if not keep.all():
            self.active = [t for t, k in zip(self.active, keep) if k]
            last = last[keep]
            if hist is not None:
                hist = tuple(a[keep] for a in hist)
        new = np.nonzero(~taken)[0]
        if len(new):
            rows = np.empty((len(new), 7))
            rows[:, 0] = frame
            rows[:, 1] = det[new, 0]
            rows[:, 2] = det[new, 1]
            rows[:, 3] = frame - 1
            rows[:, 4] = det[new, 0]
            rows[:, 5] = det[new, 1]
            rows[:, 6] = 1.0
            last = np.vstack([last, rows])
            if hist is not None:
                k = self.fit_points
                hist = (np.vstack([hist[0], np.full((len(new), k), float(frame))]),
                        np.vstack([hist[1], np.repeat(det[new, 0:1], k, axis=1)]),
                        np.vstack([hist[2], np.repeat(det[new, 1:2], k, axis=1)]),
                        np.concatenate([hist[3], np.ones(len(new), np.int64)]))
        for j, x, y, r in zip(new.tolist(), det[new, 0].tolist(), det[new, 1].tolist(), det[new, 2].tolist()):
            t = self.new_track()
            t.add(frame, x, y, r)
            self.active.append(t)
            pairs.append((t, j))
        self._last = last
        self._hist = hist
        return pairs

    def tracks(self) -> list[Track]:
        """All tracks, finished and active."""
        return self.finished + self.active


__all__ = ["Track", "Linker", "assign", "estimate_accel"]
