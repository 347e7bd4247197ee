"""POV-Ray export: the files render as they are (runs only where ``povray`` is on PATH)."""

from __future__ import annotations

import os
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest

from simulator.povray import export_povray
from simulator.rotor_geometry import REFERENCE_ROTOR, rotor_from_dict

cv2 = pytest.importorskip("cv2")
pytestmark = pytest.mark.skipif(shutil.which("povray") is None, reason="povray is not on PATH")

R_DRUM, L_DRUM = 0.065, 0.15


def _render(pov, png, w, h, cwd=None):
    proc = subprocess.run(["povray", f"+I{os.path.basename(pov)}", f"+O{png}", f"+W{w}", f"+H{h}", "-D", "-A"],
                          cwd=cwd or os.path.dirname(pov), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Error" not in proc.stderr and "Warning:" not in proc.stderr, proc.stderr[-2000:]
    img = cv2.imread(str(png), cv2.IMREAD_COLOR)
    assert img is not None and img.shape == (h, w, 3)
    return img.astype(np.float64)  # BGR


def _frame(pos, vel, t=0.0):
    n = len(pos)
    pos, vel = np.asarray(pos, float), np.asarray(vel, float)
    return pd.DataFrame({"frame": 0, "t_s": t, "particle": np.arange(n),
                         "x_m": pos[:, 0], "y_m": pos[:, 1], "z_m": pos[:, 2],
                         "vx_mps": vel[:, 0], "vy_mps": vel[:, 1], "vz_mps": vel[:, 2]})


def test_end_view_shows_sim_y_right_and_z_up(tmp_path):
    # a slow (blue) ball at +y and a fast (red) one at +z, near the window: the end camera must show
    # blue right of the axis and red above it (image right = +y, up = +z, as compare.camera)
    df = _frame([[0.06, 0.04, 0.0], [0.06, 0.0, 0.04]], [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    paths = export_povray(df, tmp_path / "p", drum_radius_m=R_DRUM, drum_length_m=L_DRUM, radius_m=0.01,
                          legend=False, width_px=120, height_px=90, speed_range_mps=(0.0, 3.0))
    img = _render(paths[0], tmp_path / "end.png", 120, 90)
    b, g, r = img[..., 0], img[..., 1], img[..., 2]
    yy, xx = np.mgrid[0:90, 0:120]
    blue = (b > 120) & (b > r + 60) & (b > g + 60)
    red = (r > 120) & (r > b + 60) & (r > g + 60)
    assert blue.sum() > 20 and red.sum() > 20
    cx, cy = 59.5, 44.5
    assert xx[blue].mean() > cx + 15 and abs(yy[blue].mean() - cy) < 6
    assert yy[red].mean() < cy - 15 and abs(xx[red].mean() - cx) < 6


def test_full_frame_with_rotor_and_legend_renders(tmp_path):
    rng = np.random.default_rng(3)
    n = 300
    rho = np.sqrt(rng.uniform(0.055 ** 2, 0.0625 ** 2, n))
    ph = rng.uniform(0, 2 * np.pi, n)
    pos = np.c_[rng.uniform(-0.07, 0.07, n), rho * np.cos(ph), rho * np.sin(ph)]
    df = _frame(pos, rng.normal(size=(n, 3)), t=0.002)
    df2 = df.assign(frame=1, t_s=0.003)
    rotor = rotor_from_dict(REFERENCE_ROTOR)
    for cam in ("end", "oblique"):
        paths = export_povray(pd.concat([df, df2]), tmp_path / cam, drum_radius_m=R_DRUM, drum_length_m=L_DRUM,
                              radius_m=0.0025, rotor=rotor, camera=cam, width_px=96, height_px=72)
        img = _render(paths[0], tmp_path / f"{cam}.png", 96, 72)
        assert img.std() > 20  # not blank
        colours = np.unique((img // 32).reshape(-1, 3), axis=0)
        assert len(colours) > 10
        hue_rich = (img.max(axis=2) - img.min(axis=2) > 80).mean()
        assert hue_rich > 0.02  # the coloured balls are visible
    # the animation runs every frame, from its own folder
    proc = subprocess.run(["povray", "animation.ini", "+W48", "+H36", "-A"], cwd=tmp_path / "oblique",
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    renders = sorted(f for f in os.listdir(tmp_path / "oblique") if f.startswith("render_"))
    assert len(renders) == 2


def test_single_ball_renders_without_warnings(tmp_path):
    df = _frame([[0.0, 0.0, -0.06]], [[0.0, 0.0, 0.0]])
    paths = export_povray(df, tmp_path / "p", drum_radius_m=R_DRUM, drum_length_m=L_DRUM, radius_m=0.0025,
                          camera="oblique", width_px=32, height_px=24)
    assert _render(paths[0], tmp_path / "one.png", 32, 24).std() > 5


def test_blade_drawn_at_its_angle_at_the_frame_time(tmp_path):
    # one blade at 90 deg (+z) at t = 0 turning at 60 rpm: at t = 0.25 s it points along -y, which the
    # end camera shows left of the hub (image right = +y); compare with the same frame without rotor
    df = _frame([[0.0, 0.0, -0.06]], [[0.0, 0.0, 0.0]], t=0.25)
    rotor = rotor_from_dict(dict(REFERENCE_ROTOR, blades=1, angles_deg=[90.0], rpm=60.0))
    imgs = []
    for name, rot in (("none", None), ("blade", rotor)):
        paths = export_povray(df, tmp_path / name, drum_radius_m=R_DRUM, drum_length_m=L_DRUM, radius_m=0.0025,
                              rotor=rot, legend=False, width_px=120, height_px=90)
        imgs.append(_render(paths[0], tmp_path / f"{name}.png", 120, 90))
    changed = np.abs(imgs[1] - imgs[0]).sum(axis=2) > 60
    # the drum axis is at pixel (59.5, 44.5); the hub covers about 10 px around it
    left = changed[42:48, 35:48].mean()
    right = changed[42:48, 72:85].mean()
    up = changed[20:33, 56:64].mean()
    assert left > 0.2 and right < 0.05 and up < 0.05, (left, right, up)
