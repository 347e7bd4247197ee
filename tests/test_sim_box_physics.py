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


@pytest.mark.parametrize("phi,cell_width", [(0.1, None), (0.3, None), (0.1, 1.5)],
                         ids=["0.1", "0.3", "0.1-cells-1.5-diameters"])
def test_elastic_box_against_kinetic_theory(phi, cell_width):
    """Also with cells wider than the default (another floating-point path, the same physics)."""
    sc = box_scene(phi)
    system, _ = build_system(sc, cell_width_factor=cell_width)
    if cell_width is not None:
        assert system.grid.width.min() >= cell_width * SIGMA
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


@pytest.mark.parametrize("seed", [5, 7])
def test_haff_cooling_e09(seed):
    """Homogeneous cooling at e_n = 0.9: T(t) = T0 / (1 + t / t0)^2, t0 = 6 / ((1 - e^2) nu_E).

    Dilute (packing 0.05, 4000 balls: box edge about 13 mean free paths) so the
    cooling state stays homogeneous while T falls to 6 % (3 t0, about 44
    collisions per ball). At packing 0.1 the measured temperature runs 2-4 %
    above Haff from about t0 on; the collision frequency and the mean loss per
    collision both come out about 1 % below their Maxwellian, uncorrelated
    values (pre-collision velocity correlations of the inelastic gas, which
    Haff's law leaves out), and shear modes start to grow in a 2000-ball box.
    """
    n, phi, e_n = 4000, 0.05, 0.9
    sc = load_scene({
        "scene": {"type": "box", "duration_s": 1.0, "seed": seed},
        "balls": {"count": n, "radius_m": R, "density_kg_m3": 7800.0, "speed_mps": 1.0},
        "box": {"packing_fraction": phi, "periodic": True},
        "contact": {"ball_ball": {"e_n": 1.0}},
        "collapse": {"tc_s": 0.0},
    })
    system, _ = build_system(sc)
    m = system.mass
    n_density = n / float(np.prod(system.grid.length))
    t = system.time
    while system.rec.cnt[C_BALL_BALL] < 20 * n:  # equilibrate: Maxwellian start
        t += 0.01
        system.run_to(t)
    # switch to e_n = 0.9 from the equilibrated elastic state (constant law: parameter 3)
    system.laws.en_prm[C_BALL_BALL, 3] = e_n
    system.rec.prm[P_TC] = 0.0
    _, vel = system.snapshot()
    kt0 = peculiar_kt(vel, m)
    nu0 = 4 * n_density * SIGMA**2 * g_cs(phi) * math.sqrt(math.pi * kt0 / m)
    t_haff = 6 / ((1 - e_n**2) * nu0)
    t_start = system.time
    ratios = []
    for k in range(1, 31):
        t = t_start + k * 0.1 * t_haff
        system.run_to(t)
        _, vel = system.snapshot()
        ratios.append(peculiar_kt(vel, m) / (kt0 / (1 + (t - t_start) / t_haff) ** 2))
    ratios = np.array(ratios)
    assert np.abs(ratios - 1).max() < 0.03, ratios
    # the temperature really fell: a run that lost too little (or nothing) fails above
    assert peculiar_kt(vel, m) < 0.1 * kt0
