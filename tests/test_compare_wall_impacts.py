"""Drum-wall impacts in tracks (compare.wall_impacts): against a naive loop and exact bounces."""

import numpy as np
import pandas as pd
import pytest

RC = 0.0625  # contact radius, m
DT = 1e-3


def _bounce_track(pid, x0, u0, e_n, k_t, n_frames, phase, rc=RC):
    """Straight flight inside the contact circle with exact wall bounces: the normal velocity
    becomes -e_n times itself, the tangential one k_t times itself. Sampled at (i + phase) * DT."""
    t_s = (np.arange(n_frames) + phase) * DT
    x, u, t = np.array(x0, float), np.array(u0, float), 0.0
    events = []
    out = []
    for ts in t_s:
        while True:
            a, b, c = u @ u, 2 * x @ u, x @ x - rc * rc
            s = (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)
            if t + s > ts:
                break
            x = x + u * s
            t += s
            n = x / np.linalg.norm(x)
            tang = np.array([-n[1], n[0]])
            vn, vt = u @ n, u @ tang
            events.append((t, vn, vt))
            u = -e_n * vn * n + k_t * vt * tang
        out.append(x + u * (ts - t))
    p = np.array(out)
    return pd.DataFrame({"frame": np.arange(n_frames), "t_s": t_s, "particle": pid,
                         "y_m": p[:, 0], "z_m": p[:, 1]}), events


def test_exact_bounces_give_their_restitution():
    from compare.wall_impacts import drum_wall_impacts, kept_shares, tangential_ratios

    rng = np.random.default_rng(4)
    tracks, truth = [], []
    for pid in range(12):
        ang = rng.uniform(0, 2 * np.pi)
        speed = rng.uniform(1.5, 3.0)
        head = ang + rng.uniform(-1.0, 1.0)  # mostly outward, with a tangential part
        df, ev = _bounce_track(pid, 0.02 * np.array([np.cos(ang), np.sin(ang)]),
                               speed * np.array([np.cos(head), np.sin(head)]), 0.8, 0.86, 120, rng.uniform())
        tracks.append(df)
        truth += [(pid, *e) for e in ev]
    tr = pd.concat(tracks, ignore_index=True).sample(frac=1.0, random_state=1)  # order must not matter
    imp = drum_wall_impacts(tr, RC, near_m=0.004, min_normal_mps=0.1)
    assert len(imp) == len(truth) > 12
    for pid, t_hit, vn, vt in truth:
        row = imp[(imp.particle == pid) & (np.abs(imp.t_s - t_hit) <= DT)]
        assert len(row) == 1, (pid, t_hit)
        r = row.iloc[0]
        assert r.vn_in_mps == pytest.approx(vn, rel=1e-9, abs=1e-9)
        assert r.vt_in_mps == pytest.approx(vt, rel=1e-9, abs=1e-9)
        assert r.vn_out_mps == pytest.approx(-0.8 * vn, rel=1e-9, abs=1e-9)
        assert r.vt_out_mps == pytest.approx(0.86 * vt, rel=1e-9, abs=1e-9)
    big = imp[np.abs(imp.vt_in_mps) >= 0.3]
    assert tangential_ratios(imp, 0.3) == pytest.approx(np.full(len(big), 0.86), rel=1e-9)
    ks = kept_shares(imp, 0.3)
    assert ks["tangential"] == pytest.approx(0.86, rel=1e-9)
    assert ks["normal"] == pytest.approx(0.8, rel=1e-9)
    assert ks["n_impacts"] == len(big) and ks["n_all"] == len(imp)


def _naive_impacts(tracks, rc, near_m, min_normal_mps, t_min_s=-np.inf, t_max_s=np.inf):
    """Reference: per particle, per interval, with explicit neighbour checks."""
    rows = []
    for pid, g in tracks.groupby("particle"):
        g = g.sort_values("frame")
        f, t = g.frame.to_numpy(), g.t_s.to_numpy()
        x = g[["y_m", "z_m"]].to_numpy()
        n = len(g)

        def u(j):  # velocity of interval j -> j+1 or None
            if 0 <= j < n - 1 and f[j + 1] - f[j] == 1:
                return (x[j + 1] - x[j]) / (t[j + 1] - t[j])
            return None

        def dv(j):
            a, b, c = u(j - 1), u(j), u(j + 1)
            if a is None or b is None or c is None:
                return None
            return float(np.linalg.norm(c - a))

        for k in range(n - 1):
            d = dv(k)
            if d is None:
                continue
            dl, dr = dv(k - 1), dv(k + 1)
            if (dl is not None and dl > d) or (dr is not None and dr >= d):
                continue
            ui, uo = u(k - 1), u(k + 1)
            # contact point: incoming line from x[k] meets the circle
            a, b, c = ui @ ui, 2 * x[k] @ ui, x[k] @ x[k] - rc * rc
            disc = b * b - 4 * a * c
            if disc >= 0 and a > 0:
                pt = x[k] + ui * (-b + np.sqrt(disc)) / (2 * a)
            else:
                pt = 0.5 * (x[k] + x[k + 1])
            e = pt / np.linalg.norm(pt)
            tang = np.array([-e[1], e[0]])
            r = max(np.linalg.norm(x[k]), np.linalg.norm(x[k + 1]))
            tm = 0.5 * (t[k] + t[k + 1])
            if r >= rc - near_m and ui @ e > min_normal_mps and uo @ e < 0 and t_min_s <= tm <= t_max_s:
                rows.append((pid, f[k], tm, r, ui @ e, uo @ e, ui @ tang, uo @ tang))
    return pd.DataFrame(rows, columns=["particle", "frame", "t_s", "r_m", "vn_in_mps", "vn_out_mps",
                                       "vt_in_mps", "vt_out_mps"])


def test_drum_wall_impacts_matches_naive_on_noisy_tracks_with_gaps():
    from compare.wall_impacts import drum_wall_impacts

    rng = np.random.default_rng(7)
    parts = []
    for pid in range(25):
        ang = rng.uniform(0, 2 * np.pi)
        head = ang + rng.uniform(-1.3, 1.3)
        df, _ = _bounce_track(pid, 0.03 * np.array([np.cos(ang), np.sin(ang)]),
                              rng.uniform(0.5, 3.0) * np.array([np.cos(head), np.sin(head)]),
                              rng.uniform(0.5, 0.9), rng.uniform(0.7, 1.0), 80, rng.uniform())
        df[["y_m", "z_m"]] += 4e-5 * rng.standard_normal((len(df), 2))
        parts.append(df.drop(index=rng.choice(len(df), 6, replace=False)))  # gaps break intervals
    tr = pd.concat(parts, ignore_index=True)
    for kw, least in (({"near_m": 0.002, "min_normal_mps": 0.3}, 10),
                      ({"near_m": 0.0005, "min_normal_mps": 1.0, "t_min_s": 0.01, "t_max_s": 0.06}, 3)):
        got = drum_wall_impacts(tr, RC, **kw)
        ref = _naive_impacts(tr, RC, **kw).sort_values(["particle", "frame"]).reset_index(drop=True)
        assert len(got) == len(ref) >= least
        np.testing.assert_array_equal(got.particle.to_numpy(), ref.particle.to_numpy())
        np.testing.assert_array_equal(got.frame.to_numpy(), ref.frame.to_numpy())
        for c in ["t_s", "r_m", "vn_in_mps", "vn_out_mps", "vt_in_mps", "vt_out_mps"]:
            np.testing.assert_allclose(got[c].to_numpy(), ref[c].to_numpy(), rtol=1e-10, atol=1e-12)


def test_kept_share_is_noise_free_where_ratio_quantiles_are_not():
    """Position noise widens the per-impact ratios (so moves their quantiles) but leaves the
    pooled share (almost) where it is: the reason the calibration uses the share."""
    from compare.wall_impacts import drum_wall_impacts, kept_shares, ratio_quantiles, tangential_ratios

    rng = np.random.default_rng(11)
    parts = []
    for pid in range(400):  # one bounce each, 30 to 60 degrees from the normal, 5 ms into the track
        phi, alpha, v = rng.uniform(0, 2 * np.pi), rng.choice([-1, 1]) * rng.uniform(0.5, 1.0), rng.uniform(1.5, 3.0)
        n = np.array([np.cos(phi), np.sin(phi)])
        u = v * (np.cos(alpha) * n + np.sin(alpha) * np.array([-n[1], n[0]]))
        df, _ = _bounce_track(pid, RC * n - u * 0.005, u, 0.8, 0.9, 12, rng.uniform())
        parts.append(df)
    clean = pd.concat(parts, ignore_index=True)
    noisy = clean.copy()
    noisy[["y_m", "z_m"]] += 4e-5 * rng.standard_normal((len(noisy), 2))
    a, b = drum_wall_impacts(clean, RC), drum_wall_impacts(noisy, RC)
    assert kept_shares(a)["tangential"] == pytest.approx(0.9, rel=1e-9)
    kb = kept_shares(b)
    assert abs(kb["tangential"] - 0.9) < 2 * kb["tangential_se"] and kb["tangential_se"] < 0.003
    qa, qb = ratio_quantiles(tangential_ratios(a), [0.1]), ratio_quantiles(tangential_ratios(b), [0.1])
    assert qa[0] == pytest.approx(0.9, rel=1e-9)
    assert qa[0] - qb[0] > 4 * kb["tangential_se"]


def test_wall_impact_errors_name_the_parameter():
    from compare.wall_impacts import drum_wall_impacts, kept_shares, ratio_quantiles, tangential_ratios

    tr = pd.DataFrame({"frame": [0, 1], "t_s": [0.0, 0.001], "particle": [0, 0], "y_m": [0.0, 0.0],
                       "z_m": [0.0, 0.0]})
    with pytest.raises(ValueError, match="contact_radius_m"):
        drum_wall_impacts(tr, 0.0)
    with pytest.raises(ValueError, match="near_m"):
        drum_wall_impacts(tr, RC, near_m=-1.0)
    with pytest.raises(ValueError, match="min_normal_mps"):
        drum_wall_impacts(tr, RC, min_normal_mps=0.0)
    with pytest.raises(ValueError, match="missing columns"):
        drum_wall_impacts(tr.drop(columns="z_m"), RC)
    empty = drum_wall_impacts(tr, RC)
    assert len(empty) == 0 and list(empty.columns)[:3] == ["particle", "frame", "t_s"]
    assert np.isnan(kept_shares(empty)["tangential"]) and kept_shares(empty)["n_impacts"] == 0
    with pytest.raises(ValueError, match="min_tangential_mps"):
        tangential_ratios(empty, 0.0)
    with pytest.raises(ValueError, match="at least 2"):
        ratio_quantiles([1.0], [0.5])


def test_kept_shares_against_naive_sums_with_jump_cut_and_winsor():
    from compare.wall_impacts import kept_shares

    rng = np.random.default_rng(2)
    n = 400
    imp = pd.DataFrame({"particle": np.arange(n), "frame": np.zeros(n, int), "t_s": np.zeros(n),
                        "r_m": np.full(n, RC), "vn_in_mps": rng.uniform(0.3, 3.0, n),
                        "vt_in_mps": rng.uniform(-2.0, 2.0, n)})
    imp["vn_out_mps"] = -0.8 * imp.vn_in_mps
    imp["vt_out_mps"] = imp.vt_in_mps * rng.normal(0.9, 0.3, n)
    got = kept_shares(imp, 0.3, 3.0, (0.6, 1.2))
    a, b = [], []
    for r in imp.itertuples():
        jump = np.hypot(r.vn_out_mps - r.vn_in_mps, r.vt_out_mps - r.vt_in_mps)
        if jump > 3.0 or abs(r.vt_in_mps) < 0.3:
            continue
        ratio = min(max(r.vt_out_mps / r.vt_in_mps, 0.6), 1.2)
        a.append(ratio * abs(r.vt_in_mps))
        b.append(abs(r.vt_in_mps))
    a, b = np.array(a), np.array(b)
    share = a.sum() / b.sum()
    assert got["n_impacts"] == a.size and 50 < a.size < n
    assert got["tangential"] == pytest.approx(share, rel=1e-12)
    assert got["tangential_se"] == pytest.approx(np.sqrt(np.sum((a - share * b) ** 2)) / b.sum(), rel=1e-12)
    # the standard error is what the share scatters by over independent samples
    reps = []
    for k in range(300):
        s = imp.copy()
        s["vt_out_mps"] = s.vt_in_mps * np.random.default_rng(k).normal(0.9, 0.3, n)
        reps.append(kept_shares(s, 0.3, 3.0, (0.6, 1.2))["tangential"])
    assert np.std(reps) == pytest.approx(got["tangential_se"], rel=0.25)
    with pytest.raises(ValueError, match="ratio_limits"):
        kept_shares(imp, 0.3, 3.0, (1.2, 0.6))
    with pytest.raises(ValueError, match="max_jump_mps"):
        kept_shares(imp, 0.3, 0.0)


def test_kept_shares_normal_limits_against_naive_loop():
    """Impacts whose own normal rebound ratio -vn_out/vn_in is outside the limits are left out of
    both shares and the counts (a kink placed a frame late has a ratio above 1); the default keeps all."""
    from compare.wall_impacts import kept_shares

    rng = np.random.default_rng(9)
    n = 500
    imp = pd.DataFrame({"particle": np.arange(n), "frame": np.zeros(n, int), "t_s": np.zeros(n),
                        "r_m": np.full(n, RC), "vn_in_mps": rng.uniform(0.3, 2.5, n),
                        "vt_in_mps": rng.uniform(-2.0, 2.0, n)})
    imp["vn_out_mps"] = -imp.vn_in_mps * rng.uniform(0.1, 1.6, n)
    imp["vt_out_mps"] = imp.vt_in_mps * rng.normal(0.9, 0.2, n)
    lim = (0.4, 1.0)
    got = kept_shares(imp, 0.3, 3.0, (0.6, 1.2), lim)
    a, b, vn_i, vn_o, n_all = [], [], [], [], 0
    for r in imp.itertuples():
        jump = np.hypot(r.vn_out_mps - r.vn_in_mps, r.vt_out_mps - r.vt_in_mps)
        if jump > 3.0 or not lim[0] <= -r.vn_out_mps / r.vn_in_mps <= lim[1]:
            continue
        n_all += 1
        vn_i.append(r.vn_in_mps)
        vn_o.append(r.vn_out_mps)
        if abs(r.vt_in_mps) < 0.3:
            continue
        a.append(min(max(r.vt_out_mps / r.vt_in_mps, 0.6), 1.2) * abs(r.vt_in_mps))
        b.append(abs(r.vt_in_mps))
    a, b = np.array(a), np.array(b)
    assert got["n_all"] == n_all and got["n_impacts"] == a.size and 100 < a.size < 0.7 * n
    assert got["tangential"] == pytest.approx(a.sum() / b.sum(), rel=1e-12)
    assert got["normal"] == pytest.approx(-np.sum(vn_o) / np.sum(vn_i), rel=1e-12)
    assert lim[0] <= got["normal"] <= lim[1]
    every = kept_shares(imp, 0.3, 3.0, (0.6, 1.2))
    assert every["n_all"] == int(np.sum(np.hypot(imp.vn_out_mps - imp.vn_in_mps, imp.vt_out_mps - imp.vt_in_mps)
                                        <= 3.0)) > n_all
    with pytest.raises(ValueError, match="normal_limits"):
        kept_shares(imp, 0.3, 3.0, (0.6, 1.2), (1.0, 0.4))
