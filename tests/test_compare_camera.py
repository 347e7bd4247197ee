"""Chamber camera: projection formulas, the fit from synthetic frames, and the observation model."""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from compare.camera import ChamberCamera, fit_camera_from_image
from compare.geometry import MillGeometry
from compare.observe import observe_trajectories, visible_balls

GEOM = MillGeometry.simple_rotor()  # R = 0.065 m, L = 0.15 m, 4 blades


def chamber_image(cam, geom, t_s=0.0, balls_yz=(), ball_r_m=0.0025, size=(480, 520), noise=8.0, seed=0, ss=4):
    """Synthetic axial frame: lit drum disk (200) on dark (20), dark hub and blades, grey balls.

    Every pixel is the mean of ss x ss sub-samples at their exact positions (anti-aliased edges),
    computed through the *true* camera's unproject at the wall plane.
    """
    h, w = size
    sub = (np.arange(ss) + 0.5) / ss - 0.5
    xs = (np.arange(w)[:, None] + sub[None, :]).ravel()  # sub-sample columns, px
    ys = (np.arange(h)[:, None] + sub[None, :]).ravel()
    gx, gy = np.meshgrid(xs, ys)
    pts = cam.unproject(np.stack([gx, gy], -1))
    y, z = pts[..., 1], pts[..., 2]
    rr = np.hypot(y, z)
    val = np.where(rr <= geom.drum_radius_m, 200.0, 20.0)
    r_px = ball_r_m * cam.px_per_m
    for yb, zb in balls_yz:  # each ball touches only a small window of sub-samples
        bx, by = cam.project([cam.wall_x_m, yb, zb])
        c0, c1 = np.searchsorted(xs, [bx - r_px - 1, bx + r_px + 1])
        r0, r1 = np.searchsorted(ys, [by - r_px - 1, by + r_px + 1])
        win = np.hypot(y[r0:r1, c0:c1] - yb, z[r0:r1, c0:c1] - zb) <= ball_r_m
        val[r0:r1, c0:c1][win] = 110.0
    for k, th in enumerate(geom.blade_angles(t_s)):
        s = y * np.cos(th) + z * np.sin(th)
        wv = -y * np.sin(th) + z * np.cos(th)
        blade = (s >= 0) & (s <= geom.tip_radius_m[k]) & (np.abs(wv) <= geom.blade_half_thickness_m[k])
        val[blade] = 60.0
    val[rr <= geom.hub_radius_m] = 40.0
    img = val.reshape(h, ss, w, ss).mean(axis=(1, 3)) + np.random.default_rng(seed).normal(0, noise, (h, w))
    return np.clip(img, 0, 255)


# ---------------------------------------------------------------- projection


def test_orthographic_formula_and_axes():
    cam = ChamberCamera(px_per_m=2000.0, cx_px=320.0, cy_px=240.0, wall_x_m=0.075)
    px = cam.project([[0.01, 0.02, -0.03], [-0.07, 0.0, 0.0]])
    assert np.allclose(px[0], [320 + 0.02 * 2000, 240 + 0.03 * 2000])  # +y right, +z up (y_px down)
    assert np.allclose(px[1], [320, 240])  # the axis projects to the centre at any depth


def test_roll_turns_the_image_counterclockwise():
    cam = ChamberCamera(px_per_m=1000.0, cx_px=0.0, cy_px=0.0, roll_rad=np.pi / 2)
    # with 90 degrees roll, sim +y appears pointing up in the image (y_px decreasing)
    assert np.allclose(cam.project([0.0, 0.01, 0.0]), [0.0, -10.0])
    assert np.allclose(cam.project([0.0, 0.0, 0.01]), [-10.0, 0.0])


def test_perspective_agrees_at_the_wall_and_shrinks_with_depth():
    ortho = ChamberCamera(px_per_m=1500.0, cx_px=100.0, cy_px=90.0, wall_x_m=0.075)
    persp = dataclasses.replace(ortho, distance_m=0.3)
    p_wall = [[0.075, 0.03, 0.02]]
    assert np.allclose(persp.project(p_wall), ortho.project(p_wall))
    deep = persp.project([[0.075 - 0.1, 0.03, 0.02]])[0] - [100.0, 90.0]
    at_wall = persp.project(p_wall)[0] - [100.0, 90.0]
    assert np.allclose(deep, at_wall * 0.3 / 0.4)  # pinhole: scale ~ 1 / distance
    assert persp.project_radius(0.0025, 0.075 - 0.1) == pytest.approx(0.0025 * 1500 * 0.3 / 0.4)


@settings(max_examples=80, deadline=None)
@given(
    hs.floats(100, 1e4),
    hs.floats(-np.pi, np.pi),
    hs.one_of(hs.none(), hs.floats(0.05, 2.0)),
    hs.floats(0, 0.15),
    hs.tuples(hs.floats(-1e3, 1e3), hs.floats(-1e3, 1e3)),
)
def test_unproject_inverts_project(scale, roll, dist, depth, q):
    cam = ChamberCamera(px_per_m=scale, cx_px=311.2, cy_px=207.9, wall_x_m=0.075, roll_rad=roll, distance_m=dist)
    p = cam.unproject(np.array([q]), depth)
    assert p[0, 0] == pytest.approx(0.075 - depth)
    assert np.allclose(cam.project(p), [q], atol=1e-8)


def test_bad_camera_values_are_refused():
    with pytest.raises(ValueError, match="px_per_m"):
        ChamberCamera(px_per_m=0.0, cx_px=0.0, cy_px=0.0)
    with pytest.raises(ValueError, match="distance_m"):
        ChamberCamera(px_per_m=1.0, cx_px=0.0, cy_px=0.0, distance_m=-1.0)
    with pytest.raises(ValueError, match="points_m"):
        ChamberCamera(px_per_m=1.0, cx_px=0.0, cy_px=0.0).project([1.0, 2.0])


# ---------------------------------------------------------------- fit from an image


def random_balls(rng, n, r_max=0.0625):
    phi = rng.uniform(0, 2 * np.pi, n)
    rad = rng.uniform(0.02, r_max, n)
    return np.c_[rad * np.cos(phi), rad * np.sin(phi)]


@pytest.mark.parametrize(
    "scale, cx, cy, noise, dtype",
    [(3000.3, 261.37, 238.81, 8.0, np.uint8), (2480.0, 240.6, 251.2, 15.0, np.uint16), (3300.0, 255.9, 236.4, 4.0, float)],
)
def test_fit_maps_truth_points_within_half_a_pixel(scale, cx, cy, noise, dtype, rng):
    truth = ChamberCamera(px_per_m=scale, cx_px=cx, cy_px=cy, wall_x_m=GEOM.wall_x_m)
    img = chamber_image(truth, GEOM, t_s=0.013, balls_yz=random_balls(rng, 80), noise=noise, seed=int(scale))
    if dtype is np.uint16:
        img = (img * 16).astype(np.uint16)  # 12-bit data in a 16-bit frame
    img = img.astype(dtype)
    fit = fit_camera_from_image(img, GEOM.drum_radius_m, wall_x_m=GEOM.wall_x_m, hub_radius_m=GEOM.hub_radius_m)
    pts = np.c_[GEOM.wall_x_m - rng.uniform(0, 0.02, 500), random_balls(rng, 500, 0.065)]
    err = np.hypot(*(fit.camera.project(pts) - truth.project(pts)).T)
    assert err.max() < 0.5
    assert err.max() < 0.1  # in practice far better than the target
    assert fit.rim_radius_px == pytest.approx(scale * GEOM.drum_radius_m, abs=0.1)
    assert fit.rotor_centre_px is not None and fit.rotor_offset_px < 0.3
    assert fit.hub_radius_px == pytest.approx(scale * GEOM.hub_radius_m, abs=0.3)
    assert (fit.camera.width_px, fit.camera.height_px) == (520, 480)


def test_fit_survives_balls_on_the_rim_and_rgb_frames(rng):
    truth = ChamberCamera(px_per_m=2900.0, cx_px=258.2, cy_px=241.7, wall_x_m=GEOM.wall_x_m)
    phi = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    rim_balls = 0.0625 * np.c_[np.cos(phi), np.sin(phi)]  # a ring of balls touching the drum
    img = chamber_image(truth, GEOM, balls_yz=np.r_[rim_balls, random_balls(rng, 40)], seed=3)
    rgb = np.repeat(img[..., None], 3, axis=2).astype(np.uint8)
    fit = fit_camera_from_image(rgb, GEOM.drum_radius_m, wall_x_m=GEOM.wall_x_m)
    pts = np.c_[np.full(300, GEOM.wall_x_m), random_balls(rng, 300, 0.065)]
    assert np.abs(fit.camera.project(pts) - truth.project(pts)).max() < 0.5
    assert fit.rotor_centre_px is None  # not asked for


@pytest.mark.parametrize("size, cx, cy, scale", [((400, 520), 261.3, 200.7, 3600.0), ((480, 400), 200.2, 240.6, 3300.0)])
def test_fit_with_the_drum_cut_by_the_frame_and_uneven_light(size, cx, cy, scale, rng):
    truth = ChamberCamera(px_per_m=scale, cx_px=cx, cy_px=cy, wall_x_m=GEOM.wall_x_m)
    img = chamber_image(truth, GEOM, balls_yz=random_balls(rng, 60), size=size, ss=2)
    assert 2 * scale * GEOM.drum_radius_m > min(size)  # the rim leaves the frame
    h, w = size
    yy, xx = np.mgrid[0:h, 0:w]
    img = img * (1 - 0.35 * ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2))  # vignette
    fit = fit_camera_from_image(img, GEOM.drum_radius_m, wall_x_m=GEOM.wall_x_m, hub_radius_m=GEOM.hub_radius_m)
    pts = np.c_[np.full(300, GEOM.wall_x_m), random_balls(rng, 300, 0.065)]
    assert np.abs(fit.camera.project(pts) - truth.project(pts)).max() < 0.1
    assert fit.rim_inliers < 720  # rays that leave the frame were left out


def test_fit_refuses_images_without_a_drum():
    with pytest.raises(ValueError, match="uniform"):
        fit_camera_from_image(np.full((100, 100), 7, np.uint8), 0.065)
    with pytest.raises(ValueError, match="drum_radius_m"):
        fit_camera_from_image(np.zeros((100, 100)), -1.0)
    frame = np.full((100, 100), 200.0)
    frame[0, 0] = 0.0  # all bright apart from one pixel: no rim in view
    with pytest.raises(ValueError, match="rim"):
        fit_camera_from_image(frame, 0.065)


# ---------------------------------------------------------------- observation model


def naive_visible(p, r, cam, geom, t, depth, steps=400):
    """Brute force: march along each line of sight, and test every nearer ball's image disk."""
    theta = geom.blade_angles(t)
    xc = None if cam.distance_m is None else cam.wall_x_m + cam.distance_m
    px = cam.project(p)
    rpx = cam.project_radius(r, p[:, 0])
    vis = np.zeros(len(p), dtype=bool)
    for i, (x, y, z) in enumerate(p):
        if cam.wall_x_m - x > depth:
            continue
        blocked = False
        for xe in np.linspace(x, cam.wall_x_m, steps):
            lam = 1.0 if xc is None else (xc - xe) / (xc - x)
            yy, zz = lam * y, lam * z
            if np.hypot(yy, zz) < geom.hub_radius_m:
                blocked = True
            for k, th in enumerate(theta):
                if not (geom.blade_x_lo_m[k] <= xe <= geom.blade_x_hi_m[k]) or xe <= x:
                    continue
                s = yy * np.cos(th) + zz * np.sin(th)
                w = -yy * np.sin(th) + zz * np.cos(th)
                if geom.hub_radius_m <= s <= geom.tip_radius_m[k] and abs(w) <= geom.blade_half_thickness_m[k]:
                    blocked = True
        for j in range(len(p)):
            if p[j, 0] > x and np.hypot(*(px[i] - px[j])) < rpx[j]:
                blocked = True
        vis[i] = not blocked
    return vis


def random_charge(rng, n, geom, r_ball):
    phi = rng.uniform(0, 2 * np.pi, n)
    rad = rng.uniform(geom.hub_radius_m + r_ball, geom.drum_radius_m - r_ball, n)
    x = rng.uniform(geom.wall_x_m - 0.045, geom.wall_x_m - r_ball, n)
    return np.c_[x, rad * np.cos(phi), rad * np.sin(phi)]


@pytest.mark.parametrize("distance_m", [None, 0.25])
def test_visible_balls_matches_brute_force(distance_m, rng):
    geom = MillGeometry.simple_rotor(n_blades=4, blade_width_m=0.03)
    cam = ChamberCamera(px_per_m=3000.0, cx_px=260.0, cy_px=240.0, wall_x_m=geom.wall_x_m, distance_m=distance_m)
    r = 0.0025
    p = random_charge(rng, 250, geom, r)
    got = visible_balls(p, r, cam, geom, t_s=0.004, depth_m=0.03)
    expect = naive_visible(p, np.full(len(p), r), cam, geom, 0.004, 0.03)
    assert np.array_equal(got, expect)
    # all three reasons occur in this charge, so the test exercises each of them
    deep = (geom.wall_x_m - p[:, 0]) > 0.03
    assert deep.any() and (~got & ~deep).any() and got.any()


def test_blade_in_front_hides_and_blade_behind_does_not():
    geom = MillGeometry(
        drum_radius_m=0.065, drum_length_m=0.15, hub_radius_m=0.015, tip_radius_m=0.05,
        blade_half_thickness_m=0.003, blade_angle0_rad=[0.0], blade_x_lo_m=[0.05], blade_x_hi_m=[0.06],
        omega_rad_s=np.pi / 2 / 0.1,  # a quarter turn in 0.1 s
    )
    cam = ChamberCamera(px_per_m=3000.0, cx_px=0.0, cy_px=0.0, wall_x_m=geom.wall_x_m)
    behind = [0.04, 0.03, 0.0]  # on the blade's line of sight, deeper than the blade
    front = [0.07, 0.0, 0.03]  # between blade and wall, off the blade
    assert list(visible_balls([behind, front], 0.002, cam, geom, 0.0, depth_m=0.05)) == [False, True]
    # a quarter turn later the blade points along +z and no longer hides the ball on +y
    assert list(visible_balls([behind, front], 0.002, cam, geom, 0.1, depth_m=0.05)) == [True, True]
    # a nearer ball on the same line of sight hides the deeper one
    assert list(visible_balls([[0.06, 0.0, 0.04], [0.07, 0.001, 0.04]], 0.002, cam, geom, 0.0, depth_m=0.05)) == [
        False,
        True,
    ]


def test_geometry_from_the_simulator_rotor_and_per_blade_sizes():
    from simulator.rotor_geometry import Rotor

    rotor = Rotor(
        omega_radps=50.0, hub_radius_m=0.015, theta0_rad=np.array([0.0, np.pi]),
        half_thickness_m=np.array([0.002, 0.004]), root_radius_m=np.array([0.015, 0.015]),
        tip_radius_m=np.array([0.05, 0.04]), x_lo_m=np.array([0.0, 0.03]), x_hi_m=np.array([0.02, 0.05]),
    )
    g = MillGeometry.from_rotor(rotor, 0.065, 0.15)
    assert g.n_blades == 2 and g.wall_x_m == 0.075
    assert np.allclose(g.blade_angles(0.01), [0.5, np.pi + 0.5])
    cam = ChamberCamera(px_per_m=3000.0, cx_px=0.0, cy_px=0.0, wall_x_m=g.wall_x_m)
    # blade 1 points along -y, is 0.04 m long and 8 mm thick
    pts = [[0.01, -0.035, 0.0035], [0.01, -0.045, 0.0], [0.01, -0.035, 0.0045]]
    assert list(visible_balls(pts, 0.001, cam, g, 0.0, depth_m=0.1)) == [False, True, True]
    with pytest.raises(ValueError, match="tip_radius_m"):
        MillGeometry(0.065, 0.15, 0.015, [0.05], 0.002, [0.0, 1.0], [0.0, 0.0], [0.01, 0.01])


def test_ramped_rotor_angles_follow_the_simulator():
    from simulator.rotor_geometry import REFERENCE_ROTOR, rotor_from_dict

    rotor = rotor_from_dict(dict(REFERENCE_ROTOR, rpm=1300.0, rpm_start=200.0, ramp_s=0.05))
    g = MillGeometry.from_rotor(rotor, 0.065, 0.15)
    again = MillGeometry.from_dict(g.to_dict())  # what a chamber truth.json carries
    for t in (0.0, 0.01, 0.049, 0.05, 0.3):
        want = [rotor.blade_angle(k, t) for k in range(rotor.n_blades)]
        assert np.allclose(g.blade_angles(t), want, rtol=0, atol=1e-12)
        assert np.allclose(again.blade_angles(t), want, rtol=0, atol=1e-12)
    # on the ramp the blades lag a constant-speed rotor: half the speed difference times the time
    lag = g.omega_rad_s * 0.05 - g.rotor_angle(0.05)
    assert lag == pytest.approx(0.5 * 2 * np.pi * (1300.0 - 200.0) / 60.0 * 0.05)


def test_observe_trajectories_is_visible_balls_frame_by_frame(rng):
    cam = ChamberCamera(px_per_m=3000.0, cx_px=260.0, cy_px=240.0, wall_x_m=GEOM.wall_x_m, width_px=520, height_px=480)
    r = 0.0025
    frames = []
    for f in range(4):
        p = random_charge(rng, 120, GEOM, r)
        frames.append(
            pd.DataFrame(
                {"frame": f, "t_s": f / 500, "particle": np.arange(120), "x_m": p[:, 0], "y_m": p[:, 1],
                 "z_m": p[:, 2], "vx_mps": 0.0, "vy_mps": 1.0, "vz_mps": 0.0}
            )
        )
    traj = pd.concat(frames, ignore_index=True).sample(frac=1, random_state=1)
    out = observe_trajectories(traj, cam, GEOM, r, depth_m=0.02)
    assert list(out.columns[:6]) == ["frame", "t_s", "particle", "x_px", "y_px", "r_px"]
    for f, g in traj.groupby("frame"):
        g = g.sort_values("particle")
        vis = visible_balls(g[["x_m", "y_m", "z_m"]].to_numpy(), r, cam, GEOM, f / 500, depth_m=0.02)
        seen = out[out.frame == f]
        assert list(seen.particle) == list(g.particle[vis])
        assert np.allclose(seen[["x_px", "y_px"]].to_numpy(), cam.project(g[["x_m", "y_m", "z_m"]].to_numpy()[vis]))
    assert 0 < len(out) < len(traj)


def test_camera_dict_round_trip():
    cam = ChamberCamera(px_per_m=1234.5, cx_px=3.5, cy_px=7.25, wall_x_m=0.075, roll_rad=0.1, distance_m=0.3,
                        width_px=64, height_px=48)
    assert ChamberCamera.from_dict(cam.to_dict()) == cam
    with pytest.raises(ValueError, match="centre_px"):
        ChamberCamera.from_dict({"px_per_m": 1.0})


# ---------------------------------------------------------------- the renderer's chamber clips


@pytest.mark.parametrize("distance_m, video_format", [(None, "png"), (0.4, "mp4")])
def test_fit_on_a_rendered_clip_maps_truth_within_half_a_pixel(distance_m, video_format, tmp_path, rng):
    render = pytest.importorskip("data_samples.render")
    if not hasattr(render, "render_chamber"):
        pytest.skip("data_samples.render.render_chamber is not available")
    import cv2

    n = 80
    phi, rad = rng.uniform(0, 2 * np.pi, n), rng.uniform(0.02, 0.062, n)
    x = rng.uniform(0.075 - 0.03, 0.075 - 0.0025, n)
    df = pd.concat(
        pd.DataFrame({"frame": f, "t_s": f / 2000, "particle": np.arange(n), "x_m": x,
                      "y_m": rad * np.cos(phi + 0.02 * f), "z_m": rad * np.sin(phi + 0.02 * f)})
        for f in range(2)
    )
    res = render.render_chamber(tmp_path / "clip", df, fps=2000.0, width_px=360, height_px=330,
                                distance_m=distance_m, video_format=video_format, progress=False)
    cam_truth = ChamberCamera.from_dict(res.truth["camera"])
    geo = res.truth["geometry"]
    if video_format == "png":
        frame = cv2.imread(str(sorted(res.video_path.iterdir())[1]), cv2.IMREAD_UNCHANGED)
    else:
        cap = cv2.VideoCapture(str(res.video_path))
        cap.read()
        ok, frame = cap.read()
        cap.release()
        assert ok
    fit = fit_camera_from_image(frame, geo["drum_radius_m"], wall_x_m=cam_truth.wall_x_m,
                                distance_m=distance_m, hub_radius_m=geo["hub_radius_m"])
    truth = pd.read_csv(res.truth_tracks_path)
    truth = truth[truth.frame == 1]
    err = np.hypot(*(fit.camera.project(truth[["x_m", "y_m", "z_m"]].to_numpy())
                     - truth[["x_px", "y_px"]].to_numpy()).T)
    assert err.max() < 0.5
    assert fit.rotor_offset_px < 0.5
    # the renderer's own camera maps the truth positions the same way (same convention)
    assert np.allclose(cam_truth.project(truth[["x_m", "y_m", "z_m"]].to_numpy()), truth[["x_px", "y_px"]], atol=1e-6)


@pytest.mark.parametrize("distance_m", [None, 0.4])
def test_visible_balls_agrees_with_the_renderers_visible_fraction(distance_m, tmp_path, rng):
    """Two independent occlusion models: the renderer counts visible sub-samples of each silhouette,
    visible_balls tests the centre's line of sight. A fully visible silhouette must have a visible
    centre, and a fully hidden one a hidden centre."""
    render = pytest.importorskip("data_samples.render")
    if not hasattr(render, "render_chamber"):
        pytest.skip("data_samples.render.render_chamber is not available")
    n = 400
    phi, rad = rng.uniform(0, 2 * np.pi, n), rng.uniform(0.018, 0.062, n)
    df = pd.DataFrame({"frame": 0, "t_s": 0.0, "particle": np.arange(n), "x_m": rng.uniform(-0.0725, 0.0725, n),
                       "y_m": rad * np.cos(phi), "z_m": rad * np.sin(phi)})
    res = render.render_chamber(tmp_path / "clip", df, fps=1000.0, width_px=300, height_px=300,
                                distance_m=distance_m, initial_angle_deg=20.0, progress=False)
    g = res.truth["geometry"]
    geom = MillGeometry.from_dict(g)
    assert np.allclose(geom.blade_x_lo_m, MillGeometry.simple_rotor().blade_x_lo_m)  # same default layout
    assert MillGeometry.from_dict(geom.to_dict()).to_dict() == geom.to_dict()
    cam = ChamberCamera.from_dict(res.truth["camera"], 300, 300)
    truth = pd.read_csv(res.truth_tracks_path).sort_values("particle")
    vis = visible_balls(truth[["x_m", "y_m", "z_m"]].to_numpy(), 0.0025, cam, geom, 0.0, depth_m=1.0)
    frac = truth["visible_fraction"].to_numpy()
    assert not np.any((frac == 1) & ~vis)
    assert not np.any((frac == 0) & vis)
    assert 0.2 < vis.mean() < 0.9 and np.mean((frac > 0.5) == vis) > 0.85
