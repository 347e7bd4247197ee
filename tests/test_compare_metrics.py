"""Distances, bootstrap, occupancy maps and steady state, each against a naive reference."""

import numpy as np
import pandas as pd
import pytest
import scipy.spatial.distance as ssd
import scipy.stats as st
from hypothesis import given, settings
from hypothesis import strategies as hs

from compare import metrics as M

# ---------------------------------------------------------------- naive references


def naive_wasserstein_equal_n(a, b):
    """For equal sizes, W1 is the mean distance between matched order statistics."""
    return np.mean(np.abs(np.sort(a) - np.sort(b)))


def naive_ks(a, b):
    pts = np.concatenate([a, b])
    return max(abs(np.mean(a <= x) - np.mean(b <= x)) for x in pts)


def naive_js(a, b, edges):
    p, _ = np.histogram(a, edges)
    q, _ = np.histogram(b, edges)
    return ssd.jensenshannon(p / p.sum(), q / q.sum(), base=2)


samples = hs.lists(hs.integers(-5, 5), min_size=1, max_size=40).map(lambda v: np.array(v, float))
real_samples = hs.lists(
    hs.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False), min_size=1, max_size=40
).map(np.array)

# ---------------------------------------------------------------- distances


@pytest.mark.filterwarnings("ignore::RuntimeWarning:scipy.*")
@settings(max_examples=150, deadline=None)
@given(samples, samples)
def test_wasserstein_and_ks_match_scipy_with_ties(a, b):
    assert M.wasserstein_1d(a, b) == pytest.approx(st.wasserstein_distance(a, b), abs=1e-12)
    assert M.ks_statistic(a, b) == pytest.approx(naive_ks(a, b), abs=1e-12)
    assert M.ks_statistic(a, b) == pytest.approx(st.ks_2samp(a, b, method="asymp").statistic, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(real_samples)
def test_self_distance_is_exactly_zero(a):
    assert M.wasserstein_1d(a, a) == 0.0
    assert M.ks_statistic(a, a) == 0.0
    assert M.jensen_shannon(a, a) == 0.0
    # a permuted copy is the same sample
    b = a[::-1].copy()
    assert M.wasserstein_1d(a, b) == 0.0
    assert M.ks_statistic(a, b) == 0.0


def test_wasserstein_equal_sizes_matches_order_statistics(rng):
    a, b = rng.gamma(2.0, 1.0, 500), rng.gamma(2.2, 1.1, 500)
    assert M.wasserstein_1d(a, b) == pytest.approx(naive_wasserstein_equal_n(a, b), rel=1e-12)
    # shifting a sample by c moves W1 by exactly |c| when the shift dominates
    assert M.wasserstein_1d(a, a + 3.0) == pytest.approx(3.0, rel=1e-12)


def test_jensen_shannon_matches_scipy_on_common_bins(rng):
    a, b = rng.normal(0, 1, 700), rng.normal(0.3, 1.2, 400)
    edges = M.common_bins(a, b, 25)
    assert edges[0] == min(a.min(), b.min()) and edges[-1] == max(a.max(), b.max())
    assert M.jensen_shannon(a, b, edges) == pytest.approx(naive_js(a, b, edges), abs=1e-12)
    # disjoint samples are at the largest distance, 1 bit
    assert M.jensen_shannon([0, 0.1], [5, 5.1], n_bins=10) == pytest.approx(1.0)


def test_log_bins_cover_both_samples():
    e = M.common_bins([0.01, 0.1], [1.0, 3.0], 4, log=True)
    assert e[0] == pytest.approx(0.01) and e[-1] == pytest.approx(3.0)
    assert np.allclose(np.diff(np.log(e)), np.log(300) / 4)
    with pytest.raises(ValueError, match="log"):
        M.common_bins([0.0, 1.0], [1.0], 4, log=True)


def test_batched_kernels_equal_one_at_a_time(rng):
    a = rng.normal(size=(7, 31))
    b = rng.normal(0.2, size=(7, 23))
    edges = M.common_bins(a.ravel(), b.ravel(), 12)
    for name, single in (("wasserstein", M.wasserstein_1d), ("ks", M.ks_statistic)):
        rows = M._batched(name, a, b, edges)
        assert np.allclose(rows, [single(x, y) for x, y in zip(a, b)], atol=1e-14)
    rows = M._batched("js", a, b, edges)
    assert np.allclose(rows, [naive_js(x, y, edges) for x, y in zip(a, b)], atol=1e-12)


def test_bad_samples_are_refused():
    with pytest.raises(ValueError, match="empty"):
        M.wasserstein_1d([], [1.0])
    with pytest.raises(ValueError, match="non-finite"):
        M.ks_statistic([1.0, np.nan], [1.0])
    with pytest.raises(ValueError, match="n_boot"):
        M.bootstrap_distances([1.0, 2.0], [1.0], n_boot=3)
    with pytest.raises(ValueError, match="unknown"):
        M.bootstrap_distances([1.0, 2.0], [1.0], distances=["l2"])


# ---------------------------------------------------------------- bootstrap


def test_bootstrap_self_comparison_is_zero_and_not_significant(rng):
    a = rng.rayleigh(1.0, 300)
    res = M.bootstrap_distances(a, a, n_boot=200, seed=3)
    for r in res.values():
        assert r.value == 0.0
        assert not r.significant
        assert r.p_value == 1.0
        assert 0.0 <= r.ci_low <= r.ci_high


def test_bootstrap_is_seeded_and_detects_a_real_difference(rng):
    a = rng.rayleigh(1.0, 400)
    b = rng.rayleigh(1.25, 400)  # 25 % faster balls
    r1 = M.bootstrap_distances(a, b, n_boot=300, seed=7)
    r2 = M.bootstrap_distances(a, b, n_boot=300, seed=7, max_batch_values=5000)  # other blocks
    assert r1 == r2
    for r in r1.values():
        assert r.significant, r
        assert r.value > r.null_high
        assert r.ci_low < r.value < r.ci_high
    assert r1["wasserstein"].to_dict()["significant"] is True


def test_bootstrap_counts_path_equals_explicit_resampling(rng):
    """The count-based bootstrap against resampling the values and sorting every resample."""
    a = np.round(rng.rayleigh(1.0, 90), 2)  # rounded: ties inside and across the samples
    b = np.round(rng.rayleigh(1.1, 70), 2)
    n_boot, seed = 60, 11
    got = M.bootstrap_distances(a, b, n_boot=n_boot, seed=seed)
    g_a, g_b, g_pa, g_pb = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
    pooled = np.concatenate([a, b])
    ra = a[g_a.integers(0, a.size, size=(n_boot, a.size))]
    rb = b[g_b.integers(0, b.size, size=(n_boot, b.size))]
    pa = pooled[g_pa.integers(0, pooled.size, size=(n_boot, a.size))]
    pb = pooled[g_pb.integers(0, pooled.size, size=(n_boot, b.size))]
    edges = M.common_bins(a, b)
    for name, r in got.items():
        boot = [M._batched(name, x[None], y[None], edges)[0] for x, y in zip(ra, rb)]
        null = [M._batched(name, x[None], y[None], edges)[0] for x, y in zip(pa, pb)]
        expect = M._summarise(name, r.value, np.array(boot), np.array(null), 0.95)
        for field in ("ci_low", "ci_high", "null_high", "p_value"):
            assert getattr(r, field) == pytest.approx(getattr(expect, field), rel=1e-9, abs=1e-12), (name, field)


def test_cluster_bootstrap_equals_explicit_group_resampling(rng):
    a = np.round(rng.rayleigh(1.0, 60), 2)
    b = np.round(rng.rayleigh(1.2, 45), 2)
    ga = np.repeat(np.arange(12), 5)  # 12 tracks of 5 speeds
    gb = rng.integers(0, 9, 45) * 7 + 100  # 9 tracks of uneven length, arbitrary labels
    n_boot, seed = 40, 5
    got = M.bootstrap_distances(a, b, n_boot=n_boot, seed=seed, groups_a=ga, groups_b=gb)
    g_a, g_b, g_pa, g_pb = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
    clusters_a = [a[ga == u] for u in np.unique(ga)]
    clusters_b = [b[gb == u] for u in np.unique(gb)]
    pool = clusters_a + clusters_b
    ka, kb = len(clusters_a), len(clusters_b)

    def pick(clusters, idx):
        return np.concatenate([clusters[i] for i in idx])

    boot = [(pick(clusters_a, ia), pick(clusters_b, ib))
            for ia, ib in zip(g_a.integers(0, ka, (n_boot, ka)), g_b.integers(0, kb, (n_boot, kb)))]
    null = [(pick(pool, ia), pick(pool, ib))
            for ia, ib in zip(g_pa.integers(0, ka + kb, (n_boot, ka)), g_pb.integers(0, ka + kb, (n_boot, kb)))]
    edges = M.common_bins(a, b)
    for name, r in got.items():
        bd = np.array([M._batched(name, x[None], y[None], edges)[0] for x, y in boot])
        nd = np.array([M._batched(name, x[None], y[None], edges)[0] for x, y in null])
        expect = M._summarise(name, r.value, bd, nd, 0.95)
        for field in ("ci_low", "ci_high", "null_high", "p_value"):
            assert getattr(r, field) == pytest.approx(getattr(expect, field), rel=1e-9, abs=1e-12), (name, field)
    with pytest.raises(ValueError, match="groups_a"):
        M.bootstrap_distances(a, b, groups_a=ga[:-1])


def test_cluster_bootstrap_keeps_false_alarms_rare_on_correlated_tracks():
    # Each track keeps nearly one speed (a ball between collisions): values within a track are
    # strongly correlated. Both samples come from one population of tracks.
    alarms_iid = alarms_cluster = 0
    for seed in range(25):
        g = np.random.default_rng(500 + seed)
        a_track, b_track = g.rayleigh(1.0, 25), g.rayleigh(1.0, 25)
        a = np.repeat(a_track, 12) + g.normal(0, 0.01, 300)
        b = np.repeat(b_track, 12) + g.normal(0, 0.01, 300)
        groups = np.repeat(np.arange(25), 12)
        iid = M.bootstrap_distances(a, b, n_boot=150, seed=seed, distances=["ks"])
        clu = M.bootstrap_distances(a, b, n_boot=150, seed=seed, distances=["ks"], groups_a=groups, groups_b=groups)
        alarms_iid += iid["ks"].significant
        alarms_cluster += clu["ks"].significant
    assert alarms_cluster <= 3
    assert alarms_iid >= 3 * max(alarms_cluster, 1)


def test_bootstrap_false_alarm_rate_is_near_its_level():
    # Two samples from one population: "significant" must be rare (level 0.95 -> about 2.5 %).
    hits = 0
    trials = 40
    for seed in range(trials):
        g = np.random.default_rng(1000 + seed)
        a, b = g.rayleigh(1.0, 150), g.rayleigh(1.0, 120)
        res = M.bootstrap_distances(a, b, n_boot=200, seed=seed, distances=["wasserstein", "ks"])
        hits += res["wasserstein"].significant
    assert hits <= 4


# ---------------------------------------------------------------- occupancy


def naive_occupancy(y, z, edges):
    n = edges.size - 1
    out = np.zeros((n, n))
    for yy, zz in zip(y, z):
        i = np.searchsorted(edges, yy, side="right") - 1
        j = np.searchsorted(edges, zz, side="right") - 1
        i = n - 1 if yy == edges[-1] else i
        j = n - 1 if zz == edges[-1] else j
        if 0 <= i < n and 0 <= j < n:
            out[i, j] += 1
    return out / out.sum()


def test_occupancy_map_matches_naive_and_normalises(rng):
    r = 0.065
    edges = M.drum_grid(r, 16)
    phi = rng.uniform(0, 2 * np.pi, 2000)
    rad = r * np.sqrt(rng.uniform(0, 1, 2000))
    y, z = rad * np.cos(phi), rad * np.sin(phi) - 0.3 * r
    occ = M.occupancy_map(y, z, edges)
    assert occ.shape == (16, 16)
    assert occ.sum() == pytest.approx(1.0)
    assert np.allclose(occ, naive_occupancy(y, z, edges))
    # z-axis is the second axis: shifting balls down fills low-z columns
    assert occ[:, :8].sum() > occ[:, 8:].sum()


def test_occupancy_distance_zero_for_self_and_tv_matches_naive(rng):
    edges = M.drum_grid(0.05, 8)
    p = M.occupancy_map(*rng.uniform(-0.05, 0.05, (2, 500)), edges)
    q = M.occupancy_map(*rng.uniform(-0.05, 0.0, (2, 500)), edges)
    assert M.occupancy_distance(p, p) == 0.0
    assert M.occupancy_distance(p, p, "tv") == 0.0
    tv = sum(abs(a - b) for a, b in zip(p.ravel(), q.ravel())) / 2
    assert M.occupancy_distance(p, q, "tv") == pytest.approx(tv)
    assert M.occupancy_distance(p, q) == pytest.approx(ssd.jensenshannon(p.ravel(), q.ravel(), base=2))
    with pytest.raises(ValueError, match="shapes"):
        M.occupancy_distance(p, q[:4])
    with pytest.raises(ValueError, match="none of"):
        M.occupancy_map([1.0], [1.0], edges)


# ---------------------------------------------------------------- time series


def naive_medfilt(x, causal):
    out = []
    for k in range(len(x)):
        idx = [k - 2, k - 1, k] if causal else [k - 1, k, k + 1]
        idx = [min(max(i, 0), len(x) - 1) for i in idx]
        out.append(np.median([x[i] for i in idx]))
    return np.array(out)


@settings(max_examples=60, deadline=None)
@given(hs.lists(hs.floats(0, 10, allow_nan=False), min_size=3, max_size=30), hs.booleans())
def test_median_filter3_matches_naive(x, causal):
    assert np.array_equal(M.median_filter3(x, causal), naive_medfilt(x, causal))


def test_median_filter3_removes_a_single_spike():
    x = np.ones(10)
    x[4] = 50.0
    assert np.array_equal(M.median_filter3(x), np.ones(10))


def test_track_speeds_central_differences_and_gaps():
    fps = 100.0
    rows = []
    for f in [0, 1, 2, 3, 5, 6, 7]:  # a gap at frame 4
        rows.append((f, f / fps, 1, 0.01 * f, 0.02 * f**2 / 10))
    for f in [2, 3, 4]:
        rows.append((f, f / fps, 2, 0.0, -0.005 * f))
    tr = pd.DataFrame(rows, columns=["frame", "t_s", "particle", "x_m", "y_m"]).sample(frac=1, random_state=0)
    out = M.track_speeds(tr)
    # naive: loop over particles and frames
    expect = {}
    for p, g in tr.groupby("particle"):
        g = g.set_index("frame")
        for f in g.index:
            if f - 1 in g.index and f + 1 in g.index:
                d = g.loc[f + 1, ["x_m", "y_m"]].to_numpy() - g.loc[f - 1, ["x_m", "y_m"]].to_numpy()
                expect[(p, f)] = np.hypot(*d) / (2 / fps)
    got = {(p, f): v for p, f, v in zip(out.particle, out.frame, out.speed_mps)}
    assert got.keys() == expect.keys()
    assert set(got) == {(1, 1), (1, 2), (1, 6), (2, 3)}
    for k in expect:
        assert got[k] == pytest.approx(expect[k], rel=1e-12)


def test_median_speed_series_from_trajectories(rng):
    n_frames, n_balls = 5, 11
    df = pd.DataFrame(
        {
            "frame": np.repeat(np.arange(n_frames), n_balls),
            "t_s": np.repeat(np.arange(n_frames) * 0.03, n_balls),
            "particle": np.tile(np.arange(n_balls), n_frames),
            "vx_mps": rng.normal(size=n_frames * n_balls),
            "vy_mps": rng.normal(size=n_frames * n_balls),
            "vz_mps": rng.normal(size=n_frames * n_balls),
        }
    )
    out = M.median_speed_series(df)
    assert list(out.columns) == ["frame", "t_s", "median_speed_mps", "n"]
    for f in range(n_frames):
        g = df[df.frame == f]
        v = np.sqrt(g.vx_mps**2 + g.vy_mps**2 + g.vz_mps**2)
        assert out.median_speed_mps[f] == pytest.approx(np.median(v))
        assert out.n[f] == n_balls


def naive_steady(t, m, window_s, tol):
    def drift(tt, mm):
        return abs(np.polyfit(tt, mm, 1)[0] * (tt[-1] - tt[0]) / mm.mean())

    n = int(round(window_s / np.median(np.diff(t)))) + 1
    nh = (n + 1) // 2
    for k in range(len(t) - n + 1):
        tt, mm = t[k : k + n], m[k : k + n]
        if drift(tt, mm) < tol and drift(tt[:nh], mm[:nh]) < tol and drift(tt[-nh:], mm[-nh:]) < tol:
            return t[k]
    return np.nan


def test_time_to_steady_state_matches_naive_sliding_fit(rng):
    t = np.arange(0, 6, 0.03)
    m = 3.0 * (1 - np.exp(-t / 0.6)) + rng.normal(0, 0.02, t.size)
    res = M.time_to_steady_state(t, m)
    assert res
    expect = naive_steady(t, M.median_filter3(m), 1.0, 0.02)
    assert res.t_steady_s == pytest.approx(expect)
    # a 2 % drift over 1 s of an exponential 3(1 - exp(-t/0.6)) is reached near t = 1.6 s
    assert 1.0 < res.t_steady_s < 2.5
    assert abs(res.drift) < 0.02 and res.mean_mps == pytest.approx(3.0, rel=0.05)


def test_a_rise_and_fall_is_not_steady_though_its_net_drift_is_zero():
    t = np.arange(0, 4, 0.03)
    bump = np.exp(-(((t - 1.5) / 0.4) ** 2))  # rises and falls by 20 % around t = 1.5 s
    m = 2.0 + 0.4 * bump
    res = M.time_to_steady_state(t, m, window_s=1.0)
    # the window centred on the bump (starting near 1.0 s) has no net slope but is not steady
    k = int(np.argmin(np.abs(t - 0.99)))
    whole = np.polyfit(t[k : k + 34], m[k : k + 34], 1)[0] * 1.0 / m[k : k + 34].mean()
    assert abs(whole) < 0.02  # the whole-window test alone would accept it
    assert res and res.t_steady_s > 1.8  # only once the fall is over
    assert res.t_steady_s == pytest.approx(naive_steady(t, M.median_filter3(m), 1.0, 0.02))


def test_time_to_steady_state_needs_power_balance_when_given():
    t = np.arange(0, 4, 0.03)
    m = np.full(t.size, 2.0)
    p_in = np.full(t.size, 10.0)
    p_diss = np.where(t < 2.0, 5.0, 10.0)  # energy still building up before 2 s
    res = M.time_to_steady_state(t, m, power_in_W=p_in, power_diss_W=p_diss)
    n = 34  # samples in a 1 s window at 0.03 s
    ratios = [p_in[k : k + n].sum() / p_diss[k : k + n].sum() for k in range(t.size - n + 1)]
    first = next(k for k, r in enumerate(ratios) if abs(r - 1) <= 0.05)
    assert res.t_steady_s == pytest.approx(t[first])
    assert 1.5 < res.t_steady_s <= 2.01
    res = M.time_to_steady_state(t, 1 + t, window_s=1.0)  # never steady
    assert not res and "no window" in res.reason
    assert not M.time_to_steady_state(t[:10], m[:10])


# ---------------------------------------------------------------- binned data (simulator histograms)


def naive_binned_w1_ks(edges, ca, cb, n_grid=200_001):
    """Dense-grid integral of |F_a - F_b| with CDFs linear inside bins; KS as the max on the grid."""
    x = np.union1d(np.linspace(edges[0], edges[-1], n_grid), edges)
    fa = np.interp(x, edges, np.r_[0, np.cumsum(ca)] / np.sum(ca))
    fb = np.interp(x, edges, np.r_[0, np.cumsum(cb)] / np.sum(cb))
    d = np.abs(fa - fb)
    return np.sum(0.5 * (d[1:] + d[:-1]) * np.diff(x)), d.max()


def test_binned_distances_match_dense_integration(rng):
    edges = np.geomspace(0.01, 10.0, 25)  # log bins, as for impact velocities
    ca = rng.integers(0, 50, 24)
    cb = rng.integers(0, 50, 24)
    res = M.binned_distances(edges, ca, cb, n_boot=50)
    w1, ks = naive_binned_w1_ks(edges, ca, cb)
    assert res["wasserstein"].value == pytest.approx(w1, rel=1e-6)
    assert res["ks"].value == pytest.approx(ks, rel=1e-6)
    assert res["js"].value == pytest.approx(ssd.jensenshannon(ca / ca.sum(), cb / cb.sum(), base=2))


def test_binned_self_zero_and_difference_detected(rng):
    edges = np.linspace(0, 5, 21)
    a = np.histogram(rng.rayleigh(1.0, 3000), edges)[0]
    b = np.histogram(rng.rayleigh(1.1, 3000), edges)[0]
    same = M.binned_distances(edges, a, a, n_boot=200, seed=1)
    assert all(r.value == 0.0 and not r.significant for r in same.values())
    diff = M.binned_distances(edges, a, b, n_boot=200, seed=1)
    assert all(r.significant for r in diff.values())
    assert diff == M.binned_distances(edges, a, b, n_boot=200, seed=1)
    # fine bins: the binned W1 approaches the sample W1 of the underlying draws
    g = np.random.default_rng(9)
    xa, xb = g.rayleigh(1.0, 4000), g.rayleigh(1.2, 4000)
    fine = np.linspace(0, 8, 801)
    w_bin = M.binned_distances(fine, np.histogram(xa, fine)[0], np.histogram(xb, fine)[0], n_boot=10)
    assert w_bin["wasserstein"].value == pytest.approx(M.wasserstein_1d(xa, xb), abs=0.005)


def test_binned_distances_refuse_bad_counts():
    e = np.linspace(0, 1, 4)
    with pytest.raises(ValueError, match="edges define 3"):
        M.binned_distances(e, [1, 2], [1, 2, 3])
    with pytest.raises(ValueError, match="whole numbers"):
        M.binned_distances(e, [1, 2.5, 3], [1, 2, 3])
    with pytest.raises(ValueError, match="positive total"):
        M.binned_distances(e, [0, 0, 0], [1, 2, 3])


def test_occupancy_null_matches_explicit_track_resampling_and_detects_a_shift(rng):
    edges = M.drum_grid(0.05, 6)
    from compare.occupancy import occupancy_null

    def tracks(g, n_tracks, z_shift):
        y = np.repeat(g.uniform(-0.04, 0.04, n_tracks), 5) + g.normal(0, 0.003, 5 * n_tracks)
        z = np.repeat(g.uniform(-0.04, 0.04, n_tracks) * 0.7 + z_shift, 5) + g.normal(0, 0.003, 5 * n_tracks)
        return y, z, np.repeat(np.arange(n_tracks), 5)

    ya, za, ga = tracks(np.random.default_rng(1), 30, 0.0)
    yb, zb, gb = tracks(np.random.default_rng(2), 25, 0.0)
    n_boot, seed = 40, 3
    res = occupancy_null(ya, za, ga, yb, zb, gb, edges, n_boot=n_boot, seed=seed)
    pa, pb = M.occupancy_map(ya, za, edges), M.occupancy_map(yb, zb, edges)
    assert res["js"]["value"] == pytest.approx(M.occupancy_distance(pa, pb))
    assert res["tv"]["value"] == pytest.approx(M.occupancy_distance(pa, pb, "tv"))
    # naive null: concatenate the drawn tracks' points and histogram them
    pool_y = [ya[ga == k] for k in range(30)] + [yb[gb == k] for k in range(25)]
    pool_z = [za[ga == k] for k in range(30)] + [zb[gb == k] for k in range(25)]
    g_a, g_b = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    ia, ib = g_a.integers(0, 55, (n_boot, 30)), g_b.integers(0, 55, (n_boot, 25))
    null = []
    for ra, rb in zip(ia, ib):
        ma = M.occupancy_map(np.concatenate([pool_y[i] for i in ra]), np.concatenate([pool_z[i] for i in ra]), edges)
        mb = M.occupancy_map(np.concatenate([pool_y[i] for i in rb]), np.concatenate([pool_z[i] for i in rb]), edges)
        null.append(M.occupancy_distance(ma, mb))
    assert res["js"]["null_high"] == pytest.approx(np.quantile(null, 0.975))
    assert not res["js"]["significant"]
    same = occupancy_null(ya, za, ga, ya, za, ga, edges, n_boot=50)
    assert same["js"]["value"] == 0.0 and not same["tv"]["significant"]
    yd, zd, gd = tracks(np.random.default_rng(5), 120, 0.0)
    yc, zc, gc = tracks(np.random.default_rng(4), 120, -0.015)  # the charge sits 15 mm lower
    shifted = occupancy_null(yd, zd, gd, yc, zc, gc, edges, n_boot=100)
    assert shifted["js"]["significant"] and shifted["tv"]["significant"]
    ye, ze, ge = tracks(np.random.default_rng(6), 120, 0.0)  # same law, other tracks
    assert not occupancy_null(yd, zd, gd, ye, ze, ge, edges, n_boot=100)["js"]["significant"]
