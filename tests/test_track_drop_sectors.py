"""Drop mode: how often a tracked shaded ball's rim is measured for sides without an edge."""

import numpy as np

from tracking.drop import _SECTOR_EVERY, _SECTOR_QUIET, DropTracker
from tracking.link import Track


def _calls(answers, n_frames=60):
    """Frames in which the rim was measured, when the measurement gives ``answers(i)``."""
    tr = DropTracker()
    t = Track(pid=3, model="shaded")
    seen = []

    def measure(frame, x, y, r, model):
        seen.append(frame)
        return answers(frame)

    tr._edge_sectors = measure
    out = [tr._track_sectors(i, t, (50.0, 50.0, 10.0), i) for i in range(n_frames)]
    return seen, out


def test_a_rim_with_edges_all_round_is_measured_again_only_now_and_then():
    seen, out = _calls(lambda i: None)
    assert seen[:_SECTOR_QUIET] == list(range(_SECTOR_QUIET))
    later = [i for i in seen if i >= _SECTOR_QUIET]
    assert later and all(i % _SECTOR_EVERY == 0 for i in later)
    assert len(later) == len([i for i in range(_SECTOR_QUIET, 60) if i % _SECTOR_EVERY == 0])
    assert all(o is None for o in out)


def test_a_rim_with_a_dark_side_is_measured_in_every_frame():
    keep = np.ones(16, bool)
    keep[:5] = False
    seen, out = _calls(lambda i: keep)
    assert seen == list(range(60))
    assert all(o is keep for o in out)


def test_a_dark_side_showing_up_later_is_measured_every_frame_from_then_on():
    keep = np.ones(16, bool)
    keep[:5] = False
    # whole rim until frame 40, then a side without an edge: found at the next check (frame 40)
    seen, out = _calls(lambda i: None if i < 40 else keep)
    assert 40 in seen and seen[seen.index(40):] == list(range(40, 60))
    assert out[40] is keep and out[59] is keep
