"""Stress runs behind the slow marker: dense packing, contacts at start, speed range, 10^7 collisions, random scenes."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from simulator.driver import build_system, simulate
from simulator.kinds import C_BALL_BALL, L_MAX_OVERLAP, N_CONTACT
from simulator.scene import load_scene
from simulator.system import ContactLaw, System

pytestmark = pytest.mark.slow
R = 0.0025


def min_gap(pos, box=None):
    tree = cKDTree(np.mod(pos, box) if box is not None else pos, boxsize=box)
    d, _ = tree.query(np.mod(pos, box) if box is not None else pos, k=2)
    return d[:, 1].min() - 2 * R


def test_dense_packing_05_elastic():
    sc = load_scene({"scene": {"type": "box", "seed": 1}, "balls": {"count": 2000, "radius_m": R},
                     "box": {"packing_fraction": 0.5}, "collapse": {"tc_s": 0.0}})
    s, _ = build_system(sc)
    e0 = sum(s.energies())
    t = 0.0
    while s.rec.cnt[C_BALL_BALL] < 2_000_000:
        t += 0.01
        s.run_to(t)
        assert min_gap(s.snapshot()[0], s.grid.length) > -1e-9 * R
    assert abs(sum(s.energies()) - e0) < 1e-12 * e0


def test_balls_starting_in_contact_and_grazing():
    # a square of touching balls, one moving along the row (grazing its neighbours' sides)
    pos = np.array([[0.02 + 2 * R * k, 0.02, 0.02] for k in range(5)] + [[0.02, 0.02 + 2 * R, 0.02]])
    vel = np.zeros_like(pos)
    vel[0] = [-1.0, 0.0, 0.0]  # leaves its touching neighbour: no event
    vel[5] = [1.0, 1e-9, 0.0]  # slides along the row, touching each ball tangentially
    vel[4] = [1e-3, 0.0, 0.0]
    laws = [ContactLaw.constant(1.0) for _ in range(N_CONTACT)]
    s = System(pos, vel, R, 5e-4, [0, 0, 0], [0.06, 0.06, 0.06], [True] * 3, [], laws)
    s.run_to(1.0)
    assert s.rec.led[L_MAX_OVERLAP] < 1e-9 * R
    assert min_gap(s.snapshot()[0], s.grid.length) > -1e-9 * R


def test_speeds_from_1e_6_to_100_mps_in_one_run(rng):
    sc = load_scene({"scene": {"type": "box", "seed": 2}, "balls": {"count": 1000, "radius_m": R},
                     "box": {"packing_fraction": 0.2}, "collapse": {"tc_s": 0.0}})
    s, _ = build_system(sc)
    speeds = 10.0 ** rng.uniform(-6, 2, size=1000)
    s.balls.vel[:] *= speeds[:, None] / np.linalg.norm(s.balls.vel, axis=1)[:, None]
    from simulator.engine import predict_all

    predict_all(s.balls, s.grid, s.sched, s.walls, s.rec, 0.0)
    e0 = sum(s.energies())
    for k in range(1, 11):
        s.run_to(k * 1e-3)
        assert min_gap(s.snapshot()[0], s.grid.length) > -1e-9 * R
    assert abs(sum(s.energies()) - e0) < 1e-11 * e0
    assert np.all(np.isfinite(s.balls.pos))


def test_ten_million_collisions_without_overlap_or_nan():
    sc = load_scene({"scene": {"type": "box", "seed": 3}, "balls": {"count": 5000, "radius_m": R},
                     "box": {"packing_fraction": 0.3}, "collapse": {"tc_s": 0.0}})
    s, _ = build_system(sc)
    e0 = sum(s.energies())
    t = 0.0
    while s.rec.cnt[C_BALL_BALL] < 10_000_000:
        t += 0.05
        s.run_to(t)
        pos, vel = s.snapshot()
        assert np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))
        assert min_gap(pos, s.grid.length) > -1e-9 * R
    assert s.rec.led[L_MAX_OVERLAP] < 1e-9 * R
    assert abs(sum(s.energies()) - e0) < 1e-11 * e0


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.sampled_from(["box", "drop", "mill"]),
    st.integers(1, 400),
    st.floats(0.0, 5.0),
    st.floats(0.0, 1.0),
    st.floats(-1.0, 1.0),
    st.sampled_from([0.0, 9.81]),
)
def test_random_scenes_run_cleanly_or_are_refused(tmp_path_factory, kind, count, speed, e_n, e_t, g):
    sc = {"scene": {"type": kind, "duration_s": 0.05, "seed": 1},
          "balls": {"count": count, "radius_m": R, "speed_mps": speed},
          "contact": {"ball_ball": {"e_n": e_n, "e_t": e_t}}, "gravity": {"g_mps2": g}}
    if kind == "box":
        sc["box"] = {"packing_fraction": 0.3, "periodic": [True, True, g == 0.0]}
    elif kind == "mill":
        sc["drum"] = {"radius_m": 0.03, "length_m": 0.05}
    else:
        sc["balls"]["count"] = min(count, 5)
    try:
        res = simulate(sc, tmp_path_factory.mktemp("run"), progress=False, force=True)
    except ValueError as exc:
        assert len(str(exc).splitlines()) == 1
        return
    e = res.summary["energy"]
    start = e["kinetic_start_J"] + e["rotational_start_J"] + abs(e["potential_start_J"]) + 1e-30
    assert abs(e["balance_residual_J"]) < 1e-9 * start
    assert res.summary["max_overlap_m"] < 1e-9 * R
