"""Drop scene: a ball over a plate against the analytic bounce sequence (physics.md 5.3)."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from restitution.curves import make_curve
from simulator.driver import simulate

G = 9.81
R = 0.0025


def drop_scene(e_n, h=0.1, duration=1.0, vx=0.0, **collapse):
    return {
        "scene": {"type": "drop", "duration_s": duration, "seed": 1},
        "balls": {"count": 1, "radius_m": R, "density_kg_m3": 7800.0},
        "drop": {"height_m": h, "vx_mps": vx},
        "contact": {"ball_plate": {"e_n": e_n}},
        "collapse": collapse or {"v_rest_mps": 0.0},
        "output": {"events": True},
    }


def analytic_bounces(h, e, n):
    v = math.sqrt(2 * G * h)
    t = math.sqrt(2 * h / G)
    times, speeds = [], []
    for _ in range(n):
        times.append(t)
        speeds.append(v)
        t += 2 * e * v / G
        v *= e
    return np.array(times), np.array(speeds)


def test_constant_e_gives_the_analytic_bounce_sequence(tmp_path):
    e, h = 0.8, 0.1
    res = simulate(drop_scene(e, h, duration=1.25), tmp_path / "run", progress=False)
    ev = pd.read_parquet(tmp_path / "run" / "events.parquet")
    ev = ev[ev["type"] == "ball_plate"]
    t_an, v_an = analytic_bounces(h, e, len(ev))
    assert len(ev) >= 15
    np.testing.assert_allclose(ev["t_s"].to_numpy(), t_an, rtol=1e-12)
    np.testing.assert_allclose(ev["gn_mps"].to_numpy(), v_an, rtol=1e-12)
    assert abs(res.summary["energy"]["balance_residual_rel"]) < 1e-12


def test_velocity_dependent_curve_applied_at_every_impact(tmp_path):
    curve = make_curve("viscoelastic", {"beta_v": 0.08}, quantity="e_n", pair="ball-plate", extrapolation="model")
    path = tmp_path / "curve.json"
    path.write_text(json.dumps(curve.to_dict()))
    sc = drop_scene({"curve": str(path)}, h=0.2, duration=0.6)
    simulate(sc, tmp_path / "run", progress=False)
    ev = pd.read_parquet(tmp_path / "run" / "events.parquet")
    v_in = ev["gn_mps"].to_numpy()
    e_used = ev["e_n"].to_numpy()
    np.testing.assert_allclose(e_used, curve.evaluate(v_in), rtol=1e-14)
    # each rebound speed is the next impact speed (free flight, no drag)
    np.testing.assert_allclose(v_in[1:], e_used[:-1] * v_in[:-1], rtol=1e-11)
    assert np.all(np.diff(e_used) > 0)  # slower impacts are more elastic


def test_ball_comes_to_rest_with_a_bounded_number_of_events(tmp_path):
    e, h, v_rest = 0.7, 0.05, 5e-3
    res = simulate(drop_scene(e, h, duration=20.0, v_rest_mps=v_rest), tmp_path / "run", progress=False)
    v1 = math.sqrt(2 * G * h)
    # impacts until the rebound e * v falls below v_rest
    k_expected = math.floor(math.log(v_rest / (e * v1)) / math.log(e)) + 2
    s = res.summary
    assert s["collisions"]["ball_plate"] == k_expected
    assert s["resting_at_end"] == 1
    # once at rest nothing more happens: a run twice as long has exactly the same events
    longer = simulate(drop_scene(e, h, duration=40.0, v_rest_mps=v_rest), tmp_path / "run2", progress=False)
    assert longer.summary["events_processed"] == s["events_processed"]
    assert s["events_processed"] == k_expected + s["events"]["cell_crossings"] + s["events"]["stale"]
    assert abs(s["energy"]["balance_residual_J"]) < 1e-12 * s["energy"]["potential_start_J"]
    # at rest on the plate: centre one radius above it
    traj_free = res.system.snapshot()[0]
    assert traj_free[0, 2] == pytest.approx(R, abs=1e-12)


def test_oblique_bounce_keeps_horizontal_speed_and_logs_it(tmp_path):
    res = simulate(drop_scene(0.9, 0.05, duration=0.3, vx=0.5), tmp_path / "run", progress=False)
    pos, vel = res.system.snapshot()
    assert vel[0, 0] == pytest.approx(0.5, rel=1e-14)
    assert pos[0, 0] == pytest.approx(0.5 * 0.3, rel=1e-12)
