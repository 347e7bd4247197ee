"""Error model of the flight fits: correlated centre errors give honest velocity errors.

Naive reference: the spread of the fitted velocity over many independent
realisations of the same flight, against the 1-sigma error each fit reports.
"""

import numpy as np
import pytest

from restitution.flights import correlation_inflation, fit_flight

G = 9.81


def ar1(rng, n, rho, sigma, size):
    """``size`` AR(1) series of length n with lag-1 correlation rho and marginal sd sigma (naive loop)."""
    e = np.empty((size, n))
    e[:, 0] = rng.normal(0, sigma, size)
    for k in range(1, n):
        e[:, k] = rho * e[:, k - 1] + rng.normal(0, sigma * np.sqrt(1 - rho * rho), size)
    return e


def spread_and_reported(rho, correlated, n=120, reps=400, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 2000.0
    truth_b = 0.8 - G * t.mean()
    err = ar1(rng, n, rho, 2e-6, reps)
    got, rep = [], []
    for k in range(reps):
        z = 0.01 + 0.8 * t - 0.5 * G * t**2 + err[k]
        f = fit_flight(t, z, np.zeros(n), G, reject=50.0, correlated=correlated)
        got.append(f.b - truth_b)
        rep.append(np.sqrt(f.cov_ab[1, 1]))
    return float(np.std(got)), float(np.sqrt(np.mean(np.square(rep))))


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.8])
def test_reported_velocity_error_matches_the_spread(rho):
    spread, reported = spread_and_reported(rho, correlated=True)
    # 400 realisations: the spread is known to ~4 %; the AR(1) estimate from one
    # flight's residuals is biased a little low at high rho (short flights)
    assert reported == pytest.approx(spread, rel=0.2)


def test_independent_error_model_fails_on_correlated_errors():
    """The check above would catch a model that ignores the correlation."""
    spread, reported = spread_and_reported(0.8, correlated=False)
    assert reported < 0.5 * spread


def test_correlation_inflation_limits():
    rng = np.random.default_rng(0)
    white = [correlation_inflation(rng.normal(size=200)) for _ in range(200)]
    assert np.mean(white) == pytest.approx(1.0, abs=0.1)
    # a residual of one sign throughout: capped at n / 2 (two effective points)
    assert correlation_inflation(np.ones(40) + 1e-3 * rng.normal(size=40)) == pytest.approx(20.0)
    # alternating residuals (negative correlation) never shrink the error
    assert correlation_inflation(np.tile([1.0, -1.0], 20)) == 1.0
    assert correlation_inflation(np.zeros(10)) == 1.0


def test_weak_long_range_correlation_is_seen_by_the_sandwich():
    """White noise plus a weak slow drift: the sandwich sees more of it than lag 1 alone.

    Naive reference: the variance of the fitted trend over many realisations.
    Residual-based estimates stay somewhat low for persistent errors (the fit
    absorbs part of the drift), so the bar is two thirds of the truth.
    """
    rng = np.random.default_rng(5)
    n, reps = 400, 300
    t = np.arange(n) / 1000.0
    A = np.column_stack([np.ones(n), t - t.mean()])
    err = rng.normal(0, 1.0, (reps, n)) + ar1(rng, n, 0.8, 0.5, reps)
    coef = np.linalg.lstsq(A, err.T, rcond=None)[0]          # (2, reps)
    resid = err - (A @ coef).T
    inv = np.linalg.inv(A.T @ A)
    white = np.mean([inv[1, 1] * (r @ r) / (n - 2) for r in resid])
    truth = np.var(coef[1])
    full = np.mean([correlation_inflation(r, A) for r in resid]) * white
    lag1 = np.mean([correlation_inflation(r) for r in resid]) * white
    assert truth / white > 2.0                               # the case needs a wide error
    assert 0.67 * truth < full < 1.2 * truth
    assert lag1 < 0.6 * truth


def test_a_height_dependent_centre_bias_is_covered_by_the_default_gradient():
    """A bias growing with height (as measured on frontlit renders) tilts the release flight.

    Naive reference: the exact trajectory; the bias is 7e-4 px per px of height
    plus white noise. With the default gradient term the first impact's e_n is
    within 2 sigma of the truth; without it the error is far outside its bar.
    """
    from data_samples.drop_physics import drop_path
    from data_samples.laws import make_law

    from restitution import restitution

    fps, S, t_end = 2000.0, 5000.0, 0.35
    path = drop_path(radius_m=0.0025, x0_m=0.0, drop_height_m=0.08, vx_mps=0.0, omega0_radps=0.0,
                     g_mps2=G, law=make_law("constant", e_n=0.8), e_t=None, t_end_s=t_end,
                     v_rest_mps=G / (2 * fps))
    frames = np.arange(int(t_end * fps) + 1)
    t = frames / fps
    X, Y = path.state(t)
    rng = np.random.default_rng(2)
    y_px = 700.0 - Y * S
    y_px = y_px - 7e-4 * (700.0 - y_px) + rng.normal(0, 0.005, t.size)
    df = {"frame": frames, "t_s": t, "particle": 0, "x_px": 300.0 + X * S + rng.normal(0, 0.005, t.size),
          "y_px": y_px, "r_px": 0.0025 * S}
    import pandas as pd

    truth = pd.DataFrame(path.impacts)
    pulls = {}
    for grad in (None, 0.0):
        kw = {} if grad is None else {"centre_bias_gradient": grad}
        imp = restitution(pd.DataFrame(df), fps, S, progress=False, **kw)
        first = imp.iloc[0]
        assert abs(first.t_impact_s - truth.t_impact_s[0]) < 1 / fps
        pulls[grad] = (first.e_n - truth.e_n[0]) / first.e_n_err
    assert abs(pulls[None]) < 2.0
    assert abs(pulls[0.0]) > 3.0


def test_one_ball_tracked_twice_is_reported_once():
    """A second track riding on the ball (a highlight) adds no impacts; a second ball does."""
    import pandas as pd

    from restitution import restitution
    from restitution.impacts import _Track, _drop_shadows

    fps, S = 1000.0, 5000.0
    t = np.arange(400) / fps
    h = 0.05 - 0.5 * G * (t % 0.2 - 0.1) ** 2 + 0.5 * G * 0.01  # bounces every 0.2 s
    ball = pd.DataFrame({"frame": np.arange(400), "particle": 0, "x_px": 100.0, "y_px": 700 - h * S})
    spot = ball.iloc[150:].assign(particle=1, x_px=103.0, y_px=lambda d: d.y_px - 3.0)
    other = ball.assign(particle=2, x_px=400.0)
    one = restitution(ball, fps, S, progress=False, centre_bias_gradient=0.0)
    twice = restitution(pd.concat([ball, spot]), fps, S, progress=False, centre_bias_gradient=0.0)
    assert len(one) >= 1 and len(twice) == len(one)
    assert twice.attrs["sources"][0]["tracks_dropped_as_duplicates"] == 1
    two = restitution(pd.concat([ball, other]), fps, S, progress=False, centre_bias_gradient=0.0)
    assert len(two) == 2 * len(one)
    # naive reference of the rule: overlap fraction and median distance
    a = _Track("s", 0, np.arange(10), np.arange(10) / fps, np.zeros((10, 2)), 0.001)
    near = _Track("s", 1, np.arange(2, 10), np.arange(2, 10) / fps, np.full((8, 2), 0.0005), np.nan)
    far = _Track("s", 2, np.arange(2, 10), np.arange(2, 10) / fps, np.full((8, 2), 0.002), np.nan)
    late = _Track("s", 3, np.arange(5, 15), np.arange(5, 15) / fps, np.zeros((10, 2)), np.nan)
    kept, n = _drop_shadows([a, near, far, late])
    assert n == 1 and [k.particle for k in kept] == [0, 2, 3]


def test_measured_gradient_reads_a_stretched_flight_and_ignores_a_true_one():
    """Naive reference: a release flight drawn with a known stretch (1 + kappa) of its heights."""
    from restitution.impacts import measured_gradient

    rng = np.random.default_rng(11)
    t = np.arange(250) / 2000.0
    z_true = 0.08 - 0.5 * G * t**2
    for kappa in (3e-4, 1e-3):
        z = z_true * (1 + kappa) + rng.normal(0, 2e-6, t.size)
        f = fit_flight(t, z, np.zeros(t.size), G)
        assert measured_gradient(f, G) == pytest.approx(kappa, rel=0.1)
    zero = [measured_gradient(fit_flight(t, z_true + rng.normal(0, 2e-6, t.size), np.zeros(t.size), G), G)
            for _ in range(200)]
    # only deviations beyond two of their own sigmas count: ~5 % of true flights
    assert 0.01 < np.mean(np.asarray(zero) > 0) < 0.12
