"""From tracks to one row per impact: the drop-test pipeline.

For each tracks source (a file or a DataFrame; one camera, one plate):

1. positions to metres (x right, y up) and times ``t = frame / fps``;
2. candidate impacts from upward jumps of the velocity (:func:`flights.find_impacts`)
   along the image's up axis, then one acceleration vector fitted to every
   flight of the source (:func:`flights.fit_gravity`): its direction is "up"
   for a rolled camera, its magnitude is checked against ``g_mps2``
   (a wrong fps or px/m shows here);
3. in the plate frame (z normal, s along the plate) each flight is fitted with
   known gravity, never using a frame within ``guard_intervals`` frame
   intervals (or half an exposure) of an impact;
4. the contact line ``z_c`` (the centre height at contact) is the weighted
   mean of the heights where consecutive flights meet, over all impacts of
   the track; the impact instant is where the incoming and outgoing parabolas
   cross ``z_c``; approach and rebound speeds are the fitted normal speeds
   there; steps 3-4 are repeated with the refined impact times;
5. ``e_n = v_out / v_in`` with a 1-sigma error propagated from the flight
   covariances and the error of ``z_c``. The flight covariances come from the
   scatter about the parabola, widened for time-correlated tracker errors
   (:func:`flights.correlation_inflation`), plus a term for a centre bias
   that changes along the image (``centre_bias_gradient``: by default
   measured per flight, from how far the flight's own curvature departs from
   g, plus a small floor) and an optional fixed centre systematic
   (``centre_sys_px``). Coverage over rendered and tracked impacts: see
   benchmarks/restitution_coverage.py and its results JSON.

A track that follows a longer track's ball over most of its frames (a
highlight tracked beside the ball) is left out, so no impact is reported twice.

Tangential restitution (oblique impacts) assumes that **the ball does not
spin during the first measured flight of its track** (a ball released without
spin). Each impact's tangential impulse changes the spin of a solid sphere
(q = 2/5) by ``R dw = (5/2) dvt``, so the contact-point slip before impact k is
``u_in = 3.5 vt_k - 2.5 vt_0`` (vt_0: tangential speed in the first measured
flight) and ``e_t = u_out / u_in`` (physics.md 1.1: ``g_t' = e_t g_t``,
``beta = -e_t``). ``e_t`` is NaN when the slip is not clearly above zero
(straight drops).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from restitution.flights import fit_flight, fit_gravity, find_impacts
from restitution.tables import read_tracks

#: Columns fixed by design.md, in order.
IMPACT_COLUMNS = [
    "particle", "t_impact_s", "v_in_mps", "v_out_mps", "e_n", "e_n_err",
    "vt_in_mps", "vt_out_mps",
]
#: Further columns this package adds.
EXTRA_COLUMNS = [
    "e_t", "e_t_err", "v_in_err_mps", "v_out_err_mps", "source", "bounce",
    "n_in", "n_out", "t_in_s", "t_out_s",
]

#: Spin transfer of a solid sphere on a wall: slip changes by (1 + 1/q) dvt.
_SLIP_PER_DVT = 3.5
#: Slip lower bound for an impact to count as oblique (m/s).
OBLIQUE_MIN_SLIP_MPS = 0.02
#: A segment whose height varies less than this (m, plus that many noise sigmas) is a
#: ball at rest, not a flight.
REST_RANGE_M = 1e-4
REST_RANGE_SIGMAS = 20.0
#: A flight is rejected (not a free flight) when its RMS residual exceeds four
#: times the typical one and this many pixels.
FLIGHT_RMS_FLOOR_PX = 0.1
#: ... and this fraction of its height range.
NOT_A_FLIGHT_FRACTION = 0.001
#: Largest gap (frames) between two tracks that are joined into one.
STITCH_MAX_GAP_FRAMES = 30
#: Default gradient of the tracker's centre bias along the image (px per px).
#: Measured against exact truth on 60 rendered and tracked drops (5000 px/m,
#: 2.5 mm ball, backlit and frontlit, sensor noise 0.008 and 0.05, 500-3000
#: fps): the slope of the centre error against height over the release
#: flight was 1e-5 to 3e-3, larger at low frame rates and frontlit (1e-4 to
#: 2.7e-4 frontlit at 1500-3000 fps); the default is its rms over all drops.
CENTRE_BIAS_GRADIENT = 7e-4
#: Part of the centre-bias gradient that no flight's curvature shows (px per px),
#: added in quadrature to each flight's measured one (:func:`flight_gradient`).
CENTRE_BIAS_GRADIENT_FLOOR = 1e-4
#: A flight's curvature counts as distorted beyond this many of its own sigmas.
MEASURED_GRADIENT_SIGMAS = 2.0
#: Impacts spread further than this along the plate (m) also give its slope.
SLOPE_MIN_SPREAD_M = 0.002


@dataclass
class _Track:
    source: str
    particle: int
    frame: np.ndarray
    t: np.ndarray
    p: np.ndarray  # (N, 2) metres, x right, y up
    radius: float = float("nan")  # m, median over the track


# --------------------------------------------------------------------------- input


def _sources(tracks):
    """Normalise ``tracks`` to a list of (label, DataFrame)."""
    if isinstance(tracks, (pd.DataFrame, str, Path)):
        tracks = [tracks]
    out = []
    for i, item in enumerate(tracks):
        if isinstance(item, pd.DataFrame):
            out.append((f"tracks[{i}]" if len(tracks) > 1 else "tracks", item))
        elif isinstance(item, (str, Path)):
            out.append((str(item), read_tracks(item)))
        else:
            raise ValueError(
                f"tracks[{i}] is a {type(item).__name__}: must be a DataFrame or a path to a tracks file"
            )
    if not out:
        raise ValueError("tracks: empty; give at least one tracks table or file")
    return out


def _split_tracks(label, df, fps, px_per_m):
    cols = set(df.columns)
    for c in ("frame", "particle"):
        if c not in cols:
            raise ValueError(f"{label}: column {c!r} missing; a tracks table needs frame, particle, x_px, y_px")
    if {"x_px", "y_px"} <= cols:
        x = df["x_px"].to_numpy(float) / px_per_m
        y = -df["y_px"].to_numpy(float) / px_per_m  # y up; the offset (H - 1) / S drops out
    elif {"x_m", "y_m"} <= cols:
        x = df["x_m"].to_numpy(float)
        y = df["y_m"].to_numpy(float)
    else:
        raise ValueError(f"{label}: columns x_px, y_px (or x_m, y_m) missing")
    frame = df["frame"].to_numpy()
    if not np.all(np.isfinite(frame)) or np.any(frame != np.round(frame)):
        raise ValueError(f"{label}: column 'frame' must hold integer frame numbers")
    frame = frame.astype(np.int64)
    t = frame / fps
    if "t_s" in cols:
        ts = df["t_s"].to_numpy(float)
        bad = np.abs(ts - t) > 0.01 / fps
        if np.any(bad):
            k = int(np.argmax(bad))
            implied = frame[k] / ts[k] if ts[k] > 0 else float("nan")
            raise ValueError(
                f"--fps {fps:g} contradicts {label}: frame {frame[k]} has t_s = {ts[k]:.6g} s "
                f"(frame / t_s = {implied:.6g} fps); give the frame rate the tracks were made with"
            )
    good = np.isfinite(x) & np.isfinite(y)
    part = df["particle"].to_numpy()
    r = df["r_px"].to_numpy(float) / px_per_m if "r_px" in cols else None
    out = []
    for pid in pd.unique(part[good]):
        m = good & (part == pid)
        order = np.argsort(frame[m], kind="stable")
        f = frame[m][order]
        if np.any(np.diff(f) == 0):
            dup = int(f[np.argmax(np.diff(f) == 0)])
            raise ValueError(f"{label}: particle {pid} has two rows for frame {dup}; one detection per frame allowed")
        rad = float(np.nanmedian(r[m])) if r is not None and np.any(np.isfinite(r[m])) else float("nan")
        out.append(_Track(label, int(pid), f, t[m][order], np.column_stack([x[m][order], y[m][order]]), rad))
    return out


# --------------------------------------------------------------------------- helpers


def _propagate(fun, x, cov):
    """Value and 1-sigma error of scalar ``fun(x)`` by central differences."""
    x = np.asarray(x, dtype=float)
    f0 = fun(x)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    grad = np.zeros(x.size)
    for i in range(x.size):
        h = sd[i] * 1e-3 if sd[i] > 0 else 0.0
        if h == 0.0:
            continue
        xp = x.copy()
        xm = x.copy()
        xp[i] += h
        xm[i] -= h
        grad[i] = (fun(xp) - fun(xm)) / (2 * h)
    return f0, float(np.sqrt(max(grad @ cov @ grad, 0.0)))


def _block(*blocks):
    n = sum(b.shape[0] for b in blocks)
    out = np.zeros((n, n))
    i = 0
    for b in blocks:
        k = b.shape[0]
        out[i : i + k, i : i + k] = b
        i += k
    return out


def _meeting_point(f1, f2):
    """Time (s), height z (m) and along-plate position s (m) where two flights with the same g meet."""
    g = f1.g
    # velocity difference, the same at every time: -(v_in + v_out) < 0 at a bounce
    c1 = (f1.b + g * f1.tm) - (f2.b + g * f2.tm)
    if c1 >= 0:
        return float("nan"), float("nan"), float("nan")
    c0 = (f1.a - f1.b * f1.tm - 0.5 * g * f1.tm**2) - (f2.a - f2.b * f2.tm - 0.5 * g * f2.tm**2)
    t_star = -c0 / c1
    s_star = 0.5 * (f1.c + f1.d * (t_star - f1.tm) + f2.c + f2.d * (t_star - f2.tm))
    return float(t_star), float(f1.z(t_star)), float(s_star)


def _segments(t, impact_times, guard):
    """Masks of the flights between impacts, frames within ``guard`` of an impact left out."""
    bounds = np.concatenate([[-np.inf], np.sort(impact_times), [np.inf]])
    near = np.zeros(t.size, dtype=bool)
    for ti in impact_times:
        near |= np.abs(t - ti) < guard
    return [(t > bounds[j]) & (t < bounds[j + 1]) & ~near for j in range(bounds.size - 1)]


@dataclass(frozen=True)
class ContactLine:
    """Where the ball centre touches the plate: ``z = z0 + k (s - s_ref)`` (m).

    ``k`` is the plate's slope in the gravity frame (a plate not quite level,
    or the remaining error of the fitted camera roll); it is fitted only when
    the impacts are spread along the plate, otherwise 0. ``cov`` is the 2x2
    covariance of (z0, k).
    """

    z0: float
    k: float
    s_ref: float
    cov: np.ndarray


def _with(f, a, b, c, d):
    return replace(f, a=float(a), b=float(b), c=float(c), d=float(d))


def _normal_speed(a, b, c, d, z0, k, s_ref, g, rising):
    """Speed (m/s) normal to the contact line where flight (a, b, c, d) crosses it.

    The height above the line, ``h(tau) = (a - z0 - k (c - s_ref)) + (b - k d) tau
    - g tau^2 / 2``, is again a parabola; its rate at the crossing is
    ``-+ sqrt((b - k d)^2 + 2 g h0)``, and the speed normal to the line divides
    that by ``sqrt(1 + k^2)``. Returns (speed, tau) or (NaN, NaN).
    """
    h0 = a - z0 - k * (c - s_ref)
    b1 = b - k * d
    disc = b1 * b1 + 2.0 * g * h0
    if not disc > 0:
        return float("nan"), float("nan")
    root = math.sqrt(disc)
    tau = (b1 - root) / g if rising else (b1 + root) / g
    return root / math.sqrt(1.0 + k * k), tau


# --------------------------------------------------------------------------- one track


class _Analysis:
    """Settings shared by every track of a call."""

    def __init__(self, fps, g, guard, min_points, centre_sys_m=0.0, rms_floor_m=1e-7,
                 bias_gradient=0.0):
        self.centre_sys_m = centre_sys_m
        self.bias_gradient = bias_gradient
        self.rms_floor_m = rms_floor_m
        self.fps = fps
        self.dt = 1.0 / fps
        self.g = g
        self.guard = guard
        self.min_points = min_points

    def fit_flights(self, t, z, s, impact_times, sigma_det, guard=None):
        masks = _segments(t, impact_times, self.guard if guard is None else guard)
        fits, heights = [], []
        for m in masks:
            f = None
            if m.sum() >= self.min_points:
                f = fit_flight(t[m], z[m], s[m], self.g)
                if f is not None and f.n < self.min_points:
                    f = None
            fits.append(f)
            heights.append(float(np.ptp(z[m])) if m.any() else 0.0)
        # a "flight" that is not one (the ball resting on the plate, two
        # bounces taken as one) fits far worse than the others: drop it. The
        # bar is relative to the other flights, but never below a tenth of a
        # pixel nor 0.1 % of the flight's height, so that a tracker's small
        # speed-dependent bias does not reject a long flight.
        sig = [f.sigma_z for f in fits if f is not None]
        if sig:
            ref = max(4.0 * max(float(np.median(sig)), sigma_det), self.rms_floor_m)
            fits = [f if f is not None and f.sigma_z <= max(ref, NOT_A_FLIGHT_FRACTION * h) else None
                    for f, h in zip(fits, heights)]
        return fits

    def prune(self, t, z, s, times, fits, sigma_det):
        """Drop candidates next to a flight that failed, when that makes more impacts measurable.

        A burst of bad detections (a tracker locking onto something else for a
        few frames) gives a spurious candidate and a short "flight" that fits
        nothing; merged with its neighbour (whose fit rejects the bad frames as
        outliers) the real impacts on both sides become measurable again.
        """
        def score(fl):
            return sum(1 for a, b in zip(fl[:-1], fl[1:]) if a is not None and b is not None)

        def spread(fl):
            return sum(f.sigma_z for f in fl if f is not None)

        guard = self.guard + self.dt
        while times.size > 1:
            best = None
            # one spurious candidate, or two in a row (a burst seen twice)
            drops = [[k] for k in range(times.size)]
            if times.size > 2:
                drops += [[k, k + 1] for k in range(times.size - 1)]
            for drop in drops:
                if all(fits[k] is not None and fits[k + 1] is not None for k in drop):
                    continue
                trial = np.delete(times, drop)
                tf = self.fit_flights(t, z, s, trial, sigma_det, guard=guard)
                key = (score(tf), -spread(tf))
                if key[0] > score(fits) and (best is None or key > best[0]):
                    best = (key, trial, tf)
            if best is None:
                break
            _, times, fits = best
        return times, fits

    def real_jumps(self, fits, times):
        """Mask of candidate impacts whose flights on both sides show an upward velocity jump.

        The jump is the outgoing minus the incoming normal velocity at the
        candidate time; it must exceed five times its error and ``2 g`` times a
        frame interval. Candidates next to a missing flight are kept.
        """
        keep = np.ones(times.size, dtype=bool)
        for k, ti in enumerate(times):
            f1, f2 = fits[k], fits[k + 1]
            if f1 is None or f2 is None:
                continue
            # velocity at ti is b - g (ti - tm); only b is uncertain there
            var = float(f1.cov_ab[1, 1] + f2.cov_ab[1, 1])
            jump = (f2.b - f2.g * (ti - f2.tm)) - (f1.b - f1.g * (ti - f1.tm))
            keep[k] = jump > max(5.0 * math.sqrt(max(var, 0.0)), 2.0 * self.g * self.dt)
        return keep

    def contact_line(self, fits):
        """Fit the contact line to the points where consecutive flights meet; ContactLine or None."""
        zs, ss, vs = [], [], []
        for f1, f2 in zip(fits[:-1], fits[1:]):
            if f1 is None or f2 is None:
                continue
            x = np.array([f1.a, f1.b, f2.a, f2.b])
            cov = _block(f1.cov_ab, f2.cov_ab)

            def height(v, f1=f1, f2=f2):
                return _meeting_point(_with(f1, v[0], v[1], f1.c, f1.d), _with(f2, v[2], v[3], f2.c, f2.d))[1]

            t_star = _meeting_point(f1, f2)[0]
            # flights of one bounce meet between their last and first frames
            if not (f1.t_last - self.dt <= t_star <= f2.t_first + self.dt):
                continue
            z, err = _propagate(height, x, cov)
            if np.isfinite(z) and np.isfinite(err):
                zs.append(z)
                ss.append(_meeting_point(f1, f2)[2])
                vs.append(max(err, 1e-9) ** 2)
        if not zs:
            return None
        zs, ss, vs = np.array(zs), np.array(ss), np.array(vs)
        keep = np.ones(zs.size, dtype=bool)
        sloped = zs.size >= 3 and np.ptp(ss) > SLOPE_MIN_SPREAD_M
        for _ in range(3):
            w = 1.0 / vs[keep]
            s_ref = float(np.sum(w * ss[keep]) / np.sum(w))
            if sloped and keep.sum() >= 3:
                A = np.column_stack([np.ones(keep.sum()), ss[keep] - s_ref])
            else:
                A = np.ones((keep.sum(), 1))
            Aw = A * np.sqrt(w)[:, None]
            coef, *_ = np.linalg.lstsq(Aw, zs[keep] * np.sqrt(w), rcond=None)
            cov = np.linalg.inv(Aw.T @ Aw)
            pred = coef[0] + (coef[1] * (ss - s_ref) if coef.size > 1 else 0.0)
            r = (zs - pred) / np.sqrt(vs)
            dof = keep.sum() - coef.size
            if dof > 0:
                cov *= max(1.0, float(np.sum(r[keep] ** 2)) / dof)
            new_keep = np.abs(r) <= 5.0 * max(1.0, 1.4826 * float(np.median(np.abs(r))))
            if np.array_equal(new_keep, keep) or new_keep.sum() < 1:
                break
            keep = new_keep
        full = np.zeros((2, 2))
        full[: coef.size, : coef.size] = cov
        return ContactLine(float(coef[0]), float(coef[1]) if coef.size > 1 else 0.0, s_ref, full)

    def crossings(self, fits, line):
        """Per impact between flights k and k+1: (t_in, t_out) where they cross the line, or None."""
        out = []
        g = self.g
        for f1, f2 in zip(fits[:-1], fits[1:]):
            if f1 is None or f2 is None:
                out.append(None)
                continue
            v1, tau1 = _normal_speed(f1.a, f1.b, f1.c, f1.d, line.z0, line.k, line.s_ref, g, False)
            v2, tau2 = _normal_speed(f2.a, f2.b, f2.c, f2.d, line.z0, line.k, line.s_ref, g, True)
            if not (np.isfinite(v1) and np.isfinite(v2)):
                out.append(None)
                continue
            t_in, t_out = f1.tm + tau1, f2.tm + tau2
            tol = 0.5 * self.dt
            ok = (t_in >= f1.t_last - tol) and (t_out <= f2.t_first + tol) and abs(t_in - t_out) <= self.dt
            out.append((t_in, t_out) if ok else None)
        return out


def analyse_track(track, up, analysis):
    """Impacts of one track in the plate frame given by ``up``; (list of row dicts, diagnostics)."""
    along = np.array([up[1], -up[0]])
    t, p = track.t, track.p
    z = p @ up
    s = p @ along
    g = analysis.g
    idx, sigma_det = find_impacts(t, z, analysis.fps, g)
    sigma_det = sigma_det if np.isfinite(sigma_det) else 0.0
    info = {"impacts_detected": int(idx.size), "sigma_z_m": sigma_det}
    if idx.size == 0:
        return [], info
    times = t[idx].astype(float)
    # first pass: a detection is good to about a sample, so guard one more
    fits = analysis.fit_flights(t, z, s, times, sigma_det, guard=analysis.guard + analysis.dt)
    # a candidate where the velocity does not jump (noise in a flight) splits one
    # flight in two: drop it and fit the flight whole
    keep = analysis.real_jumps(fits, times)
    if not keep.all():
        times = times[keep]
        info["impacts_detected"] = int(keep.sum())
        if times.size == 0:
            return [], info
        fits = analysis.fit_flights(t, z, s, times, sigma_det, guard=analysis.guard + analysis.dt)
    times, fits = analysis.prune(t, z, s, times, fits, sigma_det)
    info["impacts_detected"] = int(times.size)
    line = None
    for _ in range(3):
        line = analysis.contact_line(fits)
        if line is None:
            break
        for k, c in enumerate(analysis.crossings(fits, line)):
            if c is not None:
                times[k] = 0.5 * (c[0] + c[1])
        fits = analysis.fit_flights(t, z, s, times, sigma_det)
    if line is None:
        return [], info
    line = analysis.contact_line(fits) or line
    info.update({"contact_z_m": line.z0, "contact_z_err_m": math.sqrt(line.cov[0, 0]),
                 "contact_slope": line.k})
    cross = analysis.crossings(fits, line)
    if analysis.centre_sys_m > 0:
        fits = [None if f is None else _with_systematic(f, analysis.centre_sys_m) for f in fits]
    if analysis.bias_gradient is None:
        fits = [None if f is None else _with_bias_gradient(f, flight_gradient(f, g)) for f in fits]
    elif analysis.bias_gradient > 0:
        fits = [None if f is None else _with_bias_gradient(f, analysis.bias_gradient) for f in fits]
    first = next((f for f in fits if f is not None), None)
    rows = []
    for k, c in enumerate(cross):
        if c is None:
            continue
        f1, f2 = fits[k], fits[k + 1]
        x = np.array([f1.a, f1.b, f1.c, f1.d, f2.a, f2.b, f2.c, f2.d, line.z0, line.k])
        cov = _block(f1.cov_ab, f1.cov_cd, f2.cov_ab, f2.cov_cd, line.cov)

        def v_in(v):
            return _normal_speed(v[0], v[1], v[2], v[3], v[8], v[9], line.s_ref, g, False)[0]

        def v_out(v):
            return _normal_speed(v[4], v[5], v[6], v[7], v[8], v[9], line.s_ref, g, True)[0]

        vi, vi_err = _propagate(v_in, x, cov)
        vo, vo_err = _propagate(v_out, x, cov)
        e_n, e_n_err = _propagate(lambda v: v_out(v) / v_in(v), x, cov)
        e_t, e_t_err = _tangential(first, f1, f2)
        rows.append({
            "particle": track.particle, "t_impact_s": 0.5 * (c[0] + c[1]),
            "v_in_mps": vi, "v_out_mps": vo, "e_n": e_n, "e_n_err": e_n_err,
            "vt_in_mps": f1.d, "vt_out_mps": f2.d, "e_t": e_t, "e_t_err": e_t_err,
            "v_in_err_mps": vi_err, "v_out_err_mps": vo_err, "source": track.source,
            "bounce": k, "n_in": f1.n, "n_out": f2.n, "t_in_s": c[0], "t_out_s": c[1],
        })
    return rows, info


def _with_systematic(f, delta):
    """Add a centre systematic ``delta`` (m) to a flight's covariances.

    A bias that does not average out over the flight (sub-pixel locking, a
    speed-dependent centroid shift) moves the fitted height by about ``delta``
    and the velocity by up to ``sqrt(12) delta / T`` (T = the flight's span).
    """
    span = max(f.t_last - f.t_first, 1e-12)
    extra = np.diag([delta**2, 12.0 * delta**2 / span**2])
    return replace(f, cov_ab=f.cov_ab + extra, cov_cd=f.cov_cd + extra)


def _with_bias_gradient(f, kappa):
    """Add the error of a centre bias that changes along the image (gradient ``kappa``, m per m).

    A tracker's bias depends on where the ball is (lighting, vignetting, the
    plate's reflection coming closer): over a flight that moves the ball by
    ``dz`` it changes by about ``kappa * dz``, which tilts the fitted line by
    ``kappa`` times the flight's mean velocity. A symmetric flight (up and
    down again) hardly feels it; the release flight, which only falls, does.
    Added per flight as independent (the gradient's sign and size vary along
    the image).
    """
    span = max(f.t_last - f.t_first, 1e-12)
    vz = (f.z(f.t_last) - f.z(f.t_first)) / span
    extra_ab = np.diag([0.0, (kappa * vz) ** 2])
    extra_cd = np.diag([0.0, (kappa * f.d) ** 2])
    return replace(f, cov_ab=f.cov_ab + extra_ab, cov_cd=f.cov_cd + extra_cd)


def measured_gradient(f, g_ref):
    """Centre-bias gradient (m per m) that one flight's own curvature shows.

    A centre bias that grows by ``kappa`` per unit of height stretches the
    measured flight by ``1 + kappa``: its freely fitted acceleration is
    ``(1 + kappa) g``, while the flight is fitted with ``g_ref``, which tilts
    the fitted line by ``kappa`` times the flight's mean velocity. The
    estimate is ``|g_free / g_ref - 1|`` where that exceeds
    :data:`MEASURED_GRADIENT_SIGMAS` of its own error, else 0: a flight
    consistent with ``g_ref`` adds nothing (counting noise-level deviations
    too made errors of white-noise tracks 5 % too wide).
    ``g_ref`` is the acceleration the flights are fitted with, so a slightly
    wrong scale shows here as well.
    """
    if not (np.isfinite(f.g_free) and np.isfinite(f.g_free_err)) or not g_ref > 0:
        return 0.0
    d = f.g_free / g_ref - 1.0
    e = f.g_free_err / g_ref
    return abs(d) if abs(d) > MEASURED_GRADIENT_SIGMAS * e else 0.0


def flight_gradient(f, g_ref, floor=CENTRE_BIAS_GRADIENT_FLOOR):
    """The gradient term used for one flight by default: measured, plus a floor, in quadrature."""
    return math.hypot(measured_gradient(f, g_ref), floor)


def _tangential(first, f1, f2):
    """e_t and its error under the no-spin-in-the-first-flight assumption."""
    if first is f1:
        x = np.array([f1.d, f2.d])
        cov = _block(f1.cov_cd[1:, 1:], f2.cov_cd[1:, 1:])

        def slips(v):
            return v[0], _SLIP_PER_DVT * v[1] - (_SLIP_PER_DVT - 1) * v[0]
    else:
        x = np.array([first.d, f1.d, f2.d])
        cov = _block(first.cov_cd[1:, 1:], f1.cov_cd[1:, 1:], f2.cov_cd[1:, 1:])

        def slips(v):
            u_in = _SLIP_PER_DVT * v[1] - (_SLIP_PER_DVT - 1) * v[0]
            u_out = _SLIP_PER_DVT * v[2] - (_SLIP_PER_DVT - 1) * v[0]
            return u_in, u_out

    u_in, u_in_err = _propagate(lambda v: slips(v)[0], x, cov)
    if not abs(u_in) > max(10.0 * u_in_err, OBLIQUE_MIN_SLIP_MPS):
        return float("nan"), float("nan")
    return _propagate(lambda v: slips(v)[1] / slips(v)[0], x, cov)


# --------------------------------------------------------------------------- public


def restitution(tracks, fps, px_per_m, *, g_mps2=9.81, gravity="fixed", g_tolerance=0.03,
                fit_direction=True, guard_intervals=1.0, exposure_s=None, min_points=5,
                stitch=True, centre_sys_px=0.0, centre_bias_gradient=None,
                progress=None):
    """One row per impact from tracked drop tests.

    Parameters
    ----------
    tracks : DataFrame, path, or list of them
        Tracks tables (design.md: ``frame``, ``particle``, ``x_px``, ``y_px`` or
        ``x_m``, ``y_m``; ``t_s`` checked against ``frame / fps``). Each item is
        one camera and plate; a folder path is not accepted here (see
        :func:`restitution.tables.expand_track_paths`).
    fps : float
        Frame rate, Hz.
    px_per_m : float
        Image scale, px/m (ignored for tracks given only in metres).
    g_mps2 : float
        Gravity, m/s^2.
    gravity : {"fixed", "fitted"}
        Fit flights with ``g_mps2`` (default; about 4x smaller errors) or with
        the magnitude fitted to the source's flights. The direction is fitted
        either way (unless ``fit_direction`` is false).
    g_tolerance : float
        Largest allowed relative difference between fitted and given gravity;
        more means fps or px/m is wrong and raises ``ValueError``.
    fit_direction : bool
        Fit the direction of gravity in the image (a rolled camera). False:
        "up" is the image's -y axis.
    guard_intervals : float
        Frames closer than this many frame intervals to an impact are not used.
    exposure_s : float, optional
        Exposure time (s); frames whose exposure straddles an impact are not
        used (this matters only if it exceeds ``2 * guard_intervals / fps``).
    min_points : int
        Fewest frames a flight needs to be fitted (>= 3).
    centre_sys_px : float
        Systematic error of the tracked centres that does not average out
        over a flight (px, e.g. 0.005 for sub-pixel locking of a very clean
        video); added to every flight's covariance, so ``e_n_err`` includes
        it. Default 0: errors from the scatter about the parabolas only.
    centre_bias_gradient : float or None
        How much the tracker's centre bias changes per unit of travel in the
        image (px per px, dimensionless): it tilts each flight's fitted line
        by this fraction of the flight's mean velocity, which the residuals
        cannot show. None (default): measured per flight from its own
        curvature (:func:`measured_gradient`), plus
        :data:`CENTRE_BIAS_GRADIENT_FLOOR` in quadrature; a number: that
        gradient for every flight (the earlier default was
        :data:`CENTRE_BIAS_GRADIENT`); 0 leaves it out.
    stitch : bool
        Join tracks that a tracker broke (one ends, another starts within
        :data:`STITCH_MAX_GAP_FRAMES` frames nearby): a drop test has one ball,
        and a break at an impact would lose it.
    progress : bool, optional
        Show a progress bar over sources (default: only on a terminal).

    Returns
    -------
    DataFrame
        Columns :data:`IMPACT_COLUMNS` then :data:`EXTRA_COLUMNS`, SI units.
        ``attrs["sources"]`` holds per-source diagnostics (fitted gravity,
        roll, contact line, noise).

    Raises
    ------
    ValueError
        Bad options, missing columns, a source with no impact or only flights
        too short to fit, or gravity contradicting ``fps``/``px_per_m``.
    """
    fps = _positive("fps", fps, "Hz")
    px_per_m = _positive("px_per_m", px_per_m, "px/m")
    g_mps2 = _positive("g_mps2", g_mps2, "m/s^2")
    if gravity not in ("fixed", "fitted"):
        raise ValueError(f"gravity = {gravity!r}: must be 'fixed' or 'fitted'")
    if int(min_points) < 3:
        raise ValueError(f"min_points = {min_points!r}: must be >= 3")
    if not centre_sys_px >= 0:
        raise ValueError(f"centre_sys_px = {centre_sys_px!r}: must be >= 0 (px)")
    if centre_bias_gradient is not None and not centre_bias_gradient >= 0:
        raise ValueError(f"centre_bias_gradient = {centre_bias_gradient!r}: must be >= 0 (px per px)")
    if not guard_intervals >= 0:
        raise ValueError(f"guard_intervals = {guard_intervals!r}: must be >= 0")
    guard = max(guard_intervals / fps, 0.5 * exposure_s if exposure_s else 0.0)
    sources = _sources(tracks)
    from tqdm import tqdm
    import sys

    show = sys.stderr.isatty() if progress is None else bool(progress)
    rows, diags = [], []
    for label, df in tqdm(sources, desc="restitution", unit="source", disable=not show, file=sys.stderr):
        src_rows, diag = _analyse_source(label, df, fps, px_per_m, g_mps2, gravity, g_tolerance,
                                         fit_direction, guard, int(min_points), bool(stitch),
                                         float(centre_sys_px),
                                         None if centre_bias_gradient is None else float(centre_bias_gradient))
        rows.extend(src_rows)
        diags.append(diag)
    out = pd.DataFrame(rows, columns=IMPACT_COLUMNS + EXTRA_COLUMNS)
    out = out.sort_values(["source", "particle", "t_impact_s"], kind="stable").reset_index(drop=True)
    out.attrs["sources"] = diags
    return out


def _drop_shadows(tracks, overlap=0.8):
    """Leave out tracks that follow a longer track's ball (the same ball seen twice).

    A tracker can follow a highlight or a piece of the ball beside the ball
    itself; its impacts would be reported twice. A track is dropped if at
    least ``overlap`` of its frames are frames of a longer track and its
    median distance to that track's centre there is below the longer
    track's radius (2.5 mm if unknown). Returns the kept tracks and the
    number dropped.
    """
    order = sorted(range(len(tracks)), key=lambda i: -tracks[i].frame.size)
    kept = []
    for i in order:
        tr = tracks[i]
        dup = False
        for k in kept:
            common, ia, ib = np.intersect1d(tr.frame, k.frame, assume_unique=True, return_indices=True)
            if common.size < overlap * tr.frame.size or common.size == 0:
                continue
            reach = k.radius if np.isfinite(k.radius) else 0.0025
            if float(np.median(np.hypot(*(tr.p[ia] - k.p[ib]).T))) < reach:
                dup = True
                break
        if not dup:
            kept.append(tr)
    kept.sort(key=lambda tr: tr.frame[0])
    return kept, len(tracks) - len(kept)


def _stitch(tracks, fps, max_gap_frames=STITCH_MAX_GAP_FRAMES):
    """Join tracks of one ball that a tracker broke (often at an impact).

    Track B continues track A if it starts after A ends, within
    ``max_gap_frames`` frames, and its first centre lies within the distance
    a ball moving at 5 m/s covers in the gap (at least one radius, 2 mm if
    radii are unknown) of A's last centre. Returns the joined tracks and the
    number of joins.
    """
    tracks = sorted(tracks, key=lambda tr: tr.frame[0])
    out, joins = [], 0
    for tr in tracks:
        best = None
        for i, a in enumerate(out):
            gap = tr.frame[0] - a.frame[-1]
            if not 0 < gap <= max_gap_frames:
                continue
            reach = max(a.radius if np.isfinite(a.radius) else 0.002, 5.0 * gap / fps)
            if np.hypot(*(tr.p[0] - a.p[-1])) <= reach and (best is None or gap < best[1]):
                best = (i, gap)
        if best is None:
            out.append(tr)
            continue
        a = out[best[0]]
        out[best[0]] = _Track(a.source, a.particle, np.concatenate([a.frame, tr.frame]),
                              np.concatenate([a.t, tr.t]), np.vstack([a.p, tr.p]), a.radius)
        joins += 1
    return out, joins


def _trim_rest(track, band):
    """Drop a resting tail (the ball lying on the plate) and a hold before release.

    A run of at least 5 samples at the end (start) whose height stays within
    ``band`` (m) of the last (first) height is no flight.
    """
    y = track.p[:, 1]
    n = y.size
    end = n
    while end > 0 and abs(y[end - 1] - y[-1]) < band:
        end -= 1
    end = end if n - end >= 5 else n
    start = 0
    while start < end and abs(y[start] - y[0]) < band:
        start += 1
    start = max(start - 1, 0) if start >= 5 else 0
    if start == 0 and end == n:
        return track
    sl = slice(start, end)
    return _Track(track.source, track.particle, track.frame[sl], track.t[sl], track.p[sl], track.radius)


def _positive(name, value, unit):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: must be a number > 0 ({unit})") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} = {value!r}: must be a number > 0 ({unit})")
    return v


def _analyse_source(label, df, fps, px_per_m, g_mps2, gravity, g_tolerance, fit_direction, guard,
                    min_points, stitch, centre_sys_px, centre_bias_gradient=0.0):
    tracks = _split_tracks(label, df, fps, px_per_m)
    if not tracks:
        raise ValueError(f"{label}: no detections with finite positions")
    joins = 0
    if stitch:
        tracks, joins = _stitch(tracks, fps)
    tracks, shadows = _drop_shadows(tracks)
    # 1) flights along the image's up axis, for the common acceleration
    up0 = np.array([0.0, 1.0])
    flights, n_detected, longest = [], 0, 0
    noise = []
    for i, tr in enumerate(tracks):
        _, sig = find_impacts(tr.t, tr.p @ up0, fps, g_mps2)
        sig = sig if np.isfinite(sig) else 0.0
        tr = tracks[i] = _trim_rest(tr, REST_RANGE_SIGMAS * sig + REST_RANGE_M)
        idx, sig = find_impacts(tr.t, tr.p @ up0, fps, g_mps2)
        n_detected += idx.size
        if idx.size == 0:
            continue
        noise.append(sig if np.isfinite(sig) else 0.0)
        for m in _segments(tr.t, tr.t[idx], guard + 1.0 / fps):
            longest = max(longest, int(m.sum()))
            if m.sum() >= max(min_points, 4):
                flights.append((tr.t[m], tr.p[m]))
    if n_detected == 0:
        span = max(float(np.ptp(tr.p[:, 1])) for tr in tracks)
        raise ValueError(
            f"{label}: no impact found (the tracks span {span * 1000:.3g} mm vertically "
            f"with --px-per-m {px_per_m:g}); a drop test needs at least one bounce on the plate"
        )
    if not flights:
        raise ValueError(
            f"{label}: every flight between impacts has fewer than {min_points} usable frames "
            f"(longest: {longest}) at --fps {fps:g}; film at a higher frame rate or drop from higher"
        )
    gf = fit_gravity(flights)
    sigma = max(float(np.median(noise)), 1e-6)
    if float(np.min(gf.flight_rms)) > 10.0 * sigma:
        raise ValueError(
            f"{label}: the track between the impacts found is not a free flight (RMS residual "
            f"{1e6 * float(np.min(gf.flight_rms)):.3g} um for a position noise of {1e6 * sigma:.3g} um): "
            f"at --fps {fps:g} the bounces are too few frames apart to be told apart; film faster"
        )
    diag = {"source": label, "g_fit_mps2": gf.g, "g_fit_err_mps2": gf.g_err,
            "roll_deg": math.degrees(gf.roll_rad), "n_flights": gf.n_flights, "tracks_joined": joins,
            "tracks_dropped_as_duplicates": shadows}
    rel = gf.g / g_mps2 - 1.0
    if abs(rel) > g_tolerance and gf.g_err < 0.5 * g_tolerance * g_mps2:
        raise ValueError(
            f"{label}: the flights fall with {gf.g:.4g} m/s^2, {100 * rel:+.1f} % from g = {g_mps2:g} "
            f"(allowed {100 * g_tolerance:g} %): --fps {fps:g} or --px-per-m {px_per_m:g} is wrong "
            f"(consistent would be --fps {fps * math.sqrt(g_mps2 / gf.g):.5g} "
            f"or --px-per-m {px_per_m * gf.g / g_mps2:.5g})"
        )
    up = gf.up if fit_direction else up0
    g_use = gf.g if gravity == "fitted" else g_mps2
    analysis = _Analysis(fps, g_use, guard, min_points, centre_sys_px / px_per_m,
                         rms_floor_m=FLIGHT_RMS_FLOOR_PX / px_per_m, bias_gradient=centre_bias_gradient)
    rows, infos = [], []
    for tr in tracks:
        r, info = analyse_track(tr, up, analysis)
        info["particle"] = tr.particle
        rows.extend(r)
        infos.append(info)
    diag["tracks"] = infos
    if not rows:
        raise ValueError(
            f"{label}: {n_detected} impact(s) detected but none could be measured: the flights on both "
            f"sides need {min_points} frames each farther than {guard * fps:g} frame interval(s) "
            "from the impact, and must meet at a common contact line"
        )
    return rows, diag

