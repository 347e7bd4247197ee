"""The tracker check of the calibration: its noise model, its summary, and how it moves the estimate.

The noise model is checked against a Monte Carlo of random subsets; the summary and the surface
correction against naive re-implementations. The clip pipeline itself (render + track) runs in the
slow rotor-mill test of tests/test_compare_calibrate.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from compare.tracker_check import clip_window, subset_variance, summarise


def _pooled(a, b):
    """Pooled share sum(a) / sum(b) and its delta-method standard error (as kept_shares)."""
    r = a.sum() / b.sum()
    return r, math.sqrt(np.sum((a - r * b) ** 2)) / b.sum()


@pytest.mark.parametrize("noise", [0.0, 0.15])
def test_subset_variance_matches_a_monte_carlo_of_tracked_subsets(noise):
    """The model impacts: |vt_in| b and kept a = ratio * b; the 'tracker' sees a random 60 % of
    them, each ratio with extra measurement noise of sd ``noise`` (0: a pure subset)."""
    rng = np.random.default_rng(3)
    n_model, n_tracked = 1500, 900
    diffs, preds = [], []
    for _ in range(1500):
        b = rng.uniform(0.3, 2.0, n_model)
        a = b * np.clip(0.93 + 0.12 * rng.standard_normal(n_model), 0.6, 1.2)
        sel = rng.choice(n_model, n_tracked, replace=False)
        at = a[sel] + noise * b[sel] * rng.standard_normal(n_tracked)
        rm, sm = _pooled(a, b)
        rt, st = _pooled(at, b[sel])
        diffs.append(rt - rm)
        preds.append(subset_variance(st, sm, n_tracked, n_model))
    var_mc = float(np.var(diffs))
    assert np.mean(preds) == pytest.approx(var_mc, rel=0.1)
    if noise == 0.0:
        # the old rule se_t**2 - se_m**2 is the same for a pure subset...
        assert np.mean(diffs) == pytest.approx(0.0, abs=4 * math.sqrt(var_mc / len(diffs)))
    # ...but falls short when the tracked impacts scatter less per impact than the model's
    assert subset_variance(0.001, 0.0012, 900, 1500) == pytest.approx(0.0012**2 * (1500 / 900 - 1))
    assert subset_variance(0.004, 0.002, 900, 1500) == pytest.approx(0.004**2 - 0.002**2)
    with pytest.raises(ValueError, match="n_tracked"):
        subset_variance(0.001, 0.001, 0, 10)


def _clip(d, n, se_t=0.003, se_m=0.002, n_m=None):
    return {"status": "ok", "d": d, "n_tracked": n, "se_tracked": se_t, "se_model": se_m,
            "n_model": n_m if n_m is not None else int(1.3 * n)}


def test_summarise_weights_clips_by_their_impacts_and_floors_the_scatter():
    clips = [_clip(0.004, 400), _clip(-0.001, 600), _clip(0.002, 500), {"status": "failed", "error": "x"}]
    got = summarise(clips, n_obs=2500)
    d = np.array([0.004, -0.001, 0.002])
    n = np.array([400.0, 600.0, 500.0])
    b = float((n * d).sum() / n.sum())
    v_sc = float((n * (d - b) ** 2).sum() / 2)
    v_mod = float(np.mean([nj * max(0.003**2 - 0.002**2, 0.002**2 * (int(1.3 * nj) / nj - 1)) for nj in n]))
    assert got["bias"] == pytest.approx(b, rel=1e-12) and got["n_clips"] == 3
    assert got["v_scatter"] == pytest.approx(v_sc, rel=1e-12)
    assert got["v_model"] == pytest.approx(v_mod, rel=1e-12)
    assert got["v"] == pytest.approx(max(v_sc, v_mod), rel=1e-12)
    assert got["se_experiment"] == pytest.approx(math.sqrt(max(v_sc, v_mod) / 2500), rel=1e-12)
    assert got["se_bias"] == pytest.approx(math.sqrt(max(v_sc, v_mod) / 1500), rel=1e-12)
    # clips that agree too well: the sampling model is the floor
    calm = summarise([_clip(0.001, 500), _clip(0.001, 500)], n_obs=2000)
    assert calm["v_scatter"] == 0.0 and calm["v"] == pytest.approx(calm["v_model"]) and calm["v"] > 0
    with pytest.raises(ValueError, match="at least 2"):
        summarise([_clip(0.001, 500), {"status": "failed"}], n_obs=2000)
    with pytest.raises(ValueError, match="n_obs"):
        summarise([_clip(0.001, 500), _clip(0.002, 500)], n_obs=0)


def test_clip_window_leads_the_compared_window():
    assert clip_window(0.2, 1.0, 0.05, 0.001) == (150, 1200)
    assert clip_window(0.02, 0.5, 0.05, 0.001) == (0, 520)
    with pytest.raises(ValueError, match="clip_s"):
        clip_window(0.2, 0.0, 0.05, 0.001)


def test_surface_result_takes_the_trackers_bias_off_and_widens_sigma():
    """A tracker that reads the share 0.003 high: uncorrected the estimate is ~0.025 high; the
    correction brings it back, and sigma grows by the tracker's noise and the bias's uncertainty."""
    from compare import calibrate_surface as cs
    from compare.calibrate import Param, _surface_result

    rng = np.random.default_rng(11)
    history = []
    for g in np.linspace(0.2, 1.0, 9):
        seeds = [{"status": "ok", "wall": [0.85 + 0.12 * g + 0.001 * rng.standard_normal()], "wall_se": 0.0015}
                 for _ in range(4)]
        history.append({"x": [float(g)], "mean": 0.0, "se": 0.0, "stage": "grid", "seeds": seeds})
    param = Param(keys=("contact.ball_ball.e_t",), lo=0.2, hi=1.0)
    truth = 0.5
    obs = np.array([0.85 + 0.12 * truth + 0.003])
    plain = _surface_result(history, param, obs, 3, "wall", obs_se=0.0016)
    tracker = summarise([_clip(0.0035, 500), _clip(0.0025, 520), _clip(0.003, 480), _clip(0.0031, 510)], 2600)
    got = _surface_result(history, param, obs, 3, "wall", obs_se=0.0016, tracker=tracker)
    assert plain["best"] - truth == pytest.approx(0.003 / 0.12, abs=0.01)
    # naive: the estimate of the corrected share on the same surface
    x = np.array([h["x"][0] for h in history for _ in h["seeds"]])
    q = np.array([[r["wall"][0]] for h in history for r in h["seeds"]])
    resp = cs.fit_response(x, q, 0.2, 1.0, 3)
    want = cs.estimate(resp, obs - tracker["bias"], scale=cs.residual_scale(resp, x, q))[0]
    assert got["best"] == pytest.approx(want, abs=1e-6)
    assert abs(got["best"] - truth) < 0.01 < abs(plain["best"] - truth)
    en = got["experiment_noise"]
    var_sampling = max(0.0016**2 - 0.0015**2, 0.0)
    var = max(var_sampling, tracker["se_experiment"] ** 2) + tracker["se_bias"] ** 2
    assert en["sigma_sampling_extra"] == pytest.approx(math.sqrt(var) / abs(en["slope"]), rel=1e-9)
    assert en["sigma_sampling"] == pytest.approx(math.sqrt(var_sampling) / abs(en["slope"]), rel=1e-9)
    assert got["sigma"] == pytest.approx(math.hypot(en["sigma_loo"], en["sigma_sampling_extra"]), rel=1e-12)
    assert got["sigma"] > plain["sigma"]
    assert got["tracker"]["observed_tracked"] == pytest.approx(obs.tolist())
    assert got["observed"] == pytest.approx((obs - tracker["bias"]).tolist())
    with pytest.raises(ValueError, match="one-component"):
        _surface_result(history, param, obs, 3, "wall", tracker=tracker)


def test_calibrate_refuses_a_tracker_check_it_cannot_use(tmp_path):
    from compare.calibrate import calibrate

    scene = tmp_path / "s.toml"
    scene.write_text("[scene]\n")
    tracks = tmp_path / "t.csv"
    tracks.write_text("frame,t_s,particle,x_px,y_px\n")
    kw = dict(params=["contact.ball_ball.e_t=0.2:1.0"], camera={}, progress=False)
    with pytest.raises(ValueError, match="observable 'wall'"):
        calibrate(scene, tracks, tmp_path / "o", tracker_check=print, observable="speeds", **kw)
    with pytest.raises(ValueError, match="tracker_clips"):
        calibrate(scene, tracks, tmp_path / "o", tracker_check=print, observable="wall", tracker_clips=1, **kw)
    with pytest.raises(ValueError, match="callable"):
        calibrate(scene, tracks, tmp_path / "o", tracker_check="render", observable="wall", **kw)


def test_cli_clip_pipeline_renders_at_the_videos_size_and_rate(tmp_path):
    import argparse

    import cv2

    from compare.calibrate_cli import _clip_pipeline
    from compare.calibrate_synthetic import render_and_track_clip

    frames = tmp_path / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "frame_000000.png"), np.zeros((30, 40), np.uint8))
    tracks = tmp_path / "t.csv"
    tracks.write_text("frame,t_s,particle,x_px,y_px\n0,0,0,1,1\n1,0.002,0,1,1\n2,0.004,0,1,1\n")
    p = _clip_pipeline(argparse.Namespace(video=str(frames), tracks=str(tracks)))
    assert p.func is render_and_track_clip
    assert p.keywords == {"fps": pytest.approx(500.0), "width_px": 40, "height_px": 30}
    with pytest.raises(ValueError, match="--video"):
        _clip_pipeline(argparse.Namespace(video=None, tracks=str(tracks)))
    with pytest.raises(ValueError, match="f0"):
        render_and_track_clip(tmp_path, tmp_path / "c", 5, 5)
