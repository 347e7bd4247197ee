"""The rerun recording, read back with rerun's own reader: entities, timeline, counts, blueprint."""

from collections import defaultdict

import cv2
import numpy as np
import pandas as pd
import pytest
from rerun.chunk import RrdReader

from compare.camera import ChamberCamera
from compare.geometry import MillGeometry
from compare.recording import TIMELINE, write_recording

N_FRAMES = 12
FPS = 400.0
GEOM = MillGeometry.simple_rotor(rpm=600.0)
CAM = ChamberCamera(px_per_m=400.0, cx_px=32.0, cy_px=24.0, wall_x_m=GEOM.wall_x_m)


def make_inputs(rng):
    t = np.arange(N_FRAMES) / FPS
    # three tracks; particle 7 leaves after frame 5 and particle 9 starts at frame 3
    rows = []
    for f in range(N_FRAMES):
        for p in (2, 7, 9):
            if (p == 7 and f > 5) or (p == 9 and f < 3):
                continue
            rows.append((f, t[f], p, 100.0 + 3 * f + p, 50.0 + 2 * p, 6.0))
    tracks = pd.DataFrame(rows, columns=["frame", "t_s", "particle", "x_px", "y_px", "r_px"])
    n_balls = 7
    pos = rng.uniform(-0.04, 0.04, (N_FRAMES * n_balls, 3))
    traj = pd.DataFrame(
        {
            "frame": np.repeat(np.arange(N_FRAMES), n_balls),
            "t_s": np.repeat(t, n_balls),
            "particle": np.tile(np.arange(n_balls), N_FRAMES),
            "x_m": pos[:, 0], "y_m": pos[:, 1], "z_m": pos[:, 2],
            "vx_mps": rng.normal(size=pos.shape[0]), "vy_mps": 0.0, "vz_mps": 0.0,
        }
    )
    sim2d = traj.iloc[::2][["frame", "t_s", "particle"]].assign(x_px=10.0, y_px=20.0, r_px=5.0)
    video = [(tt, np.full((48, 64), 20 * k, np.uint8)) for k, tt in enumerate(t)]
    series = {
        "median_speed": {"experiment": (t, 1 + t), "simulation": (t, 2 + t)},
        "motor_power": {"simulation": (t, 100 * t)},
    }
    return t, tracks, traj, sim2d, video, series


def read_chunks(path):
    """{entity: [(record batch, is_static, timelines)]} of the recording store."""
    out = defaultdict(list)
    for ch in RrdReader(path).stream().to_chunks():
        out[ch.entity_path].append((ch.to_record_batch(), ch.is_static, set(ch.timeline_names)))
    return out


def column(chunks, entity, name):
    """All rows of a component over the timeline, sorted by time: (times_s, values)."""
    times, values = [], []
    for rb, static, _ in chunks[entity]:
        if static or name not in rb.schema.names:
            continue
        times += [v.total_seconds() for v in rb.column(TIMELINE).to_pylist()]
        values += rb.column(name).to_pylist()
    order = np.argsort(times, kind="stable")
    return np.array(times)[order], [values[i] for i in order]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    rng = np.random.default_rng(5)
    inputs = make_inputs(rng)
    t, tracks, traj, sim2d, video, series = inputs
    path = tmp_path_factory.mktemp("rec") / "compare.rrd"
    write_recording(
        path, video=iter(video), tracks=tracks, simulated_2d=sim2d, trajectories=traj, geometry=GEOM, camera=CAM,
        series=series, trail_frames=3, block_frames=5,  # several blocks per entity
    )
    return path, inputs


def test_entities_and_one_timeline(recording):
    path, _ = recording
    chunks = read_chunks(path)
    expected = {
        "/camera/video", "/camera/tracked", "/camera/tracked/trails", "/camera/simulated",
        "/mill/drum", "/mill/rotor", "/mill/rotor/hub", "/mill/rotor/blades", "/mill/balls",
        "/series/median_speed/experiment", "/series/median_speed/simulation", "/series/motor_power/simulation",
        "/camera/model/rim", "/camera/model/hub", "/camera/model/blades",
    }
    assert expected <= set(chunks)
    for entity, items in chunks.items():
        for _, static, timelines in items:
            assert static or timelines == {TIMELINE}, (entity, timelines)  # no log_time, no log_tick
    # the drum and the rotor's parts are static; the rotor turns over time
    assert all(s for _, s, _ in chunks["/mill/drum"]) and all(s for _, s, _ in chunks["/mill/rotor/blades"])
    assert not any(s for _, s, _ in chunks["/mill/rotor"])
    assert len([1 for _, s, _ in chunks["/camera/tracked"] if not s]) == 3  # 12 frames in blocks of 5


def test_counts_per_frame_match_the_inputs(recording):
    path, (t, tracks, traj, sim2d, video, series) = recording
    chunks = read_chunks(path)
    times, pts = column(chunks, "/camera/tracked", "Points2D:positions")
    assert np.allclose(times, t)
    assert [len(p) for p in pts] == list(tracks.groupby("frame").size())
    f5 = np.array(pts[5])
    expect = tracks[tracks.frame == 5].sort_values("particle")[["x_px", "y_px"]].to_numpy()
    assert np.allclose(f5, expect)
    times, balls = column(chunks, "/mill/balls", "Points3D:positions")
    assert np.allclose(times, t) and sum(len(b) for b in balls) == len(traj)
    _, sim = column(chunks, "/camera/simulated", "Points2D:positions")
    assert sum(len(s) for s in sim) == len(sim2d)
    times, blobs = column(chunks, "/camera/video", "EncodedImage:blob")
    assert np.allclose(times, t) and len(blobs) == N_FRAMES
    img = cv2.imdecode(np.array(blobs[4], np.uint8), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (48, 64) and abs(float(img.mean()) - 80.0) < 2.0
    for group, sources in series.items():
        for source, (ts, vs) in sources.items():
            times, vals = column(chunks, f"/series/{group}/{source}", "Scalars:scalars")
            assert np.allclose(times, ts) and np.allclose(np.ravel(vals), vs)


def test_trails_hold_the_last_frames_of_each_track(recording):
    path, (t, tracks, *_rest) = recording
    _, strips = column(read_chunks(path), "/camera/tracked/trails", "LineStrips2D:strips")
    for f in (0, 4, 9):
        got = [np.array(s) for s in strips[f]]
        present = sorted(tracks[tracks.frame == f].particle)
        assert len(got) == len(present)
        for p, strip in zip(present, got):
            g = tracks[(tracks.particle == p) & (tracks.frame <= f) & (tracks.frame >= f - 3)].sort_values("frame")
            assert np.allclose(strip, g[["x_px", "y_px"]].to_numpy())


def test_rotor_angle_follows_omega_t(recording):
    path, (t, *_rest) = recording
    times, quats = column(read_chunks(path), "/mill/rotor", "Transform3D:quaternion")
    q = np.array([x[0] for x in quats])
    ang = 2 * np.arctan2(q[:, 0], q[:, 3])
    assert np.allclose(np.unwrap(ang), GEOM.omega_rad_s * times, atol=1e-6)
    assert np.allclose(q[:, 1:3], 0)


def test_camera_overlay_draws_rim_and_turning_blades(recording):
    path, (t, *_rest) = recording
    chunks = read_chunks(path)
    (rim,) = [rb for rb, static, _ in chunks["/camera/model/rim"] if "LineStrips2D:strips" in rb.schema.names]
    ring = np.array(rim.column("LineStrips2D:strips").to_pylist()[0][0])
    assert np.allclose(np.hypot(ring[:, 0] - CAM.cx_px, ring[:, 1] - CAM.cy_px), GEOM.drum_radius_m * CAM.px_per_m, atol=1e-3)
    times, strips = column(chunks, "/camera/model/blades", "LineStrips2D:strips")
    assert np.allclose(times, t) and all(len(s) == GEOM.n_blades for s in strips)
    f, k = 7, 2  # the tip corner (s = tip, w = -h) of blade 2 at frame 7, projected by hand
    th = GEOM.blade_angle0_rad[k] + GEOM.omega_rad_s * t[f]
    s_, w_ = GEOM.tip_radius_m[k], -GEOM.blade_half_thickness_m[k]
    corner = CAM.project([GEOM.blade_x_hi_m[k], s_ * np.cos(th) - w_ * np.sin(th), s_ * np.sin(th) + w_ * np.cos(th)])
    assert np.allclose(np.array(strips[f][k])[1], corner, atol=1e-3)


def blueprint_records(path):
    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    rec = {}
    for ch in reader.stream(store=bp).to_chunks():
        rb = ch.to_record_batch()
        rec[ch.entity_path.lstrip("/")] = {k: rb.column(k).to_pylist()[-1] for k in rb.schema.names}
    return rec


def test_blueprint_puts_2d_and_3d_side_by_side_above_the_series(recording):
    path, _ = recording
    bp = blueprint_records(path)
    views = {k: v for k, v in bp.items() if "ViewBlueprint:class_identifier" in v}
    containers = {k: v for k, v in bp.items() if "ContainerBlueprint:container_kind" in v}
    kind = {k: v["ContainerBlueprint:container_kind"][0] for k, v in containers.items()}
    cls = {k: v["ViewBlueprint:class_identifier"][0] for k, v in views.items()}
    origin = {k: v["ViewBlueprint:space_origin"][0] for k, v in views.items()}
    horizontal = 2  # rerun's ContainerKind: Tabs 1, Horizontal 2, Vertical 3, Grid 4
    side = [
        k for k, v in containers.items()
        if kind[k] == horizontal and sorted(cls.get(c) for c in v["ContainerBlueprint:contents"]) == ["2D", "3D"]
    ]
    assert len(side) == 1
    side_views = containers[side[0]]["ContainerBlueprint:contents"]
    assert sorted(origin[c] for c in side_views) == ["/camera", "/mill"]
    (root,) = [k for k, v in containers.items() if kind[k] == 3]
    contents = containers[root]["ContainerBlueprint:contents"]
    assert contents[0] == side[0]  # the side-by-side views on top
    below = containers[contents[1]]["ContainerBlueprint:contents"]
    assert kind[contents[1]] == horizontal
    assert sorted(origin[c] for c in below) == ["/series/median_speed", "/series/motor_power"]
    assert all(cls[c] == "TimeSeries" for c in below)


def test_failed_write_leaves_no_file_and_existing_file_is_kept(tmp_path, rng):
    _, tracks, *_ = make_inputs(rng)
    path = tmp_path / "r.rrd"
    with pytest.raises(KeyError):
        write_recording(path, tracks=tracks.drop(columns=["y_px"]))
    assert list(tmp_path.iterdir()) == []
    write_recording(path, tracks=tracks)
    size = path.stat().st_size
    with pytest.raises(FileExistsError, match="exists"):
        write_recording(path, tracks=tracks)
    assert path.stat().st_size == size
    with pytest.raises(ValueError, match=".rrd"):
        write_recording(tmp_path / "r.mp4", tracks=tracks)


def test_rerun_itself_verifies_the_file(recording):
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    path, _ = recording
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not Path(exe).exists():
        pytest.skip("the rerun executable is not installed next to this Python")
    run = subprocess.run([exe, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
