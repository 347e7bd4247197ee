"""Reading the frames of a recorded video for the comparison (camera fit, recording).

A video is a file OpenCV can open (.mp4, .avi, .mkv) or a folder of numbered PNG/TIFF frames
(8- or 16-bit, read unchanged). Frames stream one at a time; nothing holds the whole video.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

__all__ = ["iter_frames", "read_frame"]

FRAME_SUFFIXES = (".png", ".tif", ".tiff")


def _frame_files(folder: Path) -> list[Path]:
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in FRAME_SUFFIXES)
    if not files:
        raise FileNotFoundError(f"--video {folder}: folder holds no .png/.tif frames")
    return files


def iter_frames(video, frames=None) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(frame_index, image)`` from a video file or a frame folder.

    Parameters
    ----------
    video : str or Path
        Video file or folder of numbered frames (sorted by name).
    frames : iterable of int, optional
        Only these 0-based frame indices (increasing); default all.

    Yields
    ------
    (int, ndarray)
        Frame index and image, (H, W) gray or (H, W, 3) BGR as OpenCV reads it.
    """
    import cv2

    path = Path(video)
    wanted = None if frames is None else sorted(set(int(f) for f in frames))
    if path.is_dir():
        files = _frame_files(path)
        for i in (range(len(files)) if wanted is None else [f for f in wanted if f < len(files)]):
            img = cv2.imread(str(files[i]), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise ValueError(f"--video {files[i]}: not a readable image")
            yield i, img
        return
    if not path.is_file():
        raise FileNotFoundError(f"--video {path}: no such file or folder")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise ValueError(f"--video {path}: OpenCV cannot open it; use .mp4/.avi/.mkv or a folder of frames")
    try:
        want = None if wanted is None else iter(wanted)
        nxt = None if want is None else next(want, None)
        i = 0
        while wanted is None or nxt is not None:
            ok, img = cap.read()
            if not ok:
                break
            if wanted is None or i == nxt:
                if img.ndim == 3 and np.array_equal(img[..., 0], img[..., 1]) and np.array_equal(img[..., 1], img[..., 2]):
                    img = img[..., 0]  # a gray video decoded as three equal channels
                yield i, img
                if want is not None:
                    nxt = next(want, None)
            i += 1
    finally:
        cap.release()


def read_frame(video, index: int = 0) -> np.ndarray:
    """One frame of a video file or folder (see :func:`iter_frames`)."""
    for _, img in iter_frames(video, [index]):
        return img
    raise ValueError(f"--fit-frame {index}: the video has fewer frames")
