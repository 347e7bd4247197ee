"""The rotor inside the engine: ledger, overlap against the exact rotor distances, blade-face kick, scenes."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial import cKDTree

from simulator.driver import build_system, simulate
from simulator.kinds import N_CONTACT, Contact, WallKind
from simulator.rotor_geometry import REFERENCE_ROTOR, blade_distance, hub_distance, rotor_from_dict
from simulator.scene import load_scene
from simulator.system import ContactLaw, System

R = 0.0025
RD = 0.065
HALF = 0.075


def mill_scene(count=250, duration=0.06, e_n=0.8, rpm=1300.0, **contact):
    return {
        "scene": {"type": "mill", "duration_s": duration, "seed": 3},
        "balls": {"count": count, "radius_m": R, "density_kg_m3": 7800.0, "speed_mps": 1.0},
        "drum": {"radius_m": RD, "length_m": 2 * HALF},
        "rotor": dict(REFERENCE_ROTOR, rpm=rpm),
        "contact": {"ball_ball": {"e_n": e_n, **contact}, "ball_rotor": {"e_n": 0.7}},
        "collapse": {"tc_s": 1.5e-5, "v_rest_mps": 0.005},
    }


def rotor_gap(rotor, pos, t):
    """Naive exact clearance (m) of each ball centre from the rotor surface at time t: min over hub and blades."""
    d = np.array([hub_distance(rotor, p) for p in pos])
    for k in range(rotor.n_blades):
        d = np.minimum(d, [blade_distance(rotor, k, p, t).distance_m for p in pos])
    return d


def check_mill(sc, t_end):
    """Run ``sc`` to ``t_end`` (s) in 10 slices; check overlap (naive, exact distances) and the ledger."""
    scene = load_scene(sc)
    system, _ = build_system(scene)
    rotor = rotor_from_dict(scene.config["rotor"])
    e0 = sum(system.energies())
    tol = 1e-9 * R
    for t in np.linspace(t_end / 10, t_end, 10):
        system.run_to(t)
        pos, _ = system.snapshot(t, wrap=False)
        assert rotor_gap(rotor, pos, t).min() > R - tol
        assert np.hypot(pos[:, 1], pos[:, 2]).max() < RD - R + tol
        assert np.abs(pos[:, 0]).max() < HALF - R + tol
        d, _ = cKDTree(pos).query(pos, k=2)
        assert d[:, 1].min() > 2 * R - tol
    led = system.rec.led
    cnt = system.rec.cnt
    assert cnt[int(Contact.BALL_ROTOR)] > 50  # the blades really hit balls
    assert led[int(Contact.BALL_ROTOR)] > 0.0  # and that dissipates
    e1 = sum(system.energies())
    from simulator.kinds import L_MAX_OVERLAP, L_REST, L_WALL_WORK

    work = led[L_WALL_WORK]
    assert work > 0.0
    residual = work - (e1 - e0) - led[:N_CONTACT].sum() - led[L_REST]
    assert abs(residual) < 1e-9 * max(work, abs(e0))
    assert system.rec.led[L_MAX_OVERLAP] < tol


def test_mill_with_rotor_closes_its_ledger_and_never_overlaps():
    check_mill(mill_scene(), 0.06)


@pytest.mark.slow
@pytest.mark.parametrize("rpm, thickness", [(3000.0, 0.005), (1300.0, 0.002), (3000.0, 0.002)],
                         ids=["3000rpm", "thin-blades", "3000rpm-thin"])
def test_fast_or_thin_rotor_keeps_ledger_and_no_overlap(rpm, thickness):
    sc = mill_scene(count=1500, rpm=rpm)
    sc["rotor"]["thickness_m"] = thickness
    check_mill(sc, 0.1)


def test_mill_run_through_simulate_reports_a_closed_ledger(tmp_path):
    res = simulate(mill_scene(count=150, duration=0.04, e_t=0.5), tmp_path / "run", progress=False)
    e = res.summary["energy"]
    assert res.summary["collisions"]["ball_rotor"] > 0
    assert e["wall_work_J"] > 0.0
    assert abs(e["balance_residual_J"]) < 1e-9 * e["wall_work_J"]
    assert res.summary["max_overlap_m"] < 1e-9 * R


def _single_ball_system(pos, g, rotor, e_n):
    laws = [ContactLaw.constant(1.0) for _ in range(N_CONTACT)]
    laws[int(Contact.BALL_ROTOR)] = ContactLaw.constant(e_n)
    walls = [(WallKind.DRUM, Contact.BALL_DRUM, (RD,)),
             (WallKind.PLANE, Contact.BALL_WALL, (1.0, 0.0, 0.0, -HALF)),
             (WallKind.PLANE, Contact.BALL_WALL, (-1.0, 0.0, 0.0, -HALF))]
    m = 7800.0 * 4.0 / 3.0 * math.pi * R**3
    return System(np.array([pos]), np.zeros((1, 3)), R, m, [-HALF, -RD, -RD], [HALF, RD, RD], [False] * 3,
                  walls, laws, g=g, rotor=rotor, log_capacity=100)


@pytest.mark.parametrize("resting", [False, True], ids=["free-no-gravity", "resting-under-gravity"])
def test_ball_at_rest_hit_by_a_blade_face_leaves_at_one_plus_e_times_the_face_speed(resting):
    from simulator.engine import predict_all

    e_n = 0.6
    rotor = rotor_from_dict(dict(REFERENCE_ROTOR, blades=1, angles_deg=[0.0], axial_centers_m=[0.0]))
    hb = rotor.half_thickness_m[0]
    om = rotor.omega_radps
    y0, z0 = 0.030, 0.012  # ahead of the +w face of the blade lying along +y at t = 0
    system = _single_ball_system([0.0, y0, z0], 9.81 if resting else 0.0, rotor, e_n)
    if resting:
        system.balls.resting[0] = 1
        predict_all(system.balls, system.grid, system.sched, system.walls, system.rec, 0.0)
    # independent contact: the face w = hb + R reaches the ball centre at angle theta
    theta = brentq(lambda a: -y0 * math.sin(a) + z0 * math.cos(a) - (hb + R), 0.0, 1.0)
    t_hit = theta / om
    s = y0 * math.cos(theta) + z0 * math.sin(theta)
    n = np.array([0.0, -math.sin(theta), math.cos(theta)])
    t_end = t_hit + 1e-4
    system.run_to(t_end)
    log = system.event_log()
    assert log["contact"].tolist() == [int(Contact.BALL_ROTOR)]  # exactly one contact: the blade kick
    assert log["t_s"][0] == pytest.approx(t_hit, rel=1e-9, abs=1e-12)
    assert log["gn_mps"][0] == pytest.approx(om * s, rel=1e-9)
    _, vel = system.snapshot(t_end, wrap=False)
    v = vel[0] + np.array([0.0, 0.0, system.g * (t_end - t_hit)])
    np.testing.assert_allclose(v, (1.0 + e_n) * om * s * n, rtol=1e-9, atol=1e-12)
    assert system.balls.resting[0] == 0


def test_scene_without_rotor_predicts_no_rotor_events(tmp_path):
    sc = mill_scene(count=100, duration=0.05)
    del sc["rotor"]
    system, _ = build_system(load_scene(sc))
    assert system.walls.rot_bl.shape[1] == 0
    assert int(WallKind.ROTOR) not in system.walls.kind
    system.run_to(0.05)
    assert system.rec.cnt[int(Contact.BALL_ROTOR)] == 0


def test_rotor_table_is_validated():
    box = {"scene": {"type": "box"}, "balls": {"count": 10, "radius_m": R}, "box": {"size_m": [0.1, 0.1, 0.1]},
           "rotor": dict(REFERENCE_ROTOR)}
    with pytest.raises(ValueError, match="rotor"):
        load_scene(box)
    with pytest.raises(ValueError, match="tip_radius_m"):
        load_scene(mill_scene() | {"rotor": dict(REFERENCE_ROTOR, tip_radius_m=0.062)})
    with pytest.raises(ValueError, match="axial"):
        load_scene(mill_scene() | {"rotor": dict(REFERENCE_ROTOR, axial_centers_m=[0.0, 0.0, 0.0, 0.07])})
    with pytest.raises(ValueError, match="unknown key"):
        load_scene(mill_scene() | {"rotor": dict(REFERENCE_ROTOR, speed=3)})


def test_shipped_reference_mill_places_5000_balls_clear_of_the_rotor():
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "scenes" / "reference_mill.toml"
    scene = load_scene(path)
    rotor = rotor_from_dict(scene.config["rotor"])
    assert scene.config["balls"]["count"] == 5000
    assert rotor.omega_radps == pytest.approx(1300.0 * 2 * math.pi / 60.0)
    system, _ = build_system(scene)
    pos, _ = system.snapshot(0.0, wrap=False)
    assert pos.shape == (5000, 3)
    assert rotor_gap(rotor, pos, 0.0).min() > R
    d, _ = cKDTree(pos).query(pos, k=2)
    assert d[:, 1].min() > 2 * R


def test_timeseries_reports_motor_power_from_the_rotor_work(tmp_path):
    import pandas as pd

    sc = mill_scene(count=150, duration=0.04)
    sc["output"] = {"histogram_interval_s": 0.01}
    res = simulate(sc, tmp_path / "run", progress=False)
    ts = pd.read_csv(tmp_path / "run" / "timeseries.csv")
    t = np.concatenate([[0.0], ts["t_s"].to_numpy()])
    w = np.concatenate([[0.0], ts["wall_work_J"].to_numpy()])
    np.testing.assert_allclose(ts["motor_power_W"], np.diff(w) / np.diff(t), rtol=1e-12)
    om = 1300.0 * 2 * math.pi / 60.0
    np.testing.assert_allclose(ts["motor_torque_Nm"], ts["motor_power_W"] / om, rtol=1e-12)
    assert ts["wall_work_J"].iloc[-1] == pytest.approx(res.summary["energy"]["wall_work_J"], rel=1e-12)


# --- start-up ramp ------------------------------------------------------------------------------

RAMP_S = 0.05


def test_ramped_mill_closes_its_ledger_and_never_overlaps():
    sc = mill_scene(duration=0.06)
    sc["rotor"] = dict(REFERENCE_ROTOR, ramp_s=RAMP_S, rpm_start=200.0)
    check_mill(sc, 0.06)


@pytest.mark.parametrize("resting", [False, True], ids=["free-no-gravity", "resting-under-gravity"])
def test_a_ramped_blade_meets_a_ball_at_the_ramp_angle_and_kicks_it_at_the_ramp_speed(resting):
    from simulator.engine import predict_all

    e_n = 0.6
    rotor = rotor_from_dict(dict(REFERENCE_ROTOR, blades=1, angles_deg=[0.0], axial_centers_m=[0.0], ramp_s=0.2))
    hb = rotor.half_thickness_m[0]
    alpha = (1300.0 * 2 * math.pi / 60.0) / 0.2  # from rest: theta(t) = alpha t^2 / 2 on the ramp
    y0, z0 = 0.030, 0.012  # ahead of the +w face of the blade lying along +y at t = 0
    system = _single_ball_system([0.0, y0, z0], 9.81 if resting else 0.0, rotor, e_n)
    if resting:  # a resting ball looks for the blade one turn ahead, although the rotor starts at rest
        system.balls.resting[0] = 1
        predict_all(system.balls, system.grid, system.sched, system.walls, system.rec, 0.0)
    theta = brentq(lambda a: -y0 * math.sin(a) + z0 * math.cos(a) - (hb + R), 0.0, 1.0)
    t_hit = math.sqrt(2.0 * theta / alpha)
    assert t_hit < 0.2  # on the ramp
    om_hit = alpha * t_hit
    s = y0 * math.cos(theta) + z0 * math.sin(theta)
    n = np.array([0.0, -math.sin(theta), math.cos(theta)])
    t_end = t_hit + 1e-4
    system.run_to(t_end)
    log = system.event_log()
    assert log["contact"].tolist() == [int(Contact.BALL_ROTOR)]
    assert log["t_s"][0] == pytest.approx(t_hit, rel=1e-9, abs=1e-12)
    assert log["gn_mps"][0] == pytest.approx(om_hit * s, rel=1e-9)
    _, vel = system.snapshot(t_end, wrap=False)
    v = vel[0] + np.array([0.0, 0.0, system.g * (t_end - t_hit)])
    np.testing.assert_allclose(v, (1.0 + e_n) * om_hit * s * n, rtol=1e-9, atol=1e-12)


def test_rotor_angle_and_speed_follow_the_ramp():
    rotor = rotor_from_dict(dict(REFERENCE_ROTOR, rpm=1200.0, rpm_start=300.0, ramp_s=0.5))
    om0, om1 = 300.0 * 2 * math.pi / 60.0, 1200.0 * 2 * math.pi / 60.0
    alpha = (om1 - om0) / 0.5
    assert rotor.alpha_radps2 == pytest.approx(alpha, rel=1e-14)
    for t in (0.0, 0.1, 0.37, 0.5):
        assert rotor.angle(t) == pytest.approx(om0 * t + 0.5 * alpha * t * t, rel=1e-13, abs=1e-15)
        assert rotor.speed(t) == pytest.approx(om0 + alpha * t, rel=1e-13)
    th_end = om0 * 0.5 + 0.5 * alpha * 0.25
    for t in (0.5, 0.8, 30.0):
        assert rotor.angle(t) == pytest.approx(th_end + om1 * (t - 0.5), rel=1e-13)
        assert rotor.speed(t) == om1
    assert rotor.blade_angle(1, 0.2) == pytest.approx(rotor.theta0_rad[1] + rotor.angle(0.2), rel=1e-15)
    still = rotor_from_dict(dict(REFERENCE_ROTOR))
    assert still.angle(7.3) == still.omega_radps * 7.3  # no ramp: exactly omega t, as before ramps existed


def test_timeseries_motor_power_torque_and_speed_follow_the_ramp(tmp_path):
    import pandas as pd

    sc = mill_scene(count=150, duration=0.1)
    sc["rotor"] = dict(REFERENCE_ROTOR, ramp_s=RAMP_S)
    sc["output"] = {"histogram_interval_s": 0.01}
    res = simulate(sc, tmp_path / "run", progress=False)
    assert abs(res.summary["energy"]["balance_residual_J"]) < 1e-9 * res.summary["energy"]["wall_work_J"]
    ts = pd.read_csv(tmp_path / "run" / "timeseries.csv")
    t = ts["t_s"].to_numpy()
    om1 = 1300.0 * 2 * math.pi / 60.0
    alpha = om1 / RAMP_S
    np.testing.assert_allclose(ts["rotor_rpm"], 1300.0 * np.minimum(t / RAMP_S, 1.0), rtol=1e-12)
    tt = np.concatenate([[0.0], t])
    theta = np.where(tt < RAMP_S, 0.5 * alpha * tt**2, 0.5 * alpha * RAMP_S**2 + om1 * (tt - RAMP_S))
    w = np.concatenate([[0.0], ts["wall_work_J"].to_numpy()])
    np.testing.assert_allclose(ts["motor_power_W"], np.diff(w) / np.diff(tt), rtol=1e-12)
    np.testing.assert_allclose(ts["motor_torque_Nm"], np.diff(w) / np.diff(theta), rtol=1e-9)
    # the motor draws more as the rotor speeds up (0.26 W in the first interval, 30 W at full speed)
    p = ts["motor_power_W"].to_numpy()
    assert np.all(np.diff(p[t <= RAMP_S + 1e-9]) > 0.0)
    assert p[0] < 0.1 * p[t > RAMP_S + 0.01].mean()


@pytest.mark.parametrize("keys, words", [
    ({"ramp_s": -0.5}, ["ramp_s = -0.5", ">= 0"]),
    ({"ramp_s": "slow"}, ["ramp_s = 'slow'", "finite number"]),
    ({"ramp_s": float("inf")}, ["ramp_s = inf", "finite number"]),
    ({"rpm_start": 100.0}, ["rpm_start = 100.0", "ramp_s > 0"]),
    ({"ramp_s": 0.5, "rpm_start": 2000.0}, ["rpm_start = 2000.0", "between 0 and rpm (1300.0)"]),
    ({"ramp_s": 0.5, "rpm_start": -100.0}, ["rpm_start = -100.0", "between 0 and rpm"]),
    ({"ramp_s": 0.5, "rpm": -1300.0, "rpm_start": 100.0}, ["rpm_start = 100.0", "between 0 and rpm (-1300.0)"]),
    ({"ramp_time": 0.5}, ["unknown key 'ramp_time'", "ramp_s", "rpm_start"]),
])
def test_ramp_keys_are_validated_with_actionable_errors(keys, words):
    with pytest.raises(ValueError) as exc:
        load_scene(mill_scene() | {"rotor": dict(REFERENCE_ROTOR, **keys)})
    for w in words:
        assert w in str(exc.value), (w, str(exc.value))


def test_ramp_keys_are_accepted():
    for keys in ({"ramp_s": 0.0}, {"ramp_s": 0.5}, {"ramp_s": 0.5, "rpm_start": 1300.0},
                 {"ramp_s": 0.5, "rpm": -800.0, "rpm_start": -200.0}):
        rot = rotor_from_dict(load_scene(mill_scene() | {"rotor": dict(REFERENCE_ROTOR, **keys)}).config["rotor"])
        assert rot.speed(1.0) == rot.omega_radps
    rot = rotor_from_dict(dict(REFERENCE_ROTOR, ramp_s=0.5))
    assert rot.speed(0.0) == 0.0 and rot.ramp_s == 0.5  # from rest by default


def test_shipped_ramp_scene_ramps_the_reference_mill_to_1300_rpm():
    import pathlib

    scenes = pathlib.Path(__file__).resolve().parents[1] / "scenes"
    ramp = load_scene(scenes / "reference_mill_ramp.toml")
    ref = load_scene(scenes / "reference_mill.toml")
    rot = rotor_from_dict(ramp.config["rotor"])
    assert rot.ramp_s == 0.5 and rot.speed(0.0) == 0.0
    assert rot.speed(0.5) == pytest.approx(1300.0 * 2 * math.pi / 60.0)
    # otherwise the reference mill
    assert {k: v for k, v in ramp.config.items() if k not in ("rotor", "scene")} == \
        {k: v for k, v in ref.config.items() if k not in ("rotor", "scene")}
