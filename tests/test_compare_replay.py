"""Drop-test replay against a naive time-stepped drop and against exact synthetic drops."""

import numpy as np
import pandas as pd
import pytest

from compare.replay import bounce_schedule, replay_drop
from restitution.curves import make_curve

G = 9.81
ZC = 0.0025  # centre height at contact (ball radius above a plate at 0)


def naive_drop(t, z0, v0, e_n, dt=1e-5):
    """Small explicit steps with exact per-step parabolas; a contact reverses v with e_n(v)."""
    out = np.empty_like(t)
    z, v, now, i = z0, v0, t[0], 0
    while i < t.size:
        while i < t.size and t[i] <= now + dt:
            s = t[i] - now
            out[i] = max(z + v * s - 0.5 * G * s * s, ZC)
            i += 1
        z_new, v_new = z + v * dt - 0.5 * G * dt * dt, v - G * dt
        if z_new < ZC and v_new < 0:
            # exact crossing inside the step
            s = (v + np.sqrt(v * v + 2 * G * (z - ZC))) / G
            v_in = -(v - G * s)
            v_out = e_n(v_in) * v_in
            rest = dt - s
            z_new, v_new = ZC + v_out * rest - 0.5 * G * rest * rest, v_out - G * rest
            if v_out < 1e-3:
                z_new, v_new = ZC, 0.0
        z, v, now = max(z_new, ZC), v_new, now + dt
    return out


def synthetic_drop(e_n, z0=0.05, fps=2000.0, duration=0.45, noise=0.0, seed=0):
    t = np.arange(int(duration * fps)) / fps
    tc, vi, vo = bounce_schedule(0.0, z0, 0.0, ZC, e_n, t_end_s=t[-1])
    from compare.replay import _height_at

    z = _height_at(t, 0.0, z0, 0.0, ZC, tc, vo, G)
    z = z + np.random.default_rng(seed).normal(0, noise, t.size)
    return pd.DataFrame({"frame": np.arange(t.size), "t_s": t, "particle": 0, "y_m": z}), tc, vi


def test_schedule_and_heights_match_a_naive_stepper():
    e = make_curve("power", {"v_c_mps": 0.3, "p": 0.08})
    df, tc, vi = synthetic_drop(e.evaluate, duration=0.3)
    ref = naive_drop(df.t_s.to_numpy(), 0.05, 0.0, lambda v: float(e.evaluate(v)))
    assert np.abs(df.y_m.to_numpy() - ref).max() < 2e-6
    # first impact from 47.5 mm: v = sqrt(2 g h), t = sqrt(2 h / g)
    assert vi[0] == pytest.approx(np.sqrt(2 * G * (0.05 - ZC)))
    assert tc[0] == pytest.approx(np.sqrt(2 * (0.05 - ZC) / G))
    # rebound speeds follow the curve
    _, vi2, vo2 = bounce_schedule(0.0, 0.05, 0.0, ZC, e.evaluate, t_end_s=0.3)
    assert np.allclose(vo2, e.evaluate(vi2) * vi2)


def test_replay_with_the_true_curve_has_residuals_at_the_noise_level():
    e = make_curve("constant", {"value": 0.8})
    df, *_ = synthetic_drop(e.evaluate, noise=20e-6, duration=0.7)
    rep = replay_drop(df, e, ZC)
    assert rep.rms_m < 40e-6
    assert len(rep.t_contact_s) >= 4
    assert rep.v0_mps == pytest.approx(0.0, abs=5e-3)
    assert list(rep.table.columns) == ["t_s", "z_tracked_m", "z_replay_m", "residual_m", "bounce"]


def test_replay_with_a_wrong_curve_parts_ways_after_the_first_bounce():
    df, *_ = synthetic_drop(lambda v: np.full(np.shape(v), 0.8), noise=20e-6)
    rep = replay_drop(df, 0.7, ZC)
    assert rep.rms_by_bounce_m[0] < 40e-6  # the first flight is fitted, so it agrees
    assert rep.rms_by_bounce_m[1] > 1e-3  # a millimetre off after the first bounce
    assert rep.to_dict()["rms_m"] == rep.rms_m


def test_replay_refuses_bad_input():
    df, *_ = synthetic_drop(lambda v: np.full(np.shape(v), 0.8))
    with pytest.raises(ValueError, match="missing"):
        replay_drop(df.drop(columns=["y_m"]), 0.8, ZC)
    two = pd.concat([df, df.assign(particle=1)])
    with pytest.raises(ValueError, match="choose one"):
        replay_drop(two, 0.8, ZC)
    assert replay_drop(two, 0.8, ZC, particle=1).rms_m < 1e-9
    with pytest.raises(ValueError, match="within"):
        replay_drop(df, 1.5, ZC)
