"""Every collision the event loop processes is the earliest one of the whole system.

The loop is stepped one event at a time; after each collision an O(N^2)
brute-force search over all pairs (nearest periodic image, approaching pairs
only) of the snapshot predicts the next collision, and the loop's next booked
collision must be that pair at that time. Thousands of collisions on a dense
small box exercise cell crossings, partial re-predictions and stale events.
"""

import numpy as np
import pytest

from simulator.engine import run_until
from simulator.initial import box_positions, random_directions
from simulator.kinds import C_BALL_BALL, N_CONTACT, N_CROSS, N_LOGGED, N_STALE, S_MAX_EVENTS, Contact, WallKind
from simulator.system import ContactLaw, System

R = 0.0025


def brute_next(pos, vel, box, periodic, sigma):
    """(dt, i, j) of the earliest approaching contact among all pairs (or walls: index -1 - wall)."""
    n = len(pos)
    iu, ju = np.triu_indices(n, 1)
    d = pos[iu] - pos[ju]
    if periodic:
        d -= box * np.round(d / box)
    v = vel[iu] - vel[ju]
    b = (d * v).sum(1)
    a = (v * v).sum(1)
    c = (d * d).sum(1) - sigma * sigma
    disc = b * b - a * c
    ok = (b < 0) & (disc >= 0)
    t = np.full(b.shape, np.inf)
    t[ok] = np.maximum(c[ok] / (-b[ok] + np.sqrt(disc[ok])), 0.0)
    k = int(np.argmin(t))
    best = (t[k], int(iu[k]), int(ju[k]))
    if not periodic:
        for ax in range(3):
            for side in (0, 1):
                gap = pos[:, ax] - sigma / 2 if side == 0 else box[ax] - sigma / 2 - pos[:, ax]
                rate = vel[:, ax] if side == 0 else -vel[:, ax]
                tw = np.where(rate < 0, np.maximum(gap, 0.0) / np.where(rate < 0, -rate, 1.0), np.inf)
                m = int(np.argmin(tw))
                if tw[m] < best[0]:
                    best = (tw[m], m, -1)
    return best


@pytest.mark.parametrize("periodic,cell_width", [(True, None), (False, None), (True, 1.6), (False, 1.3)],
                         ids=["periodic", "walled", "periodic-wide-cells", "walled-wide-cells"])
def test_every_collision_is_the_earliest_of_the_system(periodic, cell_width, rng):
    n = 120
    phi = 0.3 if periodic else 0.2
    box = np.full(3, (n * 4.0 / 3.0 * np.pi * R**3 / phi) ** (1.0 / 3.0))
    pos = box_positions(box, [periodic] * 3, n, R, rng)
    vel = random_directions(n, 1.0, rng) * rng.uniform(0.2, 2.0, size=(n, 1))
    # walls n . r >= d on both faces of each axis (none in the periodic box)
    walls = [(WallKind.PLANE, Contact.BALL_WALL, tuple(sgn * np.eye(3)[ax]) + (0.0 if sgn > 0 else -box[ax],))
             for ax in range(3) for sgn in (1.0, -1.0)] if not periodic else []
    laws = [ContactLaw.constant(0.95) for _ in range(N_CONTACT)]
    s = System(pos, vel, R, 1e-3, np.zeros(3), box, [periodic] * 3, walls, laws, log_capacity=10,
               cell_width_factor=cell_width)
    args = (s.balls, s.grid, s.sched, s.walls, s.laws, s.rec)
    cnt = s.rec.cnt
    t_prev = 0.0
    for checked in range(2000):
        p, v = s.snapshot(t_prev)
        dt, i_ref, j_ref = brute_next(p, v, box, periodic, 2 * R)
        booked = int(cnt[:N_CONTACT].sum())
        while int(cnt[:N_CONTACT].sum()) == booked:
            t_ev = float(s.sched.tree_t[1])
            assert run_until(*args, np.inf, 1, None) == S_MAX_EVENTS  # one event, none in the past, no NaN
        assert t_ev == pytest.approx(t_prev + dt, rel=1e-9, abs=1e-15), checked
        k = int(cnt[N_LOGGED]) - 1
        if j_ref >= 0:
            assert s.rec.log_c[k] == C_BALL_BALL, checked
            assert {int(s.rec.log_i[k]), int(s.rec.log_j[k])} == {i_ref, j_ref}, checked
        else:
            assert s.rec.log_c[k] == Contact.BALL_WALL and s.rec.log_i[k] == i_ref, checked
        cnt[N_LOGGED] = 0
        t_prev = t_ev
    # the other event kinds were exercised (wider cells: fewer crossings)
    assert cnt[N_CROSS] > (500 if cell_width is None else 250) and cnt[N_STALE] > 10
