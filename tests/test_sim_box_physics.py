"""Elastic and inelastic periodic boxes against kinetic theory (physics.md 5.1, 5.2).

N = 2000 smooth spheres, packing fractions 0.1 and 0.3: energy conservation,
no overlap, Enskog collision rate, Carnahan-Starling pressure from the
collision virial, Maxwell-Boltzmann speeds; Haff's law for e_n = 0.9.
"""

import math

import numpy as np
import pytest
from scipy import stats
from scipy.spatial import cKDTree

from simulator.driver import build_system
from simulator.kinds import C_BALL_BALL, L_MAX_OVERLAP, L_VIRIAL, P_TC
from simulator.scene import load_scene

N = 2000
R = 0.0025
SIGMA = 2 * R


def box_scene(phi, e_n=1.0, seed=3):
    return load_scene({
        "scene": {"type": "box", "duration_s": 1.0, "seed": seed},
        "balls": {"count": N, "radius_m": R, "density_kg_m3": 7800.0, "speed_mps": 1.0},
        "box": {"packing_fraction": phi, "periodic": True},
        "contact": {"ball_ball": {"e_n": e_n}},
        "collapse": {"tc_s": 0.0},
    })


def g_cs(phi):
    return (1 - phi / 2) / (1 - phi) ** 3


def z_cs(phi):
    return (1 + phi + phi**2 - phi**3) / (1 - phi) ** 3


def peculiar_kt(vel, m):
    v = vel - vel.mean(axis=0)
    return m * float(np.mean(v * v))


def min_distance(pos, box):
    tree = cKDTree(np.mod(pos, box), boxsize=box)
    d, _ = tree.query(np.mod(pos, box), k=2)
    return float(d[:, 1].min())


def run_collisions(system, n_coll, chunk):
    """Run in chunks of ``chunk`` s until ``n_coll`` more ball-ball collisions happened."""
    c0 = system.rec.cnt[C_BALL_BALL]
    t = system.time
    overlaps = []
    while system.rec.cnt[C_BALL_BALL] - c0 < n_coll:
        t += chunk
        system.run_to(t)
        pos, _ = system.snapshot()
        overlaps.append(SIGMA - min_distance(pos, system.grid.length))
    return max(overlaps)


@pytest.mark.parametrize("phi", [0.1, 0.3])
def test_elastic_box_against_kinetic_theory(phi):
    sc = box_scene(phi)
    system, _ = build_system(sc)
    m = system.mass
    box = system.grid.length
    n_density = N / float(np.prod(box))
    # equilibrate: about 20 collisions per ball
    run_collisions(system, 20 * N, 0.01)
    e_start = sum(system.energies())
    _, vel = system.snapshot()
    kt = peculiar_kt(vel, m)
    t0 = system.time
    c0 = int(system.rec.cnt[C_BALL_BALL])
    vir0 = float(system.rec.led[L_VIRIAL])
    speeds = []
    # 10^6 collisions; check distances every chunk with an independent all-neighbours query
    nu_e = 4 * n_density * SIGMA**2 * g_cs(phi) * math.sqrt(math.pi * kt / m)
    chunk = 200 * N / (N * nu_e / 2)  # about 200 collisions per ball per chunk
    worst = -np.inf
    while system.rec.cnt[C_BALL_BALL] - c0 < 1_000_000:
        worst = max(worst, run_collisions(system, 1, chunk))
        _, vel = system.snapshot()
        speeds.append(np.sqrt(((vel - vel.mean(0)) ** 2).sum(1)))
    dt = system.time - t0
    n_coll = int(system.rec.cnt[C_BALL_BALL]) - c0
    # energy constant to 1e-12 relative over 10^6 collisions
    e_end = sum(system.energies())
    assert abs(e_end - e_start) / e_start < 1e-12
    # no overlap deeper than 1e-9 R, ever (at contacts and at every check)
    assert system.rec.led[L_MAX_OVERLAP] < 1e-9 * R
    assert worst < 1e-9 * R
    # Enskog collision rate with the Carnahan-Starling contact value
    rate = n_coll / dt
    rate_theory = N * nu_e / 2
    assert abs(rate / rate_theory - 1) < 0.02, (rate, rate_theory)
    # pressure from the collision virial against Carnahan-Starling
    vir = float(system.rec.led[L_VIRIAL]) - vir0
    z = 1 + vir / (3 * N * kt * dt)
    assert abs(z / z_cs(phi) - 1) < 0.01, (z, z_cs(phi))
    # Maxwell-Boltzmann speeds: KS test on one snapshot passes, a 10 % hotter MB fails
    s = speeds[-1]
    scale = math.sqrt(kt / m)
    assert stats.kstest(s, stats.maxwell(scale=scale).cdf).pvalue > 1e-3
    assert stats.kstest(s, stats.maxwell(scale=scale * math.sqrt(1.1)).cdf).pvalue < 1e-3
    # the equal-speed start is rejected by the same test
    assert stats.kstest(np.full(N, np.median(s)) * (1 + 1e-3 * np.arange(N) / N),
                        stats.maxwell(scale=scale).cdf).pvalue < 1e-3


def test_haff_cooling_e09():
    phi = 0.1
    e_n = 0.9
    sc = box_scene(phi, e_n=1.0, seed=5)
    system, _ = build_system(sc)
    m = system.mass
    n_density = N / float(np.prod(system.grid.length))
    run_collisions(system, 20 * N, 0.01)
    # switch to e_n = 0.9 from the equilibrated elastic state (constant law: parameter 3)
    system.laws.en_prm[C_BALL_BALL, 3] = e_n
    system.rec.prm[P_TC] = 0.0
    _, vel = system.snapshot()
    kt0 = peculiar_kt(vel, m)
    nu0 = 4 * n_density * SIGMA**2 * g_cs(phi) * math.sqrt(math.pi * kt0 / m)
    t_haff = 6 / ((1 - e_n**2) * nu0)
    t_start = system.time
    worst = 0.0
    # the homogeneous phase: up to 0.5 t0 (T falls to 44 %). Later the measured
    # temperature runs 3-5 % above Haff (slower loss per collision than Maxwellian
    # pairs would give: velocity correlations and long-wave shear modes build up).
    for k in range(1, 11):
        t = t_start + k * 0.05 * t_haff
        system.run_to(t)
        _, vel = system.snapshot()
        ratio = peculiar_kt(vel, m) / (kt0 / (1 + (t - t_start) / t_haff) ** 2)
        worst = max(worst, abs(ratio - 1))
    assert worst < 0.03, worst
