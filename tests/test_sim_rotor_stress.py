"""Rotor stress runs (slow): fast blades, balls starting in contact with a blade, blades thinner than a ball
radius, and the 30 s reference mill. Each must run without a stall (an event budget per slice), keep every
position and velocity finite, never let a ball into a wall or blade by more than 1e-9 of a radius (checked with
the exact distances of ``simulator.rotor_geometry`` at sampled times, a naive loop over balls and blades), and
keep the energy ledger closed to 1e-9 of the rotor's work."""

import math
import pathlib

import numpy as np
import pytest
from scipy.spatial import cKDTree

from simulator.driver import build_system, simulate
from simulator.kinds import L_MAX_OVERLAP, L_REST, L_WALL_WORK, N_CONTACT, N_RESTS, Contact
from simulator.rotor_geometry import REFERENCE_ROTOR, blade_distance, blade_root_s, hub_distance, rotor_from_dict
from simulator.scene import load_scene

R = 0.0025
RD = 0.065
HALF = 0.075
TOL = 1e-9 * R
ROOT = pathlib.Path(__file__).resolve().parents[1]


def rotor_gap(rotor, pos, t):
    """Exact clearance (m) of each ball centre from the rotor surface at time t: min over hub and blades."""
    d = np.array([hub_distance(rotor, p) for p in pos])
    for k in range(rotor.n_blades):
        d = np.minimum(d, [blade_distance(rotor, k, p, t).distance_m for p in pos])
    return d


def contact_positions(rotor):
    """Ball centres (m) that touch blade features at t = 0: leading and trailing faces, tip face, tip edges, corner.

    The +w face of a blade leads when the rotor turns at omega > 0 (it moves towards +w_hat), so a ball on it
    is pushed at once; one on the -w face is left behind. Centres lie exactly one radius from the feature.
    """
    out = []
    for k in range(rotor.n_blades):
        th = rotor.theta0_rad[k]
        c, s = math.cos(th), math.sin(th)
        hb = rotor.half_thickness_m[k]
        tip = rotor.tip_radius_m[k]
        xl, xh = rotor.x_lo_m[k], rotor.x_hi_m[k]
        xm = 0.5 * (xl + xh)
        s_lo = blade_root_s(hb, rotor.root_radius_m[k])
        q = R / math.sqrt(2.0)
        r3 = R / math.sqrt(3.0)
        local = [
            (xm - 1.2 * R, 0.5 * (s_lo + tip) + R, hb + R),    # leading face
            (xm - 1.2 * R, tip - 1.2 * R, hb + R),             # leading face, near the tip
            (xm, 0.5 * (s_lo + tip) + 2.5 * R, -hb - R),       # trailing face
            (xm - 1.2 * R, tip + R, 0.0),                      # tip face
            (xm + 1.2 * R, tip + q, hb + q),                   # leading tip edge
            (xm + 1.2 * R, tip + q, -hb - q),                  # trailing tip edge
            (xh + r3, tip + r3, hb + r3),                      # leading tip corner
        ]
        for x, sb, wb in local:
            out.append((x, sb * c - wb * s, sb * s + wb * c))
    return np.array(out)


def stress_scene(rpm, thickness, n_free=800, seed=5, duration=0.1, contact=True, e_t=None, **ramp):
    """A reference-like mill with ``n_free`` random balls plus (optionally) balls touching every blade at t = 0.

    ``ramp``: ``ramp_s`` and ``rpm_start`` of the rotor (default: constant speed).
    """
    from simulator import initial
    from simulator.driver import _rotor_clearance

    rotor_tab = dict(REFERENCE_ROTOR, rpm=rpm, thickness_m=thickness, **ramp)
    rotor = rotor_from_dict(rotor_tab)
    rng = np.random.default_rng(seed)
    touch = contact_positions(rotor) if contact else np.zeros((0, 3))
    cand = initial.drum_positions(RD, 2 * HALF, int(n_free * 1.6), R, rng)
    ok = _rotor_clearance(rotor, cand) > R * (1 + 1e-6)
    if len(touch):
        ok &= cKDTree(touch).query(cand)[0] > 2 * R * (1 + 1e-6)
    free = cand[ok][:n_free]
    assert len(free) == n_free
    pos = np.vstack([touch, free])
    vel = np.vstack([np.zeros((len(touch), 3)), initial.random_directions(n_free, 1.0, rng)])
    bb = {"e_n": 0.8}
    if e_t is not None:
        bb["e_t"] = e_t
    sc = {
        "scene": {"type": "mill", "duration_s": duration, "seed": seed},
        "balls": {"radius_m": R, "density_kg_m3": 7800.0, "positions_m": pos.tolist(), "velocities_mps": vel.tolist()},
        "drum": {"radius_m": RD, "length_m": 2 * HALF},
        "rotor": rotor_tab,
        "gravity": {"g_mps2": 9.81},
        "contact": {"ball_ball": bb, "ball_rotor": {"e_n": 0.7}},
        "collapse": {"tc_s": 1.5e-5, "v_rest_mps": 0.005},
    }
    return sc, len(touch)


def run_checked(sc, t_end, n_slices=20, events_per_s=5e8):
    """Run in slices with an event budget each (a stall raises), check finiteness, overlaps and the ledger."""
    scene = load_scene(sc)
    system, _ = build_system(scene)
    rotor = rotor_from_dict(scene.config["rotor"])
    e0 = sum(system.energies())
    t_prev = 0.0
    for t in np.linspace(t_end / n_slices, t_end, n_slices):
        system.run_to(t, max_events=int(events_per_s * (t - t_prev)) + 10_000)
        t_prev = t
        pos, vel = system.snapshot(t, wrap=False)
        assert np.isfinite(pos).all() and np.isfinite(vel).all()
        gap = rotor_gap(rotor, pos, t)
        assert gap.min() > R - TOL, f"ball {int(np.argmin(gap))} inside the rotor by {R - gap.min():.3g} m at t={t}"
        assert np.hypot(pos[:, 1], pos[:, 2]).max() < RD - R + TOL
        assert np.abs(pos[:, 0]).max() < HALF - R + TOL
        d, _ = cKDTree(pos).query(pos, k=2)
        assert d[:, 1].min() > 2 * R - TOL
    led = system.rec.led
    e1 = sum(system.energies())
    work = led[L_WALL_WORK]
    assert work > 0.0
    residual = work - (e1 - e0) - led[:N_CONTACT].sum() - led[L_REST]
    assert abs(residual) < 1e-9 * max(work, abs(e0))
    assert led[L_MAX_OVERLAP] < TOL
    return system


def test_contact_positions_touch_the_blades_exactly():
    # the construction itself, against the exact distance: every centre is one radius from its blade at t = 0
    rotor = rotor_from_dict(dict(REFERENCE_ROTOR, thickness_m=0.002))
    pos = contact_positions(rotor)
    gap = rotor_gap(rotor, pos, 0.0)
    np.testing.assert_allclose(gap, R, rtol=0, atol=1e-12)
    d, _ = cKDTree(pos).query(pos, k=2)
    assert d[:, 1].min() >= 2 * R


@pytest.mark.slow
@pytest.mark.parametrize("rpm, thickness", [(3000.0, 0.005), (1300.0, 0.002), (3000.0, 0.002), (-3000.0, 0.004)],
                         ids=["3000rpm", "thin-1300rpm", "thin-3000rpm", "reverse-3000rpm"])
def test_balls_starting_on_a_blade_are_kicked_off_without_overlap(rpm, thickness):
    sc, n_touch = stress_scene(rpm, thickness)
    system = run_checked(sc, 0.1)
    assert system.rec.cnt[int(Contact.BALL_ROTOR)] > 2 * n_touch


def test_a_slow_blade_pushing_into_a_resting_bed_does_not_stall():
    # 700 balls settle on a slow thin rotor; at t = 0.357 s a blade tip pushes a ball into a chain of
    # balls resting on the drum. Without blade pushes the pushed ball bounced softly off a resting one,
    # was put to rest, and the blade found it again at the same instant: a rest/wake cycle of zero-length
    # events that used up any event budget (1e6 per 0.02 s slice here; a normal slice needs ~1e4)
    sc, _ = stress_scene(120.0, 0.002, n_free=700, seed=4, duration=0.4, contact=False, e_t=0.4)
    sc["output"] = {"events": True}
    system = run_checked(sc, 0.4, n_slices=20, events_per_s=5e7)
    rest = system.rec.cnt[int(N_RESTS)]
    assert rest > 1000 and system.balls.resting.sum() > 0  # the bed does settle: rest stays in use
    # bounded work at one instant: the largest burst of collisions at one time is a chain through the
    # bed (432 measured), not a cycle
    _, burst = np.unique(system.event_log()["t_s"], return_counts=True)
    assert burst.max() < 5 * system.n


@pytest.mark.slow
def test_resting_balls_on_a_slow_thin_rotor_with_spin():
    # friction keeps spin, blades thinner than a ball radius turn slowly through a bed that settles on them
    sc, _ = stress_scene(120.0, 0.002, n_free=1500, duration=0.3, e_t=0.4)
    run_checked(sc, 0.3, n_slices=15)


@pytest.mark.slow
@pytest.mark.parametrize("rpm, ramp, t_end", [(1300.0, {"ramp_s": 2.0}, 0.4),
                                               (3000.0, {"ramp_s": 0.1, "rpm_start": 100.0}, 0.3)],
                         ids=["slow-ramp-from-rest", "100-to-3000rpm-in-0.1s"])
def test_a_rotor_ramping_up_under_a_settling_bed(rpm, ramp, t_end):
    # from rest to 1300 rpm in 2 s: 0 .. 260 rpm in the 0.4 s run, so a bed of ~1000 resting balls
    # settles on blades that barely move and is pushed as they speed up (it stalled at t = 0.28 s
    # while pushed balls could not rest at all, and at 0.22 s and 0.20 s while a push woke
    # resting balls at round-off speeds); and a fast ramp with balls touching every blade
    sc, n_touch = stress_scene(rpm, 0.002, n_free=1500, duration=t_end, e_t=0.4, **ramp)
    system = run_checked(sc, t_end, n_slices=20)
    assert system.rec.cnt[int(Contact.BALL_ROTOR)] > 2 * n_touch
    assert system.rec.cnt[int(N_RESTS)] > 0


@pytest.mark.slow
def test_reference_mill_runs_30_simulated_seconds_without_a_stall(tmp_path):
    # the shipped scene as it is (5000 balls, 1300 rpm), 30 s: 21 min wall at 3.9e5 events/s on 2 busy cores (load ~5)
    res = simulate(ROOT / "scenes" / "reference_mill.toml", tmp_path / "run", duration_s=30.0, progress=False)
    s = res.summary
    e = s["energy"]
    assert s["sim_time_s"] == 30.0
    pos, vel = res.system.snapshot(30.0, wrap=False)
    assert np.isfinite(pos).all() and np.isfinite(vel).all()
    rotor = rotor_from_dict(load_scene(ROOT / "scenes" / "reference_mill.toml").config["rotor"])
    assert rotor_gap(rotor, pos, 30.0).min() > R - TOL
    assert s["max_overlap_m"] < TOL
    assert abs(e["balance_residual_J"]) < 1e-9 * max(e["wall_work_J"], 1e-300)
    assert s["collisions"]["ball_rotor"] > 0


def test_given_mill_positions_inside_a_blade_or_each_other_are_refused():
    sc, n_touch = stress_scene(1300.0, 0.005, n_free=20, duration=0.01)
    build_system(load_scene(sc))  # touching is allowed
    pos = np.array(sc["balls"]["positions_m"])
    inside = pos.copy()
    inside[0] = [inside[0, 0], 0.03, 0.0]  # on blade 0 (theta0 = 0, along +y): inside it
    sc["balls"]["positions_m"] = inside.tolist()
    with pytest.raises(ValueError, match=r"positions_m\[0\].*overlaps the rotor"):
        build_system(load_scene(sc))
    twin = pos.copy()
    twin[n_touch + 1] = twin[n_touch] + [R, 0.0, 0.0]
    sc["balls"]["positions_m"] = twin.tolist()
    with pytest.raises(ValueError, match="the balls overlap"):
        build_system(load_scene(sc))
    out = pos.copy()
    out[n_touch] = [0.0, 0.0, RD - 0.5 * R]
    sc["balls"]["positions_m"] = out.tolist()
    with pytest.raises(ValueError, match="inside the drum"):
        build_system(load_scene(sc))
