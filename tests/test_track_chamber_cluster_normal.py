"""The cluster fit's normal equations (tracking.chamber_cluster._normal) against a direct sum."""

import numpy as np
import pytest

from tracking.chamber_cluster import _normal
from tracking.chamber_fit import build_template
from tracking.chamber_silhouette import _look3

R = 9.0
FLAT = np.array([0.0, 0.0, R, 0.3, 0.0, 0.0, 0.0, -0.8, 0.0, 0.0, 0.0, 0.0])


def _reference(p, k, xs, ys, vs, wt, hold, x0, y0, tab, half, inv_step, tc, drop):
    """Residuals, Jacobian and normal equations pixel by pixel from the table's look-ups."""
    n = len(xs)
    npar = 2 * k + 4
    jac = np.zeros((n, npar))
    res = np.zeros(n)
    g = p[2 * k + 1]
    for t in range(n):
        look = [(0.0, 0.0, 0.0) if j == drop else _look3(tab, half, inv_step, xs[t] - p[2 * j], ys[t] - p[2 * j + 1])
                for j in range(k)]
        u = np.array([v[0] / tc for v in look])
        s = 1.0 - hold[t] * np.prod(1.0 - u)
        ux, uy = xs[t] - x0, ys[t] - y0
        res[t] = vs[t] - (p[2 * k] + p[2 * k + 2] * ux + p[2 * k + 3] * uy + g * s)
        for j in range(k):
            rest = hold[t] * np.prod(np.delete(1.0 - u, j))
            jac[t, 2 * j] = -g * rest * look[j][1] / tc
            jac[t, 2 * j + 1] = -g * rest * look[j][2] / tc
        jac[t, 2 * k:] = [1.0, s, ux, uy]
    a = jac.T @ (wt[:, None] * jac)
    b = jac.T @ (wt * res)
    return float(np.sum(wt * res * res)), a, b, res


# 0.125: a table cell divides a pixel (one fraction per ball for all pixels); 0.13: it does not
@pytest.mark.parametrize("step", [0.125, 0.13])
@pytest.mark.parametrize("k", [1, 3, 6])
def test_normal_equations_match_direct_sum(step, k):
    tab, half, st = build_template(FLAT, shaded=False, step_px=step)
    tc = float(tab[int(round(half / st)), int(round(half / st)), 0])
    rng = np.random.default_rng(7 + k)
    yy, xx = np.mgrid[20:70, 25:80]
    xs = xx.ravel().astype(float)
    ys = yy.ravel().astype(float)
    vs = rng.normal(0.5, 0.2, xs.size)
    wt = rng.uniform(0.0, 1.0, xs.size)
    wt[rng.random(xs.size) < 0.2] = 0.0  # pixels a robust weight left out
    hold = rng.uniform(0.5, 1.0, xs.size)
    centres = np.array([40.37, 38.81]) + rng.uniform(-1.0, 1.0, (k, 2)) * 9.0 * np.arange(1, k + 1)[:, None] ** 0.5
    p = np.concatenate([centres.ravel(), [0.9, -0.7, 0.01, -0.02]])
    npar = 2 * k + 4
    a = np.full((npar, npar), 3.0)
    b = np.full(npar, 3.0)
    rb = np.empty(xs.size)
    jac = np.empty((npar + 1, xs.size))
    ss = _normal(p, k, xs, ys, vs, wt, hold, xs.size, 46.0, 41.0, tab, half, 1.0 / st, tc, a, b, rb, -1, True, jac)
    ss_ref, a_ref, b_ref, res_ref = _reference(p, k, xs, ys, vs, wt, hold, 46.0, 41.0, tab, half, 1.0 / st, tc, -1)
    assert np.abs(a_ref[:2, :2]).max() > 1.0  # the centres are in the pixels' reach
    np.testing.assert_allclose(rb, res_ref, rtol=0, atol=1e-9)
    assert ss == pytest.approx(ss_ref, rel=1e-9)
    np.testing.assert_allclose(a, a_ref, rtol=1e-9, atol=1e-9 * np.abs(a_ref).max())
    np.testing.assert_allclose(b, b_ref, rtol=1e-9, atol=1e-9 * np.abs(b_ref).max())
    # one ball left out: the sum of squares only, the normal equations untouched
    a2 = np.full((npar, npar), 7.0)
    ss2 = _normal(p, k, xs, ys, vs, wt, hold, xs.size, 46.0, 41.0, tab, half, 1.0 / st, tc, a2, b, rb, 0, False,
                  jac)
    assert ss2 == pytest.approx(_reference(p, k, xs, ys, vs, wt, hold, 46.0, 41.0, tab, half, 1.0 / st, tc, 0)[0],
                                rel=1e-9)
    assert (a2 == 7.0).all()


@pytest.mark.parametrize("step", [0.125, 0.13])
def test_hold_light_equals_every_ball_looked_up(step):
    # held balls near, at the table's edge and far: the product skips only factors of exactly 1
    from tracking.chamber_cluster import _hold_light, _hold_light_plain

    rng = np.random.default_rng(11)
    tab, half, st = build_template(FLAT, shaded=False, step_px=step)
    tc = float(tab[int(round(half / st)), int(round(half / st)), 0])
    xs = rng.integers(0, 80, 400).astype(float)
    ys = rng.integers(0, 80, 400).astype(float)
    fixed = np.vstack([rng.uniform(0, 80, (6, 2)), [[xs[0] + half + 1.0, ys[0]], [xs[1] - half, ys[1] + half],
                                                    [xs[2], ys[2] - half - 0.999]]])
    hold = np.empty(len(xs))
    _hold_light(xs, ys, len(xs), fixed, tab, half, 1.0 / st, tc, hold)
    ref = np.empty(len(xs))
    _hold_light_plain(xs, ys, len(xs), fixed, tab, half, 1.0 / st, tc, ref)
    assert np.array_equal(hold, ref)
    assert np.any(ref < 1.0) and np.any(ref == 1.0)
