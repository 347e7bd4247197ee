"""The plain greyscale TIFF reader: OpenCV's samples for both byte orders, depths and strip layouts, None otherwise."""

from __future__ import annotations

import struct

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from tracking.tiff import read_tiff_gray  # noqa: E402
from tracking.video import _read_frame  # noqa: E402


def _tiff(img, order="<", rows_per_strip=None, ifd_first=False, reverse_strips=False, extra=(), drop=(), photometric=1):
    """A TIFF file's bytes holding ``img`` (H, W) uint8 / uint16 uncompressed, written plainly.

    ``extra``: further entries ``(tag, type, values)``; ``drop``: tags left out;
    ``reverse_strips``: the strips stored last first (offsets still in row order).
    """
    h, w = img.shape
    bits = img.dtype.itemsize * 8
    rps = h if rows_per_strip is None else rows_per_strip
    data = img.astype(img.dtype.newbyteorder(order)).tobytes()
    row_bytes = w * img.dtype.itemsize
    strips = [data[k * rps * row_bytes:(k + 1) * rps * row_bytes] for k in range(-(-h // rps))]
    entries = {256: (4, [w]), 257: (4, [h]), 258: (3, [bits]), 259: (3, [1]), 262: (3, [photometric]),
               273: (4, None), 277: (3, [1]), 278: (4, [rps]), 279: (4, [len(s) for s in strips]), 284: (3, [1])}
    for tag in drop:
        entries.pop(tag)
    for tag, typ, values in extra:
        entries[tag] = (typ, list(values))
    n = len(entries)
    ifd_size = 2 + 12 * n + 4
    # out-of-line values (more than 4 bytes) go after the directory
    def layout(first_free):
        blobs, at = {}, first_free
        for tag, (typ, values) in sorted(entries.items()):
            size = {3: 2, 4: 4, 1: 1, 2: 1}[typ] * (len(values) if values is not None else len(strips))
            if size > 4:
                blobs[tag] = at
                at += size
        return blobs, at
    if ifd_first:
        ifd_at = 8
        blobs, end = layout(ifd_at + ifd_size)
        data_at = end
    else:
        data_at = 8
        ifd_at = 8 + len(data)
        blobs, end = layout(ifd_at + ifd_size)
    order_strips = list(range(len(strips)))[::-1] if reverse_strips else list(range(len(strips)))
    offsets, at = [0] * len(strips), data_at
    for k in order_strips:
        offsets[k] = at
        at += len(strips[k])
    entries[273] = (4, offsets) if 273 not in drop else None
    entries = {t: v for t, v in entries.items() if v is not None}
    body = bytearray(max(at, end))
    body[:8] = (b"II*\x00" if order == "<" else b"MM\x00*") + struct.pack(order + "I", ifd_at)
    for k, at_k in enumerate(offsets):
        body[at_k:at_k + len(strips[k])] = strips[k]
    code = {3: "H", 4: "I", 1: "B", 2: "c"}
    ifd = bytearray(struct.pack(order + "H", len(entries)))
    for tag, (typ, values) in sorted(entries.items()):
        packed = struct.pack(f"{order}{len(values)}{code[typ]}", *values)
        if len(packed) > 4:
            body[blobs[tag]:blobs[tag] + len(packed)] = packed
            ifd += struct.pack(order + "HHII", tag, typ, len(values), blobs[tag])
        else:
            ifd += struct.pack(order + "HHI", tag, typ, len(values)) + packed.ljust(4, b"\x00")
    ifd += b"\x00\x00\x00\x00"
    body[ifd_at:ifd_at + len(ifd)] = ifd
    return bytes(body)


def _img(dtype, shape=(23, 17), seed=0):
    hi = 256 if dtype == np.uint8 else 4096
    return np.random.default_rng(seed).integers(0, hi, shape).astype(dtype)


@pytest.mark.parametrize("order", ["<", ">"])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("layout", [dict(), dict(rows_per_strip=5), dict(rows_per_strip=1, reverse_strips=True),
                                    dict(rows_per_strip=4, ifd_first=True)])
def test_plain_files_read_as_written_and_as_opencv_reads_them(tmp_path, order, dtype, layout):
    img = _img(dtype)
    p = tmp_path / "f.tiff"
    p.write_bytes(_tiff(img, order, extra=[(270, 2, [b"x"] * 6), (282, 4, [72])], **layout))
    got = read_tiff_gray(p)
    assert got is not None and got.dtype == img.dtype and got.dtype.isnative
    np.testing.assert_array_equal(got, img)
    np.testing.assert_array_equal(got, cv2.imread(str(p), cv2.IMREAD_UNCHANGED))
    got[0, 0] = 1  # writable


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_files_opencv_writes_uncompressed(tmp_path, dtype):
    img = _img(dtype, (40, 31), seed=3)
    p = tmp_path / "f.tif"
    assert cv2.imwrite(str(p), img, [cv2.IMWRITE_TIFF_COMPRESSION, 1])
    np.testing.assert_array_equal(read_tiff_gray(p), cv2.imread(str(p), cv2.IMREAD_UNCHANGED))


@pytest.mark.parametrize("case", ["compressed", "white_is_zero", "signed", "tiled", "unknown_tag", "three_samples",
                                  "no_offsets", "truncated", "not_tiff", "bigtiff", "missing"])
def test_anything_else_is_left_to_opencv(tmp_path, case):
    img = _img(np.uint8)
    p = tmp_path / "f.tiff"
    files = {
        "compressed": lambda: _tiff(img, extra=[(259, 3, [5])]),
        "white_is_zero": lambda: _tiff(img, photometric=0),
        "signed": lambda: _tiff(img, extra=[(339, 3, [2])]),
        "tiled": lambda: _tiff(img, extra=[(322, 3, [16])]),
        "unknown_tag": lambda: _tiff(img, extra=[(50000, 3, [1])]),
        "three_samples": lambda: _tiff(img, extra=[(277, 3, [3])]),
        "no_offsets": lambda: _tiff(img, drop=[273]),
        "truncated": lambda: _tiff(img)[:200],
        "not_tiff": lambda: b"\x89PNG\r\n\x1a\n" + bytes(100),
        "bigtiff": lambda: b"II+\x00" + bytes(100),
    }
    if case != "missing":
        p.write_bytes(files[case]())
    assert read_tiff_gray(p) is None


def test_frames_opencv_reads_otherwise_come_through_opencv(tmp_path):
    img = _img(np.uint8, (30, 20), seed=5)
    p = tmp_path / "f.tiff"
    assert cv2.imwrite(str(p), img, [cv2.IMWRITE_TIFF_COMPRESSION, 5])  # LZW
    assert read_tiff_gray(p) is None
    np.testing.assert_array_equal(_read_frame(cv2, p), img)
    q = tmp_path / "g.tiff"
    q.write_bytes(_tiff(img, ">", rows_per_strip=3))
    np.testing.assert_array_equal(_read_frame(cv2, q), img)
