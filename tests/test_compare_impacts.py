"""Velocity jumps at kinks of tracks, against exact bounces and a per-track loop."""

import numpy as np
import pandas as pd
import pytest

from compare.impacts import velocity_jumps

FPS = 1000.0


def bouncing_track(particle, v, t_hit, n=30, e=0.8, wall_y=0.02, start_frame=0):
    """Straight flight in y towards a wall at y = wall_y, rebound with e at t_hit; z drifts."""
    f = np.arange(start_frame, start_frame + n)
    t = f / FPS
    y = np.where(t < t_hit, wall_y - v * (t_hit - t), wall_y - e * v * (t - t_hit))
    z = 0.3 * t
    return pd.DataFrame({"frame": f, "t_s": t, "particle": particle, "y_m": y, "z_m": z})


def naive_jumps(df, min_jump):
    out = []
    for p, g in df.groupby("particle"):
        g = g.sort_values("frame")
        fr, t, x = g.frame.to_numpy(), g.t_s.to_numpy(), g[["y_m", "z_m"]].to_numpy()
        vel = {fr[i]: (x[i + 1] - x[i]) / (t[i + 1] - t[i]) for i in range(len(fr) - 1) if fr[i + 1] == fr[i] + 1}
        dv = {k: np.linalg.norm(vel[k + 1] - vel[k - 1]) for k in vel if k - 1 in vel and k + 1 in vel}
        for k, d in dv.items():
            if d >= min_jump and not dv.get(k - 1, -1) > d and not dv.get(k + 1, -1) >= d:
                out.append((p, k, d))
    return sorted(out)


def test_a_wall_bounce_between_frames_gives_the_full_jump():
    df = bouncing_track(0, v=1.5, t_hit=0.0123)  # between frames 12 and 13
    jumps = velocity_jumps(df)
    assert len(jumps) == 1
    assert jumps.frame[0] == 12 and jumps.t_s[0] == pytest.approx(0.0125)
    assert jumps.dv_mps[0] == pytest.approx((1 + 0.8) * 1.5, rel=1e-9)


def test_straight_tracks_and_gaps_give_no_jumps_and_several_tracks_match_a_loop(rng):
    straight = pd.DataFrame({"frame": np.arange(20), "t_s": np.arange(20) / FPS, "particle": 50,
                             "y_m": 0.001 * np.arange(20), "z_m": 0.0})
    assert velocity_jumps(straight).empty
    parts = [bouncing_track(k, v=rng.uniform(0.5, 3), t_hit=rng.uniform(0.005, 0.025), e=rng.uniform(0.3, 1.0),
                            start_frame=int(rng.integers(0, 5))) for k in range(8)]
    df = pd.concat(parts + [straight], ignore_index=True)
    df = df.drop(index=[40, 41, 100]).sample(frac=1, random_state=2)  # gaps inside some tracks
    got = velocity_jumps(df, min_jump_mps=0.1)
    expect = naive_jumps(df, 0.1)
    mine = sorted(zip(got.particle, got.frame, got.dv_mps))
    assert [(p, f) for p, f, _ in mine] == [(p, f) for p, f, _ in expect]
    assert np.allclose([d for *_, d in mine], [d for *_, d in expect], rtol=1e-12)
    assert len(got) >= 6
    with pytest.raises(ValueError, match="min_jump_mps"):
        velocity_jumps(df, min_jump_mps=0.0)
