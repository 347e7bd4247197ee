"""Ball against the driven rotor surface: restitution, energy ledger, angular momentum, rotor work."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.rotor_response import (
    RESP_D, RESP_GN, RESP_J, RESP_TORQUE, RESP_V, RESP_W, RESP_WORK, beta_from_friction,
    contact_velocity, respond)

R = 0.0025
M = 7800.0 * 4.0 / 3.0 * math.pi * R ** 3
I = 0.4 * M * R * R


def _naive_contact_velocity(v, w, n, rc, om):
    u = np.cross([om, 0.0, 0.0], rc)
    g = v + R * np.cross(n, w) - u
    gn = g @ n
    return gn, g - gn * n, u


def _random_contact(rng, om):
    """A random ball state and contact geometry that is approaching the rotor surface."""
    while True:
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        rc = rng.uniform(-0.05, 0.05, 3)
        v = rng.normal(scale=5.0, size=3)
        w = rng.normal(scale=2000.0, size=3)
        gn, gt, u = _naive_contact_velocity(v, w, n, rc, om)
        if gn < -1e-3:
            return v, w, n, rc


def _energy(v, w):
    return 0.5 * M * v @ v + 0.5 * I * w @ w


@pytest.mark.parametrize("e_n", [0.0, 0.5, 0.9, 1.0])
def test_ball_at_rest_hit_by_a_face_leaves_with_one_plus_e_times_face_speed(e_n):
    om = 136.0
    rc = np.array([0.01, 0.0, 0.03])  # face normal +y there, moving with u = Omega x rc
    n = np.array([0.0, -1.0, 0.0])  # from the face towards the ball (the face moves towards -y)
    u = np.cross([om, 0, 0], rc)
    ok, out = respond(np.zeros(3), np.zeros(3), R, M, n, rc, om, e_n, -1.0)
    assert ok
    u_n = u @ n  # the face approaches the ball with normal speed u_n > 0
    assert u_n > 0
    np.testing.assert_allclose(out[RESP_V:RESP_V + 3] @ n, (1.0 + e_n) * u_n, rtol=1e-14)
    np.testing.assert_allclose(out[RESP_W:RESP_W + 3], 0.0)  # smooth: no spin


@pytest.mark.parametrize("om", [0.0, 136.0, -314.0])
def test_random_impacts_obey_ledger_restitution_and_angular_momentum(rng, om):
    for _ in range(500):
        v, w, n, rc = _random_contact(rng, om)
        e_n = rng.uniform(0, 1)
        beta = rng.uniform(-1, 1)
        ok, out = respond(v, w, R, M, n, rc, om, e_n, beta)
        assert ok
        v2, w2, J = out[RESP_V:RESP_V + 3], out[RESP_W:RESP_W + 3], out[RESP_J:RESP_J + 3]
        gn, gt, u = _naive_contact_velocity(v, w, n, rc, om)
        gn2, gt2, _ = _naive_contact_velocity(v2, w2, n, rc, om)
        assert out[RESP_GN] == pytest.approx(gn, rel=1e-12)
        # restitution laws
        assert gn2 == pytest.approx(-e_n * gn, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(gt2, -beta * gt, rtol=1e-9, atol=1e-11)
        # energy ledger: Delta E_ball = W - D with W = J . u_w, D >= 0
        scale = _energy(v, w) + _energy(v2, w2) + abs(out[RESP_WORK])
        assert _energy(v2, w2) - _energy(v, w) == pytest.approx(
            out[RESP_WORK] - out[RESP_D], abs=1e-12 * scale)
        assert out[RESP_D] >= 0.0
        assert out[RESP_WORK] == pytest.approx(J @ u, rel=1e-12, abs=1e-18)
        # angular momentum of the ball about the contact point is unchanged
        r = rc + R * n
        L1 = M * np.cross(r - rc, v) + I * w
        L2 = M * np.cross(r - rc, v2) + I * w2
        np.testing.assert_allclose(L2, L1, atol=1e-12 * (np.abs(L1).max() + np.abs(L2).max()))
        # the rotor's torque impulse times Omega is minus the work on the ball
        assert om * out[RESP_TORQUE] == pytest.approx(-out[RESP_WORK], rel=1e-9, abs=1e-15)


def test_receding_ball_is_left_alone():
    n = np.array([0.0, 0.0, 1.0])
    ok, out = respond(np.array([0.0, 0.0, 1.0]), np.zeros(3), R, M, n, np.array([0, 0.02, 0.0]),
                      0.0, 0.9, 0.0)
    assert not ok and out[RESP_D] == 0.0 and out[RESP_WORK] == 0.0
    np.testing.assert_array_equal(out[RESP_V:RESP_V + 3], [0.0, 0.0, 1.0])


def test_elastic_smooth_impact_on_a_still_rotor_dissipates_nothing():
    """e_n = 1, beta = -1 on a still rotor: no dissipation, no work."""
    rng = np.random.default_rng(9)
    for _ in range(100):
        v, w, n, rc = _random_contact(rng, 0.0)
        ok, out = respond(v, w, R, M, n, rc, 0.0, 1.0, -1.0)
        assert out[RESP_D] == pytest.approx(0.0, abs=1e-18)
        assert _energy(out[RESP_V:RESP_V + 3], out[RESP_W:RESP_W + 3]) == pytest.approx(_energy(v, w),
                                                                                          rel=1e-12)


def test_friction_model_sticks_or_slides_with_coulomb_limit(rng):
    om = 136.0
    for _ in range(300):
        v, w, n, rc = _random_contact(rng, om)
        e_n, mu, beta0 = 0.8, rng.uniform(0.05, 0.4), rng.uniform(0.0, 0.5)
        gn, gtx, gty, gtz = contact_velocity(v, w, R, n, rc, om)
        gt = math.sqrt(gtx * gtx + gty * gty + gtz * gtz)
        beta = beta_from_friction(gn, gt, e_n, mu, beta0)
        ok, out = respond(v, w, R, M, n, rc, om, e_n, beta)
        J = out[RESP_J:RESP_J + 3]
        jn = J @ n
        jt = np.linalg.norm(J - jn * n)
        assert jt <= mu * jn * (1 + 1e-9) + 1e-15
        sticking = (1 + beta0) * gt <= mu * (1 + e_n) * 3.5 * abs(gn)
        if sticking:
            assert beta == beta0
        else:
            assert jt == pytest.approx(mu * jn, rel=1e-9)
