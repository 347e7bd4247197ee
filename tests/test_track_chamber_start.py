"""Chamber mode: a ball seen in one frame only has no velocity yet; its second
detection must come from the circle search, not from its stale position."""

import numpy as np

from tracking.chamber import ChamberTracker
from tracking.synth import ball_image


def _frames(n_frames, step_px, r_px=12.0):
    xs, ys = np.meshgrid(np.arange(3) * 27.0 + 40.0, np.arange(3) * 27.0 + 50.0)
    start = np.column_stack([xs.ravel(), ys.ravel()])
    truth = [start + [k * step_px, 0.0] for k in range(n_frames)]
    imgs = [ball_image((200, 260), np.column_stack([p, np.full(len(p), r_px)]), background=0.8,
                       ball_level=0.2, blur_px=0.7, noise_sigma=0.01, rng=np.random.default_rng(k))
            for k, p in enumerate(truth)]
    return imgs, truth


def _run(imgs):
    tr = ChamberTracker(r_min_px=8.0, r_max_px=16.0, drum=None)
    for i, im in enumerate(imgs):
        tr.step(im, i)
    return tr.tracks(min_length=1)


def test_fast_balls_keep_one_id_from_the_first_frame():
    # packed balls (3 px apart) moving 0.58 r per frame: a fit started where a ball was
    # drifts or is crowded out by its neighbours' stale discs
    imgs, truth = _frames(6, 7.0)
    tracks = _run(imgs)
    assert len(tracks) == len(truth[0])
    for t in tracks:
        assert t.frames == list(range(6))
        # each track follows one true ball (nearest at every frame is the same one)
        owner = {int(np.argmin(np.hypot(*(truth[f] - [x, y]).T))) for f, x, y in zip(t.frames, t.x, t.y)}
        assert len(owner) == 1
        f = t.frames[-1]
        j = owner.pop()
        assert np.hypot(t.x[-1] - truth[f][j, 0], t.y[-1] - truth[f][j, 1]) < 0.3


def test_search_offset_measured_when_first_needed():
    # the first frame's vote peaks against its centres are kept and measured in the first
    # frame that searches for new balls: the offset of the first frame's data
    imgs, _ = _frames(3, 2.0)
    tr = ChamberTracker(r_min_px=8.0, r_max_px=16.0, drum=None)
    tr.step(imgs[0], 0)
    frame8, centres = tr._search_ref
    assert len(centres) == 9 and not tr._front
    want = tr._calibrate_search(frame8.copy(), centres.copy())
    tr.step(imgs[1], 1)
    assert tr._search_ref is None
    assert np.array_equal(tr._search_offset, want)
