"""The drop-test pipeline on exact synthetic bounces made here (a naive reference)."""

import math

import numpy as np
import pandas as pd
import pytest

from restitution import restitution
from restitution.flights import fit_flight, find_impacts

G = 9.81
R = 0.0025
S = 5000.0  # px/m


def bounces(e_of_v, *, h=0.1, vx=0.0, e_t=None, t_end=1.0, v_stop=0.05):
    """Exact bounce sequence of a ball (no initial spin) dropped from rest: list of impacts.

    The tangential rule is the wall form of physics.md 1.1 with beta = -e_t,
    stepped one impact at a time (slip g_t = vx + R w; dvx = -2/7 (1+beta) g_t).
    """
    t, y, vy, x, u, w = 0.0, R + h, 0.0, 0.0, vx, 0.0
    segs, imps = [], []
    while True:
        tau = (vy + math.sqrt(vy * vy + 2 * G * (y - R))) / G
        segs.append((t, x, y, u, vy))
        if t + tau > t_end:
            break
        t += tau
        x += u * tau
        v_in = -(vy - G * tau)
        e = e_of_v(v_in)
        gt = u + R * w
        if e_t is None:
            u2, w2 = u, w
        else:
            beta = -e_t
            u2 = u - 2 / 7 * (1 + beta) * gt
            w2 = w - 5 / 7 * (1 + beta) * gt / R
        imps.append(dict(t=t, v_in=v_in, v_out=e * v_in, e_n=e, vt_in=u, vt_out=u2,
                         slip_in=gt, slip_out=u2 + R * w2))
        if e * v_in < v_stop:
            segs.append((t, x, R, 0.0, 0.0))
            break
        y, vy, u, w = R, e * v_in, u2, w2
    return segs, pd.DataFrame(imps)


def track_table(segs, fps, *, noise_px=0.0, roll_deg=0.0, seed=0, t_end=1.0, rest_after=None):
    frames = np.arange(int(round(t_end * fps)))
    t = frames / fps
    starts = np.array([s[0] for s in segs])
    k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segs) - 1)
    X = np.empty_like(t)
    Y = np.empty_like(t)
    for i in range(t.size):
        t0, x0, y0, u, vy = segs[k[i]]
        dt = t[i] - t0
        resting = (vy == 0.0 and y0 == R and u == 0.0)
        X[i] = x0 + u * dt
        Y[i] = y0 if resting else y0 + vy * dt - 0.5 * G * dt * dt
    th = math.radians(roll_deg)
    xi = X * math.cos(th) - Y * math.sin(th)
    yi = X * math.sin(th) + Y * math.cos(th)
    rng = np.random.default_rng(seed)
    return pd.DataFrame({
        "frame": frames, "t_s": t, "particle": 3,
        "x_px": 200 + xi * S + rng.normal(0, noise_px, t.size) if noise_px else 200 + xi * S,
        "y_px": 700 - yi * S + rng.normal(0, noise_px, t.size) if noise_px else 700 - yi * S,
        "r_px": R * S,
    })


def visco(beta):
    def e(v):
        x = math.sqrt(beta) * v**0.1
        n = 1 + 0.501086 * x
        return n / (n + 1.15345 * x**2 + 0.577977 * x**3 + 0.532178 * x**4)
    return e


def match(out, truth, fps):
    """Truth row nearest to each measured impact; asserts one-to-one within a frame."""
    j = [int(np.argmin(np.abs(truth.t.to_numpy() - t))) for t in out.t_impact_s]
    assert len(set(j)) == len(j), "two measured impacts for one true impact"
    m = truth.iloc[j].reset_index(drop=True)
    assert np.all(np.abs(out.t_impact_s.to_numpy() - m.t.to_numpy()) < 1.0 / fps)
    return m


def measurable(truth, fps, t_end=1.0, v_min=0.2):
    nxt = np.r_[truth.t.to_numpy()[1:], np.inf]
    return truth[(truth.v_in > v_min) & (truth.v_out > 0.06) & (nxt < t_end - 10 / fps)]


def test_exact_tracks_give_exact_impacts():
    segs, truth = bounces(visco(0.3))
    fps = 2000.0
    out = restitution(track_table(segs, fps), fps, S)
    m = match(out, truth, fps)
    assert len(out) >= len(measurable(truth, fps))
    np.testing.assert_allclose(out.t_impact_s, m.t, atol=1e-8)
    np.testing.assert_allclose(out.v_in_mps, m.v_in, rtol=1e-7)
    np.testing.assert_allclose(out.v_out_mps, m.v_out, rtol=1e-7)
    np.testing.assert_allclose(out.e_n, m.e_n, atol=1e-7)
    assert np.all(out.e_t.isna())  # straight drop: no e_t
    cols = ["particle", "t_impact_s", "v_in_mps", "v_out_mps", "e_n", "e_n_err", "vt_in_mps", "vt_out_mps"]
    assert list(out.columns[:8]) == cols
    assert set(out.particle) == {3}
    d = out.attrs["sources"][0]
    assert d["g_fit_mps2"] == pytest.approx(G, rel=1e-6)


def test_oblique_rolled_camera_exact():
    segs, truth = bounces(lambda v: 0.8, vx=0.4, e_t=0.3)
    fps = 1000.0
    out = restitution(track_table(segs, fps, roll_deg=4.0), fps, S)
    m = match(out, truth, fps)
    assert out.attrs["sources"][0]["roll_deg"] == pytest.approx(4.0, abs=1e-6)
    np.testing.assert_allclose(out.e_n, 0.8, atol=1e-6)
    np.testing.assert_allclose(out.vt_in_mps, m.vt_in, atol=1e-7)
    np.testing.assert_allclose(out.vt_out_mps, m.vt_out, atol=1e-7)
    has = out.e_t.notna()
    # e_t is given wherever the slip is clearly non-zero, and is then exact
    assert has.sum() >= 3
    np.testing.assert_allclose(out.e_t[has], 0.3, atol=1e-5)
    assert np.all(np.abs(m.slip_in[~has.to_numpy()]) < 0.03)


@pytest.mark.parametrize("fps, noise", [(500.0, 0.1), (2000.0, 0.05)])
def test_noisy_tracks_accuracy_and_error_coverage(fps, noise):
    dev, sig, vrel = [], [], []
    for seed, law in enumerate([visco(0.3), lambda v: 0.85, visco(0.1), lambda v: 0.75] * 3):
        segs, truth = bounces(law)
        # white centre noise only: no tracker bias, so the bias-gradient term is left out
        out = restitution(track_table(segs, fps, noise_px=noise, seed=seed, roll_deg=seed - 3), fps, S,
                          centre_bias_gradient=0.0)
        m = match(out, truth, fps)
        need = measurable(truth, fps)
        assert np.all(np.isin(need.t.round(9), m.t.round(9))), "an impact above 0.2 m/s was missed"
        fast = (m.v_in > 0.2).to_numpy()
        dev.extend((out.e_n - m.e_n)[fast])
        sig.extend(out.e_n_err[fast])
        vrel.extend((out.v_in_mps / m.v_in - 1)[fast])
    dev, sig = np.array(dev), np.array(sig)
    assert np.mean(np.abs(dev)) < 0.002 and np.max(np.abs(dev)) < 0.01
    assert np.max(np.abs(vrel)) < 0.005
    coverage = np.mean(np.abs(dev) < sig)
    assert len(dev) > 60
    assert 0.55 < coverage < 0.8, coverage


def test_centre_systematic_widens_errors_only():
    segs, _ = bounces(visco(0.3))
    df = track_table(segs, 1000.0, noise_px=0.05, seed=4)
    a = restitution(df, 1000.0, S)
    b = restitution(df, 1000.0, S, centre_sys_px=0.02)
    np.testing.assert_allclose(a.e_n, b.e_n, rtol=1e-12)
    assert np.all(b.e_n_err > a.e_n_err)
    with pytest.raises(ValueError, match="centre_sys_px = -1"):
        restitution(df, 1000.0, S, centre_sys_px=-1)


@pytest.mark.parametrize("fps, frames, offset_px", [(1500.0, 30, 5.0), (1500.0, 30, -3.0), (500.0, 17, -7.0)])
def test_burst_of_bad_detections_after_an_impact(fps, frames, offset_px):
    """A tracker that locks onto something else for many frames loses no impact."""
    segs, truth = bounces(lambda v: 0.8)
    df = track_table(segs, fps, noise_px=0.02, seed=2)
    k = int(np.ceil(truth.t[2] * fps)) + 1
    df.loc[k : k + frames, "y_px"] += offset_px * np.sin(np.linspace(0, np.pi, frames + 1))
    out = restitution(df, fps, S)
    m = match(out, truth, fps)
    assert np.isin(measurable(truth, fps).t.round(9), m.t.round(9)).all()
    assert np.all(np.abs(out.e_n - 0.8) < 0.002)


def test_csv_files_and_several_sources(tmp_path):
    fps = 1000.0
    paths = []
    for i, e in enumerate((0.7, 0.9)):
        segs, _ = bounces(lambda v, e=e: e)
        p = tmp_path / f"drop{i}_tracks.csv"
        track_table(segs, fps, noise_px=0.05, seed=i).to_csv(p, index=False)
        paths.append(p)
    out = restitution(paths, fps, S)
    assert sorted(set(out.source)) == sorted(str(p) for p in paths)
    for p, e in zip(paths, (0.7, 0.9)):
        assert np.all(np.abs(out[out.source == str(p)].e_n - e) < 0.01)


def test_fitted_gravity_and_fixed_direction_options():
    segs, truth = bounces(lambda v: 0.8)
    df = track_table(segs, 1000.0)
    a = restitution(df, 1000.0, S)
    b = restitution(df, 1000.0, S, gravity="fitted", fit_direction=False)
    np.testing.assert_allclose(b.e_n, a.e_n, atol=1e-6)
    assert b.attrs["sources"][0]["g_fit_mps2"] == pytest.approx(G, rel=1e-6)
    with pytest.raises(ValueError, match="gravity = 'free'"):
        restitution(df, 1000.0, S, gravity="free")


def test_folder_of_tracks_skips_truth_files(tmp_path):
    from restitution.tables import expand_track_paths

    for name in ("a_tracks.csv", "truth_tracks.csv", "notes.csv", "b_tracks.parquet"):
        (tmp_path / name).write_text("x")
    assert [p.name for p in expand_track_paths([tmp_path])] == ["a_tracks.csv", "b_tracks.parquet"]
    with pytest.raises(FileNotFoundError, match="holds no tracks files"):
        expand_track_paths([tmp_path / "empty"] if (tmp_path / "empty").mkdir() is None else [])


def test_wrong_fps_is_caught_by_gravity():
    segs, _ = bounces(lambda v: 0.8)
    df = track_table(segs, 1000.0).drop(columns="t_s")
    with pytest.raises(ValueError, match=r"--fps 1100 or --px-per-m 5000 is wrong.*--fps 1000"):
        restitution(df, 1100.0, S)
    with pytest.raises(ValueError, match=r"--px-per-m 5500 is wrong.*--px-per-m 5000"):
        restitution(df, 1000.0, 5500.0)


def test_bad_input_messages():
    segs, _ = bounces(lambda v: 0.8)
    good = track_table(segs, 1000.0)
    with pytest.raises(ValueError, match=r"--fps 900 contradicts tracks: frame 1 has t_s"):
        restitution(good, 900.0, S)
    with pytest.raises(ValueError, match="column 'particle' missing"):
        restitution(good.drop(columns="particle"), 1000.0, S)
    with pytest.raises(ValueError, match="two rows for frame 5"):
        restitution(pd.concat([good, good.iloc[[5]]]), 1000.0, S)
    with pytest.raises(ValueError, match="fps = -1"):
        restitution(good, -1, S)
    # a ball in free fall that never reaches the plate
    fall = good[good.t_s < 0.13]
    with pytest.raises(ValueError, match="no impact found"):
        restitution(fall, 1000.0, S)
    # flights shorter than asked for
    with pytest.raises(ValueError, match=r"fewer than 400 usable frames \(longest: 2\d\d\) at --fps 1000"):
        restitution(good, 1000.0, S, min_points=400)
    # 60 fps and a 2 cm drop: every flight has three or four frames; no table comes out
    low = track_table(bounces(lambda v: 0.6, h=0.02)[0], 60.0)
    with pytest.raises(ValueError, match="^tracks: "):
        restitution(low, 60.0, S)
    with pytest.raises(FileNotFoundError, match="not found"):
        restitution("/nonexistent/tracks.csv", 1000.0, S)


def test_flight_fit_against_polyfit(rng):
    t = np.linspace(0.01, 0.05, 41)
    z = 0.02 + 0.3 * t - 0.5 * G * t**2 + rng.normal(0, 1e-5, t.size)
    s = 0.1 + 0.2 * t + rng.normal(0, 1e-5, t.size)
    f = fit_flight(t, z, s, G)
    # naive: polyfit of z + g t^2 / 2 in (t - tm)
    tau = t - t.mean()
    b, a = np.polyfit(tau, z + 0.5 * G * tau**2 - 0.0, 1)
    # z + g/2 tau^2 differs from z + g/2 (t-tm)^2 only by the reference; compare at tm
    assert f.tm == pytest.approx(t.mean())
    assert f.z(f.tm) == pytest.approx(a, abs=1e-12)
    assert f.b == pytest.approx(b, abs=1e-9)
    d, c = np.polyfit(tau, s, 1)
    assert (f.c, f.d) == pytest.approx((c, d), abs=1e-12)
    # an outlier is rejected
    z2 = z.copy()
    z2[7] += 1e-3
    f2 = fit_flight(t, z2, s, G)
    assert f2.n == t.size - 1
    keep = np.arange(t.size) != 7
    ref = fit_flight(t[keep], z[keep], s[keep], G)
    assert (f2.a, f2.b, f2.tm) == pytest.approx((ref.a, ref.b, ref.tm), abs=1e-12)


def test_find_impacts_locates_each_bounce():
    segs, truth = bounces(lambda v: 0.8)
    fps = 1000.0
    df = track_table(segs, fps, noise_px=0.05)
    idx, sigma = find_impacts(df.t_s.to_numpy(), -df.y_px.to_numpy() / S, fps, G)
    # every bounce with a rebound of more than a few frames is seen, within two frames
    big = truth[truth.v_out > 0.05]
    for ti in big.t:
        assert np.min(np.abs(df.t_s.to_numpy()[idx] - ti)) <= 2 / fps
    assert sigma == pytest.approx(0.05 / S, rel=0.3)
