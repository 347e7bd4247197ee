"""Names of the things the engine distinguishes: event kinds, wall kinds, contact types.

Every kernel uses the plain-int copies (``K_*``, ``WALL_*``, ``C_*``) because numba
folds module-level ints into constants; Python code uses the IntEnums.

A rotor (issue 4) is one more :class:`WallKind` with its own prediction and
surface velocity; the engine's dispatch is on the kind, so nothing else changes.
"""

from __future__ import annotations

from enum import IntEnum


class EventKind(IntEnum):
    """What a ball's next scheduled event is."""

    NONE = 0  #: nothing scheduled (resting ball, or no partner ever)
    BALL = 1  #: collision with another ball
    WALL = 2  #: collision with a wall (plane, drum, ...)
    CELL = 3  #: crossing into a neighbouring cell
    RECHECK = 4  #: rotor search gave up before the horizon: predict again then


class WallKind(IntEnum):
    """Geometry of a static or moving wall; selects prediction and normal."""

    PLANE = 0  #: half space n.r >= d; par = [nx, ny, nz, d]
    DRUM = 1  #: inside of a cylinder on the x axis; par = [radius]
    ROTOR = 2  #: the turning hub and blades (``Walls.rot_*``); at most one per system


class Contact(IntEnum):
    """Collision types for counts, restitution laws and the energy ledger."""

    BALL_BALL = 0
    BALL_WALL = 1
    BALL_PLATE = 2
    BALL_DRUM = 3
    BALL_ROTOR = 4


CONTACT_NAMES = tuple(c.name.lower() for c in Contact)
N_CONTACT = len(Contact)

K_NONE = int(EventKind.NONE)
K_BALL = int(EventKind.BALL)
K_WALL = int(EventKind.WALL)
K_CELL = int(EventKind.CELL)
K_RECHECK = int(EventKind.RECHECK)

WALL_PLANE = int(WallKind.PLANE)
WALL_DRUM = int(WallKind.DRUM)
WALL_ROTOR = int(WallKind.ROTOR)

C_BALL_BALL = int(Contact.BALL_BALL)


class Tangential(IntEnum):
    """Tangential response law of a contact pair (physics.md 1.1-1.4)."""

    SMOOTH = 0  #: no tangential impulse (e_t = 1); no spin arrays kept
    CONSTANT = 1  #: consistent impulse form with constant beta = -e_t
    FRICTION = 2  #: Walton: Coulomb mu and maximal beta0, sticking or sliding
    PAPER = 3  #: the founding paper's printed equations, verbatim


T_SMOOTH = int(Tangential.SMOOTH)
T_CONSTANT = int(Tangential.CONSTANT)
T_FRICTION = int(Tangential.FRICTION)
T_PAPER = int(Tangential.PAPER)

# ---- float parameter vector ``prm`` (indices)
P_G = 0  #: gravity magnitude along -z, m/s^2
P_RADIUS = 1  #: ball radius, m
P_MASS = 2  #: ball mass, kg
P_Q = 3  #: moment of inertia factor I = q m R^2
P_TC = 4  #: TC model: a collision is elastic if a ball collided less than this ago, s
P_V_REST = 5  #: rest threshold for normal rebound speed against a support, m/s
P_V_WAKE = 6  #: normal speed that wakes a resting ball, m/s
P_COS_SUPPORT = 7  #: a contact supports a ball if n_z >= this
P_HIST_LOG_LO = 8  #: log10 of the lowest impact-speed bin edge (m/s)
P_HIST_DLOG = 9  #: bin width in log10
N_PRM = 10

# ---- integer flags ``flg``
F_HAS_SPIN = 0
F_HIST = 1  #: impact-velocity histograms on
F_LOG = 2  #: event log on
F_PARTIAL = 3  #: partial re-prediction after a cell crossing allowed (no gravity)
F_PREFETCH = 4  #: bits: 1 = prefetch the next event's rows, 2 = this event's coming misses (``simulator.prefetch``)
N_FLG = 5

# ---- float ledger ``led``: dissipated per contact type first, then:
L_REST = N_CONTACT  #: kinetic energy removed when balls are put to rest, J
L_WALL_WORK = N_CONTACT + 1  #: work done by moving walls, J
L_VIRIAL = N_CONTACT + 2  #: sum of J . r_12 over ball-ball collisions, J
L_MAX_OVERLAP = N_CONTACT + 3  #: deepest overlap seen at a contact, m
L_NEG_D = N_CONTACT + 4  #: energy created by D < 0 events (paper mode), J
N_LED = N_CONTACT + 5

# ---- integer counters ``cnt``: collisions per contact type first, then:
N_EVENTS = N_CONTACT  #: events popped from the queue (all kinds)
N_CROSS = N_CONTACT + 1  #: cell crossings
N_STALE = N_CONTACT + 2  #: invalidated events
N_RESTS = N_CONTACT + 3  #: balls put to rest
N_WAKES = N_CONTACT + 4  #: resting balls woken
N_TC = N_CONTACT + 5  #: collisions made elastic by the TC rule
N_NEG_D = N_CONTACT + 6  #: events with D < 0 (paper mode)
N_LOGGED = N_CONTACT + 7  #: entries in the event log buffer
N_CNT = N_CONTACT + 8

# ---- kernel status bits
S_OK = 0
S_LOG_FULL = 1
S_MAX_EVENTS = 2
S_NAN = 4
S_PAST = 8
