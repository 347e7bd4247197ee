"""The prediction's short paths against the general ones they stand for.

- An inner cell's stencil from the fixed offsets (``cells.stencil_offsets``, read by
  ``engine.predict``) lists the cells that ``engine.stencil`` lists, in the same order, for the
  full stencil and for each layer a crossing brings into reach.
- The next cell crossing of a ball in straight flight (no gravity), computed with selects in
  ``engine.predict``, is bit for bit the earliest of ``predict.boundary_time`` over the three
  axes, with its axis and direction, in periodic and walled grids and with velocity components
  that are exactly zero.
"""

from typing import NamedTuple

import numpy as np
import pytest

from simulator import cells
from simulator.engine import stencil
from simulator.kinds import N_CONTACT
from simulator.predict import boundary_time
from simulator.system import ContactLaw, System

R = 0.0025


class _Scratch(NamedTuple):
    st_cell: np.ndarray
    st_shift: np.ndarray


@pytest.mark.parametrize("periodic", [True, False], ids=["periodic", "walled"])
def test_inner_offsets_list_the_stencils_cells_in_its_order(periodic):
    gr = cells.make_grid([0.0, 0.0, 0.0], [5.0, 6.0, 7.0], 1.0, [periodic] * 3, 1)
    assert gr.n.tolist() == [5, 6, 7]
    off = cells.stencil_offsets(gr.n)
    sc = _Scratch(np.zeros(27, dtype=np.int64), np.zeros(81))
    inner = 0
    for c in range(gr.head.size):
        cx, cy, cz = cells.coords(gr.n, c)
        if not (0 < cx < 4 and 0 < cy < 5 and 0 < cz < 6):
            continue
        inner += 1
        k = stencil(gr, sc, c, -1, 0)
        assert k == 27
        assert np.array_equal(c + off[:27], sc.st_cell[:27])
        for ax in range(3):
            for d in (-1, 1):
                k = stencil(gr, sc, c, ax, d)
                assert k == 9
                o0 = 27 + 9 * (2 * ax + (d > 0))
                assert np.array_equal(c + off[o0:o0 + 9], sc.st_cell[:9]), (c, ax, d)
    assert inner == 3 * 4 * 5


@pytest.mark.parametrize("periodic", [True, False], ids=["periodic", "walled"])
def test_straight_flight_crossing_is_the_earliest_boundary_time(periodic, rng):
    n = 300
    box = np.array([0.04, 0.05, 0.06])
    pos = rng.uniform(0.0, box, (n, 3))  # overlaps do not matter to crossings
    vel = rng.normal(0.0, 1.0, (n, 3))
    vel[::7, 0] = 0.0  # components exactly zero: that axis is never crossed
    vel[::11, 1] = 0.0
    vel[::13, 2] = 0.0
    vel[::17] = 0.0  # at rest in flight: no crossing at all
    laws = [ContactLaw.constant(1.0) for _ in range(N_CONTACT)]
    s = System(pos, vel, R, 1e-3, np.zeros(3), box, [periodic] * 3, [], laws)  # predicts every ball at t = 0
    gr, sc = s.grid, s.sched
    p, v = s.snapshot()
    never = 0
    for i in range(n):
        c = cells.coords(gr.n, int(gr.cell[i]))
        best, ax_best, d_best = np.inf, -1, 0
        for ax in range(3):
            lo = gr.lo[ax] + c[ax] * gr.width[ax]
            hi = lo + gr.width[ax]
            if not periodic:
                lo = -np.inf if c[ax] == 0 else lo
                hi = np.inf if c[ax] == gr.n[ax] - 1 else hi
            tt, d = boundary_time(p[i, ax], v[i, ax], 0.0, lo, hi)
            if tt < best:
                best, ax_best, d_best = tt, ax, d
        assert sc.cross_t[i] == best, i  # exact, not approximate
        assert sc.cross_ax[i] == ax_best and sc.cross_dir[i] == d_best, i
        never += best == np.inf
    assert never >= n // 17  # the balls at rest (and walled balls heading out of the grid)


def test_unsigned_cell_coordinates_match_cells_coords():
    from simulator.engine import cell_coords

    for n in ([5, 6, 7], [3, 3, 3], [26, 26, 26], [161, 3, 90]):
        n = np.array(n, dtype=np.int64)
        for c in range(0, int(np.prod(n)), max(1, int(np.prod(n)) // 5000)):
            assert cell_coords(n, c) == cells.coords(n, c), (n, c)
        last = int(np.prod(n)) - 1
        assert cell_coords(n, last) == cells.coords(n, last) == tuple(int(k) - 1 for k in n)
