"""``ballmill simulate --povray``: POV-Ray scene files of chosen frames, written into the run folder."""

import math
import os
import re
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

import ballmill
from simulator.povray import sim_to_pov
from simulator.rotor_geometry import REFERENCE_ROTOR, rotor_from_dict

SCENE = """
[scene]
type = "mill"
duration_s = 0.03
seed = 2

[balls]
count = 60
radius_m = 0.0025
density_kg_m3 = 7800.0
speed_mps = 1.0

[drum]
radius_m = 0.065
length_m = 0.15

[rotor]
hub_radius_m = 0.015
blades = 4
thickness_m = 0.005
tip_radius_m = 0.050
axial_width_m = 0.025
rpm = 1300.0

[gravity]
g_mps2 = 9.81

[contact.ball_ball]
e_n = 0.8
"""

_SPHERE = re.compile(r"^sphere \{ <([-\d.e]+), ([-\d.e]+), ([-\d.e]+)>, ([-\d.e]+)")
_BLADE = re.compile(r"// blade (\d+) theta_rad=([-\d.e]+)")


@pytest.fixture()
def scene_file(tmp_path):
    p = tmp_path / "mill.toml"
    p.write_text(SCENE)
    return p


def _frame_files(folder):
    return sorted(f for f in os.listdir(folder) if f.startswith("frame_") and f.endswith(".pov"))


def test_povray_frames_hold_the_balls_and_blades_at_the_requested_times(scene_file, tmp_path, capsys):
    out = tmp_path / "run"
    rc = ballmill.main(["simulate", str(scene_file), "--out", str(out), "--no-progress", "--povray",
                        "--povray-times", "0.01,0.03", "--povray-size", "160x120"])
    assert rc == 0
    assert "2 frame file(s)" in capsys.readouterr().out
    pov = out / "povray"
    files = _frame_files(pov)
    assert len(files) == 2
    assert (pov / "animation.ini").exists() and (pov / "animation.pov").exists()
    traj = pd.read_parquet(out / "trajectories.parquet")
    rotor = rotor_from_dict(dict(REFERENCE_ROTOR, rpm=1300.0))
    for name, t in zip(files, (0.01, 0.03)):
        text = (pov / name).read_text()
        assert f"t = {t:.9g} s" in text.splitlines()[0]
        spheres = np.array([[float(v) for v in m.groups()] for m in map(_SPHERE.match, text.splitlines()) if m])
        rows = traj[np.isclose(traj["t_s"], t)].sort_values("particle")
        assert len(spheres) == len(rows) == 60
        want = sim_to_pov(rows[["x_m", "y_m", "z_m"]].to_numpy())
        assert np.abs(spheres[:, :3] - want).max() < 1e-4  # written with 5 decimals, mm
        assert np.allclose(spheres[:, 3], 2.5)
        blades = {int(k): float(th) for k, th in _BLADE.findall(text)}
        assert sorted(blades) == [0, 1, 2, 3]
        for k, th in blades.items():
            assert math.isclose(th, rotor.theta0_rad[k] + rotor.omega_radps * t, abs_tol=1e-9)
    assert "Width=160\nHeight=120" in (pov / "animation.ini").read_text()


def test_povray_without_times_exports_the_end_of_the_run(scene_file, tmp_path):
    out = tmp_path / "run"
    assert ballmill.main(["simulate", str(scene_file), "--out", str(out), "--no-progress", "--povray"]) == 0
    files = _frame_files(out / "povray")
    assert len(files) == 1
    assert "t = 0.03 s" in (out / "povray" / files[0]).read_text().splitlines()[0]


def test_povray_time_outside_the_run_is_refused_before_anything_is_written(scene_file, tmp_path, capsys):
    out = tmp_path / "run"
    rc = ballmill.main(["simulate", str(scene_file), "--out", str(out), "--no-progress", "--povray",
                        "--povray-times", "0.01,0.5"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--povray-times" in err and "0.5" in err and err.count("\n") == 1
    assert not out.exists()
    rc = ballmill.main(["simulate", str(scene_file), "--out", str(out), "--no-progress",
                        "--povray-times", "0.01"])
    assert rc == 2 and "only with --povray" in capsys.readouterr().err
    rc = ballmill.main(["simulate", str(scene_file), "--out", str(out), "--no-progress", "--povray",
                        "--povray-size", "12xq"])
    assert rc == 2 and "--povray-size" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.skipif(shutil.which("povray") is None, reason="needs the povray program")
def test_one_frame_animation_renders_with_povray(scene_file, tmp_path):
    # POV-Ray does not animate a one-frame range (frame_number = 0): the driver must still pick the file
    out = tmp_path / "run"
    assert ballmill.main(["simulate", str(scene_file), "--out", str(out), "--no-progress", "--povray",
                          "--povray-size", "32x24"]) == 0
    proc = subprocess.run(["povray", "animation.ini", "-D", "+A0.5", "Verbose=off"], cwd=out / "povray",
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-500:]
    pngs = [f for f in os.listdir(out / "povray") if f.endswith(".png")]
    assert len(pngs) == 1
