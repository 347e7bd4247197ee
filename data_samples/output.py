"""Writing renders: atomic output folders, frame folders and video files, sidecars.

A render is written into a hidden temporary folder beside the target and
renamed to the target at the end, so an interrupted or failed render never
leaves a folder that looks complete.

Video formats (``video_format``):

==========  ==============================  ===========  =================
format      written as                      bit depths   codec
==========  ==============================  ===========  =================
``png``     ``frames/frame_00000.png`` ...  8, 12 (16b)  lossless
``tiff``    ``frames/frame_00000.tiff`` ... 8, 12 (16b)  uncompressed
``mp4``     ``video.mp4``                   8            mp4v (lossy)
``avi``     ``video.avi``                   8            MJPG (lossy)
``mkv``     ``video.mkv``                   8, 12 (16b)  FFV1 (lossless)
==========  ==============================  ===========  =================

12-bit data are stored as values 0..4095 in 16-bit samples, as high-speed
cameras write them. AVI headers cannot hold frame rates above 1000 fps (the
file reads back at another rate and drops frames), so an AVI is written with
the header rate ``fps / k`` (``k`` the smallest integer bringing it to 1000 or
below); the true rate is always in ``video.json`` (next to the video or frame
folder) and in ``truth.json``.

Renders are deterministic: the same options and seed give byte-identical frame folders, mp4 and
avi files and truth files. An mkv file holds random Matroska UIDs (segment and track) that
OpenCV's writer does not let us fix, so its bytes differ between runs while every decoded
frame is identical.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from contextlib import contextmanager
from pathlib import Path

import numpy as np

VIDEO_FORMATS = ("png", "tiff", "mp4", "avi", "mkv")
FOURCC = {"mp4": "mp4v", "avi": "MJPG", "mkv": "FFV1"}
FRAME_PATTERN = "frame_{:05d}.{}"


def check_out_dir(out_dir, force: bool) -> Path:
    """Validate an output folder before anything is written.

    Raises
    ------
    FileExistsError
        If ``out_dir`` is a non-empty folder and ``force`` is false, or a file.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"--out {out}: exists and is a file; give a folder path")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise FileExistsError(f"--out {out}: folder exists and is not empty; "
                              f"use --force (force=True) to replace it")
    return out


def temp_dir_for(out: Path) -> Path:
    """Create and return a hidden temporary folder beside ``out``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    return tmp


def commit_dir(tmp: Path, out: Path) -> None:
    """Replace ``out`` by the finished temporary folder ``tmp``."""
    if out.exists():
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(out)


def check_video_options(video_format: str, bit_depth) -> int:
    """Validate ``video_format`` and ``bit_depth`` together; return the bit depth as int."""
    from .checks import choice, integer

    choice("video_format", video_format, VIDEO_FORMATS)
    bit_depth = integer("bit_depth", bit_depth, lo=8, hi=12)
    choice("bit_depth", bit_depth, (8, 12))
    if bit_depth == 12 and video_format in ("mp4", "avi"):
        raise ValueError(f"bit_depth = 12 with video_format = {video_format!r}: 12-bit data "
                         f"need png, tiff or mkv")
    return bit_depth


@contextmanager
def staged_dir(out: Path):
    """Yield a temporary folder beside ``out``; on success it replaces ``out``, on any error
    it is removed, so nothing half-written is left behind."""
    tmp = temp_dir_for(out)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    commit_dir(tmp, out)


def write_truth(folder: Path, truth: dict, tracks, sink: "FrameSink", fps: float, size) -> None:
    """Write ``truth.json``, ``truth_tracks.csv`` (a DataFrame) and the ``video.json`` sidecar."""
    tracks.to_csv(folder / "truth_tracks.csv", index=False)
    write_json(folder / "truth.json", truth)
    write_json(folder / "video.json", sink.sidecar(fps, size))


def quantize(frame: np.ndarray, bit_depth: int) -> np.ndarray:
    """Map a float frame in [0, 1] of full scale to uint8 (8 bit) or uint16 holding 0..4095 (12 bit)."""
    top = 255 if bit_depth == 8 else 4095
    q = np.rint(np.clip(frame, 0.0, 1.0) * top)
    return q.astype(np.uint8 if bit_depth == 8 else np.uint16)


def video_name(video_format: str) -> str:
    """Name of the video file or frame folder inside a render folder."""
    return "frames" if video_format in ("png", "tiff") else f"video.{video_format}"


class FrameSink:
    """Write quantized frames to a frame folder or a video file.

    Parameters
    ----------
    folder : Path
        Render folder (the temporary one while rendering).
    video_format : str
        One of ``VIDEO_FORMATS``.
    fps : float
        True frame rate (Hz).
    size : (int, int)
        ``(width_px, height_px)``.
    bit_depth : int
        8 or 12.
    """

    def __init__(self, folder: Path, video_format: str, fps: float, size, bit_depth: int):
        import cv2

        self._cv2 = cv2
        self.format = video_format
        self.bit_depth = bit_depth
        self.path = folder / video_name(video_format)
        self.count = 0
        self.header_fps = float(fps)
        self._writer = None
        if video_format in ("png", "tiff"):
            self.path.mkdir()
            return
        if video_format == "avi" and fps > 1000:
            self.header_fps = fps / math.ceil(fps / 1000.0)
        fourcc = cv2.VideoWriter_fourcc(*FOURCC[video_format])
        if bit_depth == 8:
            self._writer = cv2.VideoWriter(str(self.path), fourcc, self.header_fps, size, False)
        else:
            params = [cv2.VIDEOWRITER_PROP_DEPTH, cv2.CV_16U, cv2.VIDEOWRITER_PROP_IS_COLOR, 0]
            self._writer = cv2.VideoWriter(str(self.path), cv2.CAP_FFMPEG, fourcc,
                                           self.header_fps, size, params)
        if not self._writer.isOpened():
            raise OSError(f"video_format = {video_format!r}: OpenCV could not open a "
                          f"{FOURCC[video_format]} writer for {self.path.name}")

    def write(self, frame: np.ndarray) -> None:
        """Write one quantized frame (uint8 or uint16, shape (H, W))."""
        cv2 = self._cv2
        if self._writer is None:
            name = self.path / FRAME_PATTERN.format(self.count, self.format)
            params = [cv2.IMWRITE_TIFF_COMPRESSION, 1] if self.format == "tiff" else []
            if not cv2.imwrite(str(name), frame, params):
                raise OSError(f"could not write frame {name}")
        else:
            self._writer.write(frame)
        self.count += 1

    def close(self) -> None:
        """Finish the video file (no-op for frame folders)."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None

    def sidecar(self, fps: float, size) -> dict:
        """Return the ``video.json`` content: true fps and what the file holds."""
        return {"schema": "ballmill.video/1", "video": self.path.name, "fps": float(fps),
                "container_fps": self.header_fps, "frame_count": self.count,
                "width_px": int(size[0]), "height_px": int(size[1]),
                "bit_depth": self.bit_depth, "format": self.format,
                "frame_pattern": (FRAME_PATTERN.replace("{:05d}", "%05d").format(self.format)
                                  if self._writer is None and self.format in ("png", "tiff")
                                  else None)}


def write_json(path: Path, data: dict) -> None:
    """Write ``data`` as indented JSON (UTF-8, trailing newline)."""
    path.write_text(json.dumps(data, indent=2) + "\n")
