"""Rotor geometry: exact blade distance against a naive search, features, and the [rotor] table."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simulator.rotor_geometry import (
    FEATURE_INSIDE, REFERENCE_ROTOR, FeatureKind, blade_distance, blade_root_s, box_signed_distance,
    feature_kind, feature_sides, hub_distance, rotor_from_dict)

BOX = (-0.0125, 0.0125, blade_root_s(0.0025, 0.015), 0.05, 0.0025)  # x_lo, x_hi, s_lo, s_hi, hw


def _naive_box_distance(q, box, n=41):
    """Smallest distance from q to a dense grid on the box surface (and containment by inequalities)."""
    x_lo, x_hi, s_lo, s_hi, hw = box
    lo = np.array([x_lo, s_lo, -hw])
    hi = np.array([x_hi, s_hi, hw])
    best = np.inf
    for axis in range(3):
        for side in (lo[axis], hi[axis]):
            axes = [a for a in range(3) if a != axis]
            g1 = np.linspace(lo[axes[0]], hi[axes[0]], n)
            g2 = np.linspace(lo[axes[1]], hi[axes[1]], n)
            pts = np.empty((n * n, 3))
            pts[:, axis] = side
            pts[:, axes[0]] = np.repeat(g1, n)
            pts[:, axes[1]] = np.tile(g2, n)
            best = min(best, np.min(np.linalg.norm(pts - q, axis=1)))
    inside = bool(np.all(q >= lo) and np.all(q <= hi))
    return -best if inside else best


coord = st.floats(-0.08, 0.08, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(coord, coord, coord)
def test_box_distance_matches_naive_surface_search(x, s, w):
    q = np.array([x, s, w])
    d, nx, ns, nw, feat = box_signed_distance(x, s, w, *BOX)
    naive = _naive_box_distance(q, BOX)
    # the grid spacing bounds the naive error from above: it can only overestimate |d|
    spacing = max(BOX[1] - BOX[0], BOX[3] - BOX[2]) / 40
    assert abs(d) <= abs(naive) + 1e-12
    assert abs(naive) - abs(d) <= spacing
    assert math.copysign(1.0, d) == math.copysign(1.0, naive) or abs(d) < 1e-12
    # the closest point q - d n lies on the surface, and n is a unit vector
    assert abs(math.sqrt(nx * nx + ns * ns + nw * nw) - 1.0) < 1e-12
    c = q - d * np.array([nx, ns, nw])
    lo = np.array([BOX[0], BOX[2], -BOX[4]])
    hi = np.array([BOX[1], BOX[3], BOX[4]])
    assert np.all(c >= lo - 1e-12) and np.all(c <= hi + 1e-12)
    assert np.min(np.minimum(np.abs(c - lo), np.abs(c - hi))) < 1e-12
    if d > 0:
        assert feat != FEATURE_INSIDE
        # the feature's sides agree with where the point lies
        ix, i_s, iw = feature_sides(feat)
        for side, v, a, b in ((ix, x, BOX[0], BOX[1]), (i_s, s, BOX[2], BOX[3]), (iw, w, -BOX[4], BOX[4])):
            assert side == (-1 if v < a else (1 if v > b else 0))


def test_features_of_named_points():
    x_lo, x_hi, s_lo, s_hi, hw = BOX
    cases = [
        ((0.0, 0.03, 0.01), FeatureKind.FACE),
        ((0.0, 0.06, 0.0), FeatureKind.TIP_FACE),
        ((0.02, 0.03, 0.0), FeatureKind.END_FACE),
        ((0.0, 0.06, 0.01), FeatureKind.TIP_EDGE),
        ((0.02, 0.03, -0.01), FeatureKind.END_EDGE),
        ((-0.02, 0.06, 0.0), FeatureKind.END_TIP_EDGE),
        ((0.02, 0.06, 0.01), FeatureKind.TIP_CORNER),
        ((0.0, 0.0, 0.0), FeatureKind.ROOT),
        ((0.0, 0.03, 0.0), FeatureKind.INSIDE),
    ]
    for (x, s, w), kind in cases:
        assert feature_kind(box_signed_distance(x, s, w, *BOX)[4]) == kind


def test_blade_distance_in_the_lab_follows_the_rotation():
    rot = rotor_from_dict({**REFERENCE_ROTOR, "rpm": 600.0})
    k = 2
    t = 0.0137
    th = rot.blade_angle(k, t)
    xm = 0.5 * (rot.x_lo_m[k] + rot.x_hi_m[k])
    s_hat = np.array([0.0, math.cos(th), math.sin(th)])
    w_hat = np.array([0.0, -math.sin(th), math.cos(th)])
    p = np.array([xm, 0.0, 0.0]) + 0.03 * s_hat + 0.01 * w_hat
    r = blade_distance(rot, k, p, t)
    assert r.kind == FeatureKind.FACE
    assert abs(r.distance_m - (0.01 - rot.half_thickness_m[k])) < 1e-15
    np.testing.assert_allclose(r.normal, w_hat, atol=1e-15)
    np.testing.assert_allclose(r.closest_point_m, p - (0.01 - rot.half_thickness_m[k]) * w_hat, atol=1e-15)
    # beyond the tip corner
    p2 = np.array([rot.x_hi_m[k] + 0.003, 0, 0]) + 0.054 * s_hat - 0.006 * w_hat
    r2 = blade_distance(rot, k, p2, t)
    assert r2.kind == FeatureKind.TIP_CORNER
    assert abs(r2.distance_m - math.sqrt(0.003 ** 2 + 0.004 ** 2 + 0.0035 ** 2)) < 1e-15
    assert abs(hub_distance(rot, [0.0, 0.03, 0.04]) - (0.05 - 0.015)) < 1e-15


def test_root_end_is_buried_in_the_hub():
    """Any point touching the root end (within R) also touches the hub (within R)."""
    rng = np.random.default_rng(3)
    rot = rotor_from_dict(REFERENCE_ROTOR)
    radius = 0.0025
    for _ in range(2000):
        p = np.array([rng.uniform(-0.08, 0.08), *rng.uniform(-0.03, 0.03, 2)])
        r = blade_distance(rot, 0, p, 0.0)
        if r.kind == FeatureKind.ROOT and 0 < r.distance_m <= radius:
            assert hub_distance(rot, p) <= radius + 1e-15


def test_reference_rotor_defaults():
    rot = rotor_from_dict(REFERENCE_ROTOR)
    assert rot.n_blades == 4
    assert abs(rot.omega_radps - 1300 * 2 * math.pi / 60) < 1e-12
    np.testing.assert_allclose(np.degrees(rot.theta0_rad), [0, 90, 180, 270])
    np.testing.assert_allclose(rot.x_hi_m - rot.x_lo_m, 0.025)
    # staggered along the shaft, no axial overlap, centred on x = 0, inside a 0.15 m drum
    assert np.all(np.diff(rot.x_lo_m) > 0) and np.all(rot.x_lo_m[1:] >= rot.x_hi_m[:-1])
    assert abs(rot.x_lo_m[0] + rot.x_hi_m[-1]) < 1e-15 and rot.x_hi_m[-1] < 0.075
    np.testing.assert_allclose(rot.half_thickness_m, 0.0025)
    assert rot.reach_radius_m == pytest.approx(math.hypot(0.05, 0.0025))


@pytest.mark.parametrize("change, words", [
    ({"blades": 0}, ["blades = 0", "1 to 64"]),
    ({"blades": 2.5}, ["blades = 2.5", "integer"]),
    ({"hub_radius_m": -1.0}, ["hub_radius_m = -1.0", "> 0"]),
    ({"thickness_m": 0.04}, ["thickness_m = 0.04", "twice hub_radius_m"]),
    ({"tip_radius_m": 0.01}, ["tip_radius_m = 0.01", "larger than hub_radius_m"]),
    ({"axial_width_m": 0.0}, ["axial_width_m = 0.0", "> 0"]),
    ({"rpm": "fast"}, ["rpm = 'fast'", "finite number"]),
    ({"rpm": float("nan")}, ["rpm = nan", "finite number"]),
    ({"angles_deg": [0, 90]}, ["angles_deg = [0, 90]", "list of 4"]),
    ({"axial_centers_m": [0, 0, 0, "a"]}, ["axial_centers_m", "list of 4 finite numbers"]),
    ({"spin_up_s": 1.0}, ["unknown key 'spin_up_s'", "allowed keys", "hub_radius_m"]),
])
def test_rotor_table_errors_name_key_value_and_allowed(change, words):
    with pytest.raises(ValueError) as e:
        rotor_from_dict({**REFERENCE_ROTOR, **change})
    msg = str(e.value)
    assert "[rotor]" in msg and "\n" not in msg
    for w in words:
        assert w in msg


def test_missing_key_is_named():
    table = dict(REFERENCE_ROTOR)
    del table["tip_radius_m"]
    with pytest.raises(ValueError, match="missing key 'tip_radius_m' in \\[rotor\\]"):
        rotor_from_dict(table)


def test_explicit_angles_and_positions():
    rot = rotor_from_dict({**REFERENCE_ROTOR, "blades": 2, "angles_deg": [0.0, 45.0],
                           "axial_centers_m": [-0.02, 0.03], "rpm": -100})
    np.testing.assert_allclose(rot.theta0_rad, [0.0, math.pi / 4])
    np.testing.assert_allclose(0.5 * (rot.x_lo_m + rot.x_hi_m), [-0.02, 0.03])
    assert rot.omega_radps < 0


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 8), st.floats(0.005, 0.03), st.floats(0.05, 1.9), st.floats(1.2, 5.0),
       st.floats(0.005, 0.05), st.floats(-5000, 5000))
def test_any_valid_table_builds_a_consistent_rotor(n, hub, thick_rel, tip_rel, width, rpm):
    rot = rotor_from_dict({"hub_radius_m": hub, "blades": n, "thickness_m": thick_rel * hub,
                           "tip_radius_m": tip_rel * hub, "axial_width_m": width, "rpm": rpm})
    assert rot.n_blades == n
    for a in (rot.theta0_rad, rot.half_thickness_m, rot.root_radius_m, rot.tip_radius_m, rot.x_lo_m,
              rot.x_hi_m):
        assert a.shape == (n,) and a.dtype == np.float64 and a.flags.c_contiguous
    assert np.all(rot.half_thickness_m < rot.root_radius_m)  # root end inside the hub
    assert np.all(rot.tip_radius_m > rot.root_radius_m) and np.all(rot.x_hi_m > rot.x_lo_m)
    assert rot.omega_radps == pytest.approx(rpm * math.pi / 30)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(["hub_radius_m", "thickness_m", "tip_radius_m", "axial_width_m"]),
       st.one_of(st.floats(max_value=0.0), st.just(float("inf")), st.text(max_size=3), st.none()))
def test_bad_values_are_refused_by_name(key, value):
    with pytest.raises(ValueError) as e:
        rotor_from_dict({**REFERENCE_ROTOR, key: value})
    assert str(e.value).startswith(f"{key} = ")
