"""The drop-test renderer is exact: centres, bounce sequence, blur, roll, reflection, bit depth."""

import json
import math

import cv2
import numpy as np
import pandas as pd
import pytest

from data_samples.raster import blur_weights, sphere_window
from data_samples.render import render_drop

G = 9.81
# a small, fast, noise-free backlit setup on a uniform backlight
CLEAN = dict(noise_sigma=0.0, vignette=0.0, unevenness=0.0, supersample=4, progress=False)
LIGHT = 0.82  # backlight level of the renderer, fraction of full scale
BALL_T = 0.06  # fraction of the backlight passing the ball


def read_frames(res):
    """All frames of a frame-folder render as an array (n, H, W)."""
    files = sorted(res.video_path.glob("frame_*"))
    return np.stack([cv2.imread(str(f), cv2.IMREAD_UNCHANGED) for f in files])


def darkness_centroid(img, x, y, r, top):
    """Centroid (px) of the ball's darkness on a uniform backlight in a window around (x, y)."""
    x0, x1 = int(x - r - 4), int(x + r + 5)
    y0, y1 = int(y - r - 4), int(y + r + 5)
    win = img[y0:y1, x0:x1].astype(float)
    dark = np.clip((LIGHT * top - win) / ((1 - BALL_T) * LIGHT * top), 0, None)
    yy, xx = np.mgrid[y0:y1, x0:x1]
    m = dark.sum()
    return (dark * xx).sum() / m, (dark * yy).sum() / m, m


def far_from_impacts(truth, t, margin_s):
    ti = np.array([imp["t_impact_s"] for imp in truth["impacts"]])
    if ti.size == 0:
        return np.ones_like(t, dtype=bool)
    return np.min(np.abs(t[:, None] - ti[None, :]), axis=1) > margin_s


# ---------------------------------------------------------------- raster kernel vs naive
def naive_coverage(cx, cy, r, x0, y0, nx, ny, n=48):
    """Binary point sampling on an n x n grid per pixel: the reference disk coverage."""
    off = (np.arange(n) + 0.5) / n - 0.5
    cov = np.zeros((ny, nx))
    for i in range(ny):
        py = y0 + i + off[:, None]
        for j in range(nx):
            px = x0 + j + off[None, :]
            cov[i, j] = np.mean((px - cx) ** 2 + (py - cy) ** 2 <= r * r)
    return cov


def test_kernel_coverage_matches_naive_and_centroid_exact(rng):
    r, ident, zero = 6.3, np.eye(2), np.zeros(2)
    light = np.zeros(7)
    errs = []
    for _ in range(40):
        cx, cy = 10 + rng.random(), 10 + rng.random()
        cov = np.zeros((21, 21))
        lum = np.zeros_like(cov)
        sphere_window(np.array([cx]), np.array([cy]), np.ones(1), r, 0, 0, 4, ident, zero,
                      light, False, cov, lum)
        yy, xx = np.mgrid[0:21, 0:21]
        m = cov.sum()
        errs.append(math.hypot((cov * xx).sum() / m - cx, (cov * yy).sum() / m - cy))
        assert abs(m - math.pi * r * r) < 0.02 * r  # area to a fraction of a pixel row
    ref = naive_coverage(cx, cy, r, 0, 0, 21, 21)
    assert np.abs(cov - ref).max() < 0.08  # edge pixels only differ by the sub-sample ramp
    assert np.abs(cov - ref).sum() < 0.05 * 2 * math.pi * r
    assert max(errs) < 0.01


def test_blur_weights_trapezoid():
    w = blur_weights(5)
    assert np.isclose(w.sum(), 1) and np.isclose(w[0], w[1] / 2)
    assert np.array_equal(blur_weights(1), [1.0])


# ---------------------------------------------------------------- whole renders
@pytest.fixture(scope="module")
def clean_drop(tmp_path_factory):
    out = tmp_path_factory.mktemp("drop") / "clean"
    return render_drop(out, radius_m=0.002, px_per_m=4000.0, fps=1000.0, width_px=240,
                       height_px=260, drop_height_m=0.04, vx_mps=0.1, law="constant", e_n=0.8,
                       duration_s=0.4, bit_depth=12, video_format="tiff", **CLEAN)


def test_centroid_matches_truth_at_subpixel_offsets(clean_drop):
    res = clean_drop
    tr = pd.read_csv(res.truth_tracks_path)
    frames = read_frames(res)
    assert frames.dtype == np.uint16 and len(frames) == len(tr)
    plate_y = res.truth["plate"]["y_px_at_x0"]
    r = res.truth["radius_px"]
    ok = far_from_impacts(res.truth, tr.t_s.to_numpy(), 1.5 / res.truth["fps"])
    ok &= (tr.t_s > res.truth["exposure_s"]).to_numpy()  # frame 0 straddles the release
    ok &= (tr.y_px + r + 5 < plate_y).to_numpy() & (tr.x_px < 240 - r - 6).to_numpy()
    errs, fx, fy = [], [], []
    for k in np.flatnonzero(ok):
        x, y = tr.x_px[k], tr.y_px[k]
        cx, cy, _ = darkness_centroid(frames[k], x, y, r, 4095)
        errs.append(math.hypot(cx - x, cy - y))
        fx.append(x % 1)
        fy.append(y % 1)
    assert len(errs) > 60
    # the sub-pixel phases really vary over the clip
    assert np.ptp(fx) > 0.8 and np.ptp(fy) > 0.8
    assert max(errs) < 0.05, max(errs)  # the requirement; measured: 0.002 px
    assert np.sqrt(np.mean(np.square(errs))) < 0.01


def test_bounce_sequence_matches_analytic_law(clean_drop):
    truth = clean_drop.truth
    h0, e, R = 0.04, 0.8, truth["radius_m"]
    imps = truth["impacts"]
    assert len(imps) >= 3
    v1 = math.sqrt(2 * G * h0)
    t = math.sqrt(2 * h0 / G)
    for k, imp in enumerate(imps):
        v_in = v1 * e**k
        assert imp["t_impact_s"] == pytest.approx(t, rel=1e-12)
        assert imp["v_in_mps"] == pytest.approx(v_in, rel=1e-12)
        assert imp["v_out_mps"] == pytest.approx(e * v_in, rel=1e-12)
        assert imp["e_n"] == e
        t += 2 * e * v_in / G
    # the rendered images follow the bounces: fit each flight's parabola (fixed g) to the
    # measured centroid heights and compare apex height and take-off time with the law
    tr = pd.read_csv(clean_drop.truth_tracks_path)
    frames = read_frames(clean_drop)
    S, H = truth["px_per_m"], truth["height_px"]
    y_contact = truth["plate"]["point_m"][1] + R
    for k in range(2):
        t_a, t_b = imps[k]["t_impact_s"], imps[k + 1]["t_impact_s"]
        sel = np.flatnonzero((tr.t_s > t_a + 0.003) & (tr.t_s < t_b - 0.003))
        ts, ys = [], []
        for i in sel:
            cx, cy, _ = darkness_centroid(frames[i], tr.x_px[i], tr.y_px[i],
                                          truth["radius_px"], 4095)
            ts.append(tr.t_s[i])
            ys.append((H - 1 - cy) / S)
        ts, ys = np.array(ts), np.array(ys)
        # y + g t^2 / 2 = a + b t (linear least squares)
        b, a = np.polyfit(ts, ys + 0.5 * G * ts**2, 1)
        apex = a + b * b / (2 * G) - y_contact
        assert apex == pytest.approx(e ** (2 * (k + 1)) * h0, rel=1e-4)
        # take-off: where the parabola crosses the contact height (earlier root)
        c = a - y_contact
        t_off = (b - math.sqrt(b * b + 2 * G * c)) / G
        assert t_off == pytest.approx(t_a, abs=1e-6)
        v_off = b - G * t_off
        assert v_off == pytest.approx(imps[k]["v_out_mps"], rel=1e-4)


def test_velocity_dependent_law_and_oblique_spin(tmp_path):
    beta_v = 0.08
    res = render_drop(tmp_path / "v", radius_m=0.002, px_per_m=2000.0, fps=500.0, width_px=160,
                      height_px=200, drop_height_m=0.06, vx_mps=0.2, omega0_radps=30.0,
                      law={"model": "viscoelastic", "beta_v": beta_v}, e_t=0.4,
                      duration_s=0.4, **CLEAN)
    imps = res.truth["impacts"]
    assert len(imps) >= 2
    R = 0.002
    for imp in imps:
        x = math.sqrt(beta_v) * imp["v_in_mps"] ** 0.1
        e = (1 + 0.501086 * x) / (1 + 0.501086 * x + 1.15345 * x**2 + 0.577977 * x**3
                                  + 0.532178 * x**4)
        assert imp["e_n"] == pytest.approx(e, rel=1e-12)
        assert imp["v_out_mps"] == pytest.approx(e * imp["v_in_mps"], rel=1e-12)
        # contact-point slip reverses by -beta = e_t, and angular momentum about the
        # contact point, m (-R vx + q R^2 omega) with q = 2/5 (omega counter-clockwise), is
        # conserved
        assert imp["gt_out_mps"] == pytest.approx(0.4 * imp["gt_in_mps"], rel=1e-9)
        L_in = -R * imp["vt_in_mps"] + 0.4 * R * R * imp["omega_in_radps"]
        L_out = -R * imp["vt_out_mps"] + 0.4 * R * R * imp["omega_out_radps"]
        assert L_out == pytest.approx(L_in, rel=1e-9)
    assert imps[1]["omega_in_radps"] == imps[0]["omega_out_radps"]
    # e decreases with impact speed: earlier (faster) impacts have lower e_n
    assert imps[0]["e_n"] < imps[1]["e_n"] < 1


def test_streak_length_is_speed_times_exposure(tmp_path):
    fps, tau, S = 250.0, 1.0 / 250.0, 4000.0
    res = render_drop(tmp_path / "s", radius_m=0.0015, px_per_m=S, fps=fps, width_px=120,
                      height_px=400, drop_height_m=0.06, exposure_s=tau, duration_s=0.09,
                      bit_depth=12, video_format="tiff", **CLEAN)
    tr = pd.read_csv(res.truth_tracks_path)
    frames = read_frames(res)
    r = res.truth["radius_px"]
    for k in (15, 20):
        t = tr.t_s[k]
        # exact displacement over the exposure, from the free-fall law
        length = 0.5 * G * ((t + tau / 2) ** 2 - (t - tau / 2) ** 2) * S
        x, y = tr.x_px[k], tr.y_px[k]
        half = int(length / 2 + r + 5)
        win = frames[k][int(y) - half:int(y) + half + 1, int(x) - int(r) - 4:int(x) + int(r) + 5]
        dark = np.clip((LIGHT * 4095 - win.astype(float)) / ((1 - BALL_T) * LIGHT * 4095), 0, None)
        yy = np.arange(int(y) - half, int(y) + half + 1)[:, None] + 0 * dark
        m = dark.sum()
        var = (dark * (yy - (dark * yy).sum() / m) ** 2).sum() / m
        # a disk's area has variance r^2/4 along any axis, pixel sampling adds 1/12 px^2
        # (Sheppard), a uniform sweep of length L adds L^2/12
        measured = math.sqrt(12 * (var - r * r / 4 - 1 / 12))
        assert length > 9
        assert measured == pytest.approx(length, rel=0.01)
        assert m == pytest.approx(math.pi * r * r, rel=0.005)


def test_roll_turns_the_fall_direction(tmp_path):
    roll = 0.7
    res = render_drop(tmp_path / "r", radius_m=0.002, px_per_m=4000.0, fps=1000.0, width_px=160,
                      height_px=300, drop_height_m=0.05, roll_deg=roll, duration_s=0.09,
                      bit_depth=12, video_format="tiff", **CLEAN)
    tr = pd.read_csv(res.truth_tracks_path)
    frames = read_frames(res)
    r = res.truth["radius_px"]
    t_imp = math.sqrt(2 * 0.05 / G)  # first impact, after the clip
    pts = np.array([darkness_centroid(frames[k], tr.x_px[k], tr.y_px[k], r, 4095)[:2]
                    for k in range(len(tr)) if 0.02 < tr.t_s[k] < t_imp - 0.004])
    # direction of the fall in pixels (y down): principal axis of the centroid path
    d = pts - pts.mean(axis=0)
    _, _, vt = np.linalg.svd(d)
    ax = vt[0] * np.sign(vt[0][1])
    angle = math.degrees(math.atan2(ax[0], ax[1]))
    assert angle == pytest.approx(roll, abs=0.02)
    # and the plate line in truth.json has the same tilt
    dpx = res.truth["plate"]["direction_px"]
    assert math.degrees(math.atan2(-dpx[1], dpx[0])) == pytest.approx(roll, abs=1e-9)


def test_reflection_is_mirrored_about_the_plate_and_not_a_particle(tmp_path):
    kw = dict(radius_m=0.002, px_per_m=4000.0, fps=1000.0, width_px=160, height_px=240,
              drop_height_m=0.01, roll_deg=2.0, look="frontlit", duration_s=0.03,
              plate_y_px=130.0, bit_depth=12, video_format="tiff", **CLEAN)
    on = render_drop(tmp_path / "on", reflection=True, **kw)
    off = render_drop(tmp_path / "off", reflection=False, **kw)
    a, b = read_frames(on).astype(float), read_frames(off).astype(float)
    tr = pd.read_csv(on.truth_tracks_path)
    assert tr.particle.nunique() == 1 and len(tr) == len(a)  # the mirror image is no particle
    assert off.truth_tracks_path.read_bytes() == on.truth_tracks_path.read_bytes()
    p = np.array(on.truth["plate"]["point_px"])
    d = np.array(on.truth["plate"]["direction_px"])
    n = np.array([-d[1], d[0]])  # into the plate
    yy, xx = np.mgrid[0:240, 0:160]
    depth = (xx - p[0]) * n[0] + (yy - p[1]) * n[1]
    r = on.truth["radius_px"]

    def mirror(q):
        return q - 2 * ((q - p) @ n) * n

    for k in (5, 25):
        diff = a[k] - b[k]
        assert np.abs(diff[depth < -0.5]).max() == 0  # nothing changes above the plate line
        support = np.abs(diff) > 0
        assert support.sum() == pytest.approx(math.pi * (r + 0.5) ** 2, rel=0.1)
        c = np.array([xx[support].mean(), yy[support].mean()])
        truth_c = np.array([tr.x_px[k], tr.y_px[k]])
        assert np.hypot(*(mirror(c) - truth_c)) < 0.25
        # the highlight is mirrored too: the brightest reflected pixel is the mirror image of
        # the brightest pixel of the ball
        ball = np.hypot(xx - truth_c[0], yy - truth_c[1]) < r
        hb = np.unravel_index(np.argmax(np.where(ball, b[k], -1)), ball.shape)
        hr = np.unravel_index(np.argmax(np.where(support, diff, -1e9)), ball.shape)
        assert np.hypot(*(mirror(np.array([hr[1], hr[0]], float)) - [hb[1], hb[0]])) < 1.5
        assert hb[0] < truth_c[1] < hr[0]  # highlight above the ball's centre, below in the mirror


def test_12bit_tiff_and_deterministic_noise(tmp_path):
    kw = dict(radius_m=0.002, px_per_m=3000.0, fps=1000.0, width_px=96, height_px=160,
              drop_height_m=0.02, duration_s=0.01, bit_depth=12, video_format="tiff",
              noise_sigma=0.02, shot_noise_e=3000.0, progress=False)
    a = render_drop(tmp_path / "a", seed=3, **kw)
    b = render_drop(tmp_path / "b", seed=3, **kw)
    c = render_drop(tmp_path / "c", seed=4, **kw)
    fa, fb, fc = read_frames(a), read_frames(b), read_frames(c)
    assert fa.dtype == np.uint16 and fa.max() <= 4095 and fa.max() > 3000
    files = sorted(a.video_path.glob("frame_*.tiff"))
    # uncompressed TIFF: the file is at least as large as the raw samples
    assert files[0].stat().st_size >= 96 * 160 * 2
    assert np.array_equal(fa, fb) and not np.array_equal(fa, fc)
    for name in ("truth.json", "truth_tracks.csv"):
        assert (a.out_dir / name).read_bytes() == (b.out_dir / name).read_bytes()
    for fa_, fb_ in zip(files, sorted(b.video_path.glob("frame_*.tiff"))):
        assert fa_.read_bytes() == fb_.read_bytes()
    vid = json.loads((a.out_dir / "video.json").read_text())
    assert vid["fps"] == 1000.0 and vid["frame_count"] == len(fa) == 11


def test_ball_comes_to_rest_as_defined(tmp_path):
    fps, e, h0 = 500.0, 0.5, 0.02
    res = render_drop(tmp_path / "rest", radius_m=0.002, px_per_m=2000.0, fps=fps, width_px=64,
                      height_px=120, drop_height_m=h0, e_n=e, **CLEAN)
    truth = res.truth
    imps = truth["impacts"]
    v_rest = G / (2 * fps)  # a flight shorter than one frame interval
    assert truth["rest_speed_mps"] == pytest.approx(v_rest)
    # every rebound but the last is at least v_rest; the last would have been below it
    assert all(i["v_out_mps"] >= v_rest for i in imps[:-1])
    assert imps[-1]["v_out_mps"] == 0.0 and e * imps[-1]["v_in_mps"] < v_rest
    assert truth["rest_time_s"] == imps[-1]["t_impact_s"]
    # before the Zeno limit t_Z = t1 + (2 v1 / g) e / (1 - e)
    v1 = math.sqrt(2 * G * h0)
    assert truth["rest_time_s"] < math.sqrt(2 * h0 / G) + 2 * v1 / G * e / (1 - e)
    # default duration: until rest plus 0.05 s; the ball then sits on the plate
    assert truth["duration_s"] == pytest.approx(math.floor((truth["rest_time_s"] + 0.05) * fps)
                                                / fps)
    tr = pd.read_csv(res.truth_tracks_path)
    after = tr[tr.t_s > truth["rest_time_s"]]
    contact_y = truth["plate"]["point_m"][1] + truth["radius_m"]
    assert len(after) > 10 and np.allclose(after.y_m, contact_y, atol=1e-12)


def test_visible_fraction_at_the_image_border(tmp_path):
    # a fast horizontal launch carries the ball out through the right edge
    res = render_drop(tmp_path / "edge", radius_m=0.002, px_per_m=4000.0, fps=1000.0,
                      width_px=100, height_px=200, drop_height_m=0.01, vx_mps=1.0,
                      duration_s=0.07, blur=False, **CLEAN)
    tr = pd.read_csv(res.truth_tracks_path)
    r = res.truth["radius_px"]
    edge = 99.5  # right border of the last pixel column
    seen = 0
    for _, row in tr.iterrows():
        d = edge - row.x_px  # signed distance of the centre from the border
        if d >= r:
            ref = 1.0
        elif d <= -r:
            ref = 0.0
        else:  # minus the circular segment beyond the border, at distance d from the centre
            seg = r * r * math.acos(d / r) - d * math.sqrt(r * r - d * d)
            ref = 1 - seg / (math.pi * r * r)
            seen += 1
        assert row.visible_fraction == pytest.approx(ref, abs=0.01)
    assert seen >= 2 and tr.visible_fraction.iloc[-1] == 0.0


def test_frontlit_silhouette_is_centred_on_truth(tmp_path):
    res = render_drop(tmp_path / "f", radius_m=0.002, px_per_m=4000.0, fps=1000.0, width_px=120,
                      height_px=300, drop_height_m=0.05, look="frontlit", duration_s=0.09,
                      blur=False, bit_depth=12, video_format="tiff", **CLEAN)
    frames = read_frames(res).astype(float)
    tr = pd.read_csv(res.truth_tracks_path)
    r = res.truth["radius_px"]
    yy, xx = np.mgrid[0:300, 0:120]
    for k, ref in ((10, 80), (60, 10), (85, 20)):  # the ball is far away in frame `ref`
        assert abs(tr.y_px[k] - tr.y_px[ref]) > 2 * r + 4
        diff = frames[k] != frames[ref]
        diff &= np.hypot(xx - tr.x_px[k], yy - tr.y_px[k]) < r + 3
        c = xx[diff].mean(), yy[diff].mean()
        assert math.hypot(c[0] - tr.x_px[k], c[1] - tr.y_px[k]) < 0.2
        assert diff.sum() == pytest.approx(math.pi * (r + 0.5) ** 2, rel=0.1)
        # the highlight is up and to the left of the centre (light from the upper left front)
        win = np.where(np.hypot(xx - tr.x_px[k], yy - tr.y_px[k]) < r, frames[k], -1)
        hy, hx = np.unravel_index(np.argmax(win), win.shape)
        assert hx < tr.x_px[k] and hy < tr.y_px[k]
