"""Reading plain greyscale TIFF frames: the samples of an uncompressed image straight from the file.

High-speed cameras export their recordings as numbered TIFF files, most of them
uncompressed.  For such a file OpenCV's reader (libtiff, strip by strip) takes
about a millisecond per 640x800 8-bit frame, most of it set-up; here the first
image's directory is parsed and its strips are read into the array in one go
(about a tenth of that).  Only the plain case is read: one sample per pixel, 8
or 16 bits, unsigned, black is zero, no compression, strips (not tiles), the
usual orientation, and only tags that cannot change the samples; anything else,
or anything malformed, returns None and the caller reads the file with OpenCV.
The samples are those OpenCV returns (16-bit ones in the machine's byte order).
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np

_IMAGE_WIDTH, _IMAGE_LENGTH, _BITS, _COMPRESSION, _PHOTOMETRIC = 256, 257, 258, 259, 262
_STRIP_OFFSETS, _ORIENTATION, _SAMPLES, _ROWS_PER_STRIP, _STRIP_BYTES = 273, 274, 277, 278, 279
_PLANAR, _PREDICTOR, _SAMPLE_FORMAT = 284, 317, 339
#: The tags this reader reads (and checks).
_READ = {_IMAGE_WIDTH, _IMAGE_LENGTH, _BITS, _COMPRESSION, _PHOTOMETRIC, _STRIP_OFFSETS, _ORIENTATION, _SAMPLES,
         _ROWS_PER_STRIP, _STRIP_BYTES, _PLANAR, _PREDICTOR, _SAMPLE_FORMAT}
#: Tags that do not change the samples (descriptions, resolution, dates, makers' and EXIF / XMP
#: blocks, the page's kind, the samples' range).
_HARMLESS = {254, 255, 266, 269, 270, 271, 272, 280, 281, 282, 283, 285, 286, 287, 296, 297, 305, 306, 315,
             316, 700, 33432, 33723, 34377, 34665, 34853, 37724}
#: Entry types: their size in bytes and struct code (BYTE, ASCII, SHORT, LONG, RATIONAL, and the signed
#: and floating ones, kept only to skip them).
_TYPES = {1: (1, "B"), 2: (1, "c"), 3: (2, "H"), 4: (4, "I"), 5: (8, "II"), 6: (1, "b"), 7: (1, "B"),
          8: (2, "h"), 9: (4, "i"), 10: (8, "ii"), 11: (4, "f"), 12: (8, "d")}
_MAX_ENTRIES = 4096


def _entries(data, order: str, ifd: int):
    """The first directory's entries ``{tag: tuple of values}`` (numbers only for SHORT and LONG), or None."""
    if ifd + 2 > len(data):
        return None
    (n,) = struct.unpack_from(order + "H", data, ifd)
    if n == 0 or n > _MAX_ENTRIES or ifd + 2 + 12 * n > len(data):
        return None
    out = {}
    for k in range(n):
        tag, typ, count, value = struct.unpack_from(order + "HHI4s", data, ifd + 2 + 12 * k)
        if typ not in _TYPES:
            return None
        size, code = _TYPES[typ]
        if typ not in (3, 4):
            out[tag] = None  # not a number this reader needs: only known to be there
            continue
        nbytes = size * count
        if nbytes <= 4:
            raw, at = value, 0
        else:
            (at,) = struct.unpack(order + "I", value)
            if at + nbytes > len(data):
                return None
            raw = data
        out[tag] = struct.unpack_from(f"{order}{count}{code}", raw, at)
    return out


def read_tiff_gray(path) -> np.ndarray | None:
    """The samples (H, W) uint8 or uint16 of a plain greyscale uncompressed TIFF file, or None.

    None for anything this reader does not take (see the module notes) or a
    malformed file: the caller then reads it with OpenCV.  The array is
    writable (a view of the file's bytes where its strips follow each other).
    """
    try:
        with open(Path(path), "rb") as fh:
            data = bytearray(os.fstat(fh.fileno()).st_size)
            if fh.readinto(data) != len(data):
                return None
    except OSError:
        return None
    if len(data) < 8 or data[:4] not in (b"II*\x00", b"MM\x00*"):
        return None
    order = "<" if data[:2] == b"II" else ">"
    (ifd,) = struct.unpack_from(order + "I", data, 4)
    e = _entries(data, order, ifd)
    if e is None:
        return None
    if any(tag not in _READ and tag not in _HARMLESS for tag in e):
        return None

    def one(tag, default=None):
        v = e.get(tag, None if default is None else (default,))
        return None if v is None or len(v) != 1 else v[0]

    w, h, bits = one(_IMAGE_WIDTH), one(_IMAGE_LENGTH), one(_BITS)
    if not w or not h or bits not in (8, 16):
        return None
    if (one(_COMPRESSION, 1), one(_PHOTOMETRIC), one(_SAMPLES, 1), one(_ORIENTATION, 1), one(_PLANAR, 1),
            one(_PREDICTOR, 1), one(_SAMPLE_FORMAT, 1)) != (1, 1, 1, 1, 1, 1, 1):
        return None
    offsets, counts = e.get(_STRIP_OFFSETS), e.get(_STRIP_BYTES)
    rows = one(_ROWS_PER_STRIP, 2 ** 32 - 1)
    if not offsets or not counts or len(offsets) != len(counts) or not rows:
        return None
    row_bytes = w * bits // 8
    if len(offsets) != -(-h // min(rows, h)):
        return None
    need = [row_bytes * min(rows, h - k * rows) for k in range(len(offsets))]
    if any(c < n or o + n > len(data) for o, c, n in zip(offsets, counts, need)):
        return None
    dtype = np.dtype(order + ("u1" if bits == 8 else "u2"))
    if dtype.byteorder in ("=", "|") and all(o == offsets[0] + sum(need[:k]) for k, o in enumerate(offsets)):
        # the strips one after the other, in the machine's byte order: the file's buffer is the array
        return np.frombuffer(data, dtype, h * w, offsets[0]).reshape(h, w)
    out = np.empty((h, w), dtype.newbyteorder("="))
    flat = out.reshape(-1).view(np.uint8)
    at = 0
    for o, n in zip(offsets, need):
        flat[at:at + n] = np.frombuffer(data, np.uint8, n, o)
        at += n
    if dtype.byteorder not in ("=", "|"):  # 16-bit samples in the other byte order than the machine's
        out.byteswap(inplace=True)
    return out


__all__ = ["read_tiff_gray"]
