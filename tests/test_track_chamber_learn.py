"""Chamber mode on front-lit steel: highlight, learned ball table, shadow side left out of the fit."""

import functools
import math

import numpy as np
import pytest

from tracking.chamber_fit import COL, OK, fit_balls
from tracking.chamber_highlight import highlight_centroid, highlight_signature
from tracking.chamber_learn import learn_profile, table_from_profile

R = 12.0
HL_OFF = np.array([-1.0, -1.5])  # highlight from the centre [px]
LIGHT = np.array([20.0, 20.0])  # the light's foot: shadows fall away from it


def _subpixels(h, w, ss):
    """x and y of the ``ss`` x ``ss`` sample points of every pixel of an ``h`` x ``w`` image,
    shape (h, w, ss * ss) each."""
    g = (np.arange(ss) + 0.5) / ss - 0.5
    yy, xx = np.mgrid[0:h, 0:w]
    X = (xx[..., None, None] + g[None, None, None, :]).reshape(h, w, -1)
    Y = (yy[..., None, None] + g[None, None, :, None]).reshape(h, w, -1)
    return X, Y


def _steel(shape, centres, shadow_len, rng, noise=0.004, ss=4):
    """Dark balls with limb darkening and a highlight, each with its shadow (a dark disc) beside it.

    Supersampled ``ss`` x ``ss`` per pixel; a ball's shadow is offset ``shadow_len`` px away
    from ``LIGHT``; balls are drawn over every shadow.
    """
    h, w = shape
    X, Y = _subpixels(h, w, ss)
    img = np.full(X.shape, 0.5)
    for (cx, cy), L in zip(centres, shadow_len):
        u = np.array([cx, cy]) - LIGHT
        u /= np.hypot(*u)
        sx, sy = cx + L * u[0], cy + L * u[1]
        img[(X - sx) ** 2 + (Y - sy) ** 2 < R * R] = 0.07
    for cx, cy in centres:
        d = np.hypot(X - cx, Y - cy)
        inside = d < R
        level = 0.1 + 0.12 * np.sqrt(np.clip(1 - (d / R) ** 2, 0, 1))
        img = np.where(inside, level, img)
        spot = np.hypot(X - cx - HL_OFF[0], Y - cy - HL_OFF[1]) < 1.6
        img = np.where(spot, 0.9, img)
    img = img.mean(axis=2) + rng.normal(0, noise, (h, w))
    return np.clip(img, 0, 1).astype(np.float32)


def _scene(rng, n=20, shape=(300, 300)):
    pts = []
    while len(pts) < n:
        p = rng.uniform(R + 8, shape[0] - R - 8, 2)
        if all(np.hypot(*(p - q)) > 2.9 * R for q in pts):
            pts.append(p)
    pts = np.array(pts)
    lens = rng.uniform(4.0, 9.0, n)
    return pts, lens, _steel(shape, pts, lens, rng)


@pytest.fixture(scope="module")
def scene():
    return _scene(np.random.default_rng(7))


def test_highlight_tells_balls_from_shadows(scene):
    pts, lens, img = scene
    u = pts - LIGHT
    u /= np.hypot(u[:, 0], u[:, 1])[:, None]
    shadows = pts + (lens[:, None] + 2 * R) * u  # centres of the shadows' visible parts (beyond the ball)
    z_ball = highlight_signature(img, pts, R)
    z_shadow = highlight_signature(img, shadows, R)
    assert np.nanmin(z_ball) > 0.5
    assert np.nanmax(z_shadow) < 0.1
    hc = highlight_centroid(img, pts + 1.5, R)
    assert np.max(np.hypot(*(hc - pts - HL_OFF).T)) < 0.2


def test_learned_profile_finds_radius_centre_and_shadow_side(scene):
    pts, lens, img = scene
    rng = np.random.default_rng(3)
    bias = np.array([0.6, -0.4])
    got = learn_profile(img, pts + bias + rng.normal(0, 0.15, pts.shape), R + 0.5)
    assert got is not None
    assert abs(got["r_px"] - R) < 0.2
    assert np.hypot(*(got["offset_px"] + bias)) < 0.15  # the common offset taken back out
    ux, uy, half = got["shadow_arc"]
    mean_dir = np.arctan2(*(pts - LIGHT).mean(axis=0)[::-1])
    assert abs((math.atan2(uy, ux) - mean_dir + math.pi) % (2 * math.pi) - math.pi) < math.radians(40)
    assert 0 < half <= math.pi / 2
    # no shadow, no side left out
    flat = _steel(img.shape, pts, np.zeros(len(pts)), np.random.default_rng(4))
    assert learn_profile(flat, pts, R)["shadow_arc"] is None


def test_fit_leaves_each_balls_shadow_side_out(scene):
    pts, lens, img = scene
    got = learn_profile(img, pts, R)
    tpl = table_from_profile(got)
    tab = tpl[0]
    g = -tpl[1] + tpl[2] * np.arange(tab.shape[0])
    contrast = float(np.abs(tab[..., 0][(np.hypot(g[None], g[:, None]) > 0.6 * R)
                                         & (np.hypot(g[None], g[:, None]) < R)]).max())
    rng = np.random.default_rng(5)
    starts = np.column_stack([pts + rng.uniform(-1.0, 1.0, pts.shape), np.full(len(pts), got["background"]),
                              np.ones(len(pts)), np.zeros((len(pts), 2))])
    kw = dict(r_px=got["r_px"], noise=0.004, outer_px=2.5)
    side = fit_balls(img, starts, tpl, shadow_arc=got["shadow_arc"], shadow_local=True,
                     shadow_thr=0.5 * contrast, **kw)
    plain = fit_balls(img, starts, tpl, **kw)
    assert np.all(side[:, COL["status"]] == OK)
    e_side = np.hypot(*(side[:, :2] - pts).T)
    e_plain = np.hypot(*(plain[:, :2] - pts).T)
    # (0.17: the sector next to the shadows, where the median of these 20 balls goes back and
    # forth between shadow and wall, no longer counts, and the edge arc left is shorter)
    assert np.sqrt(np.mean(e_side**2)) < 0.17
    assert np.sqrt(np.mean(e_plain**2)) > 1.6 * np.sqrt(np.mean(e_side**2))


def test_bad_arguments():
    img = np.zeros((40, 40), np.float32)
    with pytest.raises(ValueError, match="inner_frac"):
        highlight_signature(img, np.zeros((1, 2)), 5.0, inner_frac=0.8, ring_frac=0.5)
    with pytest.raises(ValueError, match="n_sectors"):
        learn_profile(img, np.full((1, 2), 20.0), 5.0, n_sectors=4)


def test_bin_medians_match_a_sort_by_bin_and_value():
    """The profile's per-bin medians (a counting sort by bin) equal those of sorting all samples."""
    from tracking.chamber_learn import _bin_medians

    rng = np.random.default_rng(3)
    n_sec, nb = 16, 40
    for n in (0, 7, 5000):
        sec = rng.integers(0, n_sec, n)
        dbin = rng.integers(0, nb + 5, n)  # beyond the last bin: counted in the last
        v = rng.integers(0, 256, n) / 255.0
        key = sec * nb + np.minimum(dbin, nb - 1)
        prof = np.full(n_sec * nb, np.nan)
        cnt = np.zeros(n_sec * nb, np.int64)
        _bin_medians(sec, dbin, v, nb, prof, cnt)
        assert np.array_equal(cnt, np.bincount(key, minlength=n_sec * nb))
        for k in range(n_sec * nb):
            s = v[key == k]
            if len(s) >= 3:
                assert prof[k] == np.median(s)
            else:
                assert np.isnan(prof[k])


def test_bin_medians_by_level_match_the_sorted_ones():
    """The counting sort by grey level gives each bin the median of the sort per bin."""
    from tracking.chamber_learn import _bin_medians, _bin_medians_levels

    rng = np.random.default_rng(4)
    n_sec, nb = 16, 40
    for n in (0, 7, 5000, 40000):
        sec = rng.integers(0, n_sec, n)
        dbin = rng.integers(0, nb + 5, n)
        lev = rng.integers(0, 256, n) if n < 40000 else rng.integers(100, 104, n)  # also many ties
        scale = 1.0 / 255.0
        want, want_cnt = np.full(n_sec * nb, np.nan), np.zeros(n_sec * nb, np.int64)
        _bin_medians(sec, dbin, lev * scale, nb, want, want_cnt)
        got, got_cnt = np.full(n_sec * nb, np.nan), np.zeros(n_sec * nb, np.int64)
        _bin_medians_levels(sec, dbin, lev, scale, nb, got, got_cnt)
        assert np.array_equal(got_cnt, want_cnt)
        assert np.array_equal(got, want, equal_nan=True)


def test_profile_of_a_uint8_frame_and_of_some_bins_only(scene):
    """A uint8 frame's profile (medians by level) is that of the same levels as float32, and a
    profile of some distance bins holds those bins' medians (the rest nan, count 0)."""
    from tracking.chamber_learn import _edge_bins, _edges, _profile

    pts, _, img = scene
    img8 = np.round(img * 255).astype(np.uint8)
    xy = pts[:12] + 0.3
    others = pts[12:]
    reach = R + 4.0
    args = (xy, R, 1.0 / 255.0, reach, 16, 0.1, others)
    p8, c8 = _profile(img8, *args)
    pf, cf = _profile(img8.astype(np.float32), *args)
    assert np.isfinite(p8).sum() > 1000
    assert np.array_equal(c8, cf) and np.array_equal(p8, pf, equal_nan=True)
    k_lo, k_hi = _edge_bins(R, reach, 0.1)
    assert 0 < k_lo < k_hi < p8.shape[1] - 1
    for frame in (img8, img):
        full, cnt = _profile(frame, *args)
        part, cnt_p = _profile(frame, *args, bins=(k_lo, k_hi))
        keep = np.zeros(full.shape[1], bool)
        keep[k_lo:k_hi + 1] = True
        assert np.array_equal(part[:, keep], full[:, keep], equal_nan=True)
        assert np.array_equal(cnt_p[:, keep], cnt[:, keep])
        assert np.isnan(part[:, ~keep]).all() and not cnt_p[:, ~keep].any()
        # what the learning's rounds read of it: the same edges, contrasts and outside levels
        e_full, e_part = _edges(full, R, 0.1), _edges(part, R, 0.1)
        assert np.isfinite(e_full[0]).sum() >= 8
        assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(e_full, e_part))


def test_sector_without_atan2_is_the_atan2_formulas():
    """The samples' sectors from the approximate direction equal the atan2 formula's, also at and
    next to every sector edge, on the axes and at the centre (signed zeros too)."""
    from tracking.chamber_learn import _sectors_fast, _sectors_plain

    rng = np.random.default_rng(11)
    dx, dy = rng.uniform(-20, 20, (2, 300000))
    th = np.repeat(np.arange(-48, 49) * math.pi / 24, 300)  # the edges of 8, 16 and 24 sectors
    th = th + rng.normal(0, 1e-3, th.shape) * rng.choice([1.0, 1e-6, 1e-12, 0.0], th.shape)
    rr = rng.uniform(0.5, 20, th.shape)
    grid = rng.integers(-20, 21, (20000, 2)).astype(float)
    zeros = np.array([[0.0, 0.0], [-0.0, 0.0], [0.0, -0.0], [-0.0, -0.0], [-3.0, 0.0], [-3.0, -0.0], [3.0, 0.0],
                      [0.0, 2.0], [0.0, -2.0], [1e-9, -1e-9]])
    dx = np.concatenate([dx, rr * np.cos(th), grid[:, 0], zeros[:, 0]])
    dy = np.concatenate([dy, rr * np.sin(th), grid[:, 1], zeros[:, 1]])
    for n_sec in (8, 16, 24):
        got, want = np.empty(len(dx), np.int64), np.empty(len(dx), np.int64)
        _sectors_fast(dx, dy, n_sec, got)
        _sectors_plain(dx, dy, n_sec, want)
        assert np.array_equal(got, want)
        assert set(np.unique(got)) == set(range(n_sec))


def test_nanmedian_of_short_rows_is_numpys():
    from tracking.chamber_learn import _nanmedian

    rng = np.random.default_rng(5)
    for n in range(1, 40):
        x = rng.integers(0, 50, n) / 49.0
        x[rng.random(n) < 0.3] = np.nan
        if np.isnan(x).all():
            x[0] = 0.5
        assert _nanmedian(x) == np.nanmedian(x)


def _one_side_lit(centres, banded, shape=(300, 300), ss=4, noise=0.004, seed=0, band_dir=math.pi / 2,
                  light=(-1.0, -1.0), band_half=math.pi / 3):
    """Dark balls lit from the side ``light`` (a direction in the image; that side's inside
    brighter, a dark limb), with a dark band 0.8 .. 1.8 px beyond the rim within ``band_half``
    [rad] (default 60 degrees) of the direction ``band_dir`` [rad] (a neighbour's rim, a contact
    shadow; default: below the ball) on the balls ``banded``; supersampled ``ss`` x ``ss`` per pixel."""
    rng = np.random.default_rng(seed)
    h, w = shape
    X, Y = _subpixels(h, w, ss)
    img = np.full(X.shape, 0.5)
    for (cx, cy), b in zip(centres, banded):
        if b:
            d = np.hypot(X - cx, Y - cy)
            t = np.arctan2(Y - cy, X - cx)
            off = (t - band_dir + math.pi) % (2 * math.pi) - math.pi
            img[(d > R + 0.8) & (d < R + 1.8) & (np.abs(off) < band_half)] = 0.08
    lx, ly = np.asarray(light, float) / math.hypot(*light)
    for cx, cy in centres:
        d = np.hypot(X - cx, Y - cy)
        lit = np.clip(((X - cx) * lx + (Y - cy) * ly) / R, 0, 1)
        img = np.where(d < R, 0.1 + 0.1 * lit * np.sqrt(np.clip(1 - (d / R) ** 2, 0, 1)), img)
    return (img.mean(axis=2) + rng.normal(0, noise, (h, w))).astype(np.float32)


def _spread(rng, n=20, size=300):
    """``n`` ball centres in a ``size`` square, at least 2.9 radii apart."""
    pts = []
    while len(pts) < n:
        p = rng.uniform(R + 8, size - R - 8, 2)
        if all(np.hypot(*(p - q)) > 2.9 * R for q in pts):
            pts.append(p)
    return np.array(pts)


@pytest.mark.parametrize("r0", [R, R + 0.5, R + 1.0])
def test_learned_circle_ignores_a_dark_band_beside_the_rim(r0, monkeypatch):
    """Most balls have something dark just beyond their rim on one side: the median profile
    there crosses the half level three times, and from a radius estimate too large the crossing
    nearest it is the band's (the centres and the radius went 0.5-0.9 px wrong).  Only sectors
    with a clean step count: the edge circle is the balls'."""
    import tracking.chamber_learn as cl

    rng = np.random.default_rng(11)
    pts = _spread(rng)
    img = _one_side_lit(pts, rng.random(len(pts)) < 0.7)
    start = pts + np.array([0.5, 0.4]) + np.random.default_rng(3).normal(0, 0.15, pts.shape)

    def error(got):
        return abs(got["r_px"] - R), float(np.hypot(*((start - pts).mean(axis=0) + got["offset_px"])))

    dr, dc = error(learn_profile(img, start, r0))
    assert dr < 0.06 and dc < 0.1
    # without the clean-step test the band's crossings are taken from a too large start
    monkeypatch.setattr(cl, "_SHARP_PX", 0.0)
    dr_old, dc_old = error(learn_profile(img, start, r0))
    if r0 > R:
        assert dr_old > 0.4 and dc_old > 0.4


@functools.lru_cache(maxsize=None)
def _banded_scene(seed, band_deg):
    """20 balls, about 70 % with the dark band beside the rim towards ``band_deg`` [degrees],
    lit from the other side; the centres as the first frame's fits give them (a common offset,
    0.15 px at random)."""
    band = math.radians(band_deg)
    rng = np.random.default_rng(seed)
    pts = _spread(rng)
    banded = rng.random(len(pts)) < 0.7
    img = _one_side_lit(pts, banded, band_dir=band, light=(-math.cos(band), -math.sin(band)))
    start = pts + np.array([0.5, 0.4]) + np.random.default_rng(3).normal(0, 0.15, pts.shape)
    return pts, banded, img, start


@pytest.mark.parametrize("r0", [R, R + 0.5])
def test_learning_from_balls_with_a_clean_edge_on_less_than_half_their_outline(r0):
    """Half the balls with a dark band beside the rim over 200 degrees (balls in a heap, their
    neighbours and shadows below and beside them): the median profile there is the band on some
    bins and the wall on others, a clean step on 7-8 of the 16 sectors only.  Half the sectors
    required, nothing was learned (the tracker then kept the model's table: POV-Ray front-lit
    seeds 109 and 110 found 31-44 % of their balls); 7 of 16 give the radius and the centres, and
    the shadow arc is the middle half of the side without a clean edge (before: none at all)."""
    rng = np.random.default_rng(11)
    pts = _spread(rng, n=24)
    img = _one_side_lit(pts, rng.random(len(pts)) < 0.5, band_half=math.radians(100))
    start = pts + np.array([0.5, 0.4]) + np.random.default_rng(3).normal(0, 0.15, pts.shape)
    assert learn_profile(img, start, r0, min_sectors=8) is None
    got = learn_profile(img, start, r0)
    assert abs(got["r_px"] - R) < 0.1
    assert np.hypot(*((start - pts).mean(axis=0) + got["offset_px"])) < 0.15
    ux, uy, half = got["shadow_arc"]
    assert abs(math.atan2(uy, ux) - math.pi / 2) < math.radians(25) and half == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError, match="min_sectors"):
        learn_profile(img, start, r0, min_sectors=2)


@pytest.mark.parametrize("band_deg", [90, -30, 200])
def test_shadow_arc_takes_the_side_without_a_clean_edge(band_deg, monkeypatch):
    """A band just beyond the rim on most balls leaves the median's outside level (r + 2 ..
    r + 3.5 px) the wall's, but no clean step in the sectors beside it: those sectors, which the
    edge circle leaves out, are the shadow side too (before, no side was left out), whatever the
    side the light comes from."""
    import tracking.chamber_learn as cl

    band = math.radians(band_deg)
    pts, banded, img, start = _banded_scene(1, band_deg)
    ux, uy, half = learn_profile(img, start, R + 0.5)["shadow_arc"]
    assert abs((math.atan2(uy, ux) - band + math.pi) % (2 * math.pi) - math.pi) < math.radians(40)
    assert math.radians(30) < half <= math.pi / 2
    monkeypatch.setattr(cl, "_ARC_UNUSED", False)
    assert learn_profile(img, start, R + 0.5)["shadow_arc"] is None


def test_outline_centres_with_the_learned_shadow_arc(monkeypatch):
    """The outlines the tracker later measures (:func:`tracking.chamber_front.edge_circles`, the
    reference of every front-lit centre) leave the learned shadow side out: started 0.3 px towards
    the band (where the first fits lean), the banded balls' outline centres come out within
    0.05 px of the truth on average, from whichever side the light comes.  With no side left out
    the band's crossings pull them up to 0.2 px towards it on some sides (where the outline's
    trimming keeps them; on the POV-Ray front-lit clip every centre was (+0.08, +0.10) px off)."""
    import tracking.chamber_learn as cl
    from tracking.chamber_front import edge_circles

    def biases():
        out = []
        for band_deg in (90, 200, -30, 30):
            pts, banded, img, start = _banded_scene(1, band_deg)
            band = math.radians(band_deg)
            lean = pts + 0.3 * np.array([math.cos(band), math.sin(band)])
            learned = learn_profile(img, start, R + 0.5)
            circ, _ = edge_circles(img, lean, learned["r_px"], min_step=0.15, shadow_arc=learned["shadow_arc"])
            out.append(float(np.hypot(*(circ[banded, :2] - pts[banded]).mean(axis=0))))
        return np.array(out)

    assert biases().max() < 0.05
    monkeypatch.setattr(cl, "_ARC_UNUSED", False)
    assert biases().max() > 0.1


def test_compiled_edges_equal_the_numpy_ones():
    """Edge radius, contrast and outside level per sector: the compiled scan gives numpy's values exactly
    (steps, noise, gaps, flat sectors, a crossing more than once)."""
    from tracking.chamber_learn import _edges, _edges_plain

    rng = np.random.default_rng(21)
    bin_px = 0.1
    for trial in range(60):
        r = float(rng.uniform(4.0, 20.0))
        nb = int(np.ceil((r + 4.0) / bin_px))
        d = (np.arange(nb) + 0.5) * bin_px
        n_sec = 16
        rim = r + rng.normal(0.0, 0.5, n_sec)[:, None]
        inside, outside = rng.uniform(0.0, 0.4), rng.uniform(0.5, 1.0)
        if trial % 5 == 0:
            inside, outside = outside, inside  # a bright ball
        prof = np.where(d[None, :] < rim, inside, outside) + rng.normal(0.0, rng.choice([0.0, 0.02, 0.2]),
                                                                         (n_sec, nb))
        prof = np.round(prof * 64) / 64  # ties, and exact half levels
        prof[rng.random((n_sec, nb)) < rng.choice([0.0, 0.1, 0.6])] = np.nan
        prof[rng.integers(0, n_sec)] = np.nan  # a sector without samples
        prof[rng.integers(0, n_sec)] = 0.5  # a flat one
        got, ref = _edges(prof, r, bin_px), _edges_plain(prof, r, bin_px)
        for a, b in zip(got, ref):
            assert np.array_equal(a, b, equal_nan=True)
        if trial == 0:
            assert np.isfinite(got[0]).sum() >= 8  # the test sees edges


def test_compiled_interpolation_equals_numpys():
    """The table's values from the polar profile: the compiled point-by-point form gives numpy's exactly."""
    from tracking.chamber_learn import _interpolate, _interpolate_plain

    rng = np.random.default_rng(8)
    for n_sec, nb, bin_px, half, step in ((16, 40, 0.1, 4.5, 0.125), (12, 97, 0.25, 25.0, 0.5), (16, 3, 1.0, 4.0, 0.25)):
        prof = rng.normal(size=(n_sec, nb))
        g = -half + np.arange(int(round(2 * half / step)) + 1) * step
        u, v = np.meshgrid(g, g)
        t = np.arctan2(v, u)
        val = np.empty((len(g), len(g)))
        _interpolate(prof, g, t, bin_px, val)
        ref = _interpolate_plain(prof, g, t, bin_px)
        assert np.array_equal(val, ref)
        assert (ref == 0).any() and (ref != 0).any()
