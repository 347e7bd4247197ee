"""The centre of a highlight spot cut by a ball in front (tracking.chamber_cut)."""

import math

import numpy as np

from tracking.chamber_cut import cap_shift, chord_height, cut_direction
from tracking.chamber_front import spot_samples
from tracking.chamber_highlight import spot_areas


def _fine_disc(rho, n=801):
    g = np.linspace(-rho, rho, n)
    x, y = np.meshgrid(g, g)
    inside = x * x + y * y < rho * rho
    return x[inside], y[inside]


def test_cap_shift_matches_brute_force_centroid():
    rho = 3.6
    x, y = _fine_disc(rho)
    for frac in (0.35, 0.5, 0.7, 0.9):
        h = float(chord_height(np.array([frac]), rho)[0])
        keep = x < h  # the cap beyond the chord (x >= h) hidden
        assert abs(keep.mean() - frac) < 2e-3
        want = -x[keep].mean()  # the rest's centroid lies away from the cap
        assert abs(float(cap_shift(np.array([frac]), rho)[0]) - want) < 5e-3
    assert abs(float(cap_shift(np.array([1.0]), rho)[0])) < 1e-6


def _cut_spot(centre, rho, u, frac):
    """Pixel samples of a disc (centre, rho) less the cap beyond the chord across u."""
    h = float(chord_height(np.array([frac]), rho)[0])
    gx, gy = np.meshgrid(np.arange(0, 40), np.arange(0, 40))
    d = np.column_stack([gx.ravel(), gy.ravel()]).astype(float) - centre
    on = ((d ** 2).sum(axis=1) < rho * rho) & (d @ u < h)
    return np.column_stack([gx.ravel(), gy.ravel()])[on].astype(float)


def test_cut_direction_finds_the_whole_spot():
    rng = np.random.default_rng(3)
    rho = 3.6
    for _ in range(20):
        a = rng.uniform(0, 2 * math.pi)
        u = np.array([math.cos(a), math.sin(a)])
        c = rng.uniform(18, 22, size=2)
        frac = rng.uniform(0.45, 0.65)
        px = _cut_spot(c, rho, u, frac)
        naive_err = np.hypot(*(px.mean(axis=0) - c))
        s = cut_direction(px, len(px) / (math.pi * rho * rho), rho)
        assert s is not None
        assert np.hypot(*(s - c)) < 0.5 < naive_err


def test_cut_direction_unsure_side_is_refused():
    rho = 3.6
    px = _cut_spot(np.array([20.0, 20.0]), rho, np.array([1.0, 0.0]), 1.0)  # a whole disc: no side
    assert cut_direction(px, 0.6, rho, min_margin=0.3) is None


def test_spot_samples_count_as_spot_areas():
    rng = np.random.default_rng(5)
    frame = rng.integers(40, 60, size=(60, 60)).astype(np.uint8)
    yy, xx = np.mgrid[:60, :60]
    frame[(xx - 31.0) ** 2 + (yy - 28.0) ** 2 < 3.5 ** 2] = 250
    frame[(xx - 33.0) ** 2 + (yy - 28.0) ** 2 < 2.0 ** 2] = 40  # cut
    xy = np.array([30.0, 30.0])
    px = spot_samples(frame, xy, 14.0)
    assert len(px) == int(spot_areas(frame, xy[None, :], 14.0)[0])
    assert len(px) > 10 and (frame[px[:, 1].astype(int), px[:, 0].astype(int)] == 250).all()
