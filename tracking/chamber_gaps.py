"""Chamber mode: a track's centres in the frames of a gap the linker bridged, where its motion tells them.

In a chamber a ball passes behind or in front of another (in a backlit view the two
silhouettes are then one dark patch: which ball is in front cannot be told, and one
detection is all the image gives), lies for a few frames in a heap where no fit
passes, or goes behind a blade.  The linker (:class:`tracking.link.Linker`) keeps
its track through such a gap and finds it again, so the track's id is kept, but the
frames in between have no row: the ball is missing there although, by the truth's
measure, it is in plain view in most of them (it is the one in front).

Here, once the clip is tracked, each gap of a track between two detections is
filled with the straight line between its two ends (free flight: at a high-speed
camera's frame rate gravity bends it by thousandths of a pixel), where the motion
on both sides agrees with it: the cubic (Hermite) through the two ends with the
velocities measured just before and just after the gap (each from the two
detections on its side) stays within ``_AGREE_PX`` of the line in every frame of
the gap.
A ball that hit something in the gap (a bounce: the velocities differ) or a
bridge that joined two different balls (the path bends) is left alone; so are
gaps at a track's ends (one side only: no check) and gaps longer than the
linker bridges.  Nothing is tuned per clip: the check is in pixels of the centre,
as the centre's error is.
"""

from __future__ import annotations

import numpy as np

from .link import Track

#: A gap is filled only where the Hermite path through its ends keeps within this
#: distance [px] of the straight line between them in every frame of the gap (the
#: velocities on its two sides agree; about twice the target centre error).
_AGREE_PX = 0.5


def gap_path(f0, p0, v0, f1, p1, v1):
    """Centres [px] at the frames strictly between ``f0`` and ``f1``, and how far they bend.

    Parameters
    ----------
    f0, f1 : int
        The frames of the detections at the gap's two ends (``f1 - f0 >= 2``).
    p0, p1 : array_like, shape (2,)
        Their centres [px].
    v0, v1 : array_like, shape (2,)
        The velocities [px/frame] just before and just after the gap.

    Returns
    -------
    frames : ndarray of int, shape (m,)
        ``f0 + 1 .. f1 - 1``.
    xy : ndarray, shape (m, 2)
        The straight line ``p0 -> p1`` at those frames [px] (the path of free
        flight: gravity bends it by a few thousandths of a pixel over a gap at
        high-speed frame rates; the line carries no error of the velocities).
    bend : float
        Largest distance [px] of the Hermite path through ``(p0, v0)`` and
        ``(p1, v1)`` from the line at those frames: how far the velocities
        measured on either side disagree with it.
    """
    span = float(f1 - f0)
    frames = np.arange(f0 + 1, f1)
    t = (frames - f0)[:, None] / span
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    m0, m1 = np.asarray(v0, float) * span, np.asarray(v1, float) * span
    h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
    h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
    herm = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
    line = p0 + t * (p1 - p0)
    bend = float(np.max(np.hypot(*(herm - line).T))) if len(frames) else 0.0
    return frames, line, bend


def fill_gaps(tracks, max_gap: int, agree_px: float = _AGREE_PX) -> list:
    """Tracks with the frames of their gaps filled where the motion on both sides agrees.

    Parameters
    ----------
    tracks : list of :class:`tracking.link.Track`
        Linked tracks (left unchanged).
    max_gap : int
        Longest gap [frames without a detection] filled (>= 1).
    agree_px : float
        Largest bend [px] of a gap's path (:func:`gap_path`) from the straight line.

    Returns
    -------
    list of Track
        The same tracks in the same order; a track with a filled gap is a new
        :class:`Track` (same ``pid``) whose filled frames carry the line's centres
        and the track's radius, and whose ``filled`` list marks them (True) apart
        from the detections (False).
    """
    if int(max_gap) < 1:
        raise ValueError(f"max_gap {max_gap!r}: must be an integer >= 1 (frames)")
    out = []
    for t in tracks:
        f = t.frames
        n = len(f)
        # a gap between detections k and k + 1 with two detections on either side (velocities)
        todo = [k for k in range(1, n - 2) if 1 < f[k + 1] - f[k] <= int(max_gap) + 1]
        if not todo:
            out.append(t)
            continue
        fills = {}
        for k in todo:
            v0 = ((t.x[k] - t.x[k - 1]) / (f[k] - f[k - 1]), (t.y[k] - t.y[k - 1]) / (f[k] - f[k - 1]))
            v1 = ((t.x[k + 2] - t.x[k + 1]) / (f[k + 2] - f[k + 1]), (t.y[k + 2] - t.y[k + 1]) / (f[k + 2] - f[k + 1]))
            frames, xy, bend = gap_path(f[k], (t.x[k], t.y[k]), v0, f[k + 1], (t.x[k + 1], t.y[k + 1]), v1)
            if bend <= agree_px:
                fills[k] = (frames, xy)
        if not fills:
            out.append(t)
            continue
        new = Track(pid=t.pid, s=t.s, model=t.model, bg=t.bg, params=t.params, filled=[])
        r = t.radius
        was = t.filled_flags()
        for k in range(n):
            new.frames.append(f[k])
            new.x.append(t.x[k])
            new.y.append(t.y[k])
            new.r.append(t.r[k])
            new.filled.append(was[k])
            if k in fills:
                frames, xy = fills[k]
                new.frames.extend(int(q) for q in frames)
                new.x.extend(xy[:, 0].tolist())
                new.y.extend(xy[:, 1].tolist())
                new.r.extend([r] * len(frames))
                new.filled.extend([True] * len(frames))
        out.append(new)
    return out


__all__ = ["gap_path", "fill_gaps"]
