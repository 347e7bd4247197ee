"""Video input: one reader for video files and folders of numbered frames.

A reader streams single-channel frames in their native integer type (uint8, or
uint16 holding 10-, 12-, 14- or 16-bit data) together with the number of
significant bits, so that later stages can normalise to [0, 1] only the pixels
they look at.  Nothing here holds the whole video in memory.

Frame rate, in order of precedence:

1. the ``fps`` argument (``--fps``);
2. a sidecar JSON file ``{"fps": ...}`` next to the video (``video.json``, or
   ``<stem>.json`` beside a file, or ``<folder>.json`` beside a folder); the
   renderer writes one, because AVI headers cannot hold rates above 1000 fps;
3. the container's own rate (not for AVI above 1000 fps, and never for a
   frame folder).

The sidecar may also give ``bit_depth``; otherwise 16-bit data are inspected:
the significant bits are the smallest of 10, 12, 14, 16 that hold the largest
value of the first frames.

Video files are opened with OpenCV (first frame, size, rate, frame count).  A
reader in ``reuse_buffer`` mode (drop mode) whose file holds 8-bit planar YUV
or grey video decodes the frames after the first with PyAV instead, if it is
installed, and hands out read-only views of the decoder's own luma planes:
the same samples as OpenCV's single-channel frames (checked on the first
frame, else OpenCV goes on), without OpenCV's copy of each frame out of the
decoder (640x800 mp4v: about 0.1 of 0.6 ms per frame).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov")
FRAME_SUFFIXES = (".png", ".tif", ".tiff")
SIDECAR_NAMES = ("video.json",)
_AVI_MAX_TRUSTED_FPS = 1000.0
#: How many leading frames decide the bit depth of 16-bit data.
_BIT_DEPTH_PROBE_FRAMES = 5
#: Pixel formats whose first plane is the 8-bit luma OpenCV returns as a single-channel frame.
_LUMA8_FORMATS = frozenset(("yuv420p", "yuvj420p", "yuv422p", "yuvj422p", "yuv444p", "yuvj444p", "gray"))


@dataclass
class VideoInfo:
    """What is known about a video before its frames are read.

    Attributes
    ----------
    path : Path
        The video file or frame folder.
    fps : float
        Frames per second [1/s].
    fps_source : str
        Where ``fps`` came from: ``"argument"``, ``"sidecar"`` or ``"container"``.
    width_px, height_px : int
        Frame size [px].
    n_frames : int or None
        Number of frames if the container tells it (an estimate for some codecs).
    dtype : numpy.dtype
        Native sample type of the frames (uint8 or uint16).
    bit_depth : int
        Significant bits per sample (8, 10, 12, 14 or 16); full scale is
        ``2**bit_depth - 1``.
    sidecar : dict
        The sidecar's contents (empty if there is none).
    """

    path: Path
    fps: float
    fps_source: str
    width_px: int
    height_px: int
    n_frames: int | None
    dtype: np.dtype
    bit_depth: int
    sidecar: dict = field(default_factory=dict)

    @property
    def full_scale(self) -> float:
        """Largest sample value of the data (``2**bit_depth - 1``)."""
        return float(2**self.bit_depth - 1)


def _find_sidecar(path: Path) -> dict:
    candidates = []
    if path.is_dir():
        candidates += [path / n for n in SIDECAR_NAMES]
        candidates.append(path.with_name(path.name + ".json"))
        candidates += [path.parent / n for n in SIDECAR_NAMES]
    else:
        candidates.append(path.with_suffix(".json"))
        candidates += [path.parent / n for n in SIDECAR_NAMES]
    for c in candidates:
        if c.is_file():
            try:
                data = json.loads(c.read_text())
            except (OSError, ValueError) as exc:
                raise ValueError(f"sidecar {c} is not valid JSON ({exc}); fix or remove it") from exc
            if isinstance(data, dict):
                return data
    return {}


def _bits_for(max_value: int) -> int:
    for bits in (8, 10, 12, 14, 16):
        if max_value < 2**bits:
            return bits
    return 16


def _to_gray(frame: np.ndarray, path) -> np.ndarray:
    if frame.ndim == 3:
        if frame.shape[2] == 1:
            return frame[:, :, 0]
        import cv2

        if frame.shape[2] == 4:
            return cv2.cvtColor(frame, cv2.COLOR_BGRA2GRAY)
        return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    if frame.ndim != 2:
        raise ValueError(f"video {path}: frames of shape {frame.shape} are not images")
    return frame


def _read_frame(cv2, path: Path):
    """One frame file's samples as OpenCV reads them (None if unreadable).

    Plain greyscale PNG files are decoded by :func:`tracking.png.read_png_gray`
    (the same samples, about 1.8 ms sooner per 800x800 frame), plain uncompressed
    greyscale TIFF files read by :func:`tracking.tiff.read_tiff_gray` (about 0.9 ms
    sooner per 640x800 frame); others by OpenCV.
    """
    suffix = path.suffix.lower()
    if suffix == ".png":
        from .png import read_png_gray

        img = read_png_gray(path)
        if img is not None:
            return img
    elif suffix in (".tif", ".tiff"):
        from .tiff import read_tiff_gray

        img = read_tiff_gray(path)
        if img is not None:
            return img
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


def _numbered_frames(folder: Path) -> list[Path]:
    files = [p for p in folder.iterdir() if p.suffix.lower() in FRAME_SUFFIXES and p.is_file()]
    if not files:
        raise ValueError(
            f"video {folder}: folder holds no .png/.tif/.tiff frames; give a folder of numbered frames"
        )

    def key(p: Path):
        m = re.search(r"(\d+)(?!.*\d)", p.stem)
        return (int(m.group(1)) if m else -1, p.name)

    files.sort(key=key)
    return files


def _luma_view(frame) -> np.ndarray:
    """Read-only (H, W) uint8 view of a PyAV video frame's first plane (no copy)."""
    plane = frame.planes[0]
    h, w = frame.height, frame.width
    a = np.frombuffer(plane, np.uint8)
    if plane.line_size == w:
        a = a[:h * w].reshape(h, w)
    else:
        a = a[:h * plane.line_size].reshape(h, plane.line_size)[:, :w]
    a.flags.writeable = False  # the decoder may still predict later frames from it
    return a


def _open_luma_decoder(path: Path, first: np.ndarray):
    """PyAV decoding of ``path`` positioned after its first frame, as ``(container, frames)``;
    None without PyAV, for a format whose first plane is not 8-bit luma, or when its first
    frame differs from OpenCV's ``first``."""
    if first.dtype != np.uint8:
        return None
    try:
        import av
    except ImportError:
        return None
    container = None
    try:
        container = av.open(str(path))
        stream = container.streams.video[0]
        stream.thread_type = "NONE"  # one thread, as the OpenCV reader
        stream.codec_context.thread_count = 1
        frames = container.decode(stream)
        f0 = next(frames)
        if f0.format.name not in _LUMA8_FORMATS:
            container.close()
            return None
        a0 = _luma_view(f0)
        if a0.shape != first.shape or not np.array_equal(a0, first):
            container.close()
            return None
        return container, frames
    except Exception:  # any trouble: OpenCV reads the file as before
        if container is not None:
            container.close()
        return None


class VideoReader:
    """Stream the frames of a video file or a folder of numbered frames.

    Parameters
    ----------
    path : str or Path
        ``.mp4``, ``.avi``, ``.mkv`` file, or a folder of numbered PNG/TIFF frames.
    fps : float, optional
        Frame rate [1/s]; overrides sidecar and container.

    Notes
    -----
    Iterating yields ``(index, frame)`` with ``frame`` a 2-D array (rows = y
    down, columns = x right) of dtype ``info.dtype``.  A frame whose size differs
    from the first raises ``ValueError``.  Use as a context manager or call
    :meth:`close`.

    With ``reuse_buffer = True`` (set it before iterating) a video file's frames
    after the first are decoded into one array, overwritten by the next frame:
    a consumer that keeps a frame must copy it.  That spares allocating and
    first touching a frame-sized array per frame (640x800 mp4: about 0.01-0.05 ms
    of 0.45-0.5 ms per frame).  With PyAV installed the frames after the first of
    8-bit YUV or grey video are instead read-only views of the decoder's pictures
    (see the module notes): a consumer must not write into them either.
    """

    reuse_buffer: bool = False

    def __init__(self, path, fps: float | None = None):
        import cv2

        self._cv2 = cv2
        try:  # single-channel reads of YUV video print a harmless warning per file
            cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
        except AttributeError:
            pass
        p = Path(path)
        if not p.exists():
            raise FileNotFoundError(f"video {p}: no such file or folder")
        if fps is not None and not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"--fps {fps}: must be a positive number of frames per second")
        sidecar = _find_sidecar(p)
        self._cap = None
        self._av = None  # PyAV's container while it decodes (see _open_luma_decoder)
        self._files = None
        if p.is_dir():
            self._files = _numbered_frames(p)
            first = _read_frame(cv2, self._files[0])
            if first is None:
                raise ValueError(f"video {self._files[0]}: cannot be read as an image")
            first = _to_gray(first, self._files[0])
            n_frames = len(self._files)
            container_fps = None
        else:
            if p.suffix.lower() not in VIDEO_SUFFIXES:
                raise ValueError(
                    f"video {p}: suffix {p.suffix!r} not supported; use .mp4, .avi, .mkv "
                    "or a folder of numbered .png/.tif frames"
                )
            # one decoding thread: the tracker is single-threaded and keeps up with it, and
            # FFmpeg's frame threads cost more CPU per frame than they save in wall time
            # (mp4v 640x800: 0.46 ms per frame on one thread, 0.66 ms CPU on its default)
            cap = cv2.VideoCapture(str(p), cv2.CAP_FFMPEG, [cv2.CAP_PROP_N_THREADS, 1])
            if not cap.isOpened():
                cap = cv2.VideoCapture(str(p))  # another backend
            if not cap.isOpened():
                raise ValueError(f"video {p}: cannot be opened (not a video, or a damaged file)")
            cap.set(cv2.CAP_PROP_CONVERT_RGB, 0)
            ok, first = cap.read()
            if not ok or first is None:
                cap.release()
                raise ValueError(f"video {p}: holds no frames")
            first = _to_gray(first, p)
            n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            n_frames = n if n > 0 else None
            container_fps = float(cap.get(cv2.CAP_PROP_FPS)) or None
            if p.suffix.lower() == ".avi" and container_fps and container_fps >= _AVI_MAX_TRUSTED_FPS:
                container_fps = None  # AVI cannot store such rates faithfully
            self._cap = cap
        self._first = first

        if fps is not None:
            rate, source = float(fps), "argument"
        elif sidecar.get("fps"):
            rate, source = float(sidecar["fps"]), "sidecar"
        elif container_fps:
            rate, source = container_fps, "container"
        else:
            self.close()
            what = "a frame folder" if p.is_dir() else "this video's header"
            raise ValueError(
                f"video {p}: frame rate unknown ({what} gives none); pass --fps F "
                "or put a video.json {\"fps\": F} next to it"
            )

        dtype = first.dtype
        if dtype == np.uint8:
            bits = 8
        elif dtype == np.uint16:
            if sidecar.get("bit_depth"):
                bits = int(sidecar["bit_depth"])
            else:
                bits = _bits_for(int(first.max()))
                bits = max(bits, 10)
        else:
            self.close()
            raise ValueError(f"video {p}: sample type {dtype} not supported; use 8- or 16-bit frames")
        self.info = VideoInfo(
            path=p,
            fps=rate,
            fps_source=source,
            width_px=int(first.shape[1]),
            height_px=int(first.shape[0]),
            n_frames=n_frames,
            dtype=np.dtype(dtype),
            bit_depth=bits,
            sidecar=sidecar,
        )
        self._probe_bits = dtype == np.uint16 and not sidecar.get("bit_depth")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        """Release the decoder."""
        if self._cap is not None:
            self._cap.release()
            self._cap = None
        if self._av is not None:
            self._av.close()
            self._av = None

    def _check(self, index: int, frame: np.ndarray, where) -> np.ndarray:
        frame = _to_gray(frame, where)
        if frame.shape != self._first.shape or frame.dtype != self._first.dtype:
            raise ValueError(
                f"video {where}: frame {index} is {frame.shape[1]}x{frame.shape[0]} {frame.dtype}, "
                f"the first is {self._first.shape[1]}x{self._first.shape[0]} {self._first.dtype}; "
                "all frames must have the same size and type"
            )
        if self._probe_bits and index < _BIT_DEPTH_PROBE_FRAMES:
            self.info.bit_depth = max(self.info.bit_depth, _bits_for(int(frame.max())))
        return frame

    def __iter__(self):
        cv2 = self._cv2
        yield 0, self._first
        if self._files is not None:
            for i, f in enumerate(self._files[1:], start=1):
                img = _read_frame(cv2, f)
                if img is None:
                    raise ValueError(f"video {f}: frame {i} cannot be read as an image")
                yield i, self._check(i, img, f)
        else:
            i = 1
            buf = None
            luma = _open_luma_decoder(self.info.path, self._first) if self.reuse_buffer else None
            if luma is not None:
                self._cap.release()  # PyAV goes on from the second frame
                self._cap = None
                self._av, frames = luma
                while self._av is not None:
                    try:
                        fr = next(frames)
                    except Exception:  # its end (StopIteration), or a damaged packet as OpenCV's failed read
                        break
                    yield i, self._check(i, _luma_view(fr), self.info.path)
                    i += 1
                return
            while self._cap is not None:
                ok, img = self._cap.read(buf) if buf is not None else self._cap.read()
                if not ok or img is None:
                    break
                if self.reuse_buffer:
                    buf = img
                yield i, self._check(i, img, self.info.path)
                i += 1


def open_video(path, fps: float | None = None) -> VideoReader:
    """Open a video file or frame folder for streaming; see :class:`VideoReader`."""
    return VideoReader(path, fps=fps)


def read_frames(path, fps: float | None = None, max_frames: int | None = None) -> tuple[VideoInfo, np.ndarray]:
    """Read (up to ``max_frames``) frames into one array, for tests and small clips.

    Returns
    -------
    info : VideoInfo
    frames : ndarray, shape (n, height, width), native dtype
    """
    with open_video(path, fps=fps) as rd:
        out = []
        for i, f in rd:
            if max_frames is not None and i >= max_frames:
                break
            out.append(f)
            if max_frames is not None and i + 1 >= max_frames:
                break  # no frame decoded beyond those asked for
        return rd.info, np.stack(out)


def normalise(frame: np.ndarray, bit_depth: int) -> np.ndarray:
    """Return ``frame`` as float32 in [0, 1] given its significant bits."""
    return frame.astype(np.float32) * np.float32(1.0 / (2**bit_depth - 1))


__all__ = ["VideoInfo", "VideoReader", "open_video", "read_frames", "normalise"]
