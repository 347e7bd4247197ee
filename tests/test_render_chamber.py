"""Chamber renders: occlusion by blades and nearer balls is exact, projection matches truth."""

import json
import math

import cv2
import numpy as np
import pandas as pd
import pytest

import ballmill
from data_samples.chamber import rotor_blades
from data_samples.render import render_chamber
from data_samples.synthetic import chamber_tracks

R = 0.0025
SS = 3
FAST = dict(width_px=300, height_px=300, supersample=SS, noise_sigma=0.0, vignette=0.0,
            progress=False)


def table(rows, fps=1000.0):
    """Tracks table from (frame, particle, x, y, z) tuples."""
    df = pd.DataFrame(rows, columns=["frame", "particle", "x_m", "y_m", "z_m"])
    df.insert(1, "t_s", df.frame / fps)
    return df


def subsample_points(u, v, r_px, ss):
    """Sub-sample points (px) of the renderer's grid inside a disk: the naive silhouette."""
    j = np.arange(int(u - r_px) - 2, int(u + r_px) + 3)
    i = np.arange(int(v - r_px) - 2, int(v + r_px) + 3)
    off = (np.arange(ss) + 0.5) / ss - 0.5
    px = (j[:, None] + off[None, :]).ravel()
    py = (i[:, None] + off[None, :]).ravel()
    PX, PY = np.meshgrid(px, py)
    inside = (PX - u) ** 2 + (PY - v) ** 2 <= r_px * r_px
    return PX[inside], PY[inside]


def in_blade(px, py, cu, cv, S, theta, blade):
    """Whether image points (px) fall on the projection of a blade (orthographic)."""
    y, z = (px - cu) / S, (cv - py) / S
    s = y * math.cos(theta) + z * math.sin(theta)
    w = -y * math.sin(theta) + z * math.cos(theta)
    return (s >= blade[2]) & (s <= blade[3]) & (np.abs(w) <= blade[1])


@pytest.mark.parametrize("angle_deg", [0.0, 17.0])
def test_ball_half_behind_a_blade_visible_fraction_exact(tmp_path, angle_deg):
    blades = rotor_blades(4, 0.005, 0.05, 0.025, 0.015)
    k = 3  # the blade nearest the transparent wall
    theta = blades[k, 0] + math.radians(angle_deg)
    s_hat = np.array([math.cos(theta), math.sin(theta)])
    w_hat = np.array([-math.sin(theta), math.cos(theta)])
    yz = 0.035 * s_hat + blades[k, 1] * w_hat  # centre on the blade's long edge
    x_behind = blades[k, 4] - R - 0.001
    x_front = blades[k, 5] + R + 0.001
    yz2 = -0.04 * s_hat  # a ball in front of another blade's line: fully visible
    df = table([(0, 0, x_behind, *yz), (0, 1, x_front, *(yz + 0.012 * s_hat)), (0, 2, 0.07, *yz2)])
    res = render_chamber(tmp_path / "c", df, rpm=0.0, initial_angle_deg=angle_deg, fps=1000.0,
                         **FAST)
    tr = pd.read_csv(res.truth_tracks_path)
    cam = res.truth["camera"]
    cu, cv = cam["centre_px"]
    S = cam["px_per_m"]
    row = tr[tr.particle == 0].iloc[0]
    px, py = subsample_points(row.x_px, row.y_px, row.r_px, SS)
    hidden = in_blade(px, py, cu, cv, S, theta, blades[k])
    naive = 1 - hidden.mean()
    assert row.visible_fraction == pytest.approx(naive, abs=1e-12)
    assert row.visible_fraction == pytest.approx(0.5, abs=0.02)
    # a ball in front of a blade is not hidden by it
    assert tr[tr.particle == 1].visible_fraction.iloc[0] == 1.0
    assert tr[tr.particle == 2].visible_fraction.iloc[0] == 1.0


def test_nearer_ball_hides_farther_one(tmp_path):
    d = 1.2 * R
    df = table([(0, 0, 0.07, 0.0, -0.058), (0, 1, 0.06, d, -0.058)])
    res = render_chamber(tmp_path / "c", df, fps=1000.0, rpm=0.0, **FAST)
    tr = pd.read_csv(res.truth_tracks_path).set_index("particle")
    assert tr.visible_fraction[0] == 1.0
    # naive: the back ball's sub-samples inside the front ball's silhouette are hidden
    px, py = subsample_points(tr.x_px[1], tr.y_px[1], tr.r_px[1], SS)
    hidden = (px - tr.x_px[0]) ** 2 + (py - tr.y_px[0]) ** 2 <= tr.r_px[0] ** 2
    assert tr.visible_fraction[1] == pytest.approx(1 - hidden.mean(), abs=1e-12)
    # analytic lens of two equal circles at distance d
    lens = 2 * R * R * math.acos(d / (2 * R)) - d / 2 * math.sqrt(4 * R * R - d * d)
    assert tr.visible_fraction[1] == pytest.approx(1 - lens / (math.pi * R * R), abs=0.02)


@pytest.mark.parametrize("distance_m, roll_deg", [(None, 0.0), (0.25, 0.0), (None, 3.0)])
def test_projection_matches_truth(tmp_path, distance_m, roll_deg):
    # frame 1 shows only a ball elsewhere: the difference shows exactly where frame 0's balls are
    df = table([(0, 0, 0.072, 0.031, 0.047), (0, 1, -0.03, -0.04, -0.045), (1, 9, 0.0, 0.06, 0.0)])
    res = render_chamber(tmp_path / "p", df, fps=1000.0, rpm=0.0, distance_m=distance_m,
                         roll_deg=roll_deg, **FAST)
    files = sorted(res.video_path.glob("frame_*.png"))
    a, b = (cv2.imread(str(f), cv2.IMREAD_UNCHANGED).astype(float) for f in files)
    tr = pd.read_csv(res.truth_tracks_path)
    S = res.truth["camera"]["px_per_m"]
    yy, xx = np.mgrid[0:300, 0:300]
    for _, row in tr[tr.frame == 0].iterrows():
        near = np.hypot(xx - row.x_px, yy - row.y_px) < row.r_px + 3
        diff = (np.abs(a - b) > 0) & near
        c = xx[diff].mean(), yy[diff].mean()
        assert math.hypot(c[0] - row.x_px, c[1] - row.y_px) < 0.2
        r_meas = math.sqrt(diff.sum() / math.pi)
        assert r_meas == pytest.approx(row.r_px + 0.5, abs=0.5)  # partly covered rim pixels
        scale = S if distance_m is None else S * distance_m / (0.075 + distance_m - row.x_m)
        c, s = math.cos(math.radians(roll_deg)), math.sin(math.radians(roll_deg))
        assert row.x_px == pytest.approx(149.5 + scale * (row.y_m * c - row.z_m * s))
        assert row.y_px == pytest.approx(149.5 - scale * (row.y_m * s + row.z_m * c))
        assert row.r_px == pytest.approx(R * scale)


def test_synthetic_tracks_do_not_overlap_and_stay_inside():
    df = chamber_tracks(150, 4, 5000.0, seed=2)
    assert list(df.columns) == ["frame", "t_s", "particle", "x_m", "y_m", "z_m"]
    assert df.particle.nunique() == 150 and df.frame.nunique() == 4
    for _, g in df.groupby("frame"):
        p = g[["x_m", "y_m", "z_m"]].to_numpy()
        d = np.sqrt(((p[:, None, :] - p[None, :, :]) ** 2).sum(-1))  # naive O(N^2)
        d[np.diag_indices(len(p))] = np.inf
        assert d.min() >= 2 * R
        rho = np.hypot(p[:, 1], p[:, 2])
        assert rho.max() <= 0.065 - R and rho.min() >= 0.05 + R
        assert np.abs(p[:, 0]).max() <= 0.075 - R
    again = chamber_tracks(150, 4, 5000.0, seed=2)
    assert again.equals(df)


def test_chamber_clip_deterministic_and_occluded_balls_exist(tmp_path):
    df = chamber_tracks(120, 3, 5000.0, seed=5)
    kw = dict(FAST, noise_sigma=0.01, seed=7)
    a = render_chamber(tmp_path / "a", df, **kw)
    b = render_chamber(tmp_path / "b", df, **kw)
    for fa, fb in zip(sorted(a.video_path.iterdir()), sorted(b.video_path.iterdir())):
        assert fa.read_bytes() == fb.read_bytes()
    tr = pd.read_csv(a.truth_tracks_path)
    assert len(tr) == 360
    assert (tr.visible_fraction < 1).any() and (tr.visible_fraction == 1).any()
    assert tr.visible_fraction.between(0, 1).all()
    assert a.truth["fps"] == 5000.0  # inferred from frame / t_s


def test_chamber_bad_tracks_and_cli(tmp_path, capsys):
    bad = table([(0, 0, 0.0, 0.2, 0.0)])
    with pytest.raises(ValueError, match="outside the drum"):
        render_chamber(tmp_path / "x", bad, fps=1000.0, **FAST)
    with pytest.raises(ValueError, match="missing column"):
        render_chamber(tmp_path / "x", bad.drop(columns="z_m"), fps=1000.0, **FAST)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(FileNotFoundError, match="trajectories.parquet"):
        render_chamber(tmp_path / "x", tmp_path, fps=1000.0, **FAST)
    run = tmp_path / "run"  # a simulator run folder
    run.mkdir()
    chamber_tracks(30, 2, 2000.0).to_parquet(run / "trajectories.parquet")
    rc = ballmill.main(["render", "chamber", "--tracks", str(run), "--out",
                        str(tmp_path / "cli"), "--quiet", "--width-px", "200", "--height-px",
                        "200"])
    assert rc == 0 and (tmp_path / "cli" / "truth.json").is_file()
    rc = ballmill.main(["render", "chamber", "--synthetic", "20", "--frames", "2", "--out",
                        str(tmp_path / "cli"), "--quiet", "--width-px", "200"])
    err = capsys.readouterr().err
    assert rc == 2 and "--force" in err
    with pytest.raises(SystemExit) as ex:
        ballmill.main(["render", "chamber", "--help"])
    assert ex.value.code == 0 and "--synthetic" in capsys.readouterr().out


def test_motion_blur_streak_follows_the_track(tmp_path):
    fps, v = 1000.0, 5.0  # m/s along +y: 5 mm per frame
    rows = [(f, 0, 0.07, -0.01 + v * f / fps, -0.058) for f in range(3)]
    rows.append((3, 1, 0.07, 0.0, 0.058))  # frame 3: the ball is gone (another one elsewhere)
    df = table(rows, fps)
    # a dim ball on the bright far wall: the difference image has a large (negative) mass
    kw = dict(FAST, fps=fps, rpm=0.0, bit_depth=12, video_format="tiff", depth_dimming_per_m=150.0)
    sharp = render_chamber(tmp_path / "sharp", df, **kw)
    blur = render_chamber(tmp_path / "blur", df, exposure_s=0.5 / fps, **kw)
    S = sharp.truth["camera"]["px_per_m"]

    def moments(res):
        f = [cv2.imread(str(p), cv2.IMREAD_UNCHANGED).astype(float)
             for p in sorted(res.video_path.glob("frame_*.tiff"))]
        d = (f[1] - f[3])[150:]  # the ball minus the empty chamber behind it (lower half)
        x = np.arange(d.shape[1])[None, :]
        m = d.sum()
        mean = (d * x).sum() / m
        return mean, (d * (x - mean) ** 2).sum() / m

    # blurring is a convolution with a box of length L along the motion: the mean stays, the
    # variance grows by L^2 / 12 (moments of a convolution add, for any weights)
    (m0, v0), (m1, v1) = moments(sharp), moments(blur)
    assert m1 == pytest.approx(m0, abs=0.05)
    assert math.sqrt(12 * (v1 - v0)) == pytest.approx(v * 0.5 / fps * S, rel=0.02)
    a = pd.read_csv(sharp.truth_tracks_path)
    b = pd.read_csv(blur.truth_tracks_path)
    pd.testing.assert_frame_equal(a, b)  # truth is the middle of the exposure
    assert blur.truth["exposure_s"] == 0.5 / fps


def test_perspective_occlusion_matches_ray_marching(tmp_path):
    D, xw = 0.2, 0.075
    blades = rotor_blades(4, 0.005, 0.05, 0.025, 0.015)
    k = 3
    theta = blades[k, 0]
    s_hat = np.array([math.cos(theta), math.sin(theta)])
    w_hat = np.array([-math.sin(theta), math.cos(theta)])
    c = np.array([blades[k, 4] - R - 0.001, *(0.04 * s_hat + 0.002 * w_hat)])
    res = render_chamber(tmp_path / "p", table([(0, 0, *c)]), fps=1000.0, rpm=0.0,
                         distance_m=D, **FAST)
    row = pd.read_csv(res.truth_tracks_path).iloc[0]
    S = res.truth["camera"]["px_per_m"]
    # naive: march every sub-sample ray from the wall inwards in small steps; the first
    # surface met (ball or blade box) is what the pixel shows
    off = (np.arange(SS) + 0.5) / SS - 0.5
    half = int(row.r_px * 1.2) + 3
    js = np.arange(int(row.x_px) - half, int(row.x_px) + half + 1)
    iz = np.arange(int(row.y_px) - half, int(row.y_px) + half + 1)
    U = (js[:, None] + off).ravel()
    V = (iz[:, None] + off).ravel()
    U, V = np.meshgrid(U, V)
    yw, zw = (U.ravel() - 149.5) / S, (149.5 - V.ravel()) / S
    xs = np.linspace(blades[k, 5] + 1e-6, c[0] - R - 1e-6, 600)[:, None]  # nearest first
    kk = (xw + D - xs) / D
    y, z = kk * yw, kk * zw
    in_ball = (xs - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2 <= R * R
    s = y * s_hat[0] + z * s_hat[1]
    w = y * w_hat[0] + z * w_hat[1]
    in_blade = ((xs >= blades[k, 4]) & (xs <= blades[k, 5]) & (s >= blades[k, 2])
                & (s <= blades[k, 3]) & (np.abs(w) <= blades[k, 1]))
    hit_ball = in_ball.any(axis=0)
    first_ball = np.where(hit_ball, in_ball.argmax(axis=0), 10**9)
    first_blade = np.where(in_blade.any(axis=0), in_blade.argmax(axis=0), 10**9)
    visible = hit_ball & (first_ball < first_blade)
    naive = visible.sum() / hit_ball.sum()
    assert 0.05 < naive < 0.95  # really partly hidden
    assert row.visible_fraction == pytest.approx(naive, abs=0.01)


@pytest.mark.parametrize("distance_m", [None, 0.2])
def test_uniform_pixel_shortcut_equals_full_supersampling(tmp_path, distance_m):
    from data_samples.chamber_raster import _fixed

    res = render_chamber(tmp_path / "u", table([(0, 0, 0.07, 0.0, 0.058)]), fps=1000.0,
                         rpm=0.0, initial_angle_deg=10.0, distance_m=distance_m, width_px=120,
                         height_px=120, supersample=SS, noise_sigma=0.0, vignette=0.0,
                         bit_depth=12, video_format="tiff", progress=False)
    img = cv2.imread(str(next(res.video_path.iterdir())), cv2.IMREAD_UNCHANGED).astype(float)
    cam, geo = res.truth["camera"], res.truth["geometry"]
    S, (cu, cv) = cam["px_per_m"], cam["centre_px"]
    D = distance_m
    k0, k1 = (1.0, 0.0) if D is None else ((0.075 + D) / D, -1.0 / D)
    b0 = rotor_blades(4, 0.005, 0.05, 0.025, 0.015)
    blades = np.zeros((4, 8))
    blades[:, :6] = b0
    blades[:, 0] = geo["blade_angle0_rad"]
    blades[:, 6], blades[:, 7] = np.cos(blades[:, 0]), np.sin(blades[:, 0])
    off = (np.arange(SS) + 0.5) / SS - 0.5
    row = pd.read_csv(res.truth_tracks_path).iloc[0]
    yy, xx = np.mgrid[0:120, 0:120]
    ball = np.hypot(xx - row.x_px, yy - row.y_px)
    ref = np.zeros((120, 120))
    for i in range(120):
        for j in range(120):
            acc = 0.0
            for a in off:
                for b in off:
                    yw, zw = (j + b - cu) / S, (cv - (i + a)) / S
                    acc += _fixed(yw, zw, k0, k1, 0.075, 0.065, 0.15, 0.015, blades, 0.05)[1]
            ref[i, j] = acc * (1.0 / (SS * SS))  # as the kernel does: no rounding ties
    ref_q = np.rint(ref * 4095)
    away = ball > res.truth["radius_m"] * S * 1.2 + 2  # the ball's pixels are not compared
    bad = np.argwhere(away & (img != ref_q))
    assert len(bad) == 0, (bad[:5], img[tuple(bad[0])], ref_q[tuple(bad[0])])
    assert len(np.unique(ref_q[away])) > 5  # rim, hub, blades, walls are all in view


def test_rotor_turns_with_the_tracks_clock(tmp_path):
    # the same scene sampled from t0 = 0.01 s: the blades must sit where they are at t0
    fps, rpm, t0 = 1000.0, 600.0, 0.01
    df = table([(0, 0, 0.07, 0.0, 0.058), (1, 0, 0.07, 0.0, 0.058)], fps)
    late = df.assign(t_s=df.t_s + t0)
    a = render_chamber(tmp_path / "a", late, rpm=rpm, **FAST)
    ang = 360.0 * rpm / 60.0 * t0  # where blade 0 is at t0
    b = render_chamber(tmp_path / "b", df, rpm=rpm, initial_angle_deg=ang, fps=fps, **FAST)
    assert a.truth["fps"] == pytest.approx(fps) and a.truth["t0_s"] == pytest.approx(t0)
    for fa, fb in zip(sorted(a.video_path.iterdir()), sorted(b.video_path.iterdir())):
        ia, ib = (cv2.imread(str(f), cv2.IMREAD_UNCHANGED).astype(int) for f in (fa, fb))
        assert np.abs(ia - ib).max() <= 1  # the same picture (up to float rounding)
    bad = df.assign(t_s=[0.0, 0.0015])
    with pytest.raises(ValueError, match="t_s is not t0 \\+ frame / fps"):
        render_chamber(tmp_path / "c", bad, fps=fps, **FAST)


def test_ramped_rotor_is_drawn_where_the_simulator_has_it(tmp_path):
    # a rotor ramping 0 -> 1200 rpm over 0.02 s, seen at t0 = 0.015 s, against a constant-speed
    # rotor started at the angle the simulator gives for that instant
    from simulator.rotor_geometry import REFERENCE_ROTOR, rotor_from_dict

    fps, t0 = 1000.0, 0.015
    rotor = rotor_from_dict(dict(REFERENCE_ROTOR, rpm=1200.0, ramp_s=0.02))
    df = table([(0, 0, 0.07, 0.0, 0.058)], fps).assign(t_s=t0)
    a = render_chamber(tmp_path / "a", df, rpm=1200.0, ramp_s=0.02, fps=fps, **FAST)
    ang = np.degrees(rotor.angle(t0))
    b = render_chamber(tmp_path / "b", df.assign(t_s=0.0), rpm=0.0, initial_angle_deg=ang, fps=fps, **FAST)
    c = render_chamber(tmp_path / "c", df, rpm=1200.0, fps=fps, **FAST)  # no ramp: elsewhere
    ia, ib, ic = (cv2.imread(str(sorted(r.video_path.iterdir())[0]), cv2.IMREAD_UNCHANGED).astype(int)
                  for r in (a, b, c))
    assert np.abs(ia - ib).max() <= 1
    assert (np.abs(ia - ic) > 10).sum() > 200  # the blades stand elsewhere
    assert a.truth["geometry"]["ramp_s"] == 0.02 and a.truth["geometry"]["rpm_start"] == 0.0
    with pytest.raises(ValueError, match="ramp_s"):
        render_chamber(tmp_path / "d", df, ramp_s=-1.0, fps=fps, **FAST)


def test_run_folder_gives_geometry_and_rotor(tmp_path):
    from data_samples.chamber import options_from_run

    run = tmp_path / "run"
    run.mkdir()
    scene = {"scene": {"type": "mill"}, "balls": {"radius_m": 0.002},
             "drum": {"radius_m": 0.06, "length_m": 0.12},
             "rotor": {"hub_radius_m": 0.012, "blades": 3, "thickness_m": 0.004,
                       "tip_radius_m": 0.045, "axial_width_m": 0.02, "rpm": 900.0,
                       "angles_deg": [0.0, 100.0, 250.0]}}
    (run / "scene.json").write_text(json.dumps(scene))
    chamber_tracks(10, 2, 2000.0, radius_m=0.002, drum_radius_m=0.06, drum_length_m=0.12,
                   tip_radius_m=0.045).to_parquet(run / "trajectories.parquet")
    opts = options_from_run(run)
    assert opts["n_blades"] == 3 and opts["blade_angles_deg"] == [0.0, 100.0, 250.0]
    rc = ballmill.main(["render", "chamber", "--tracks", str(run), "--out", str(tmp_path / "o"),
                        "--quiet", "--width-px", "160", "--height-px", "160", "--rpm", "450"])
    assert rc == 0
    truth = json.loads((tmp_path / "o" / "truth.json").read_text())
    geo = truth["geometry"]
    assert geo["drum_radius_m"] == 0.06 and geo["n_blades"] == 3 and geo["hub_radius_m"] == 0.012
    assert geo["rpm"] == 450.0  # an option given on the command line wins over the scene
    assert np.allclose(np.degrees(geo["blade_angle0_rad"]), [0.0, 100.0, 250.0])
    assert truth["radius_m"] == 0.002
    scene.pop("rotor")
    (run / "scene.json").write_text(json.dumps(scene))
    assert options_from_run(run)["n_blades"] == 0
