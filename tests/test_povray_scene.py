"""POV-Ray export: parse-level checks of the scene files (always run; no POV-Ray needed)."""

from __future__ import annotations

import colorsys
import json
import os
import re

import numpy as np
import pandas as pd
import pytest

from simulator import povray
from simulator.povray import export_povray, export_run, sim_to_pov, speed_colours
from simulator.rotor_geometry import REFERENCE_ROTOR, blade_distance, rotor_from_dict

R_DRUM, L_DRUM, R_BALL = 0.065, 0.15, 0.0025
NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def _table(n=25, times=(0.0, 0.0013, 0.0041), seed=7):
    rng = np.random.default_rng(seed)
    parts = []
    for f, t in enumerate(times):
        rho = np.sqrt(rng.uniform(0.055 ** 2, (R_DRUM - R_BALL) ** 2, n))
        ph = rng.uniform(0.0, 2.0 * np.pi, n)
        vel = rng.normal(size=(n, 3)) * rng.uniform(0.0, 4.0, (n, 1))
        parts.append(pd.DataFrame({
            "frame": f, "t_s": t, "particle": np.arange(n),
            "x_m": rng.uniform(-0.07, 0.07, n), "y_m": rho * np.cos(ph), "z_m": rho * np.sin(ph),
            "vx_mps": vel[:, 0], "vy_mps": vel[:, 1], "vz_mps": vel[:, 2]}))
    return pd.concat(parts, ignore_index=True)


def _rotor():
    table = dict(REFERENCE_ROTOR, angles_deg=[10.0, 100.0, 200.0, 290.0], rpm=1700.0)
    return rotor_from_dict(table)


def _strip(text):
    """Scene text without comments and string literals (naive, character by character)."""
    out, i, n = [], 0, len(text)
    while i < n:
        if text.startswith("//", i):
            while i < n and text[i] != "\n":
                i += 1
        elif text[i] == '"':
            i += 1
            while i < n and text[i] != '"':
                i += 1
            i += 1
        else:
            out.append(text[i])
            i += 1
    return "".join(out)


def _vec(s):
    return np.array([float(v) for v in re.findall(NUM, s)])


def _spheres(text):
    pat = re.compile(r"sphere \{ <(%s), (%s), (%s)>, (%s) pigment \{ rgb <(%s), (%s), (%s)> \} finish \{ BallFinish \} \}" % ((NUM,) * 7))
    rows = np.array([[float(g) for g in m.groups()] for m in pat.finditer(text)])
    return rows[:, :3], rows[:, 3], rows[:, 4:]


def _blades(text):
    pat = re.compile(r"box \{ <([^>]*)>, <([^>]*)> matrix <([^>]*)>.*// blade (\d+) theta_rad=(%s)" % NUM)
    out = {}
    for m in pat.finditer(text):
        out[int(m.group(4))] = (_vec(m.group(1)), _vec(m.group(2)), _vec(m.group(3)).reshape(4, 3),
                                float(m.group(5)))
    return out


def _pov_to_sim(p):
    p = np.asarray(p) / 1000.0
    return p[..., [0, 2, 1]]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("pov") / "frames"
    df = _table()
    rotor = _rotor()
    paths = export_povray(df, out, drum_radius_m=R_DRUM, drum_length_m=L_DRUM, radius_m=R_BALL,
                          rotor=rotor, frames=[2, 0], t0_rotor_s=0.0007, width_px=320, height_px=240)
    return df, rotor, paths


def test_files_and_animation(exported):
    df, _, paths = exported
    names = [os.path.basename(p) for p in paths]
    assert names == ["frame_00002.pov", "frame_00000.pov", "animation.pov", "animation.ini"]
    assert all(os.path.isfile(p) for p in paths)
    anim = open(paths[2]).read()
    assert re.findall(r'"(frame_\d+\.pov)"', anim) == names[:2]
    assert "array[2]" in anim and "frame_number - 1" in anim
    ini = open(paths[3]).read()
    assert "Final_Frame=2" in ini and "Width=320" in ini and "Height=240" in ini
    assert not [n for n in os.listdir(os.path.dirname(os.path.dirname(paths[0]))) if n.startswith(".tmp-")]


def test_braces_balanced(exported):
    for p in exported[2][:3]:
        text = _strip(open(p).read())
        depth = 0
        for ch in text:
            depth += {"{": 1, "}": -1}.get(ch, 0)
            assert depth >= 0
        assert depth == 0
        assert text.count("<") == text.count(">")


def test_one_sphere_per_ball_at_its_position(exported):
    df, _, paths = exported
    for f, p in ((2, paths[0]), (0, paths[1])):
        g = df[df.frame == f].sort_values("particle")
        centres, radii, _ = _spheres(open(p).read())
        assert len(centres) == len(g)
        np.testing.assert_allclose(_pov_to_sim(centres), g[["x_m", "y_m", "z_m"]].to_numpy(), atol=1e-8)
        np.testing.assert_allclose(radii, 1000.0 * R_BALL)


def _reference_corners(rotor, k, theta):
    """Blade k's box corners (lab, m) straight from the definition in rotor_geometry's docstring."""
    hb = rotor.half_thickness_m[k]
    s_root = np.sqrt(rotor.root_radius_m[k] ** 2 - hb ** 2)
    s_hat = np.array([0.0, np.cos(theta), np.sin(theta)])
    w_hat = np.array([0.0, -np.sin(theta), np.cos(theta)])
    pts = []
    for x in (rotor.x_lo_m[k], rotor.x_hi_m[k]):
        for s in (s_root, rotor.tip_radius_m[k]):
            for w in (-hb, hb):
                pts.append(np.array([x, 0.0, 0.0]) + s * s_hat + w * w_hat)
    return np.array(pts)


def test_blade_boxes_match_rotor_geometry(exported):
    df, rotor, paths = exported
    for f, p in ((2, paths[0]), (0, paths[1])):
        t = float(df[df.frame == f].t_s.iloc[0])
        blades = _blades(open(p).read())
        assert sorted(blades) == list(range(rotor.n_blades))
        for k, (lo, hi, mat, theta) in blades.items():
            assert theta == pytest.approx(rotor.theta0_rad[k] + rotor.omega_radps * (t - 0.0007), abs=1e-10)
            rot = mat[:3]
            np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-10)
            assert np.linalg.det(rot) == pytest.approx(1.0)  # a rotation, no mirror
            np.testing.assert_allclose(mat[3], 0.0)
            # POV-Ray applies matrix rows as images of the local axes: P' = P @ M[:3] + M[3]
            local = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])
            world = _pov_to_sim(local @ rot + mat[3])
            ref = _reference_corners(rotor, k, theta)
            # same set of corners (order may differ: the local w axis is -w_hat)
            dist = np.linalg.norm(world[:, None, :] - ref[None, :, :], axis=2)
            assert dist.min(axis=1).max() < 1e-8 and dist.min(axis=0).max() < 1e-8
            centre = world.mean(axis=0)
            for c in world:
                # rotor_geometry puts blade k at theta0 + omega t; the export's clock starts at t0
                d_on = blade_distance(rotor, k, c, t - 0.0007).distance_m
                assert abs(d_on) < 1e-8
                out = c + 1e-4 * (c - centre) / np.linalg.norm(c - centre)
                assert blade_distance(rotor, k, out, t - 0.0007).distance_m > 0.0


def test_colours_monotone_in_speed(exported):
    df, _, paths = exported
    lo, hi = 0.0, 0.0
    for p in paths[:2]:
        hi = max(hi, float(re.search(r"to red \((%s) m/s\)" % NUM, open(p).read()).group(1)))
    g_all = df[df.frame.isin([0, 2])]
    speed_all = np.sqrt((g_all[["vx_mps", "vy_mps", "vz_mps"]].to_numpy() ** 2).sum(1))
    assert hi == pytest.approx(speed_all.max(), rel=1e-5)  # default range: 0 .. fastest ball shown
    for f, p in ((2, paths[0]), (0, paths[1])):
        g = df[df.frame == f].sort_values("particle")
        speed = np.sqrt((g[["vx_mps", "vy_mps", "vz_mps"]].to_numpy() ** 2).sum(1))
        _, _, rgb = _spheres(open(p).read())
        hue = np.array([colorsys.rgb_to_hsv(*c)[0] for c in rgb])
        hue = np.where(hue > 0.9, hue - 1.0, hue)  # pure red may come back as 1.0
        order = np.argsort(speed)
        assert np.all(np.diff(hue[order]) <= 1e-3)
        assert np.all(np.abs(rgb.max(axis=1) - 1.0) < 1e-3)  # full value


def test_speed_colours_against_colorsys():
    speeds = np.linspace(-1.0, 6.0, 141)
    got = speed_colours(speeds, (0.5, 5.0))
    for v, c in zip(speeds, got):
        u = min(max((v - 0.5) / 4.5, 0.0), 1.0)
        np.testing.assert_allclose(c, colorsys.hsv_to_rgb((1.0 - u) * 2.0 / 3.0, 1.0, 1.0), atol=1e-12)
    np.testing.assert_allclose(got[0], [0, 0, 1])
    np.testing.assert_allclose(got[-1], [1, 0, 0])


def test_coordinate_mapping():
    m = sim_to_pov(np.eye(3)) / 1000.0
    assert np.linalg.det(m) == pytest.approx(-1.0)  # right-handed sim -> left-handed POV
    np.testing.assert_allclose(sim_to_pov([0.0, 0.0, -1.0]), [0.0, -1000.0, 0.0])  # gravity is -Y
    np.testing.assert_allclose(sim_to_pov([[1.0, 2.0, 3.0]]), [[1000.0, 3000.0, 2000.0]])


def test_end_camera_on_the_axis_beyond_the_window(exported):
    text = open(exported[2][1]).read()
    m = re.search(r"camera \{ perspective location <([^>]*)> look_at <([^>]*)> right x\*(%s)" % NUM, text)
    loc, look = _pov_to_sim(_vec(m.group(1))), _pov_to_sim(_vec(m.group(2)))
    assert loc[0] > L_DRUM / 2 and abs(loc[1]) < 1e-12 and abs(loc[2]) < 1e-12
    assert look[0] < loc[0] and abs(look[1]) < 1e-12 and abs(look[2]) < 1e-12
    assert float(m.group(3)) == pytest.approx(320 / 240)


def test_oblique_camera_sees_the_whole_drum(tmp_path):
    paths = export_povray(_table(n=3), tmp_path / "o", drum_radius_m=R_DRUM, drum_length_m=L_DRUM,
                          radius_m=R_BALL, camera="oblique", frames=1, width_px=200, height_px=300)
    text = open(paths[0]).read()
    m = re.search(r"location <([^>]*)> look_at <([^>]*)> right x\*(%s) up y angle (%s)" % (NUM, NUM), text)
    loc, look = _vec(m.group(1)), _vec(m.group(2))
    aspect, angle = float(m.group(3)), np.radians(float(m.group(4)))
    f = (look - loc) / np.linalg.norm(look - loc)
    r = np.cross([0, 1, 0], f)
    r /= np.linalg.norm(r)
    u = np.cross(f, r)
    tan_h = np.tan(angle / 2)
    tan_v = tan_h / aspect
    # every point of the drum's outline projects inside the image
    ang = np.linspace(0, 2 * np.pi, 73)
    for x in (-L_DRUM / 2, L_DRUM / 2):
        ring = sim_to_pov(np.c_[np.full_like(ang, x), R_DRUM * np.cos(ang), R_DRUM * np.sin(ang)])
        d = ring - loc
        depth = d @ f
        assert np.all(depth > 0)
        assert np.all(np.abs(d @ r / depth) < tan_h) and np.all(np.abs(d @ u / depth) < tan_v)


def test_no_rotor_no_blades_and_no_legend(tmp_path):
    paths = export_povray(_table(n=4), tmp_path / "o", drum_radius_m=R_DRUM, drum_length_m=L_DRUM,
                          radius_m=R_BALL, legend=False)
    text = open(paths[0]).read()
    assert "// blade" not in text and "// hub" not in text and "ttf" not in text
    assert len(paths) == 3 + 2


@pytest.mark.parametrize("kw, match", [
    ({"camera": "top"}, "camera = 'top'"),
    ({"frames": [0, 9]}, "frames: 9"),
    ({"frames": []}, "frames"),
    ({"width_px": 0}, "width_px = 0"),
    ({"height_px": 2.5}, "height_px = 2.5"),
    ({"speed_range_mps": (3.0, 1.0)}, "speed_range_mps"),
    ({"drum_radius_m": -1.0}, "drum_radius_m = -1.0"),
    ({"radius_m": float("nan")}, "radius_m = nan"),
    ({"t0_rotor_s": float("inf")}, "t0_rotor_s"),
    ({"rotor": {"rpm": 100}}, "rotor = dict"),
])
def test_bad_options_named_and_nothing_written(tmp_path, kw, match):
    args = dict(drum_radius_m=R_DRUM, drum_length_m=L_DRUM, radius_m=R_BALL)
    args.update(kw)
    with pytest.raises(ValueError, match=re.escape(match)):
        export_povray(_table(n=3), tmp_path / "o", **args)
    assert os.listdir(tmp_path) == []


def test_bad_tables(tmp_path):
    args = dict(drum_radius_m=R_DRUM, drum_length_m=L_DRUM, radius_m=R_BALL)
    with pytest.raises(ValueError, match="missing column"):
        export_povray(_table(n=3).drop(columns="vz_mps"), tmp_path / "o", **args)
    bad = _table(n=3)
    bad.loc[4, "y_m"] = np.nan
    with pytest.raises(ValueError, match="row 4"):
        export_povray(bad, tmp_path / "o", **args)
    with pytest.raises(FileNotFoundError, match="nope.parquet"):
        export_povray(tmp_path / "nope.parquet", tmp_path / "o", **args)
    assert os.listdir(tmp_path) == []


def test_existing_folder_and_force(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    args = dict(drum_radius_m=R_DRUM, drum_length_m=L_DRUM, radius_m=R_BALL)
    with pytest.raises(FileExistsError, match="force"):
        export_povray(_table(n=3), out, **args)
    assert os.listdir(out) == ["keep.txt"]
    paths = export_povray(_table(n=3), out, force=True, **args)
    assert sorted(os.listdir(out)) == sorted(os.path.basename(p) for p in paths)
    assert sorted(os.listdir(tmp_path)) == ["o"]


def test_failure_while_writing_leaves_nothing(tmp_path, monkeypatch):
    calls = []
    real = povray.frame_scene

    def failing(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("disk full")
        return real(*a, **k)

    monkeypatch.setattr(povray, "frame_scene", failing)
    with pytest.raises(RuntimeError):
        export_povray(_table(n=3), tmp_path / "o", drum_radius_m=R_DRUM, drum_length_m=L_DRUM, radius_m=R_BALL)
    assert os.listdir(tmp_path) == []


def _fake_run(folder, rotor_table, scene_type="mill"):
    """A run folder laid out as simulator.driver writes it (scene.json = the validated config)."""
    folder.mkdir()
    cfg = {"scene": {"type": scene_type, "duration_s": 0.005, "seed": 1},
           "balls": {"count": 25, "radius_m": R_BALL, "density_kg_m3": 7800.0, "speed_mps": 1.0},
           "drum": {"radius_m": R_DRUM, "length_m": L_DRUM}}
    if rotor_table is not None:
        cfg["rotor"] = rotor_table
    (folder / "scene.json").write_text(json.dumps(cfg))
    _table().to_parquet(folder / "trajectories.parquet", index=False)
    return folder


def test_export_run_reads_scene_and_rotor(tmp_path):
    table = dict(REFERENCE_ROTOR, angles_deg=[10.0, 100.0, 200.0, 290.0], rpm=1700.0)
    run = _fake_run(tmp_path / "run", table)
    paths = export_run(run, tmp_path / "pov", frames=[1], camera="oblique", width_px=160, height_px=120)
    text = open(paths[0]).read()
    rotor = _rotor()
    blades = _blades(text)
    for k, (_, _, _, theta) in blades.items():
        assert theta == pytest.approx(rotor.theta0_rad[k] + rotor.omega_radps * 0.0013, abs=1e-10)
    assert len(_spheres(text)[0]) == 25


def test_export_run_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such folder"):
        export_run(tmp_path / "missing", tmp_path / "pov")
    run = _fake_run(tmp_path / "box", None, scene_type="box")
    with pytest.raises(ValueError, match="mill"):
        export_run(run, tmp_path / "pov")
    run = _fake_run(tmp_path / "badrotor", {"blades": 4})
    with pytest.raises(ValueError, match="scene.json"):
        export_run(run, tmp_path / "pov")
    run = _fake_run(tmp_path / "notraj", None)
    os.remove(run / "trajectories.parquet")
    with pytest.raises(FileNotFoundError, match="frame_times_s"):
        export_run(run, tmp_path / "pov")
    with pytest.raises(ValueError, match="colour"):
        export_run(tmp_path / "badrotor", tmp_path / "pov", colour="red")
    assert not (tmp_path / "pov").exists()


@pytest.mark.slow
def test_export_of_a_real_simulator_run(tmp_path):
    from simulator.driver import simulate

    scene = {"scene": {"type": "mill", "duration_s": 0.1, "seed": 2},
             "balls": {"count": 60, "radius_m": R_BALL, "density_kg_m3": 7800.0, "speed_mps": 1.0},
             "drum": {"radius_m": R_DRUM, "length_m": L_DRUM}, "contact": {"ball_ball": {"e_n": 0.8}},
             "output": {"histogram_interval_s": 0.05, "frame_times_s": [0.0, 0.05, 0.1]}}
    simulate(scene, tmp_path / "run", progress=False)
    traj = pd.read_parquet(tmp_path / "run" / "trajectories.parquet")
    paths = export_run(tmp_path / "run", tmp_path / "pov")
    assert [os.path.basename(p) for p in paths[:3]] == ["frame_00000.pov", "frame_00001.pov", "frame_00002.pov"]
    for f, p in enumerate(paths[:3]):
        g = traj[traj.frame == f].sort_values("particle")
        centres, _, _ = _spheres(open(p).read())
        np.testing.assert_allclose(_pov_to_sim(centres), g[["x_m", "y_m", "z_m"]].to_numpy(), atol=1e-8)
