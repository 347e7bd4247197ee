"""Chamber mode: the frames of a bridged gap are filled where the motion on both sides agrees."""

import numpy as np
import pytest

from tracking.chamber_gaps import fill_gaps, gap_path
from tracking.link import Linker, Track


def _track(pid, frames, xy, r=9.0):
    t = Track(pid=pid)
    for f, (x, y) in zip(frames, xy):
        t.add(int(f), float(x), float(y), r)
    return t


def test_gap_path_is_the_line_and_bends_by_the_velocity_disagreement():
    frames, xy, bend = gap_path(10, (0.0, 0.0), (2.0, 1.0), 14, (8.0, 4.0), (2.0, 1.0))
    assert frames.tolist() == [11, 12, 13]
    np.testing.assert_allclose(xy, [[2.0, 1.0], [4.0, 2.0], [6.0, 3.0]], atol=1e-12)
    assert bend < 1e-12  # the velocities agree with the line
    # a bounce in the gap: out at +2 px/frame, back at -2: the Hermite path bends away from the line
    _, xy, bend = gap_path(10, (0.0, 0.0), (2.0, 0.0), 14, (0.0, 0.0), (-2.0, 0.0))
    np.testing.assert_allclose(xy, 0.0, atol=1e-12)
    # Hermite at t = 1/2 with m0 = 8, m1 = -8 (px per gap): (m0 - m1) / 8 = 2 px off the line
    assert bend == pytest.approx(2.0, abs=1e-9)


def test_fill_gaps_fills_a_straight_gap_with_the_positions_of_the_motion():
    v = np.array([1.5, -0.7])
    frames = [0, 1, 2, 3, 7, 8, 9]  # frames 4, 5, 6 missing
    xy = [np.array([100.0, 50.0]) + v * f for f in frames]
    t = _track(3, frames, xy)
    before = (list(t.frames), list(t.x))
    (out,) = fill_gaps([t], max_gap=6)
    assert out.pid == 3 and out is not t
    assert out.frames == list(range(10))
    np.testing.assert_allclose(np.column_stack([out.x, out.y]), [np.array([100.0, 50.0]) + v * f for f in range(10)],
                               atol=1e-9)
    assert out.r == [9.0] * 10
    assert out.filled == [False] * 4 + [True] * 3 + [False] * 3  # the filled rows are told apart
    assert (t.frames, t.x) == before  # the linker's track is left as it was


def test_fill_gaps_leaves_bounces_long_gaps_and_open_ends():
    # a bounce in the gap: the velocity flips, the line between the ends is not the path
    fr = [0, 1, 2, 6, 7, 8]
    xy = [(10.0 + 2 * f, 20.0) for f in (0, 1, 2)] + [(10.0 + 2 * (8 - f), 20.0) for f in (6, 7, 8)]
    bounce = _track(0, fr, xy)
    # straight, but longer than max_gap
    long = _track(1, [0, 1, 2, 10, 11], [(f * 1.0, 0.0) for f in (0, 1, 2, 10, 11)])
    # a gap with a single detection after it (no velocity on that side): nothing to check it with
    end = _track(2, [0, 1, 2, 5], [(f * 1.0, 0.0) for f in (0, 1, 2, 5)])
    start = _track(3, [0, 4, 5, 6], [(f * 1.0, 0.0) for f in (0, 4, 5, 6)])
    out = fill_gaps([bounce, long, end, start], max_gap=6)
    assert [o is t for o, t in zip(out, [bounce, long, end, start])] == [True] * 4
    # the same long gap is filled when the linker bridges that far
    assert fill_gaps([long], max_gap=7)[0].frames == list(range(12))


def test_fill_gaps_checks_each_gap_on_its_own():
    # two gaps: the first straight, the second across a bounce
    fr = [0, 1, 2, 5, 6, 7, 10, 11]
    pos = {0: 0, 1: 1, 2: 2, 5: 5, 6: 6, 7: 7, 10: 4, 11: 3}  # turns round at frame 8
    t = _track(0, fr, [(float(pos[f]), 0.0) for f in fr])
    (out,) = fill_gaps([t], max_gap=6)
    assert out.frames == [0, 1, 2, 3, 4, 5, 6, 7, 10, 11]
    np.testing.assert_allclose(out.x[3:5], [3.0, 4.0])
    assert [f for f, m in zip(out.frames, out.filled) if m] == [3, 4]


def test_tracks_table_flags_the_filled_rows():
    from tracking.track import COLUMNS, tracks_table

    fr = [0, 1, 2, 5, 6, 7]
    (filled,) = fill_gaps([_track(0, fr, [(float(f), 0.0) for f in fr])], max_gap=6)
    plain = _track(1, [0, 1, 2], [(40.0, 0.0)] * 3)
    df = tracks_table([filled, plain], fps=100.0, height_px=64, filled_column=True)
    assert list(df.columns) == COLUMNS + ["filled"] and df["filled"].dtype == bool
    assert sorted(df.loc[df["filled"], "frame"]) == [3, 4]
    assert not df.loc[df["particle"] == 1, "filled"].any()
    assert list(tracks_table([filled], fps=100.0, height_px=64).columns) == COLUMNS  # drop mode: no column


def test_fill_gaps_rejects_a_bad_max_gap():
    with pytest.raises(ValueError, match="max_gap"):
        fill_gaps([], max_gap=0)


def test_chamber_tracker_fills_the_gaps_of_its_tracks():
    from tracking.chamber import ChamberTracker

    fr = [0, 1, 2, 3, 6, 7, 8]
    xy = [(50.0 + 2 * f, 60.0 + f) for f in fr]
    for on in (True, False):
        tr = ChamberTracker(bit_depth=8, drum=None, r_px=9.0, fill_gaps=on)
        tr.linker = Linker(gate_px=5.0, max_gap=6)
        tr.linker.finished = [_track(0, fr, xy), _track(1, [0, 1, 2], [(5.0, 5.0)] * 3)]
        got = tr.tracks(min_length=5)
        assert len(got) == 1  # min_length counts detections, before any filling
        assert got[0].frames == (list(range(9)) if on else fr)


def test_chamber_tracker_keeps_a_track_the_clips_end_cut_short():
    """A ball found again in the clip's last frames has no frames left to reach ``min_length``: its
    track is kept from two detections on if found in every frame since it began; a short track
    that ended before the last frame, one with a miss, and one detection alone are not."""
    from tracking.chamber import ChamberTracker

    tr = ChamberTracker(bit_depth=8, drum=None, r_px=9.0)
    tr.linker = Linker(gate_px=5.0, max_gap=6)
    tr.linker.finished = [_track(0, list(range(10)), [(50.0 + f, 60.0) for f in range(10)]),
                          _track(1, [6, 7, 8, 9], [(90.0 + f, 20.0) for f in range(6, 10)]),  # kept
                          _track(2, [3, 4, 5, 6], [(10.0, 10.0 + f) for f in range(3, 7)]),  # ended at 6
                          _track(3, [6, 8, 9], [(30.0, 90.0 + f) for f in (6, 8, 9)]),  # missed 7
                          _track(4, [9], [(70.0, 70.0)]),  # one detection
                          _track(5, [8, 9], [(120.0 + f, 40.0) for f in (8, 9)])]  # kept
    tr._last_frame = 9  # as stepping frames 0 .. 9 leaves it
    assert sorted(t.pid for t in tr.tracks(min_length=5)) == [0, 1, 5]
    tr._last_frame = 12  # the clip went on: none of the short tracks reached its end
    assert [t.pid for t in tr.tracks(min_length=5)] == [0]


def test_fill_gaps_puts_the_line_not_the_cubic_where_the_velocities_differ_a_little():
    # ends 4 frames apart on x = frame; the measured velocities 1.2 before and 0.8 after (noise):
    # the Hermite path bends by 0.8 (t - t^2) <= 0.2 px, within the check, and the rows are the line's
    fr = [0, 1, 2, 6, 7, 8]
    xs = {0: -0.4, 1: 0.8, 2: 2.0, 6: 6.0, 7: 6.8, 8: 7.6}
    t = _track(0, fr, [(xs[f], 0.0) for f in fr])
    (out,) = fill_gaps([t], max_gap=6)
    assert out.frames == list(range(9))
    np.testing.assert_allclose(out.x[3:6], [3.0, 4.0, 5.0], atol=1e-9)
    np.testing.assert_allclose(out.y, 0.0, atol=1e-12)
