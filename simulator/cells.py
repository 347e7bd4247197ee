"""Cell lists: a regular grid of cells at least one ball diameter wide (or a given factor wider).

Contract: ball ``i`` is listed in cell ``cell[i]`` (doubly linked list:
``head[c]``, ``nxt[i]``, ``prv[i]``, -1 = none). Two balls can only touch if
their cells are neighbours (27-cell stencil), so a prediction looks at those
cells only. Along a periodic axis the grid has at least 3 cells and a ball in
a wrapped neighbour cell is seen through its periodic image (shift of one box
length). Along a non-periodic axis the outermost cells are open to infinity,
so a ball that leaves the grid's span never crosses into nothing.

The grid itself is plain data (``lo``, ``width``, ``n``, ``periodic``,
``length``), set up by :func:`make_grid`.

Why a linked list and not per-cell slots: a neighbour's flight (position,
velocity, time, next ball, counter) is one 64-byte row of ``Sched.nb_row``, and
the periodic re-sort (``resort``) numbers the balls in cell order, so the rows
of a stencil's balls already lie in a few neighbouring lines of a dense block.
Cells holding copies of their balls' rows in a fixed number of slots (with the
list as the path for a fuller cell) spread the same rows over every empty cell
too. Measured on equilibrated elastic boxes, the stencil gather and pair test
alone (27 cells, inner cells, balls in random order, CPU ns per prediction,
median of 30 alternating rounds, load 2.0-2.6): packing 0.3, N = 1e4: list 278;
two slots per cell, branch-free gather 359 (paired ratio 1.28, faster in 5/30);
two slots, a loop per cell's count 502 (1.80); ball labels in 3 slots per cell
instead of ``head`` / ``nxt`` 382 (1.38). Packing 0.1, N = 1e4: list 158, slots
266 (1.69); packing 0.3, N = 1e5: list 379, slots 570 (1.44); N = 1e3, all of
it in cache: list 207, slots 231 (1.20). Even a list of each ball's stencil
balls known in advance (no cells at all, its upkeep not counted) gives 229
(0.82) at N = 1e4 and 480 (1.27) at 1e5: the cell walk itself is about 50 ns
of a full prediction (~330 ns with its crossing and queue update).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class Grid(NamedTuple):
    """Cell grid and the lists of balls per cell."""

    lo: np.ndarray  #: (3,) lower corner of the grid, m
    width: np.ndarray  #: (3,) cell width per axis, m (>= ball diameter)
    n: np.ndarray  #: (3,) int64 cells per axis
    periodic: np.ndarray  #: (3,) int64, 1 = periodic axis
    length: np.ndarray  #: (3,) span n * width, m (the period along periodic axes)
    head: np.ndarray  #: (n0 n1 n2,) int32 first ball per cell (4 bytes: half the lines of 8, see make_grid)
    nxt: np.ndarray  #: (N,) int32 next ball in the same cell
    prv: np.ndarray  #: (N,) int32 previous ball in the same cell
    cell: np.ndarray  #: (N,) int64 cell of each ball


def make_grid(lo, hi, diameter, periodic, n_balls, max_cells=4_000_000, width_factor=1.0):
    """Grid over the box ``[lo, hi]`` with cells >= ``width_factor * diameter``.

    Parameters
    ----------
    lo, hi : array_like, shape (3,)
        Span of the grid, m. Along periodic axes this is the periodic box.
    diameter : float
        Ball diameter, m.
    periodic : array_like, shape (3,), bool
        Periodic axes.
    n_balls : int
        Number of balls.
    max_cells : int
        Upper bound on the number of cells (memory); cells grow to respect it.
    width_factor : float
        Smallest cell width in ball diameters, >= 1. Wider cells mean fewer cells and
        crossings but more balls per stencil. Along a periodic axis too short for 3 cells of
        this width the cells are narrowed to 3 per axis (never below one diameter).

    Returns
    -------
    Grid

    Raises
    ------
    ValueError
        If ``width_factor`` < 1 (two balls in cells that are not neighbours could touch) or a
        periodic edge is shorter than 3 diameters.
    """
    width_factor = float(width_factor)
    if not width_factor >= 1.0:
        raise ValueError(
            f"cell width_factor = {width_factor:g}: must be >= 1 (cells at least one ball diameter wide)"
        )
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    span = hi - lo
    per = np.asarray(periodic, dtype=np.int64)
    n = np.maximum(np.floor(span / (width_factor * diameter)).astype(np.int64), 1)
    # a periodic axis keeps 3 cells where 3 one-diameter cells fit (no change at width_factor 1)
    n = np.where(per != 0, np.maximum(n, np.minimum(np.floor(span / diameter).astype(np.int64), 3)), n)
    while np.prod(n) > max_cells:
        n = np.maximum(n * 4 // 5, 1)
    for ax in range(3):
        if per[ax] and n[ax] < 3:
            raise ValueError(
                f"periodic box edge {span[ax]:g} m along axis {'xyz'[ax]}: must be at least "
                f"3 ball diameters ({3 * diameter:g} m)"
            )
    width = span / n
    return Grid(
        lo=lo,
        width=width,
        n=n,
        periodic=per,
        length=width * n,
        # ball labels in 4 bytes: the heads of a sparse box are a large array read at random
        # (N = 1e5 at packing 0.1: 5.2e5 cells, 2 MB instead of 4), and three cells of a stencil
        # row share one line more often
        head=np.full(int(np.prod(n)), -1, dtype=np.int32),
        nxt=np.full(n_balls, -1, dtype=np.int32),
        prv=np.full(n_balls, -1, dtype=np.int32),
        cell=np.full(n_balls, -1, dtype=np.int64),
    )


#: Cell width factor (diameters) used when none is asked for: 1.0, for every size and packing.
#:
#: Wider cells trade cell crossings (events) for pair tests. Elastic periodic box, each
#: width its own copy of one equilibrated box, CPU ns per ball-ball collision, median of 12
#: alternating chunks of 2e5 collisions (``benchmarks/_sim_knob_ab.py --knob cell_width``,
#: load 3-5), for widths 1 / 1.25 / 1.5 / 2 diameters:
#:
#: - packing 0.1, N = 1e4: 1907 / 1903 / 2324 / 3322 (events per collision 3.80 / 3.27 /
#:   2.94 / 2.55; balls per 27-cell stencil 5.8 / 11.5 / 20 / 47);
#: - packing 0.1, N = 1e5: 3346 / 3458 / 3660 (18 chunks; 2 gave 5339);
#: - packing 0.3, N = 1e4: 1193 / 1849 / 2446 / 5266; N = 1e5: 2652 / 3427 / 4652 / 8583.
#:
#: A fit of those rows, cost = a events + b pair tests: a ~ 420 ns per event and b ~ 18 ns
#: per pair test at N = 1e4, 750 and 27 ns at 1e5. The crossings a wider cell saves cost
#: about what its extra pair tests do at packing 0.1 (optimum near 1.1-1.2, within 2 % of
#: 1.0), and far less at 0.3 (0.47 crossings per collision), so no factor helps. Checked at
#: that optimum, N = 1e5 packing 0.1, 18 rounds (load 3.9-4.4): chunk time paired with width 1
#: in the same round, median ratio 1.006 at 1.15 (quartiles 0.977-1.028), 1.027 at 1.25.
DEFAULT_WIDTH_FACTOR = 1.0


def stencil_offsets(n):
    """Linear index offsets of the 27 neighbour cells of a cell away from the grid's faces.

    Parameters
    ----------
    n : array_like, shape (3,)
        Cells per axis.

    Returns
    -------
    ndarray, shape (81,), int64
        The 27 offsets for ``ox``, ``oy``, ``oz`` in -1, 0, 1 (``oz`` fastest), then, for each
        axis ``a`` and direction ``d`` = -1, +1, the 9 offsets with offset ``d`` along ``a`` at
        ``27 + 9 (2 a + (d > 0))``, in the same order.
    """
    n1, n2 = int(n[1]), int(n[2])
    full = [(ox, oy, oz) for ox in (-1, 0, 1) for oy in (-1, 0, 1) for oz in (-1, 0, 1)]
    out = [(ox * n1 + oy) * n2 + oz for ox, oy, oz in full]
    for ax in range(3):
        for d in (-1, 1):
            out += [(o[0] * n1 + o[1]) * n2 + o[2] for o in full if o[ax] == d]
    return np.array(out, dtype=np.int64)


def cell_class(n, cx, cy, cz):
    """Class of a cell by where it lies along each axis (0: first, 2: last, 1: between): 9 kx + 3 ky + kz.

    Along an axis of at least 3 cells the first and the last cell are distinct; class 13 is an
    inner cell.
    """
    k = [0 if c == 0 else (2 if c == int(m) - 1 else 1) for c, m in zip((cx, cy, cz), n)]
    return (k[0] * 3 + k[1]) * 3 + k[2]


def class_stencil_tables(n, length):
    """Per cell class, the linear index offsets and periodic image shifts of a fully periodic grid's stencil.

    In a grid periodic along every axis (each with at least 3 cells), the neighbours of a cell
    on a face, edge or corner are its index plus offsets fixed by its class (:func:`cell_class`):
    along an axis where the cell is first, the cell before is the last one (offset ``n - 1``
    along that axis, its balls seen shifted by ``-length``), and where it is last, the cell after
    is the first one (offset ``-(n - 1)``, shift ``+length``). Entry ``81 k + e`` holds class
    ``k``'s entry ``e`` in the layout of :func:`stencil_offsets` (the 27 cells, then the 9 of each
    layer), which is ``engine.stencil``'s order.

    Parameters
    ----------
    n : array_like, shape (3,)
        Cells per axis (each >= 3).
    length : array_like, shape (3,)
        Period per axis, m.

    Returns
    -------
    off : ndarray, shape (27 * 81,), int64
        Index offsets.
    shift : ndarray, shape (3 * 27 * 81,), float64
        Image shift of each entry, x, y, z at ``3 (81 k + e) + axis``, m.
    """
    n = [int(v) for v in n]
    ln = [float(v) for v in length]
    full = [(ox, oy, oz) for ox in (-1, 0, 1) for oy in (-1, 0, 1) for oz in (-1, 0, 1)]
    entries = list(full)
    for ax in range(3):
        for d in (-1, 1):
            entries += [o for o in full if o[ax] == d]
    off = np.zeros(27 * 81, dtype=np.int64)
    shift = np.zeros(3 * 27 * 81)
    for k in range(27):
        cls = (k // 9, (k // 3) % 3, k % 3)
        for e, o in enumerate(entries):
            dc = [0, 0, 0]
            for ax in range(3):
                dc[ax] = o[ax]
                if cls[ax] == 0 and o[ax] == -1:
                    dc[ax] = n[ax] - 1
                    shift[3 * (81 * k + e) + ax] = -ln[ax]
                elif cls[ax] == 2 and o[ax] == 1:
                    dc[ax] = -(n[ax] - 1)
                    shift[3 * (81 * k + e) + ax] = ln[ax]
            off[81 * k + e] = (dc[0] * n[1] + dc[1]) * n[2] + dc[2]
    return off, shift


@njit(cache=True)
def coord_of(lo, width, n, x, ax):
    """Cell coordinate along ``ax`` of position ``x`` (m), clamped to the grid."""
    c = int(np.floor((x - lo[ax]) / width[ax]))
    if c < 0:
        c = 0
    elif c >= n[ax]:
        c = n[ax] - 1
    return c


@njit(cache=True)
def index_of(n, cx, cy, cz):
    """Linear cell index of cell coordinates."""
    return (cx * n[1] + cy) * n[2] + cz


@njit(cache=True)
def coords(n, c):
    """Cell coordinates of linear index ``c``."""
    cz = c % n[2]
    r = c // n[2]
    return r // n[1], r % n[1], cz


@njit(cache=True)
def insert(head, nxt, prv, cell, i, c):
    """Put ball ``i`` at the front of cell ``c``."""
    h = head[c]
    nxt[i] = h
    prv[i] = -1
    if h >= 0:
        prv[h] = i
    head[c] = i
    cell[i] = c


@njit(cache=True)
def remove(head, nxt, prv, cell, i):
    """Take ball ``i`` out of its cell."""
    c = cell[i]
    p = prv[i]
    q = nxt[i]
    if p >= 0:
        nxt[p] = q
    else:
        head[c] = q
    if q >= 0:
        prv[q] = p
    cell[i] = -1


@njit(cache=True)
def fill(lo, width, n, head, nxt, prv, cell, pos):
    """List every ball of ``pos`` (N, 3) in its cell (lists must be empty)."""
    for i in range(pos.shape[0]):
        cx = coord_of(lo, width, n, pos[i, 0], 0)
        cy = coord_of(lo, width, n, pos[i, 1], 1)
        cz = coord_of(lo, width, n, pos[i, 2], 2)
        insert(head, nxt, prv, cell, i, index_of(n, cx, cy, cz))
