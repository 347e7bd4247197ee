"""Distances between two samples, with bootstrap intervals that say whether a difference is real.

A *sample* here is a 1-D array of one scalar quantity observed in two sources (a simulation run
and a tracked video): ball speeds in m/s, normal impact velocities in m/s, ... The functions

* :func:`wasserstein_1d` -- earth mover's distance, in the unit of the sample (m/s for speeds);
* :func:`ks_statistic`   -- Kolmogorov-Smirnov statistic, the largest gap between the two empirical
  CDFs (dimensionless, in [0, 1]);
* :func:`jensen_shannon` -- Jensen-Shannon distance (base 2, in [0, 1]) between the histograms of
  both samples on common bins (:func:`common_bins`);
* :func:`binned_distances` -- the same three for data that exist only as histograms on common bins
  (the simulator's impact-velocity histograms), with a multinomial bootstrap;

all return exactly 0.0 when a sample is compared with itself (the CDF differences are accumulated
in integers, so ties cancel exactly).

:func:`bootstrap_distances` puts an interval on each distance and a null level next to it:

* the *interval* resamples both samples with replacement (seeded) and recomputes the distance;
* the *null* pools both samples, draws two resamples of the original sizes from the pool and
  computes their distance: what the distance looks like when there is no difference at all, at
  these sample sizes. A difference is called real when the observed distance is above the null's
  upper quantile (``significant``); ``p_value`` is the fraction of null draws at or above it.

Every batched kernel works on a (n_boot, n) array at once (no Python loop over resamples).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from compare.divergence import js_from_counts as _js_from_counts

__all__ = [
    "DistanceResult",
    "auto_bin_count",
    "binned_distances",
    "bootstrap_distances",
    "common_bins",
    "jensen_shannon",
    "ks_statistic",
    "wasserstein_1d",
]

#: Distances offered by :func:`bootstrap_distances`, by name.
DISTANCES = ("wasserstein", "ks", "js")


def _as_sample(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).ravel()
    if a.size == 0:
        raise ValueError(f"{name}: empty sample; need at least one finite value")
    if not np.all(np.isfinite(a)):
        bad = int(np.count_nonzero(~np.isfinite(a)))
        raise ValueError(f"{name}: {bad} non-finite values (NaN or inf); drop them before comparing")
    return a


def _cdf_gaps(a: np.ndarray, b: np.ndarray):
    """Merged sorted values and scaled CDF differences, batched over the leading axis.

    Parameters
    ----------
    a : ndarray, shape (B, na)
    b : ndarray, shape (B, nb)

    Returns
    -------
    values : ndarray, shape (B, na + nb)
        Both samples merged and sorted per row.
    gap : ndarray of int64, shape (B, na + nb)
        ``na * nb * (F_a - F_b)`` just after each merged value (exact integers).
    """
    na, nb = a.shape[1], b.shape[1]
    both = np.concatenate([a, b], axis=1)
    order = np.argsort(both, axis=1, kind="stable")
    values = np.take_along_axis(both, order, axis=1)
    step = np.where(order < na, np.int64(nb), np.int64(-na))
    return values, np.cumsum(step, axis=1)


def _w1_from_gaps(values: np.ndarray, gap: np.ndarray, scale: int) -> np.ndarray:
    # W1 = integral |F_a - F_b| dx; between consecutive merged values the CDFs are constant.
    return np.sum(np.abs(gap[:, :-1]) * np.diff(values, axis=1), axis=1) / scale


def _ks_from_gaps(values: np.ndarray, gap: np.ndarray, scale: int) -> np.ndarray:
    # Only the end of a run of tied values is a point where both CDFs are evaluated.
    end_of_tie = np.ones(values.shape, dtype=bool)
    end_of_tie[:, :-1] = values[:, 1:] > values[:, :-1]
    return np.max(np.where(end_of_tie, np.abs(gap), 0), axis=1) / scale


def _wasserstein_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return _w1_from_gaps(*_cdf_gaps(a, b), a.shape[1] * b.shape[1])


def _ks_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return _ks_from_gaps(*_cdf_gaps(a, b), a.shape[1] * b.shape[1])


def _histogram_rows(x: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Counts of every row of ``x`` (B, n) in the bins ``edges``; values outside are dropped."""
    n_bins = edges.size - 1
    idx = np.searchsorted(edges, x, side="right") - 1
    idx[x == edges[-1]] = n_bins - 1  # the last bin is closed, as in numpy.histogram
    inside = (idx >= 0) & (idx < n_bins)
    rows = np.broadcast_to(np.arange(x.shape[0])[:, None], x.shape)
    flat = rows[inside] * n_bins + idx[inside]
    return np.bincount(flat, minlength=x.shape[0] * n_bins).reshape(x.shape[0], n_bins)


def auto_bin_count(na: int, nb: int) -> int:
    """Rice rule on the smaller sample, ``2 n^(1/3)``, kept within [5, 50].

    Fine bins on small samples make the Jensen-Shannon distance mostly sampling noise.
    """
    return int(np.clip(round(2.0 * min(na, nb) ** (1.0 / 3.0)), 5, 50))


def common_bins(a, b, n_bins: int | None = None, *, log: bool = False) -> np.ndarray:
    """Bin edges that cover both samples, for histograms that can be compared bin by bin.

    Parameters
    ----------
    a, b : array_like, shape (na,), (nb,)
        The two samples (same unit).
    n_bins : int, optional
        Number of bins (>= 1); default :func:`auto_bin_count`.
    log : bool
        Logarithmic bins (for impact velocities spanning decades); needs positive values.

    Returns
    -------
    edges : ndarray, shape (n_bins + 1,)
        Increasing edges from the smallest to the largest value of both samples.
    """
    a, b = _as_sample(a, "a"), _as_sample(b, "b")
    if n_bins is None:
        n_bins = auto_bin_count(a.size, b.size)
    if int(n_bins) != n_bins or n_bins < 1:
        raise ValueError(f"n_bins = {n_bins!r}: must be a positive integer")
    both = np.concatenate([a, b])
    lo, hi = float(both.min()), float(both.max())
    if log:
        if lo <= 0:
            raise ValueError(f"log bins: smallest value {lo!r} must be > 0; use log=False")
        if hi == lo:
            hi = lo * (1 + 1e-9)
        return np.geomspace(lo, hi, int(n_bins) + 1)
    if hi == lo:
        lo, hi = lo - 0.5, hi + 0.5
    return np.linspace(lo, hi, int(n_bins) + 1)


def wasserstein_1d(a, b) -> float:
    """First Wasserstein (earth mover's) distance between two 1-D samples.

    Parameters
    ----------
    a, b : array_like, shape (na,), (nb,)
        Samples in the same unit (e.g. speeds in m/s).

    Returns
    -------
    float
        ``integral |F_a(x) - F_b(x)| dx``, in the unit of the samples; 0.0 exactly for ``a`` vs ``a``.
    """
    a, b = _as_sample(a, "a"), _as_sample(b, "b")
    return float(_wasserstein_rows(a[None, :], b[None, :])[0])


def ks_statistic(a, b) -> float:
    """Two-sample Kolmogorov-Smirnov statistic ``sup_x |F_a(x) - F_b(x)|`` (in [0, 1])."""
    a, b = _as_sample(a, "a"), _as_sample(b, "b")
    return float(_ks_rows(a[None, :], b[None, :])[0])


def jensen_shannon(a, b, edges=None, n_bins: int | None = None) -> float:
    """Jensen-Shannon distance (base 2, in [0, 1]) between the histograms of two samples.

    Parameters
    ----------
    a, b : array_like, shape (na,), (nb,)
        Samples in the same unit.
    edges : array_like, shape (K + 1,), optional
        Common bin edges; default :func:`common_bins` (a, b, n_bins). Values outside are dropped.
    n_bins : int, optional
        Number of bins when ``edges`` is not given (default :func:`auto_bin_count`).

    Returns
    -------
    float
        The square root of the Jensen-Shannon divergence of the normalised histograms.
    """
    a, b = _as_sample(a, "a"), _as_sample(b, "b")
    edges = common_bins(a, b, n_bins) if edges is None else _check_edges(edges)
    p = _histogram_rows(a[None, :], edges)
    q = _histogram_rows(b[None, :], edges)
    if p.sum() == 0 or q.sum() == 0:
        raise ValueError("edges: no value of one sample falls inside the bins; widen the edges")
    return float(_js_from_counts(p.astype(float), q.astype(float))[0])


def _check_edges(edges) -> np.ndarray:
    e = np.asarray(edges, dtype=np.float64).ravel()
    if e.size < 2 or not np.all(np.diff(e) > 0):
        raise ValueError(f"edges: need at least 2 strictly increasing values, got {e.size} values")
    return e


@dataclass(frozen=True)
class DistanceResult:
    """One distance between two samples with its bootstrap interval and its null level.

    Attributes
    ----------
    name : str
        ``"wasserstein"`` (unit of the sample), ``"ks"`` or ``"js"`` (dimensionless).
    value : float
        The distance between the two samples as given.
    ci_low, ci_high : float
        Percentile bootstrap interval of the distance (both samples resampled).
    null_high : float
        Upper quantile of the distance between two resamples of the pooled sample.
    p_value : float
        Fraction of null draws at or above ``value`` (with the +1 correction).
    significant : bool
        ``value > null_high``: the difference is larger than resampling noise.
    """

    name: str
    value: float
    ci_low: float
    ci_high: float
    null_high: float
    p_value: float
    significant: bool

    def to_dict(self) -> dict:
        """Plain-Python dict for JSON."""
        return {k: (bool(v) if isinstance(v, (bool, np.bool_)) else v) for k, v in asdict(self).items()}


def _batched(name: str, a: np.ndarray, b: np.ndarray, edges: np.ndarray) -> np.ndarray:
    return _batched_many((name,), a, b, edges)[name]


def _batched_many(names, a: np.ndarray, b: np.ndarray, edges: np.ndarray) -> dict:
    """Several distances of rows of a (B, na) and b (B, nb); W1 and KS share one sort."""
    out = {}
    if "wasserstein" in names or "ks" in names:
        values, gap = _cdf_gaps(a, b)
        scale = a.shape[1] * b.shape[1]
        if "wasserstein" in names:
            out["wasserstein"] = _w1_from_gaps(values, gap, scale)
        if "ks" in names:
            out["ks"] = _ks_from_gaps(values, gap, scale)
    if "js" in names:
        p = _histogram_rows(a, edges).astype(float)
        q = _histogram_rows(b, edges).astype(float)
        out["js"] = _js_from_counts(p, q)
    return out


def bootstrap_distances(
    a,
    b,
    *,
    n_boot: int = 500,
    seed: int = 0,
    level: float = 0.95,
    distances=DISTANCES,
    n_bins: int | None = None,
    edges=None,
    max_batch_values: int = 2_000_000,
    groups_a=None,
    groups_b=None,
) -> dict[str, DistanceResult]:
    """Distances between two samples with seeded bootstrap intervals and a no-difference level.

    Parameters
    ----------
    a, b : array_like, shape (na,), (nb,)
        The two samples, same unit (e.g. simulated and tracked ball speeds in m/s).
    n_boot : int
        Number of bootstrap resamples (for the interval and for the null, each).
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives the same intervals.
    level : float
        Two-sided level of the interval in (0, 1); the null level is its upper quantile.
    distances : sequence of str
        Any of ``"wasserstein"``, ``"ks"``, ``"js"``.
    n_bins, edges :
        Bins of the Jensen-Shannon distance (default :func:`common_bins` of both samples).
    max_batch_values : int
        Resamples are processed in blocks of about this many values, to bound memory.
    groups_a, groups_b : array_like, shape (na,), (nb,), optional
        Group label of every value (e.g. the track id of every speed). When given, whole groups
        are resampled (a cluster bootstrap), so values that are correlated within a group (one
        ball's speeds in consecutive frames) do not make the intervals too narrow. The null then
        draws as many groups from the pooled groups as each sample has.

    Returns
    -------
    dict of str to DistanceResult
        Keyed by distance name.

    Notes
    -----
    Distances are non-negative, so the bootstrap distribution of a distance is biased upwards
    (two samples from one population are never at distance 0); that is why the decision uses the
    null level from the pooled sample rather than whether the interval contains 0.
    """
    a, b = _as_sample(a, "a"), _as_sample(b, "b")
    names = _check_bootstrap_args(n_boot, level, distances)
    edges = common_bins(a, b, n_bins) if edges is None else _check_edges(edges)
    # One generator per index stream, so results do not depend on the block size.
    g_a, g_b, g_pa, g_pb = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
    na, nb = a.size, b.size
    pooled = np.concatenate([a, b])
    # Every resample is a multiset of the pooled values, so it is fully described by how often it
    # draws each pooled value: sort the pool once and work with counts in that order (no sorting of
    # resamples; W1 and KS become cumulative sums, JS a product with the bin-membership matrix).
    order = np.argsort(pooled, kind="stable")
    values = pooled[order]
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    m = values.size
    end_of_tie = np.ones(m, dtype=bool)
    end_of_tie[:-1] = values[1:] > values[:-1]
    dx = np.diff(values)
    membership = None  # (m, K) 0/1: integer counts times it are exact, whatever the block size
    if "js" in names:
        k_bins = edges.size - 1
        bin_of = np.searchsorted(edges, values, side="right") - 1
        bin_of[values == edges[-1]] = k_bins - 1
        inside = (bin_of >= 0) & (bin_of < k_bins)
        membership = np.zeros((m, k_bins))
        membership[np.flatnonzero(inside), bin_of[inside]] = 1.0

    # Resampling units ("clusters"): single values, or whole groups (e.g. every speed of one track).
    code_a = _cluster_codes(groups_a, na, "groups_a")
    code_b = _cluster_codes(groups_b, nb, "groups_b")
    k_a, k_b = int(code_a.max()) + 1, int(code_b.max()) + 1
    at_rank_a = np.full(m, -1)
    at_rank_a[rank[:na]] = code_a
    at_rank_b = np.full(m, -1)
    at_rank_b[rank[na:]] = code_b
    at_rank_pool = np.where(at_rank_a >= 0, at_rank_a, at_rank_b + k_a)

    # Where a cluster is a single value, its pooled position: draws then count straight into (k, m).
    singles = groups_a is None and groups_b is None
    if singles:
        pos_a, pos_b = rank[:na], rank[na:]
        pos_pool = np.concatenate([pos_a, pos_b])

    def counts(g, n_draw, at_rank, n_clusters, k, single_pos=None):
        """(k, m) draw counts of every pooled value: n_draw clusters drawn from n_clusters."""
        draw = g.integers(0, n_clusters, size=(k, n_draw))
        if single_pos is not None:
            flat = (np.arange(k)[:, None] * m + single_pos[draw]).ravel()
            return np.bincount(flat, minlength=k * m).reshape(k, m)
        mult = np.bincount((np.arange(k)[:, None] * n_clusters + draw).ravel(), minlength=k * n_clusters)
        mult = mult.reshape(k, n_clusters)
        out = np.zeros((k, m), dtype=np.int64)
        sel = at_rank >= 0
        out[:, sel] = mult[:, at_rank[sel]]
        return out

    def distances_of(ca, cb):
        out = {}
        if "wasserstein" in names or "ks" in names:
            sa, sb = ca.sum(axis=1, keepdims=True), cb.sum(axis=1, keepdims=True)  # sizes vary with clusters
            gap = np.cumsum(sb * ca - sa * cb, axis=1)
            scale = (sa * sb)[:, 0]
            if "wasserstein" in names:
                out["wasserstein"] = np.sum(np.abs(gap[:, :-1]) * dx, axis=1) / scale
            if "ks" in names:
                out["ks"] = np.max(np.abs(gap[:, end_of_tie]), axis=1) / scale
        if membership is not None:
            out["js"] = _js_from_counts(ca @ membership, cb @ membership)
        return out

    boot = {n: np.empty(int(n_boot)) for n in names}
    null = {n: np.empty(int(n_boot)) for n in names}
    block = max(1, int(max_batch_values) // (na + nb))
    for start in range(0, int(n_boot), block):
        stop = min(int(n_boot), start + block)
        k = stop - start
        ca = counts(g_a, k_a, at_rank_a, k_a, k, pos_a if singles else None)
        cb = counts(g_b, k_b, at_rank_b, k_b, k, pos_b if singles else None)
        for n, v in distances_of(ca, cb).items():
            boot[n][start:stop] = v
        ca = counts(g_pa, k_a, at_rank_pool, k_a + k_b, k, pos_pool if singles else None)
        cb = counts(g_pb, k_b, at_rank_pool, k_a + k_b, k, pos_pool if singles else None)
        for n, v in distances_of(ca, cb).items():
            null[n][start:stop] = v
    value = {n: float(v[0]) for n, v in _batched_many(names, a[None, :], b[None, :], edges).items()}
    return {n: _summarise(n, value[n], boot[n], null[n], level) for n in names}


def _cluster_codes(groups, n: int, name: str) -> np.ndarray:
    """0..K-1 code of every value's group; every value its own group when ``groups`` is None."""
    if groups is None:
        return np.arange(n)
    g = np.asarray(groups).ravel()
    if g.size != n:
        raise ValueError(f"{name}: {g.size} labels for {n} values; give one group label per value")
    return np.unique(g, return_inverse=True)[1].ravel()


def _summarise(name: str, value: float, boot: np.ndarray, null: np.ndarray, level: float) -> DistanceResult:
    alpha = 1.0 - level
    lo, hi = np.quantile(boot, [alpha / 2, 1 - alpha / 2])
    null_high = float(np.quantile(null, 1 - alpha / 2))
    p = (1 + np.count_nonzero(null >= value)) / (1 + null.size)
    return DistanceResult(name, value, float(lo), float(hi), null_high, float(p), bool(value > null_high))


def _check_bootstrap_args(n_boot, level, distances) -> tuple:
    if int(n_boot) != n_boot or n_boot < 10:
        raise ValueError(f"n_boot = {n_boot!r}: must be an integer >= 10")
    if not 0 < level < 1:
        raise ValueError(f"level = {level!r}: must be within (0, 1), e.g. 0.95")
    names = tuple(distances)
    for name in names:
        if name not in DISTANCES:
            raise ValueError(f"distances: unknown {name!r}; allowed: {', '.join(DISTANCES)}")
    return names


# --------------------------------------------------------------------------- binned samples


def _binned_rows(name: str, edges: np.ndarray, ca: np.ndarray, cb: np.ndarray) -> np.ndarray:
    """Distance between rows of two count arrays (B, K) on ``edges`` (K + 1,).

    Mass is spread uniformly inside each bin, so both CDFs are piecewise linear between edges:
    KS is the largest gap at an edge and W1 integrates |F_a - F_b| exactly bin by bin.
    """
    if name == "js":
        return _js_from_counts(ca, cb)
    fa = np.cumsum(ca, axis=1) / np.sum(ca, axis=1, keepdims=True)
    fb = np.cumsum(cb, axis=1) / np.sum(cb, axis=1, keepdims=True)
    zero = np.zeros((ca.shape[0], 1))
    d = np.concatenate([zero, fa - fb], axis=1)  # gap at every edge
    if name == "ks":
        return np.max(np.abs(d), axis=1)
    d0, d1 = d[:, :-1], d[:, 1:]
    w = np.diff(edges)[None, :]
    s = np.abs(d0) + np.abs(d1)
    with np.errstate(divide="ignore", invalid="ignore"):
        crossing = np.where(s > 0, (d0 * d0 + d1 * d1) / (2 * s), 0.0)
    return np.sum(w * np.where(d0 * d1 >= 0, 0.5 * s, crossing), axis=1)


def binned_distances(
    edges,
    counts_a,
    counts_b,
    *,
    n_boot: int = 500,
    seed: int = 0,
    level: float = 0.95,
    distances=DISTANCES,
) -> dict[str, DistanceResult]:
    """Distances between two histograms on the same bins, with multinomial bootstrap intervals.

    For quantities a simulation stores as histograms (``histograms.parquet``: impact velocities
    per collision type) held against a sample binned on the same edges (``numpy.histogram``).

    Parameters
    ----------
    edges : array_like, shape (K + 1,)
        Common bin edges, in the unit of the quantity (e.g. m/s; log-spaced is fine).
    counts_a, counts_b : array_like, shape (K,)
        Non-negative counts (integers: they set the bootstrap's sample sizes).
    n_boot, seed, level, distances :
        As in :func:`bootstrap_distances`. Resamples are multinomial draws with each histogram's
        own total and shape (interval) or the pooled shape (null).

    Returns
    -------
    dict of str to DistanceResult
        ``wasserstein`` (unit of the edges; mass uniform within each bin), ``ks``, ``js``.
    """
    e = _check_edges(edges)
    names = _check_bootstrap_args(n_boot, level, distances)
    ca = np.asarray(counts_a, dtype=np.float64).ravel()
    cb = np.asarray(counts_b, dtype=np.float64).ravel()
    for label, c in (("counts_a", ca), ("counts_b", cb)):
        if c.size != e.size - 1:
            raise ValueError(f"{label}: {c.size} bins, but edges define {e.size - 1}")
        if np.any(c < 0) or not np.all(np.isfinite(c)) or c.sum() <= 0:
            raise ValueError(f"{label}: need finite non-negative counts with a positive total")
        if np.any(c != np.round(c)):
            raise ValueError(f"{label}: counts must be whole numbers (they set the bootstrap sample size)")
    na, nb = int(ca.sum()), int(cb.sum())
    g_a, g_b, g_pa, g_pb = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
    pooled = (ca + cb) / (na + nb)
    ra = g_a.multinomial(na, ca / na, size=int(n_boot)).astype(np.float64)
    rb = g_b.multinomial(nb, cb / nb, size=int(n_boot)).astype(np.float64)
    pa = g_pa.multinomial(na, pooled, size=int(n_boot)).astype(np.float64)
    pb = g_pb.multinomial(nb, pooled, size=int(n_boot)).astype(np.float64)
    out = {}
    for n in names:
        value = float(_binned_rows(n, e, ca[None, :], cb[None, :])[0])
        out[n] = _summarise(n, value, _binned_rows(n, e, ra, rb), _binned_rows(n, e, pa, pb), level)
    return out


# Occupancy maps and the steady-state series live in their own modules; they are re-exported here
# so that ``compare.metrics`` is the one place to import every comparison quantity from.
from compare.occupancy import drum_grid, occupancy_distance, occupancy_map  # noqa: E402
from compare.steady import (  # noqa: E402
    SteadyState,
    median_filter3,
    median_speed_series,
    time_to_steady_state,
    track_speeds,
)

__all__ += [
    "SteadyState",
    "drum_grid",
    "median_filter3",
    "median_speed_series",
    "occupancy_distance",
    "occupancy_map",
    "time_to_steady_state",
    "track_speeds",
]
