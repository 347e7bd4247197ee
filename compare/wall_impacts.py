"""Impacts on the drum wall seen in the axial view, and how much tangential speed they keep.

The drum's cylinder is seen edge-on by the chamber camera, so at an impact on it both the
normal (radial) and the tangential (azimuthal) velocity of a ball lie in the image plane. The
tangential part a rebound keeps is set by the tangential restitution ``e_t``: in the
consistent rough-sphere rule (physics.md, ``g_t' = e_t g_t`` at the contact point) a ball
without spin hitting a wall at rest keeps ``1 - (2/7)(1 - e_t)`` of its tangential velocity
(0.80 at ``e_t = 0.3``, 0.86 at 0.5, 1 for a frictionless wall), a rolling ball all of it.
The distribution of the kept share over thousands of impacts is therefore a direct, sensitive
observable of ``e_t``; the normal rebound ratio likewise of ``e_n``. Here impacts are found in
tracks as velocity kinks at the drum wall (one per kink, as :func:`compare.impacts.velocity_jumps`
picks them) and their velocities before and after are taken from the clean frame pairs on each
side of the kink.

Conventions: positions in the drum's cross-section plane (``y_m, z_m``, m, drum axis at the
origin, e.g. from :func:`compare.motion.to_drum_plane`); the normal component is the outward
radial one (positive before an impact, negative after), the tangential one is the azimuthal
component, positive counter-clockwise in (y, z).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from compare.impacts import track_kinks

__all__ = ["IMPACT_COLUMNS", "drum_wall_impacts", "tangential_ratios", "ratio_quantiles", "kept_shares"]

#: Columns of :func:`drum_wall_impacts` output.
IMPACT_COLUMNS = ["particle", "frame", "t_s", "r_m", "vn_in_mps", "vn_out_mps", "vt_in_mps", "vt_out_mps"]


def drum_wall_impacts(
    tracks: pd.DataFrame,
    contact_radius_m: float,
    *,
    pos_cols=("y_m", "z_m"),
    time_col: str = "t_s",
    near_m: float = 0.002,
    min_normal_mps: float = 0.3,
    t_min_s: float = -np.inf,
    t_max_s: float = np.inf,
) -> pd.DataFrame:
    """Impacts of balls on the drum wall, found as velocity kinks of their tracks.

    A kink is a frame interval ``k -> k+1`` of one track whose neighbouring intervals
    ``k-1 -> k`` and ``k+1 -> k+2`` exist (consecutive frames); its jump is ``|u_{k+1} - u_{k-1}|``
    (``u_j`` the velocity of interval ``j -> j+1``) and, as in
    :func:`compare.impacts.velocity_jumps`, only the largest jump among its neighbours along the
    track counts. It is a drum-wall impact when the ball is within ``near_m`` of the wall contact
    radius at ``k`` or ``k+1``, moved outward before (normal speed above ``min_normal_mps``)
    and inward after.

    Parameters
    ----------
    tracks : DataFrame
        ``frame``, ``particle``, ``time_col`` and the plane positions ``pos_cols``, m.
    contact_radius_m : float
        Distance of a ball centre from the axis when it touches the drum, m (drum radius
        minus ball radius).
    pos_cols : (str, str)
        Columns of the two in-plane coordinates, m (the drum axis at 0).
    time_col : str
        Time column, s.
    near_m : float
        Largest gap between the centre's distance from the axis and ``contact_radius_m`` at
        the kink, m (>= 0; a frame interval of flight plus the position noise).
    min_normal_mps : float
        Least outward normal speed before the impact, m/s (> 0; it keeps balls sliding along
        the wall out).
    t_min_s, t_max_s : float
        Time window of the kinks (the middle of interval ``k -> k+1``), s.

    Returns
    -------
    DataFrame
        :data:`IMPACT_COLUMNS`: ``frame`` is ``k``, ``t_s`` the middle of the kink interval,
        ``r_m`` the larger of the centre's distances from the axis at ``k`` and ``k+1``, the
        velocities (m/s) are those of intervals ``k-1`` (in) and ``k+1`` (out) projected on
        the outward radial and the azimuthal direction at the contact point (where the
        incoming straight line reaches the contact radius; the middle of the kink interval if
        it does not).
        One row per impact, ordered by particle and frame.
    """
    if not np.isfinite(contact_radius_m) or contact_radius_m <= 0:
        raise ValueError(f"contact_radius_m = {contact_radius_m!r}: must be a positive distance in m "
                         f"(drum radius minus ball radius)")
    if not near_m >= 0:
        raise ValueError(f"near_m = {near_m!r}: must be a distance >= 0 m")
    if not min_normal_mps > 0:
        raise ValueError(f"min_normal_mps = {min_normal_mps!r}: must be a speed > 0 m/s")
    if len(pos_cols) != 2:
        raise ValueError(f"pos_cols = {pos_cols!r}: need the two in-plane position columns")
    empty = pd.DataFrame({c: np.array([], dtype=np.int64 if c in ("particle", "frame") else np.float64)
                          for c in IMPACT_COLUMNS})
    kk = track_kinks(tracks, pos_cols, time_col)
    p, f, t, x, u, k = kk.particle, kk.frame, kk.t_s, kk.pos, kk.u, kk.k
    if k.size == 0:
        return empty
    tm = 0.5 * (t[k] + t[k + 1])
    r = np.maximum(np.hypot(*x[k].T), np.hypot(*x[k + 1].T))
    e = _contact_direction(x[k], x[k + 1], u[k - 1], float(contact_radius_m))
    vn_in = np.sum(u[k - 1] * e, axis=1)
    vn_out = np.sum(u[k + 1] * e, axis=1)
    vt_in = u[k - 1, 1] * e[:, 0] - u[k - 1, 0] * e[:, 1]
    vt_out = u[k + 1, 1] * e[:, 0] - u[k + 1, 0] * e[:, 1]
    sel = ((r >= contact_radius_m - near_m) & (vn_in > min_normal_mps) & (vn_out < 0)
           & (tm >= t_min_s) & (tm <= t_max_s))
    if not sel.any():
        return empty
    return pd.DataFrame({"particle": p[k][sel], "frame": f[k][sel], "t_s": tm[sel], "r_m": r[sel],
                         "vn_in_mps": vn_in[sel], "vn_out_mps": vn_out[sel],
                         "vt_in_mps": vt_in[sel], "vt_out_mps": vt_out[sel]}).reset_index(drop=True)


def _contact_direction(x0, x1, u_in, rc: float) -> np.ndarray:
    """Outward unit normal at the contact: where the incoming line from ``x0`` (velocity
    ``u_in``) reaches the contact circle, else (it does not reach it, e.g. by noise) the
    direction of the middle of ``x0`` and ``x1``. Shapes (m, 2); m, m/s."""
    a = np.sum(u_in * u_in, axis=1)
    b = 2.0 * np.sum(x0 * u_in, axis=1)
    c = np.sum(x0 * x0, axis=1) - rc * rc
    disc = b * b - 4.0 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (-b + np.sqrt(disc)) / (2.0 * a)
    hit = (disc >= 0) & (a > 0) & np.isfinite(s)
    pt = np.where(hit[:, None], x0 + u_in * np.where(hit, s, 0.0)[:, None], 0.5 * (x0 + x1))
    n = np.hypot(pt[:, 0], pt[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        return pt / n[:, None]


def tangential_ratios(impacts: pd.DataFrame, min_tangential_mps: float = 0.3) -> np.ndarray:
    """Share of the tangential velocity every impact keeps: ``vt_out / vt_in``.

    Parameters
    ----------
    impacts : DataFrame
        :func:`drum_wall_impacts` output.
    min_tangential_mps : float
        Impacts with ``|vt_in|`` below this are left out, m/s (> 0; the ratio of a small
        tangential velocity is dominated by the position noise).

    Returns
    -------
    ndarray, shape (m,)
        Dimensionless ratios (1: all kept; negative: reversed).
    """
    if not min_tangential_mps > 0:
        raise ValueError(f"min_tangential_mps = {min_tangential_mps!r}: must be a speed > 0 m/s")
    vt_in = impacts["vt_in_mps"].to_numpy(np.float64)
    vt_out = impacts["vt_out_mps"].to_numpy(np.float64)
    keep = np.abs(vt_in) >= min_tangential_mps
    return vt_out[keep] / vt_in[keep]


def ratio_quantiles(ratios, p) -> np.ndarray:
    """Quantiles of rebound ratios (linear interpolation between order statistics).

    Parameters
    ----------
    ratios : array_like, shape (m,)
        Ratios, e.g. from :func:`tangential_ratios` (non-finite values are dropped).
    p : array_like, shape (P,)
        Probabilities in [0, 1].

    Returns
    -------
    ndarray, shape (P,)
    """
    v = np.asarray(ratios, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size < 2:
        raise ValueError(f"ratios: need at least 2 finite rebound ratios, got {v.size} (too few drum-wall "
                         f"impacts were seen; a longer video, or a lower min_normal_mps, gives more)")
    pp = np.asarray(p, dtype=np.float64)
    if pp.ndim != 1 or np.any((pp < 0) | (pp > 1)):
        raise ValueError(f"p: need probabilities in [0, 1], got {p!r}")
    return np.quantile(v, pp)


def kept_shares(impacts: pd.DataFrame, min_tangential_mps: float = 0.3, max_jump_mps: float = np.inf,
                ratio_limits=(-np.inf, np.inf), normal_limits=(-np.inf, np.inf)) -> dict:
    """Shares of the tangential and normal velocity the drum-wall impacts keep, pooled.

    The pooled ratio ``R = sum(vt_out * sign(vt_in)) / sum(|vt_in|)`` over impacts with
    ``|vt_in| >= min_tangential_mps`` is nearly free of the position noise of a tracker: noise
    adds zero-mean terms to both sums, whereas it widens the distribution of per-impact ratios
    (:func:`tangential_ratios`) and so moves their quantiles. The normal share
    ``-sum(vn_out) / sum(vn_in)`` is the pooled normal rebound ratio.

    ``max_jump_mps`` leaves out the hardest impacts, whose velocity jump ``|v_out - v_in|``
    exceeds it: a tracker that links by predicted positions loses a ball whose position after
    the impact is far from the prediction (at 1000 fps, a 3 m/s jump moves it 3 mm, more than a
    ball radius), so it sees fewer hard impacts than exist, and hard impacts keep less of their
    tangential velocity. Cutting both the tracked and the simulated impacts below such a jump
    compares like with like.

    ``ratio_limits = (lo, hi)`` winsorises every impact's ratio: its term ``a_i`` is clipped to
    ``[lo b_i, hi b_i]``. Impacts far outside the physical range (a ball hit by another during
    the kink, a mislinked track) then count as ``lo`` or ``hi`` instead of dominating the
    scatter: measured on simulated 600 rpm runs, limits (0.6, 1.2) cut the standard error of
    the share by a quarter, while position noise of 0.16 px (at 4000 px/m, 1000 fps) moves the
    share by less than 1e-3 (limits nearer the bulk, e.g. (0.7, 1.1), gain more and are moved
    more by the noise).

    ``normal_limits = (lo, hi)`` leaves out impacts whose own normal rebound ratio
    ``-vn_out / vn_in`` is outside ``[lo, hi]``: a kink that is not one clean wall impact. A wall
    at rest cannot return more normal speed than it got (ratio > 1), and a rebound far below
    ``e_n`` is a kink whose incoming or outgoing velocity is not the free flight on that side.
    That is what a tracker makes of an impact when it places the kink one frame late (the
    incoming velocity then holds part of the rebound: smaller ``vn_in``, smaller ``|vt_in|``, so
    both ratios too high) or early, or when it swaps two balls at the wall; the camera model
    sees the kink in the right frame. Measured on a rendered and tracked 5 s rotor-mill video
    (e_t 0.35), against the simulated truth of the same balls: 9 % of the tracked impacts sat
    one frame late, with a pooled tangential share of 0.971 where the truth at the right frames
    was 0.919 (normal share 1.32), 4 % one frame early, 5 % were swaps; together they lifted the
    tracked share over the camera model's by +0.0025 (e_t +0.03). Limits (0.4, 1.0) leave out
    227 of those 425 misplaced kinks and 98 of the 157 swaps, but only 8 % of the camera
    model's impacts; the tracked share is then within 0.0003 of the camera model's (four
    videos at e_t 0.35-0.8: -0.0021 .. +0.0005, where it was -0.0004 .. +0.0025).

    Parameters
    ----------
    impacts : DataFrame
        :func:`drum_wall_impacts` output.
    min_tangential_mps : float
        As in :func:`tangential_ratios`, m/s.
    max_jump_mps : float
        Largest velocity jump of a counted impact, m/s (> 0; default: no limit).
    ratio_limits : (float, float)
        Winsorising limits of the per-impact ratio, ``lo < hi`` (default: none).
    normal_limits : (float, float)
        Range of the per-impact normal rebound ratio ``-vn_out / vn_in`` of a counted impact,
        ``lo < hi`` (default: any).

    Returns
    -------
    dict
        ``tangential`` and ``normal`` (dimensionless; NaN without impacts), ``tangential_se``
        (the standard error of ``tangential`` from the scatter of the impacts, delta method:
        ``sqrt(sum((a_i - R b_i)**2)) / sum(b_i)`` with ``a = vt_out sign(vt_in)`` (clipped),
        ``b = |vt_in|``),
        ``n_impacts`` (impacts in the tangential share), ``n_all`` (impacts within the jump and
        normal-ratio limits).
    """
    if not min_tangential_mps > 0:
        raise ValueError(f"min_tangential_mps = {min_tangential_mps!r}: must be a speed > 0 m/s")
    if not max_jump_mps > 0:
        raise ValueError(f"max_jump_mps = {max_jump_mps!r}: must be a speed > 0 m/s (inf: no limit)")
    lo, hi = (float(v) for v in ratio_limits)
    if not lo < hi:
        raise ValueError(f"ratio_limits = {tuple(ratio_limits)!r}: need lo < hi")
    n_lo, n_hi = (float(v) for v in normal_limits)
    if not n_lo < n_hi:
        raise ValueError(f"normal_limits = {tuple(normal_limits)!r}: need lo < hi (range of -vn_out / vn_in)")
    vt_in = impacts["vt_in_mps"].to_numpy(np.float64)
    vt_out = impacts["vt_out_mps"].to_numpy(np.float64)
    vn_in = impacts["vn_in_mps"].to_numpy(np.float64)
    vn_out = impacts["vn_out_mps"].to_numpy(np.float64)
    soft = np.hypot(vn_out - vn_in, vt_out - vt_in) <= max_jump_mps
    if np.isfinite(n_lo) or np.isfinite(n_hi):
        with np.errstate(divide="ignore", invalid="ignore"):
            n_ratio = -vn_out / vn_in
        soft &= (n_ratio >= n_lo) & (n_ratio <= n_hi)
    vt_in, vt_out, vn_in, vn_out = vt_in[soft], vt_out[soft], vn_in[soft], vn_out[soft]
    keep = np.abs(vt_in) >= min_tangential_mps
    b = np.abs(vt_in[keep])
    a = np.clip(vt_out[keep] * np.sign(vt_in[keep]), lo * b, hi * b)
    nan = float("nan")
    r = float(a.sum() / b.sum()) if keep.any() else nan
    se = float(np.sqrt(np.sum((a - r * b) ** 2)) / b.sum()) if keep.sum() > 1 else nan
    return {"tangential": r, "tangential_se": se,
            "normal": float(-np.sum(vn_out) / np.sum(vn_in)) if vn_in.size else nan,
            "n_impacts": int(keep.sum()), "n_all": int(vn_in.size)}
