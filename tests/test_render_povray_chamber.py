"""POV-Ray chamber clips: the truth (projected centres, radii, visible fractions) matches the image."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from data_samples.povray_drop import povray_available

pytestmark = pytest.mark.skipif(not povray_available(), reason="povray is not on PATH")

S = 4000.0  # px/m: a 2.5 mm ball is 10 px in radius
W = H = 240  # the frame shows +-30 mm around the drum axis (hub 15 mm, blades at 0/90/180/270 deg)


def _read(res):
    import cv2

    truth = json.loads(res.truth_path.read_text())
    frame = sorted(res.video_path.glob("*.png"))[0]
    img = cv2.imread(str(frame), cv2.IMREAD_GRAYSCALE).astype(float) / 255.0
    return truth, pd.read_csv(res.truth_tracks_path), img


def _tracks(xyz):
    xyz = np.asarray(xyz, float)
    n = len(xyz)
    return pd.DataFrame({"frame": 0, "t_s": 0.0, "particle": np.arange(n), "x_m": xyz[:, 0],
                         "y_m": xyz[:, 1], "z_m": xyz[:, 2]})


def test_flat_ball_is_drawn_at_its_projected_centre(tmp_path):
    from data_samples.povray_chamber import render_povray_chamber

    # off the pixel grid, clear of hub and blades
    xyz = [(0.013, 0.01613, -0.01871)]
    res = render_povray_chamber(tmp_path / "c", _tracks(xyz), look="flat", fps=1000.0, px_per_m=S,
                                width_px=W, height_px=H, noise_sigma=0.0, antialias=0.05)
    truth, tt, img = _read(res)
    assert truth["kind"] == "chamber" and truth["renderer"] == "povray"
    x, y, r = tt.loc[0, ["x_px", "y_px", "r_px"]]
    # the truth follows the documented mapping
    assert x == pytest.approx((W - 1) / 2 + S * 0.01613, abs=1e-9)
    assert y == pytest.approx((H - 1) / 2 + S * 0.01871, abs=1e-9)
    assert r == pytest.approx(10.0, abs=1e-9)
    assert tt.loc[0, "visible_fraction"] == pytest.approx(1.0)
    yy, xx = np.mgrid[0:H, 0:W]
    dark = (1.0 - img) * (np.hypot(xx - x, yy - y) < r + 2.5)  # black ball on the white far wall
    cx, cy = (dark * xx).sum() / dark.sum(), (dark * yy).sum() / dark.sum()
    assert abs(cx - x) < 0.03 and abs(cy - y) < 0.03
    assert np.sqrt(dark.sum() / np.pi) == pytest.approx(r, abs=0.05)


def test_visible_fractions_match_what_povray_draws(tmp_path):
    from data_samples.povray_chamber import render_povray_chamber

    xyz = [(0.02, 0.0200, -0.0200),   # in front
           (-0.02, 0.0220, -0.0215),  # behind it, partly hidden
           (-0.072, 0.0250, 0.0030),  # behind blade 0 (angle 0, |z| <= 2.5 mm, x -68.75..-43.75 mm)
           (0.0, -0.0230, 0.0200)]    # free
    grey = [0.0, 40 / 255, 180 / 255, 220 / 255]  # levels an 8-bit frame holds exactly
    res = render_povray_chamber(tmp_path / "c", _tracks(xyz), look="flat", fps=1000.0, px_per_m=S,
                                width_px=W, height_px=H, noise_sigma=0.0, antialias=1.0, flat_grey=grey)
    _, tt, img = _read(res)
    q = np.rint(img * 255)
    vis = tt["visible_fraction"].to_numpy()
    assert vis[0] == pytest.approx(1.0) and vis[3] == pytest.approx(1.0)
    assert 0.3 < vis[1] < 0.8 and 0.2 < vis[2] < 0.8  # the set-up does hide part of them
    r = tt["r_px"].to_numpy()
    for k, g in enumerate(grey):
        drawn = np.count_nonzero(q == round(g * 255)) / (np.pi * r[k] ** 2)
        assert drawn == pytest.approx(vis[k], abs=0.03), k
