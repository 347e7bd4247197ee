"""A shaded ball's held radius checked against its bounces (tracking/contact.py).

Under an oblique light the rim sectors of a metal ball's dark side are left out
of the fit, and the radius the track holds (from its first, free fits) comes
out some hundredths of a pixel off; the centres move with it, away from or
towards the light.  At a bounce the centre is one radius from the plate, which
sets the radius and, with the centres' measured shift per pixel of radius, the
centres.
"""

import math

import numpy as np
import pytest

from test_track_rim import _metal_ball
from tracking.contact import contact_heights, radius_correction
from tracking.drop import DropTracker


def _bounce_track(r=10.0, plate=(80.0, 0.01), accel=(0.002, 0.05), e=0.8, n=90, shift=(0.0, 0.0)):
    """Exact centres of a ball dropped onto the plate line ``y = y0 + m x``, bouncing once.

    Motion in the frame of the plate: normal distance ``h`` (up from the line) and the
    coordinate along it; the contact is at ``h = r``.  ``shift`` is added to every centre.
    """
    m = plate[1]
    n_len = math.hypot(1.0, m)
    nu = np.array([-m, 1.0]) / n_len  # into the plate
    tau = np.array([1.0, m]) / n_len  # along it
    a = np.asarray(accel)
    a_h, a_t = -(a @ nu), a @ tau
    h0, s0, vs = 60.0, 30.0, 0.05
    t_imp = math.sqrt(2 * (h0 - r) / -a_h)
    v_imp = -a_h * t_imp
    frames = np.arange(n)
    h = np.where(frames <= t_imp, h0 + 0.5 * a_h * frames**2,
                 r + e * v_imp * (frames - t_imp) + 0.5 * a_h * (frames - t_imp) ** 2)
    s = s0 + vs * frames + 0.5 * a_t * frames**2
    x0 = np.array([0.0, plate[0]])  # a point on the line
    pts = x0[None, :] + s[:, None] * tau[None, :] - h[:, None] * nu[None, :]
    return frames, pts[:, 0] + shift[0], pts[:, 1] + shift[1], t_imp


def test_contact_height_of_exact_flights_is_the_radius():
    f, x, y, t_imp = _bounce_track()
    (h,) = contact_heights(f, x, y, (80.0, 0.01), (0.002, 0.05), 10.0)
    assert h == pytest.approx(10.0, abs=1e-6)
    # a centre shifted by 0.2 px normal to the plate (up) shows at the contact as 0.2 px more
    nu = np.array([-0.01, 1.0]) / math.hypot(1.0, 0.01)
    f, x, y, _ = _bounce_track(shift=tuple(-0.2 * nu))
    (h,) = contact_heights(f, x, y, (80.0, 0.01), (0.002, 0.05), 10.0)
    assert h == pytest.approx(10.2, abs=1e-6)


def test_no_contact_without_flight_on_both_sides():
    f, x, y, t_imp = _bounce_track(n=50)  # the clip ends a few frames after the bounce
    assert contact_heights(f, x, y, (80.0, 0.01), (0.002, 0.05), 10.0) == []
    f, x, y, t_imp = _bounce_track()
    keep = np.abs(f - t_imp) > 3  # frames missing around the bounce: not one flight each side
    assert contact_heights(f[keep], x[keep], y[keep], (80.0, 0.01), (0.002, 0.05), 10.0) == []


@pytest.mark.parametrize("sens", [(0.9, 0.35), (0.1, 1.0), (-0.8, 0.5), (0.0, 0.0)])
def test_radius_correction_undoes_a_held_radius_error(sens):
    """Centres fitted with a held radius R_h land at c + (R_h - R) s: the correction finds R."""
    r_true, r_held = 10.0, 10.07
    plate = (80.0, 0.01)
    d_true = r_true - r_held
    f, x, y, _ = _bounce_track(shift=(-d_true * sens[0], -d_true * sens[1]), plate=plate)
    heights = contact_heights(f, x, y, plate, (0.002, 0.05), r_held)
    d = radius_correction(heights, r_held, sens, plate)
    assert d == pytest.approx(d_true, abs=1e-5)


def test_a_plate_line_that_is_not_the_contact_line_is_not_used():
    # a camera tilted down: the plate's front edge 10 px below the contact line
    assert radius_correction([20.4], 10.0, (0.6, 0.7), (80.0, 0.0)) is None
    # a light from below (the centre moving towards the plate as the radius grows as fast)
    assert radius_correction([10.05], 10.0, (0.0, -0.8), (80.0, 0.0)) is None
    assert radius_correction([], 10.0, (0.6, 0.7), (80.0, 0.0)) is None


def _bouncing_metal_ball(light, n=90, r=11.0, g=0.05, e=0.8, plate_y=100.0, seed=1):
    """Frames of a front-lit metal ball (dark side as dark as the wall) dropped onto a plate."""
    rng = np.random.default_rng(seed)
    h, w = 112, 80
    y0, x0, vx = 30.3, 38.4, 0.03
    yc = plate_y - r
    t_imp = math.sqrt(2 * (yc - y0) / g)
    v_imp = g * t_imp
    yy = np.arange(h)[:, None] + np.zeros((1, w))
    face = np.clip(yy - plate_y + 0.5, 0.0, 1.0)  # the plate's face below its top edge
    frames, truth = [], []
    for i in range(n):
        cy = y0 + 0.5 * g * i * i if i <= t_imp else yc - e * v_imp * (i - t_imp) + 0.5 * g * (i - t_imp) ** 2
        cx = x0 + vx * i
        img = _metal_ball((h, w), cx, cy, r, light=light, rng=rng).astype(np.float64)
        img = img * (1 - face) + face * 0.30 * 255
        frames.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
        truth.append((cx, cy))
    return frames, np.array(truth)


@pytest.mark.parametrize("light", [(-0.1, -0.9, 0.45), (0.7, -0.4, 0.6)])
def test_tracker_holds_an_oblique_lit_ball_to_the_radius_its_bounce_shows(light):
    """Light from above / from the upper right: the held radius from the first fits is 0.07 / 0.04 px
    too large and the centres 0.08 px down / 0.04 px left; checked by the bounce: within 0.01 px."""
    r = 11.0
    frames, truth = _bouncing_metal_ball(light, r=r)
    tr = DropTracker(accel=(0.0, 0.05))
    for i, f in enumerate(frames):
        tr.step(f, i)
    (t0,) = [t for t in tr.active + tr.finished if len(t.frames) > 20]
    r_first = t0.radius
    fr = np.array(t0.frames)
    before = np.c_[np.array(t0.x) - truth[fr, 0], np.array(t0.y) - truth[fr, 1]]
    (t,) = tr.tracks()
    assert t.model == "shaded" and len(t.frames) == len(frames)
    after = np.c_[np.array(t.x) - truth[fr, 0], np.array(t.y) - truth[fr, 1]]
    assert abs(r_first - r) > 0.03  # the failure this guards against (measured 0.067 / 0.040)
    assert np.hypot(*before.mean(axis=0)) > 0.03  # (measured 0.083 / 0.039)
    assert abs(t.radius - r) < 0.015  # measured 0.006 / 0.006
    assert np.hypot(*after.mean(axis=0)) < 0.015  # measured 0.002 / 0.011
    assert np.sqrt(np.mean(np.sum(after**2, axis=1))) < 0.03  # measured 0.018 / 0.021
    assert all(rr == t.radius for rr in t.r[5:])  # the output's radius is the corrected one
