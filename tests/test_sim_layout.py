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


def _mapping_of(addr):
    """(start, end, VmFlags) of this process's mapping that holds address ``addr``, from /proc/self/smaps."""
    start = end = None
    with open("/proc/self/smaps") as f:
        for line in f:
            head = line.split(" ", 1)[0]
            if "-" in head and ":" not in head:
                lo, hi = (int(x, 16) for x in head.split("-"))
                start, end = (lo, hi) if lo <= addr < hi else (None, None)
            elif start is not None and line.startswith("VmFlags:"):
                return start, end, line.split()[1:]
    return None


def test_a_large_systems_arrays_lie_in_one_block_advised_for_huge_pages():
    """The event loop's random accesses miss the TLB less in 2 MB pages (transparent huge pages,
    which this kind of kernel gives only to memory advised for them): numpy advises its allocations
    of 4 MB and more, and the engine's buffer is sized and aligned for that."""
    import os

    import pytest

    thp = "/sys/kernel/mm/transparent_hugepage/enabled"
    if not (os.path.exists("/proc/self/smaps") and os.path.exists(thp)) or "[never]" in open(thp).read():
        pytest.skip("no transparent huge pages here")
    rng = np.random.default_rng(0)
    n = 6000
    side = 0.1
    k = int(np.ceil(n ** (1 / 3)))
    g = (np.arange(k) + 0.5) * side / k
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)[:n]
    laws = [ContactLaw.constant(1.0) for _ in range(N_CONTACT)]
    s = System(pos, rng.normal(0.0, 1.0, (n, 3)), 0.0015, 1e-5, [0, 0, 0], [side] * 3, [True] * 3, [], laws)
    base = s.sched.nb_row.ctypes.data
    assert base % (2 << 20) == 0  # the first row block starts the 2 MB aligned buffer
    start, end, flags = _mapping_of(base)
    assert "hg" in flags  # madvise(MADV_HUGEPAGE)
    for a in (s.sched.nb_row, s.sched.ev_row, s.sched.tree_row, s.grid.head, s.sched.nb_pair):
        assert start <= a.ctypes.data and a.ctypes.data + a.nbytes <= end
