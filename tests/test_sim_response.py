"""Collision responses against the invariants of physics.md 1.5 and the paper's printed rule (1.4)."""

import numpy as np
import pytest

from simulator.kinds import T_CONSTANT, T_FRICTION, T_PAPER, T_SMOOTH
from simulator.response import ball_ball, ball_wall

M, R, Q = 5e-4, 0.0025, 0.4
I = Q * M * R * R


def random_pair(rng):
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    vel = rng.normal(size=(2, 3))
    spin = rng.normal(size=(2, 3)) * 300.0
    # make them approach along n
    g = vel[0] - vel[1] + np.cross(n, R * (spin[0] + spin[1]))
    if g @ n > 0:
        vel[0] -= 2 * (g @ n) * n
    return n, vel, spin


def contact_velocity(vel, spin, n):
    return vel[0] - vel[1] + np.cross(n, R * (spin[0] + spin[1]))


def energy(vel, spin):
    return 0.5 * M * np.sum(vel**2) + 0.5 * I * np.sum(spin**2)


@pytest.mark.parametrize("mode, tprm", [(T_CONSTANT, [0.3]), (T_CONSTANT, [-1.0]), (T_CONSTANT, [1.0]),
                                        (T_FRICTION, [0.2, 0.4]), (T_FRICTION, [5.0, 0.4])])
def test_consistent_ball_ball_invariants(rng, mode, tprm):
    tp = np.array(tprm + [0.0] * (3 - len(tprm)))
    for _ in range(200):
        n, vel, spin = random_pair(rng)
        e_n = rng.uniform(0.3, 1.0)
        g0 = contact_velocity(vel, spin, n)
        p0 = vel.sum(0) * M
        # angular momentum about the origin with the balls at +-R n
        r = np.array([R * n, -R * n])
        l0 = M * np.cross(r, vel).sum(0) + I * spin.sum(0)
        e0 = energy(vel, spin)
        v1, s1 = vel.copy(), spin.copy()
        gn, gt, d, jn = ball_ball(v1, s1, 0, 1, *n, e_n, mode, tp, M, R, Q)
        g1 = contact_velocity(v1, s1, n)
        assert g1 @ n == pytest.approx(-e_n * (g0 @ n), rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(v1.sum(0) * M, p0, atol=1e-15)
        np.testing.assert_allclose(M * np.cross(r, v1).sum(0) + I * s1.sum(0), l0, atol=1e-17)
        assert energy(v1, s1) == pytest.approx(e0 - d, rel=1e-12, abs=1e-18)
        assert d >= -1e-18
        gt0 = g0 - (g0 @ n) * n
        gt1 = g1 - (g1 @ n) * n
        if mode == T_CONSTANT:
            np.testing.assert_allclose(gt1, -tp[0] * gt0, atol=1e-10)
        else:  # friction: |J_t| <= mu |J_n|
            jt = M * (v1[0] - vel[0]) - (M * (v1[0] - vel[0]) @ n) * n
            assert np.linalg.norm(jt) <= tp[0] * abs(jn) * (1 + 1e-9)


def test_smooth_spheres_leave_spins_alone(rng):
    n, vel, spin = random_pair(rng)
    s1 = spin.copy()
    ball_ball(vel, s1, 0, 1, *n, 0.9, T_CONSTANT, np.array([-1.0, 0, 0]), M, R, Q)
    np.testing.assert_allclose(s1, spin, rtol=1e-14)


def test_paper_rule_is_the_printed_equations(rng):
    for _ in range(50):
        n, vel, spin = random_pair(rng)
        e_n, e_t = 0.8, rng.uniform(-1, 1)
        gn = (vel[0] - vel[1]) @ n
        gt = contact_velocity(vel, spin, n) - gn * n
        v1, s1 = vel.copy(), spin.copy()
        _, _, d, _ = ball_ball(v1, s1, 0, 1, *n, e_n, T_PAPER, np.array([e_t, 0, 0]), M, R, Q)
        k = 0.5 * ((e_n + 1) * gn * n + (1 - e_t) * gt)
        np.testing.assert_allclose(v1[0], vel[0] - k, atol=1e-12)
        np.testing.assert_allclose(v1[1], vel[1] + k, atol=1e-12)
        np.testing.assert_allclose(s1[0], spin[0] + (1 - e_t) * np.cross(n, gt) / (2 * R), atol=1e-9)
        assert energy(v1, s1) == pytest.approx(energy(vel, spin) - d, rel=1e-12)


def test_wall_response_and_moving_wall_work(rng):
    for mode, tp in [(T_SMOOTH, [0.0]), (T_CONSTANT, [0.5]), (T_FRICTION, [0.3, 0.4])]:
        n = np.array([0.0, 0.0, 1.0])
        vel = np.array([[0.3, -0.2, -1.0]])
        spin = np.array([[10.0, 5.0, -3.0]])
        u = np.array([0.5, 0.1, 0.0])  # the surface moves (a rotor would)
        e0 = energy(vel, spin)
        v1, s1 = vel.copy(), spin.copy()
        gn, gt, d, w = ball_wall(v1, s1, 0, *n, *u, 0.7, mode, np.array(tp + [0.0] * (3 - len(tp))), M, R, Q)
        assert gn == pytest.approx(1.0)
        e1 = 0.5 * M * np.sum(v1**2) + (0.5 * I * np.sum(s1**2) if mode != T_SMOOTH else 0.5 * I * np.sum(spin**2))
        assert e1 - e0 == pytest.approx(w - d, rel=1e-12, abs=1e-18)
        assert (v1[0] - u) @ n == pytest.approx(0.7, rel=1e-12)
