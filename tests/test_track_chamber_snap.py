"""Chamber mode: rough starts moved onto their ball by correlation, and a given radius kept."""

import pathlib
import tempfile

import numpy as np
import pytest

from tracking.chamber_fit import COL, OK, build_template, fit_balls
from tracking.chamber_snap import snap_starts, template_image
from tracking.refine import _NP, _eval

R = 12.0
PARAMS = np.array([0.0, 0.0, R, 0.5, 0.0, 0.0, 0.0, -0.35, -0.2, -0.25, 0.5, 0.5])


def _render(shape, centres, bg, rng, noise):
    h, w = shape
    img = np.full(shape, bg)
    jm = np.zeros((1, _NP))
    for cx, cy in centres:
        p = PARAMS.copy()
        p[0], p[1] = cx, cy
        for y in range(max(0, int(cy - R - 4)), min(h, int(cy + R + 5))):
            for x in range(max(0, int(cx - R - 4)), min(w, int(cx + R + 5))):
                if np.hypot(x - cx, y - cy) < R + 3:
                    img[y, x] = bg + _eval(p, float(x), float(y), 0.0, 0.0, True, jm, 0, False)
    return np.clip(img + rng.normal(0, noise, shape), 0, 1).astype(np.float32)


def test_snap_brings_far_starts_into_the_fits_reach(rng):
    # neighbouring balls (2 r + 4 apart); starts 5-8 px off (0.4-0.7 r), the fit's coarse stage
    # alone does not come back from most of them
    truth = np.array([(40.3, 40.7), (68.4, 40.2), (54.8, 66.1), (95.6, 72.9)])
    img = _render((110, 130), truth, 0.45, rng, 0.01)
    tpl = build_template(PARAMS)
    ang = rng.uniform(0, 2 * np.pi, len(truth))
    off = rng.uniform(5.0, 8.0, len(truth))
    starts = truth + np.column_stack([off * np.cos(ang), off * np.sin(ang)])
    moved, score = snap_starts(img, starts, template_image(tpl, R, 2.5), 0.7 * R)
    assert np.all(score > 0.8)
    assert np.max(np.hypot(*(moved - truth).T)) < 1.0  # well inside the fit's reach (2.5 px)
    out = fit_balls(img, moved, tpl, r_px=R, noise=0.01)
    assert np.all(out[:, COL["status"]] == OK)
    assert np.max(np.hypot(*(out[:, :2] - truth).T)) < 0.05


def test_snap_leaves_a_start_without_a_ball_and_respects_the_reach(rng):
    img = _render((80, 80), [(40.0, 40.0)], 0.45, rng, 0.01)
    timg = template_image(build_template(PARAMS), R, 2.5)
    far = np.array([[40.0 + 0.9 * 2 * R, 40.0]])  # a ball's width away: out of reach
    moved, _ = snap_starts(img, far, timg, 0.4 * R)
    assert np.hypot(*(moved[0] - far[0])) <= 0.4 * R + 1.0
    flat = np.full((80, 80), 0.45, np.float32) + rng.normal(0, 0.01, (80, 80)).astype(np.float32)
    moved, score = snap_starts(flat, np.array([[40.0, 40.0]]), timg, 5.0, min_score=0.5)
    assert score[0] < 0.5 and np.allclose(moved, [[40.0, 40.0]])
    with pytest.raises(ValueError, match="reach_px"):
        snap_starts(img, far, timg, -1.0)


def test_given_radius_is_kept():
    from tracking.chamber import ChamberTracker
    from tracking.video import open_video

    render = pytest.importorskip("data_samples.render")
    synthetic = pytest.importorskip("data_samples.synthetic")

    tracks = synthetic.chamber_tracks(40, 1, 2000.0, seed=2)
    with tempfile.TemporaryDirectory() as d:
        clip = render.render_chamber(pathlib.Path(d) / "c", tracks, fps=2000.0, width_px=320, height_px=320,
                                     seed=2, progress=False)
        with open_video(clip.video_path) as rd:
            frame = next(iter(rd))[1]
        given = ChamberTracker(bit_depth=rd.info.bit_depth, r_px=5.9)
        given.step(frame, 0)
        free = ChamberTracker(bit_depth=rd.info.bit_depth)
        free.step(frame, 0)
    # 5.9 px is within the fitted radii's reach of the true 5.65 px: the fit must not replace it
    assert given.r == 5.9
    assert abs(free.r - 5.65) < 0.15


def test_drum_found_through_the_dents_of_balls_at_its_rim(rng):
    import cv2

    from tracking.chamber import find_drum

    img = np.zeros((340, 340), np.uint8)
    cv2.circle(img, (16 * 170, 16 * 165), 16 * 150, 200, -1, cv2.LINE_AA, shift=4)
    # dark balls at the rim (a backlit view): half of the outline dented by up to a diameter
    for a in np.linspace(0, np.pi, 14):
        cx, cy = 170 + 143 * np.cos(a), 165 + 143 * np.sin(a)
        cv2.circle(img, (int(16 * cx), int(16 * cy)), 16 * 10, 20, -1, cv2.LINE_AA, shift=4)
    img = np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    drum = find_drum(img)
    assert drum is not None
    assert abs(drum[0] - 170) < 0.7 and abs(drum[1] - 165) < 0.7 and abs(drum[2] - 150) < 0.7
