"""Sub-pixel disk fit: exact synthetic balls, a naive reference fit, gradients, exclusions."""

import numpy as np
import pytest
from scipy.optimize import least_squares

from tracking.refine import _NP, OK, _eval, fit_disks
from tracking.synth import ball_image


@pytest.mark.parametrize("model", ["flat", "shaded"])
def test_jacobian_matches_finite_differences(model):
    p = np.array([30.3, 30.6, 12.5, 0.6, 0.17, 0.001, -0.002, 0.1, -0.3, -0.4, 0.5, 0.4])
    jm = np.zeros((1, _NP))
    for x, y in [(25.0, 28.0), (40.0, 36.0), (30.0, 19.0), (20.5, 30.0), (42.0, 30.2)]:
        _eval(p, x, y, 30.0, 30.0, model == "shaded", jm, 0, True)
        jac = jm[0].copy()
        num = np.zeros(_NP)
        for i in range(_NP):
            h = 1e-6
            pp, pm = p.copy(), p.copy()
            pp[i] += h
            pm[i] -= h
            num[i] = (_eval(pp, x, y, 30.0, 30.0, model == "shaded", jm, 0, False)
                      - _eval(pm, x, y, 30.0, 30.0, model == "shaded", jm, 0, False)) / (2 * h)
        assert np.allclose(jac, num, atol=1e-7)


def test_backlit_disks_at_random_subpixel_offsets(rng):
    errs = []
    for _ in range(25):
        x, y = rng.uniform(30, 34, 2)
        r = rng.uniform(5, 20)
        img = ball_image((64, 64), [(x, y, r)], noise_sigma=0.02, rng=rng, gradient=(0.003, -0.002))
        start = [[x + rng.uniform(-1, 1), y + rng.uniform(-1, 1), r * rng.uniform(0.9, 1.1)]]
        out = fit_disks(img, start, scale=1 / 255)
        assert out[0, 9] == OK
        errs.append(np.hypot(out[0, 0] - x, out[0, 1] - y))
        assert abs(out[0, 2] - r) < 0.05
    assert np.sqrt(np.mean(np.square(errs))) < 0.03


def test_bright_ball_dark_background_and_sixteen_bit(rng):
    x, y, r = 40.37, 29.81, 9.3
    img = ball_image((64, 80), [(x, y, r)], background=0.1, ball_level=0.7, bits=12, noise_sigma=0.005,
                     rng=rng)
    assert img.dtype == np.uint16
    out = fit_disks(img, [[x - 0.8, y + 0.6, 10.0]], scale=1 / 4095)
    assert out[0, 9] == OK and np.hypot(out[0, 0] - x, out[0, 1] - y) < 0.02


def _naive_flat_fit(img, x0, y0, r0, inner_frac=0.5, outer=3.7):
    """Reference: scipy least squares on the same flat model and the same pixel band."""
    yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    d0 = np.hypot(xx - x0, yy - y0)
    sel = (d0 >= inner_frac * r0) & (d0 <= r0 + outer)
    X, Y, V = xx[sel].astype(float), yy[sel].astype(float), img[sel].astype(float) / 255

    def resid(p):
        cx, cy, r, s, bg, gx, gy, a = p
        e = 1 / (1 + np.exp(-1.702 * (r - np.hypot(X - cx, Y - cy)) / s))
        return bg + gx * (X - x0) + gy * (Y - y0) + a * e - V

    res = least_squares(resid, [x0, y0, r0, 0.7, V.max(), 0, 0, V.min() - V.max()], xtol=1e-12, ftol=1e-12)
    return res.x


def test_kernel_agrees_with_naive_least_squares(rng):
    for _ in range(5):
        x, y = rng.uniform(28, 36, 2)
        r = rng.uniform(7, 14)
        img = ball_image((64, 64), [(x, y, r)], noise_sigma=0.03, rng=rng)
        x0, y0 = x + 0.3, y - 0.2
        # one round, no robust weights, same band as the reference
        out = fit_disks(img, [[x0, y0, r]], scale=1 / 255, robust=False, max_iter=200)
        ref = _naive_flat_fit(img, out[0, 0], out[0, 1], out[0, 2])
        # the kernel's last band is centred on its previous round's estimate, the
        # reference's on the kernel's result: the pixel sets differ by a sliver,
        # which moves the optimum by a few thousandths of a pixel at most
        assert abs(out[0, 0] - ref[0]) < 5e-3 and abs(out[0, 1] - ref[1]) < 5e-3
        assert abs(out[0, 2] - ref[2]) < 5e-3


def test_shaded_model_on_a_lambertian_sphere(rng):
    """A ball lit from the upper left (ambient + clamped diffuse, limb-darkened) on a dark ground."""
    h = w = 64
    x, y, r = 31.4, 32.7, 13.0
    ss = 8
    off = (np.arange(ss) + 0.5) / ss - 0.5
    ys = (np.arange(h)[:, None] + off).ravel()
    xs = (np.arange(w)[:, None] + off).ravel()
    X, Y = np.meshgrid(xs, ys)
    u, v = (X - x) / r, (Y - y) / r
    inside = u * u + v * v < 1
    wz = np.sqrt(np.clip(1 - u * u - v * v, 0, 1))
    light = np.array([-0.5, -0.5, 0.7]) / np.linalg.norm([-0.5, -0.5, 0.7])
    ndl = np.clip(u * light[0] + v * light[1] + wz * light[2], 0, None)
    lum = (0.05 + 0.6 * ndl) * (0.5 + 0.5 * np.sqrt(wz))
    img = np.where(inside, lum, 0.2).reshape(h, ss, w, ss).mean(axis=(1, 3))
    img = np.clip(np.round((img + rng.normal(0, 0.005, img.shape)) * 255), 0, 255).astype(np.uint8)
    out = fit_disks(img, [[x + 0.7, y - 0.6, r * 1.05]], scale=1 / 255, model="shaded", inner_frac=0.6)
    assert out[0, 9] == OK
    assert np.hypot(out[0, 0] - x, out[0, 1] - y) < 0.08
    flat = fit_disks(img, [[x + 0.7, y - 0.6, r * 1.05]], scale=1 / 255, model="flat", inner_frac=0.6)
    assert out[0, 6] < flat[0, 6]  # the shaded model explains such a ball better


def test_touching_neighbours_are_excluded(rng):
    balls = [(30.2, 32.4, 10.0), (50.1, 32.9, 10.0), (40.3, 49.6, 10.0)]
    img = ball_image((80, 80), balls, noise_sigma=0.01, rng=rng)
    start = np.array([[b[0] + 0.5, b[1] - 0.5, b[2]] for b in balls])
    out = fit_disks(img, start, scale=1 / 255, exclude_neighbours=True)
    assert (out[:, 9] == OK).all()
    err = np.hypot(out[:, 0] - [b[0] for b in balls], out[:, 1] - [b[1] for b in balls])
    assert err.max() < 0.05


def test_plate_line_keeps_the_mirror_image_out(rng):
    # ball touching a mirror line at y = 40.5; its reflection is drawn below
    x, y, r = 32.3, 40.5 - 10.0 - 0.4, 10.0
    img = ball_image((64, 64), [(x, y, r), (x, 2 * 40.5 - y, r)], noise_sigma=0.01, rng=rng)
    with_line = fit_disks(img, [[x, y + 1.0, r]], scale=1 / 255, plate_line=(40.5, 0.0))
    assert with_line[0, 9] == OK and np.hypot(with_line[0, 0] - x, with_line[0, 1] - y) < 0.05


def test_failures_are_flagged_not_hidden():
    img = np.full((40, 40), 128, np.uint8)  # nothing there
    out = fit_disks(img, [[20.0, 20.0, 8.0]], scale=1 / 255)
    assert out[0, 9] != OK or abs(out[0, 5]) < 0.02
    out = fit_disks(img, [[1.0, 1.0, 0.5]], scale=1 / 255)  # too few pixels
    assert out[0, 9] != OK
    with pytest.raises(ValueError):
        fit_disks(img, np.zeros((2, 5)))


def test_thinned_band_keeps_the_rim_whole_and_every_other_pixel_elsewhere(rng):
    from tracking.refine import _ALL_SECTORS, _EMPTY_MASK, _NO_PLATE, _select

    img = ball_image((64, 64), [(31.3, 32.6, 12.0)], noise_sigma=0.02, rng=rng)
    cap = 64 * 64
    bufs = [np.empty(cap) for _ in range(3)]
    cx, cy, r, thin = 31.3, 32.6, 12.0, 2.0
    cands = np.array([[cx, cy, r, 0.7]])
    args = (img, 1 / 255, _EMPTY_MASK, False, cx, cy, r, 0.5, 3.7, cands, 0, False, _NO_PLATE, _ALL_SECTORS)
    n_all = _select(*args, *bufs, cap, 0.0)
    n = _select(*args, *bufs, cap, thin)
    xs, ys = bufs[0][:n], bufs[1][:n]
    d = np.hypot(xs - cx, ys - cy)
    far = np.abs(d - r) > thin
    assert np.all((xs[far] + ys[far]) % 2 == 0)  # away from the rim: one colour of the checkerboard
    yy, xx = np.mgrid[0:64, 0:64]
    dd = np.hypot(xx - cx, yy - cy)
    band = (dd >= 0.5 * r) & (dd <= r + 3.7)
    near = band & (np.abs(dd - r) <= thin)
    assert (~far).sum() == near.sum()  # the rim: every pixel
    assert far.sum() == (band & ~near & ((xx + yy) % 2 == 0)).sum()
    assert n < 0.85 * n_all


def test_thinned_fits_stay_on_the_centre(rng):
    errs = []
    for _ in range(25):
        x, y = rng.uniform(30, 34, 2)
        r = rng.uniform(8, 20)
        img = ball_image((64, 64), [(x, y, r)], noise_sigma=0.02, rng=rng, gradient=(0.003, -0.002))
        start = [[x + rng.uniform(-0.5, 0.5), y + rng.uniform(-0.5, 0.5), r]]
        full = fit_disks(img, start, scale=1 / 255)
        out = fit_disks(img, start, scale=1 / 255, thin_px=2.0)
        assert out[0, 9] == OK and out[0, 7] < 0.9 * full[0, 7]
        errs.append(np.hypot(out[0, 0] - x, out[0, 1] - y))
    assert np.sqrt(np.mean(np.square(errs))) < 0.03


def test_warm_start_with_zero_edge_width_is_floored_not_a_division_by_zero(rng):
    """An init vector whose edge width is 0 (e.g. written by hand) once raised ZeroDivisionError in the
    kernel; the width is held to the same floor a cold start gets, and the fit lands on the ball."""
    x, y, r = 31.3, 30.8, 10.0
    img = ball_image((64, 64), [(x, y, r)], noise_sigma=0.01, rng=rng)
    start = [[31.0, 31.0, 10.0]]
    _, params = fit_disks(img, start, scale=1 / 255, return_params=True)
    params[0, 3] = 0.0
    out = fit_disks(img, start, scale=1 / 255, init=params, settle=True)
    assert out[0, 9] == OK
    assert np.hypot(out[0, 0] - x, out[0, 1] - y) < 0.05
    assert out[0, 3] >= 0.2



@pytest.mark.parametrize("model", ["flat", "shaded"])
def test_a_small_second_step_is_taken_without_a_pass_to_check_it(model):
    """``take_px``: a warm fit whose second Gauss-Newton step is below it ends there, a pass
    sooner, on the same centre; without it (the default) the fit is exactly the strict one."""
    rng = np.random.default_rng(5)
    n_strict, n_take, moved = 0, 0, []
    for _ in range(12):
        x, y = rng.uniform(30, 34, 2)
        r = rng.uniform(9, 14)
        img = ball_image((64, 64), [(x, y, r)], background=0.1, ball_level=0.7, highlight=0.3, rim_dark=0.4,
                         noise_sigma=0.01, rng=rng, gradient=(0.002, 0.001))
        kw = dict(scale=1 / 255, model=model, inner_frac=0.6)
        _, par = fit_disks(img, [[x + 0.3, y - 0.2, r]], return_params=True, **kw)
        start = [[x + rng.uniform(-0.15, 0.15), y + rng.uniform(-0.15, 0.15), r]]
        warm = dict(kw, init=par, fix_radius=True, thin_px=2.0)
        strict = fit_disks(img, start, **warm)
        assert np.array_equal(strict, fit_disks(img, start, take_px=None, **warm))
        taken = fit_disks(img, start, take_px=0.01, **warm)
        assert taken[0, 9] == OK and taken[0, 8] <= strict[0, 8]
        moved.append(np.hypot(taken[0, 0] - strict[0, 0], taken[0, 1] - strict[0, 1]))
        n_strict += strict[0, 8]
        n_take += taken[0, 8]
    assert n_take <= 0.85 * n_strict
    # the centres agree to a fraction of the step left out (fit errors here: 0.02-0.06 px)
    assert max(moved) < 5e-3 and np.mean(moved) < 1.5e-3
