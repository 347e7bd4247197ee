"""Law fits, model choice, binned tables and the command line."""

import json

import numpy as np
import pandas as pd
import pytest

from restitution import bin_impacts, fit_curve, load_curve, save_curve
from restitution.models import ModelId, evaluate_array

LAWS = {
    "viscoelastic": (ModelId.VISCOELASTIC, {"beta_v": 0.3}),
    "thornton": (ModelId.THORNTON, {"v_y_mps": 0.2, "e_el": 1.0}),
    "constant": (ModelId.CONSTANT, {"value": 0.85}),
    "power": (ModelId.POWER, {"v_c_mps": 0.3, "p": 0.15}),
}


def impacts_from(label, rng, n=80, sigma=0.004, scatter=0.0):
    mid, params = LAWS[label]
    v = np.exp(rng.uniform(np.log(0.1), np.log(3.0), n))
    e = evaluate_array(mid, list(params.values()), v)
    e = e + rng.normal(0, np.hypot(sigma, scatter), n)
    return pd.DataFrame({"v_in_mps": v, "e_n": e, "e_n_err": np.full(n, sigma)})


@pytest.mark.parametrize("label", list(LAWS))
def test_fit_recovers_the_law_it_was_made_with(label, rng):
    d = impacts_from(label, rng)
    cf = fit_curve(d)
    assert cf.chosen == label
    f = next(x for x in cf.fits if x.label == label)
    for k, truth in LAWS[label][1].items():
        if f.param_err[k] > 0:  # fixed parameters (e_el of plain Thornton) have no error
            assert abs(f.params[k] - truth) < 4 * f.param_err[k], (k, f.params[k], f.param_err[k])
    # the curve evaluates the chosen law; its range is the measured one
    v = d.v_in_mps.to_numpy()
    np.testing.assert_allclose(cf.curve.evaluate(v), f.evaluate(v), rtol=1e-12)
    assert cf.curve.v_range_mps == pytest.approx((v.min(), v.max()))
    assert cf.curve.extrapolation == ("model" if label in ("viscoelastic", "thornton") else "clamp")
    s = cf.summary()
    assert s.loc[s.chosen, "delta_bic"].item() == 0 and (s.delta_bic >= 0).all()


def test_parameter_errors_are_honest(rng):
    # the spread of beta_v over repeated experiments matches the reported error
    vals, errs = [], []
    for _ in range(25):
        f = next(x for x in fit_curve(impacts_from("viscoelastic", rng, n=30), models=("viscoelastic",)).fits)
        vals.append(f.params["beta_v"])
        errs.append(f.param_err["beta_v"])
    assert np.std(vals) == pytest.approx(np.mean(errs), rel=0.35)


def test_intrinsic_scatter_is_found_and_widens_errors(rng):
    d = impacts_from("constant", rng, n=200, sigma=0.002, scatter=0.01)
    cf = fit_curve(d, models=("constant",))
    f = cf.fits[0]
    assert f.scatter == pytest.approx(0.01, rel=0.2)
    assert f.param_err["value"] == pytest.approx(np.hypot(0.002, 0.01) / np.sqrt(200), rel=0.2)


def test_aic_and_model_subset(rng):
    cf = fit_curve(impacts_from("power", rng), models=("constant", "power"), criterion="aic")
    assert cf.chosen == "power" and cf.criterion == "aic"
    assert [f.label for f in cf.fits] == ["constant", "power"]


def test_bins_match_naive_weighted_means(rng):
    d = impacts_from("viscoelastic", rng, n=60)
    d["e_n_err"] = rng.uniform(0.002, 0.01, len(d))
    edges = [0.1, 0.3, 1.0, 3.0]
    t = bin_impacts(d, edges=edges)
    for i, row in t.iterrows():
        m = (d.v_in_mps > edges[i]) & (d.v_in_mps <= edges[i + 1])
        w = 1 / d.e_n_err[m] ** 2
        assert row.n == m.sum()
        assert row.e_n == pytest.approx(np.sum(w * d.e_n[m]) / np.sum(w))
        assert row.v_mps == pytest.approx(np.sum(w * d.v_in_mps[m]) / np.sum(w))
        assert row.e_n_err >= 1 / np.sqrt(np.sum(w)) * (1 - 1e-12)
    default = bin_impacts(d, n_bins=4)
    assert len(default) == 4 and default.n.sum() == len(d)


def test_e_t_constant_may_be_negative(rng):
    d = pd.DataFrame({"v_in_mps": rng.uniform(0.3, 2, 20), "e_n": 0.8, "e_n_err": 0.01,
                      "e_t": -0.2 + rng.normal(0, 0.01, 20), "e_t_err": 0.01})
    cf = fit_curve(d, quantity="e_t")
    assert cf.curve.quantity == "e_t" and cf.chosen == "constant"
    assert cf.curve.evaluate(1.0) == pytest.approx(-0.2, abs=0.01)


def test_fit_errors(rng):
    d = impacts_from("constant", rng, n=10)
    with pytest.raises(ValueError, match="'hertz' is not a law"):
        fit_curve(d, models=("hertz",))
    with pytest.raises(ValueError, match="criterion = 'x'"):
        fit_curve(d, criterion="x")
    with pytest.raises(ValueError, match="1 usable e_n value"):
        fit_curve(d.iloc[:1])
    with pytest.raises(ValueError, match="column 'e_n_err' missing"):
        fit_curve(d.drop(columns="e_n_err"))


def test_curve_written_by_fit_loads_back(tmp_path, rng):
    cf = fit_curve(impacts_from("thornton", rng))
    save_curve(tmp_path / "c.json", cf.curve)
    back = load_curve(tmp_path / "c.json")
    assert back.model == "thornton" and back.source["fit"] == "thornton"
    assert back.table_v_mps.size == len(cf.table)
    json.loads((tmp_path / "c.json").read_text())  # plain JSON, no numpy types


def test_command_line_writes_everything(tmp_path, capsys):
    import ballmill
    from test_restitution_pipeline import bounces, track_table, visco

    segs, _ = bounces(visco(0.3))
    tracks = tmp_path / "drop_tracks.csv"
    track_table(segs, 1000.0, noise_px=0.05).to_csv(tracks, index=False)
    out = tmp_path / "imp.csv"
    args = ["restitution", str(tracks), "--fps", "1000", "--px-per-m", "5000", "--out", str(out),
            "--curve", str(tmp_path / "c.json"), "--plot", str(tmp_path / "p.png"),
            "--table", str(tmp_path / "bins.csv"), "--no-progress"]
    assert ballmill.main(args) == 0
    printed = capsys.readouterr().out
    assert "chosen law (BIC): viscoelastic" in printed
    imp = pd.read_csv(out)
    assert list(imp.columns[:8]) == ["particle", "t_impact_s", "v_in_mps", "v_out_mps", "e_n",
                                     "e_n_err", "vt_in_mps", "vt_out_mps"]
    assert load_curve(tmp_path / "c.json").params["beta_v"] == pytest.approx(0.3, rel=0.02)
    assert (tmp_path / "p.png").stat().st_size > 10000
    assert len(pd.read_csv(tmp_path / "bins.csv")) >= 2
    # outputs exist: refused, nothing changed, one line on stderr
    before = out.read_bytes()
    assert ballmill.main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--out" in err and "--force" in err
    assert out.read_bytes() == before
    # a folder of tracks files works too; a wrong frame rate is one line, exit 2
    assert ballmill.main(args[:1] + [str(tmp_path)] + args[2:] + ["--force"]) == 0
    capsys.readouterr()
    bad = ["restitution", str(tracks), "--fps", "1200", "--px-per-m", "5000", "--out", str(tmp_path / "x.csv")]
    assert ballmill.main(bad) == 2
    assert "--fps 1200 contradicts" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()
