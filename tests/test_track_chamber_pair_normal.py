"""The pair fit's normal equations (tracking.chamber_silhouette._normal_pair) against a direct sum."""

import numpy as np
import pytest

from tracking.chamber_fit import build_template
from tracking.chamber_silhouette import _look3, _normal_pair

R = 9.0
FLAT = np.array([0.0, 0.0, R, 0.3, 0.0, 0.0, 0.0, -0.8, 0.0, 0.0, 0.0, 0.0])


def _reference(p, xs, ys, vs, wt, x0, y0, tab, half, inv_step, tc, pair):
    """Residuals, Jacobian and normal equations pixel by pixel from the table's look-ups."""
    n = len(xs)
    jac = np.zeros((n, 8))
    res = np.zeros(n)
    g = p[5]
    for t in range(n):
        la = _look3(tab, half, inv_step, xs[t] - p[0], ys[t] - p[1])
        lb = _look3(tab, half, inv_step, xs[t] - p[2], ys[t] - p[3]) if pair else (0.0, 0.0, 0.0)
        ua, ub = la[0] / tc, lb[0] / tc
        s = 1.0 - (1.0 - ua) * (1.0 - ub)
        ux, uy = xs[t] - x0, ys[t] - y0
        res[t] = vs[t] - (p[4] + p[6] * ux + p[7] * uy + g * s)
        jac[t] = [-g * (1 - ub) * la[1] / tc, -g * (1 - ub) * la[2] / tc, -g * (1 - ua) * lb[1] / tc,
                  -g * (1 - ua) * lb[2] / tc, 1.0, s, ux, uy]
    a = jac.T @ (wt[:, None] * jac)
    b = jac.T @ (wt * res)
    return float(np.sum(wt * res * res)), a, b, res


# 0.125: a table cell divides a pixel (one fraction per ball for all pixels); 0.13: it does not
@pytest.mark.parametrize("step", [0.125, 0.13])
@pytest.mark.parametrize("pair", [True, False])
def test_normal_equations_match_direct_sum(step, pair):
    tab, half, st = build_template(FLAT, shaded=False, step_px=step)
    tc = float(tab[int(round(half / st)), int(round(half / st)), 0])
    rng = np.random.default_rng(5)
    yy, xx = np.mgrid[20:60, 25:70]
    xs = xx.ravel().astype(float)
    ys = yy.ravel().astype(float)
    vs = rng.normal(0.5, 0.2, xs.size)
    wt = rng.uniform(0.0, 1.0, xs.size)
    p = np.array([40.37, 38.81, 52.06, 43.55, 0.9, -0.7, 0.01, -0.02])
    a = np.empty((8, 8))
    b = np.empty(8)
    rb = np.empty(xs.size)
    jac = np.empty((9, xs.size))
    ss = _normal_pair(p, xs, ys, vs, wt, xs.size, 46.0, 41.0, tab, half, 1.0 / st, tc, pair, a, b, rb, jac)
    ss_ref, a_ref, b_ref, res_ref = _reference(p, xs, ys, vs, wt, 46.0, 41.0, tab, half, 1.0 / st, tc, pair)
    assert np.abs(a_ref[:4, :4]).max() > 1.0  # the centres are in the pixels' reach
    np.testing.assert_allclose(rb, res_ref, rtol=0, atol=1e-9)
    assert ss == pytest.approx(ss_ref, rel=1e-9)
    np.testing.assert_allclose(a, a_ref, rtol=1e-9, atol=1e-9 * np.abs(a_ref).max())
    np.testing.assert_allclose(b, b_ref, rtol=1e-9, atol=1e-9 * np.abs(b_ref).max())
    # the sums and residuals only
    a2 = np.full((8, 8), 7.0)
    ss2 = _normal_pair(p, xs, ys, vs, wt, xs.size, 46.0, 41.0, tab, half, 1.0 / st, tc, pair, a2, b, rb, jac,
                       False)
    assert ss2 == pytest.approx(ss_ref, rel=1e-9)
    assert (a2 == 7.0).all()
