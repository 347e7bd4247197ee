"""The missed-ball causes of the chamber benchmark (benchmarks/track_chamber_misses.py)."""

import math

import numpy as np


def test_a_detection_is_shared_pulled_or_a_neighbours_own(load_benchmark):
    mod = load_benchmark("track_chamber_misses")
    r = 10.0
    # missed ball 0 with, in turn: a detection on it given to ball 1 hidden behind (0.3 r apart);
    # one between it and ball 1 (0.7 r from it, 0.3 r off ball 1); ball 1's own detection a radius
    # away; a detection 0.7 r off it matched to no ball (ball 1 a radius away with its own); nothing
    # within a radius
    txy = np.array([[100.0, 100.0], [103.0, 100.0]])
    cases = [
        (np.array([[101.0, 100.0]]), np.array([-1, 0]), "shared", 1),
        (np.array([[107.0, 100.0]]), np.array([-1, 0]), "shared", 1),
        (np.array([[110.0, 100.0]]), np.array([-1, 0]), "none", 1),
        (np.array([[100.0, 107.0], [110.0, 100.0]]), np.array([-1, 1]), "pulled", -1),
        (np.array([[100.0, 112.0]]), np.array([-1, -1]), "none", -1),
        (np.zeros((0, 2)), np.array([-1, -1]), "none", -1),
    ]
    far = np.array([[100.0, 100.0], [110.0, 100.0]])  # ball 1 a radius away: its own detection on it
    for k, (dxy, match_of, kind, other) in enumerate(cases):
        t = far if k in (2, 3) else txy
        assert mod.detection_kind(0, t, dxy, match_of, r) == (kind, other), k


def test_blade_gap_against_sampled_outlines(rng, load_benchmark):
    """The gap between a ball's outline and a blade's (a rectangle from root to tip, half thickness
    wide, turned by theta) in the wall plane, against the distance between points sampled on both."""
    mod = load_benchmark("track_chamber_misses")
    for _ in range(30):
        th = rng.uniform(0, 2 * math.pi)
        c, s = math.cos(th), math.sin(th)
        hb, root, tip = 0.0025, 0.014, 0.05
        blades = np.array([[c, s, hb, root, tip, -0.01, 0.01]])
        y, z = rng.uniform(-0.06, 0.06, 2)
        rb = 0.0025
        gap, front, u = mod._blade_gap(blades, y, z, -0.02, rb)
        assert not mod._blade_gap(blades, y, z, 0.02, rb)[1]  # a ball nearer the camera than the blade
        # brute force: the blade strip sampled densely, the nearest sample's distance less the radius
        sw, ww = np.meshgrid(np.linspace(root, tip, 801), np.linspace(-hb, hb, 41))
        py, pz = sw * c - ww * s, sw * s + ww * c
        d = np.hypot(py - y, pz - z)
        inside = root <= y * c + z * s <= tip and abs(-y * s + z * c) <= hb
        want = -rb if inside else float(d.min()) - rb
        assert abs(gap - want) < 5e-5, (th, y, z, gap, want)
        assert front  # the blade (x -0.01 .. 0.01 m) is nearer the camera (at +x) than a ball at -0.02 m
        if not inside and want > 1e-3:
            j = np.unravel_index(np.argmin(d), d.shape)
            v = np.array([py[j] - y, -(pz[j] - z)])  # image: x right = +y, y down = -z
            assert np.dot(u, v / np.linalg.norm(v)) > 0.999
