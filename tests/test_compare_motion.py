"""compare_motion: simulated against tracked balls in the camera's view."""

import json

import numpy as np
import pandas as pd
import pytest

from compare.camera import ChamberCamera
from compare.motion import compare_motion, to_drum_plane

CAM = ChamberCamera(px_per_m=3000.0, cx_px=260.0, cy_px=240.0, wall_x_m=0.075)
FPS = 500.0


def circling_balls(seed, n_balls=60, n_frames=80, speed_scale=1.0, drum_r=0.065):
    """Balls on circles about the axis at random radii and angular speeds, seen by CAM (pixels)."""
    g = np.random.default_rng(seed)
    r = g.uniform(0.02, drum_r - 0.004, n_balls)
    omega = speed_scale * g.uniform(20.0, 60.0, n_balls) * np.sign(g.uniform(-1, 1, n_balls))  # rad/s
    phase = g.uniform(0, 2 * np.pi, n_balls)
    f = np.arange(n_frames)
    t = f / FPS
    ang = phase[None, :] + omega[None, :] * t[:, None]
    y, z = r * np.cos(ang), r * np.sin(ang)
    px = CAM.project(np.stack([np.full(y.shape, CAM.wall_x_m), y, z], -1))
    df = pd.DataFrame({
        "frame": np.repeat(f, n_balls), "t_s": np.repeat(t, n_balls), "particle": np.tile(np.arange(n_balls), n_frames),
        "x_px": px[..., 0].ravel(), "y_px": px[..., 1].ravel(), "r_px": 7.5,
    })
    return df, r, omega


def test_drum_plane_and_speeds_are_exact_for_circular_motion():
    df, r, omega = circling_balls(1, n_balls=5, n_frames=10)
    plane = to_drum_plane(df, CAM, 0.0)
    assert np.allclose(np.hypot(plane.y_m, plane.z_m), np.tile(r, 10))
    res = compare_motion(df, df, CAM, 0.065, n_boot=50)
    # central difference over 2 frames of uniform circular motion: chord / (2 dt)
    dt = 1 / FPS
    chord_speed = r * np.abs(np.sin(omega * dt)) / dt
    assert res["speed"]["median_simulated_mps"] == pytest.approx(np.median(chord_speed))


def test_a_run_compared_with_itself_has_zero_distances():
    df, *_ = circling_balls(2)
    res = compare_motion(df, df.copy(), CAM, 0.065, n_boot=100)
    for name in ("wasserstein", "ks", "js"):
        assert res["speed"][name]["value"] == 0.0
        assert not res["speed"][name]["significant"]
    assert res["occupancy"]["js"] == 0.0 and res["occupancy"]["tv"] == 0.0
    assert res["median_speed"]["simulated"] == res["median_speed"]["tracked"]
    json.dumps(res)  # JSON-ready as promised


def test_faster_simulation_is_beyond_the_bootstrap_null_and_a_second_draw_is_not():
    sim, *_ = circling_balls(3, speed_scale=1.3)  # 30 % faster balls: a real difference
    trk, *_ = circling_balls(4)
    twin, *_ = circling_balls(5)  # same law, other balls
    far = compare_motion(sim, trk, CAM, 0.065, n_boot=200, frame_stride=10)
    near = compare_motion(twin, trk, CAM, 0.065, n_boot=200, frame_stride=10)
    for name in ("wasserstein", "ks"):
        assert far["speed"][name]["significant"], far["speed"][name]
        assert far["speed"][name]["value"] > near["speed"][name]["value"]
    assert far["speed"]["median_simulated_mps"] > 1.2 * far["speed"]["median_tracked_mps"]
    assert not near["speed"]["wasserstein"]["significant"]


def test_too_short_tracks_are_refused():
    df, *_ = circling_balls(6, n_frames=2)
    with pytest.raises(ValueError, match="3 consecutive frames"):
        compare_motion(df, df, CAM, 0.065)
    with pytest.raises(ValueError, match="frame_stride"):
        compare_motion(df, df, CAM, 0.065, frame_stride=0)


# ---------------------------------------------------------------- report


def test_report_states_the_verdicts_and_writes_readable_plots(tmp_path):
    import cv2

    from compare.replay import replay_drop
    from compare.report import write_report

    sim, *_ = circling_balls(3, speed_scale=1.3)
    trk, *_ = circling_balls(4)
    res = compare_motion(sim, trk, CAM, 0.065, n_boot=100, frame_stride=10)
    t = np.arange(400) / 2000.0
    drop = pd.DataFrame({"t_s": t, "y_m": np.maximum(0.05 - 0.5 * 9.81 * t**2, 0.0025)})
    rep = replay_drop(drop.iloc[:150], 0.8, 0.0025)
    path = write_report(res, tmp_path / "report", replay=rep, title="test")
    text = path.read_text()
    assert text.startswith("# test")
    for key, label in (("wasserstein", "Wasserstein"), ("ks", "Kolmogorov"), ("js", "Jensen")):
        row = next(line for line in text.splitlines() if line.startswith(f"| {label}"))
        assert ("**different**" in row) == res["speed"][key]["significant"]
    for png in ("speed_cdf.png", "occupancy.png", "median_speed.png", "drop_replay.png"):
        assert f"({png})" in text
        img = cv2.imread(str(path.parent / png))
        assert img is not None and img.shape[0] > 100
    with pytest.raises(FileExistsError):
        write_report(res, tmp_path / "report")
    with pytest.raises(ValueError, match="compare_motion"):
        write_report({"speed": {}}, tmp_path / "bad")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]


def bouncing_balls(seed, e, n_balls=40, n_frames=40):
    """Each ball flies along image x, bounces once off a line with restitution e (pixels)."""
    g = np.random.default_rng(seed)
    rows = []
    for p in range(n_balls):
        v = g.uniform(1.0, 2.0)  # m/s
        t_hit = g.uniform(0.01, 0.06)
        y0 = g.uniform(-0.03, 0.03)
        t = np.arange(n_frames) / FPS
        y = np.where(t < t_hit, 0.04 - v * (t_hit - t), 0.04 - e * v * (t - t_hit))
        px = CAM.project(np.column_stack([np.full(t.size, CAM.wall_x_m), y, np.full(t.size, y0)]))
        rows.append(pd.DataFrame({"frame": np.arange(n_frames), "t_s": t, "particle": p,
                                  "x_px": px[:, 0], "y_px": px[:, 1]}))
    return pd.concat(rows, ignore_index=True)


def test_impacts_seen_in_tracks_are_compared_like_speeds():
    a, b = bouncing_balls(1, e=0.9), bouncing_balls(2, e=0.4)
    same = compare_motion(a, a, CAM, 0.065, n_boot=100)
    diff = compare_motion(a, b, CAM, 0.065, n_boot=100)
    assert same["impacts"]["n_simulated"] == 40 and same["impacts"]["wasserstein"]["value"] == 0.0
    assert diff["impacts"]["ks"]["significant"] and diff["impacts"]["wasserstein"]["significant"]
    assert diff["impacts"]["median_simulated_mps"] > diff["impacts"]["median_tracked_mps"]
    before = a[a.t_s < 0.0095]  # straight flights only, before any bounce
    assert "note" in compare_motion(before, before, CAM, 0.065, n_boot=20)["impacts"]


def test_occupancy_has_a_null_level():
    a, *_ = circling_balls(8)
    b, *_ = circling_balls(9)
    far = a.assign(y_px=a.y_px + 60.0)  # the whole charge 20 mm lower in the image
    near = compare_motion(a, b, CAM, 0.065, n_boot=100)["occupancy"]
    off = compare_motion(a, far, CAM, 0.065, n_boot=100)["occupancy"]
    assert not near["null"]["js"]["significant"]
    assert off["null"]["js"]["significant"] and off["js"] > off["null"]["js"]["null_high"]
