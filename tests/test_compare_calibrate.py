"""Calibration: the optimiser on cheap synthetic distances, the interval rules, argument checks.

The end-to-end run on a tiny drum (a run with known e_t as the experiment) is marked slow.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from compare.calibrate import Param, check_params, noise_interval, parse_param, quadratic_sigma, search

DRUM = """
[scene]
type = "mill"
duration_s = 0.4
seed = 1
[balls]
count = 80
radius_m = 0.0025
density_kg_m3 = 7800.0
speed_mps = 1.0
[drum]
radius_m = 0.03
length_m = 0.02
[gravity]
g_mps2 = 9.81
[contact.ball_ball]
e_n = 0.8
e_t = 0.6
[contact.ball_wall]
e_n = 0.8
e_t = 0.6
[output]
frame_interval_s = 0.004
"""


def _synthetic(f, noise=0.0, seed=0, calls=None):
    """evaluate(points) for a distance f(x) plus Gaussian noise of the given se."""
    rng = np.random.default_rng(seed)

    def evaluate(points):
        if calls is not None:
            calls.append([list(p) for p in points])
        return [(f(np.asarray(p, float)) + noise * rng.standard_normal(), noise) for p in points]

    return evaluate


def test_search_1d_finds_minimum_between_grid_points():
    # 0.37 is not a grid point of linspace(0, 1, 7): the nearest one is 0.0367 away,
    # so a search that stops at the grid fails the 0.005 tolerance
    calls = []
    hist = search(_synthetic(lambda x: (x[0] - 0.37) ** 2 + 1.0, calls=calls), [Param(("a.b",), 0.0, 1.0)],
                  n_grid=7, maxiter=20, xatol=1e-4)
    best = min(hist, key=lambda h: h["mean"])
    assert abs(best["x"][0] - 0.37) < 0.005
    # the grid goes out as one batch (parallel on Dask), points are never evaluated twice
    assert calls[0] == [[g] for g in np.linspace(0, 1, 7)]
    xs = [tuple(h["x"]) for h in hist]
    assert len(xs) == len(set(xs))
    assert all(0.0 <= h["x"][0] <= 1.0 for h in hist)


def test_search_1d_agrees_with_brute_force_on_asymmetric_function():
    # naive reference: the argmin over a dense grid
    f = lambda x: abs(x[0] - 2.3) ** 1.5 + 0.2 * (x[0] - 2.3)  # noqa: E731 (asymmetric, non-quadratic)
    dense = np.linspace(1.0, 4.0, 30001)
    ref = dense[np.argmin([f(np.array([v])) for v in dense])]
    hist = search(_synthetic(f), [Param(("a.b",), 1.0, 4.0)], n_grid=9, maxiter=25, xatol=1e-4)
    best = min(hist, key=lambda h: h["mean"])
    assert abs(best["x"][0] - ref) < 2e-3


def test_search_1d_minimum_at_a_bound():
    hist = search(_synthetic(lambda x: x[0]), [Param(("a.b",), 0.2, 0.9)], n_grid=5, maxiter=20, xatol=1e-4)
    best = min(hist, key=lambda h: h["mean"])
    assert best["x"][0] == pytest.approx(0.2, abs=1e-3)


def test_search_nelder_mead_two_parameters_within_bounds():
    f = lambda x: (x[0] - 0.3) ** 2 + 3 * (x[1] - 0.7) ** 2  # noqa: E731
    params = [Param(("a.b",), 0.0, 1.0), Param(("c.d",), 0.0, 1.0)]
    hist = search(_synthetic(f), params, maxiter=60, xatol=1e-4)
    best = min(hist, key=lambda h: h["mean"])
    assert best["x"] == pytest.approx([0.3, 0.7], abs=0.01)
    assert all(0 <= h["x"][0] <= 1 and 0 <= h["x"][1] <= 1 for h in hist)
    assert {h["stage"] for h in hist} == {"nelder-mead"}


def test_noisy_search_interval_contains_truth():
    hits = 0
    for seed in range(10):
        hist = search(_synthetic(lambda x: 0.5 * (x[0] - 0.62) ** 2, noise=0.002, seed=seed),
                      [Param(("a.b",), 0.0, 1.0)], n_grid=7, maxiter=10)
        best, lo, hi = noise_interval(hist)
        assert lo <= best <= hi
        hits += lo <= 0.62 <= hi
    assert hits >= 9


def test_noise_interval_naive_rule():
    hist = [{"x": [x], "mean": m, "se": 0.1} for x, m in zip([0.0, 0.25, 0.5, 0.75, 1.0], [5, 2, 0.9, 1.05, 4])]
    # within 2*hypot(0.1, 0.1) = 0.283 of 0.9: x = 0.5 and 0.75 -> widened to the neighbours 0.25 and 1.0
    assert noise_interval(hist) == (0.5, 0.25, 1.0)
    hist[3]["mean"] = 1.3
    assert noise_interval(hist) == (0.5, 0.25, 0.75)
    hist[2]["mean"] = float("nan")  # failed evaluations are ignored
    assert noise_interval(hist)[0] == 0.75  # 1.3 is now the least mean


def test_quadratic_sigma_exact_parabola():
    hist = [{"x": [x], "mean": 2 * (x - 0.4) ** 2 + 1, "se": 0.02} for x in np.linspace(0, 1, 9)]
    q = quadratic_sigma(hist)
    assert q["x_min"] == pytest.approx(0.4)
    assert q["curvature"] == pytest.approx(4.0)
    assert q["sigma"] == pytest.approx(math.sqrt(0.02 / 2))
    flat = [{"x": [x], "mean": -x * x, "se": 0.1} for x in (0.0, 0.5, 1.0)]
    assert quadratic_sigma(flat) is None


@pytest.mark.parametrize(
    "spec, words",
    [
        ("contact.ball_ball.e_t", "KEY=LO:HI"),
        ("e_t=0.1:0.9", "'e_t'"),
        ("contact.ball_ball.e_t=0.9:0.1", "LO < HI"),
        ("contact.ball_ball.e_t=0.5:0.5", "LO < HI"),
        ("contact.ball_ball.e_t=a:0.5", "numbers"),
        ("contact.ball_ball.e_t=0.1:0.5:0.9", "LO:HI"),
    ],
)
def test_parse_param_errors(spec, words):
    with pytest.raises(ValueError, match="--param") as exc:
        parse_param(spec)
    assert words in str(exc.value)


def test_parse_param_several_keys():
    p = parse_param("contact.ball_ball.e_t,contact.ball_wall.e_t=0.2:1")
    assert p.keys == ("contact.ball_ball.e_t", "contact.ball_wall.e_t") and (p.lo, p.hi) == (0.2, 1.0)


def test_check_params_names_unknown_key_and_bad_bound(tmp_path):
    scene = tmp_path / "drum.toml"
    scene.write_text(DRUM)
    check_params(scene, [parse_param("contact.ball_ball.e_t=0.2:1.0")])
    # each parameter is checked on its own, so the refused one is named
    check_params(scene, [parse_param("contact.ball_ball.e_t=0:1"), parse_param("contact.ball_ball.e_n=0.6:0.95")])
    with pytest.raises(ValueError, match="contact.ball_ball.e_n=0.6:1.5"):
        check_params(scene, [parse_param("contact.ball_ball.e_t=0:1"), parse_param("contact.ball_ball.e_n=0.6:1.5")])
    with pytest.raises(ValueError, match="contact.ball_ball.e_x.*e_x"):
        check_params(scene, [parse_param("contact.ball_ball.e_x=0.2:1.0")])
    with pytest.raises(ValueError, match="refuses 1.5.*e_t"):
        check_params(scene, [parse_param("contact.ball_ball.e_t=0.2:1.5")])
    with pytest.raises(ValueError, match="twice"):
        check_params(scene, [parse_param("contact.ball_ball.e_t=0.2:1"), parse_param("contact.ball_ball.e_t=0:1")])


def test_calibrate_refuses_before_any_run(tmp_path):
    from compare.calibrate import calibrate

    scene = tmp_path / "drum.toml"
    scene.write_text(DRUM)
    tracks = tmp_path / "tracks.csv"
    tracks.write_text("frame,t_s,particle,x_px,y_px\n0,0,0,1,1\n")
    (tmp_path / "out").mkdir()
    with pytest.raises(FileExistsError, match="--out"):
        calibrate(scene, tracks, tmp_path / "out", params=["contact.ball_ball.e_t=0:1"], camera={})
    with pytest.raises(ValueError, match="--replicates"):
        calibrate(scene, tracks, tmp_path / "o2", params=["contact.ball_ball.e_t=0:1"], replicates=0)
    with pytest.raises(FileNotFoundError, match="SCENE"):
        calibrate(tmp_path / "none.toml", tracks, tmp_path / "o2", params=["contact.ball_ball.e_t=0:1"])
    assert not (tmp_path / "o2").exists()


def test_cli_registers_calibrate():
    from compare.calibrate_cli import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["calibrate", "s.toml", "t.csv", "--video", "v", "--param", "a.b=0:1",
                              "--param", "c.d=1:2", "--out", "o", "--replicates", "4"])
    assert args.param == ["a.b=0:1", "c.d=1:2"] and args.replicates == 4 and callable(args.func)
    assert args.observable == "wall" and args.tracker_clips == 0  # the observable that pins e_t; no clips
    args = parser.parse_args(["calibrate", "s.toml", "t.csv", "--camera", "c.json", "--param", "a.b=0:1",
                              "--out", "o", "--observable", "speeds", "--tracker-clips", "4", "--clip-s", "0.5"])
    assert args.observable == "speeds" and args.tracker_clips == 4 and args.clip_s == 0.5


@pytest.mark.slow
def test_calibrate_recovers_known_e_t_on_tiny_drum(tmp_path):
    """80 balls fall into a 3 cm drum for 0.4 s; the "experiment" is seed 100 with e_t = 0.6 on both
    contact types, observed through the camera model (not rendered). 4 replicate seeds per point,
    6-point grid then bounded refinement (12 points, 48 runs), 2 local workers: recovered
    e_t = 0.553, interval [0.2, 0.8] (quadratic vertex 0.569, sigma 0.029), about 10 s."""
    import json

    import pandas as pd

    from compare.calibrate import calibrate
    from compare.camera import ChamberCamera
    from compare.geometry import MillGeometry
    from compare.observe import observe_trajectories
    from simulator import simulate

    scene = tmp_path / "drum.toml"
    scene.write_text(DRUM)
    truth = 0.6
    simulate(scene, tmp_path / "exp", overrides={"contact.ball_ball.e_t": truth, "contact.ball_wall.e_t": truth,
                                                 "scene.seed": 100}, progress=False)
    cam = ChamberCamera(px_per_m=5000.0, cx_px=200.0, cy_px=200.0, wall_x_m=0.01, width_px=400, height_px=400)
    traj = pd.read_parquet(tmp_path / "exp" / "trajectories.parquet")
    seen = observe_trajectories(traj, cam, MillGeometry(drum_radius_m=0.03, drum_length_m=0.02), 0.0025,
                                depth_m=0.02)
    seen[["frame", "t_s", "particle", "x_px", "y_px", "r_px"]].to_csv(tmp_path / "tracks.csv", index=False)

    doc = calibrate(scene, tmp_path / "tracks.csv", tmp_path / "out",
                    params=["contact.ball_ball.e_t,contact.ball_wall.e_t=0.0:1.0"], camera=cam.to_dict(),
                    replicates=4, n_grid=6, maxiter=6, n_workers=2, progress=False, method="search")
    r = doc["parameters"]["contact.ball_ball.e_t,contact.ball_wall.e_t"]
    lo, hi = r["interval"]
    assert abs(r["best"] - truth) < 0.05
    assert lo <= truth <= hi
    on_disk = json.loads((tmp_path / "out" / "calibration.json").read_text())
    assert on_disk["parameters"] == json.loads(json.dumps(doc["parameters"]))
    assert (tmp_path / "out" / "distance.png").stat().st_size > 0
    assert len(list((tmp_path / "out" / "runs").iterdir())) == 4 * len(doc["evaluations"])


# ---------------------------------------------------------------- the response surface (no simulation)

def _naive_estimate(x, q, q_obs, lo, hi, degree, n=20001):
    """Reference: np.polyfit per probability, then the argmin over a dense grid."""
    fits = [np.polyfit(x, q[:, j], degree) for j in range(q.shape[1])]
    grid = np.linspace(lo, hi, n)
    pred = np.stack([np.polyval(f, grid) for f in fits], axis=1)
    return grid[np.argmin(np.mean(np.abs(pred - q_obs), axis=1))]


def _synthetic_runs(truth_fn, xs, reps, noise, seed):
    rng = np.random.default_rng(seed)
    x = np.repeat(xs, reps)
    q = np.stack([truth_fn(v) for v in x]) + noise * rng.standard_normal((x.size, truth_fn(0.0).size))
    return x, q


P5 = np.linspace(0.02, 0.5, 5)


def _q_of(v):
    """Quantiles that grow with the parameter, more at high p (like the mill's speeds with e_t)."""
    return 0.3 + 1.5 * P5 + (0.2 + 0.4 * P5) * v + 0.1 * v * v


def test_quantile_distance_full_range_is_w1():
    from compare.calibrate_surface import quantile_distance, speed_quantiles
    from compare.metrics import wasserstein_1d

    rng = np.random.default_rng(3)
    a, b = rng.gamma(2.0, 0.5, 200), rng.gamma(2.5, 0.4, 200)
    p = np.arange(200) / 199  # linear quantiles at k/(n-1) are the order statistics
    d = quantile_distance(speed_quantiles(a, p), speed_quantiles(b, p))
    assert d == pytest.approx(np.mean(np.abs(np.sort(a) - np.sort(b))), rel=1e-12)
    assert d == pytest.approx(wasserstein_1d(a, b), rel=1e-9)
    with pytest.raises(ValueError, match="at least 2"):
        speed_quantiles([np.nan, 1.0])


def test_fit_response_and_estimate_agree_with_polyfit_and_dense_grid():
    from compare.calibrate_surface import estimate, fit_response

    x, q = _synthetic_runs(_q_of, np.linspace(0.2, 1.0, 9), 3, 0.01, seed=1)
    resp = fit_response(x, q, 0.2, 1.0, degree=3)
    xs = np.array([0.25, 0.61, 0.93])
    ref = np.stack([np.polyval(np.polyfit(x, q[:, j], 3), xs) for j in range(q.shape[1])], axis=1)
    assert resp.predict(xs) == pytest.approx(ref, abs=1e-10)
    for truth in (0.33, 0.5, 0.8):
        q_obs = _q_of(truth)
        best, dist = estimate(resp, q_obs)
        assert best == pytest.approx(_naive_estimate(x, q, q_obs, 0.2, 1.0, 3), abs=2e-4)
        assert abs(best - truth) < 0.02  # noise 0.01 on slopes of 0.2..0.5 per unit, 27 runs
    # a noiseless surface gives the truth exactly, also at a bound
    x0, q0 = _synthetic_runs(_q_of, np.linspace(0.2, 1.0, 5), 1, 0.0, seed=0)
    exact = fit_response(x0, q0, 0.2, 1.0, degree=2)
    assert estimate(exact, _q_of(0.4711))[0] == pytest.approx(0.4711, abs=1e-5)
    assert estimate(exact, _q_of(0.2))[0] == pytest.approx(0.2, abs=1e-5)
    with pytest.raises(ValueError, match="distinct"):
        fit_response([0.2, 0.2, 0.5], np.zeros((3, 5)), 0.2, 1.0, degree=2)


def test_cross_validate_matches_naive_refits():
    from compare.calibrate_surface import cross_validate

    x, q = _synthetic_runs(_q_of, np.linspace(0.2, 1.0, 5), 2, 0.02, seed=4)
    cv = cross_validate(x, q, 0.2, 1.0, degree=2)
    for i in (0, 3, 9):
        keep = np.arange(x.size) != i
        assert cv[i] == pytest.approx(_naive_estimate(x[keep], q[keep], q[i], 0.2, 1.0, 2), abs=2e-4)


def test_cv_interval_rule_and_coverage():
    from compare.calibrate_surface import cross_validate, cv_interval, estimate, fit_response

    # naive rule: the two grid values on each side of best; sigma = RMS error of their runs
    x = np.array([0.2, 0.2, 0.4, 0.4, 0.6, 0.6, 0.8, 0.8, 1.0, 1.0])
    err = np.array([0.5, -0.5, 0.1, -0.1, 0.2, 0.0, -0.1, 0.1, 0.5, 0.5])
    iv = cv_interval(0.55, x, x + err, 0.2, 1.0)
    used = np.isin(x, [0.2, 0.4, 0.6, 0.8])
    sigma = math.sqrt(np.mean(err[used] ** 2))
    assert iv["x_used"] == [0.2, 0.4, 0.6, 0.8] and iv["sigma"] == pytest.approx(sigma)
    assert iv["interval"] == pytest.approx([max(0.2, 0.55 - 2 * sigma), min(1.0, 0.55 + 2 * sigma)])
    assert cv_interval(0.9, x, x + err, 0.2, 1.0)["x_used"] == [0.6, 0.8, 1.0]
    # coverage: the experiment is one more noisy run at the truth; the interval holds it nearly always
    hits, widths = 0, []
    for seed in range(20):
        xr, qr = _synthetic_runs(_q_of, np.linspace(0.2, 1.0, 9), 3, 0.03, seed=seed)
        q_exp = _q_of(0.6) + 0.03 * np.random.default_rng(100 + seed).standard_normal(P5.size)
        best, _ = estimate(fit_response(xr, qr, 0.2, 1.0, 3), q_exp)
        iv = cv_interval(best, xr, cross_validate(xr, qr, 0.2, 1.0, 3), 0.2, 1.0)
        hits += iv["interval"][0] <= 0.6 <= iv["interval"][1]
        widths.append(iv["interval"][1] - iv["interval"][0])
    assert hits >= 18
    assert 0.05 < np.median(widths) < 0.5  # an interval that reflects the noise, not the whole range


def _naive_scaled_estimate(x, q, q_obs, lo, hi, degree, n=20001):
    """Reference: np.polyfit per component, noise = RMS residual (n - degree - 1 dof), argmin of the
    mean squared scaled deviation over a dense grid."""
    fits = [np.polyfit(x, q[:, j], degree) for j in range(q.shape[1])]
    res = np.stack([q[:, j] - np.polyval(f, x) for j, f in enumerate(fits)], axis=1)
    scale = np.sqrt(np.sum(res ** 2, axis=0) / (x.size - degree - 1))
    grid = np.linspace(lo, hi, n)
    pred = np.stack([np.polyval(f, grid) for f in fits], axis=1)
    return grid[np.argmin(np.mean(((pred - q_obs) / scale) ** 2, axis=1))], scale


def test_scaled_estimate_weights_components_by_their_noise():
    from compare.calibrate_surface import cross_validate, estimate, fit_response, residual_scale, scaled_distance

    rng = np.random.default_rng(8)
    xs = np.repeat(np.linspace(0.2, 1.0, 7), 3)
    # a precise component (share-like, noise 0.002) and a vague one in other units (noise 0.2)
    q = np.stack([0.9 + 0.1 * xs + 0.002 * rng.standard_normal(xs.size),
                  3.0 - 1.0 * xs + 0.2 * rng.standard_normal(xs.size)], axis=1)
    resp = fit_response(xs, q, 0.2, 1.0, degree=2)
    scale = residual_scale(resp, xs, q)
    best_ref, scale_ref = _naive_scaled_estimate(xs, q, np.array([0.95, 2.5]), 0.2, 1.0, 2)
    assert scale == pytest.approx(scale_ref, rel=1e-9)
    assert 0.001 < scale[0] < 0.004 and 0.1 < scale[1] < 0.4
    best, d = estimate(resp, [0.95, 2.5], scale=scale)
    assert best == pytest.approx(best_ref, abs=1e-4)
    assert abs(best - 0.5) < 0.03  # the precise component decides; the vague one alone would say 0.5 too, loosely
    assert d == pytest.approx(float(scaled_distance(resp.predict(best), [0.95, 2.5], scale)))
    # unscaled (the quantile distance) is led by the component in the larger units
    assert abs(estimate(resp, [0.95, 2.9])[0] - 0.2) < 0.05
    assert abs(estimate(resp, [0.95, 2.9], scale=scale)[0] - 0.5) < 0.03
    cv = cross_validate(xs, q, 0.2, 1.0, 2, scaled=True)
    for i in (0, 10, 20):
        keep = np.arange(xs.size) != i
        assert cv[i] == pytest.approx(_naive_scaled_estimate(xs[keep], q[keep], q[i], 0.2, 1.0, 2)[0], abs=1e-4)
    with pytest.raises(ValueError, match="scale"):
        scaled_distance([1.0], [2.0], [0.0])
    with pytest.raises(ValueError, match="degree of freedom"):
        residual_scale(fit_response([0.2, 0.5, 1.0], np.zeros((3, 1)), 0.2, 1.0, 2), [0.2, 0.5, 1.0], np.zeros((3, 1)))


def _linear_wall_history(rng, noise):
    """A grid history of 9 e_t values in 0.2..1 x 4 seeds whose wall share is 0.85 + 0.12 e_t plus
    Gaussian noise of sd ``noise`` (each seed's standard error 0.002)."""
    history = []
    for g in np.linspace(0.2, 1.0, 9):
        seeds = [{"status": "ok", "wall": [0.85 + 0.12 * g + noise * rng.standard_normal()], "wall_se": 0.002}
                 for _ in range(4)]
        history.append({"x": [float(g)], "mean": 0.0, "se": 0.0, "stage": "grid", "seeds": seeds})
    return history


def test_surface_result_widens_sigma_by_the_experiments_sampling_noise():
    """A video with fewer impacts than the runs: sigma**2 = sigma_loo**2 + (se_obs**2 - se_run**2) / slope**2."""
    from compare.calibrate import Param, _surface_result

    rng = np.random.default_rng(5)
    history = _linear_wall_history(rng, 0.002)
    param = Param(keys=("contact.ball_ball.e_t",), lo=0.2, hi=1.0)
    obs = np.array([0.85 + 0.12 * 0.5])
    same = _surface_result(history, param, obs, 3, "wall", obs_se=0.002)
    more = _surface_result(history, param, obs, 3, "wall", obs_se=0.006)
    en = more["experiment_noise"]
    assert en["slope"] == pytest.approx(0.12, rel=0.05)
    assert same["experiment_noise"]["sigma_sampling_extra"] == pytest.approx(0.0, abs=1e-8)
    assert same["sigma"] == pytest.approx(en["sigma_loo"], rel=1e-6)
    assert en["sigma_sampling_extra"] == pytest.approx(math.sqrt(0.006**2 - 0.002**2) / en["slope"], rel=1e-9)
    assert more["sigma"] == pytest.approx(math.hypot(en["sigma_loo"], en["sigma_sampling_extra"]), rel=1e-12)
    assert more["interval"] == pytest.approx([more["best"] - 2 * more["sigma"], more["best"] + 2 * more["sigma"]])
    assert abs(more["best"] - 0.5) < 0.03


def test_surface_result_check_runs_correct_the_estimate_and_set_sigma():
    """Check runs at the first estimate: best - mean(e) and sigma**2 = max(sd(e), sigma_loo)**2 +
    sd(e)**2 / n + sigma_extra**2, e the check runs' estimates (each against the whole surface)
    minus their x. The check population sits 0.004 above the grid's surface (a surface put off by
    its seeds): uncorrected, the estimate misses by ~0.033; corrected it is back near the truth."""
    from compare import calibrate_surface as cs
    from compare.calibrate import Param, _surface_result

    rng = np.random.default_rng(8)
    history = _linear_wall_history(rng, 0.001)
    param = Param(keys=("contact.ball_ball.e_t",), lo=0.2, hi=1.0)
    truth = 0.45
    obs = np.array([0.85 + 0.12 * truth + 0.004])  # the experiment is of the check runs' population
    first = _surface_result(history, param, obs, 3, "wall", obs_se=0.003)
    assert first["best"] - truth == pytest.approx(0.004 / 0.12, abs=0.01) and first["check"] is None
    x0 = first["best"]
    runs = [{"status": "ok", "wall": [0.85 + 0.12 * x0 + 0.004 + 0.002 * rng.standard_normal()], "wall_se": 0.002}
            for _ in range(8)] + [{"status": "failed"}]
    got = _surface_result(history, param, obs, 3, "wall", obs_se=0.003,
                          check={"x": x0, "seeds": list(range(5, 14)), "runs": runs})
    # naive: refit the surface, estimate every check run, correct and combine
    x = np.array([h["x"][0] for h in history for _ in h["seeds"]])
    q = np.array([[r["wall"][0]] for h in history for r in h["seeds"]])
    resp = cs.fit_response(x, q, 0.2, 1.0, 3)
    scale = cs.residual_scale(resp, x, q)
    e = np.array([_naive_scaled_estimate(x, q, np.array(r["wall"]), 0.2, 1.0, 3)[0] for r in runs[:8]]) - x0
    c = got["check"]
    assert c["n_runs"] == 8 and c["best_surface"] == pytest.approx(x0)
    np.testing.assert_allclose(np.array(c["estimates"]) - x0, e, atol=1e-4)
    assert c["bias"] == pytest.approx(e.mean(), abs=1e-4) and c["sd"] == pytest.approx(e.std(ddof=1), rel=1e-2)
    assert got["best"] == pytest.approx(x0 - c["bias"], rel=1e-12)
    assert abs(got["best"] - truth) < 0.012 < abs(x0 - truth)
    s_loo = got["experiment_noise"]["sigma_loo"]
    s_extra = got["experiment_noise"]["sigma_sampling_extra"]
    assert c["sigma_run"] == pytest.approx(max(c["sd"], s_loo), rel=1e-12)
    assert got["sigma"] == pytest.approx(math.sqrt(max(c["sd"], s_loo) ** 2 + c["sd"] ** 2 / 8 + s_extra ** 2),
                                         rel=1e-12)
    assert got["interval"] == pytest.approx([got["best"] - 2 * got["sigma"], got["best"] + 2 * got["sigma"]])
    assert scale.shape == (1,)


def test_calibrate_refuses_bad_method_options_before_any_run(tmp_path):
    from compare.calibrate import calibrate

    scene = tmp_path / "drum.toml"
    scene.write_text(DRUM)
    tracks = tmp_path / "tracks.csv"
    tracks.write_text("frame,t_s,particle,x_px,y_px\n0,0,0,1,1\n1,0.002,0,1,1\n2,0.004,0,1,1\n")
    one = ["contact.ball_ball.e_t=0:1"]
    with pytest.raises(ValueError, match="--method surface"):
        calibrate(scene, tracks, tmp_path / "o", params=one + ["contact.ball_ball.e_n=0.5:0.9"], method="surface")
    with pytest.raises(ValueError, match="--method"):
        calibrate(scene, tracks, tmp_path / "o", params=one, method="bayes")
    with pytest.raises(ValueError, match="--grid 3"):
        calibrate(scene, tracks, tmp_path / "o", params=one, n_grid=3, degree=3)
    with pytest.raises(ValueError, match="p_range"):
        calibrate(scene, tracks, tmp_path / "o", params=one, p_range=(0.5, 0.2))
    with pytest.raises(ValueError, match="--observable 'occupancy'"):
        calibrate(scene, tracks, tmp_path / "o", params=one, observable="occupancy")
    # a video without drum-wall impacts cannot be compared by them
    still = tmp_path / "still.csv"
    still.write_text("frame,t_s,particle,x_px,y_px\n" + "".join(f"{i},{0.004 * i},0,{1 + i},1\n" for i in range(5)))
    with pytest.raises(ValueError, match="only 0 drum-wall impacts"):
        calibrate(scene, still, tmp_path / "o", params=one, observable="wall",
                  camera={"px_per_m": 1000.0, "centre_px": [0, 0]})
    # the scene records frames every 4 ms, the tracks were taken every 2 ms
    with pytest.raises(ValueError, match="frame_interval_s = 0.004 s.*every 0.002 s"):
        calibrate(scene, tracks, tmp_path / "o", params=one, camera={"px_per_m": 1000.0, "centre_px": [0, 0]})
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- what a tracker needs to see, and the region

def _raster_visible(px, r, x, step=0.02):
    """Naive reference: paint the disks far to near on a fine grid, count each disk's own pixels."""
    lo, hi = (px - r[:, None]).min(0) - 1, (px + r[:, None]).max(0) + 1
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], step), np.arange(lo[1], hi[1], step))
    owner = np.full(gx.shape, -1)
    for i in np.argsort(x):  # far first, nearer balls paint over
        owner[(gx - px[i, 0]) ** 2 + (gy - px[i, 1]) ** 2 <= r[i] ** 2] = i
    return np.array([(owner == i).sum() * step**2 / (np.pi * r[i] ** 2) for i in range(x.size)])


def test_lens_area_against_raster():
    from compare.calibrate_view import lens_area

    step = 0.005
    g = np.arange(-3, 3, step)
    gx, gy = np.meshgrid(g, g)
    for d, r1, r2 in [(0.5, 1.0, 1.0), (1.3, 1.0, 0.7), (0.2, 1.0, 0.5), (2.5, 1.0, 1.0), (1.0, 1.0, 1.0)]:
        both = ((gx**2 + gy**2) <= r1**2) & (((gx - d) ** 2 + gy**2) <= r2**2)
        assert lens_area(d, r1, r2) == pytest.approx(both.sum() * step**2, abs=0.01)


def test_visible_share_against_painter_raster():
    from compare.calibrate_view import visible_share

    # a far ball hidden in part by two nearer ones that do not overlap each other, a lone ball
    px = np.array([[0.0, 0.0], [1.4, 0.0], [-1.2, 0.9], [6.0, 6.0]])
    r = np.array([1.0, 1.0, 0.8, 1.0])
    x = np.array([-0.02, 0.01, 0.0, -0.05])
    assert visible_share(px, r, x) == pytest.approx(_raster_visible(px, r, x), abs=0.01)
    assert visible_share(px, r, x)[[1, 2, 3]] == pytest.approx([1.0, 1.0, 1.0])


def test_keep_well_visible_per_frame():
    import pandas as pd

    from compare.calibrate_view import keep_well_visible

    # frame 0: ball 1 sits in front of ball 0 at 0.5 radii (ball 0 about 69 % hidden); frame 1: apart
    seen = pd.DataFrame({"frame": [0, 0, 1, 1], "particle": [0, 1, 0, 1], "x_px": [0.0, 5.0, 0.0, 30.0],
                         "y_px": [0.0, 0.0, 0.0, 0.0], "r_px": [10.0] * 4, "x_m": [0.0, 0.01, 0.0, 0.01]})
    kept = keep_well_visible(seen, 0.9)
    assert list(zip(kept["frame"], kept["particle"])) == [(0, 1), (1, 0), (1, 1)]
    assert len(keep_well_visible(seen, 0.0)) == 4 and len(keep_well_visible(seen, 0.25)) == 4
    with pytest.raises(ValueError, match="min_visible"):
        keep_well_visible(seen, 1.5)


def test_neighbour_gaps_against_all_pairs():
    import pandas as pd

    from compare.calibrate_view import neighbour_gaps

    rng = np.random.default_rng(6)
    n = 150
    seen = pd.DataFrame({"frame": rng.integers(0, 6, n), "x_px": rng.uniform(0, 200, n),
                         "y_px": rng.uniform(0, 200, n), "r_px": rng.uniform(8, 12, n)})
    seen.loc[0, "frame"] = 99  # alone in its frame
    got = neighbour_gaps(seen)
    ref = np.full(n, np.inf)
    f, x, y, r = (seen[c].to_numpy() for c in ("frame", "x_px", "y_px", "r_px"))
    for i in range(n):
        for j in range(n):
            if i != j and f[i] == f[j]:
                ref[i] = min(ref[i], math.hypot(x[i] - x[j], y[i] - y[j]) / r[i])
    assert got[0] == np.inf
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    with pytest.raises(ValueError, match="r_px"):
        neighbour_gaps(seen.drop(columns="r_px"))


def test_wall_stats_leave_out_crowded_simulated_impacts():
    import pandas as pd

    from compare.calibrate import _wall_stats
    from compare.camera import ChamberCamera

    cam = ChamberCamera(px_per_m=4000.0, cx_px=300.0, cy_px=300.0)
    # two balls bounce off the wall at y = +-0.0625 (normal 1 -> 0.8 m/s, tangential 1 m/s -> 0.9 and
    # -> 0.7); the second has a neighbour 1 radius away at the kink
    rows = []
    for pid, kt, side in ((0, 0.9, 1.0), (1, 0.7, -1.0)):
        for f in range(8):
            t = f * 1e-3 + 0.0005
            y = side * (0.0625 - (1.0 * (0.004 - t) if t < 0.004 else 0.8 * (t - 0.004)))
            z = side * (t - 0.004) * (1.0 if t < 0.004 else kt)
            rows.append((f, t, pid, 300 + 4000 * y, 300 - 4000 * z, 10.0, 3.0 if pid == 0 else 1.0))
    tr = pd.DataFrame(rows, columns=["frame", "t_s", "particle", "x_px", "y_px", "r_px", "gap_r"])
    every = _wall_stats(tr, cam, 0.0, 0.0625, 0.0)
    assert every["n_impacts"] == 2 and every["tangential"] == pytest.approx(0.8, abs=1e-9)
    spaced = _wall_stats(tr, cam, 0.0, 0.0625, 0.0, min_gap_r=1.5)
    assert spaced["n_impacts"] == 1 and spaced["tangential"] == pytest.approx(0.9, abs=1e-9)


def test_speeds_region_and_window():
    import pandas as pd

    from compare.calibrate import _speeds
    from compare.camera import ChamberCamera

    cam = ChamberCamera(px_per_m=1000.0, cx_px=100.0, cy_px=100.0, wall_x_m=0.05)
    f = np.arange(10)
    # particle 0 near the axis at 1 m/s (1 px per 1 ms frame), particle 1 at 40 mm out at 2 m/s
    rows = [pd.DataFrame({"frame": f, "t_s": f * 1e-3, "particle": 0, "x_px": 100.0 + f, "y_px": 100.0}),
            pd.DataFrame({"frame": f, "t_s": f * 1e-3, "particle": 1, "x_px": 140.0, "y_px": 100.0 - 2.0 * f})]
    trk = pd.concat(rows, ignore_index=True)
    v_all = _speeds(trk, cam, 0.0, 0.0)
    assert sorted(np.round(v_all, 9)) == [1.0] * 8 + [2.0] * 8
    assert np.allclose(_speeds(trk, cam, 0.0, 0.0, roi_radius_m=0.03), 1.0)
    assert _speeds(trk, cam, 0.0, 0.0, roi_radius_m=0.03).size == 8
    assert _speeds(trk, cam, 0.0, 0.0025, 0.0055).size == 2 * 3  # frames 3, 4, 5 of each particle


@pytest.mark.slow
def test_calibrate_recovers_e_t_of_rendered_and_tracked_rotor_mill(tmp_path):
    """The issue's point, end to end (the e_t = 0.5 row of benchmarks/calibrate_recovery.py, same seeds):
    a 300-ball rotor mill at 600 rpm with e_t = 0.5 (seed 1000) for 5 s, rendered at 1000 fps,
    560 x 560 px, tracked in chamber mode, camera fitted on the video; calibrated over e_t in
    [0.2, 1.0] on a 9-point grid x 4 seeds plus 8 check runs at the first estimate (2 local
    workers) by the share of tangential velocity kept at drum-wall impacts after 0.2 s (simulated
    balls at least 90 % unhidden, crowded ones left out, kinks with a normal rebound ratio outside
    (0.4, 1.0) left out on both sides), with the tracker check: 6 of the check runs rendered over
    0.15-1.2 s and tracked like the video, their tracked share against the camera model's of the
    same run over 0.2-1.2 s.
    Measured (05:10 UTC, 3593 s at load 4-8 on the 2-core machine): e_t = 0.542, interval
    [0.493, 0.590], sigma 0.024 (run scatter 0.015 from the check runs, leave-one-out 0.010; the
    video's tracker term 0.018: the tracker's noise on 2637 tracked impacts, share se 0.0013, and
    the uncertainty of its bias, 0.0012). The clips' tracked minus camera-model shares were
    +0.0013, -0.0018, +0.0023, +0.0017, +0.0015, -0.0023 (about 530 impacts each): bias +0.0004,
    taken off the tracked share 0.9403; their scatter is below the sampling model's, which then
    sets the noise. The camera model of this experiment (no tracker) reads 0.9381, about e_t 0.52.
    The benchmark with 4 clips (load 2-6): e_t 0.35 -> 0.343 [0.249, 0.438], 0.65 -> 0.609
    [0.560, 0.659]; 0.8 not rerun.
    History: the speed quantiles of balls within 45 mm of the axis, on a 2 s video, gave 0.291,
    interval [0.2, 0.455] (leave-one-out sigma 0.08-0.12); the wall share without the crowding
    cut 0.556 [0.511, 0.602]; without the normal-ratio cut and the check runs 0.535 [0.492, 0.577].
    Without the tracker check it fails on fresh tracks: 0.534 [0.501, 0.566] with the tracker of
    1cb1bfe (share 0.9391, 2047 impacts); with this tracker the same runs give 0.546 [0.511, 0.580]
    (sigma 0.017, recomputed from this test's runs): its share is 0.0022 above the camera model's
    (e_t +0.024), and the interval had no term for the tracker."""
    import functools

    from compare.calibrate import calibrate
    from compare.calibrate_synthetic import E_T_PARAM, mill_scene_text, render_and_track_clip, synthetic_experiment

    scene = tmp_path / "mill.toml"
    scene.write_text(mill_scene_text(duration_s=5.0))
    truth = 0.5
    exp = synthetic_experiment(scene, tmp_path, truth, 1000)
    doc = calibrate(scene, exp["tracks"], tmp_path / "out", params=[f"{E_T_PARAM}=0.2:1.0"], video=exp["video"],
                    replicates=4, n_grid=9, t_min_s=0.2, min_visible=0.9, n_workers=2, observable="wall",
                    run_timeout_s=600.0, progress=False,
                    tracker_check=functools.partial(render_and_track_clip, fps=1000.0, width_px=560),
                    tracker_clips=6, tracker_clip_s=1.0)
    print(json.dumps({k: v for k, v in doc["parameters"][E_T_PARAM].items()
                      if k in ("best", "interval", "sigma", "experiment_noise")}, default=str))
    print(json.dumps({k: v for k, v in (doc["parameters"][E_T_PARAM]["tracker"] or {}).items() if k != "clips"}),
          doc["tracked_wall"])
    r = doc["parameters"][E_T_PARAM]
    lo, hi = r["interval"]
    assert abs(r["best"] - truth) < 0.05
    assert lo <= truth <= hi


def test_run_distance_keeps_what_the_camera_sees_beside_the_run(tmp_path):
    """The observation of a run does not depend on the video: the second call reads it back (same
    record, no trajectories needed) and a different observation setting gets its own file."""
    from compare.calibrate import run_distance
    from compare.camera import ChamberCamera

    scene = tmp_path / "drum.toml"
    scene.write_text(DRUM)
    cam = ChamberCamera(px_per_m=5000.0, cx_px=200.0, cy_px=200.0, wall_x_m=0.01, width_px=400,
                        height_px=400).to_dict()
    runs = tmp_path / "runs"
    runs.mkdir()
    p = np.linspace(0.02, 0.5, 5)
    tracked = np.array([0.1, 0.2, 0.4])
    first = run_distance(str(scene), {"scene.seed": 3}, str(runs), "k", tracked, cam, 0.05, math.inf, p)
    assert first["status"] == "ok" and first["n_simulated"] > 10
    files = sorted(f.name for f in (runs / "k").glob("observed_*.npz"))
    assert len(files) == 1
    (runs / "k" / "trajectories.parquet").rename(runs / "k" / "moved.parquet")  # must not be read again
    again = run_distance(str(scene), {"scene.seed": 3}, str(runs), "k", tracked, cam, 0.05, math.inf, p)
    assert again == dict(first, status="cached")
    other = run_distance(str(scene), {"scene.seed": 3}, str(runs), "k", tracked, cam, 0.1, math.inf, p)
    assert other["status"] == "failed" and "trajectories" in other["error"]  # a new key: observed afresh
    (runs / "k" / "moved.parquet").rename(runs / "k" / "trajectories.parquet")
    other = run_distance(str(scene), {"scene.seed": 3}, str(runs), "k", tracked, cam, 0.1, math.inf, p)
    assert other["status"] == "cached" and other["n_simulated"] < first["n_simulated"]
    assert len(list((runs / "k").glob("observed_*.npz"))) == 2
