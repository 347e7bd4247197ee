"""Acceptance on rendered drop-test videos tracked by the project's own tracker.

render (exact truth) -> tracking.track -> restitution -> compare with truth.json.
The default tests use small frames to stay fast; the slow matrix covers more
looks, laws, frame rates and many impacts for the error-bar coverage.
"""

import numpy as np
import pandas as pd
import pytest

render_drop = pytest.importorskip("data_samples.render").render_drop
track_video = pytest.importorskip("tracking.track").track

from restitution import fit_curve, restitution  # noqa: E402


def rendered(tmp_path_factory, name, **kw):
    out = tmp_path_factory.mktemp("restitution") / name
    kw.setdefault("supersample", 2)
    kw.setdefault("duration_s", 0.6)
    kw.setdefault("drop_height_m", 0.08)
    r = render_drop(out, progress=False, **kw)
    tracks = track_video(r.video_path, fps=kw["fps"], px_per_m=kw.get("px_per_m", 5000.0),
                         mode="drop", progress=False)
    imp = restitution(tracks, kw["fps"], kw.get("px_per_m", 5000.0))
    return imp, pd.DataFrame(r.truth["impacts"]), r.truth


def matched(imp, truth, fps):
    """Truth impact of each measured one; no two measured share one, each within a frame."""
    t = truth.t_impact_s.to_numpy()
    j = np.array([int(np.argmin(np.abs(t - x))) for x in imp.t_impact_s])
    assert len(set(j)) == len(j), "one true impact reported twice"
    m = truth.iloc[j].reset_index(drop=True)
    assert np.all(np.abs(imp.t_impact_s.to_numpy() - m.t_impact_s.to_numpy()) < 1.0 / fps), "invented impact"
    return m


def measurable(truth, t_end, fps, v_min=0.2):
    """True impacts above v_min whose rebound flight is inside the clip."""
    nxt = np.r_[truth.t_impact_s.to_numpy()[1:], np.inf]
    ok = (truth.v_in_mps > v_min) & (truth.v_out_mps > 0) & (nxt < t_end - 5.0 / fps)
    return truth[ok]


def check(imp, truth, info, *, mean_de, max_de, vrel=0.005):
    fps = info["fps"]
    m = matched(imp, truth, fps)
    need = measurable(truth, info["duration_s"], fps)
    found = np.isin(need.t_impact_s.to_numpy(), m.t_impact_s.to_numpy())
    assert found.all(), f"missed impacts at {need.t_impact_s[~found].tolist()}"
    fast = (m.v_in_mps > 0.2).to_numpy()
    de = np.abs(imp.e_n.to_numpy() - m.e_n.to_numpy())[fast]
    assert de.mean() <= mean_de and de.max() <= max_de, (de.mean(), de.max())
    rel = np.abs(imp.v_in_mps.to_numpy() / m.v_in_mps.to_numpy() - 1)[fast]
    assert rel.max() <= vrel, rel.max()
    return m


@pytest.fixture(scope="module")
def b1500(tmp_path_factory):
    return rendered(tmp_path_factory, "b1500", fps=1500.0, width_px=96, height_px=560,
                    law={"model": "viscoelastic", "beta_v": 0.3})


def test_backlit_straight_1500fps(b1500):
    imp, truth, info = b1500
    check(imp, truth, info, mean_de=0.005, max_de=0.02)
    cf = fit_curve(imp)
    assert cf.chosen == "viscoelastic"
    assert cf.curve.params["beta_v"] == pytest.approx(0.3, rel=0.02)


def test_round_trip_through_the_simulator(b1500, tmp_path):
    """render -> track -> fit -> simulate the same drop with the curve -> same bounces."""
    simulate = pytest.importorskip("simulator.driver").simulate
    from restitution import save_curve

    imp, truth, info = b1500
    save_curve(tmp_path / "e_n.json", fit_curve(imp).curve)
    scene = {
        "scene": {"type": "drop", "duration_s": info["duration_s"], "seed": 1},
        "balls": {"count": 1, "radius_m": info["radius_m"], "density_kg_m3": 7800.0},
        "drop": {"height_m": info["release"]["drop_height_m"]}, "plate": {"z_m": 0.0},
        "gravity": {"g_mps2": info["g_mps2"]},
        "contact": {"ball_plate": {"e_n": {"curve": str(tmp_path / "e_n.json")}, "e_t": 1.0}},
        "output": {"events": True},
    }
    run = simulate(scene, tmp_path / "run", progress=False)
    ev = pd.read_parquet(run.paths["events"])
    ev = ev[ev.type == "ball_plate"].reset_index(drop=True)
    want = truth[truth.t_impact_s < info["duration_s"]].reset_index(drop=True)
    n = min(len(ev), len(want))
    assert n >= 4 and abs(len(ev) - len(want)) <= 1
    fps = info["fps"]
    np.testing.assert_array_less(np.abs(ev.t_s[:n] - want.t_impact_s[:n]), 1.0 / fps)
    v_in = np.abs(ev.gn_mps[:n].to_numpy())
    np.testing.assert_allclose(v_in, want.v_in_mps[:n], rtol=0.01)
    np.testing.assert_allclose(ev.e_n[:n] * v_in, want.v_out_mps[:n], rtol=0.01)


def test_backlit_500fps_constant(tmp_path_factory):
    imp, truth, info = rendered(tmp_path_factory, "b500", fps=500.0, width_px=96, height_px=560,
                                law="constant", e_n=0.8, duration_s=0.8)
    check(imp, truth, info, mean_de=0.01, max_de=0.02)


def test_oblique_rolled_12bit_e_t(tmp_path_factory):
    imp, truth, info = rendered(tmp_path_factory, "obl", fps=2000.0, px_per_m=2000.0, width_px=320,
                                height_px=240, vx_mps=0.15, e_t=0.4, roll_deg=3.0, bit_depth=12,
                                video_format="tiff", law={"model": "power", "v_c_mps": 0.3, "p": 0.15})
    m = check(imp, truth, info, mean_de=0.005, max_de=0.02)
    assert imp.attrs["sources"][0]["roll_deg"] == pytest.approx(3.0, abs=0.1)
    np.testing.assert_allclose(imp.vt_in_mps, m.vt_in_mps, atol=0.005)
    has = imp.e_t.notna().to_numpy()
    assert has.sum() >= 2
    assert np.all(np.abs(imp.e_t[has] - 0.4) <= 0.02)


# --------------------------------------------------------------------------- slow matrix

LAWS = ({"model": "viscoelastic", "beta_v": 0.3}, {"model": "power", "v_c_mps": 0.3, "p": 0.15}, "constant")


@pytest.mark.slow
@pytest.mark.parametrize("look", ["backlit", "frontlit"])
@pytest.mark.parametrize("fps", [1500.0, 3000.0])
@pytest.mark.parametrize("law", [0, 1, 2])
def test_matrix_looks_laws_frame_rates(tmp_path_factory, look, fps, law):
    imp, truth, info = rendered(tmp_path_factory, f"{look}{fps:g}_{law}", fps=fps, width_px=96,
                                height_px=560, look=look, law=LAWS[law], e_n=0.8,
                                bit_depth=12, video_format="png", seed=law)
    check(imp, truth, info, mean_de=0.005, max_de=0.02)


@pytest.mark.slow
@pytest.mark.parametrize("look", ["backlit", "frontlit"])
def test_matrix_oblique_rolled(tmp_path_factory, look):
    imp, truth, info = rendered(tmp_path_factory, f"obl_{look}", fps=2000.0, px_per_m=2000.0,
                                width_px=320, height_px=240, vx_mps=0.15, e_t=0.2, roll_deg=-4.0,
                                look=look, law={"model": "viscoelastic", "beta_v": 0.2})
    m = check(imp, truth, info, mean_de=0.005, max_de=0.02)
    has = imp.e_t.notna().to_numpy()
    assert has.sum() >= 2
    assert np.all(np.abs(imp.e_t[has] - 0.2) <= 0.02)
    np.testing.assert_allclose(imp.vt_out_mps, m.vt_out_mps, atol=0.005)


@pytest.mark.slow
def test_error_bars_cover_the_truth_on_rendered_videos(tmp_path_factory):
    """Over many impacts, |e_n - truth| < e_n_err for about 68 %, < 2 e_n_err for about 95 %.

    Both looks, clean and noisy sensors, 1500 fps. The full table (more frame
    rates, 216 impacts) is benchmarks/restitution_coverage.py; with the
    default error model it gives 0.76 within 1 sigma and 0.96 within 2 sigma.
    Errors that ignored the tracker's correlated bias gave 0.41 and 0.62.
    """
    z = {}
    for look in ("backlit", "frontlit"):
        for noise in (0.008, 0.05):
            for seed in range(3):
                imp, truth, info = rendered(tmp_path_factory, f"cov_{look}{noise:g}_{seed}", fps=1500.0,
                                            width_px=96, height_px=560, law=LAWS[seed % 3], e_n=0.8,
                                            look=look, noise_sigma=noise, seed=seed, duration_s=0.7)
                m = matched(imp, truth, info["fps"])
                fast = (m.v_in_mps > 0.2).to_numpy()
                z.setdefault(look, []).extend(((imp.e_n - m.e_n.to_numpy()) / imp.e_n_err).to_numpy()[fast])
    allz = np.abs(np.concatenate([np.asarray(v) for v in z.values()]))
    assert allz.size >= 40
    assert 0.6 <= np.mean(allz < 1) <= 0.85, np.mean(allz < 1)
    assert 0.9 <= np.mean(allz < 2) <= 0.995, np.mean(allz < 2)
    for look, v in z.items():
        assert 0.5 <= np.mean(np.abs(v) < 1) <= 0.9, (look, np.mean(np.abs(v) < 1))
