"""Software prefetch for the event loop: ask for the cache lines of the events to come.

Contract: :func:`prefetch` ``(a, k)`` asks the CPU to bring the cache line that holds ``a[k]``
(a one-dimensional array of any layout) towards the core, and returns nothing. It is a hint:
no load is made, no value can change, and an index out of range is harmless (a prefetch never
faults), so no bounds check is made. Numba has no prefetch of its own; this is LLVM's
``llvm.prefetch`` (read, high locality), a ``prefetcht0`` on x86-64.

:func:`prefetch_event` is what the event loop calls at the start of an event (when
``Record.flg[F_PREFETCH]`` is set, in large systems, see ``simulator.system``): in a system
whose per-ball rows do not fit the cache an event waits on a chain of misses (the popped ball's
schedule row names its partner and cell, which name the cell heads, which name the neighbours),
and most links of that chain are known an event ahead or at the event's start. It reads the
tree and the rows it prefetches from, writes nothing, so no result can change.

Tried on top of mode 3 without gain (same-state A/B, N = 1e5, paired chunk ratios): at a
crossing, also the flight row of the ball's collision candidate (whose counter the partial
prediction reads): packing 0.1 median 0.996 (quartiles 0.975-1.039, 30 rounds), 0.3 1.009;
after the head prefetches, reading the heads and prefetching the first ball's row of every
searched cell: 1.043 at 0.1, 1.219 at 0.3 (the wait for the heads moves ahead of work that
hid it)."""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from simulator import queue as _queue
from simulator.kinds import K_BALL, K_CELL


@intrinsic
def prefetch(typingctx, a, k):
    """Prefetch the line of ``a[k]`` (``a`` 1-d array, ``k`` integer); a hint, no effect on values."""
    if not (isinstance(a, types.Array) and a.ndim == 1 and isinstance(k, types.Integer)):
        return None
    sig = types.void(a, k)

    def codegen(context, builder, signature, args):
        aty, kty = signature.args
        arr = context.make_array(aty)(context, builder, args[0])
        idx = context.cast(builder, args[1], kty, types.intp)
        ptr = cgutils.get_item_pointer(context, builder, aty, arr, [idx], wraparound=False)
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, inline="always")
def _heads_box(head, n, x0, x1, y0, y1, z0, z1):
    """Prefetch the cell heads of the cells ``[x0, x1] x [y0, y1] x [z0, z1]`` (coordinates).

    A run of cells along z is prefetched at its first and last head (a run of at most three
    cells spans at most two lines). Nothing if the box leaves the grid (wrapped cells: rare).
    """
    n1 = n[1]
    n2 = n[2]
    if x0 < 0 or y0 < 0 or z0 < 0 or x1 >= n[0] or y1 >= n1 or z1 >= n2:
        return
    for x in range(x0, x1 + 1):
        for y in range(y0, y1 + 1):
            base = (x * n1 + y) * n2
            prefetch(head, base + z0)
            prefetch(head, base + z1)


@njit(cache=True, inline="always")
def _leaf(tree_row, w):
    """Prefetch the tree leaf of ball ``w`` and its parent node (where its update starts)."""
    p = tree_row.size >> 2
    prefetch(tree_row, (p + w) << 1)
    prefetch(tree_row, ((p + w) >> 2) << 1)


@njit(cache=True, inline="always")
def _cell_xyz(n, c):
    """Cell indices (x, y, z) of flat cell ``c`` (z fastest) in a grid of ``n`` cells per axis."""
    n2 = n[2]
    r = c // n2
    return r // n[1], r % n[1], c % n2


@njit(cache=True, inline="always")
def _stencil(head, n, c):
    """Prefetch the cell heads of the 27-cell stencil of cell ``c``."""
    cx, cy, cz = _cell_xyz(n, c)
    _heads_box(head, n, cx - 1, cx + 1, cy - 1, cy + 1, cz - 1, cz + 1)


@njit(cache=True, inline="always")
def prefetch_event(b, gr, s, mode, partial, i, kind):
    """At the start of ball ``i``'s event (``kind``): ask for the lines the next misses will need.

    ``mode & 1``: the next event is almost always the tree's runner-up (but for a collision's
    partner, whose event is replaced now): the three lines of that ball (flight row, event row,
    tree leaf) are asked for now and arrive while this event is processed.
    ``mode & 2``: this event's own lines (asked for one event ago) name the misses to come, which
    are asked for at once instead of one after another: for a collision the partner's rows, the
    cell heads of both balls' stencils and both tree leaves; for a cell crossing the heads of
    the cells that come into reach (``partial``: the new layer only, else the new stencil).

    Inlined whole: the event loop is compiled in two versions, and only the one that prefetches
    holds this code (``engine.run_until``, ``pf_mode``). (Before, when one version held it behind
    a run-time flag, it was a call of :func:`_prefetch_event` on the dozen arrays it reads, some
    80 flattened arguments per event: inlined, the loop's code grew and a system that did not
    prefetch ran a few per cent slower; a call with the state tuples cost most of the gain.)
    """
    _prefetch_event(s.tree_row, s.tree_link, s.nb_row, s.ev_kind, s.cand_p, s.cross_ax, s.cross_dir,
                    gr.cell, gr.head, gr.n, mode, partial, i, kind)


@njit(cache=True, inline="always")
def _prefetch_event(tree_row, tree_link, nb_row, ev_kind, cand_p, cross_ax, cross_dir, cell, head, n,
                    mode, partial, i, kind):
    """:func:`prefetch_event` on the arrays it reads."""
    if mode & 1:
        t2, w2 = _queue.runner_up_rows(tree_row, tree_link, cand_p[i] if kind == K_BALL else -1, 4)
        if w2 >= 0:
            prefetch(nb_row, w2 << 3)  # its flight and counter
            prefetch(ev_kind, w2)  # its event row (schedule, rest flag, cell)
            prefetch(tree_row, (tree_row.size >> 1) + (w2 << 1))
    if not mode & 2:
        return
    if kind == K_BALL:
        jp = cand_p[i]
        prefetch(nb_row, jp << 3)
        prefetch(ev_kind, jp)
        _stencil(head, n, cell[i])
        _stencil(head, n, cell[jp])
        _leaf(tree_row, i)
        _leaf(tree_row, jp)
    elif kind == K_CELL:
        cx, cy, cz = _cell_xyz(n, cell[i])
        ax = cross_ax[i]
        d = cross_dir[i]
        k = 2 * d if partial else d  # the new layer, or the new cell
        x0 = cx - 1 + (k if ax == 0 else 0)
        y0 = cy - 1 + (k if ax == 1 else 0)
        z0 = cz - 1 + (k if ax == 2 else 0)
        x1 = x0 + 2
        y1 = y0 + 2
        z1 = z0 + 2
        if partial:
            if ax == 0:
                x0 += 1
                x1 -= 1
            elif ax == 1:
                y0 += 1
                y1 -= 1
            else:
                z0 += 1
                z1 -= 1
        _heads_box(head, n, x0, x1, y0, y1, z0, z1)
        _leaf(tree_row, i)
