"""The pair and cluster fits' Levenberg-Marquardt loops against a plain loop.

The compiled loops skip the normal equations of a trial whose step is short
enough to end the fit (they are not used whether the trial is taken or not),
and sum the Jacobian's rows of a trial only once it is taken.  The plain loop
here, written out step by step from the same compiled pieces, builds them on
every trial; the parameters, residuals and sum of squares must agree, the
short step must have ended the fit and a trial must have been refused (the
skipped paths were run).
"""

import numpy as np
import pytest

from tracking import chamber_cluster as clu
from tracking import chamber_silhouette as sil
from tracking.chamber_fit import build_template
from tracking.chamber_silhouette import _look3
from tracking.linsolve import damp, eliminate, take_trial

R = 9.0
REFUSED = []  # trials the plain loops refused
FLAT = np.array([0.0, 0.0, R, 0.3, 0.0, 0.0, 0.0, -0.8, 0.0, 0.0, 0.0, 0.0])


def _table():
    tab, half, st = build_template(FLAT, shaded=False, step_px=0.125)
    tc = float(tab[int(round(half / st)), int(round(half / st)), 0])
    return tab, half, 1.0 / st, tc


def _image(centres, tab, half, inv_step, tc, rng, bg=0.9, level=-0.7):
    """Pixels of a checkerboard window and the union of the discs at ``centres`` on them, with noise."""
    yy, xx = np.mgrid[10:70, 10:80]
    keep = ((xx + yy) & 1) == 0
    xs = xx[keep].astype(float)
    ys = yy[keep].astype(float)
    light = np.ones(xs.size)
    for cx, cy in centres:
        u = np.array([_look3(tab, half, inv_step, x - cx, y - cy)[0] / tc for x, y in zip(xs, ys)])
        light *= 1.0 - u
    vs = bg + level * (1.0 - light) + rng.normal(0.0, 0.01, xs.size)
    return xs, ys, vs


def _plain_lm(p, npar, n_xy, n, normal, solve, max_iter, max_step):
    """The compiled loops' Levenberg-Marquardt, the trial's normal equations built every time.

    ``normal(p, a, b, res, jac)`` fills the normal equations and residuals at ``p`` and returns the
    sum of squares; ``solve(a, b, lam, step)`` solves the damped system (False: singular); the step
    is limited on the first ``n_xy`` parameters (the centres).
    """
    a, b, at, bt = np.empty((npar, npar)), np.empty(npar), np.empty((npar, npar)), np.empty(npar)
    step = np.empty(npar)
    res, rt, jac = np.empty(n), np.empty(n), np.empty((npar + 1, n))
    lam = 1e-3
    ss = normal(p, a, b, res, jac)
    it = 0
    short = False
    while it < max_iter:
        if not solve(a, b, lam, step):
            lam *= 10.0
            if lam > 1e6:
                return ss, False, res, short
            continue
        sh = max(abs(step[:n_xy]))
        f = max_step / sh if sh > max_step else 1.0
        trial = p + f * step
        ss_t = normal(trial, at, bt, rt, jac)
        it += 1
        if ss_t <= ss:
            take_trial(p, trial, a, at, b, bt, res, rt, npar, n)
            ss = ss_t
            lam = max(lam * 0.3, 1e-7)
            if f * sh < 0.02:
                short = True
                break
        else:
            REFUSED.append(1)
            lam *= 10.0
            if lam > 1e6:
                break
    return ss, True, res, short


def _plain_pair(p, xs, ys, vs, wt, x0, y0, tab, half, inv_step, tc, pair, max_iter, max_step):
    """:func:`tracking.chamber_silhouette._lm` as :func:`_plain_lm`."""
    npar = sil._NP
    msys = np.empty((npar, npar + 1))

    def normal(q, a, b, res, jac):
        return sil._normal_pair(q, xs, ys, vs, wt, xs.size, x0, y0, tab, half, inv_step, tc, pair, a, b, res, jac,
                                True)

    def solve(a, b, lam, step):
        return sil._solve(a, b, lam, step, pair, msys)

    return _plain_lm(p, npar, 4, xs.size, normal, solve, max_iter, max_step)


@pytest.mark.parametrize("pair", [True, False])
def test_pair_lm_matches_plain_loop(pair):
    tab, half, inv_step, tc = _table()
    rng = np.random.default_rng(11)
    xs, ys, vs = _image([(40.3, 38.6), (51.2, 44.1)], tab, half, inv_step, tc, rng)
    wt = np.ones(xs.size)
    good = np.array([40.9, 38.1, 50.4, 44.8, 0.85, -0.6, 0.0, 0.0])
    # far off starts: trials are refused on the way
    poor = np.array([40.8, 38.1, 53.8, 44.5, 0.7, -0.6, 0.0, 0.0]) if pair else \
        np.array([45.5, 37.2, 200.0, 200.0, 1.4, -0.6, 0.0, 0.0])
    if not pair:
        good = good.copy()
        good[2:4] = (200.0, 200.0)  # B absent
    REFUSED.clear()
    x0, y0 = 45.0, 41.0
    for p0 in (good, poor):
        for max_iter in (3, 12):
            p_ref = p0.copy()
            ss_ref, ok_ref, res_ref, short = _plain_pair(p_ref, xs, ys, vs, wt, x0, y0, tab, half, inv_step, tc,
                                                         pair, max_iter, 0.3 * R)
            p = p0.copy()
            res = np.empty(xs.size)
            ss, ok = sil._lm(p, xs, ys, vs, wt, xs.size, x0, y0, tab, half, inv_step, tc, pair, max_iter, 0.3 * R,
                             res, sil._lm_work(xs.size))
            assert ok == ok_ref
            np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-9)
            np.testing.assert_allclose(res, res_ref, rtol=0, atol=1e-9)
            assert ss == pytest.approx(ss_ref, rel=1e-9)
            if p0 is good:
                if max_iter == 12:
                    assert short  # the fit ended on a short step
                    if pair:
                        np.testing.assert_allclose(p[:4], [40.3, 38.6, 51.2, 44.1], atol=0.05)  # found the balls
    assert REFUSED  # a trial was refused on the way


def _plain_cluster(p, k, xs, ys, vs, wt, hold, x0, y0, tab, half, inv_step, tc, max_iter, max_step):
    """:func:`tracking.chamber_cluster._lm` as :func:`_plain_lm`."""
    npar = 2 * k + 4
    m = np.empty((npar, npar + 1))

    def normal(q, a, b, res, jac):
        return clu._normal(q, k, xs, ys, vs, wt, hold, xs.size, x0, y0, tab, half, inv_step, tc, a, b, res, -1,
                           True, jac)

    def solve(a, b, lam, step):
        big = damp(a, b, lam, npar, m)
        return eliminate(m, npar, 1e-13 * big + 1e-300, step)

    return _plain_lm(p, npar, 2 * k, xs.size, normal, solve, max_iter, max_step)


def test_cluster_lm_matches_plain_loop():
    tab, half, inv_step, tc = _table()
    rng = np.random.default_rng(12)
    truth = [(35.2, 38.7), (46.1, 35.3), (44.4, 47.9)]
    xs, ys, vs = _image(truth, tab, half, inv_step, tc, rng)
    k = 3
    wt = np.ones(xs.size)
    hold = np.ones(xs.size)
    good = np.array([35.9, 38.0, 45.5, 36.0, 45.0, 47.2, 0.85, -0.6, 0.0, 0.0])
    poor = np.array([35.6, 46.1, 55.4, 33.0, 66.9, 47.7, 0.7, -0.5, 0.0, 0.0])  # far off: trials are refused
    x0, y0 = 42.0, 40.6
    REFUSED.clear()
    for p0 in (poor, good):
        for max_iter in (3, 12):
            p_ref = p0.copy()
            ss_ref, ok_ref, res_ref, short = _plain_cluster(p_ref, k, xs, ys, vs, wt, hold, x0, y0, tab, half,
                                                            inv_step, tc, max_iter, 0.3 * R)
            p = p0.copy()
            res = np.empty(xs.size)
            ss, ok = clu._lm(p, k, xs, ys, vs, wt, hold, xs.size, x0, y0, tab, half, inv_step, tc, max_iter,
                             0.3 * R, res)
            assert ok == ok_ref
            np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-9)
            np.testing.assert_allclose(res, res_ref, rtol=0, atol=1e-9)
            assert ss == pytest.approx(ss_ref, rel=1e-9)
            if p0 is good and max_iter == 12:
                assert short
    np.testing.assert_allclose(p[:2 * k], np.ravel(truth), atol=0.05)
    assert REFUSED
