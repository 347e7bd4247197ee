"""Re-labelling the balls in cell order during a run changes no result and keeps the caller's ball ids."""

import numpy as np
import pytest

from simulator import resort
from simulator.driver import build_system
from simulator.kinds import N_CNT, N_LOGGED, Contact
from simulator.scene import load_scene


def _box(resort_events, n=600, phi=0.3):
    sc = load_scene({
        "scene": {"type": "box", "duration_s": 1.0, "seed": 2},
        "balls": {"count": n, "radius_m": 0.0025, "speed_mps": 1.0},
        "box": {"packing_fraction": phi, "periodic": True},
        "collapse": {"tc_s": 0.0},
        "output": {"events": True},
    })
    s, _ = build_system(sc)
    s.resort_events = resort_events
    return s


def _mill(resort_events):
    from test_sim_rotor_mill import mill_scene

    sc = mill_scene(count=300, e_t=0.5)
    sc["output"] = {"events": True}
    s, _ = build_system(load_scene(sc))
    s.resort_events = resort_events
    return s


def _same(a, b):
    for t in (None, a.time + 1e-4):
        pa, va = a.snapshot(t)
        pb, vb = b.snapshot(t)
        np.testing.assert_array_equal(pa, pb)
        np.testing.assert_array_equal(va, vb)
    keep = np.arange(N_CNT) != N_LOGGED  # the log buffer's fill: a re-sort flushes it
    np.testing.assert_array_equal(a.rec.cnt[:N_CNT][keep], b.rec.cnt[:N_CNT][keep])
    np.testing.assert_array_equal(a.rec.led, b.rec.led)
    np.testing.assert_array_equal(a.rec.hist, b.rec.hist)
    la, lb = a.event_log(), b.event_log()
    assert la["t_s"].size > 100
    # the two balls of a collision that both had it as their event at the very same time (a tie:
    # 1 % of the box's collisions) are logged in the order the queue took them, by label
    for lg in (la, lb):
        ball = lg["contact"] == int(Contact.BALL_BALL)
        lo = np.minimum(lg["i"], lg["j"])
        lg["j"] = np.where(ball, np.maximum(lg["i"], lg["j"]), lg["j"])
        lg["i"] = np.where(ball, lo, lg["i"])
    for k in la:
        np.testing.assert_array_equal(la[k], lb[k], err_msg=k)
    assert sum(a.energies()) == pytest.approx(sum(b.energies()), rel=1e-12)


def test_cell_order_is_a_stable_sort_by_cell():
    rng = np.random.default_rng(0)
    cell = rng.integers(0, 50, 1000)
    np.testing.assert_array_equal(resort.cell_order(cell, 50), np.argsort(cell, kind="stable"))


@pytest.mark.parametrize("make", [_box, _mill])
def test_resorted_run_has_the_same_trajectories_counts_ledger_and_log(make):
    a = make(0)
    b = make(97)  # a re-sort every 97 events, mid-chunk
    for t in (0.01, 0.02, 0.03):
        a.run_to(t)
        b.run_to(t)
        _same(a, b)
    assert b._sorted and not np.array_equal(b.ids, np.arange(b.n))  # really re-labelled
    np.testing.assert_array_equal(np.sort(b.ids), np.arange(b.n))
    # the engine's arrays are in the internal labels: ball k is the caller's ball ids[k]
    np.testing.assert_array_equal(a.balls.count[b.ids], b.balls.count)
    # internal labels in cell order right after a re-sort, and every cell list consistent
    b.resort()
    assert np.all(np.diff(b.grid.cell) >= 0)
    for c in np.unique(b.grid.cell)[:50]:
        k = b.grid.head[c]
        listed = []
        while k >= 0:
            listed.append(k)
            k = b.grid.nxt[k]
        np.testing.assert_array_equal(listed, np.flatnonzero(b.grid.cell == c))
    a.run_to(0.04)
    b.run_to(0.04)
    _same(a, b)


def test_resort_events_is_validated_and_off_by_default_in_small_systems():
    from simulator.system import RESORT_MIN_BALLS, ContactLaw, System

    laws = [ContactLaw.constant(1.0) for _ in range(5)]
    args = (np.array([[0.5, 0.5, 0.5]]), np.zeros((1, 3)), 0.001, 1.0, [0, 0, 0], [1, 1, 1], [False] * 3, [], laws)
    assert 1 < RESORT_MIN_BALLS and System(*args).resort_events == 0
    assert System(*args, resort_events=5).resort_events == 5
    with pytest.raises(ValueError, match="resort_events = -1"):
        System(*args, resort_events=-1)
