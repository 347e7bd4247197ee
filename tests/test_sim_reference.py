"""Fast algorithms against naive references kept here: queue, collision times, the whole event loop."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simulator import queue as Q
from simulator.kinds import N_CONTACT, Contact, WallKind
from simulator.predict import drum_time, first_contact_poly4, pair_time, quadratic_gap_time, sphere_static_time
from simulator.system import ContactLaw, System

# ----------------------------------------------------------------- queue vs a sorted list


def test_tournament_tree_matches_a_sorted_list(rng):
    n = 37
    tree, tree_t = Q.new_tree(n)
    times = np.full(n, np.inf)
    for _ in range(3000):
        i = int(rng.integers(n))
        t = float(rng.choice([np.inf, rng.random(), round(rng.random(), 1)]))
        times[i] = t
        Q.update(tree, tree_t, i, t)
        ref = sorted((times[k], k) for k in range(n))[0]  # the naive queue: sort everything
        assert tree_t[1] == ref[0]
        if np.isfinite(ref[0]):
            assert tree[1] == ref[1]  # ties go to the lowest index


# ----------------------------------------------------------------- collision times vs oracles


def oracle_first_contact(h, t_hi, n=200_001):
    """First sign change from >0 to <=0 of h on a fine grid (brute force), or inf."""
    t = np.linspace(0.0, t_hi, n)
    v = h(t)
    if v[0] <= 0:
        return None  # logical-state cases are tested separately
    k = np.nonzero(v <= 0)[0]
    return t[k[0]] if k.size else np.inf


finite = st.floats(-1.0, 1.0, allow_nan=False).filter(lambda x: x == 0.0 or abs(x) > 1e-6)


@settings(max_examples=300, deadline=None)
@given(finite, finite, finite, finite, finite, finite)
def test_pair_time_against_the_quadratic_roots(x, y, z, vx, vy, vz):
    sigma2 = 0.25
    d = np.array([x, y, z]) * 2.0
    v = np.array([vx, vy, vz]) * 3.0
    t = pair_time(*d, *v, sigma2)
    c = d @ d - sigma2
    b = d @ v
    a = v @ v
    if c <= 0:
        assert t == (0.0 if b < 0 else np.inf)
        return
    disc = b * b - a * c
    if b >= 0 or disc < 0:
        assert t == np.inf
    else:
        ref = (-b - math.sqrt(disc)) / a  # the textbook (cancelling) root
        assert t == pytest.approx(ref, rel=1e-9, abs=1e-15)
        r = d + v * t
        assert abs(r @ r - sigma2) < 1e-12


@settings(max_examples=300, deadline=None)
@given(st.floats(1e-6, 1.0), finite, st.floats(-10.0, 10.0))
def test_plane_under_gravity_against_brute_force(h0, h1, h2):
    t = quadratic_gap_time(h0, h1 * 3, h2)
    ref = oracle_first_contact(lambda s: h0 + h1 * 3 * s + 0.5 * h2 * s * s, 10.0)
    if ref == np.inf:
        assert t > 10.0 * (1 - 1e-4)
    else:
        assert abs(t - ref) <= 10.0 / 200_000 * 1.01


def test_plane_logical_states():
    assert quadratic_gap_time(-1e-15, -1.0, 0.0) == 0.0  # overlapping and approaching: now
    assert quadratic_gap_time(-1e-15, 1.0, 0.0) == np.inf  # overlapping, separating, no force back
    t = quadratic_gap_time(-1e-15, 1.0, -9.81)  # separates, then falls back: the later root
    assert t == pytest.approx(2 / 9.81, rel=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 2 * math.pi), st.floats(0.0, 0.999), finite, finite, st.sampled_from([0.0, 1e-3, 9.81, 20.0]))
def test_drum_quartic_against_brute_force(phi, r, vy, vz, g):
    rc = 0.06
    y0, z0 = r * rc * math.cos(phi), r * rc * math.sin(phi)
    vy, vz = vy * 2, vz * 2
    t = drum_time(y0, z0, vy, vz, g, rc, np.inf)
    h = lambda s: rc**2 - (y0 + vy * s) ** 2 - (z0 + vz * s - 0.5 * g * s * s) ** 2  # noqa: E731
    if g == 0 and vy == 0 and vz == 0:
        assert t == np.inf
        return
    t_hi = 2.2 * t if np.isfinite(t) else 1.0
    ref = oracle_first_contact(h, t_hi)
    assert np.isfinite(t)  # inside a drum a contact always comes
    assert abs(t - ref) <= t_hi / 200_000 * 1.01 + 1e-15
    assert abs(h(t)) < 1e-12 * rc**2


def test_quartic_grazing_and_double_roots():
    # h = (t - 1)^2 (t - 3)^2 - eps: two close roots either side of t = 1 (a grazing pass)
    for eps in (1e-6, 1e-10):
        c = np.polynomial.polynomial.polyfromroots([1, 1, 3, 3])
        c[0] -= eps
        t = first_contact_poly4(*c, 10.0)
        assert t == pytest.approx(1 - math.sqrt(eps) / 2, rel=1e-6)
    # touching without crossing (h >= 0 everywhere): no contact
    c = np.polynomial.polynomial.polyfromroots([1, 1, 3, 3])
    c[0] += 1e-12
    assert first_contact_poly4(*c, 10.0) == np.inf


def test_falling_ball_onto_a_fixed_sphere():
    # ball 1 cm above a fixed sphere (contact distance 5 mm), at rest, gravity 9.81
    t = sphere_static_time(0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 9.81, 0.005**2, 1.0)
    assert t == pytest.approx(math.sqrt(2 * 0.005 / 9.81), rel=1e-12)
    # a ball passing beside it misses
    assert sphere_static_time(0.006, 0.0, 0.01, 0.0, 0.0, 0.0, 9.81, 0.005**2, 1.0) == np.inf


# ----------------------------------------------------------------- the event loop vs a naive simulator


def naive_run(pos, vel, radius, box, periodic, e_n, n_coll):
    """O(N^2) reference: every step searches every pair (and images, walls) for the next collision."""
    pos = pos.copy()
    vel = vel.copy()
    n = len(pos)
    sigma2 = (2 * radius) ** 2
    t_now = 0.0
    out = []
    shifts = [np.zeros(3)]
    if periodic:
        shifts = [np.array([a, b, c]) * box for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)]
    last = None
    while len(out) < n_coll:
        best = (np.inf, None, None)
        # every pair and every periodic image at once, textbook root (numpy)
        iu, ju = np.triu_indices(n, 1)
        for sh in shifts:
            d = pos[iu] - pos[ju] - sh
            v = vel[iu] - vel[ju]
            b = (d * v).sum(1)
            a = (v * v).sum(1)
            c = (d * d).sum(1) - sigma2
            disc = b * b - a * c
            ok = (b < 0) & (disc >= 0)
            t = np.full(b.shape, np.inf)
            t[ok] = np.maximum((-b[ok] - np.sqrt(disc[ok])) / a[ok], 0.0)
            k = int(np.argmin(t))
            if t[k] < best[0]:
                best = (t[k], ("b", int(iu[k]), int(ju[k])), sh)
        if not periodic:
            for ax in range(3):
                for side in (0, 1):
                    gap = pos[:, ax] - radius if side == 0 else box[ax] - radius - pos[:, ax]
                    rate = vel[:, ax] if side == 0 else -vel[:, ax]
                    t = np.where(rate < 0, np.maximum(gap, 0.0) / np.where(rate < 0, -rate, 1.0), np.inf)
                    k = int(np.argmin(t))
                    if t[k] < best[0]:
                        best = (t[k], ("w", k, 2 * ax + side), None)
        dt, what, sh = best
        pos += vel * dt
        t_now += dt
        if what[0] == "b":
            _, i, j = what
            d = pos[i] - pos[j] - sh
            nrm = d / np.linalg.norm(d)
            gn = (vel[i] - vel[j]) @ nrm
            vel[i] -= 0.5 * (1 + e_n) * gn * nrm
            vel[j] += 0.5 * (1 + e_n) * gn * nrm
            out.append((t_now, min(i, j), max(i, j)))
        else:
            _, i, w = what
            vel[i, w // 2] *= -e_n
            out.append((t_now, i, -1 - w))
        if periodic:
            pos = np.mod(pos, box)
        assert what != last or dt > 0
        last = what
    return out


@pytest.mark.parametrize("periodic", [True, False])
def test_event_loop_matches_the_naive_simulator(periodic, rng):
    from simulator.initial import box_positions, random_directions

    n, radius = 40, 0.0025
    box = np.array([0.04, 0.035, 0.03])
    pos = box_positions(box, [periodic] * 3, n, radius, rng)
    vel = random_directions(n, 1.0, rng)
    e_n = 0.9
    walls = []
    if not periodic:
        for ax in range(3):
            nrm = [0.0, 0.0, 0.0]
            nrm[ax] = 1.0
            walls.append((WallKind.PLANE, Contact.BALL_WALL, tuple(nrm) + (0.0,)))
            nrm[ax] = -1.0
            walls.append((WallKind.PLANE, Contact.BALL_WALL, tuple(nrm) + (-box[ax],)))
    laws = [ContactLaw.constant(e_n) for _ in range(N_CONTACT)]
    s = System(pos, vel, radius, 1e-3, np.zeros(3), box, [periodic] * 3, walls, laws, log_capacity=10_000)
    s.run_to(0.2)
    log = s.event_log()
    ref = naive_run(pos, vel, radius, box, periodic, e_n, 150)
    for k, (t_ref, a, b) in enumerate(ref):
        t, i, j, c = log["t_s"][k], log["i"][k], log["j"][k], log["contact"][k]
        assert t == pytest.approx(t_ref, rel=1e-9), k
        if b < 0:
            assert c == Contact.BALL_WALL and i == a
        else:
            assert c == Contact.BALL_BALL and (min(i, j), max(i, j)) == (a, b), k
