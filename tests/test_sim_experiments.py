"""The paper's experiments: measures against naive references and synthetic signals, verdict logic, and the
``ballmill experiments`` command on a tiny configuration."""

import json
import math
import os

import numpy as np
import pandas as pd
import pytest

import ballmill
from simulator import experiments_measures as em
from simulator.experiments import EXPERIMENTS, parse_only, run_experiments
from simulator.experiments_report import CROWDING_RATIO, PERIODIC_PEAK, analyse_run, verdicts


@pytest.fixture()
def cli(monkeypatch):
    """``ballmill.main`` with the experiments subcommand registered (the lead adds it to CLI_MODULES)."""
    if "simulator.experiments_cli" not in ballmill.CLI_MODULES:
        monkeypatch.setattr(ballmill, "CLI_MODULES", ballmill.CLI_MODULES + ("simulator.experiments_cli",))
    return ballmill.main


def naive_acf(x):
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = len(x)
    den = sum(v * v for v in x)
    return np.array([sum(x[i] * x[i + k] for i in range(n - k)) / den for k in range(n)])


def test_acf_matches_the_naive_sum():
    x = np.random.default_rng(1).normal(size=57)
    np.testing.assert_allclose(em._acf(x), naive_acf(x), atol=1e-12)


@pytest.mark.parametrize("period", [0.05, 0.1, 0.17])
def test_saw_tooth_reads_periodic_at_its_period(period):
    rng = np.random.default_rng(2)
    t = np.arange(1, 201) * 0.005  # 1 s at the experiments' 5 ms ticks
    saw = 1.0 + 0.5 * ((t / period) % 1.0) + 0.002 * t  # rising teeth on a slow drift
    peak, lag = em.periodicity(t, saw + rng.normal(scale=0.02, size=t.size))
    assert peak > 0.8
    assert abs(lag - period) <= 0.005 + 1e-12


def test_noise_and_a_settling_curve_do_not_read_periodic():
    rng = np.random.default_rng(3)
    t = np.arange(1, 201) * 0.005
    noise_peak, _ = em.periodicity(t, 1.5 + rng.normal(scale=0.05, size=t.size))
    assert noise_peak < 0.35
    settle_peak, _ = em.periodicity(t, 1.35 - 0.3 * np.exp(-t / 0.1) + rng.normal(scale=0.01, size=t.size))
    assert settle_peak < PERIODIC_PEAK


def test_autocorrelation_at_the_period_and_half_of_it():
    t = np.arange(1, 401) * 0.005
    x = np.sin(2 * np.pi * t / 0.1)
    assert em.autocorrelation_at(t, x, 0.1) == pytest.approx(1.0, abs=0.02)
    assert em.autocorrelation_at(t, x, 0.05) == pytest.approx(-1.0, abs=0.02)
    assert math.isnan(em.autocorrelation_at(t, x, 1.5))


def test_histogram_quantiles_match_numpy_on_the_samples():
    rng = np.random.default_rng(4)
    v = rng.gamma(4.0, 0.5, size=20000)
    edges = np.linspace(0, 12, 1201)
    c, _ = np.histogram(v, bins=edges)
    q = em.histogram_quantiles(edges[:-1], edges[1:], c)
    np.testing.assert_allclose(q, np.quantile(v, [0.25, 0.5, 0.75]), atol=0.01)
    q1, q2, q3 = np.quantile(v, [0.25, 0.5, 0.75])
    assert em.relative_width(edges[:-1], edges[1:], c) == pytest.approx((q3 - q1) / q2, abs=0.01)
    assert np.isnan(em.histogram_quantiles(edges[:-1], edges[1:], 0 * c)).all()


def test_uniform_annulus_gives_the_uniform_wall_fraction_and_a_flat_profile():
    rng = np.random.default_rng(5)
    rd, r, hub = 0.065, 0.0025, 0.015
    r_in, r_out = hub + r, rd - r
    rad = np.sqrt(rng.uniform(r_in**2, r_out**2, size=200_000))  # uniform in area
    f0 = em.uniform_wall_fraction(rd, r, hub)
    assert f0 == pytest.approx((r_out**2 - (rd - 3 * r) ** 2) / (r_out**2 - r_in**2))
    sigma = math.sqrt(f0 * (1 - f0) / rad.size)
    assert abs(em.wall_fraction(rad, rd, r) - f0) < 4 * sigma
    _, prof = em.radial_profile(rad, r_in, r_out, bins=20)
    np.testing.assert_allclose(prof, 1.0, atol=0.05)
    # all balls in a layer at the wall: every one counts, the outermost bins carry the density
    wall = np.full(1000, rd - r - 1e-4)
    assert em.wall_fraction(wall, rd, r) == 1.0
    assert em.radial_profile(wall, r_in, r_out, bins=20)[1][-1] > 5


def test_resample_median_keeps_the_multiples_of_0_03_s():
    t = np.arange(1, 61) * 0.005
    m = np.arange(60, dtype=float)
    tc, mc, mf = em.resample_median(t, m, 0.03)
    np.testing.assert_allclose(tc, np.arange(1, 11) * 0.03)
    np.testing.assert_allclose(mc, np.arange(5, 60, 6))
    np.testing.assert_allclose(mf, mc)  # a monotone series is its own 3-point median


def naive_settled(t, m, window, band):
    for k in range(len(t)):
        rest = m[k:]
        mu = rest.mean()
        if t[-1] - t[k] >= window * (1 - 1e-9) and np.all(np.abs(rest - mu) <= band * mu + 1e-15):
            return t[k]
    return None


def test_settled_time_against_a_naive_scan_and_known_signals():
    t = np.arange(1, 34) * 0.03
    rng = np.random.default_rng(6)
    for _ in range(20):
        m = 1.5 + 0.6 * np.exp(-t / rng.uniform(0.05, 0.4)) + rng.normal(scale=0.01, size=t.size)
        assert em.settled_time(t, m, 0.3, 0.05) == naive_settled(t, m, 0.3, 0.05)
    step = np.where(t < 0.4, 1.0, 2.0)
    assert em.settled_time(t, step, 0.3) == pytest.approx(t[t >= 0.4][0])
    saw = 2.5 + 0.3 * ((t / 0.3) % 1.0)  # +-6 % teeth: never settles
    assert em.settled_time(t, saw, 0.3) is None
    decay = 1.5 + 1.5 * np.exp(-t / 0.5)  # still falling at the end: too little run left once in the band
    assert em.settled_time(t, decay, 0.3) is None


def _measures(periodicity, crowding, width, steady):
    return {"periodicity": periodicity, "period_s": 0.1, "blade_period_s": 60 / 1300 / 4, "acf_blade": 0.0,
            "crowding": crowding, "wall_fraction": crowding / 6, "uniform_wall_fraction": 1 / 6,
            "speed_width": width, "speed_q": np.array([2.0 - width, 2.0, 2.0 + width]), "steady_s": steady,
            "tick_width": width, "tick_iqr_mps": 2 * width,
            "steady_window_s": 0.3, "summary": {"sim_time_s": 1.0}}


def test_verdicts_follow_the_measures():
    paper_like = {1: _measures(0.9, 4.0, 0.6, None), 2: _measures(0.7, 3.0, 0.3, None), 3: _measures(0.1, 1.2, 0.4, 0.3)}
    rows = verdicts(paper_like)
    assert len(rows) == 9 and all(r[2] is True for r in rows)
    opposite = {1: _measures(0.2, 1.0, 0.3, None), 2: _measures(0.2, 1.0, 0.6, None), 3: _measures(0.5, 2.5, 0.4, 0.8)}
    assert all(ok is False for _, _, ok, _ in verdicts(opposite))
    flat = verdicts({1: _measures(0.0, 4.0, 0.6, None), 3: _measures(0.0, 1.2, 0.4, 0.3)})
    assert [r[2] for r in flat if "periodic" in r[1]] == [False, None]
    alone = verdicts({2: _measures(0.2, CROWDING_RATIO, 0.3, None)})
    assert [ok for _, _, ok, _ in alone] == [None, None, True]


def test_only_and_bad_options_are_refused(tmp_path, cli, capsys):
    assert parse_only("3,1") == [1, 3]
    assert parse_only(None) == [1, 2, 3]
    assert cli(["experiments", "--out", str(tmp_path / "r"), "--only", "1,4"]) == 2
    err = capsys.readouterr().err
    assert "--only" in err and "'4'" in err and err.count("\n") == 1
    assert cli(["experiments", "--out", str(tmp_path / "r"), "--report-only"]) == 2
    assert "--report-only" in capsys.readouterr().err
    assert not (tmp_path / "r" / "report.md").exists()


def test_experiments_command_on_a_tiny_mill_writes_the_report_and_its_measures_match_the_runs(tmp_path, cli, capsys):
    out = tmp_path / "rep"
    assert cli(["experiments", "--out", str(out), "--balls", "100", "--duration", "0.09", "--no-progress"]) == 0
    assert "report.md" in capsys.readouterr().out
    text = (out / "report.md").read_text()
    for png in ("median_speed.png", "radial_profile.png", "impact_velocity.png", "motor_power.png",
                "speed_distribution.png"):
        assert (out / png).stat().st_size > 1000
        assert f"]({png})" in text
    assert not [f for f in os.listdir(out) if f.startswith(".tmp-")]
    for e in EXPERIMENTS:
        assert f"| {e.number}: {e.title} |" in text
        run = out / "runs" / e.name
        s = json.loads((run / "summary.json").read_text())
        assert s["n_balls"] == 100 and s["sim_time_s"] == 0.09
        m = analyse_run(run)
        # naive recomputation from the run's own files
        tr = pd.read_parquet(run / "trajectories.parquet")
        tr = tr[tr["t_s"] > m["t_skip_s"] + 1e-12]
        rad = np.hypot(tr["y_m"], tr["z_m"])
        assert m["wall_fraction"] == pytest.approx(np.mean(rad > 0.065 - 3 * 0.0025))
        ts = pd.read_csv(run / "timeseries.csv")
        on = ts[np.isclose(ts["t_s"] / 0.03, np.round(ts["t_s"] / 0.03)) & (ts["t_s"] > 0.01)]
        np.testing.assert_allclose(m["median"], on["median_speed_mps"])
        h = pd.read_parquet(run / "histograms.parquet")
        last = h[(h["quantity"] == "speed") & np.isclose(h["t_s"], 0.05)]
        sp = np.sqrt(tr[np.isclose(tr["t_s"], 0.05)][["vx_mps", "vy_mps", "vz_mps"]].pow(2).sum(axis=1))
        q = em.histogram_quantiles(last["bin_lo"], last["bin_hi"], last["count"])
        # 100 samples: quantile conventions differ by up to the gap between neighbouring speeds, plus one bin
        srt = np.sort(sp.to_numpy())
        for qq, got in zip((0.25, 0.5, 0.75), q):
            k = qq * (srt.size - 1)
            gap = srt[int(np.ceil(k)) + 1] - srt[int(np.floor(k)) - 1]
            assert abs(got - np.quantile(srt, qq)) <= 0.1 + gap
        w = np.concatenate([[0.0], on["wall_work_J"]])
        np.testing.assert_allclose(m["power_W"], np.diff(w) / 0.03, rtol=1e-9)
    # each claim of the paper has a row with a computed verdict
    assert text.count("| agrees |") + text.count("| **does not agree** |") + text.count("| not tested |") == 9
    # the report is rebuilt from the runs without simulating, and existing runs are not overwritten by mistake
    os.remove(out / "report.md")
    assert cli(["experiments", "--out", str(out), "--report-only", "--only", "2"]) == 0
    assert "| 2: " in (out / "report.md").read_text()
    assert cli(["experiments", "--out", str(out), "--balls", "150", "--duration", "0.09"]) == 2
    assert "--force" in capsys.readouterr().err
