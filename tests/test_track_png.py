"""The plain greyscale PNG reader: OpenCV's samples for every row filter and depth, None otherwise."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

import tracking.png as png_mod  # noqa: E402
from tracking.png import read_png_gray  # noqa: E402


@pytest.fixture(autouse=True, params=["zlib", "isal"])
def inflater(request, monkeypatch):
    """Every test with each way of inflating the stream (ISA-L where it is installed)."""
    if request.param == "zlib":
        monkeypatch.setattr(png_mod, "_isal", None)
    else:
        monkeypatch.setattr(png_mod, "_isal", pytest.importorskip("isal.isal_zlib"))
    return request.param


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def _filter_row(ft, row, prev, bpp):
    """PNG filter ``ft`` of one row of bytes (the encoder's side, written out plainly)."""
    out = np.zeros(len(row), np.int64)
    for x in range(len(row)):
        a = int(row[x - bpp]) if x >= bpp else 0
        b = int(prev[x])
        c = int(prev[x - bpp]) if x >= bpp else 0
        if ft == 0:
            pr = 0
        elif ft == 1:
            pr = a
        elif ft == 2:
            pr = b
        elif ft == 3:
            pr = (a + b) // 2
        else:
            p = a + b - c
            pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
            pr = a if (pa <= pb and pa <= pc) else (b if pb <= pc else c)
        out[x] = (int(row[x]) - pr) % 256
    return out.astype(np.uint8)


def _png(img: np.ndarray, filters, *, colour=0, interlace=0, extra=(), idat_parts=3) -> bytes:
    """A PNG file of greyscale ``img`` (uint8 or uint16) with row ``y`` filtered by ``filters[y % len]``."""
    depth = 16 if img.dtype == np.uint16 else 8
    h, w = img.shape
    rows = img.astype(">u2").view(np.uint8).reshape(h, -1) if depth == 16 else img
    bpp = depth // 8
    raw = bytearray()
    prev = np.zeros(rows.shape[1], np.uint8)
    for y in range(h):
        ft = filters[y % len(filters)]
        raw.append(ft)
        raw += _filter_row(ft, rows[y], prev, bpp).tobytes()
        prev = rows[y]
    comp = zlib.compress(bytes(raw), 6)
    cut = np.linspace(0, len(comp), idat_parts + 1).astype(int)
    out = b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, interlace))
    for kind, data in extra:
        out += _chunk(kind, data)
    for a, b in zip(cut[:-1], cut[1:]):
        out += _chunk(b"IDAT", comp[a:b])
    return out + _chunk(b"IEND", b"")


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_every_filter_reads_as_opencv_does(tmp_path, dtype):
    rng = np.random.default_rng(3)
    top = 255 if dtype == np.uint8 else 4095
    img = rng.integers(0, top + 1, (23, 37)).astype(dtype)
    img[5:12, 4:30] = top // 3  # flat patches too (runs of equal samples)
    for filters in ([0], [1], [2], [3], [4], [4, 2, 1, 3, 0]):
        path = tmp_path / f"f{''.join(map(str, filters))}.png"
        path.write_bytes(_png(img, filters))
        got = read_png_gray(path)
        ref = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        assert ref is not None and np.array_equal(ref, img)  # the test's own encoder is right
        assert got is not None and got.dtype == ref.dtype and got.shape == ref.shape
        assert np.array_equal(got, ref), filters


def test_opencv_written_frames_read_the_same(tmp_path):
    rng = np.random.default_rng(4)
    img8 = (rng.normal(120, 40, (64, 80)).clip(0, 255)).astype(np.uint8)
    img16 = (rng.normal(2000, 600, (64, 80)).clip(0, 4095)).astype(np.uint16)
    for k, img in enumerate((img8, img16)):
        for level in (0, 1, 9):
            path = tmp_path / f"cv{k}_{level}.png"
            cv2.imwrite(str(path), img, [cv2.IMWRITE_PNG_COMPRESSION, level])
            assert np.array_equal(read_png_gray(path), cv2.imread(str(path), cv2.IMREAD_UNCHANGED))


def test_other_pngs_are_left_to_opencv(tmp_path):
    img = np.arange(12 * 10, dtype=np.uint8).reshape(12, 10)
    cases = {
        "colour": _png(np.repeat(img, 3, axis=1), [1], colour=2),  # RGB rows
        "interlaced": _png(img, [1], interlace=1),
        "transparency": _png(img, [1], extra=[(b"tRNS", b"\x00\x05")]),
        "gamma": _png(img, [1], extra=[(b"gAMA", struct.pack(">I", 45455))]),
        "truncated": _png(img, [1])[:-30],
        "no image data": _png(img, [1], idat_parts=0),
        "not png": b"GIF89a" + bytes(40),
    }
    for name, data in cases.items():
        path = tmp_path / f"{name}.png"
        path.write_bytes(data)
        assert read_png_gray(path) is None, name
    assert read_png_gray(tmp_path / "missing.png") is None
    # harmless chunks (text) are skipped
    path = tmp_path / "text.png"
    path.write_bytes(_png(img, [1], extra=[(b"tEXt", b"Comment\x00frame")]))
    assert np.array_equal(read_png_gray(path), img)


def test_frame_folder_reads_through_it(tmp_path):
    from tracking.video import open_video

    rng = np.random.default_rng(5)
    frames = [rng.integers(0, 256, (30, 40)).astype(np.uint8) for _ in range(3)]
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / f"frame_{i:05d}.png"), f)
    (folder / "frame_00003.png").write_bytes(_png(np.repeat(frames[0], 3, axis=1)[:, :40], [1]))  # plain too
    with open_video(folder, fps=100.0) as rd:
        got = [f for _, f in rd]
    assert all(np.array_equal(a, b) for a, b in zip(got, frames + [np.repeat(frames[0], 3, axis=1)[:, :40]]))


def test_damaged_streams_are_refused(tmp_path):
    img = np.arange(20 * 16, dtype=np.uint8).reshape(20, 16)
    good = _png(img, [1], idat_parts=1)
    at = good.index(b"IDAT") + 4
    n = struct.unpack(">I", good[at - 8:at - 4])[0]
    cases = {
        "checksum": good[:at + n - 1] + bytes([good[at + n - 1] ^ 1]) + good[at + n:],  # adler32's last byte
        "cut short": _png(img[:-1], [1], idat_parts=1).replace(struct.pack(">II", 16, 19), struct.pack(">II", 16, 20)),
        "too long": _png(np.vstack([img, img[:1]]), [1], idat_parts=1).replace(struct.pack(">II", 16, 21),
                                                                             struct.pack(">II", 16, 20)),
    }
    for name, data in cases.items():
        path = tmp_path / f"{name.replace(' ', '_')}.png"
        path.write_bytes(data)
        assert read_png_gray(path) is None, name
