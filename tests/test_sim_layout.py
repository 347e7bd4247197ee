"""Every system hands the event loop the same array types, so it is compiled once.

A one-ball system (a drop test) has one-row views of the interleaved per-ball rows, which numpy
flags as contiguous; typed as such they would make numba compile the whole event loop again.
"""

import numpy as np
from numba import typeof

from simulator.kinds import N_CONTACT
from simulator.system import ContactLaw, System


def _system(n):
    side = 0.05
    pos = np.column_stack([np.linspace(0.01, 0.04, n), np.full(n, 0.025), np.full(n, 0.025)])
    vel = np.tile([0.0, 0.0, -1.0], (n, 1))
    laws = [ContactLaw.constant(0.9) for _ in range(N_CONTACT)]
    return System(pos, vel, 0.001, 1e-5, [0, 0, 0], [side] * 3, [True, True, False], [], laws, g=9.81)


def test_one_ball_and_many_balls_type_alike():
    one, many = _system(1), _system(5)
    assert one.balls.pos.flags.c_contiguous  # numpy's view of one row: what the typing must override
    for a, b in ((one.balls, many.balls), (one.grid, many.grid), (one.sched, many.sched)):
        assert typeof(a) == typeof(b)
    assert typeof(many.balls.pos).layout == "A"


def test_a_one_ball_system_still_runs_right():
    s = _system(1)
    s.run_to(0.005)
    pos, vel = s.snapshot()
    # free fall from rest at -1 m/s (no floor reached in 5 ms: the ball starts 23 mm above z = 0)
    assert np.allclose(vel[0], [0.0, 0.0, -1.0 - 9.81 * 0.005], rtol=0, atol=1e-12)
    assert np.allclose(pos[0, 2], 0.025 - 0.005 - 0.5 * 9.81 * 0.005**2, rtol=0, atol=1e-12)
