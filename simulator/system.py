"""A simulated system: the engine's arrays plus the few Python methods that drive them.

Contract: :class:`System` owns every array the kernels touch (balls, cells,
schedule, walls, laws, ledger) and offers three things: run to a time
(:meth:`System.run_to`), look at the state at any time without changing it
(:meth:`System.snapshot`, analytic from each ball's last update), and the
energy terms of the ledger (:meth:`System.energies`). It knows nothing of
scene files or output folders (``simulator.scene``, ``simulator.driver``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from simulator import cells as _cells
from simulator import queue as _queue
from simulator.engine import Balls, Laws, Record, Sched, Walls, predict_all, run_until
from simulator.rotor_predict import OUT_SIZE
from simulator.kinds import (
    Contact,
    WallKind,
    F_HAS_SPIN,
    F_HIST,
    F_LOG,
    F_PARTIAL,
    F_PREFETCH,
    N_CNT,
    N_CONTACT,
    N_FLG,
    N_LED,
    N_LOGGED,
    N_PRM,
    P_COS_SUPPORT,
    P_G,
    P_HIST_DLOG,
    P_HIST_LOG_LO,
    P_MASS,
    P_Q,
    P_RADIUS,
    P_TC,
    P_V_REST,
    P_V_WAKE,
    S_LOG_FULL,
    S_MAX_EVENTS,
    S_NAN,
    S_PAST,
    T_SMOOTH,
    Tangential,
)


_HUGE_PAGE_MIN = 4 << 20  # numpy asks the kernel for transparent huge pages from this size on
_HUGE_PAGE = 2 << 20  # x86-64 transparent huge page
#: systems of at least this many balls prefetch the lines of the events to come
#: (``kinds.F_PREFETCH``, ``simulator.prefetch.prefetch_event``): their per-ball data (two 64-byte
#: rows, a tree leaf, cell heads: 150-180 bytes a ball) outgrow the shared L3 cache and the event
#: loop waits on memory. Box, same-state A/B against no prefetch, measured with three rows a ball
#: (load 5-6): N = 1e5 +11 % / +22 % collisions per CPU s at packing 0.3 / 0.1; switched on at
#: N = 1e4 it cost 10-20 % (all in cache: the prefetches only cost), at N = 3e4 about even (load 8)
PREFETCH_MIN_BALLS = 50_000
_PREFETCH_MODE = 3  # both kinds of ``prefetch_event``
#: systems of at least this many balls are re-labelled in cell order (``simulator.resort``) every
#: ``RESORT_EVENTS_PER_BALL * N`` events: their rows outgrow the caches too, and the cell order
#: the balls were labelled in at the start is lost as they diffuse
RESORT_MIN_BALLS = 50_000
RESORT_EVENTS_PER_BALL = 10


#: arrays kept side by side, as (row width in 8-byte slots, fields): per ball one row of 64 bytes (one
#: cache line) per group: what a prediction reads of a neighbour (its flight, the next ball of its
#: cell and its collision counter, the two as 4-byte integers), and what the loop reads and writes of
#: a ball's own event (schedule, rest flag, cell list, time of the last collision; small integers in
#: 4 bytes); per node of the tournament tree one row of 16 bytes, so that the four children a queue
#: update compares share a line. The counter in the flight row: a ball's new candidate partner is one
#: whose row the search has just read, so its counter (``Sched.cand_pc``) and the stale test of an
#: event are no miss of their own. Two rows a ball, not three (the bookkeeping had a row of its own):
#: an event touches a line less per ball, and the rows of N = 1e4 are 1.3 MB, not 1.9
_ROW_GROUPS = (
    (8, (("balls", "pos"), ("balls", "vel"), ("balls", "t"), ("grid", "nxt"), ("balls", "count"))),
    (8, (("sched", "cand_t"), ("sched", "cand_kind"), ("sched", "ev_kind"), ("sched", "cand_p"), ("sched", "cand_pc"),
         ("balls", "resting"), ("grid", "prv"), ("sched", "cross_t"), ("sched", "cross_ax"), ("sched", "cross_dir"),
         ("grid", "cell"), ("balls", "last_t"))),
    (2, (("sched", "tree_t"), ("sched", "tree"))),
)


def _register_row_layout():
    """Type the interleaved fields of ``_ROW_GROUPS`` as strided (numba ``A``) arrays, whatever numpy says.

    A system of one ball (a drop test) has one-row views, which numpy flags as contiguous, and numba
    would compile the whole event loop a second time for them (minutes in a fresh checkout). With
    this, every system passes the kernels the same types; unboxing a contiguous array as ``A`` is
    exact.
    """
    from numba import typeof, types
    from numba.core.typing.typeof import Purpose, typeof_impl

    from simulator.cells import Grid

    for cls, name in ((Balls, "balls"), (Grid, "grid"), (Sched, "sched")):
        strided = {f for _, grp in _ROW_GROUPS for owner, f in grp if owner == name}

        def _typeof(val, c, strided=strided):
            fields = []
            for f, v in zip(val._fields, val):
                t = typeof(v, Purpose.argument)
                fields.append(t.copy(layout="A") if f in strided and isinstance(t, types.Array) else t)
            return types.NamedTuple(fields, type(val))

        typeof_impl.register(cls)(_typeof)


_register_row_layout()


def _one_buffer(**tuples):
    """The arrays of ``tuples`` (named tuples of arrays, by name) copied into one aligned buffer.

    The arrays listed in ``_ROW_GROUPS`` are interleaved (each field at the next multiple of its
    item size): ball ``i``'s values of one group share one 64-byte row, so a prediction that visits a neighbour touches one cache line (its flight
    and its cell-list link) instead of five, and a tree node's time and ball share 16 bytes. At
    N = 1e4 the per-ball arrays are larger than the L2 cache, so every visit to a neighbour is a
    miss (box at packing 0.3: +2-5 % collisions per CPU second at N = 1e4, +37 % at 1e5). The grouped
    arrays are strided views (numba's ``A`` layout); every other array is a C-contiguous block. A
    large system's buffer is above numpy's huge-page threshold, so the event loop's random
    accesses miss the TLB far less (N = 1e5 box: +11 % when this was one buffer of plain arrays).

    Returns
    -------
    dict
        The tuples by name, each rebuilt on views of the buffer, and under ``"_blocks"`` the
        (rows, width) float64 block of each row group, in the order of ``_ROW_GROUPS``.
    """
    grouped = {key for _, grp in _ROW_GROUPS for key in grp}
    sizes = [-(-a.nbytes // 64) * 64 for name, t in tuples.items() for f, a in zip(t._fields, t)
             if (name, f) not in grouped]
    rows = [getattr(tuples[grp[0][0]], grp[0][1]).shape[0] for _, grp in _ROW_GROUPS]
    widths = [w for w, _ in _ROW_GROUPS]
    total = sum(sizes) + sum(-(-8 * r * w // 64) * 64 for r, w in zip(rows, widths))
    align = 4096
    if total >= 1 << 20:
        align = _HUGE_PAGE
        total = max(-(-total // _HUGE_PAGE) * _HUGE_PAGE, _HUGE_PAGE_MIN)
    buf = np.zeros(total + align, dtype=np.uint8)
    off = -buf.ctypes.data % align
    views = {name: dict(zip(t._fields, t)) for name, t in tuples.items()}
    blocks = []
    for (w, grp), r in zip(_ROW_GROUPS, rows):
        block = buf[off:off + 8 * r * w].view(np.float64).reshape(r, w)
        blocks.append(block)
        off += -(-8 * r * w // 64) * 64
        col = 0  # bytes
        for name, f in grp:
            a = views[name][f]
            sz = a.dtype.itemsize
            assert a.shape[0] == r and sz in (4, 8), (name, f, a.shape, a.dtype)
            col = -(-col // sz) * sz
            k = 1 if a.ndim == 1 else a.shape[1]
            c = col // sz
            v = block.view(a.dtype)[:, c] if a.ndim == 1 else block.view(a.dtype)[:, c:c + k]
            v[...] = a
            views[name][f] = v
            col += k * sz
        assert col <= 8 * w
    for name, t in tuples.items():
        for f, a in zip(t._fields, t):
            if (name, f) in grouped:
                continue
            v = buf[off:off + a.nbytes].view(a.dtype).reshape(a.shape)
            v[...] = a
            views[name][f] = v
            off += -(-a.nbytes // 64) * 64
    out = {name: type(t)(**views[name]) for name, t in tuples.items()}
    out["_blocks"] = blocks
    return out


@dataclass
class ContactLaw:
    """Restitution of one contact type, flattened for the kernels.

    Attributes
    ----------
    en_model : int
        ``restitution.models.ModelId``.
    en_params : ndarray
        Kernel parameter vector of ``restitution.curves.curve_value``.
    table_v, table_value : ndarray
        Table of a tabulated curve (m/s, e_n); empty otherwise.
    tangential : Tangential
        Tangential law.
    tparams : tuple of float
        CONSTANT: (beta,); FRICTION: (mu, beta0); PAPER: (e_t,).
    """

    en_model: int = 0
    en_params: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, np.inf, 1.0]))
    table_v: np.ndarray = field(default_factory=lambda: np.zeros(0))
    table_value: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tangential: Tangential = Tangential.SMOOTH
    tparams: tuple = ()

    @classmethod
    def constant(cls, e_n, tangential=Tangential.SMOOTH, tparams=()):
        """A constant ``e_n`` (clamp extrapolation, unbounded range)."""
        return cls(0, np.array([0.0, 0.0, np.inf, float(e_n)]), tangential=tangential, tparams=tuple(tparams))


def _pack_laws(laws):
    """Flatten a list of :class:`ContactLaw` (one per contact type) into :class:`Laws`."""
    k = max(lw.en_params.size for lw in laws)
    m = max(max(lw.table_v.size for lw in laws), 1)
    nc = len(laws)
    en_prm = np.zeros((nc, k))
    en_tv = np.zeros((nc, m))
    en_tval = np.zeros((nc, m))
    tprm = np.zeros((nc, 3))
    for c, lw in enumerate(laws):
        en_prm[c, : lw.en_params.size] = lw.en_params
        en_tv[c, : lw.table_v.size] = lw.table_v
        en_tval[c, : lw.table_value.size] = lw.table_value
        tprm[c, : len(lw.tparams)] = lw.tparams
    return Laws(
        en_model=np.array([lw.en_model for lw in laws], dtype=np.int64),
        en_prm=en_prm,
        en_tv=en_tv,
        en_tval=en_tval,
        en_tn=np.array([lw.table_v.size for lw in laws], dtype=np.int64),
        tmode=np.array([int(lw.tangential) for lw in laws], dtype=np.int64),
        tprm=tprm,
    )


@njit(cache=True)
def _snapshot(b, g, t, pos, vel):
    for j in range(b.pos.shape[0]):
        if b.resting[j]:
            for a in range(3):
                pos[j, a] = b.pos[j, a]
                vel[j, a] = 0.0
            continue
        dt = t - b.t[j]
        pos[j, 0] = b.pos[j, 0] + b.vel[j, 0] * dt
        pos[j, 1] = b.pos[j, 1] + b.vel[j, 1] * dt
        pos[j, 2] = b.pos[j, 2] + (b.vel[j, 2] - 0.5 * g * dt) * dt
        vel[j, 0] = b.vel[j, 0]
        vel[j, 1] = b.vel[j, 1]
        vel[j, 2] = b.vel[j, 2] - g * dt


class System:
    """Balls, walls and laws ready to run.

    Parameters
    ----------
    pos, vel : ndarray, shape (N, 3)
        Initial centres (m) and velocities (m/s) at t = 0.
    radius, mass : float
        Ball radius (m) and mass (kg).
    grid_lo, grid_hi : array_like, shape (3,)
        Span of the cell grid, m; along periodic axes this is the periodic box.
    periodic : array_like, shape (3,), bool
        Periodic axes.
    walls : list of (WallKind, Contact, tuple)
        Walls with their geometry parameters.
    laws : list of ContactLaw
        One per ``kinds.Contact`` value.
    g : float
        Gravity along -z, m/s^2.
    spin : ndarray, shape (N, 3), optional
        Initial angular velocities (rad/s); kept only if some law is not smooth.
    q : float
        Moment of inertia factor (2/5 for solid spheres).
    tc_s, v_rest_mps, v_wake_mps, cos_support : float
        Collapse and rest parameters (see ``simulator.engine``).
    hist_edges_log10 : (float, float, int), optional
        ``(lo, hi, bins)`` of the impact-speed histogram in log10(m/s); None = off.
    log_capacity : int
        Event-log buffer size (0 = no log).
    resort_events : int, optional
        Re-label the balls in cell order every this many events (``simulator.resort``; 0 = never).
        Default: ``RESORT_EVENTS_PER_BALL * N`` from ``RESORT_MIN_BALLS`` balls on, else never.
        Every output (:meth:`snapshot`, :meth:`event_log`) stays in the caller's ball order;
        the engine's arrays (``balls``, ``grid``, ``sched``, ``walls.rot_push``) are in the
        internal labels: internal ball ``k`` is the caller's ball ``ids[k]``.
    cell_width_factor : float, optional
        Smallest cell width in ball diameters (>= 1, ``simulator.cells.make_grid``). Default:
        ``simulator.cells.DEFAULT_WIDTH_FACTOR``. Changes the floating-point path of a run
        (positions are kept relative to cells), not its physics.

    Attributes
    ----------
    ids : ndarray, shape (N,), int64
        The caller's ball index of each internal label (``arange(N)`` until a re-sort).
    """

    def __init__(self, pos, vel, radius, mass, grid_lo, grid_hi, periodic, walls, laws, g=0.0,
                 spin=None, q=0.4, tc_s=0.0, v_rest_mps=0.0, v_wake_mps=0.0, cos_support=0.5,
                 hist_edges_log10=None, log_capacity=0, rotor=None, resort_events=None, cell_width_factor=None):
        pos = np.ascontiguousarray(pos, dtype=np.float64).copy()
        vel = np.ascontiguousarray(vel, dtype=np.float64).copy()
        n = pos.shape[0]
        self.n = n
        self.radius = float(radius)
        self.mass = float(mass)
        self.q = float(q)
        self.g = float(g)
        has_spin = any(lw.tangential != Tangential.SMOOTH for lw in laws)
        if has_spin:
            sp = np.zeros((n, 3)) if spin is None else np.ascontiguousarray(spin, dtype=np.float64).copy()
        else:
            sp = np.zeros((0, 3))
        self.has_spin = has_spin
        self.balls = Balls(
            pos=pos,
            vel=vel,
            spin=sp,
            t=np.zeros(n),
            count=np.zeros(n, dtype=np.int32),
            resting=np.zeros(n, dtype=np.int32),
            last_t=np.full(n, -np.inf),
        )
        if cell_width_factor is None:
            cell_width_factor = _cells.DEFAULT_WIDTH_FACTOR
        self.cell_width_factor = float(cell_width_factor)
        self.grid = _cells.make_grid(grid_lo, grid_hi, 2.0 * radius, periodic, n, width_factor=cell_width_factor)
        gr = self.grid
        _cells.fill(gr.lo, gr.width, gr.n, gr.head, gr.nxt, gr.prv, gr.cell, pos)
        tree, tree_t = _queue.new_tree(n)
        if np.all(gr.periodic != 0):
            cls_off, cls_shift = _cells.class_stencil_tables(gr.n, gr.length)
        else:  # a walled axis: cells beyond it are left out, which stencil does
            cls_off, cls_shift = np.zeros(0, dtype=np.int64), np.zeros(0)
        self.sched = Sched(
            cand_t=np.full(n, np.inf),
            cand_kind=np.zeros(n, dtype=np.int32),
            cand_p=np.full(n, -1, dtype=np.int32),
            cand_pc=np.zeros(n, dtype=np.int32),
            cross_t=np.full(n, np.inf),
            cross_ax=np.zeros(n, dtype=np.int32),
            cross_dir=np.zeros(n, dtype=np.int32),
            ev_kind=np.zeros(n, dtype=np.int32),
            tree=tree,
            tree_t=tree_t,
            stack=np.zeros(n, dtype=np.int64),
            todo=np.zeros(n + 2, dtype=np.int64),
            st_cell=np.zeros(27, dtype=np.int64),
            st_shift=np.zeros(81),
            st_off=_cells.stencil_offsets(self.grid.n),
            cls_off=cls_off,
            cls_shift=cls_shift,
            nb_j=np.zeros(n + 27, dtype=np.int64),
            nb_k=np.zeros(n + 27, dtype=np.int64),
            nb_row=np.zeros(0),
            nb_link=np.zeros(0, dtype=np.int32),
            nb_pair=np.zeros((7, n + 30)),
            nb_mov=np.zeros(n + 30, dtype=np.int64),
            tree_row=np.zeros(0),
            tree_link=np.zeros(0, dtype=np.int64),
            ev_row=np.zeros(0),
            ev_link=np.zeros(0, dtype=np.int32),
            bk_link=np.zeros(0, dtype=np.int64),
        )
        packed = _one_buffer(balls=self.balls, grid=self.grid, sched=self.sched)
        self.balls, self.grid, self.sched = packed["balls"], packed["grid"], packed["sched"]
        # the neighbour rows (the first row group) also as one C-contiguous block: see engine.predict
        row = packed["_blocks"][0]
        assert row.flags.c_contiguous and row.shape == (n, 8)
        base = row.ctypes.data
        assert (self.balls.pos.ctypes.data, self.balls.vel.ctypes.data, self.balls.t.ctypes.data,
                self.grid.nxt.ctypes.data, self.balls.count.ctypes.data) == (
                    base, base + 24, base + 48, base + 56, base + 60) or n == 0
        self.sched = self.sched._replace(nb_row=row.reshape(-1), nb_link=row.view(np.int32).reshape(-1))
        # the event rows (the second group) likewise: see engine.schedule
        ev = packed["_blocks"][1]
        assert ev.flags.c_contiguous and ev.shape == (n, 8)
        e0 = ev.ctypes.data
        sc = self.sched
        assert (sc.cand_t.ctypes.data, sc.cand_kind.ctypes.data, sc.ev_kind.ctypes.data, sc.cand_p.ctypes.data,
                sc.cand_pc.ctypes.data, self.balls.resting.ctypes.data, self.grid.prv.ctypes.data,
                sc.cross_t.ctypes.data, sc.cross_ax.ctypes.data, sc.cross_dir.ctypes.data, self.grid.cell.ctypes.data,
                self.balls.last_t.ctypes.data) == tuple(e0 + k for k in (0, 8, 12, 16, 20, 24, 28, 32, 40, 44, 48, 56)) or n == 0
        self.sched = self.sched._replace(ev_row=ev.reshape(-1), ev_link=ev.view(np.int32).reshape(-1),
                                         bk_link=ev.view(np.int64).reshape(-1))
        # the tree's nodes (the last row group) likewise: see queue.update_rows
        nodes = packed["_blocks"][2]
        assert nodes.flags.c_contiguous and nodes.shape == (self.sched.tree.size, 2)
        assert (self.sched.tree_t.ctypes.data, self.sched.tree.ctypes.data) == (nodes.ctypes.data, nodes.ctypes.data + 8)
        self.sched = self.sched._replace(tree_row=nodes.reshape(-1), tree_link=nodes.view(np.int64).reshape(-1))
        walls = list(walls)
        rot_prm = np.zeros(5)
        rot_bl = np.zeros((6, 0))
        self.rotor = rotor
        if rotor is not None:
            rot_prm[:] = (rotor.omega_radps, rotor.hub_radius_m, len(walls), rotor.alpha_radps2, rotor.ramp_s)
            rot_bl = np.ascontiguousarray(np.vstack([rotor.theta0_rad, rotor.half_thickness_m, rotor.root_radius_m,
                                                     rotor.tip_radius_m, rotor.x_lo_m, rotor.x_hi_m]), dtype=np.float64)
            walls.append((WallKind.ROTOR, Contact.BALL_ROTOR, ()))
        self.walls = Walls(
            kind=np.array([int(w[0]) for w in walls], dtype=np.int64),
            contact=np.array([int(w[1]) for w in walls], dtype=np.int64),
            par=np.array([list(w[2]) + [0.0] * (4 - len(w[2])) for w in walls], dtype=np.float64).reshape(-1, 4),
            rot_prm=rot_prm,
            rot_bl=rot_bl,
            rot_out=np.zeros(2 * OUT_SIZE + 3 * rot_bl.shape[1]),  # result, per-blade scratch, blade angle cache
            rot_r=np.zeros(3),
            rot_v=np.zeros(3),
            rot_push=np.full(n if rotor is not None else 0, -np.inf),
        )
        assert len(laws) == N_CONTACT
        self.laws = _pack_laws(laws)
        if not has_spin:
            self.laws.tmode[:] = T_SMOOTH
        prm = np.zeros(N_PRM)
        prm[P_G] = g
        prm[P_RADIUS] = radius
        prm[P_MASS] = mass
        prm[P_Q] = q
        prm[P_TC] = tc_s
        prm[P_V_REST] = v_rest_mps
        prm[P_V_WAKE] = v_wake_mps
        prm[P_COS_SUPPORT] = cos_support
        flg = np.zeros(N_FLG, dtype=np.int64)
        flg[F_HAS_SPIN] = int(has_spin)
        flg[F_PARTIAL] = int(g == 0.0)
        flg[F_PREFETCH] = _PREFETCH_MODE if n >= PREFETCH_MIN_BALLS else 0
        if hist_edges_log10 is not None:
            lo, hi, nb = hist_edges_log10
            prm[P_HIST_LOG_LO] = lo
            prm[P_HIST_DLOG] = (hi - lo) / nb
            flg[F_HIST] = 1
            hist = np.zeros((N_CONTACT, int(nb)))
        else:
            hist = np.zeros((N_CONTACT, 1))
        cap = int(log_capacity)
        flg[F_LOG] = int(cap > 0)
        self.rec = Record(
            prm=prm,
            flg=flg,
            led=np.zeros(N_LED),
            cnt=np.zeros(N_CNT, dtype=np.int64),
            hist=hist,
            log_t=np.zeros(cap),
            log_c=np.zeros(cap, dtype=np.int64),
            log_i=np.zeros(cap, dtype=np.int64),
            log_j=np.zeros(cap, dtype=np.int64),
            log_v=np.zeros((cap, 4)),
        )
        self.time = 0.0
        self._log_chunks = []
        if resort_events is None:
            resort_events = RESORT_EVENTS_PER_BALL * n if n >= RESORT_MIN_BALLS else 0
        if int(resort_events) < 0:
            raise ValueError(f"resort_events = {resort_events}: must be >= 0 (0 = never re-sort)")
        self.resort_events = int(resort_events)
        self._since_resort = 0
        self.ids = np.arange(n, dtype=np.int64)
        self._sorted = False  # whether ids is not the identity
        predict_all(self.balls, self.grid, self.sched, self.walls, self.rec, 0.0)

    # ---- running
    def run_to(self, t_stop, max_events=2**62):
        """Process every event up to ``t_stop`` (s); flush the event log as it fills.

        Returns
        -------
        int
            Events processed by this call.

        Raises
        ------
        RuntimeError
            If the kernel reports NaN times, an event in the past, or the event budget
            ran out (a stall).
        """
        from simulator.kinds import N_EVENTS

        start = int(self.rec.cnt[N_EVENTS])
        while True:
            left = max_events - (int(self.rec.cnt[N_EVENTS]) - start)
            budget = left
            if self.resort_events:
                budget = min(left, max(self.resort_events - self._since_resort, 0))
            mode = int(self.rec.flg[F_PREFETCH])  # 0: the version compiled without prefetch
            e0 = int(self.rec.cnt[N_EVENTS])
            status = run_until(self.balls, self.grid, self.sched, self.walls, self.laws, self.rec,
                               float(t_stop), budget, mode if mode else None)
            self._since_resort += int(self.rec.cnt[N_EVENTS]) - e0
            if status & S_MAX_EVENTS and budget < left:
                self.resort()  # the re-sort budget ran out, not the caller's
                continue
            if status & S_LOG_FULL:
                self._flush_log()
                continue
            if status & S_NAN:
                raise RuntimeError(f"event time is NaN near t = {self.time:g} s (a bad prediction)")
            if status & S_PAST:
                raise RuntimeError(f"an event in the past was scheduled near t = {self.time:g} s")
            if status & S_MAX_EVENTS:
                raise RuntimeError(
                    f"event budget of {max_events} events used up before t = {t_stop:g} s "
                    f"(simulation stalled at t = {self.sched.tree_t[1]:.9g} s)"
                )
            break
        self.time = float(t_stop)
        return int(self.rec.cnt[N_EVENTS]) - start

    def resort(self):
        """Re-label the balls in cell order now (``simulator.resort``); no result changes."""
        from simulator import resort as _resort

        self._flush_log()  # logged labels are mapped to the caller's ids with the map they were made in
        order = _resort.cell_order(self.grid.cell, self.grid.head.size)
        _resort.permute(self.balls, self.grid, self.sched, self.walls, order)
        self.ids = self.ids[order]
        self._sorted = True
        self._since_resort = 0

    def _flush_log(self):
        k = int(self.rec.cnt[N_LOGGED])
        if k:
            r = self.rec
            li = r.log_i[:k].copy()
            lj = r.log_j[:k].copy()
            if self._sorted:
                li = self.ids[li]
                ball = r.log_c[:k] == int(Contact.BALL_BALL)  # the other contact types log a wall as j
                lj[ball] = self.ids[lj[ball]]
            self._log_chunks.append((r.log_t[:k].copy(), r.log_c[:k].copy(), li, lj, r.log_v[:k].copy()))
        self.rec.cnt[N_LOGGED] = 0

    def event_log(self):
        """All logged collisions so far as a dict of arrays (see ``engine.Record``)."""
        self._flush_log()
        if not self._log_chunks:
            z = np.zeros(0)
            zi = np.zeros(0, dtype=np.int64)
            return {"t_s": z, "contact": zi, "i": zi, "j": zi, "gn_mps": z, "e_n": z, "gt_mps": z, "dissipated_J": z}
        cols = [np.concatenate(c) for c in zip(*self._log_chunks)]
        self._log_chunks = [tuple(cols)]
        return {"t_s": cols[0], "contact": cols[1], "i": cols[2], "j": cols[3], "gn_mps": cols[4][:, 0],
                "e_n": cols[4][:, 1], "gt_mps": cols[4][:, 2], "dissipated_J": cols[4][:, 3]}

    # ---- looking
    def snapshot(self, t=None, wrap=True):
        """Positions (m) and velocities (m/s) of every ball at time ``t`` (s), state untouched.

        ``t`` must not be earlier than the last processed event (default: the
        current time). Along periodic axes positions are wrapped into the box.
        """
        t = self.time if t is None else float(t)
        pos = np.empty((self.n, 3))
        vel = np.empty((self.n, 3))
        _snapshot(self.balls, self.g, t, pos, vel)
        if self._sorted:
            pu = np.empty_like(pos)
            vu = np.empty_like(vel)
            pu[self.ids] = pos
            vu[self.ids] = vel
            pos, vel = pu, vu
        if wrap:
            gr = self.grid
            for ax in range(3):
                if gr.periodic[ax]:
                    pos[:, ax] = gr.lo[ax] + np.mod(pos[:, ax] - gr.lo[ax], gr.length[ax])
        return pos, vel

    def energies(self, t=None):
        """(kinetic, rotational, potential) energy in J at time ``t`` (s); potential m g z."""
        pos, vel = self.snapshot(t, wrap=False)
        kin = 0.5 * self.mass * float(np.sum(vel * vel))
        rot = 0.0
        if self.has_spin:
            w = self.balls.spin
            rot = 0.5 * self.q * self.mass * self.radius**2 * float(np.sum(w * w))
        pot = self.mass * self.g * float(np.sum(pos[:, 2]))
        return kin, rot, pot
