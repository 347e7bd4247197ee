"""Ray-traced drop footage (POV-Ray): the camera mapping and the truth it writes are exact."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pandas as pd
import pytest

from data_samples.povray_drop import render_povray_drop

needs_povray = pytest.mark.skipif(shutil.which("povray") is None, reason="povray is not on PATH")


@needs_povray
@pytest.mark.parametrize("tilt_deg", [0.0, 4.0])
def test_flat_disc_lands_on_the_truth(tmp_path, tilt_deg):
    """A black disc on white: its intensity centroid and area give the truth centre and radius.

    The clip starts at release and ends after the first impact, so the disc
    crosses many sub-pixel offsets vertically; the tilt changes the vertical
    scale to S cos(tilt), which the truth must follow.
    """
    res = render_povray_drop(tmp_path / "r", look="flat", fps=150.0, duration_s=0.11, drop_height_m=0.05,
                             vx_mps=0.05, width_px=160, height_px=400, noise_sigma=0.0,
                             tilt_deg=tilt_deg, progress=False)
    truth = json.loads(res.truth_path.read_text())
    assert truth["renderer"] == "povray" and truth["kind"] == "drop"
    assert truth["px_per_m_vertical"] == pytest.approx(4000.0 * np.cos(np.radians(tilt_deg)), rel=1e-12)
    tr = pd.read_csv(res.truth_tracks_path)
    assert len(tr) == truth["frame_count"] == 17
    errs = []
    for k, row in tr.iterrows():
        img = cv2.imread(str(res.video_path / f"frame_{k:05d}.png"), cv2.IMREAD_GRAYSCALE)
        w = 1.0 - img.astype(float) / 255.0
        y, x = np.mgrid[: img.shape[0], : img.shape[1]]
        m = w.sum()
        errs.append(((w * x).sum() / m - row.x_px, (w * y).sum() / m - row.y_px,
                     np.sqrt(m / np.pi) - row.r_px))
    errs = np.abs(np.array(errs))
    # anti-aliasing (adaptive, depth 3) and 8-bit quantisation limit the match to about 0.01 px
    assert errs[:, :2].max() < 0.03, errs.max(0)
    assert errs[:, 2].max() < 0.03, errs.max(0)
    # the first impact is in the clip and in the truth, at the analytic time
    imp = truth["impacts"][0]
    assert imp["t_impact_s"] == pytest.approx(np.sqrt(2 * 0.05 / 9.81), rel=1e-12)


@pytest.mark.parametrize("opt, value, needle", [
    ("look", "sunset", "look"),
    ("tilt_deg", 30.0, "tilt_deg"),
    ("antialias", 0.0, "antialias"),
    ("radius_m", -1.0, "radius_m"),
    ("fill_side", "top", "fill_side"),
])
def test_bad_options_are_named(tmp_path, opt, value, needle):
    with pytest.raises(ValueError, match=needle):
        render_povray_drop(tmp_path / "r", **{opt: value})
    assert not (tmp_path / "r").exists()


def test_fill_side_and_plate_reflection_change_only_their_object():
    """``fill_side="left"`` mirrors the fill light and ``plate_reflected=False`` hides the plate
    from reflections, nothing else; the default scene is unchanged."""
    from data_samples.povray_drop import _scene_text

    xs, ys = np.array([0.0, 0.001]), np.array([0.05, 0.049])
    args = ("frontlit", 0.0025, xs, ys, 320, 640, 4000.0, 0.06, 0.0, 135.0)
    right, left = _scene_text(*args), _scene_text(*args, fill_side="left")
    assert "light_source { <0.5, 0.3, -0.9> color rgb 0.25 shadowless }" in right
    assert _scene_text(*args, fill_side="right") == right
    assert left == right.replace("<0.5, 0.3, -0.9>", "<-0.5, 0.3, -0.9>") != right
    plate = "reflection 0.35 }"
    assert right.count(plate) == 1
    assert _scene_text(*args, plate_reflected=False) == right.replace(plate, plate + " no_reflection")
