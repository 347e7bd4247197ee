"""Cell lists of any width factor against a brute-force neighbour search.

Every pair of balls closer than a cell width (>= one diameter; nearest periodic image) must be found by the
engine's 27-cell stencil of either ball, with the periodic shift that gives that image; every
cell list must hold exactly the balls whose cell it is; a factor below 1 is refused by name.
"""

import numpy as np
import pytest

from simulator import cells
from simulator.engine import stencil
from simulator.kinds import N_CONTACT
from simulator.system import ContactLaw, System

R = 0.0025


def _system(n, phi, periodic, factor, rng):
    box = np.full(3, (n * 4.0 / 3.0 * np.pi * R**3 / phi) ** (1.0 / 3.0))
    pos = rng.uniform(0.0, box, (n, 3))  # overlaps allowed: the lists do not care, and close pairs abound
    laws = [ContactLaw.constant(1.0) for _ in range(N_CONTACT)]
    vel = rng.normal(0.0, 1.0, (n, 3))
    return System(pos, vel, R, 1e-3, np.zeros(3), box, [periodic] * 3, [], laws, cell_width_factor=factor), box


def _close_pairs(pos, box, periodic, dist):
    """{(i, j): separation pos[j] - pos[i] at the nearest image} of every pair closer than ``dist``."""
    iu, ju = np.triu_indices(len(pos), 1)
    d = pos[ju] - pos[iu]
    if periodic:
        d -= box * np.round(d / box)
    near = (d * d).sum(1) < dist * dist
    out = {}
    for i, j, dd in zip(iu[near], ju[near], d[near]):
        out[(int(i), int(j))] = dd
        out[(int(j), int(i))] = -dd
    return out


@pytest.mark.parametrize("factor", [1.0, 1.25, 1.5, 2.0, 3.5])
@pytest.mark.parametrize("periodic", [True, False], ids=["periodic", "walled"])
def test_stencil_finds_every_close_pair_with_its_image(factor, periodic, rng):
    n = 400
    s, box = _system(n, 0.3, periodic, factor, rng)
    gr, sc = s.grid, s.sched
    pos, _ = s.snapshot()
    # cells at least the factor wide, unless a periodic axis had to keep 3 cells
    assert np.all((gr.width >= factor * 2 * R * (1 - 1e-12)) | ((gr.n == 3) & (gr.periodic == 1)))
    assert np.all(gr.width >= 2 * R)
    # each list holds exactly the balls of its cell, and each ball's cell holds its centre
    for c in range(gr.head.size):
        members = []
        j = gr.head[c]
        while j >= 0:
            members.append(int(j))
            j = gr.nxt[j]
        assert sorted(members) == sorted(np.flatnonzero(np.asarray(gr.cell) == c).tolist())
    cc = np.floor((pos - gr.lo) / gr.width).astype(np.int64).clip(0, gr.n - 1)
    idx = np.asarray(gr.cell)
    assert np.array_equal(cells.index_of(gr.n, cc[:, 0], cc[:, 1], cc[:, 2]), idx)
    # every pair closer than the narrowest cell (>= a diameter): the stencil's promise
    want = _close_pairs(pos, box, periodic, 0.999 * gr.width.min())
    assert len(want) > 1000
    found = {}
    for i in range(n):
        k = stencil(gr, sc, int(gr.cell[i]), -1, 0)
        assert len(set(sc.st_cell[:k].tolist())) == k  # no cell listed twice
        for kc in range(k):
            j = gr.head[sc.st_cell[kc]]
            while j >= 0:
                if j != i:
                    found[(i, int(j))] = pos[j] + sc.st_shift[3 * kc:3 * kc + 3] - pos[i]
                j = gr.nxt[j]
    for pair, d in want.items():
        assert pair in found, (factor, pair)
        assert np.allclose(found[pair], d, rtol=0, atol=1e-12), (factor, pair)


def test_a_small_periodic_box_keeps_three_cells_per_axis():
    g = cells.make_grid([0, 0, 0], [0.05, 0.05, 0.05], 0.01, [True, True, False], 10, width_factor=2.0)
    assert g.n.tolist() == [3, 3, 2]  # periodic: 3 cells of 1.67 diameters; walled: 2 of 2.5
    g = cells.make_grid([0, 0, 0], [0.05, 0.05, 0.05], 0.01, [True, True, True], 10, width_factor=1.0)
    assert g.n.tolist() == [5, 5, 5]


@pytest.mark.parametrize("bad", [0.99, 0.5, 0.0, -1.0, float("nan")])
def test_a_width_below_one_diameter_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="width_factor"):
        cells.make_grid([0, 0, 0], [0.1, 0.1, 0.1], 0.01, [True] * 3, 10, width_factor=bad)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="width_factor"):
        _system(50, 0.1, True, bad, rng)

