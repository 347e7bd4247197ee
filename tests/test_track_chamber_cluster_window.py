"""A cluster patch's window (tracking.chamber_cluster._window, compiled) against the numpy/OpenCV form."""

import numpy as np
import pytest

from tracking.chamber_cluster import _PATCH_DOWN, _window, _window_plain, uncovered_patches


def _scene(rng, shape, dtype):
    """Dark blobs on a light background with noise, a drum mask and a few detections."""
    h, w = shape
    top = 200 if dtype == np.uint8 else 3000
    img = np.full(shape, top, float)
    yy, xx = np.mgrid[0:h, 0:w]
    centres = rng.uniform([0, 0], [w, h], (14, 2))
    for cx, cy in centres:
        img[(xx - cx) ** 2 + (yy - cy) ** 2 < rng.uniform(6, 11) ** 2] = 0.3 * top
    img += rng.normal(0, 0.05 * top, shape)
    img = np.clip(img, 0, np.iinfo(dtype).max).astype(dtype)
    mask = (((xx - w / 2) ** 2 + (yy - h / 2) ** 2) < (0.47 * min(h, w)) ** 2).astype(np.uint8)
    found = centres[:5] + rng.normal(0, 2, (5, 2))
    return img, mask, found, 0.65 * top


@pytest.mark.parametrize("shape", [(121, 137), (120, 136)])  # odd sizes: the reduced copy misses a row / column
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("use_mask", [True, False])
def test_window_equals_the_plain_form(rng, shape, dtype, use_mask):
    r = 8.3
    pad = int(np.ceil(2 * r + 2))
    n_seen = 0
    for _ in range(4):
        img, mask, found, thr = _scene(rng, shape, dtype)
        m = mask if use_mask else None
        n, labels, stats = uncovered_patches(img, thr, found, r, scale=1.0, mask=m)
        h, w = shape
        for lab in range(1, n):
            x0, y0, bw, bh, _ = stats[lab].tolist()
            xa, ya = max(0, x0 - pad), max(0, y0 - pad)
            xb, yb = min(w, x0 + bw + pad), min(h, y0 + bh + pad)
            near = found[(found[:, 0] > xa - r - 2) & (found[:, 0] < xb + r + 2)]
            fast = _window(img, thr, 1.0, m, labels, lab, xa, ya, xb, yb, (x0, y0, x0 + bw, y0 + bh), near, r)
            sil, free = _window_plain(img, thr, 1.0, m, labels, lab, xa, ya, xb, yb, near, r)
            assert np.array_equal(fast[0], sil)
            assert np.array_equal(fast[1], free)
            assert fast[2] == int(free.sum())
            n_seen += int(free.sum() > 0)
    assert n_seen > 5  # the windows hold free pixels to compare


def test_window_leaves_float_frames_to_the_plain_form(rng):
    img, mask, found, thr = _scene(rng, (64, 64), np.uint8)
    n, labels, stats = uncovered_patches(img.astype(np.float32), thr, found, 8.0, mask=mask)
    assert _window(img.astype(np.float32), thr, 1.0, mask, labels, 1, 0, 0, 64, 64, (0, 0, 64, 64), found, 8.0) is None
    assert _PATCH_DOWN >= 1
