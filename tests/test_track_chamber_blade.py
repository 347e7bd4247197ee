"""Chamber mode, backlit silhouettes: a tracked ball crossing a blade (a grey silhouette) is kept."""

import numpy as np

from test_track_chamber_silhouette import R, _silhouettes


def _clip(rng, n=10):
    """15 still balls and one moving across a grey bar (a blade, lighter than a ball)."""
    iso = [np.array([30.0 + 45 * (k % 5), 30.0 + 45 * (k // 5)]) for k in range(15)]
    bar = (125.0, 150.0, 175.0, 196.0, 0.85)
    frames = []
    for i in range(n):
        a = np.array([95.0 + 5.0 * i, 172.0 + 0.3 * i])
        img = _silhouettes((200, 260), iso + [a], rng, sub=4, bars=[bar])
        frames.append((np.round(img * 255).astype(np.uint8), a))
    return frames, bar


def test_tracker_keeps_a_ball_crossing_a_blade(rng):
    from tracking.chamber import ChamberTracker

    frames, bar = _clip(rng)
    hits = {}
    for blades in (True, False):
        tr = ChamberTracker(bit_depth=8, drum=None, r_px=R, blades=blades)
        for i, (img, _) in enumerate(frames):
            tr.step(img, i)
        on_bar = []
        for i, (img, a) in enumerate(frames):
            if not (bar[0] - R < a[0] < bar[2] + R):
                continue
            pts = np.array([(t.x[t.frames.index(i)], t.y[t.frames.index(i)]) for t in tr.linker.tracks()
                            if i in t.frames]).reshape(-1, 2)
            on_bar.append(bool(np.hypot(pts[:, 0] - a[0], pts[:, 1] - a[1]).min() < 0.1 * R))
        hits[blades] = (sum(on_bar), len(on_bar))
        # nothing is reported on the bar itself (no ball there)
        if blades:
            for t in tr.linker.tracks():
                for x, y in zip(t.x, t.y):
                    assert not (bar[0] + R < x < bar[2] - R and bar[1] + R < y < bar[3] - R and
                                min(np.hypot(x - a[0], y - a[1]) for _, a in frames) > R)
    # the frame its middle is on the blade's edge may be lost (the track bridges it); without
    # the rule the track ends there
    assert hits[True][1] >= 6
    assert hits[True][0] >= hits[True][1] - 1
    assert hits[False][0] <= hits[True][1] - 4  # only the frames before the ball reaches the blade
