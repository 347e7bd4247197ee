"""Frame reading for the comparison: frame folders and video files, subsets, errors."""

import cv2
import numpy as np
import pytest

from compare.frames import iter_frames, read_frame


def frames(n=6, h=40, w=48):
    return [np.full((h, w), 30 * k + 10, np.uint8) for k in range(n)]


def test_folder_of_png_frames_and_a_subset(tmp_path):
    for k, f in enumerate(frames()):
        cv2.imwrite(str(tmp_path / f"frame_{k:05d}.png"), f)
    got = list(iter_frames(tmp_path))
    assert [i for i, _ in got] == list(range(6))
    assert all(np.array_equal(img, f) for (_, img), f in zip(got, frames()))
    assert [i for i, _ in iter_frames(tmp_path, [4, 1, 4, 9])] == [1, 4]
    assert read_frame(tmp_path, 3)[0, 0] == 100


def test_16_bit_tiff_frames_stay_16_bit(tmp_path):
    img = (np.arange(40 * 48).reshape(40, 48) * 2).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "f_000.tif"), img)
    (_, got), = iter_frames(tmp_path)
    assert got.dtype == np.uint16 and np.array_equal(got, img)


def test_video_file_gray_frames_and_subset(tmp_path):
    path = tmp_path / "v.avi"
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 100.0, (48, 40), isColor=False)
    for f in frames():
        wr.write(f)
    wr.release()
    got = list(iter_frames(path, [2, 5]))
    assert [i for i, _ in got] == [2, 5]
    assert got[0][1].ndim == 2 and abs(float(got[0][1].mean()) - 70) < 3
    with pytest.raises(ValueError, match="fewer frames"):
        read_frame(path, 50)


def test_missing_video_is_a_user_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="--video"):
        read_frame(tmp_path / "none.mp4")
    with pytest.raises(FileNotFoundError, match="no .png"):
        read_frame(tmp_path)
