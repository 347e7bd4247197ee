"""Whole scenes through simulate(): drum settling, closed ledger everywhere, determinism, run folder."""

import json

import numpy as np
import pandas as pd
import pytest
from scipy.spatial import cKDTree

from simulator.driver import simulate

R = 0.0025


def drum_scene(count=2000, e_n=0.8, duration=1.0, seed=2, **contact):
    return {
        "scene": {"type": "mill", "duration_s": duration, "seed": seed},
        "balls": {"count": count, "radius_m": R, "density_kg_m3": 7800.0, "speed_mps": 1.0},
        "drum": {"radius_m": 0.065, "length_m": 0.15},
        "contact": {"ball_ball": {"e_n": e_n, **contact}},
        "output": {"histogram_interval_s": 0.05},
    }


def assert_no_overlap(pos, tol):
    d, _ = cKDTree(pos).query(pos, k=2)
    assert d[:, 1].min() > 2 * R - tol


def test_drum_without_rotor_settles_at_the_bottom(tmp_path):
    res = simulate(drum_scene(), tmp_path / "run", progress=False)
    s = res.summary
    e = s["energy"]
    # settles without stalling: every ball at rest, no event in the last half
    ts = pd.read_csv(tmp_path / "run" / "timeseries.csv")
    assert s["resting_at_end"] == 2000
    assert ts["events"].iloc[-1] == ts["events"].iloc[len(ts) // 2]
    # ledger closed, no overlap (contacts and an independent check of the final state)
    start = e["kinetic_start_J"] + e["potential_start_J"]
    assert abs(e["balance_residual_J"]) < 1e-9 * abs(start)
    assert s["max_overlap_m"] < 1e-9 * R
    pos, vel = res.system.snapshot()
    assert_no_overlap(pos, 1e-9 * R)
    rho = np.hypot(pos[:, 1], pos[:, 2])
    assert rho.max() <= 0.065 - R + 1e-9 * R
    assert np.all(np.abs(pos[:, 0]) <= 0.075 - R + 1e-9 * R)
    # at the bottom: a bed of about 11 % of the cross-section lies below z = -0.035 m
    assert pos[:, 2].max() < 0.0
    assert np.mean(pos[:, 2] < -0.035) > 0.95
    assert np.all(vel == 0.0)


@pytest.mark.parametrize(
    "overrides",
    [
        {"contact.ball_ball.e_n": 0.7},
        {"contact.ball_ball.e_t": 0.4},
        {"contact.ball_ball.mu": 0.2, "contact.ball_ball.beta0": 0.4},
        {"contact.ball_ball.e_t": 0.6, "contact.ball_ball.tangential": "paper"},
    ],
    ids=["constant", "consistent-spin", "friction", "paper"],
)
def test_ledger_closes_in_a_drum_with_every_tangential_law(tmp_path, overrides):
    res = simulate(drum_scene(count=300, duration=0.3), tmp_path / "run", overrides=overrides, progress=False)
    e = res.summary["energy"]
    start = e["kinetic_start_J"] + e["rotational_start_J"] + e["potential_start_J"]
    assert abs(e["balance_residual_J"]) < 1e-9 * abs(start)
    assert res.summary["max_overlap_m"] < 1e-9 * R
    if any(k.endswith((".e_t", ".mu")) for k in overrides):
        assert e["rotational_end_J"] >= 0.0 and res.system.balls.spin.shape == (300, 3)
    else:
        assert res.system.balls.spin.shape == (0, 3)  # e_t = 1 keeps no spin at all


def test_walled_box_with_gravity_and_inelastic_ledger(tmp_path):
    sc = {
        "scene": {"type": "box", "duration_s": 0.3, "seed": 4},
        "balls": {"count": 500, "radius_m": R, "speed_mps": 1.0},
        "box": {"packing_fraction": 0.2, "periodic": [True, True, False]},
        "gravity": {"g_mps2": 9.81},
        "contact": {"ball_ball": {"e_n": 0.9}, "ball_wall": {"e_n": 0.8}},
    }
    res = simulate(sc, tmp_path / "run", progress=False)
    e = res.summary["energy"]
    start = e["kinetic_start_J"] + e["potential_start_J"]
    assert abs(e["balance_residual_J"]) < 1e-9 * abs(start)
    assert res.summary["collisions"]["ball_wall"] > 0
    pos, _ = res.system.snapshot()
    assert pos[:, 2].min() >= R - 1e-9 * R


def test_two_runs_with_one_seed_are_identical(tmp_path):
    sc = drum_scene(count=400, duration=0.2, seed=7)
    sc["output"]["frame_times_s"] = [0.0, 0.05, 0.1]
    sc["output"]["events"] = True
    a = simulate(sc, tmp_path / "a", progress=False)
    b = simulate(sc, tmp_path / "b", progress=False)
    sa, sb = dict(a.summary), dict(b.summary)
    for key in ("wall_time_s", "compile_time_s", "events_per_wall_s", "files"):
        sa.pop(key)
        sb.pop(key)
    assert json.dumps(sa, sort_keys=True) == json.dumps(sb, sort_keys=True)
    for name in ("timeseries.csv", "histograms.parquet", "trajectories.parquet", "events.parquet"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    c = simulate(drum_scene(count=400, duration=0.2, seed=8), tmp_path / "c", progress=False)
    assert c.summary["events_processed"] != a.summary["events_processed"]


def test_run_folder_contract(tmp_path):
    sc = {
        "scene": {"type": "box", "duration_s": 0.06, "seed": 1},
        "balls": {"count": 300, "radius_m": R, "speed_mps": 1.0},
        "box": {"packing_fraction": 0.2},
        "output": {"frame_times_s": [0.01, 0.02], "events": True},
    }
    res = simulate(sc, tmp_path / "run", progress=False)
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    for key in ("collisions", "events_processed", "sim_time_s", "wall_time_s", "compile_time_s", "energy",
                "max_overlap_m", "pressure_Pa"):
        assert key in s
    assert set(s["collisions"]) >= {"ball_ball", "ball_wall", "ball_drum", "ball_rotor", "ball_plate"}
    for key in ("kinetic_start_J", "kinetic_end_J", "rotational_start_J", "rotational_end_J", "potential_start_J",
                "potential_end_J", "dissipated_J", "wall_work_J", "balance_residual_J"):
        assert key in s["energy"]
    tr = pd.read_parquet(tmp_path / "run" / "trajectories.parquet")
    assert list(tr.columns[:9]) == ["frame", "t_s", "particle", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"]
    assert sorted(tr["t_s"].unique()) == [0.01, 0.02] and len(tr) == 600
    ts = pd.read_csv(tmp_path / "run" / "timeseries.csv")
    assert {"t_s", "median_speed_mps", "median_speed_filtered_mps", "kinetic_J"} <= set(ts.columns)
    np.testing.assert_allclose(ts["t_s"], [0.03, 0.06])
    h = pd.read_parquet(tmp_path / "run" / "histograms.parquet")
    assert set(h["quantity"]) == {"speed", "impact_gn"}
    # impact histogram counts add up to the collisions
    assert h[h.quantity == "impact_gn"]["count"].sum() == s["collisions"]["ball_ball"]
    ev = pd.read_parquet(tmp_path / "run" / "events.parquet")
    assert len(ev) == s["collisions"]["ball_ball"]
    # an existing folder is not replaced without force
    with pytest.raises(FileExistsError, match="--force"):
        simulate(sc, tmp_path / "run", progress=False)
    simulate(sc, tmp_path / "run", progress=False, force=True)
