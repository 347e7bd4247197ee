"""The event loop: pop the earliest event, apply it, re-predict the balls involved.

Contract
--------
State is a struct of arrays (:class:`Balls`) updated lazily: ball ``i`` is
exact at its own local time ``t[i]``; between events it flies on a parabola
(gravity ``-g`` along z) and spins at constant rate. Every ball has exactly one
scheduled event (:class:`Sched`): the earlier of its best collision candidate
and its next cell crossing, kept in a tournament tree. A candidate is stale
when the partner's collision counter has moved on since the prediction; stale
events are skipped and the ball re-predicted (Lubachevsky 1991).

:func:`run_until` processes events up to ``t_stop`` (or a budget of events)
and returns a status bit set (``kinds.S_*``): kernels do not raise, the driver
does. An event handler only changes state and lists the balls it touched
in ``Sched.todo``; the loop re-predicts them at its one call site of
:func:`predict`. The handlers, ``predict`` and the small helpers on the
state tuples are inlined (``inline="always"``): a call that receives the
tuples of arrays pays two atomic reference counts per array, which was a
third of the run time before. :func:`run_until` itself is compiled without
reference counting (``_nrt=False``): every array it touches is owned by the
caller for the whole call and nothing inlined into it allocates, so the counts
it would make (another third of the time) protect nothing. Everything a run books (collisions by contact type, dissipated energy,
work of moving walls, rest losses, the collision virial, the deepest overlap)
goes into the float ledger ``led`` and the counters ``cnt`` (indices in
:mod:`simulator.kinds`).

Collapse and rest (physics.md 4)
--------------------------------
* TC model for ball-ball contacts (Luding & McNamara 1998): a collision is
  elastic if either ball collided less than ``tc`` ago (``prm[P_TC]``; about
  the Hertz contact time). It stops inelastic collapse; counted as ``N_TC``.
* Rest under gravity: after an impact on a *support* (a static wall or a
  resting ball whose normal has ``n_z > cos_support``; by default any contact
  that gravity presses the ball into, ``n_z > 0``) whose normal rebound
  speed is below ``v_rest`` (or after any impact on a fixed surface that leaves
  the ball slower than ``v_rest`` in total: a ball jammed in a corner), the ball
  is put to rest: velocity and spin set to
  zero, the kinetic energy removed is booked as ``L_REST``. A resting ball does
  not feel gravity and acts as a fixed sphere. It is woken (and every resting
  ball touching it from above, recursively) when hit with a normal speed of at
  least ``v_wake``; softer hits bounce off it as off a fixed sphere. This ends
  Zeno bouncing in a bounded number of events.
* Blade pushes: a blade contact starts a *push* of the ball it hits (its start
  time in ``walls.rot_push``); a ball-ball collision passes a push either ball
  is in on to the other, with the push's start time, so a push reaches through
  a chain of touching balls for ``tc`` (the whole chain when it is touched at
  one instant). A ball in a push is held between a moving blade and what lies
  ahead of it: it wakes a resting ball it hits however soft the hit (above
  ``PUSH_WAKE_REL * v_wake``: a touch at round-off speed is no hit), so the
  blade moves the bed through the chain instead of meeting frozen spheres; and
  of the rest rules only the jam rule applies to it (it rests only when it
  hardly moves at all, below ``v_rest``), so a chain does not freeze at the
  instant it is pushed. Without pushes, a ball under a slow blade's tip,
  kicked off the blade at ``v_rest``, bounced softly off a resting ball, was
  put to rest, and the blade found it again at the same instant: an endless
  cycle of zero-length events (rotor work booked, then removed as rest
  losses). Without the two limits, a pushed ball touching the drum and a ball
  at round-off speed bounced between them for ever, or woke a resting ball
  that the drum put to rest again at once. A push changes no velocity itself:
  its energy is the blade's work (``L_WALL_WORK``) and the contacts'
  dissipation and rest losses, booked as for any contact; it expires ``tc``
  after the blade contact that started it. Bounded in practice, not by proof:
  the largest burst of collisions at one instant in the stress runs is a few
  hundred (a chain through the bed); a true jam (balls that fit nowhere
  between a blade and the drum) would still not end.
* Hops: a ball that is not put to rest but rebounds from a curved fixed surface
  (drum, resting ball) slower than ``v_rest`` has its velocity turned towards
  the normal until the rebound is ``v_rest``, at unchanged speed (no energy
  change). A ball pressed onto the drum by its own motion then hops along it
  in finite steps instead of ever shorter ones (whispering-gallery collapse).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from restitution.curves import curve_value
from restitution.models import ModelId
from simulator import cells as _cells
from simulator import queue as _queue
from simulator.prefetch import prefetch, prefetch_event
from simulator.kinds import (
    C_BALL_BALL,
    F_HAS_SPIN,
    F_HIST,
    F_LOG,
    F_PARTIAL,
    K_BALL,
    K_CELL,
    K_NONE,
    K_RECHECK,
    K_WALL,
    L_MAX_OVERLAP,
    L_NEG_D,
    L_REST,
    L_VIRIAL,
    L_WALL_WORK,
    N_CROSS,
    N_EVENTS,
    N_LOGGED,
    N_NEG_D,
    N_RESTS,
    N_STALE,
    N_TC,
    N_WAKES,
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
    S_OK,
    S_PAST,
    T_SMOOTH,
    WALL_DRUM,
    WALL_PLANE,
    WALL_ROTOR,
)
from simulator.rotor_geometry import (
    FEATURE_HUB,
    blade_signed_distance,
    hub_signed_distance,
    rotor_angle,
    rotor_speed,
)
from simulator.rotor_predict import OUT_SIZE, OUT_T, STATUS_HIT, STATUS_NONE, STATUS_OVERLAP, predict_rotor
from simulator.rotor_reject import TRIG_STRIDE, rotor_miss
from simulator.predict import (
    boundary_time,
    drum_time,
    quadratic_gap_time,
    sphere_static_time,
)
from simulator.response import ball_ball, ball_wall

INF = np.inf
#: A ball in a blade push wakes a resting ball it hits at a normal speed above this fraction of
#: ``v_wake`` (touches at round-off speed, ~1e-16 m/s, leave it resting)
PUSH_WAKE_REL = 1e-6
_M_CONSTANT = int(ModelId.CONSTANT)


class Balls(NamedTuple):
    """Ball state (struct of arrays); row i is exact at local time ``t[i]``."""

    pos: np.ndarray  #: (N, 3) centre, m
    vel: np.ndarray  #: (N, 3) velocity, m/s
    spin: np.ndarray  #: (N, 3) angular velocity, rad/s; (0, 3) when no spin is kept
    t: np.ndarray  #: (N,) local time, s
    count: np.ndarray  #: (N,) int32 collision counter (only ever compared for equality: a wrap is harmless)
    resting: np.ndarray  #: (N,) int32 1 = at rest (fixed sphere, no gravity)
    last_t: np.ndarray  #: (N,) time of the last collision, s (TC model)


class Sched(NamedTuple):
    """Per-ball next event and the tournament tree over them."""

    cand_t: np.ndarray  #: (N,) best collision candidate, absolute s
    cand_kind: np.ndarray  #: (N,) int32 K_BALL / K_WALL / K_NONE
    cand_p: np.ndarray  #: (N,) int32 partner ball or wall index
    cand_pc: np.ndarray  #: (N,) int32 partner's counter at prediction
    cross_t: np.ndarray  #: (N,) next cell crossing, absolute s
    cross_ax: np.ndarray  #: (N,) int32 axis of that crossing
    cross_dir: np.ndarray  #: (N,) int32 +1 / -1
    ev_kind: np.ndarray  #: (N,) int32 kind of the scheduled event
    tree: np.ndarray  #: (2P,) int64
    tree_t: np.ndarray  #: (2P,) float64
    stack: np.ndarray  #: (N,) int64 scratch (wake cascades)
    todo: np.ndarray  #: (N + 2,) int64 the balls the current event touched, to re-predict
    st_cell: np.ndarray  #: (27,) int64 scratch: cells of a stencil
    st_shift: np.ndarray  #: (81,) scratch: periodic image shift of each stencil cell (x, y, z at 3 k + axis), m
    st_off: np.ndarray  #: (81,) int64 cell index offsets of an inner cell's stencil: the 27 cells, then the
    #: 9 cells of each layer (axis ``a``, direction ``d``) at 27 + 9 (2 a + (d > 0)), in :func:`stencil`'s order
    cls_off: np.ndarray  #: (27 * 81,) int64 the same per cell class (``cells.class_stencil_tables``) of a grid
    #: periodic along every axis; (0,) otherwise (then a cell off the inner ones is listed by :func:`stencil`)
    cls_shift: np.ndarray  #: (3 * 27 * 81,) periodic image shift of each ``cls_off`` entry, m; (0,) likewise
    nb_j: np.ndarray  #: (N + 27,) int64 scratch: the balls of a stencil, as one flat list
    nb_k: np.ndarray  #: (N + 27,) int64 scratch: the stencil cell (shift row) of each listed ball
    nb_row: np.ndarray  #: (8 N,) float64 the rows of a neighbour's flight, flat: ball j at 8 j + (pos 0-2, vel 3-5, t 6)
    nb_link: np.ndarray  #: (16 N,) int32 the same rows as 4-byte integers: ``Grid.nxt`` of ball j at 16 j + 14,
    #: ``Balls.count`` at 16 j + 15
    nb_pair: np.ndarray  #: (7, N + 30) scratch: per moving stencil ball dx, dy, dz (m), dvx, dvy, dvz (m/s), contact time (s)
    nb_mov: np.ndarray  #: (N + 30,) int64 scratch: the moving stencil balls, in list order (padded)
    tree_row: np.ndarray  #: (4P,) float64 the tree's nodes as one flat block: node k's time at 2 k
    tree_link: np.ndarray  #: (4P,) int64 the same block as integers: node k's winner at 2 k + 1
    ev_row: np.ndarray  #: (8 N,) float64 the event rows, flat: ball i's cand_t at 8 i, cross_t at 8 i + 4,
    #: ``Balls.last_t`` at 8 i + 7
    ev_link: np.ndarray  #: (16 N,) int32 the same rows as 4-byte integers: cand_kind, ev_kind, cand_p, cand_pc at
    #: 16 i + 2-5, ``Balls.resting`` and ``Grid.prv`` at 16 i + 6-7, cross_ax, cross_dir at 16 i + 10-11
    bk_link: np.ndarray  #: (8 N,) int64 the same rows as 8-byte integers: ``Grid.cell`` at 8 i + 6


class Walls(NamedTuple):
    """Walls; the rotor is one more kind (``WALL_ROTOR``) whose geometry lives in ``rot_*``.

    Without a rotor ``rot_bl`` has zero columns and no rotor prediction is made.
    """

    kind: np.ndarray  #: (W,) int64 ``kinds.WallKind``
    contact: np.ndarray  #: (W,) int64 ``kinds.Contact`` for laws and ledger
    par: np.ndarray  #: (W, 4) geometry (see ``kinds.WallKind``)
    rot_prm: np.ndarray  #: (5,) final rotor speed about +x (rad/s), hub radius (m), index of the rotor wall,
    #: start-up ramp: angular acceleration (rad/s^2) and its end (s), see ``rotor_geometry.rotor_angle``
    rot_bl: np.ndarray  #: (6, NB) per blade: theta0 (rad), half thickness, root, tip radius, x_lo, x_hi (m)
    rot_out: np.ndarray  #: (2 OUT_SIZE + 3 NB,) scratch of the rotor prediction (result, per-blade scratch),
    #: then the blade angle cache of ``rotor_reject.rotor_miss`` (without it, no cheap rejection is made)
    rot_r: np.ndarray  #: (3,) scratch: ball centre, m
    rot_v: np.ndarray  #: (3,) scratch: ball velocity, m/s
    rot_push: np.ndarray  #: (N,) start of the blade push each ball is in, s (-inf: none); (0,) without a rotor


class Laws(NamedTuple):
    """Restitution per contact type (rows indexed by ``kinds.Contact``)."""

    en_model: np.ndarray  #: (NC,) int64 ``restitution.models.ModelId``
    en_prm: np.ndarray  #: (NC, K) kernel parameters of ``restitution.curves.curve_value``
    en_tv: np.ndarray  #: (NC, M) table speeds, m/s
    en_tval: np.ndarray  #: (NC, M) table values
    en_tn: np.ndarray  #: (NC,) int64 table length
    tmode: np.ndarray  #: (NC,) int64 ``kinds.Tangential``
    tprm: np.ndarray  #: (NC, 3) tangential parameters


class Record(NamedTuple):
    """Parameters, ledger, counters and the optional observers filled in the loop."""

    prm: np.ndarray  #: (N_PRM,) float parameters (``kinds.P_*``)
    flg: np.ndarray  #: (N_FLG,) int64 flags (``kinds.F_*``)
    led: np.ndarray  #: (N_LED,) float ledger (``kinds.L_*``)
    cnt: np.ndarray  #: (N_CNT,) int64 counters (``kinds.N_*``)
    hist: np.ndarray  #: (NC, NB) impact-speed histogram counts
    log_t: np.ndarray  #: (cap,) event time, s
    log_c: np.ndarray  #: (cap,) int64 contact type
    log_i: np.ndarray  #: (cap,) int64 ball
    log_j: np.ndarray  #: (cap,) int64 partner ball or wall
    log_v: np.ndarray  #: (cap, 4) |g_n| (m/s), e_n used, |g_t| (m/s), D (J)


# --------------------------------------------------------------------- helpers


@njit(cache=True, inline="always")
def _axis_cell(gr, ax, cx, cy, cz, xi, yi, zi, vxi, vyi, vzi):
    """Along axis ``ax``: the ball's position (m), velocity (m/s) and its cell's faces (m); a walled
    grid's outer cells reach to infinity."""
    if ax == 0:
        c = cx
        x0 = xi
        v0 = vxi
    elif ax == 1:
        c = cy
        x0 = yi
        v0 = vyi
    else:
        c = cz
        x0 = zi
        v0 = vzi
    lo = gr.lo[ax] + c * gr.width[ax]
    hi = lo + gr.width[ax]
    if not gr.periodic[ax]:
        if c == 0:
            lo = -INF
        if c == gr.n[ax] - 1:
            hi = INF
    return x0, v0, lo, hi


@njit(cache=True, inline="always")
def state_at(b, g, j, t):
    """Position and velocity of ball ``j`` at time ``t`` (s), from its last update."""
    if b.resting[j]:
        return b.pos[j, 0], b.pos[j, 1], b.pos[j, 2], 0.0, 0.0, 0.0
    dt = t - b.t[j]
    return (
        b.pos[j, 0] + b.vel[j, 0] * dt,
        b.pos[j, 1] + b.vel[j, 1] * dt,
        b.pos[j, 2] + (b.vel[j, 2] - 0.5 * g * dt) * dt,
        b.vel[j, 0],
        b.vel[j, 1],
        b.vel[j, 2] - g * dt,
    )


@njit(cache=True, inline="always")
def advance(b, g, i, t):
    """Bring ball ``i`` to time ``t`` (s) in place."""
    if b.resting[i]:
        b.t[i] = t
        return
    dt = t - b.t[i]
    if dt != 0.0:
        b.pos[i, 0] += b.vel[i, 0] * dt
        b.pos[i, 1] += b.vel[i, 1] * dt
        b.pos[i, 2] += (b.vel[i, 2] - 0.5 * g * dt) * dt
        b.vel[i, 2] -= g * dt
    b.t[i] = t


@njit(cache=True, inline="always")
def restitution(laws, c, v):
    """Normal restitution of contact type ``c`` at normal impact speed ``v`` (m/s)."""
    mid = laws.en_model[c]
    if mid == _M_CONSTANT:
        return laws.en_prm[c, 3]
    n = laws.en_tn[c]
    return curve_value(mid, laws.en_prm[c], laws.en_tv[c, :n], laws.en_tval[c, :n], v)


@njit(cache=True, inline="always")
def wall_normal(walls, w, x, y, z):
    """Unit normal of wall ``w`` at the contact of a ball centred at (x, y, z), towards the ball."""
    k = walls.kind[w]
    if k == WALL_PLANE:
        return walls.par[w, 0], walls.par[w, 1], walls.par[w, 2], x * walls.par[w, 0] + y * walls.par[
            w, 1
        ] + z * walls.par[w, 2] - walls.par[w, 3]
    # drum: inward radial direction; "gap" returned as radial distance from the axis
    rho = np.sqrt(y * y + z * z)
    if rho == 0.0:
        return 0.0, 0.0, 1.0, 0.0
    return 0.0, -y / rho, -z / rho, rho


@njit(cache=True, inline="always")
def wall_time(walls, w, g, radius, x, y, z, vx, vy, vz, t_hi):
    """Time from now to the contact of a ball with wall ``w`` (dispatch on the kind)."""
    k = walls.kind[w]
    if k == WALL_PLANE:
        nx = walls.par[w, 0]
        ny = walls.par[w, 1]
        nz = walls.par[w, 2]
        h0 = nx * x + ny * y + nz * z - walls.par[w, 3] - radius
        h1 = nx * vx + ny * vy + nz * vz
        return quadratic_gap_time(h0, h1, -g * nz)
    if k == WALL_DRUM:
        return drum_time(y, z, vy, vz, g, walls.par[w, 0] - radius, t_hi)
    return INF


@njit(cache=True, inline="always")
def rotor_time(walls, radius, g, x, y, z, vx, vy, vz, t, hor):
    """Earliest approaching rotor contact of a ball within ``hor`` (s) from ``t`` (s).

    Returns
    -------
    dt : float
        Time from ``t`` to the contact or to the re-check (INF: none within ``hor``).
    kind : int
        ``K_WALL`` (contact), ``K_RECHECK`` (search must resume at ``t + dt``) or ``K_NONE``.
    """
    bl = walls.rot_bl
    out = walls.rot_out
    p = walls.rot_prm
    # most balls of a mill cannot reach the rotor before their next event: rejected on scalars,
    # without the search's call (rotor_reject); the horizon as the search computes it
    off = 2 * OUT_SIZE
    if out.size >= off + TRIG_STRIDE * bl.shape[1] and rotor_miss(
            x, y, z, vx, vy, vz, (t + hor) - t, radius, g, p[0], p[3], p[4], t, p[1], bl, out, off):
        return INF, K_NONE
    r = walls.rot_r
    v = walls.rot_v
    r[0] = x
    r[1] = y
    r[2] = z
    v[0] = vx
    v[1] = vy
    v[2] = vz
    st = predict_rotor(r, v, t, t + hor, radius, g, walls.rot_prm[0], walls.rot_prm[1], bl[0], bl[1],
                       bl[2], bl[3], bl[4], bl[5], out, walls.rot_prm[3], walls.rot_prm[4])
    if st == STATUS_NONE:
        return INF, K_NONE
    if st == STATUS_HIT:
        return max(out[OUT_T] - t, 0.0), K_WALL
    if st == STATUS_OVERLAP:
        return 0.0, K_WALL  # deep inside a blade: pushed out now (booked as overlap)
    return max(out[OUT_T] - t, 0.0), K_RECHECK


@njit(cache=True, inline="always")
def rotor_omega(walls, t):
    """Rotor speed about +x (rad/s) at time ``t`` (s), on or after the start-up ramp."""
    p = walls.rot_prm
    return rotor_speed(p[0], p[3], p[4], t)


@njit(cache=True, inline="always")
def turn_time(walls, t, turns):
    """Time (s) from ``t`` (s) until the rotor has made ``turns`` more turns; 0 if it never does."""
    p = walls.rot_prm
    phi = 2.0 * np.pi * turns
    om = abs(p[0])
    aa = abs(p[3])
    left = p[4] - t  # time left on the ramp
    if left > 0.0 and aa > 0.0:
        w0 = abs(rotor_speed(p[0], p[3], p[4], t))
        on_ramp = (w0 + 0.5 * aa * left) * left  # turned by the ramp's end
        if on_ramp >= phi:
            return 2.0 * phi / (w0 + np.sqrt(w0 * w0 + 2.0 * aa * phi))
        return left + (phi - on_ramp) / om
    return 2.0 * np.pi / om * turns if om > 0.0 else 0.0


@njit(cache=True, inline="always")
def _feature(walls, k, x, y, z, t):
    """Signed distance, unit normal (rotor -> ball centre) and code of rotor feature ``k`` (-1 = hub)."""
    if k < 0:
        d = hub_signed_distance(y, z, walls.rot_prm[1])
        rho = np.sqrt(y * y + z * z)
        if rho > 0.0:
            return d, 0.0, y / rho, z / rho, FEATURE_HUB
        return d, 0.0, 0.0, 1.0, FEATURE_HUB
    bl = walls.rot_bl
    p = walls.rot_prm
    return blade_signed_distance(x, y, z, bl[0, k] + rotor_angle(p[0], p[3], p[4], t), bl[1, k], bl[2, k],
                                 bl[3, k], bl[4, k], bl[5, k])


@njit(cache=True, inline="always")
def rotor_contact(walls, x, y, z, vx, vy, vz, t, tol):
    """The rotor feature a ball centred at (x, y, z) with velocity v touches at time ``t`` (s).

    Among the features within ``tol`` (m) of the closest one, the one the ball
    approaches fastest (relative to the surface) is taken: a ball wedged where
    the hub meets a turning blade face touches both, and only the face pushes.

    Returns
    -------
    d : float
        Signed distance of the centre from that feature (m); contact at ``d = radius``.
    nx, ny, nz : float
        Unit normal from the rotor towards the ball centre.
    feature : int
        ``FEATURE_HUB`` or the blade feature code.
    """
    nb = walls.rot_bl.shape[1]
    om = rotor_omega(walls, t)
    d_min = INF
    for k in range(-1, nb):
        dk, kx, ky, kz, fk = _feature(walls, k, x, y, z, t)
        if dk < d_min:
            d_min = dk
    best_gn = -INF
    d = INF
    nx = 0.0
    ny = 0.0
    nz = 1.0
    feat = FEATURE_HUB
    for k in range(-1, nb):
        dk, kx, ky, kz, fk = _feature(walls, k, x, y, z, t)
        if dk <= d_min + tol:
            # approach speed against the surface velocity Omega x_hat x r_c at the contact point
            gn = -(vx * kx + (vy + om * (z - dk * kz)) * ky + (vz - om * (y - dk * ky)) * kz)
            if gn > best_gn:
                best_gn = gn
                d = dk
                nx = kx
                ny = ky
                nz = kz
                feat = fk
    return d, nx, ny, nz, feat


# --------------------------------------------------------------------- prediction


@njit(cache=True, inline="always")
def schedule(s, i):
    """Pick the earlier of candidate and crossing as ball ``i``'s event.

    On the flat schedule rows (``s.ev_row`` / ``s.ev_link``), with an unsigned index: the strided
    field views cost a negative-index fix-up and a multiply per access.
    """
    i8 = np.uint64(i) << np.uint64(3)
    i16 = i8 << np.uint64(1)
    cross = s.ev_row[i8 + np.uint64(4)]
    cand = s.ev_row[i8]
    if cross < cand:
        s.ev_link[i16 + np.uint64(3)] = K_CELL
        _queue.update_rows(s.tree_row, s.tree_link, i, cross)
    else:
        s.ev_link[i16 + np.uint64(3)] = s.ev_link[i16 + np.uint64(2)]
        _queue.update_rows(s.tree_row, s.tree_link, i, cand)


@njit(cache=True, inline="always")
def cell_coords(n, c):
    """Cell coordinates of linear index ``c`` (as ``cells.coords``), by unsigned 32-bit division.

    A cell index is >= 0 and below 2**32 (``make_grid`` caps the cells at a few million), so the
    quotients and remainders are those of ``cells.coords``; the signed 64-bit ones of Python's
    floor division cost a longer divide and sign fix-ups, twice per prediction.
    """
    cu = np.uint32(c)
    n1 = np.uint32(n[1])
    n2 = np.uint32(n[2])
    r = cu // n2
    cz = cu - r * n2
    cx = r // n1
    cy = r - cx * n1
    return np.int64(cx), np.int64(cy), np.int64(cz)


@njit(cache=True, inline="always")
def stencil(gr, s, c, pax, pdir, inner_shifts=True):
    """List the neighbour cells of cell ``c`` into ``s.st_cell`` / ``s.st_shift``.

    A ball in a listed cell is seen at its position plus the shift (periodic
    image). With ``pax >= 0`` only the layer ``offset[pax] == pdir`` is listed:
    the cells that came into reach by a crossing along ``pax``. With
    ``inner_shifts=False`` the shifts of an inner cell's stencil (all zero, see
    :func:`inner_cell`) are not written: the caller knows them.

    Returns
    -------
    int
        Number of cells listed.
    """
    # plain locals: an array fetched from a tuple inside the loops costs a reference count each time
    n0 = gr.n[0]
    n1 = gr.n[1]
    n2 = gr.n[2]
    p0 = gr.periodic[0]
    p1 = gr.periodic[1]
    p2 = gr.periodic[2]
    l0 = gr.length[0]
    l1 = gr.length[1]
    l2 = gr.length[2]
    st_cell = s.st_cell
    st_shift = s.st_shift
    cz = c % n2
    r = c // n2
    cx = r // n1
    cy = r % n1
    k = 0
    if 0 < cx < n0 - 1 and 0 < cy < n1 - 1 and 0 < cz < n2 - 1:
        # an inner cell (most of them): no wrap, no shift
        for ox in range(-1, 2):
            if pax == 0 and ox != pdir:
                continue
            for oy in range(-1, 2):
                if pax == 1 and oy != pdir:
                    continue
                base = ((cx + ox) * n1 + cy + oy) * n2 + cz
                for oz in range(-1, 2):
                    if pax == 2 and oz != pdir:
                        continue
                    st_cell[k] = base + oz
                    if inner_shifts:
                        st_shift[3 * k] = 0.0
                        st_shift[3 * k + 1] = 0.0
                        st_shift[3 * k + 2] = 0.0
                    k += 1
        return k
    for ox in range(-1, 2):
        if pax == 0 and ox != pdir:
            continue
        ncx = cx + ox
        shx = 0.0
        if ncx < 0 or ncx >= n0:
            if not p0:
                continue
            shx = -l0 if ncx < 0 else l0
            ncx = ncx % n0
        for oy in range(-1, 2):
            if pax == 1 and oy != pdir:
                continue
            ncy = cy + oy
            shy = 0.0
            if ncy < 0 or ncy >= n1:
                if not p1:
                    continue
                shy = -l1 if ncy < 0 else l1
                ncy = ncy % n1
            for oz in range(-1, 2):
                if pax == 2 and oz != pdir:
                    continue
                ncz = cz + oz
                shz = 0.0
                if ncz < 0 or ncz >= n2:
                    if not p2:
                        continue
                    shz = -l2 if ncz < 0 else l2
                    ncz = ncz % n2
                st_cell[k] = (ncx * n1 + ncy) * n2 + ncz
                st_shift[3 * k] = shx
                st_shift[3 * k + 1] = shy
                st_shift[3 * k + 2] = shz
                k += 1
    return k


@njit(cache=True)
def predict_resting(b, gr, s, walls, rec, i, t):
    """Candidate of a resting ball: the first moving neighbour that will hit it.

    Each moving neighbour j is searched only up to its own next event, after
    which j re-predicts itself (and sees this fixed sphere).
    """
    g = rec.prm[P_G]
    sigma = 2.0 * rec.prm[P_RADIUS]
    sig2 = sigma * sigma
    p = s.tree.size // 2
    best = INF
    kind = K_NONE
    part = -1
    xi = b.pos[i, 0]
    yi = b.pos[i, 1]
    zi = b.pos[i, 2]
    ncell = stencil(gr, s, gr.cell[i], -1, 0)
    for kc in range(ncell):
        shx = s.st_shift[3 * kc]
        shy = s.st_shift[3 * kc + 1]
        shz = s.st_shift[3 * kc + 2]
        j = gr.head[s.st_cell[kc]]
        while j >= 0:
            if j != i and not b.resting[j]:
                xj, yj, zj, vxj, vyj, vzj = state_at(b, g, j, t)
                hor = min(s.tree_t[p + j], t + best) - t
                if hor > 0.0:
                    tt = sphere_static_time(xj + shx - xi, yj + shy - yi, zj + shz - zi, vxj, vyj, vzj, g, sig2, hor)
                    if tt < best:
                        best = tt
                        kind = K_BALL
                        part = j
            j = gr.nxt[j]
    if walls.rot_bl.shape[1] > 0:
        # a resting ball is a fixed sphere: a blade reaches it within one turn or never
        hor = best
        if hor == INF:
            hor = turn_time(walls, t, 1.0001)
        if hor > 0.0:
            tt, kk = rotor_time(walls, rec.prm[P_RADIUS], 0.0, xi, yi, zi, 0.0, 0.0, 0.0, t, hor)
            if tt < best:
                best = tt
                kind = kk
                part = int(walls.rot_prm[2])
    s.cand_t[i] = t + best
    s.cand_kind[i] = kind
    s.cand_p[i] = part
    s.cand_pc[i] = b.count[part] if kind == K_BALL else 0
    s.cross_t[i] = INF
    schedule(s, i)


@njit(cache=True, inline="always")
def predict(b, gr, s, walls, rec, i, t, partial, pax, pdir, defer_pc=False, kcx=-1, kcy=0, kcz=0):
    """Re-predict ball ``i`` at time ``t`` (s): candidate, crossing, schedule.

    Parameters
    ----------
    partial : bool
        After a cell crossing without gravity: keep a still valid ball
        candidate and search only the cells that just came into the stencil
        (``pax`` axis, ``pdir`` direction), plus every wall.
    defer_pc : bool
        Leave ``s.cand_pc[i]`` (the partner's counter) to the caller, which must
        set it (:func:`fill_partner_counts`) before any counter changes. (When the
        counter was not in the flight row that the search has just read, reading
        it at once waited on a miss: 2 % of the time of the box at N = 1e4, 10 %
        at 1e5. It is in that row now, and the loop sets it just the same.)
    kcx, kcy, kcz : int
        The coordinates of the ball's cell when the caller knows them (``kcx >= 0``: after a
        crossing, from :func:`cross_cell`), else they are computed (two divisions).
    """
    u3 = np.uint64(3)
    i8 = np.uint64(i) << u3
    i16 = i8 << np.uint64(1)
    if s.ev_link[i16 + np.uint64(6)]:  # resting
        predict_resting(b, gr, s, walls, rec, i, t)
        return
    g = rec.prm[P_G]
    radius = rec.prm[P_RADIUS]
    sigma = 2.0 * radius
    sig2 = sigma * sigma
    # ball i's flight from its row (as state_at; it is not resting here)
    row = s.nb_row
    ci = s.bk_link[i8 + np.uint64(6)]  # its cell
    dti = t - row[i8 + np.uint64(6)]
    vxi = row[i8 + np.uint64(3)]
    vyi = row[i8 + np.uint64(4)]
    vz0 = row[i8 + np.uint64(5)]
    xi = row[i8] + vxi * dti
    yi = row[i8 + np.uint64(1)] + vyi * dti
    zi = row[i8 + np.uint64(2)] + (vz0 - 0.5 * g * dti) * dti
    vzi = vz0 - g * dti
    if kcx >= 0:
        cx = kcx
        cy = kcy
        cz = kcz
    else:
        cx, cy, cz = cell_coords(gr.n, ci)
    # next cell crossing
    best_cross = INF
    cax = -1
    cdir = 0
    if g == 0.0:
        # straight flight: per axis the face ahead, reached after max(distance, 0) / |v|, as
        # boundary_time computes it (v < 0: -v == |v|), written with selects: the sign of each
        # velocity component and which axis is crossed first are coin tosses for a branch
        for ax in range(3):
            x0, v0, lo, hi = _axis_cell(gr, ax, cx, cy, cz, xi, yi, zi, vxi, vyi, vzi)
            up = v0 > 0.0
            dist = max(hi - x0 if up else x0 - lo, 0.0)
            tt = np.divide(dist, abs(v0))  # ufunc division: no zero check (v = 0 is not taken)
            tt = tt if v0 != 0.0 else INF
            take = tt < best_cross
            best_cross = tt if take else best_cross
            cax = ax if take else cax
            cdir = (1 if up else -1) if take else cdir
    for ax in range(3 if g != 0.0 else 0):
        x0, v0, lo, hi = _axis_cell(gr, ax, cx, cy, cz, xi, yi, zi, vxi, vyi, vzi)
        acc = -g if ax == 2 else 0.0
        tt, d = boundary_time(x0, v0, acc, lo, hi)
        if tt < best_cross:
            best_cross = tt
            cax = ax
            cdir = d
    ev = s.ev_row
    evl = s.ev_link
    ev[i8 + np.uint64(4)] = t + best_cross
    evl[i16 + np.uint64(10)] = cax
    evl[i16 + np.uint64(11)] = cdir
    # collision candidates
    best = INF
    kind = K_NONE
    part = -1
    if partial:
        # the old candidate stays the earliest collision with the old neighbours only
        # if it is still valid; a stale one forgets who else was near, so search all
        kind = np.int64(evl[i16 + np.uint64(2)])
        part = np.int64(evl[i16 + np.uint64(4)])
        if kind == K_BALL and s.nb_link[(np.uint64(part) << np.uint64(4)) + np.uint64(15)] != evl[i16 + np.uint64(5)]:
            partial = False
            kind = K_NONE
            part = -1
        elif kind != K_NONE:
            best = ev[i8] - t
        else:
            part = -1
    # an inner cell's stencil has no periodic shifts: they are neither written nor read
    inner = 0 < cx < gr.n[0] - 1 and 0 < cy < gr.n[1] - 1 and 0 < cz < gr.n[2] - 1
    # plain locals: an array fetched from a tuple inside the loop costs a reference count each time
    pos = b.pos
    resting = b.resting
    head = gr.head
    st_cell = s.st_cell
    sh = s.st_shift  # the shifts of the listed balls' cells, at 3 nb_k + axis (the class table's, below)
    nbj = s.nb_j
    nbk = s.nb_k
    # the stencil's balls as one flat list: the cell heads first (independent loads), then the
    # rest of the few cells that hold more than one ball
    m = 0
    if inner:
        # an inner cell's neighbours are its index plus fixed offsets (Sched.st_off, in the order
        # stencil lists them): no cell coordinates, no wrap tests, no list of cells written
        off = s.st_off
        o0 = np.uint64(0)
        ncell = 27
        if partial:
            o0 = np.uint64(27 + 9 * (2 * pax + (1 if pdir > 0 else 0)))
            ncell = 9
        cu = np.uint64(ci)
        for kc in range(ncell):
            j = head[cu + np.uint64(off[o0 + np.uint64(kc)])]
            nbj[m] = j
            nbk[m] = kc
            if j >= 0:
                m += 1
    elif s.cls_off.size > 0:
        # a face, edge or corner cell of a grid periodic along every axis: its index plus the fixed
        # offsets of its class, the shifts from the class's table (the cells and shifts stencil lists)
        sh = s.cls_shift
        n0 = gr.n[0]
        n1 = gr.n[1]
        n2 = gr.n[2]
        kx = 0 if cx == 0 else (2 if cx == n0 - 1 else 1)
        ky = 0 if cy == 0 else (2 if cy == n1 - 1 else 1)
        kz = 0 if cz == 0 else (2 if cz == n2 - 1 else 1)
        e0 = 81 * ((kx * 3 + ky) * 3 + kz)
        ncell = 27
        if partial:
            e0 += 27 + 9 * (2 * pax + (1 if pdir > 0 else 0))
            ncell = 9
        off = s.cls_off
        cu = np.uint64(ci)
        for kc in range(ncell):
            e = np.uint64(e0 + kc)
            j = head[cu + np.uint64(off[e])]
            nbj[m] = j
            nbk[m] = e
            if j >= 0:
                m += 1
    else:
        if partial:
            ncell = stencil(gr, s, ci, pax, pdir, False)
        else:
            ncell = stencil(gr, s, ci, -1, 0, False)
        for kc in range(ncell):
            j = head[np.uint64(st_cell[kc])]
            nbj[m] = j
            nbk[m] = kc
            if j >= 0:
                m += 1
    m1 = m
    # unsigned row indices (every listed ball is >= 0): no negative-index fix-up per access, and
    # one C-contiguous block with a fixed 64-byte row, so an access is base + 64 j + constant
    link = s.nb_link
    u4 = np.uint64(4)
    u14 = np.uint64(14)
    for q in range(m1):
        j = link[(np.uint64(nbj[q]) << u4) + u14]
        while j >= 0:
            nbj[m] = j
            nbk[m] = nbk[q]
            m += 1
            j = link[(np.uint64(j) << u4) + u14]
    # moving partners, in three loops: (1) the separations and relative velocities of the listed
    # balls into scratch columns (indexed loads; the resting partners, a quartic and a call, are
    # set aside at the front of the list and searched after), (2) pair_time of every moving
    # partner without a branch, over the columns (a loop the compiler turns into vector code),
    # (3) the earliest of them, in list order (ties: the first listed, as a single loop would)
    hg = 0.5 * g
    nrest = 0
    nmov = 0
    rests = g > 0.0  # without gravity no ball ever rests: its flag (another cache line) is not read
    pr = s.nb_pair
    movj = s.nb_mov
    for q in range(m):
        j = nbj[q]
        kc = nbk[q]
        ju = np.uint64(j)
        if rests and resting[ju]:
            nbj[nrest] = j
            nbk[nrest] = kc
            nrest += 1
            continue
        r8 = ju << u3
        dtj = t - row[r8 + np.uint64(6)]
        vxj = row[r8 + np.uint64(3)]
        vyj = row[r8 + np.uint64(4)]
        vzj = row[r8 + np.uint64(5)]
        mu = np.uint64(nmov)
        if inner:
            # no shift (adding a zero shift changes no result: x + 0.0 == x but for the sign of a zero)
            pr[0, mu] = xi - (row[r8] + vxj * dtj)
            pr[1, mu] = yi - (row[r8 + np.uint64(1)] + vyj * dtj)
            pr[2, mu] = zi - (row[r8 + np.uint64(2)] + (vzj - hg * dtj) * dtj)
        else:
            ku = np.uint64(3 * kc)
            pr[0, mu] = xi - (row[r8] + vxj * dtj + sh[ku])
            pr[1, mu] = yi - (row[r8 + np.uint64(1)] + vyj * dtj + sh[ku + np.uint64(1)])
            pr[2, mu] = zi - (row[r8 + np.uint64(2)] + (vzj - hg * dtj) * dtj + sh[ku + np.uint64(2)])
        pr[3, mu] = vxi - vxj
        pr[4, mu] = vyi - vyj
        pr[5, mu] = vzi - (vzj - g * dtj)
        movj[mu] = j
        nmov += 1
    # padded to whole vectors with ball i itself (bb = 0: no contact), so that no scalar remainder runs
    for q in range(nmov, nmov + 3):
        qu = np.uint64(q)
        for k in range(6):
            pr[k, qu] = 0.0
        movj[qu] = i
    nmov = (nmov + 3) & ~3
    for q in range(nmov):
        dx = pr[0, q]
        dy = pr[1, q]
        dz = pr[2, q]
        dvx = pr[3, q]
        dvy = pr[4, q]
        dvz = pr[5, q]
        bb = dx * dvx + dy * dvy + dz * dvz
        cc = dx * dx + dy * dy + dz * dz - sig2
        aa = dvx * dvx + dvy * dvy + dvz * dvz
        disc = bb * bb - aa * cc
        # cancellation-free root, as predict.pair_time; only approaching pairs (ball i itself has bb = 0)
        root = np.divide(cc, -bb + np.sqrt(max(disc, 0.0)))  # ufunc division: no zero check (never selected)
        tt = root if disc >= 0.0 else INF
        tt = 0.0 if cc <= 0.0 else tt
        pr[6, q] = tt if bb < 0.0 else INF
    # the earliest by selects, not jumps (whether a pair beats the best so far is a coin toss); ball i
    # itself (listed in its own cell, and as padding) has no contact time (bb = 0 exactly: dv = 0)
    bq = -1
    for q in range(nmov):
        tt = pr[6, q]
        take = tt < best
        best = tt if take else best
        bq = q if take else bq
    if bq >= 0:
        kind = K_BALL
        part = movj[bq]
    for q in range(nrest):
        j = nbj[q]
        kc = nbk[q]
        if j != i:
            hor = min(best, best_cross)
            if hor == INF:
                hor = 1e30
            shx = 0.0 if inner else sh[3 * kc]
            shy = 0.0 if inner else sh[3 * kc + 1]
            shz = 0.0 if inner else sh[3 * kc + 2]
            tt = sphere_static_time(
                xi - pos[j, 0] - shx,
                yi - pos[j, 1] - shy,
                zi - pos[j, 2] - shz,
                vxi,
                vyi,
                vzi,
                g,
                sig2,
                hor,
            )
            if tt < best:
                best = tt
                kind = K_BALL
                part = j
    for w in range(walls.kind.size):
        tt = wall_time(walls, w, g, radius, xi, yi, zi, vxi, vyi, vzi, min(best, best_cross))
        if tt < best:
            best = tt
            kind = K_WALL
            part = w
    if walls.rot_bl.shape[1] > 0:
        # searched only up to the ball's earliest other event; an open horizon is cut and re-checked
        hor = min(best, best_cross)
        cut = hor == INF
        if cut:
            hor = 1.0
        tt, kk = rotor_time(walls, radius, g, xi, yi, zi, vxi, vyi, vzi, t, hor)
        if kk == K_NONE and cut:
            tt = hor
            kk = K_RECHECK
        if kk != K_NONE and tt <= best:
            best = tt
            kind = kk
            part = int(walls.rot_prm[2])
    ev[i8] = t + best
    evl[i16 + np.uint64(2)] = kind
    evl[i16 + np.uint64(4)] = part
    if not defer_pc:
        s.cand_pc[i] = b.count[part] if kind == K_BALL else 0
    schedule(s, i)


@njit(cache=True, inline="always")
def fill_partner_counts(b, s, nt):
    """Set ``s.cand_pc`` of the balls ``s.todo[:nt]``, predicted with ``defer_pc``: their partners' counters.

    Exact as long as no counter has changed since those predictions (call it before the next event).
    """
    u4 = np.uint64(4)
    evl = s.ev_link
    for k in range(nt):
        p16 = np.uint64(s.todo[k]) << u4
        c = np.int32(0)
        if evl[p16 + np.uint64(2)] == K_BALL:
            c = s.nb_link[(np.uint64(evl[p16 + np.uint64(4)]) << u4) + np.uint64(15)]
        evl[p16 + np.uint64(5)] = c


# --------------------------------------------------------------------- event actions


@njit(cache=True, inline="always")
def _todo(s, i, j, nwoken):
    """List ``i``, ``j`` (if >= 0) and the balls woken with them (``s.stack[1:nwoken]``) for re-prediction.

    Returns the number listed in ``s.todo``.
    """
    s.todo[0] = i
    n = 1
    if j >= 0:
        s.todo[1] = j
        n = 2
    for k in range(1, nwoken):
        s.todo[n] = s.stack[k]
        n += 1
    return n


@njit(cache=True, inline="always")
def book(rec, c, t, i, j, gn, e, gt, d):
    """Count a collision of contact type ``c``; histogram and log when asked."""
    rec.cnt[c] += 1
    rec.led[c] += d
    # audit energy created (paper mode); the round-off floor of a contact that barely
    # touches creates ~1e-30 J and is not counted
    if d < -1e-9 * 0.5 * rec.prm[P_MASS] * (gn * gn + gt * gt) - 1e-24:
        rec.cnt[N_NEG_D] += 1
        rec.led[L_NEG_D] -= d
    if rec.flg[F_HIST]:
        nb = rec.hist.shape[1]
        if gn > 0.0:
            k = int(np.floor((np.log10(gn) - rec.prm[P_HIST_LOG_LO]) / rec.prm[P_HIST_DLOG]))
            k = min(max(k, 0), nb - 1)
        else:
            k = 0
        rec.hist[c, k] += 1.0
    if rec.flg[F_LOG]:
        k = rec.cnt[N_LOGGED]
        rec.log_t[k] = t
        rec.log_c[k] = c
        rec.log_i[k] = i
        rec.log_j[k] = j
        rec.log_v[k, 0] = gn
        rec.log_v[k, 1] = e
        rec.log_v[k, 2] = gt
        rec.log_v[k, 3] = d
        rec.cnt[N_LOGGED] = k + 1


@njit(cache=True, inline="always")
def pushed(walls, rec, i, t):
    """Whether ball ``i`` is in a blade push at time ``t`` (s): one started at most ``tc`` before ``t``."""
    return walls.rot_push.size > 0 and t - walls.rot_push[i] <= rec.prm[P_TC]


@njit(cache=True, inline="always")
def pass_push(walls, rec, i, j, t):
    """After a collision of ``i`` and ``j`` at ``t`` (s): a push either is in goes on to the other.

    The push keeps the time it started at the blade, so it reaches through a chain of contacts only
    for ``tc`` (a chain touched at the same instant is reached whole).
    """
    if walls.rot_push.size == 0:
        return
    p = max(walls.rot_push[i], walls.rot_push[j])
    if t - p <= rec.prm[P_TC]:
        walls.rot_push[i] = p
        walls.rot_push[j] = p


@njit(cache=True, inline="always")
def put_to_rest(b, rec, i):
    """Freeze ball ``i``: its kinetic energy goes to the rest entry of the ledger."""
    m = rec.prm[P_MASS]
    e = 0.5 * m * (b.vel[i, 0] ** 2 + b.vel[i, 1] ** 2 + b.vel[i, 2] ** 2)
    b.vel[i, 0] = 0.0
    b.vel[i, 1] = 0.0
    b.vel[i, 2] = 0.0
    if b.spin.shape[0] > 0:
        r = rec.prm[P_RADIUS]
        e += 0.5 * rec.prm[P_Q] * m * r * r * (b.spin[i, 0] ** 2 + b.spin[i, 1] ** 2 + b.spin[i, 2] ** 2)
        b.spin[i, 0] = 0.0
        b.spin[i, 1] = 0.0
        b.spin[i, 2] = 0.0
    rec.led[L_REST] += e
    b.resting[i] = 1
    b.count[i] += 1
    rec.cnt[N_RESTS] += 1


@njit(cache=True, inline="always")
def maybe_rest(b, rec, i, nx, ny, nz, held):
    """Put ``i`` to rest after an impact on a support if it rebounds too slowly.

    ``held``: the ball is in a blade push, and only the jam rule applies (hardly moving at all).
    """
    g = rec.prm[P_G]
    if g <= 0.0:
        return
    v_rest = rec.prm[P_V_REST]
    v2 = b.vel[i, 0] ** 2 + b.vel[i, 1] ** 2 + b.vel[i, 2] ** 2
    if v2 < v_rest * v_rest:
        put_to_rest(b, rec, i)  # hardly moving against a fixed surface: held there (jams, corners)
        return
    if held or nz <= rec.prm[P_COS_SUPPORT]:
        return
    vn = b.vel[i, 0] * nx + b.vel[i, 1] * ny + b.vel[i, 2] * nz
    if vn < v_rest:
        put_to_rest(b, rec, i)


@njit(cache=True, inline="always")
def hop(b, rec, i, nx, ny, nz):
    """Keep a ball that stays moving off a fixed surface from sliding along it in ever shorter hops.

    If its normal rebound is below ``v_rest`` (a ball pressed onto a curved wall
    by its own motion, physics.md 4, "whispering gallery"), the velocity is turned
    towards the normal until the rebound is ``v_rest``, at unchanged speed: no
    energy changes, and the hops along the wall keep a finite length.
    """
    if b.resting[i]:
        return
    v_min = rec.prm[P_V_REST]
    vn = b.vel[i, 0] * nx + b.vel[i, 1] * ny + b.vel[i, 2] * nz
    if vn >= v_min or v_min <= 0.0:
        return
    tx = b.vel[i, 0] - vn * nx
    ty = b.vel[i, 1] - vn * ny
    tz = b.vel[i, 2] - vn * nz
    vt2 = tx * tx + ty * ty + tz * tz
    v2 = vn * vn + vt2
    vn_new = min(v_min, np.sqrt(v2))
    f = np.sqrt(max(v2 - vn_new * vn_new, 0.0) / vt2) if vt2 > 0.0 else 0.0
    b.vel[i, 0] = f * tx + vn_new * nx
    b.vel[i, 1] = f * ty + vn_new * ny
    b.vel[i, 2] = f * tz + vn_new * nz


@njit(cache=True)
def wake(b, gr, s, rec, j, t):
    """Wake resting ball ``j`` and, recursively, resting balls touching it from above.

    Returns the number of woken balls, listed in ``s.stack[:n]``.
    """
    sigma = 2.0 * rec.prm[P_RADIUS]
    touch2 = (sigma * (1.0 + 1e-6)) ** 2
    n = 0
    top = 0
    b.resting[j] = 0
    b.t[j] = t
    b.count[j] += 1
    rec.cnt[N_WAKES] += 1
    s.stack[n] = j
    n += 1
    while top < n:
        k = s.stack[top]
        top += 1
        ncell = stencil(gr, s, gr.cell[k], -1, 0)
        for kc in range(ncell):
            shx = s.st_shift[3 * kc]
            shy = s.st_shift[3 * kc + 1]
            m = gr.head[s.st_cell[kc]]
            while m >= 0:
                if b.resting[m] and b.pos[m, 2] > b.pos[k, 2]:
                    dx = b.pos[m, 0] + shx - b.pos[k, 0]
                    dy = b.pos[m, 1] + shy - b.pos[k, 1]
                    dz = b.pos[m, 2] - b.pos[k, 2]
                    if dx * dx + dy * dy + dz * dz < touch2:
                        b.resting[m] = 0
                        b.t[m] = t
                        b.count[m] += 1
                        rec.cnt[N_WAKES] += 1
                        s.stack[n] = m
                        n += 1
                m = gr.nxt[m]
    return n


@njit(cache=True, inline="always")
def min_image(gr, ax, d):
    """Nearest periodic image of a separation component ``d`` (m) along ``ax``."""
    if gr.periodic[ax]:
        ln = gr.length[ax]
        # within a quarter period the image is d itself (d / ln + 0.5 lies in (0.25, 0.75), and d - 0.0
        # is d, a zero's sign included): the division on the collision's critical path is skipped
        if not abs(d) < 0.25 * ln:
            d -= ln * np.floor(d / ln + 0.5)
    return d


@njit(cache=True)
def collide_static_sphere(b, gr, s, walls, laws, rec, i, j, t, nx, ny, nz):
    """Moving ball ``i`` bounces off resting ball ``j`` as off a fixed sphere."""
    empty = laws.tprm[C_BALL_BALL]
    tmode = laws.tmode[C_BALL_BALL] if rec.flg[F_HAS_SPIN] else T_SMOOTH
    gn_in = -(b.vel[i, 0] * nx + b.vel[i, 1] * ny + b.vel[i, 2] * nz)
    e = restitution(laws, C_BALL_BALL, gn_in)
    gn, gt, d, w = ball_wall(
        b.vel, b.spin, i, nx, ny, nz, 0.0, 0.0, 0.0, e, tmode, empty,
        rec.prm[P_MASS], rec.prm[P_RADIUS], rec.prm[P_Q],
    )
    book(rec, C_BALL_BALL, t, i, j, gn, e, gt, d)
    b.count[i] += 1
    b.last_t[i] = t
    maybe_rest(b, rec, i, nx, ny, nz, pushed(walls, rec, i, t))
    hop(b, rec, i, nx, ny, nz)
    s.todo[0] = i
    s.todo[1] = j
    return 2


@njit(cache=True, inline="always")
def collide_balls(b, gr, s, walls, laws, rec, i, j, t):
    """Process the collision of balls ``i`` and ``j`` at time ``t`` (s)."""
    g = rec.prm[P_G]
    radius = rec.prm[P_RADIUS]
    sigma = 2.0 * radius
    if b.resting[i]:
        i, j = j, i  # the moving one first
    advance(b, g, i, t)
    advance(b, g, j, t)
    dx = min_image(gr, 0, b.pos[i, 0] - b.pos[j, 0])
    dy = min_image(gr, 1, b.pos[i, 1] - b.pos[j, 1])
    dz = min_image(gr, 2, b.pos[i, 2] - b.pos[j, 2])
    dist = np.sqrt(dx * dx + dy * dy + dz * dz)
    ov = sigma - dist
    if ov > rec.led[L_MAX_OVERLAP]:
        rec.led[L_MAX_OVERLAP] = ov
    nx = dx / dist
    ny = dy / dist
    nz = dz / dist
    nwoken = 0
    if b.resting[j]:
        gn_in = -(b.vel[i, 0] * nx + b.vel[i, 1] * ny + b.vel[i, 2] * nz)
        v_wake = rec.prm[P_V_WAKE]
        if gn_in < v_wake and not (gn_in > PUSH_WAKE_REL * v_wake and pushed(walls, rec, i, t)):
            return collide_static_sphere(b, gr, s, walls, laws, rec, i, j, t, nx, ny, nz)
        nwoken = wake(b, gr, s, rec, j, t)  # a ball in a blade push moves the resting one, however soft
    gx = b.vel[i, 0] - b.vel[j, 0]
    gy = b.vel[i, 1] - b.vel[j, 1]
    gz = b.vel[i, 2] - b.vel[j, 2]
    gn_in = -(gx * nx + gy * ny + gz * nz)
    tc = rec.prm[P_TC]
    if tc > 0.0 and (t - b.last_t[i] < tc or t - b.last_t[j] < tc):
        e = 1.0
        rec.cnt[N_TC] += 1
    else:
        e = restitution(laws, C_BALL_BALL, gn_in)
    tmode = laws.tmode[C_BALL_BALL] if rec.flg[F_HAS_SPIN] else T_SMOOTH
    gn, gt, d, jn = ball_ball(
        b.vel, b.spin, i, j, nx, ny, nz, e, tmode, laws.tprm[C_BALL_BALL],
        rec.prm[P_MASS], radius, rec.prm[P_Q],
    )
    rec.led[L_VIRIAL] += jn * dist
    pass_push(walls, rec, i, j, t)
    book(rec, C_BALL_BALL, t, i, j, gn, e, gt, d)
    b.count[i] += 1
    b.count[j] += 1
    b.last_t[i] = t
    b.last_t[j] = t
    return _todo(s, i, j, nwoken)


@njit(cache=True, inline="always")
def collide_rotor(b, gr, s, walls, laws, rec, i, w, t):
    """Ball ``i`` hits the turning rotor (wall ``w``) at time ``t`` (s).

    The response is the moving-wall one of :func:`simulator.response.ball_wall` with the surface
    velocity ``Omega(t) x_hat x r_c`` at the contact point (``Omega(t)`` follows a start-up ramp,
    :func:`rotor_omega`); its work ``W`` goes to ``L_WALL_WORK``.
    A resting ball is woken first (with the resting balls on top of it). After a blade hit the
    ball leaves the blade at least at ``v_rest`` relative to the surface; the kinetic energy this
    adds is booked as rotor work, so the ledger stays closed. A blade hit starts a push (module
    docstring: while it lasts the ball wakes what it hits and rests only when jammed). A hub hit
    rests and hops like a drum hit (the hub surface moves only tangentially).
    """
    g = rec.prm[P_G]
    radius = rec.prm[P_RADIUS]
    m = rec.prm[P_MASS]
    nwoken = 0
    if b.resting[i]:
        nwoken = wake(b, gr, s, rec, i, t)
    advance(b, g, i, t)
    x = b.pos[i, 0]
    y = b.pos[i, 1]
    z = b.pos[i, 2]
    d, nx, ny, nz, feat = rotor_contact(walls, x, y, z, b.vel[i, 0], b.vel[i, 1], b.vel[i, 2], t, 1e-9 * radius)
    ov = radius - d
    if ov > rec.led[L_MAX_OVERLAP]:
        rec.led[L_MAX_OVERLAP] = ov
    om = rotor_omega(walls, t)
    cy = y - d * ny
    cz = z - d * nz
    uy = -om * cz
    uz = om * cy
    c = walls.contact[w]
    gn_in = -((b.vel[i, 0]) * nx + (b.vel[i, 1] - uy) * ny + (b.vel[i, 2] - uz) * nz)
    if gn_in <= 0.0 and ov < 0.5 * radius:
        # receding within round-off (the prediction's tolerance): nothing to do, look again
        return _todo(s, i, -1, nwoken)
    e = restitution(laws, c, gn_in)
    tmode = laws.tmode[c] if rec.flg[F_HAS_SPIN] else T_SMOOTH
    gn, gt, dd, work = ball_wall(
        b.vel, b.spin, i, nx, ny, nz, 0.0, uy, uz, e, tmode, laws.tprm[c], m, radius, rec.prm[P_Q],
    )
    rec.led[L_WALL_WORK] += work
    book(rec, c, t, i, w, gn, e, gt, dd)
    b.count[i] += 1
    b.last_t[i] = t
    if feat == FEATURE_HUB:
        maybe_rest(b, rec, i, nx, ny, nz, pushed(walls, rec, i, t))
        hop(b, rec, i, nx, ny, nz)
    else:
        walls.rot_push[i] = t  # a blade push starts (or starts again)
        v_min = rec.prm[P_V_REST]
        gn_out = b.vel[i, 0] * nx + (b.vel[i, 1] - uy) * ny + (b.vel[i, 2] - uz) * nz
        if gn_out < v_min:
            e0 = b.vel[i, 0] ** 2 + b.vel[i, 1] ** 2 + b.vel[i, 2] ** 2
            dv = v_min - gn_out
            b.vel[i, 0] += dv * nx
            b.vel[i, 1] += dv * ny
            b.vel[i, 2] += dv * nz
            e1 = b.vel[i, 0] ** 2 + b.vel[i, 1] ** 2 + b.vel[i, 2] ** 2
            rec.led[L_WALL_WORK] += 0.5 * m * (e1 - e0)
    return _todo(s, i, -1, nwoken)


@njit(cache=True, inline="always")
def collide_wall(b, gr, s, walls, laws, rec, i, w, t):
    """Process the collision of ball ``i`` with wall ``w`` at time ``t`` (s)."""
    if walls.kind[w] == WALL_ROTOR:
        return collide_rotor(b, gr, s, walls, laws, rec, i, w, t)
    g = rec.prm[P_G]
    radius = rec.prm[P_RADIUS]
    advance(b, g, i, t)
    nx, ny, nz, gap = wall_normal(walls, w, b.pos[i, 0], b.pos[i, 1], b.pos[i, 2])
    if walls.kind[w] == WALL_DRUM:
        ov = gap - (walls.par[w, 0] - radius)
    else:
        ov = radius - gap
    if ov > rec.led[L_MAX_OVERLAP]:
        rec.led[L_MAX_OVERLAP] = ov
    c = walls.contact[w]
    gn_in = -(b.vel[i, 0] * nx + b.vel[i, 1] * ny + b.vel[i, 2] * nz)
    e = restitution(laws, c, gn_in)
    tmode = laws.tmode[c] if rec.flg[F_HAS_SPIN] else T_SMOOTH
    # static walls: surface velocity zero (a rotor supplies its own u_w here)
    gn, gt, d, work = ball_wall(
        b.vel, b.spin, i, nx, ny, nz, 0.0, 0.0, 0.0, e, tmode, laws.tprm[c],
        rec.prm[P_MASS], radius, rec.prm[P_Q],
    )
    rec.led[L_WALL_WORK] += work
    book(rec, c, t, i, w, gn, e, gt, d)
    b.count[i] += 1
    b.last_t[i] = t
    maybe_rest(b, rec, i, nx, ny, nz, pushed(walls, rec, i, t))  # a pushed ball rests only when jammed
    if walls.kind[w] != WALL_PLANE:
        hop(b, rec, i, nx, ny, nz)
    s.todo[0] = i
    return 1


@njit(cache=True, inline="always")
def cross_cell(b, gr, s, walls, rec, i, t):
    """Move ball ``i`` into the neighbouring cell it reaches at ``t`` (s).

    Returns the axis and direction of the crossing and the new cell's coordinates.
    """
    advance(b, rec.prm[P_G], i, t)
    # the event row's fields by unsigned flat index, as schedule reads them
    i8 = np.uint64(i) << np.uint64(3)
    i16 = i8 << np.uint64(1)
    ax = np.int64(s.ev_link[i16 + np.uint64(10)])
    d = np.int64(s.ev_link[i16 + np.uint64(11)])
    cx, cy, cz = cell_coords(gr.n, s.bk_link[i8 + np.uint64(6)])
    if ax == 0:
        c = cx + d
    elif ax == 1:
        c = cy + d
    else:
        c = cz + d
    if c < 0:
        c += gr.n[ax]
        b.pos[i, ax] += gr.length[ax]
    elif c >= gr.n[ax]:
        c -= gr.n[ax]
        b.pos[i, ax] -= gr.length[ax]
    if ax == 0:
        cx = c
    elif ax == 1:
        cy = c
    else:
        cz = c
    _cells.remove(gr.head, gr.nxt, gr.prv, gr.cell, i)
    _cells.insert(gr.head, gr.nxt, gr.prv, gr.cell, i, _cells.index_of(gr.n, cx, cy, cz))
    rec.cnt[N_CROSS] += 1
    s.todo[0] = i
    return ax, d, cx, cy, cz


# --------------------------------------------------------------------- the loop


@njit(cache=True)
def predict_all(b, gr, s, walls, rec, t):
    """Predict every ball at time ``t`` (s): moving balls first, then resting ones."""
    for i in range(b.pos.shape[0]):
        if not b.resting[i]:
            predict(b, gr, s, walls, rec, i, t, False, 0, 0)
    for i in range(b.pos.shape[0]):
        if b.resting[i]:
            predict_resting(b, gr, s, walls, rec, i, t)


@njit(cache=True, _nrt=False)
def run_until(b, gr, s, walls, laws, rec, t_stop, max_events, pf_mode=None):
    """Process events with times <= ``t_stop`` (s), at most ``max_events`` of them.

    ``pf_mode``: None (the default), or the mode of :func:`simulator.prefetch.prefetch_event`
    (``Record.flg[F_PREFETCH]``, non-zero), asked for at the start of every event. The two are
    two compiled versions of this function: the test ``pf_mode is not None`` is decided when
    it is compiled (numba prunes a branch on a ``None`` argument), so the version without
    prefetch holds no prefetch code at all (when it did, behind a run-time flag, the box at
    N = 1e4 ran 3-4 % slower).

    Returns
    -------
    int
        Status bits ``kinds.S_*``; ``S_OK`` when ``t_stop`` was reached.
    """
    log_cap = rec.log_t.size
    t_last = -INF
    done = 0
    nt = 0
    while True:
        # the partner counters of the balls the last event re-predicted, asked for at their prediction
        fill_partner_counts(b, s, nt)
        i = s.tree[1]
        t = s.tree_t[1]
        if t != t:
            return S_NAN
        if t > t_stop:
            return S_OK
        if done >= max_events:
            return S_MAX_EVENTS
        if rec.flg[F_LOG] and rec.cnt[N_LOGGED] >= log_cap:
            return S_LOG_FULL
        if t < t_last:
            return S_PAST
        t_last = t
        done += 1
        rec.cnt[N_EVENTS] += 1
        i16 = np.uint64(i) << np.uint64(4)
        kind = s.ev_link[i16 + np.uint64(3)]
        if pf_mode is not None:
            prefetch_event(b, gr, s, pf_mode, rec.flg[F_PARTIAL] != 0, i, kind)
        nt = 1
        pax = -1
        pdir = 0
        kcx = np.int64(-1)  # the new cell's coordinates after a crossing (-1: not known)
        kcy = np.int64(0)
        kcz = np.int64(0)
        if kind == K_CELL:
            pax, pdir, kcx, kcy, kcz = cross_cell(b, gr, s, walls, rec, i, t)
        elif kind == K_BALL:
            j = np.int64(s.ev_link[i16 + np.uint64(4)])
            if s.nb_link[(np.uint64(j) << np.uint64(4)) + np.uint64(15)] != s.ev_link[i16 + np.uint64(5)]:
                rec.cnt[N_STALE] += 1
                s.todo[0] = i
            else:
                nt = collide_balls(b, gr, s, walls, laws, rec, i, j, t)
        elif kind == K_WALL:
            nt = collide_wall(b, gr, s, walls, laws, rec, i, s.cand_p[i], t)
        elif kind == K_RECHECK:
            advance(b, rec.prm[P_G], i, t)
            s.todo[0] = i
        else:
            _queue.update_rows(s.tree_row, s.tree_link, i, INF)
            nt = 0
        # the balls the event touched are re-predicted here, at the loop's one call site of predict
        partial = pax >= 0 and rec.flg[F_PARTIAL] != 0
        for k in range(nt):
            predict(b, gr, s, walls, rec, s.todo[k], t, partial, pax, pdir, True, kcx, kcy, kcz)
