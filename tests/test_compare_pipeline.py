"""`ballmill compare` end to end: a run folder, tracks, camera/geometry JSON or a rendered video."""

import json

import numpy as np
import pandas as pd
import pytest
from rerun.chunk import RrdReader

import ballmill
from compare.camera import ChamberCamera
from compare.geometry import MillGeometry
from compare.observe import observe_trajectories

GEOM = MillGeometry.simple_rotor(rpm=300.0)
FPS = 1000.0
R_BALL = 0.0025


def write_run(folder, seed=0, n_balls=150, n_frames=40, speed_scale=1.0):
    """A run folder whose balls circle the axis near the transparent wall."""
    g = np.random.default_rng(seed)
    r = g.uniform(0.022, 0.06, n_balls)
    omega = speed_scale * g.uniform(15.0, 45.0, n_balls)
    phase = g.uniform(0, 2 * np.pi, n_balls)
    x = g.uniform(GEOM.wall_x_m - 0.012, GEOM.wall_x_m - R_BALL, n_balls)
    t = np.arange(n_frames) / FPS
    ang = phase[None, :] + omega[None, :] * t[:, None]
    traj = pd.DataFrame({
        "frame": np.repeat(np.arange(n_frames), n_balls), "t_s": np.repeat(t, n_balls),
        "particle": np.tile(np.arange(n_balls), n_frames), "x_m": np.tile(x, n_frames),
        "y_m": (r * np.cos(ang)).ravel(), "z_m": (r * np.sin(ang)).ravel(),
        "vx_mps": 0.0, "vy_mps": (-r * omega * np.sin(ang)).ravel(), "vz_mps": (r * omega * np.cos(ang)).ravel(),
    })
    folder.mkdir(parents=True)
    traj.to_parquet(folder / "trajectories.parquet")
    (folder / "summary.json").write_text(json.dumps({"sim_time_s": float(t[-1]), "collisions": {}}))
    pd.DataFrame({"t_s": t, "median_speed_mps": 1.0, "power_in_W": 2.0 + t}).to_csv(folder / "timeseries.csv", index=False)
    return traj


def test_run_against_its_own_observed_balls_gives_zero_and_writes_everything(tmp_path, capsys):
    traj = write_run(tmp_path / "run")
    cam = ChamberCamera(px_per_m=3000.0, cx_px=250.0, cy_px=240.0, wall_x_m=GEOM.wall_x_m, width_px=500, height_px=480)
    (tmp_path / "camera.json").write_text(json.dumps(cam.to_dict()))
    (tmp_path / "geometry.json").write_text(json.dumps({"geometry": GEOM.to_dict()}))  # truth.json style
    seen = observe_trajectories(traj, cam, GEOM, R_BALL, depth_m=0.01)
    seen[["frame", "t_s", "particle", "x_px", "y_px", "r_px"]].to_csv(tmp_path / "tracks.csv", index=False)
    out = tmp_path / "out"
    code = ballmill.main(["compare", str(tmp_path / "run"), str(tmp_path / "tracks.csv"), "--out", str(out),
                          "--camera", str(tmp_path / "camera.json"), "--geometry", str(tmp_path / "geometry.json"),
                          "--depth-m", "0.01", "--n-boot", "50", "--no-progress"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "recording.rrd" in printed and "report.md" in printed
    m = json.loads((out / "metrics.json").read_text())
    for name in ("wasserstein", "ks", "js"):
        assert m["speed"][name]["value"] == 0.0
    assert m["occupancy"]["js"] == 0.0
    assert all(m["impacts"][k]["value"] == 0.0 for k in ("wasserstein", "ks", "js"))  # the balls' curvature
    assert m["geometry"]["rpm"] == pytest.approx(300.0)
    assert (out / "report" / "report.md").is_file()
    entities = {ch.entity_path for ch in RrdReader(out / "recording.rrd").stream().to_chunks()}
    assert {"/camera/tracked", "/camera/simulated", "/mill/balls", "/mill/rotor",
            "/series/median_speed/experiment", "/series/motor_power/simulation"} <= entities
    assert sorted(p.name for p in tmp_path.iterdir()) == ["camera.json", "geometry.json", "out", "run", "tracks.csv"]
    # the same output folder again is a user error (exit 2), not an overwrite
    code = ballmill.main(["compare", str(tmp_path / "run"), str(tmp_path / "tracks.csv"), "--out", str(out),
                          "--camera", str(tmp_path / "camera.json"), "--no-progress"])
    assert code == 2 and "exists" in capsys.readouterr().err


def test_user_errors_name_the_option(tmp_path, capsys):
    write_run(tmp_path / "run")
    pd.DataFrame({"frame": [0], "t_s": [0.0], "particle": [0], "x_px": [1.0], "y_px": [1.0]}).to_csv(
        tmp_path / "tracks.csv", index=False)
    base = ["compare", str(tmp_path / "run"), str(tmp_path / "tracks.csv"), "--out", str(tmp_path / "o"), "--no-progress"]
    assert ballmill.main(base) == 2
    assert "--camera" in capsys.readouterr().err
    assert ballmill.main(base + ["--camera", str(tmp_path / "nope.json")]) == 2
    assert "nope.json" in capsys.readouterr().err
    assert ballmill.main(["compare", str(tmp_path / "norun"), "x.csv", "--out", str(tmp_path / "o")]) == 2
    assert "RUN" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_compare_with_a_rendered_video_fits_the_camera_and_logs_frames(tmp_path):
    render = pytest.importorskip("data_samples.render")
    if not hasattr(render, "render_chamber"):
        pytest.skip("data_samples.render.render_chamber is not available")
    from compare.pipeline import compare

    traj = write_run(tmp_path / "run", n_balls=80, n_frames=12)
    res = render.render_chamber(tmp_path / "clip", traj, fps=FPS, width_px=320, height_px=300, rpm=300.0,
                                progress=False)
    truth = pd.read_csv(res.truth_tracks_path)
    tracks = truth[truth.visible_fraction > 0.5][["frame", "t_s", "particle", "x_px", "y_px", "r_px"]]
    out = compare(tmp_path / "run", tracks, tmp_path / "out", video=res.video_path, geometry=res.truth_path,
                  n_boot=50, progress=False)
    assert out["result"]["inputs"]["visible_depth_m"] == 0.15  # default: the whole drum, as rendered
    fit = out["result"]["inputs"]["camera_fit"]
    cam_truth = res.truth["camera"]
    assert fit["rim_radius_px"] == pytest.approx(cam_truth["px_per_m"] * 0.065, abs=0.3)
    assert np.allclose(out["result"]["camera"]["centre_px"], cam_truth["centre_px"], atol=0.3)
    chunks = [ch for ch in RrdReader(out["recording"]).stream().to_chunks() if ch.entity_path == "/camera/video"]
    assert sum(ch.num_rows for ch in chunks) == 12


def test_geometry_and_ball_radius_come_from_the_runs_scene(tmp_path):
    from compare.pipeline import compare

    traj = write_run(tmp_path / "run")
    scene = {"scene": {"type": "mill"}, "drum": {"radius_m": 0.07, "length_m": 0.12}, "balls": {"radius_m": 0.002}}
    (tmp_path / "run" / "scene.json").write_text(json.dumps(scene))
    cam = ChamberCamera(px_per_m=3000.0, cx_px=250.0, cy_px=240.0, wall_x_m=0.06, width_px=500, height_px=480)
    geom = MillGeometry(drum_radius_m=0.07, drum_length_m=0.12)
    traj = traj.assign(x_m=traj.x_m - 0.015)  # keep the balls inside the shorter drum
    traj.to_parquet(tmp_path / "run" / "trajectories.parquet")
    seen = observe_trajectories(traj, cam, geom, 0.002, depth_m=0.01)
    out = compare(tmp_path / "run", seen, tmp_path / "out", camera=cam.to_dict(), depth_m=0.01, n_boot=20,
                  recording=False, progress=False)
    res = out["result"]
    assert res["geometry"]["drum_radius_m"] == 0.07 and res["inputs"]["ball_radius_m"] == 0.002
    assert "scene.json" in res["inputs"]["geometry"] and res["speed"]["wasserstein"]["value"] == 0.0
    # a run with a rotor: its blades come from the scene too
    scene["rotor"] = {"hub_radius_m": 0.012, "blades": 3, "thickness_m": 0.004, "tip_radius_m": 0.05,
                      "axial_width_m": 0.02, "rpm": 100.0}
    (tmp_path / "run" / "scene.json").write_text(json.dumps(scene))
    out = compare(tmp_path / "run", seen, tmp_path / "out2", camera=cam.to_dict(), depth_m=0.01, n_boot=20,
                  recording=False, progress=False)
    g = out["result"]["geometry"]
    assert g["hub_radius_m"] == 0.012 and len(g["tip_radius_m"]) == 3
    assert "rotor" in out["result"]["inputs"]["geometry"]
    # an incomplete rotor table is named, with the way out
    scene["rotor"] = {"rpm": 100}
    (tmp_path / "run" / "scene.json").write_text(json.dumps(scene))
    with pytest.raises(ValueError, match="hub_radius_m.*--geometry"):
        compare(tmp_path / "run", seen, tmp_path / "out3", camera=cam.to_dict(), progress=False)
