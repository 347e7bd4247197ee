"""Chamber mode: a scene tracked from its 8-bit and its 12-bit frames takes one path, with matching centres.

The scene is the first frame of a simulated mill run (150 balls, simulator seed 7: the run behind
the POV-Ray benchmark clips; ``tests/data/mill_run_150_7_frame0.csv``), shown by the own renderer.
Its balls lie at every depth, so the model's table leaves about a third of them above the residual
limit; whether the first frame then tries the table learned from the clip's balls must not hinge
on the quantization (it did: at 12 bits the learned table and the highlight path were taken, with
centre errors of 0.7 px rms against 0.16 px at 8 bits).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("cv2")

SCENE = Path(__file__).parent / "data" / "mill_run_150_7_frame0.csv"


def _first_frame(out: Path, bits: int):
    """Render the scene at ``bits`` into ``out``; the tracker after its first frame and the true centres."""
    from data_samples.chamber import render_chamber
    from tracking.chamber import ChamberTracker
    from tracking.video import open_video

    render_chamber(out, pd.read_csv(SCENE), fps=5000.0, seed=7, progress=False, bit_depth=bits)
    with open_video(out / "frames") as rd:
        assert rd.info.bit_depth == bits
        tr = ChamberTracker(bit_depth=rd.info.bit_depth)
        for i, frame in rd:
            tr.step(frame, i)
    truth = pd.read_csv(out / "truth_tracks.csv")
    return tr, truth


def _centres(tr) -> np.ndarray:
    return np.array([[t.x[-1], t.y[-1]] for t in tr.linker.active])


def _nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance [px] from each point of ``a`` to the nearest of ``b``."""
    return np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1]).min(axis=1)


def test_8_and_12_bit_frames_take_one_path_and_agree(tmp_path):
    tr8, truth = _first_frame(tmp_path / "b8", 8)
    tr12, _ = _first_frame(tmp_path / "b12", 12)
    # the model's table is kept at both depths (the learned table not taken), and the highlight
    # path is taken at both or at neither
    assert tr8.learned is None and tr12.learned is None
    assert (tr8._hl_off is None) == (tr12._hl_off is None)
    c8, c12 = _centres(tr8), _centres(tr12)
    assert len(c8) >= 80 and abs(len(c8) - len(c12)) <= 0.1 * len(c8)
    # the same balls, the same centres to a few hundredths of a pixel (the quantization's share)
    d = _nearest(c8, c12)
    assert (d < 0.5).mean() >= 0.9
    assert np.median(d[d < 0.5]) < 0.05
    # and as close to the truth
    txy = truth[["x_px", "y_px"]].to_numpy()
    r = float(truth["r_px"].median())
    e8, e12 = _nearest(c8, txy), _nearest(c12, txy)
    rms8 = float(np.sqrt(np.mean(e8[e8 < 0.5 * r] ** 2)))
    rms12 = float(np.sqrt(np.mean(e12[e12 < 0.5 * r] ** 2)))
    assert rms12 <= 1.1 * rms8 + 0.02, (rms8, rms12)


def test_radius_from_far_off_circles_is_fitted_again(tmp_path):
    """Heavy noise (0.03 of full scale): the first frame's circles are 18.5 px round balls of 14.5 px.

    The free-radius fits of the typical ball started there end anywhere between the two (their
    median 15.0 px, and the model's table then fitted no ball); fitted again from that median,
    they find the balls' radius.
    """
    from data_samples.render import render_chamber
    from data_samples.synthetic import chamber_tracks
    from tracking.chamber import ChamberTracker
    from tracking.video import open_video

    out = tmp_path / "noisy"
    render_chamber(out, chamber_tracks(150, 1, 2000.0, seed=2), fps=2000.0, seed=2, progress=False, noise_sigma=0.03)
    with open_video(out / "frames") as rd:
        tr = ChamberTracker(bit_depth=rd.info.bit_depth)
        for i, frame in rd:
            tr.step(frame, i)
    truth = pd.read_csv(out / "truth_tracks.csv")
    r_true = float(truth["r_px"].median())
    assert abs(tr.r - r_true) < 0.15, (tr.r, r_true)
    assert tr.learned is None
    c = _centres(tr)
    vis = truth[truth["visible_fraction"] >= 0.6]
    e = _nearest(vis[["x_px", "y_px"]].to_numpy(), c)
    assert (e < 0.5 * r_true).mean() >= 0.7  # (0.79; 0.02 with the radius of the first fits)
