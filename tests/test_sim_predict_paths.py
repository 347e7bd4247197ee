"""The prediction's short paths against the general ones they stand for.

- An inner cell's stencil from the fixed offsets (``cells.stencil_offsets``, read by
  ``engine.predict``) lists the cells that ``engine.stencil`` lists, in the same order, for the
  full stencil and for each layer a crossing brings into reach.
- A face, edge or corner cell of a grid periodic along every axis: its stencil from the offsets
  and shifts of its class (``cells.class_stencil_tables``) lists the cells and shifts that
  ``engine.stencil`` lists, in the same order, and a box run with the tables ends bit for bit
  where one without them (every such cell through ``stencil``) does.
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


@pytest.mark.parametrize("shape", [[5, 6, 7], [3, 4, 3]])
def test_class_tables_list_the_stencils_cells_and_shifts_in_its_order(shape):
    hi = np.array(shape, dtype=float) + 0.5
    gr = cells.make_grid([0.0, 0.0, 0.0], hi, 1.0, [True] * 3, 1)
    assert gr.n.tolist() == shape
    off, shift = cells.class_stencil_tables(gr.n, gr.length)
    sc = _Scratch(np.zeros(27, dtype=np.int64), np.zeros(81))
    seen = set()
    for c in range(gr.head.size):
        k = cells.cell_class(gr.n, *cells.coords(gr.n, c))
        seen.add(k)
        layers = [(-1, 0, 0, 27)] + [(ax, d, 27 + 9 * (2 * ax + (d > 0)), 9) for ax in range(3) for d in (-1, 1)]
        for ax, d, e0, m in layers:
            assert stencil(gr, sc, c, ax, d) == m
            e = 81 * k + e0
            assert np.array_equal(c + off[e:e + m], sc.st_cell[:m]), (c, ax, d)
            assert np.array_equal(shift[3 * e:3 * (e + m)], sc.st_shift[:3 * m]), (c, ax, d)
    assert seen == set(range(27))


def _box_state(use_tables, n=1500, phi=0.3, events=60_000):
    """End state of an elastic periodic box after ``events`` events, its face cells listed by the class
    tables or by ``engine.stencil``."""
    from simulator import engine

    rng = np.random.default_rng(3)
    side = (n * 4.0 / 3.0 * np.pi * R ** 3 / phi) ** (1.0 / 3.0)
    m = int(np.ceil(n ** (1.0 / 3.0)))
    g = (np.arange(m) + 0.5) * side / m
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)[:n]
    vel = rng.normal(0.0, 1.0, (n, 3))
    laws = [ContactLaw.constant(1.0) for _ in range(N_CONTACT)]
    s = System(pos, vel, R, 1e-3, np.zeros(3), np.full(3, side), [True] * 3, [], laws)
    assert s.sched.cls_off.size == 27 * 81
    if not use_tables:
        s.sched = s.sched._replace(cls_off=np.zeros(0, dtype=np.int64), cls_shift=np.zeros(0))
    engine.run_until(s.balls, s.grid, s.sched, s.walls, s.laws, s.rec, np.inf, events)
    return s


def test_class_tables_give_the_stencil_paths_run_bit_for_bit():
    a = _box_state(True)
    b = _box_state(False)
    inner = 0
    n = a.grid.n
    for c in np.asarray(a.grid.cell):
        cx, cy, cz = cells.coords(n, int(c))
        inner += 0 < cx < n[0] - 1 and 0 < cy < n[1] - 1 and 0 < cz < n[2] - 1
    assert inner < 0.9 * a.grid.cell.size  # the face cells were visited
    assert a.rec.cnt[0] > 10_000  # collisions
    assert np.array_equal(a.rec.cnt, b.rec.cnt)
    assert np.array_equal(a.sched.nb_link, b.sched.nb_link)
    assert np.array_equal(a.sched.ev_link, b.sched.ev_link)  # the rows as integers: some slots hold NaN patterns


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


def test_min_image_within_a_quarter_period_is_the_plain_formula(rng):
    from numba import njit

    from simulator.engine import min_image

    @njit
    def images(gr, d):
        out = np.empty_like(d)
        for k in range(d.size):
            out[k] = min_image(gr, k % 3, d[k])
        return out

    gr = cells.make_grid([0.0, 0.0, 0.0], [0.05, 0.06, 0.07], 0.005, [True] * 3, 1)
    ln = np.tile(gr.length, 4000)
    d = rng.uniform(-1.0, 1.0, ln.size) * ln * rng.choice([0.1, 0.25, 0.5, 1.0], ln.size)
    d[:12] = np.tile([0.25, -0.25, 0.2499999999, -0.0], 3) * ln[:12]
    d[12:15] = 0.0
    plain = d - ln * np.floor(d / ln + 0.5)
    got = images(gr, d)
    assert np.array_equal(got, plain)
    assert np.array_equal(np.signbit(got), np.signbit(plain))  # zeros keep their sign
    assert (np.abs(d) < 0.25 * ln).mean() > 0.3 and (np.abs(d) >= 0.25 * ln).mean() > 0.3


@pytest.mark.parametrize("periodic", [True, False], ids=["periodic", "walled"])
def test_crossing_returns_the_new_cells_coordinates(periodic, rng):
    from numba import njit

    from simulator.engine import cross_cell

    @njit
    def cross_all(b, gr, s, walls, rec, idx, out):
        for k in range(idx.size):
            i = idx[k]
            ax, d, cx, cy, cz = cross_cell(b, gr, s, walls, rec, i, s.cross_t[i])
            out[k, 0] = cx
            out[k, 1] = cy
            out[k, 2] = cz
            out[k, 3] = gr.cell[i]

    n = 300
    box = np.array([0.04, 0.05, 0.06])
    pos = rng.uniform(0.0, box, (n, 3))
    vel = rng.normal(0.0, 1.0, (n, 3))
    laws = [ContactLaw.constant(1.0) for _ in range(N_CONTACT)]
    s = System(pos, vel, R, 1e-3, np.zeros(3), box, [periodic] * 3, [], laws)
    idx = np.flatnonzero(np.isfinite(s.sched.cross_t))
    before = s.grid.cell[idx].copy()
    out = np.zeros((idx.size, 4), dtype=np.int64)
    cross_all(s.balls, s.grid, s.sched, s.walls, s.rec, idx, out)
    assert idx.size > n // 2
    assert np.all(out[:, 3] != before)  # every one moved
    for k in range(idx.size):
        assert tuple(out[k, :3]) == cells.coords(s.grid.n, int(out[k, 3])), k
