"""Reading plain greyscale PNG frames: the compressed stream inflated in one call, the rows unfiltered.

A frame folder's PNG files are decoded about once per tracked frame, and for an
800x800 8-bit frame OpenCV's reader (libpng, row by row) takes a few tenths of
a millisecond more than inflating the image data in one ``zlib`` call and
undoing the five PNG row filters (None, Sub, Up, Average, Paeth) in a numba
loop.  Only the plain case is read here: greyscale (colour type 0), 8 or 16
bits, not interlaced, and no chunk that could change the samples (a palette,
transparency, significant bits, gamma ...: only ``IHDR``, ``IDAT``, ``IEND``
and the text, time and pixel-size chunks are allowed); anything else, or
anything malformed, returns None and the caller reads the file with OpenCV.
The samples are those OpenCV returns (16-bit ones in the machine's byte order).

Where the ``isal`` package (Intel's ISA-L) is installed, the stream is
inflated by it in one call into a buffer of the known size, checksum
included: an 800x800 8-bit frame of the POV-Ray clips (level-1 deflate) takes
1.6 ms, against 2.2 ms with libdeflate and 4.9 ms with zlib (CPU, one core).
Without it, ``zlib`` does the same (the samples are the same either way).
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
from numba import njit

try:  # ISA-L: inflates the same stream about three times faster than zlib
    from isal import isal_zlib as _isal
except ImportError:  # pragma: no cover - the package is optional
    _isal = None

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Chunks that do not change the samples.
_HARMLESS = {b"IHDR", b"IDAT", b"IEND", b"tEXt", b"zTXt", b"iTXt", b"tIME", b"pHYs"}


@njit(cache=True)
def _unfilter(raw, h, stride, bpp, out):
    """Undo the PNG row filters of ``raw`` (h rows of 1 + stride bytes) into ``out`` (h, stride) uint8.

    Returns False on an unknown filter type.
    """
    for y in range(h):
        base = y * (stride + 1) + 1
        ft = raw[base - 1]
        row = out[y]
        if ft == 0:
            for x in range(stride):
                row[x] = raw[base + x]
        elif ft == 1 and bpp == 1:
            # a running sum kept in a register (through the row it waits on each store)
            acc = np.uint8(0)
            for x in range(stride):
                acc = np.uint8((raw[base + x] + acc) & 255)
                row[x] = acc
        elif ft == 1 and bpp == 2 and stride % 2 == 0:
            # 16-bit samples: the high and the low bytes are two running sums of their own, each in a
            # register (the plain loop below waits on the store two bytes back: 2.4 ms an 800x800 frame)
            hi = np.uint8(0)
            lo = np.uint8(0)
            for x in range(0, stride, 2):
                hi = np.uint8((raw[base + x] + hi) & 255)
                lo = np.uint8((raw[base + x + 1] + lo) & 255)
                row[x] = hi
                row[x + 1] = lo
        elif ft == 1:
            for x in range(min(bpp, stride)):
                row[x] = raw[base + x]
            for x in range(bpp, stride):
                row[x] = (raw[base + x] + row[x - bpp]) & 255
        elif ft == 2:
            if y == 0:
                for x in range(stride):
                    row[x] = raw[base + x]
            else:
                up = out[y - 1]
                for x in range(stride):
                    row[x] = (raw[base + x] + up[x]) & 255
        elif ft == 3:
            for x in range(stride):
                a = np.int32(row[x - bpp]) if x >= bpp else np.int32(0)
                b = np.int32(out[y - 1, x]) if y > 0 else np.int32(0)
                row[x] = (raw[base + x] + ((a + b) >> 1)) & 255
        elif ft == 4:
            for x in range(stride):
                a = np.int32(row[x - bpp]) if x >= bpp else np.int32(0)
                b = np.int32(out[y - 1, x]) if y > 0 else np.int32(0)
                c = np.int32(out[y - 1, x - bpp]) if (y > 0 and x >= bpp) else np.int32(0)
                p = a + b - c
                pa = abs(p - a)
                pb = abs(p - b)
                pc = abs(p - c)
                if pa <= pb and pa <= pc:
                    pr = a
                elif pb <= pc:
                    pr = b
                else:
                    pr = c
                row[x] = (raw[base + x] + pr) & 255
        else:
            return False
    return True


def _inflate(parts, size):
    """The zlib stream split over ``parts`` (buffers) inflated: bytes, or None if it is damaged or does not end.

    ``size`` is the length it should inflate to (the output buffer's size; a
    stream of another length fails the caller's length test).
    """
    if _isal is not None:
        stream = parts[0] if len(parts) == 1 else b"".join(parts)
        try:
            return _isal.decompress(stream, 15, size)
        except _isal.error:
            return None
    inflate = zlib.decompressobj()
    out = []
    try:
        for part in parts:
            out.append(inflate.decompress(part))
        out.append(inflate.flush())
    except zlib.error:
        return None
    if not inflate.eof:
        return None
    return out[0] if len(out) == 1 else b"".join(out)


def read_png_gray(path) -> np.ndarray | None:
    """The samples ``(H, W)`` (uint8 or uint16) of a plain greyscale PNG file, or None (see the module notes).

    None means "not read here" (another colour type, interlacing, a chunk that
    could change the samples, a damaged file): read it with OpenCV instead.
    """
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError:
        return None
    if len(data) < 33 or data[:8] != _SIGNATURE or data[12:16] != b"IHDR":
        return None
    w, h, depth, colour, method, filt, interlace = struct.unpack(">IIBBBBB", data[16:29])
    if colour != 0 or depth not in (8, 16) or method != 0 or filt != 0 or interlace != 0 or w == 0 or h == 0:
        return None
    bpp = depth // 8
    stride = w * bpp
    size = h * (stride + 1)
    view = memoryview(data)
    parts = []
    pos = 8
    end = False
    while pos + 8 <= len(data):
        n, kind = struct.unpack_from(">I4s", data, pos)
        if kind not in _HARMLESS or pos + 12 + n > len(data):
            return None
        if kind == b"IDAT":
            parts.append(view[pos + 8:pos + 8 + n])  # no copy of the chunk
        elif kind == b"IEND":
            end = True
            break
        pos += 12 + n
    if not end or not parts:
        return None
    raw = _inflate(parts, size)
    if raw is None or len(raw) != size:
        return None
    out = np.empty((h, stride), np.uint8)
    if not _unfilter(np.frombuffer(raw, np.uint8), h, stride, bpp, out):
        return None
    if depth == 8:
        return out
    return out.view(">u2").astype(np.uint16)


__all__ = ["read_png_gray"]
