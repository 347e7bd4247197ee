"""Ball-rotor contact prediction against exact cases and the brute-force oracle of test_rotor_oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.rotor_geometry import FEATURE_HUB, FeatureKind, feature_kind
from simulator.rotor_predict import (
    OUT_BLADE, OUT_C, OUT_FEATURE, OUT_N, OUT_SEARCHED, OUT_SIZE, OUT_T, STATUS_HIT, STATUS_NONE,
    STATUS_RECHECK, Status, predict_hub, predict_rotor_contact, quartic_first_root)
from simulator.rotor_geometry import rotor_from_dict
from test_rotor_oracle import (
    G, RADIUS, ROTORS, failures, make_flights, rotor_arrays, run_check)

R = RADIUS


def _rotor(name, **changes):
    return rotor_from_dict({**ROTORS[name], **changes})


# --- exact cases ---------------------------------------------------------------------------------

def test_drop_onto_still_face_hits_at_the_exact_time():
    rot = _rotor("still")
    x = 0.5 * (rot.x_lo_m[0] + rot.x_hi_m[0])
    st, out = predict_rotor_contact(rot, [x, 0.03, 0.02], [0.0, 0.0, -1.0], 0.0, 1.0, R, G)
    drop = 0.02 - rot.half_thickness_m[0] - R
    t_c = (-1.0 + math.sqrt(1.0 + 2.0 * G * drop)) / G
    assert st == Status.HIT and out[OUT_BLADE] == 0
    assert feature_kind(out[OUT_FEATURE]) == FeatureKind.FACE
    assert abs(out[OUT_T] - t_c) < 1e-12
    np.testing.assert_allclose(out[OUT_N:OUT_N + 3], [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(out[OUT_C:OUT_C + 3], [x, 0.03, rot.half_thickness_m[0]], atol=1e-12)


@pytest.mark.parametrize("rpm", [300.0, 1300.0, 3000.0, -1300.0])
def test_turning_face_sweeps_into_a_ball_at_rest(rpm):
    """No gravity, ball at rest at polar angle phi: the face w = h_b + R reaches it at a known angle."""
    rot = _rotor("reference_1300rpm", rpm=rpm, blades=1, axial_centers_m=[0.0])
    om = rot.omega_radps
    rho, phi = 0.035, 1.0
    hb = rot.half_thickness_m[0]
    # blade frame w = rho sin(phi - theta); contact when |w| = hb + R on the approaching side
    a = math.asin((hb + R) / rho)
    dtheta = phi - a if om > 0 else phi - 2 * math.pi + a
    t_c = dtheta / om
    assert t_c > 0
    st, out = predict_rotor_contact(rot, [0.0, rho * math.cos(phi), rho * math.sin(phi)], [0, 0, 0],
                                    0.0, 1.0, R, 0.0)
    assert st == Status.HIT
    assert abs(out[OUT_T] - t_c) < 1e-13 + 2e-10 * R / (abs(om) * rho * math.cos(a))
    assert feature_kind(out[OUT_FEATURE]) == FeatureKind.FACE
    # the normal is the blade normal at the contact angle, pointing at the ball
    th = rot.theta0_rad[0] + om * out[OUT_T]
    wn = np.array([0.0, -math.sin(th), math.cos(th)]) * (1 if om > 0 else -1)
    np.testing.assert_allclose(out[OUT_N:OUT_N + 3], wn, atol=1e-9)


def test_search_stops_at_t_hi_and_never_reports_the_past():
    rot = _rotor("still")
    x = 0.5 * (rot.x_lo_m[0] + rot.x_hi_m[0])
    st, out = predict_rotor_contact(rot, [x, 0.03, 0.02], [0.0, 0.0, -1.0], 5.0, 5.0 + 0.005, R, G)
    assert st == Status.NONE
    st, out = predict_rotor_contact(rot, [x, 0.03, 0.02], [0.0, 0.0, -1.0], 5.0, 6.0, R, G)
    assert st == Status.HIT and out[OUT_T] > 5.0
    # a ball that has already passed through the face's level and flies away: nothing
    st, out = predict_rotor_contact(rot, [x, 0.03, 0.02], [0.0, 0.0, 1.0], 0.0, 0.05, R, G)
    assert st == Status.NONE


@pytest.mark.parametrize("name", ["reference_1300rpm", "fast_3000rpm", "thin_1mm_1300rpm"])
def test_logical_state_rule_for_a_ball_touching_a_face(name):
    """Touching (within round-off) and approaching: now. Touching and receding: not now."""
    rot = _rotor(name)
    om = rot.omega_radps
    t0 = 0.0123
    th = rot.theta0_rad[1] + om * t0
    s_hat = np.array([0.0, math.cos(th), math.sin(th)])
    w_hat = np.array([0.0, -math.sin(th), math.cos(th)])
    x = 0.5 * (rot.x_lo_m[1] + rot.x_hi_m[1])
    for dgap in (-1e-12 * R, 0.0, 1e-12 * R):
        p = np.array([x, 0, 0]) + 0.03 * s_hat + (rot.half_thickness_m[1] + R + dgap) * w_hat
        u_face = om * np.cross([1.0, 0, 0], p)  # surface velocity there
        for vn, expect_now in ((-0.5, True), (0.5, False)):
            v = u_face + vn * w_hat
            st, out = predict_rotor_contact(rot, p, v, t0, t0 + 1e-3, R, 0.0)
            if expect_now:
                assert st == Status.HIT and out[OUT_T] == t0 and out[OUT_BLADE] == 1
            else:
                assert st != Status.HIT or out[OUT_T] > t0 + 1e-5


def test_hub_contact_and_tie_break():
    rot = _rotor("still")
    # between blades 0 (at 0 deg) and 1 (at 90 deg) axially: only the hub is in reach
    x = 0.5 * (rot.x_hi_m[0] + rot.x_lo_m[1])
    st, out = predict_rotor_contact(rot, [x, 0.0, 0.03], [0.0, 0.0, -2.0], 0.0, 1.0, R, G)
    dz = 0.03 - rot.hub_radius_m - R
    t_c = (-2.0 + math.sqrt(4.0 + 2.0 * G * dz)) / G
    assert st == Status.HIT and out[OUT_BLADE] == -1 and out[OUT_FEATURE] == FEATURE_HUB
    assert abs(out[OUT_T] - t_c) < 1e-13
    assert out[OUT_SEARCHED] == 0  # both neighbouring blades rejected by the axial range


def test_cheap_rejection_skips_far_balls():
    rot = _rotor("reference_1300rpm")
    st, out = predict_rotor_contact(rot, [0.0, 0.0, 0.064], [0.0, 0.3, 0.0], 0.0, 0.002, R, G)
    assert st == Status.NONE and out[OUT_SEARCHED] == 0  # never within the tip radius + R


# --- the quartic root isolation against dense sampling --------------------------------------------

def test_quartic_first_root_matches_dense_sampling(rng):
    for _ in range(300):
        r = rng.uniform(-1, 1, 4)
        scale = rng.uniform(0.1, 3)
        # quartic with roots r (some maybe complex after a shift)
        c = np.poly(r) * scale
        c[-1] += rng.uniform(-0.3, 0.3) * scale
        c4, c3, c2, c1, c0 = c
        lo, hi = -1.2, 1.2
        t = np.linspace(lo, hi, 200001)
        f = np.polyval(c, t)
        df = np.polyval(np.polyder(c), t)
        for logical in (False, True):
            got = quartic_first_root(c4, c3, c2, c1, c0, lo, hi, logical)
            ok = (f <= 0) & (df < 0) if logical else f <= 0
            if not ok.any():
                assert got == -1.0 or abs(np.polyval(c, got)) < 1e-9
                continue
            first = t[np.argmax(ok)]
            assert got >= lo
            assert got <= first + 2 * (t[1] - t[0])
            # nothing <= 0 (approaching) before the answer, within the sampling step
            before = t < got - 2 * (t[1] - t[0])
            assert not ok[before].any()


# --- the oracle on random flights ---------------------------------------------------------------

def _judge(name, n, seed):
    rotor = rotor_arrays(ROTORS[name])
    flights = make_flights(rotor, n, seed=seed)
    res = run_check(rotor, flights)
    return flights, res, failures(res, flights[2], flights[3])


@pytest.mark.parametrize("name", list(ROTORS))
def test_oracle_agrees_on_random_flights(name):
    """8000 flights per rotor (40,000 in all): random, near the tip, grazing features, touching starts."""
    flights, res, fail = _judge(name, 8000, seed=101)
    assert len(flights[0]) == 8000
    assert {k: len(v) for k, v in fail.items()} == {k: 0 for k in fail}
    hits = res[:, 0] == STATUS_HIT
    assert hits.sum() > 1500  # the flights do test contacts, not only misses
    assert (res[:, 0] == STATUS_RECHECK).sum() <= 2  # rare and conservative
    kinds = flights[4]
    for kind in range(5):
        assert hits[kinds == kind].any()


@pytest.mark.slow
@pytest.mark.parametrize("name", list(ROTORS))
def test_oracle_agrees_on_many_random_flights(name):
    """10^5 flights per rotor (5 * 10^5 in all)."""
    flights, res, fail = _judge(name, 100_000, seed=202)
    assert {k: len(v) for k, v in fail.items()} == {k: 0 for k in fail}
    assert (res[:, 0] == STATUS_RECHECK).mean() < 1e-3


@pytest.mark.slow
def test_late_times_keep_precision():
    """At t ~ 30 s the blade angle is large; contacts must still be exact to round-off."""
    rotor = rotor_arrays(ROTORS["fast_3000rpm"])
    flights = make_flights(rotor, 20000, seed=5, t_offset=30.0)
    assert flights[2].min() > 29.9
    res = run_check(rotor, flights)
    fail = failures(res, flights[2], flights[3])
    assert {k: len(v) for k, v in fail.items()} == {k: 0 for k in fail}


def test_hub_kernel_alone_reports_none_when_receding():
    out = np.zeros(OUT_SIZE)
    r0 = np.array([0.0, 0.0, 0.015 + R])
    assert predict_hub(r0, np.array([0.0, 0.0, 1.0]), 0.0, 0.01, R, 0.0, 0.015, out) == STATUS_NONE
    assert predict_hub(r0, np.array([0.0, 0.0, -1.0]), 0.0, 0.01, R, 0.0, 0.015, out) == STATUS_HIT
    assert out[OUT_T] == 0.0


def test_ball_sliding_along_a_still_tip_face_over_its_edge_is_not_a_contact():
    """A ball touching a still blade's tip face and sliding along it at 5 m/s towards the face's edge:
    its gap rate is round-off (1e-16 of the speed, either sign), and past the edge the gap opens.
    It once came back as a hit at the edge (a rate of -6e-16 m/s counted as approaching), which the
    oracle judges "not approaching". The flight is the one the oracle benchmark found."""
    rotor = rotor_arrays(ROTORS["still"])
    r0 = np.array([[0.012701107868246747, -0.052499999999963486, -0.002475931531860411]])
    v0 = np.array([[0.0022046559691289627, -6.174459158223798e-16, -5.041801819791554]])
    t0 = np.array([0.003151794676133723])
    t_hi = np.array([0.0031843132758536882])
    flights = (r0, v0, t0, t_hi, np.array([2]))
    res = run_check(rotor, flights)
    assert res[0, 8] <= 0.0  # it starts touching (within round-off)
    assert res[0, 0] == STATUS_NONE
    fail = failures(res, t0, t_hi)
    assert {k: len(v) for k, v in fail.items()} == {k: 0 for k in fail}
    # the same ball pressed onto the face by a real (if slow) approach is a contact, now
    v_in = v0.copy()
    v_in[0, 1] = 1e-6  # towards the blade (the tip face's normal here is -y)
    res = run_check(rotor, (r0, v_in, t0, t_hi, np.array([2])))
    assert res[0, 0] == STATUS_HIT and res[0, 1] == t0[0]
