"""The plate mirrored in a front-lit ball's lower half (tracking/mirror.py, the drop tracker's use of it).

A polished plate shows in the lower half of a shiny ball as a band brighter than
the shading model; on ray-traced footage it pulled the centre up by up to 0.04 px
(benchmarks/track_unseen_causes.py).  The balls here are drawn with the fit's own
shading model (tracking.refine._eval), so that the band is the only thing the
model does not describe; the slow test in tests/test_track_unseen.py checks the
effect on a ray-traced clip.
"""

from __future__ import annotations

import math

import numpy as np

from tracking import drop
from tracking.drop import DropTracker
from tracking.mirror import plate_side_residual
from tracking.refine import _NP, _eval

PLATE_Y = 300.0
BG = 0.06


def _ball(h, w, p, band, rng, plate=(PLATE_Y, 0.0), noise=0.006):
    """Float image: background, the shaded model ``p`` and ``band`` added on its plate side."""
    jm = np.zeros((1, _NP))
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    img = np.where(yy > plate[0] + plate[1] * xx, 0.2, p[4])
    cx, cy, r, s = p[0], p[1], p[2], p[3]
    for y in range(int(cy - r - 5), int(cy + r + 6)):
        for x in range(int(cx - r - 5), int(cx + r + 6)):
            if y > plate[0] + plate[1] * x:
                continue
            d = math.hypot(x - cx, y - cy)
            e = 1.0 / (1.0 + math.exp(-1.702 * (r - d) / s))
            below = min(1.0, max(0.0, (y - cy) - plate[1] * (x - cx) + 0.5))
            img[y, x] = _eval(p, float(x), float(y), cx, cy, True, jm, 0, False) + band * e * below
    return img + rng.normal(0.0, noise, img.shape) if noise else img


def _params(x, y, a=-0.02, light=(0.5, -0.6, 0.5)):
    # lit from the upper right and the front, the side away from the light as dark as the wall
    return np.array([x, y, 10.0, 0.5, BG, 0.0, 0.0, a, *light, 0.3])


def _clip(band, n=40, a=-0.02, seed=5):
    """uint8 frames of a front-lit ball falling towards the plate, its centres and the gravity."""
    g = 9.81 * 4000.0 / 1000.0**2  # px per frame^2
    ys = 120.0 + 0.5 * g * np.arange(n) ** 2
    rng = np.random.default_rng(seed)
    frames = [np.clip(np.rint(_ball(340, 120, _params(60.3, y, a), band, rng) * 255), 0, 255).astype(np.uint8)
              for y in ys]
    return frames, 60.3, ys, g


def _track(frames, g):
    tr = DropTracker(accel=(0.0, g), plate_line=(PLATE_Y, 0.0))
    for i, f in enumerate(frames):
        tr.step(f, i)
    (t,) = tr.tracks()
    return tr, t


def test_plate_side_residual_is_the_band_a_fit_left_out():
    rng = np.random.default_rng(0)
    for slope in (0.0, 0.05):
        plate = (PLATE_Y, slope)
        p = _params(60.3, 150.4)
        for band in (0.0, 0.05):
            img = _ball(340, 120, p, band, rng, plate=plate, noise=0.0).astype(np.float32)
            res = plate_side_residual(img, p, scale=1.0, plate_line=plate, inner_frac=0.6, lower_rim_px=2.0)
            # the band fully covers the pixels 2 px or more inside the rim, up to the half-pixel
            # smoothing at the parallel through the centre
            assert abs(res - band) < 0.1 * 0.05 + 1e-6, (slope, band, res)
    # only the pixels of the sectors given count: the band's right half alone
    img = _ball(340, 120, p, 0.05, rng, noise=0.0).astype(np.float32)
    img[:, :60] = BG  # the ball's left half wiped out: far below the model there
    right = np.zeros(16, bool)
    right[[0, 1, 2, 3]] = True  # 0 to 90 degrees from +x towards +y (down): lower right
    res = plate_side_residual(img, p, scale=1.0, plate_line=(PLATE_Y, 0.0), inner_frac=0.6, lower_rim_px=2.0,
                              sectors=right)
    assert abs(res - 0.05) < 0.005, res


def test_a_fit_with_lower_rim_px_uses_no_pixel_inside_the_band_on_the_plate_side():
    from tracking.refine import _ALL_SECTORS, _EMPTY_MASK, _select

    rng = np.random.default_rng(1)
    cx, cy, r = 60.3, 150.4, 10.0
    img = _ball(340, 120, _params(cx, cy), 0.05, rng)
    cap = 64 * 64
    cands = np.array([[cx, cy, r, 0.5]])
    plate = np.array([1.0, PLATE_Y, 0.1])  # a sloped plate: the band's edge is parallel to it
    sel = []
    for lower in (0.0, 2.0):
        bufs = [np.empty(cap) for _ in range(3)]
        n = _select(img, 1.0, _EMPTY_MASK, False, cx, cy, r, 0.6, 3.5, cands, 0, False, plate, _ALL_SECTORS,
                    *bufs, cap, 0.0, lower)
        sel.append({(int(x), int(y)) for x, y in zip(bufs[0][:n], bufs[1][:n])})
    full, rim_only = sel
    assert rim_only < full
    for x, y in full - rim_only:  # what was left out: inside the band, on the plate's side
        assert math.hypot(x - cx, y - cy) < r - 2.0 and (y - cy) - 0.1 * (x - cx) > 0
    for x, y in rim_only:
        assert math.hypot(x - cx, y - cy) >= r - 2.0 or (y - cy) - 0.1 * (x - cx) <= 0


def test_tracker_judges_which_ball_mirrors_the_plate():
    frames, x, ys, g = _clip(band=0.08)
    tr, t = _track(frames, g)
    assert t.model == "shaded" and tr._lit[t.pid] and tr._mirror[t.pid] is True, tr._mirror_seen
    frames, x, ys, g = _clip(band=0.0)
    tr, t = _track(frames, g)
    assert tr._lit[t.pid] and tr._mirror[t.pid] is False, tr._mirror_seen


def test_ball_without_reflection_is_tracked_as_with_the_whole_band(monkeypatch):
    """Judged not to mirror the plate, a ball's track is what fits on the whole band give
    (the frames fitted during the judgement are fitted again, ``_REFIT_EARLY``)."""
    frames, x, ys, g = _clip(band=0.0)
    _, t = _track(frames, g)
    monkeypatch.setattr(drop, "_LOWER_RIM_PX", None)
    _, t0 = _track(frames, g)
    assert t.frames == t0.frames
    d = np.hypot(np.subtract(t.x, t0.x), np.subtract(t.y, t0.y))
    assert d.max() < 0.01, d.round(4)


def test_silhouette_is_not_judged():
    # a dark ball on the bright wall (a < 0 all over, no light): nothing mirrored to judge
    g = 9.81 * 4000.0 / 1000.0**2
    rng = np.random.default_rng(3)
    frames = []
    for i in range(30):
        y = 120.0 + 0.5 * g * i * i
        p = np.array([60.3, y, 10.0, 0.5, 0.8, 0.0, 0.0, -0.7, 0.0, 0.0, 0.05, 0.1])
        img = _ball(340, 120, p, 0.0, rng)
        frames.append(np.clip(np.rint(img * 255), 0, 255).astype(np.uint8))
    tr, t = _track(frames, g)
    assert not tr._lit.get(t.pid, False) and t.pid not in tr._mirror_seen
