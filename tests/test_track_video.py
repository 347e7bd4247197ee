"""Video readers: formats, bit depths, frame rate sources, and errors that say what to do."""

import json

import cv2
import numpy as np
import pytest

from tracking.video import open_video, read_frames


def _write_folder(folder, frames, ext="png"):
    folder.mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / f"frame_{i:05d}.{ext}"), f)
    return folder


def _frames(n=4, h=24, w=32, dtype=np.uint8, top=200, rng=None):
    rng = rng or np.random.default_rng(0)
    return [rng.integers(0, top, (h, w)).astype(dtype) for _ in range(n)]


def test_png_folder_roundtrip_and_numeric_order(tmp_path):
    frames = _frames(12)
    folder = _write_folder(tmp_path / "f", frames)
    info, arr = read_frames(folder, fps=500.0)
    assert info.fps == 500.0 and info.fps_source == "argument"
    assert info.bit_depth == 8 and arr.dtype == np.uint8
    assert np.array_equal(arr, np.stack(frames))  # frame_00010 after frame_00009


def test_sidecar_gives_fps_for_folder(tmp_path):
    folder = _write_folder(tmp_path / "clip" / "frames", _frames(3))
    (tmp_path / "clip" / "video.json").write_text(json.dumps({"fps": 4000.0}))
    with open_video(folder) as rd:
        assert rd.info.fps == 4000.0 and rd.info.fps_source == "sidecar"


def test_folder_without_fps_says_what_to_do(tmp_path):
    folder = _write_folder(tmp_path / "f", _frames(2))
    with pytest.raises(ValueError, match="--fps"):
        open_video(folder)


def test_sixteen_bit_tiff_with_twelve_bit_data(tmp_path):
    frames = _frames(3, dtype=np.uint16, top=4096)
    frames[0][0, 0] = 4095
    folder = _write_folder(tmp_path / "t", frames, ext="tif")
    info, arr = read_frames(folder, fps=1000.0)
    assert arr.dtype == np.uint16 and info.bit_depth == 12
    assert np.array_equal(arr, np.stack(frames))


def test_mixed_sizes_raise(tmp_path):
    frames = _frames(2) + _frames(1, h=30)
    folder = _write_folder(tmp_path / "m", frames)
    with pytest.raises(ValueError, match="same size"):
        read_frames(folder, fps=100.0)


def test_missing_empty_and_damaged_inputs(tmp_path):
    with pytest.raises(FileNotFoundError):
        open_video(tmp_path / "nope.mp4")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no .png"):
        open_video(tmp_path / "empty", fps=10.0)
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video at all")
    with pytest.raises(ValueError, match="cannot be opened|no frames"):
        open_video(bad)
    with pytest.raises(ValueError, match="suffix"):
        (tmp_path / "x.gif").write_bytes(b"x")
        open_video(tmp_path / "x.gif")


def test_ffv1_sixteen_bit_mkv(tmp_path):
    path = tmp_path / "v.mkv"
    w = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*"FFV1"), 3000.0, (32, 24),
                        [cv2.VIDEOWRITER_PROP_DEPTH, cv2.CV_16U, cv2.VIDEOWRITER_PROP_IS_COLOR, 0])
    frames = _frames(5, dtype=np.uint16, top=1024)
    for f in frames:
        w.write(f)
    w.release()
    info, arr = read_frames(path)
    assert info.fps == pytest.approx(3000.0) and info.fps_source == "container"
    assert info.bit_depth == 10
    assert np.array_equal(arr, np.stack(frames))


def test_avi_rate_above_1000_is_not_trusted(tmp_path):
    path = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 100.0, (32, 24), False)
    for f in _frames(3):
        w.write(f)
    w.release()
    with open_video(path) as rd:  # a rate the header can hold is used
        assert rd.info.fps == pytest.approx(100.0)
    (tmp_path / "v.json").write_text(json.dumps({"fps": 5000.0}))
    with open_video(path) as rd:
        assert rd.info.fps == 5000.0 and rd.info.fps_source == "sidecar"


def test_reused_buffer_gives_the_same_frames_in_one_array(tmp_path, monkeypatch):
    import tracking.video as video

    monkeypatch.setattr(video, "_open_luma_decoder", lambda path, first: None)  # OpenCV's path
    path = tmp_path / "v.mkv"
    w = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*"FFV1"), 500.0, (32, 24),
                        [cv2.VIDEOWRITER_PROP_DEPTH, cv2.CV_8U, cv2.VIDEOWRITER_PROP_IS_COLOR, 0])
    frames = _frames(6)
    for f in frames:
        w.write(f)
    w.release()
    with open_video(path) as rd:
        rd.reuse_buffer = True
        got, ids = [], set()
        for i, f in rd:
            got.append(f.copy())
            if i >= 2:
                ids.add(f.__array_interface__["data"][0])
    assert len(got) == 6 and all(np.array_equal(a, b) for a, b in zip(got, frames))
    assert len(ids) == 1  # frames 2.. decoded into the array of frame 1
    _, arr = read_frames(path)  # the default: every frame its own array
    assert np.array_equal(arr, np.stack(frames))


def test_max_frames_decodes_no_frame_beyond_those_asked_for():
    """Both the tracking loop and read_frames stop pulling from the reader at the last frame asked
    for (a reader decodes a frame when it is asked for the next one)."""
    from tracking.track import _stream

    class Reader:
        def __init__(self, frames):
            self.frames, self.pulled = frames, 0

        def __iter__(self):
            for i, f in enumerate(self.frames):
                self.pulled += 1
                yield i, f

    class Tracker:
        def __init__(self):
            self.seen = []

        def step(self, frame, i):
            self.seen.append(i)

    rd, tr = Reader(_frames(6)), Tracker()
    _stream(iter(rd), tr, lambda: [], None, 3, False, "test", 3)
    assert tr.seen == [0, 1, 2] and rd.pulled == 3
    rd, tr = Reader(_frames(2)), Tracker()
    _stream(iter(rd), tr, lambda: [], None, 2, False, "test", 5)  # fewer frames than asked: all of them
    assert tr.seen == [0, 1] and rd.pulled == 2


def test_read_frames_pulls_only_max_frames(monkeypatch):
    import contextlib

    import tracking.video as video

    pulled = []

    class Reader:
        info = "info"

        def __iter__(self):
            for i, f in enumerate(_frames(6)):
                pulled.append(i)
                yield i, f

    monkeypatch.setattr(video, "open_video", lambda path, fps=None: contextlib.nullcontext(Reader()))
    info, arr = video.read_frames("clip", max_frames=2)
    assert arr.shape[0] == 2 and pulled == [0, 1]


def _write_video(path, fourcc, frames, depth=cv2.CV_8U):
    w = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*fourcc), 500.0,
                        (frames[0].shape[1], frames[0].shape[0]),
                        [cv2.VIDEOWRITER_PROP_DEPTH, depth, cv2.VIDEOWRITER_PROP_IS_COLOR, 0])
    assert w.isOpened()
    for f in frames:
        w.write(f)
    w.release()
    return path


def _smooth_frames(n=8, h=46, w=70):
    """Frames a lossy codec keeps some detail of: a moving dark disk on a gradient, with noise
    (70 px wide: the decoder pads its rows, so the views are strided)."""
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:h, 0:w]
    out = []
    for k in range(n):
        img = 120 + 60 * xx / w + rng.normal(0, 4, (h, w))
        img[(xx - 20 - 3 * k) ** 2 + (yy - 24) ** 2 < 100] = 30
        out.append(np.clip(img, 0, 255).astype(np.uint8))
    return out


@pytest.mark.parametrize("fourcc,suffix", [("mp4v", "mp4"), ("FFV1", "mkv")])
def test_luma_views_are_opencvs_frames(tmp_path, fourcc, suffix):
    """With PyAV, a reuse_buffer reader hands out read-only views of the decoder's luma planes:
    every frame equal to what the plain (OpenCV) reader gives."""
    pytest.importorskip("av")
    path = _write_video(tmp_path / f"v.{suffix}", fourcc, _smooth_frames())
    _, plain = read_frames(path)
    with open_video(path) as rd:
        rd.reuse_buffer = True
        got = []
        for i, f in rd:
            got.append(f.copy())
            if i >= 1:
                assert rd._av is not None  # decoded by PyAV
                assert not f.flags.writeable
    assert len(got) == len(plain) == 8
    assert all(np.array_equal(a, b) for a, b in zip(got, plain))


def test_luma_decoder_refuses_what_opencv_reads_otherwise(tmp_path):
    """16-bit video, and a file whose first frame PyAV would not decode to OpenCV's, stay with OpenCV."""
    pytest.importorskip("av")
    from tracking.video import _open_luma_decoder

    frames16 = _frames(3, dtype=np.uint16, top=1024)
    path16 = _write_video(tmp_path / "v16.mkv", "FFV1", frames16, depth=cv2.CV_16U)
    with open_video(path16) as rd:
        rd.reuse_buffer = True
        got = [f.copy() for _, f in rd]
        assert rd._av is None
    assert np.array_equal(np.stack(got), np.stack(frames16))
    path = _write_video(tmp_path / "v.mkv", "FFV1", _smooth_frames(3))
    with open_video(path) as rd:
        first = rd._first
    assert _open_luma_decoder(path, first) is not None
    other = first.copy()
    other[0, 0] ^= 1
    assert _open_luma_decoder(path, other) is None
