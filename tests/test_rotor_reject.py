"""The cheap rotor rejection made before the search (simulator.rotor_reject): never claims a miss the search
would not return, rejects most balls away from the blades, and leaves a mill's run unchanged."""

import math

import numpy as np
import pytest
from numba import njit

from simulator.driver import build_system
from simulator.kinds import N_CNT, Contact
from simulator.rotor_predict import OUT_SIZE, STATUS_NONE, predict_rotor
from simulator.rotor_reject import TRIG_EPS_MAX, TRIG_STRIDE, blade_trig, rotor_miss
from simulator.scene import load_scene
from tests.test_rotor_oracle import G, KIND_RANDOM, RADIUS, ROTORS, make_flights, rotor_arrays
from tests.test_sim_rotor_mill import mill_scene


@njit  # not cached: the cache would not notice changes in the inlined functions it calls
def _claims(r0s, v0s, t0s, this, kin, hub_r, th0, hb, rr, rt, xlo, xhi, order, out):
    """Per flight (taken in ``order``, one shared angle cache): the claim and the search's status."""
    n = t0s.size
    bl = np.empty((6, th0.size))
    bl[0] = th0
    bl[1] = hb
    bl[2] = rr
    bl[3] = rt
    bl[4] = xlo
    bl[5] = xhi
    trig = np.zeros(TRIG_STRIDE * th0.size)
    res = np.zeros(OUT_SIZE)
    for q in range(n):
        i = order[q]
        r = r0s[i]
        v = v0s[i]
        t0 = t0s[i]
        out[i, 0] = rotor_miss(r[0], r[1], r[2], v[0], v[1], v[2], this[i] - t0, RADIUS, G, kin[0], kin[1],
                               kin[2], t0, hub_r, bl, trig, 0)
        out[i, 1] = predict_rotor(r, v, t0, this[i], RADIUS, G, kin[0], hub_r, th0, hb, rr, rt, xlo, xhi, res,
                                  kin[1], kin[2])


@pytest.mark.parametrize("name", sorted(ROTORS))
def test_a_claimed_miss_is_always_a_search_without_contact(name):
    rotor = rotor_arrays(ROTORS[name])
    r0s, v0s, t0s, this, kinds = make_flights(rotor, 20000, seed=11)
    # long horizons too (a resting ball's search covers a whole turn), where fewer claims hold
    this = np.where(np.arange(t0s.size) % 4 == 0, t0s + 10.0 * (this - t0s), this)
    order = np.random.default_rng(5).permutation(t0s.size)  # times out of order: the cache moves both ways
    out = np.zeros((t0s.size, 2), dtype=np.int64)
    _claims(r0s, v0s, t0s, this, *rotor, order, out)
    claimed = out[:, 0] == 1
    wrong = claimed & (out[:, 1] != STATUS_NONE)
    assert wrong.sum() == 0, f"{wrong.sum()} claimed misses the search contradicts, e.g. flight {np.flatnonzero(wrong)[:3]}"
    # and the rejection is worth making: most random flights that the search finds free are claimed
    free = (kinds == KIND_RANDOM) & (out[:, 1] == STATUS_NONE)
    assert claimed[free].mean() > 0.5
    # flights that start touching a blade are never claimed
    assert not claimed[(out[:, 1] != STATUS_NONE)].any()


def test_cached_blade_angles_give_the_direct_cosine_and_sine():
    rng = np.random.default_rng(2)
    trig = np.zeros(TRIG_STRIDE * 2)
    # small steps both ways, jumps beyond the series' range, and angles far from zero (late in a run)
    steps = np.concatenate([rng.normal(0.0, 0.01, 3000), rng.normal(0.0, 0.3, 300), [0.049, -0.098, 400.0]])
    phi = 1.0 + np.cumsum(rng.permutation(steps))
    err = 0.0
    for k, p in enumerate(phi):
        c, s = _trig_once(trig, TRIG_STRIDE * (k % 2), p)
        err = max(err, abs(c - math.cos(p)), abs(s - math.sin(p)))
    assert err < 4e-16 * (1.0 + np.abs(phi).max())
    assert abs(trig[0] - phi[-2 + (len(phi) % 2)]) <= TRIG_EPS_MAX  # the anchor follows the angle


@njit
def _trig_once(trig, b, p):
    return blade_trig(trig, b, p)


def _run(sc, t_end, cache):
    system, _ = build_system(load_scene(sc))
    if not cache:
        system.walls = system.walls._replace(rot_out=system.walls.rot_out[:2 * OUT_SIZE].copy())
    system.run_to(t_end)
    return system


def test_mill_run_is_the_same_event_for_event_with_and_without_the_rejection():
    sc = mill_scene(count=400, duration=0.05, rpm=300.0)
    a = _run(sc, 0.05, True)
    b = _run(sc, 0.05, False)
    assert a.rec.cnt.size == N_CNT
    assert np.array_equal(a.rec.cnt, b.rec.cnt)
    assert np.array_equal(a.rec.led, b.rec.led)
    assert np.array_equal(a.balls.pos, b.balls.pos) and np.array_equal(a.balls.vel, b.balls.vel)
    assert a.rec.cnt[int(Contact.BALL_ROTOR)] > 0  # the blades were hit
