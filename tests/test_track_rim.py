"""Front-lit balls whose dark side has no edge: the fit uses only the part of the rim that shows one.

The synthetic ball here is shaded unlike the project's renderer (and unlike the
shaded model of ``tracking.refine``): a metal sphere that mirrors the dark wall
behind it (so its limb is about as dark as the wall) plus clamped diffuse light
from the upper left. On the side turned away from the light the image ramps
smoothly into the background; a disk fitted to the whole rim settles inside
the ball there, the centre towards the light (ray-traced footage: 0.13 px at r = 10 px;
this simpler ball: 0.04 px at r = 11 px).
"""

import numpy as np

from tracking.drop import DropTracker
from tracking.refine import OK, fit_disks
from tracking.rim import edge_sectors, rim_contrast


def _metal_ball(shape, cx, cy, r, *, light=(-0.4, -0.5, 0.77), wall=0.07, ss=8, noise=0.004, rng=None):
    """uint8 frame: a front-lit mirror-like sphere on a dark wall, anti-aliased by supersampling."""
    h, w = shape
    o = (np.arange(ss) + 0.5) / ss - 0.5
    yy = (np.arange(h)[:, None] + o[None, :]).ravel()
    xx = (np.arange(w)[:, None] + o[None, :]).ravel()
    X, Y = np.meshgrid(xx, yy)
    u, v = (X - cx) / r, (Y - cy) / r
    rho2 = u * u + v * v
    inside = rho2 < 1.0
    wz = np.sqrt(np.clip(1.0 - rho2, 0.0, None))
    lx, ly, lz = np.asarray(light) / np.linalg.norm(light)
    diffuse = np.clip(lx * u + ly * v + lz * wz, 0.0, None)
    ball = 0.45 * wall + 0.5 * diffuse
    img = np.where(inside, ball, wall).reshape(h, ss, w, ss).mean(axis=(1, 3))
    if rng is not None:
        img = img + rng.normal(0.0, noise, img.shape)
    return np.clip(np.rint(img * 255), 0, 255).astype(np.uint8)


def test_rim_contrast_finds_the_dark_side(rng):
    img = _metal_ball((64, 64), 31.3, 32.6, 11.0, rng=rng)
    c, se = rim_contrast(img, 31.3, 32.6, 11.0, n_sectors=16, scale=1 / 255)
    keep = edge_sectors(c, se)
    assert keep is not None
    # sector j spans 22.5 j .. 22.5 (j + 1) degrees from +x towards +y (down): the
    # light comes from the upper left (about 230 deg), the dark side is the lower right
    assert not keep[1] and not keep[2]  # 22-67 deg: lower right, no edge
    assert keep[9] and keep[10] and keep[11]  # 202-270 deg: lit, a sharp edge
    assert 6 <= keep.sum() <= 13


def test_edge_sectors_keeps_short_weak_runs_and_noise():
    c = np.array([-0.65, -0.65, -0.67, -0.6, -0.64, -0.41, 0.03, 0.27, 0.64, 0.86, 1.0, 0.95, 0.6, 0.17,
                  -0.23, -0.67])
    assert edge_sectors(c) is None  # two short weak runs: where the rim turns from bright to dark
    c2 = np.array([0.05, 0.08, 0.07, 0.05, 0.12, 0.25, 0.5, 0.68, 0.87, 0.93, 1.0, 0.92, 0.77, 0.59, 0.3, 0.16])
    k = edge_sectors(c2)
    assert k is not None and k[[0, 1, 2, 3, 4, 5, 14, 15]].sum() == 0 and k[6:14].all()
    assert edge_sectors(c2, np.full(16, 0.3)) is None  # everything within noise of the threshold


def test_frontlit_metal_ball_located_without_bias(rng):
    """Fixed radius (known ball), start 0.4 px off: the edge-only fit halves the pull towards the light."""
    r = 11.0
    err_all, err_edge = [], []
    for _ in range(12):
        cx, cy = rng.uniform(30, 34, 2)
        img = _metal_ball((64, 64), cx, cy, r, rng=rng)
        start = np.array([[cx + 0.3, cy - 0.3, r, 0.5]])
        full, par = fit_disks(img, start, scale=1 / 255, model="shaded", fix_radius=True, inner_frac=0.6,
                              return_params=True)
        assert full[0, 9] == OK
        c, se = rim_contrast(img, full[0, 0], full[0, 1], r, scale=1 / 255)
        keep = edge_sectors(c, se)
        assert keep is not None
        edge = fit_disks(img, full[:, :4], scale=1 / 255, model="shaded", fix_radius=True, inner_frac=0.6,
                         sectors=keep, init=par, settle=True)
        assert edge[0, 9] == OK
        err_all.append((full[0, 0] - cx, full[0, 1] - cy))
        err_edge.append((edge[0, 0] - cx, edge[0, 1] - cy))
    bias_all = np.hypot(*np.mean(err_all, axis=0))
    bias_edge = np.hypot(*np.mean(err_edge, axis=0))
    # measured: whole rim 0.043 px towards the light, edge only 0.019 px
    assert bias_all > 0.035  # the failure this guards against
    assert bias_edge < 0.025 and bias_edge < 0.5 * bias_all
    assert np.sqrt(np.mean(np.sum(np.square(err_edge), axis=1))) < 0.04


def test_tracker_follows_metal_ball_without_bias(rng):
    """A falling front-lit metal ball through the drop tracker: centre bias and rms against the truth."""
    g = 0.05  # px per frame^2
    r = 11.0
    errs = []
    tr = DropTracker(accel=(0.0, g), plate_line=None)
    truth = []
    for i in range(30):
        cx, cy = 40.2 + 0.1 * i, 30.3 + 0.5 * g * i * i
        truth.append((cx, cy))
        tr.step(_metal_ball((110, 80), cx, cy, r, rng=rng), i)
    (t,) = tr.tracks()
    assert t.model == "shaded" and len(t.frames) == 30
    for f, x, y in zip(t.frames, t.x, t.y):
        errs.append((x - truth[f][0], y - truth[f][1]))
    errs = np.array(errs)
    assert np.hypot(*errs.mean(axis=0)) < 0.05
    assert np.sqrt(np.mean(np.sum(errs ** 2, axis=1))) < 0.08
