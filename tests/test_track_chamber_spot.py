"""The highlight's size (tracking.chamber_highlight.spot_radius) and the centroid window it sets."""

import math

import numpy as np
import pytest

from tracking.chamber_highlight import highlight_centroid, spot_radius


def _balls(rng, spot_r, n=6, r=14.0, size=200, bits=8):
    """Dark discs on a grey wall, each with a clipped highlight about ``spot_r`` [px] in radius, up-left."""
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    img = np.full((size, size), 0.45)
    centres = []
    for k in range(n):
        cx, cy = 30.0 + 28.3 * (k % 5) + rng.uniform(-0.5, 0.5), 40.0 + 60.0 * (k // 5) + rng.uniform(-0.5, 0.5)
        d = np.hypot(xx - cx, yy - cy)
        img[d < r] = 0.2 + 0.1 * (1 - d[d < r] / r)
        hx, hy = cx - 3.3, cy - 4.1
        near = d < r
        # the mirror image of the light, clipped at full scale: a plateau with a shoulder
        img[near] = np.minimum(1.0, img[near] + 1.2 * np.exp(-((xx[near] - hx) ** 2 + (yy[near] - hy) ** 2)
                                                             / (2 * (0.8 * spot_r) ** 2)))
        centres.append((cx, cy))
    img = img + rng.normal(0, 0.004, img.shape)
    q = np.clip(np.round(img * (2**bits - 1)), 0, 2**bits - 1).astype(np.uint8 if bits == 8 else np.uint16)
    return q, np.array(centres), r


def _spot_radius_plain(frame, xy, r, scale, inner_frac=0.45, ring_frac=0.75):
    """The same measure written out with whole-array numpy (the brute-force reference)."""
    h, w = frame.shape
    yy, xx = np.mgrid[0:h, 0:w]
    areas = []
    for cx, cy in xy:
        d2 = (xx - cx) ** 2 + (yy - cy) ** 2
        v = frame * scale
        best = v[d2 < (inner_frac * r) ** 2].max()
        ring = v[(d2 >= (inner_frac * r) ** 2) & (d2 < (ring_frac * r) ** 2)]
        half = 0.5 * (best + np.median(ring))
        areas.append(int(((d2 < (ring_frac * r) ** 2) & (v > half)).sum()))
    return math.sqrt(np.median(areas) / math.pi)


@pytest.mark.parametrize("bits", [8, 16])
def test_spot_radius_is_the_plain_count_s(rng, bits):
    frame, xy, r = _balls(rng, 3.5, bits=bits)
    scale = 1.0 / (2**bits - 1)
    assert spot_radius(frame, xy, r, scale=scale) == pytest.approx(_spot_radius_plain(frame, xy, r, scale), abs=1e-12)


def test_spot_radius_follows_the_highlight_s_size(rng):
    small = spot_radius(*_balls(rng, 1.2)[:2], 14.0, scale=1 / 255)
    large = spot_radius(*_balls(rng, 3.0)[:2], 14.0, scale=1 / 255)
    assert small < 2.0 and 3.0 < large < 4.2
    assert math.isnan(spot_radius(np.zeros((50, 50), np.uint8), np.zeros((0, 2)), 14.0))


def test_a_window_as_wide_as_the_spot_finds_its_centre(rng):
    """A clipped highlight: its brightest sample is anywhere on the plateau; a 5 x 5 window round that
    sample misses part of it, one of the spot's radius takes it whole."""
    frame, xy, r = _balls(rng, 3.0, n=10)
    true = xy + [-3.3, -4.1]
    narrow = highlight_centroid(frame, xy, r, scale=1 / 255, reach_px=2)
    wide = highlight_centroid(frame, xy, r, scale=1 / 255, reach_px=int(round(spot_radius(frame, xy, r, scale=1 / 255))))
    err_n = np.hypot(*(narrow - true).T)
    err_w = np.hypot(*(wide - true).T)
    assert np.sqrt(np.mean(err_w**2)) < 0.2 < np.sqrt(np.mean(err_n**2))
