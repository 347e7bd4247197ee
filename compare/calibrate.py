"""``ballmill calibrate``: scene parameters whose runs look most like a tracked chamber video.

Every run is observed like the video: the simulated balls the camera would see
(:func:`compare.observe.observe_trajectories`, through the same camera model, rotor blades
included) give in-plane speeds by central differences along their tracks, in the same time
window as the tracked ones (``t_min_s`` skips the start-up transient of a rotor mill).

What is compared (``observable``):

* ``speeds`` (the default): those in-plane speeds (optionally only within ``roi_radius_m`` of
  the axis). They respond weakly to e_t: on a 300-ball rotor mill at 600 rpm one 2 s video
  pins e_t only to about +-0.1 (leave-one-out sigma 0.08-0.12).
* ``wall``: the share of tangential velocity kept at the drum-wall impacts of the seen balls
  (:mod:`compare.wall_impacts`): pooled over the impacts in the time window, each impact's
  ratio winsorised to :data:`WALL_RATIO_LIMITS`, impacts with a velocity jump above
  :data:`WALL_MAX_JUMP_MPS` left out (a tracker loses most of those), and so are kinks whose
  normal rebound ratio is outside :data:`WALL_NORMAL_RATIO_LIMITS` (not one clean impact: a
  tracker's kink placed a frame late or early, or two balls swapped). The cylinder is seen
  edge-on, so normal and tangential velocity are both in the image, and the tangential share a
  rebound keeps is set by e_t directly; the pooled share is nearly free of the tracker's
  position noise. Measured on simulated 2 s runs of that mill observed through the camera model
  (every impact counted), its leave-one-out e_t error per run is 0.025 against 0.093 for the
  speeds within 45 mm. Simulated impacts of crowded balls (another ball image within
  ``wall_min_gap_r`` radii) are left out, as the tracker misses most of them. The surface
  estimate's sigma also accounts for a video that shows fewer impacts than a run (a tracker
  follows only part of the balls at the wall): see :func:`_surface_result`.

Two methods:

* ``surface`` (one parameter, the default then; :mod:`compare.calibrate_surface`): a grid of
  ``n_grid`` values times ``replicates`` seeds, all at once on Dask; each run reduced to the
  quantiles of its speeds over p = 0.02 .. 0.5 (the slow half, which a tracker sees almost
  completely; it loses fast balls); a polynomial response surface of those quantiles against
  the parameter; the estimate minimises the trimmed quantile distance of the surface to the
  tracked quantiles (scipy ``minimize_scalar``, bounded). The interval is ``best +- 2 sigma``,
  sigma the RMS error of leave-one-out estimates in which each run near the estimate plays the
  experiment, so it includes the chaos of one experiment, not only of the mean. Then
  ``check_runs`` runs at that first estimate, with seeds the grid does not use, play the
  experiment against the whole surface: their mean error is the estimator's bias there and is
  taken off, their spread (or the leave-one-out sigma, the larger) sets sigma. Measured with the
  wall observable on 16 runs outside the grid (camera model, e_t 0.25-0.8): the 4-seed surface's
  estimates came out +0.015 high on average (sd 0.015), a bias the leave-one-out errors (mean
  0.000, rms 0.014) do not show, since every grid run is part of the surface it is checked on.
  With ``tracker_check`` (the wall observable; :mod:`compare.tracker_check`), clips of the first
  check runs are rendered and tracked like the video: the tracker's own error on the share
  (tracked minus camera model of the same run) is taken off the observed share, and its noise
  on a video of this many impacts, with the uncertainty of that correction, enters sigma. On
  the four 5 s benchmark videos (e_t 0.35-0.8) the current chamber tracker's share differed from
  the camera model's of the same runs by -0.0028 .. +0.0022 (e_t -0.03 .. +0.024), while the
  run-to-run chaos the check runs measure is about 0.0015 (e_t 0.016): without the tracker
  check the interval ignores the larger error.
* ``search`` (several parameters): the distance of a point is the mean over seeds of the
  1-Wasserstein distance (m/s) of the speeds; a coarse grid then a bounded scalar search (one
  parameter) or bounded Nelder-Mead (several). The interval of a parameter is the range of
  evaluated points whose mean distance is within the replicate noise of the minimum
  (``2 * sqrt(se_i**2 + se_best**2)``), widened to the next evaluated point on each side; for
  one parameter a quadratic near the minimum also gives ``sigma_quadratic``.

Every evaluation is a set of simulator runs sent to Dask as :func:`simulator.sweep.execute_run`
jobs (a local cluster by default, or a running scheduler), cached under the hash of
(scene, seed, code) like a sweep, so a repeated calibration reuses its runs.

Output folder (written under a temporary name, renamed when complete)::

    OUT/calibration.json   best values, intervals, every evaluation (per seed)
    OUT/distance.png       distance curve (one panel per parameter)
    OUT/runs/<key>/        the simulator runs
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import sys
import tomllib
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["OBSERVABLES", "Param", "parse_param", "check_params", "search", "noise_interval", "quadratic_sigma",
           "calibrate", "run_distance"]

#: What a run is reduced to (see the module docstring).
OBSERVABLES = ("speeds", "wall")
#: Drum-wall impacts with less tangential speed than this before the impact are left out, m/s.
WALL_MIN_TANGENTIAL_MPS = 0.3
#: Drum-wall impacts with a larger velocity jump are left out, m/s: a chamber tracker at 1000 fps
#: loses most of them (measured on a rendered 600 rpm run: it follows about 20 % of the impacts
#: the camera model sees up to a 3 m/s jump, 3-8 % above), and hard impacts keep less of their
#: tangential velocity, so counting them in the simulation only would bias the share.
WALL_MAX_JUMP_MPS = 3.0
#: Winsorising limits of the per-impact tangential ratio (see :func:`compare.wall_impacts.kept_shares`).
WALL_RATIO_LIMITS = (0.6, 1.2)
#: Range of the per-impact normal rebound ratio ``-vn_out / vn_in`` of a counted drum-wall impact
#: (see :func:`compare.wall_impacts.kept_shares`): kinks outside it are not one clean impact, mostly
#: a tracker's kink placed one frame late or early (its in- or outgoing velocity then holds part of
#: the rebound) or two balls swapped. The camera model places every kink in its right frame, so
#: without this cut the tracked share came out higher than the simulated one at low e_t (a rendered
#: 5 s video at e_t 0.35: +0.0025, e_t +0.03); with it, within 0.0003 (8 % of the simulated impacts
#: and 19 % of the tracked ones left out).
WALL_NORMAL_RATIO_LIMITS = (0.4, 1.0)
#: Simulated drum-wall impacts count only when the ball's image has no other ball image nearer
#: than this many image radii at both frames of the kink (:func:`compare.calibrate_view.neighbour_gaps`):
#: the tracker finds few of the crowded ones, and they keep less of their tangential velocity
#: (measured on a 5 s run at 600 rpm: share 0.935 below 1.5 radii, 0.934-0.944 above; the
#: tracker's impacts 0.9397 +- 0.0021, the camera model's 0.9370 +- 0.0011 with every impact,
#: 0.9383 +- 0.0014 with this cut).
WALL_MIN_GAP_R = 1.5

_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)+$")


@dataclass(frozen=True)
class Param:
    """One calibrated parameter: the scene keys it sets (all to the same value) and its bounds."""

    keys: tuple[str, ...]
    lo: float
    hi: float

    @property
    def name(self) -> str:
        return ",".join(self.keys)


def parse_param(spec: str) -> Param:
    """Parse ``KEY=LO:HI`` (``KEY`` may be several dotted keys joined by commas, set together).

    Raises
    ------
    ValueError
        A malformed key, a bound that is not a number, or ``LO >= HI`` (the option is named).
    """
    if not isinstance(spec, str) or spec.count("=") != 1:
        raise ValueError(f"--param {spec!r}: expected KEY=LO:HI, e.g. contact.ball_ball.e_t=0.3:1.0")
    key, rng = spec.split("=")
    keys = tuple(k.strip() for k in key.split(","))
    for k in keys:
        if not _KEY_RE.match(k):
            raise ValueError(f"--param {spec!r}: key {k!r} is not a dotted scene key like contact.ball_ball.e_t")
    parts = rng.split(":")
    if len(parts) != 2:
        raise ValueError(f"--param {spec!r}: the range must be LO:HI, two numbers")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError(f"--param {spec!r}: LO and HI must be numbers, got {parts[0]!r} and {parts[1]!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
        raise ValueError(f"--param {spec!r}: need finite LO < HI, got LO = {lo} and HI = {hi}")
    return Param(keys=keys, lo=lo, hi=hi)


def _overrides(params, x) -> dict:
    return {k: float(v) for p, v in zip(params, x) for k in p.keys}


def check_params(scene, params) -> None:
    """Refuse parameters the scene does not know or whose bounds it refuses, before any run.

    Both bounds of every parameter are validated by :func:`simulator.scene.load_scene`.
    """
    from simulator.scene import load_scene

    if not params:
        raise ValueError("--param: give at least one KEY=LO:HI")
    names = [k for p in params for k in p.keys]
    if len(set(names)) != len(names):
        raise ValueError(f"--param: a key is given twice ({', '.join(names)})")
    for p in params:
        for bound in (p.lo, p.hi):
            ov = _overrides([p], [bound])  # one parameter at a time, so the message names the right one
            try:
                load_scene(scene, overrides=ov)
            except ValueError as exc:
                raise ValueError(f"--param {p.name}={p.lo}:{p.hi}: the scene refuses {bound}: {exc}") from None


# ---------------------------------------------------------------- the optimiser (no simulation)

def search(evaluate, params, *, n_grid: int = 7, maxiter: int = 8, xatol: float | None = None) -> list[dict]:
    """Minimise a (noisy) distance over the box of ``params``; return every evaluation.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(points) -> list of (mean, se)`` for a list of points (each a sequence of one
        value per parameter); it gets a whole batch at once so the batch can run in parallel.
    params : list of Param
    n_grid : int
        Coarse grid points (one parameter only), >= 3.
    maxiter : int
        Iterations of the refinement (bounded scalar search) or of Nelder-Mead.
    xatol : float, optional
        Absolute tolerance of the refinement; default 1 % of the first range.

    Returns
    -------
    list of dict
        ``x`` (list), ``mean``, ``se``, ``stage`` ("grid", "refine" or "nelder-mead"), in
        evaluation order; points are never evaluated twice.
    """
    from scipy.optimize import minimize, minimize_scalar

    if n_grid < 3:
        raise ValueError(f"n_grid = {n_grid}: need at least 3 grid points")
    lo = np.array([p.lo for p in params], float)
    hi = np.array([p.hi for p in params], float)
    if xatol is None:
        xatol = 0.01 * float(hi[0] - lo[0])
    seen: dict[tuple, dict] = {}
    history: list[dict] = []

    def run_batch(points, stage):
        todo = [tuple(float(v) for v in pt) for pt in points]
        new = [pt for pt in dict.fromkeys(todo) if pt not in seen]
        if new:
            for pt, (mean, se) in zip(new, evaluate([list(pt) for pt in new])):
                rec = {"x": list(pt), "mean": float(mean), "se": float(se), "stage": stage}
                seen[pt] = rec
                history.append(rec)
        return [seen[pt]["mean"] for pt in todo]

    def scalar(v, stage):
        pt = np.clip(np.atleast_1d(np.asarray(v, float)), lo, hi)
        m = run_batch([pt], stage)[0]
        return m if np.isfinite(m) else 1e300

    if len(params) == 1:
        grid = np.linspace(lo[0], hi[0], int(n_grid))
        means = np.array(run_batch([[g] for g in grid], "grid"))
        means = np.where(np.isfinite(means), means, np.inf)
        i = int(np.argmin(means))
        a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        minimize_scalar(lambda v: scalar(v, "refine"), bounds=(a, b), method="bounded",
                        options={"maxiter": int(maxiter), "xatol": float(xatol)})
    else:
        x0 = 0.5 * (lo + hi)
        simplex = [x0] + [x0 + 0.25 * (hi - lo) * np.eye(len(params))[j] for j in range(len(params))]
        run_batch(simplex, "nelder-mead")  # the initial simplex in one parallel batch
        minimize(lambda v: scalar(v, "nelder-mead"), x0, method="Nelder-Mead", bounds=list(zip(lo, hi)),
                 options={"maxfev": int(maxiter) * (len(params) + 1), "initial_simplex": np.array(simplex),
                          "xatol": float(xatol), "fatol": 0.0})
    return history


def noise_interval(history: list[dict], j: int = 0) -> tuple[float, float, float]:
    """Best value of parameter ``j`` and the range where the distance is within noise of the minimum.

    Returns
    -------
    (best, lo, hi) : floats
        ``best`` is the evaluated point of least mean distance; ``[lo, hi]`` spans the points
        whose mean is within ``2 * sqrt(se_i**2 + se_best**2)`` of it, widened to the next
        evaluated value of parameter ``j`` on each side (if any).
    """
    ok = [h for h in history if np.isfinite(h["mean"])]
    if not ok:
        raise ValueError("no evaluation gave a finite distance")
    best = min(ok, key=lambda h: h["mean"])
    near = [h["x"][j] for h in ok
            if h["mean"] - best["mean"] <= 2.0 * math.hypot(h["se"], best["se"])]
    a, b = min(near), max(near)
    xs = np.unique([h["x"][j] for h in ok])
    below, above = xs[xs < a], xs[xs > b]
    lo = float(below.max()) if below.size else float(a)
    hi = float(above.min()) if above.size else float(b)
    return float(best["x"][j]), lo, hi


def quadratic_sigma(history: list[dict], n_points: int = 5) -> dict | None:
    """Quadratic fit to the ``n_points`` evaluations nearest the best one (one parameter).

    Returns
    -------
    dict or None
        ``x_min`` (vertex), ``curvature`` (second derivative of the distance), ``sigma``
        (half-width where the quadratic rises by the se of the best point); None when the fit
        is not convex or there are fewer than 3 points.
    """
    ok = [h for h in history if np.isfinite(h["mean"])]
    if len(ok) < 3:
        return None
    best = min(ok, key=lambda h: h["mean"])
    ok.sort(key=lambda h: abs(h["x"][0] - best["x"][0]))
    pts = ok[:max(3, n_points)]
    x = np.array([h["x"][0] for h in pts])
    y = np.array([h["mean"] for h in pts])
    if np.unique(x).size < 3:
        return None
    c2, c1, _ = np.polyfit(x, y, 2)
    if not c2 > 0:
        return None
    noise = max(best["se"], 1e-300)
    return {"x_min": float(-c1 / (2 * c2)), "curvature": float(2 * c2), "sigma": float(math.sqrt(noise / c2))}


# ---------------------------------------------------------------- one run's distance (on a worker)

def _speeds(tracks, camera, depth_m: float, t_min_s: float, t_max_s: float = math.inf,
            roi_radius_m: float | None = None) -> np.ndarray:
    """In-plane speeds (m/s) along tracks in a time window, optionally only within ``roi_radius_m``
    of the drum axis (position of the middle detection, unprojected at ``depth_m``)."""
    from compare.motion import to_drum_plane
    from compare.steady import track_speeds

    plane = to_drum_plane(tracks, camera, depth_m)
    v = track_speeds(plane, pos_cols=("y_m", "z_m"))
    keep = ((v["t_s"] >= t_min_s) & (v["t_s"] <= t_max_s)).to_numpy(copy=True)
    if roi_radius_m is not None:
        yz = v[["frame", "particle"]].merge(plane[["frame", "particle", "y_m", "z_m"]].drop_duplicates(
            ["frame", "particle"]), on=["frame", "particle"], how="left")[["y_m", "z_m"]].to_numpy(float)
        keep &= np.hypot(yz[:, 0], yz[:, 1]) <= roi_radius_m
    return v["speed_mps"].to_numpy(float)[keep]


def _wall_stats(tracks, camera, depth_m: float, contact_radius_m: float, t_min_s: float,
                t_max_s: float = math.inf, min_tangential_mps: float = WALL_MIN_TANGENTIAL_MPS,
                max_jump_mps: float = WALL_MAX_JUMP_MPS, min_gap_r: float | None = None) -> dict:
    """Drum-wall impacts of tracks in a time window and the velocity shares they keep
    (:func:`compare.wall_impacts.kept_shares`; positions unprojected at ``depth_m``). With
    ``min_gap_r``, only impacts whose ``gap_r`` column (nearest other ball image, in image radii)
    is at least that at both frames of the kink."""
    from compare.motion import to_drum_plane
    from compare.wall_impacts import drum_wall_impacts, kept_shares

    plane = to_drum_plane(tracks, camera, depth_m)
    imp = drum_wall_impacts(plane, contact_radius_m, t_min_s=t_min_s, t_max_s=t_max_s)
    if min_gap_r is not None:
        gap = tracks[["particle", "frame", "gap_r"]]
        g0 = imp[["particle", "frame"]].merge(gap, on=["particle", "frame"], how="left")["gap_r"].to_numpy()
        g1 = (imp[["particle", "frame"]].assign(frame=imp["frame"] + 1)
              .merge(gap, on=["particle", "frame"], how="left")["gap_r"].to_numpy())
        imp = imp[(g0 >= min_gap_r) & (g1 >= min_gap_r)]
    return kept_shares(imp, min_tangential_mps, max_jump_mps, WALL_RATIO_LIMITS, WALL_NORMAL_RATIO_LIMITS)


def _mill_geometry(scene: dict):
    """The drum and (if the scene has one) the rotor of a resolved scene (RUN/scene.json)."""
    from compare.geometry import MillGeometry

    drum = scene["drum"]
    if scene.get("rotor"):
        from simulator.rotor_geometry import rotor_from_dict

        return MillGeometry.from_rotor(rotor_from_dict(scene["rotor"]), float(drum["radius_m"]),
                                       float(drum["length_m"]))
    return MillGeometry(drum_radius_m=float(drum["radius_m"]), drum_length_m=float(drum["length_m"]))


def _execute_with_timeout(base: str, overrides: dict, runs_dir: str, key: str, timeout_s: float) -> dict:
    """:func:`simulator.sweep.execute_run` in a child process that is killed after ``timeout_s``.

    A numba kernel cannot be interrupted from Python, and a run that stops advancing its clock
    would hold its worker for ever; a child process can be killed.
    """
    import subprocess

    code = ("import json, sys; from simulator.sweep import execute_run; "
            "print(json.dumps(execute_run(*json.loads(sys.argv[1]))))")
    try:
        res = subprocess.run([sys.executable, "-c", code, json.dumps([base, overrides, runs_dir, key])],
                             capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"key": key, "status": "failed", "error": f"the run did not finish within {timeout_s:g} s"}
    lines = res.stdout.strip().splitlines()
    if res.returncode != 0 or not lines:
        return {"key": key, "status": "failed", "error": f"run process exited {res.returncode}: {res.stderr[-300:]}"}
    return json.loads(lines[-1])


def run_distance(base: str, overrides: dict, runs_dir: str, key: str, tracked_speeds: np.ndarray,
                 camera: dict, t_min_s: float, t_max_s: float = math.inf, p=None,
                 roi_radius_m: float | None = None, min_visible: float = 0.0,
                 run_timeout_s: float | None = None, wall: bool = False,
                 wall_min_gap_r: float | None = WALL_MIN_GAP_R) -> dict:
    """Run (or reuse) one simulation and return what the camera sees of it, against the video.

    Executed on a Dask worker. The simulated balls are observed through the camera model
    (:func:`compare.observe.observe_trajectories`, rotor blades included), those less than
    ``min_visible`` unhidden dropped (:func:`compare.calibrate_view.keep_well_visible`), and their
    in-plane speeds taken like the tracked ones, in the same time window ``[t_min_s, t_max_s]``
    and region (``roi_radius_m``). With ``wall``, the drum-wall impacts of the seen balls in
    that time window are found too (:mod:`compare.wall_impacts`, every radius), those of balls
    with another ball image nearer than ``wall_min_gap_r`` image radii left out.

    Returns
    -------
    dict
        ``distance`` (W1 of the speeds to ``tracked_speeds``, m/s), ``n_simulated`` and, when
        probabilities ``p`` are given, ``quantiles`` (list, m/s, see
        :mod:`compare.calibrate_surface`); with ``wall`` also ``wall`` (the list
        ``[tangential share kept]``, see :func:`compare.wall_impacts.kept_shares`), its
        standard error ``wall_se``, ``wall_normal`` (normal share) and ``n_impacts``.
        Never raises: a failed run comes back with ``status``
        "failed" and a NaN distance; with ``run_timeout_s`` the simulation runs in a child process
        and counts as failed when it does not finish in that time.
    """
    from compare.metrics import wasserstein_1d
    from simulator.sweep import execute_run

    rec = execute_run(base, overrides, runs_dir, key) if run_timeout_s is None else \
        _execute_with_timeout(base, overrides, runs_dir, key, float(run_timeout_s))
    if rec["status"] == "failed":
        return {"key": key, "status": "failed", "error": rec.get("error"), "distance": math.nan}
    run = Path(runs_dir) / key
    try:
        # what the camera sees of a run does not depend on the video: kept beside the run, so a
        # calibration that reuses runs (another video, check runs) reuses their observation too
        obs_key = _observation_key(camera, t_min_s, t_max_s, roi_radius_m, min_visible, wall, wall_min_gap_r)
        cache = run / f"observed_{obs_key}.npz"
        if cache.is_file():
            with np.load(cache) as z:
                sim, w = z["speeds"], json.loads(str(z["wall"]))
        else:
            sim, w = _observe_run(run, camera, t_min_s, t_max_s, roi_radius_m, min_visible, wall, wall_min_gap_r)
            part = cache.with_name(f".{cache.stem}.{uuid.uuid4().hex[:8]}.npz")
            np.savez(part, speeds=sim, wall=json.dumps(w))
            os.replace(part, cache)
        if sim.size < 2:
            raise ValueError(f"only {sim.size} simulated speeds seen between t = {t_min_s} and {t_max_s} s")
        out = {"key": key, "status": rec["status"], "distance": wasserstein_1d(sim, tracked_speeds),
               "n_simulated": int(sim.size)}
        if p is not None:
            from compare.calibrate_surface import speed_quantiles

            out["quantiles"] = speed_quantiles(sim, p).tolist()
        if wall:
            if not w["n_impacts"] >= 2:
                raise ValueError(f"only {w['n_impacts']} drum-wall impacts seen between t = {t_min_s} and {t_max_s} s")
            out.update(wall=[w["tangential"]], wall_se=w["tangential_se"], wall_normal=w["normal"],
                       n_impacts=w["n_impacts"])
        return out
    except Exception as exc:  # recorded, the search goes on
        return {"key": key, "status": "failed", "error": f"{type(exc).__name__}: {exc}", "distance": math.nan}


def _observation_key(camera: dict, t_min_s, t_max_s, roi_radius_m, min_visible, wall, wall_min_gap_r) -> str:
    """Hash of everything that sets what :func:`_observe_run` returns for a run: the settings,
    the cut constants and the source of the observation code."""
    import hashlib

    h = hashlib.sha256(json.dumps([camera, float(t_min_s), float(t_max_s), roi_radius_m, float(min_visible),
                                   bool(wall), wall_min_gap_r, WALL_MIN_TANGENTIAL_MPS, WALL_MAX_JUMP_MPS,
                                   WALL_RATIO_LIMITS, WALL_NORMAL_RATIO_LIMITS], sort_keys=True,
                                  default=str).encode())
    here = Path(__file__).resolve().parent
    for name in ("calibrate.py", "observe.py", "calibrate_view.py", "wall_impacts.py", "impacts.py", "motion.py",
                 "steady.py", "camera.py", "geometry.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]


def _observe_run(run: Path, camera: dict, t_min_s, t_max_s, roi_radius_m, min_visible, wall, wall_min_gap_r):
    """What the camera sees of one finished run: in-plane speeds (m/s) and, with ``wall``, the
    drum-wall statistics of :func:`_wall_stats` (else None)."""
    import pandas as pd

    scene = json.loads((run / "scene.json").read_text())
    return _observe_table(pd.read_parquet(run / "trajectories.parquet"), scene, camera, t_min_s, t_max_s,
                          roi_radius_m, min_visible, wall, wall_min_gap_r)


def _observe_table(traj, scene: dict, camera: dict, t_min_s, t_max_s, roi_radius_m, min_visible, wall,
                   wall_min_gap_r):
    """:func:`_observe_run` on a trajectory table (``scene``: the run's resolved scene)."""
    from compare.calibrate_view import keep_well_visible
    from compare.camera import ChamberCamera
    from compare.observe import observe_trajectories

    geom = _mill_geometry(scene)
    radius = float(scene["balls"]["radius_m"])
    cam = ChamberCamera.from_dict(camera)
    seen = observe_trajectories(traj, cam, geom, radius, depth_m=geom.drum_length_m)
    if wall and wall_min_gap_r is not None:
        from compare.calibrate_view import neighbour_gaps

        seen["gap_r"] = neighbour_gaps(seen)  # among all seen balls, before the visibility cut
    seen = keep_well_visible(seen, float(min_visible))
    sim = _speeds(seen, cam, radius, t_min_s, t_max_s, roi_radius_m)
    w = _wall_stats(seen, cam, radius, geom.drum_radius_m - radius, t_min_s, t_max_s,
                    min_gap_r=wall_min_gap_r) if wall else None
    return np.asarray(sim, float), w


# ---------------------------------------------------------------- the driver

def _set_dotted(tree: dict, dotted: str, value) -> None:
    node = tree
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value


def _camera_dict(camera, video, scene_doc: dict) -> dict:
    from compare.camera import ChamberCamera, fit_camera_from_image

    if camera is not None:
        d = camera
        if not isinstance(camera, dict):
            path = Path(camera)
            if not path.is_file():
                raise FileNotFoundError(f"--camera {path}: file not found")
            d = json.loads(path.read_text())
        if isinstance(d.get("camera"), dict):
            d = d["camera"]
        return ChamberCamera.from_dict(d).to_dict()
    if video is None:
        raise ValueError("--video: give the tracked video (to fit the camera on) or a camera JSON")
    from compare.frames import read_frame

    drum = scene_doc.get("drum") or {}
    if "radius_m" not in drum:
        raise ValueError("SCENE: has no [drum] radius_m; the camera fit needs the drum radius")
    wall_x = 0.5 * float(drum.get("length_m", 0.0))
    fit = fit_camera_from_image(read_frame(video, 0), float(drum["radius_m"]), wall_x_m=wall_x)
    return fit.camera.to_dict()


def _frame_interval_check(scene_doc: dict, trk) -> float:
    """The tracks' frame interval, s, after checking the scene records frames at that interval."""
    f = trk["frame"].to_numpy(float)
    t = trk["t_s"].to_numpy(float)
    sel = f > 0
    if not sel.any():
        raise ValueError("TRACKS: need detections after frame 0 to know the frame interval")
    dt = float(np.median(t[sel] / f[sel]))
    out = scene_doc.get("output") or {}
    if "frame_interval_s" in out:
        fi = float(out["frame_interval_s"])
        if not abs(fi - dt) <= 0.01 * dt:
            raise ValueError(f"SCENE [output] frame_interval_s = {fi:g} s, but TRACKS were taken every {dt:g} s: "
                             f"set frame_interval_s = {dt:g} so simulated speeds are differenced like tracked ones")
    elif "frame_times_s" not in out:
        raise ValueError(f"SCENE has no [output] frame_interval_s: add frame_interval_s = {dt:g} (the tracks' "
                         f"frame interval) so runs record the balls the camera would see")
    return dt


def calibrate(
    scene,
    tracks,
    out_dir,
    *,
    params,
    video=None,
    camera=None,
    replicates: int = 4,
    first_seed: int = 1,
    t_min_s: float = 0.0,
    t_max_s: float | None = None,
    method: str = "auto",
    n_grid: int = 9,
    maxiter: int = 8,
    degree: int = 3,
    check_runs: int = 8,
    tracker_check=None,
    tracker_clips: int = 4,
    tracker_clip_s: float = 1.0,
    p_range: tuple[float, float] = (0.02, 0.5),
    roi_radius_m: float | None = None,
    min_visible: float = 0.0,
    run_timeout_s: float | None = None,
    observable: str = "speeds",
    wall_min_gap_r: float | None = WALL_MIN_GAP_R,
    scheduler: str | None = None,
    n_workers: int | None = None,
    force: bool = False,
    progress: bool | None = None,
    plot: bool = True,
) -> dict:
    """Find the parameter values whose runs are closest to a tracked chamber video.

    Parameters
    ----------
    scene : str or Path
        Base scene TOML (a mill: drum, optionally a rotor); its ``[output] frame_interval_s``
        must equal the video's frame interval.
    tracks : str, Path or DataFrame
        Tracks of the video (``frame, t_s, particle, x_px, y_px``), pixels.
    out_dir : str or Path
        Output folder; must not exist unless ``force``.
    params : list of Param or str
        Parameters and bounds (``"contact.ball_ball.e_t=0.3:1.0"``).
    video, camera :
        The camera model: a JSON (dict/path, a renderer ``truth.json`` works) or fitted from
        frame 0 of ``video``.
    replicates : int
        Seeds per parameter point (``first_seed ...``).
    t_min_s, t_max_s : float
        Time window of the compared speeds, s (both sides): skip the start-up transient with
        ``t_min_s``; ``t_max_s`` defaults to the last tracked time, so that runs longer than the
        video are cut to the same window.
    method : {"auto", "surface", "search"}
        "surface" (one parameter; "auto" picks it then): runs on a grid of ``n_grid`` values,
        a polynomial response surface of the trimmed speed quantiles, leave-one-out interval
        (:mod:`compare.calibrate_surface`). "search" ("auto" with several parameters): the
        mean W1 over seeds minimised by :func:`search`, interval by :func:`noise_interval`.
    n_grid, maxiter :
        As in :func:`search` (``n_grid`` is also the surface's grid).
    degree : int
        Polynomial degree of the surface.
    check_runs : int
        Method "surface": runs at the surface's first estimate, with seeds the grid does not use
        (``first_seed + replicates ...``), each estimated like the experiment; their mean error
        corrects the estimate and their spread sets the interval (see :func:`_surface_result`).
        0: the leave-one-out interval alone.
    tracker_check : callable, optional
        With ``observable="wall"`` and check runs: the clip pipeline of
        :mod:`compare.tracker_check`, ``tracker_check(run_dir, out_dir, f0, f1) -> tracks``
        (render frames ``f0 .. f1`` of a run like the experiment's video and track them with the
        same tracker; picklable, e.g. a :func:`functools.partial` of
        :func:`compare.calibrate_synthetic.render_and_track_clip`). The first ``tracker_clips``
        check runs are rendered over ``t_min_s .. t_min_s + tracker_clip_s`` and tracked; the
        tracker's bias on the wall share (tracked minus camera model, same run) is taken off the
        observed share and its noise enters sigma (see :func:`_surface_result`).
    tracker_clips : int
        Clips of the tracker check (>= 2).
    tracker_clip_s : float
        Length of every clip after ``t_min_s``, s (> 0).
    p_range : (float, float)
        Probabilities between which the surface compares quantiles (25 values).
    roi_radius_m : float, optional
        Compare only speeds of balls within this distance of the drum axis, m (both sides):
        the region where the tracker finds balls reliably (a packed bed at the drum wall is
        where it misses most).
    min_visible : float
        Simulated balls count as seen only when at least this share of their image disk is
        not hidden by nearer balls (0 .. 1; 0: when the centre is visible).
    run_timeout_s : float, optional
        Wall time after which a simulation is abandoned and counts as failed, s (each run then
        goes to a child process of its worker); default: no limit.
    observable : {"speeds", "wall"}
        What runs and video are compared by. "speeds": the in-plane speeds (their trimmed
        quantiles for the surface, their W1 for the search), within ``roi_radius_m``. "wall":
        the share of tangential velocity kept at drum-wall impacts, pooled over all impacts in
        the time window (:func:`compare.wall_impacts.kept_shares`, every radius); it is set
        by e_t directly and is nearly free of the tracker's position noise (the surface scales
        it by its seed noise, the search takes its absolute difference).
    wall_min_gap_r : float or None
        With ``observable="wall"``: simulated impacts count only when no other ball image is
        nearer than this many image radii at both frames of the kink (crowded balls at the wall
        are the ones a tracker misses, :data:`WALL_MIN_GAP_R`); None counts every impact.
    scheduler : str, optional
        Address of a running Dask scheduler; default a local cluster of ``n_workers`` processes.
    force : bool
        Replace an existing ``out_dir``.
    progress : bool, optional
        Progress bar over runs on stderr (default: when stderr is a terminal).
    plot : bool
        Write ``distance.png``.

    Returns
    -------
    dict
        The content of ``calibration.json`` plus ``out_dir``.
    """
    import pandas as pd
    from tqdm import tqdm

    from compare import calibrate_surface as cs
    from compare.camera import ChamberCamera
    from compare.pipeline import TRACK_COLUMNS, _read_table
    from simulator.sweep import code_version, run_key

    scene = Path(scene)
    out_dir = Path(out_dir)
    if not scene.is_file():
        raise FileNotFoundError(f"SCENE {scene}: file not found")
    params = [parse_param(p) if isinstance(p, str) else p for p in params]
    if int(replicates) != replicates or replicates < 1:
        raise ValueError(f"--replicates {replicates}: must be an integer >= 1")
    if observable not in OBSERVABLES:
        raise ValueError(f"--observable {observable!r}: allowed {', '.join(repr(o) for o in OBSERVABLES)}")
    if wall_min_gap_r is not None and not (math.isfinite(wall_min_gap_r) and wall_min_gap_r >= 0):
        raise ValueError(f"--wall-min-gap-r {wall_min_gap_r}: must be a distance >= 0 in image radii (or none)")
    if method not in ("auto", "surface", "search"):
        raise ValueError(f"--method {method!r}: allowed 'auto', 'surface' or 'search'")
    if int(check_runs) != check_runs or check_runs < 0 or check_runs == 1:
        raise ValueError(f"--check-runs {check_runs}: must be 0 (none) or an integer >= 2")
    if method == "auto":
        method = "surface" if len(params) == 1 else "search"
    if tracker_check is not None:
        if not callable(tracker_check):
            raise ValueError(f"tracker_check = {tracker_check!r}: must be a callable (run_dir, out_dir, f0, f1) -> tracks")
        if observable != "wall" or method != "surface" or not check_runs:
            raise ValueError("tracker_check: needs observable 'wall', method 'surface' and check runs (>= 2), got "
                             f"observable {observable!r}, method {method!r}, check_runs {check_runs}")
        if int(tracker_clips) != tracker_clips or not 2 <= tracker_clips <= check_runs:
            raise ValueError(f"tracker_clips = {tracker_clips}: must be an integer from 2 to check_runs ({check_runs})")
        if not (math.isfinite(tracker_clip_s) and tracker_clip_s > 0):
            raise ValueError(f"tracker_clip_s = {tracker_clip_s}: must be a clip length > 0 s")
    if method == "surface":
        if len(params) != 1:
            raise ValueError(f"--method surface: calibrates one --param, got {len(params)}; use --method search")
        if int(n_grid) <= int(degree):
            raise ValueError(f"--grid {n_grid}: the degree-{degree} surface needs more than {degree} grid points")
    if roi_radius_m is not None and not (math.isfinite(roi_radius_m) and roi_radius_m > 0):
        raise ValueError(f"--roi-radius-m {roi_radius_m}: must be a positive radius in m")
    if not 0.0 <= min_visible <= 1.0:
        raise ValueError(f"--min-visible {min_visible}: must be a share between 0 and 1")
    lo_p, hi_p = (float(v) for v in p_range)
    if not 0.0 <= lo_p < hi_p <= 1.0:
        raise ValueError(f"p_range = {tuple(p_range)}: need 0 <= lo < hi <= 1")
    if out_dir.exists() and not force:
        raise FileExistsError(f"--out {out_dir}: exists; choose a new folder or pass --force")
    check_params(scene, params)
    trk = _read_table(tracks, "TRACKS", TRACK_COLUMNS)
    scene_doc = tomllib.loads(scene.read_text())
    _frame_interval_check(scene_doc, trk)
    cam_d = _camera_dict(camera, video, scene_doc)
    radius = float((scene_doc.get("balls") or {}).get("radius_m", 0.0025))
    if t_max_s is None:
        t_max_s = float(trk["t_s"].max())
    tracked = _speeds(trk, ChamberCamera.from_dict(cam_d), radius, t_min_s, t_max_s, roi_radius_m)
    if tracked.size < 2:
        raise ValueError(f"TRACKS: only {tracked.size} speeds between t = {t_min_s} and {t_max_s} s; "
                         f"tracks need runs of 3 frames")
    p_grid = np.linspace(lo_p, hi_p, 25)
    q_obs = cs.speed_quantiles(tracked, p_grid)
    use_wall = observable == "wall"
    wall_obs = None
    if use_wall:
        drum_r = float((scene_doc.get("drum") or {}).get("radius_m", math.nan))
        if not drum_r > radius:
            raise ValueError(f"SCENE [drum] radius_m = {drum_r}: --observable wall needs a drum radius larger "
                             f"than the ball radius {radius} m")
        wall_obs = _wall_stats(trk, ChamberCamera.from_dict(cam_d), radius, drum_r - radius, t_min_s, t_max_s)
        if not wall_obs["n_impacts"] >= 2:
            raise ValueError(f"TRACKS: only {wall_obs['n_impacts']} drum-wall impacts (tangential speed >= "
                             f"{WALL_MIN_TANGENTIAL_MPS} m/s) between t = {t_min_s} and {t_max_s} s; "
                             f"use --observable speeds, or a longer video")
    obs_vec = np.array([wall_obs["tangential"]]) if use_wall else q_obs
    if progress is None:
        progress = sys.stderr.isatty()

    seeds = [int(first_seed) + i for i in range(int(replicates))]
    check_runs = int(check_runs) if method == "surface" else 0
    check_seeds = [int(first_seed) + int(replicates) + i for i in range(check_runs)]
    check_recs = None
    clip_recs = None
    version = code_version()
    tmp = out_dir.with_name(f".{out_dir.name}.{uuid.uuid4().hex[:8]}.partial")
    runs_dir = tmp / "runs"
    runs_dir.mkdir(parents=True)
    old_runs = out_dir / "runs"
    if force and old_runs.is_dir():  # reuse the runs of an earlier calibration
        for d in old_runs.iterdir():
            if (d / "summary.json").is_file():
                shutil.copytree(d, runs_dir / d.name)

    from distributed import Client, LocalCluster

    cluster = client = None
    bar = tqdm(desc="calibrate runs", unit="run", disable=not progress, file=sys.stderr)
    per_seed: dict[tuple, list] = {}

    def seed_distance(r):
        if use_wall:
            return abs(float(r["wall"][0]) - float(obs_vec[0])) if "wall" in r else math.nan
        if method == "surface":
            return float(cs.quantile_distance(r["quantiles"], q_obs)) if "quantiles" in r else math.nan
        return r["distance"]

    try:
        if scheduler:
            client = Client(scheduler)
        else:
            import dask

            # a run holds the GIL inside numba for its whole length, so a worker cannot answer
            # heartbeats meanwhile; on a loaded machine that takes minutes, and the default
            # time-to-live would have the scheduler restart it and lose the calibration
            with dask.config.set({"distributed.scheduler.worker-ttl": None}):
                cluster = LocalCluster(n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1,
                                       processes=True, dashboard_address=None)
            client = Client(cluster)
        # passed with every task, not scattered: scattered data dies with a restarted worker
        tracked_f = tracked

        def evaluate(points, point_seeds=None):
            point_seeds = seeds if point_seeds is None else point_seeds
            futs = []
            for pt in points:
                for s in point_seeds:
                    ov = _overrides(params, pt)
                    ov["scene.seed"] = s
                    doc = json.loads(json.dumps(scene_doc))
                    for k, v in ov.items():
                        _set_dotted(doc, k, v)
                    key = run_key(doc, s, scene.parent, version)
                    futs.append(client.submit(run_distance, str(scene), ov, str(runs_dir), key, tracked_f,
                                              cam_d, float(t_min_s), float(t_max_s), p_grid,
                                              roi_radius_m, float(min_visible), run_timeout_s, use_wall,
                                              wall_min_gap_r, key=f"ballmill-calib-{key}", pure=False))
            recs = []
            for f in futs:
                recs.append(f.result())
                bar.update(1)
            out = []
            for i, pt in enumerate(points):
                r = recs[i * len(point_seeds):(i + 1) * len(point_seeds)]
                per_seed[tuple(float(v) for v in pt)] = r
                d = np.array([seed_distance(x) for x in r], float)
                if np.all(np.isfinite(d)):
                    se = float(d.std(ddof=1) / math.sqrt(d.size)) if d.size > 1 else 0.0
                    out.append((float(d.mean()), se))
                else:
                    out.append((math.nan, math.nan))
            return out

        if method == "surface":
            grid = np.linspace(params[0].lo, params[0].hi, int(n_grid))
            history = [{"x": [float(g)], "mean": m, "se": se, "stage": "grid"}
                       for g, (m, se) in zip(grid, evaluate([[float(g)] for g in grid]))]
            if check_runs and any(np.isfinite(h["mean"]) for h in history):
                for h in history:
                    h["seeds"] = [{"seed": sd, **r} for sd, r in zip(seeds, per_seed[tuple(h["x"])])]
                first = _surface_result(history, params[0], obs_vec, int(degree),
                                        "wall" if use_wall else "quantiles")
                x_check = [float(first["best"])]
                evaluate([x_check], check_seeds)
                check_recs = per_seed.pop(tuple(x_check))
                if tracker_check is not None:
                    from compare.tracker_check import clip_record

                    done = [r for r in check_recs if r.get("status") != "failed"][:int(tracker_clips)]
                    futs = [client.submit(clip_record, tracker_check, str(runs_dir / r["key"]),
                                          str(tmp / "tracker_check" / r["key"]), cam_d, float(t_min_s),
                                          float(tracker_clip_s), 0.05, float(min_visible), wall_min_gap_r,
                                          key=f"ballmill-clip-{r['key']}", pure=False) for r in done]
                    clip_recs = [f.result() for f in futs]
        else:
            history = search(evaluate, params, n_grid=n_grid, maxiter=maxiter)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()

    try:
        if not any(np.isfinite(h["mean"]) for h in history):
            errs = {r.get("error") for rs in per_seed.values() for r in rs if r.get("error")}
            raise ValueError(f"every run failed; first error: {sorted(errs)[0] if errs else 'unknown'}")
        for h in history:
            h["seeds"] = [{"seed": s, **r, "distance_used": seed_distance(r)}
                          for s, r in zip(seeds, per_seed[tuple(h["x"])])]
        results = {}
        if method == "surface":
            check = None if check_recs is None else {"x": x_check[0], "seeds": check_seeds, "runs": check_recs}
            tracker = None
            if clip_recs is not None:
                from compare.tracker_check import summarise

                try:
                    tracker = summarise(clip_recs, wall_obs["n_impacts"])
                except ValueError as exc:
                    errs = sorted({c.get("error") for c in clip_recs if c.get("error")})
                    raise ValueError(f"{exc}; clip errors: {errs}") from None
                tracker["clips"] = clip_recs
            results[params[0].name] = _surface_result(history, params[0], obs_vec, int(degree),
                                                      "wall" if use_wall else "quantiles",
                                                      obs_se=wall_obs["tangential_se"] if use_wall else None,
                                                      check=check, tracker=tracker)
        else:
            for j, p in enumerate(params):
                best, lo, hi = noise_interval(history, j)
                results[p.name] = {"best": best, "interval": [lo, hi], "bounds": [p.lo, p.hi]}
            if len(params) == 1:
                results[params[0].name]["quadratic"] = quadratic_sigma(history)
        surface = method == "surface"
        if use_wall:
            metric = ("share of tangential velocity kept at drum-wall impacts, sum(vt_out sign vt_in) / sum |vt_in| "
                      f"(each ratio winsorised to {WALL_RATIO_LIMITS}) over impacts with |vt_in| >= "
                      f"{WALL_MIN_TANGENTIAL_MPS:g} m/s, a velocity jump <= {WALL_MAX_JUMP_MPS:g} m/s and a "
                      f"normal rebound ratio -vn_out/vn_in in {list(WALL_NORMAL_RATIO_LIMITS)}, "
                      "observed simulated balls vs "
                      "tracked balls: " + ("squared difference in units of its seed noise (surface residuals)"
                                           if surface else "absolute difference, mean over seeds"))
        elif surface:
            metric = (f"trimmed quantile distance (m/s): mean |q_tracked(p) - q_sim(p)| over p = {lo_p:g} .. "
                      f"{hi_p:g} of in-plane speeds, observed simulated balls vs tracked balls")
        else:
            metric = "W1 of in-plane speeds (m/s), observed simulated balls vs tracked balls, mean over seeds"
        doc = {
            "scene": str(scene), "tracks": str(tracks) if not isinstance(tracks, pd.DataFrame) else "<DataFrame>",
            "method": method, "observable": observable,
            "metric": metric,
            "optimiser": (f"degree-{int(degree)} response surface of the quantiles over a {int(n_grid)}-point grid, "
                          f"minimised by scipy minimize_scalar (bounded)") if surface
            else "grid + scipy minimize_scalar (bounded)" if len(params) == 1
            else "scipy minimize (Nelder-Mead, bounded)",
            "interval_rule": ("best +- 2 sigma, sigma = RMS leave-one-out error of the runs at the two grid values "
                              "on each side of the estimate (each run playing the experiment)"
                              + (", widened by the video's extra sampling noise (fewer impacts than a run)"
                                 if use_wall else "")
                              + (f"; with {check_runs} check runs at the first estimate (seeds {check_seeds[0]}.."
                                 f"{check_seeds[-1]}): best corrected by their mean error, sigma^2 = "
                                 "max(sd, sigma_loo)^2 + sd^2/n (+ the sampling term)" if check_runs else "")
                              + (f"; tracker check on {tracker_clips} clips of {tracker_clip_s:g} s rendered from check "
                                 "runs and tracked: the observed share corrected by the tracker's bias (tracked minus "
                                 "camera model), the sampling term at least its measured noise on this video plus the "
                                 "bias's uncertainty" if tracker_check is not None else "")) if surface
            else "evaluated points within 2*sqrt(se_i^2+se_best^2) of the minimum, widened to the next "
                 "evaluated point on each side",
            "seeds": seeds, "t_min_s": float(t_min_s), "t_max_s": float(t_max_s), "camera": cam_d,
            "roi_radius_m": roi_radius_m, "min_visible": float(min_visible),
            "wall_min_gap_r": wall_min_gap_r if use_wall else None,
            "n_tracked_speeds": int(tracked.size), "p": p_grid.tolist(), "tracked_quantiles_mps": q_obs.tolist(),
            "tracked_wall": wall_obs,
            "parameters": results, "evaluations": history,
        }
        (tmp / "calibration.json").write_text(json.dumps(doc, indent=1, allow_nan=True))
        if plot:
            plot_distance(history, params, results, tmp / "distance.png", observable)
        if out_dir.exists():
            shutil.rmtree(out_dir)
        tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    doc["out_dir"] = str(out_dir)
    return doc


def _surface_result(history: list[dict], param: Param, q_obs: np.ndarray, degree: int,
                    stat: str = "quantiles", obs_se: float | None = None, check: dict | None = None,
                    tracker: dict | None = None) -> dict:
    """Fit the response surface to every finished run, estimate, and the leave-one-out interval.

    ``stat`` is the key of every run's statistic vector: "quantiles" (speed quantiles, compared
    by the trimmed quantile distance) or "wall" (compared in units of the seed noise).

    With ``obs_se`` (the standard error of the observed one-component statistic from its own
    sample, e.g. of a video with fewer impacts than a run sees), the leave-one-out sigma, which
    measures the scatter of a *run*, is widened by the experiment's extra sampling noise:
    ``sigma**2 = sigma_loo**2 + max(0, obs_se**2 - mean(run_se**2)) / slope**2``, ``slope`` the
    surface's derivative at the estimate and ``run_se`` the runs' own standard errors (key
    ``stat + "_se"``).

    With ``check`` (``x``: the surface's first estimate; ``seeds``, ``runs``: the records of runs
    at ``x`` with seeds the grid does not use), every check run plays the experiment against the
    full surface. Their errors ``e_j = estimate_j - x`` measure the estimator where it matters,
    on runs the surface was not fitted to: their mean is the surface's bias there (the grid's own
    seeds, or a lack of fit between grid values, can put the whole surface off by more than the
    leave-one-out errors show), their spread a run's scatter. The estimate becomes
    ``best - mean(e)`` and ``sigma**2 = max(sd(e), sigma_loo)**2 + sd(e)**2 / n + sigma_extra**2``
    (the last term the video's extra sampling noise as above; ``sd(e)**2 / n`` the uncertainty of
    the bias correction).

    With ``tracker`` (:func:`compare.tracker_check.summarise` of clips rendered from check runs
    and tracked like the experiment; needs ``obs_se`` and a one-component statistic), the
    tracker's measured bias on the statistic is taken off the observation before estimating,
    and the video's extra noise becomes
    ``sigma_extra**2 = (max(obs_se**2 - mean(run_se**2), se_experiment**2) + se_bias**2) / slope**2``:
    the tracker's error on this video (measured on the clips, scaled to the video's impacts; at
    least the sampling term above) and the uncertainty of the bias taken off."""
    from compare import calibrate_surface as cs

    xs, qs = [], []
    for h in history:
        for r in h["seeds"]:
            if r.get("status") != "failed" and stat in r:
                xs.append(h["x"][0])
                qs.append(r[stat])
    x, q = np.array(xs, float), np.array(qs, float)
    q_obs_tracked = np.asarray(q_obs, float)
    if tracker is not None:
        if obs_se is None or q.shape[1] != 1:
            raise ValueError("tracker: the tracker correction needs a one-component statistic with obs_se")
        q_obs = q_obs_tracked - float(tracker["bias"])
    if np.unique(x).size <= degree:
        raise ValueError(f"only {np.unique(x).size} grid values have runs that finished; the degree-{degree} "
                         f"surface needs more than {degree}")
    resp = cs.fit_response(x, q, param.lo, param.hi, degree)
    scaled = stat != "quantiles"
    scale = cs.residual_scale(resp, x, q) if scaled else None
    best, dist = cs.estimate(resp, q_obs, scale=scale)
    x_cv = cs.cross_validate(x, q, param.lo, param.hi, degree, scaled=scaled)
    iv = cs.cv_interval(best, x, x_cv, param.lo, param.hi)
    sigma_loo = float(iv["sigma"])
    extra = None
    if obs_se is not None and q.shape[1] == 1:
        run_se = np.array([r[stat + "_se"] for h in history for r in h["seeds"]
                           if r.get("status") != "failed" and stat + "_se" in r], float)
        h = 1e-4 * (param.hi - param.lo)
        slope = float((resp.predict(min(best + h, param.hi))[0] - resp.predict(max(best - h, param.lo))[0])
                      / (min(best + h, param.hi) - max(best - h, param.lo)))
        var_extra = max(0.0, float(obs_se) ** 2 - float(np.mean(run_se ** 2))) if run_se.size else 0.0
        var_sampling = var_extra
        if tracker is not None:
            var_extra = max(var_extra, float(tracker["se_experiment"]) ** 2) + float(tracker["se_bias"]) ** 2
        extra = {"observed_se": float(obs_se), "run_se_rms": float(np.sqrt(np.mean(run_se ** 2))) if run_se.size
                 else None, "slope": slope, "sigma_loo": iv["sigma"],
                 "sigma_sampling": float(math.sqrt(var_sampling) / abs(slope)) if slope else math.inf,
                 "sigma_sampling_extra": float(math.sqrt(var_extra) / abs(slope)) if slope else math.inf}
        sigma = math.hypot(iv["sigma"], extra["sigma_sampling_extra"])
        iv = dict(iv, sigma=sigma, interval=[float(max(param.lo, best - 2 * sigma)),
                                             float(min(param.hi, best + 2 * sigma))])
    check_doc = None
    if check is not None:
        runs = [r for r in check["runs"] if r.get("status") != "failed" and stat in r]
        est = np.array([cs.estimate(resp, r[stat], scale=scale)[0] for r in runs], float)
        check_doc = {"x": float(check["x"]), "seeds": [int(v) for v in check["seeds"]],
                     "n_runs": int(est.size), "estimates": est.tolist(),
                     "statistics": [r[stat] for r in runs], "best_surface": best}
        if est.size >= 2:
            e = est - float(check["x"])
            bias, sd = float(e.mean()), float(e.std(ddof=1))
            s_extra = extra["sigma_sampling_extra"] if extra is not None else 0.0
            s_run = max(sd, sigma_loo)
            sigma = math.sqrt(s_run ** 2 + sd ** 2 / e.size + s_extra ** 2)
            best = float(min(max(best - bias, param.lo), param.hi))
            check_doc.update(bias=bias, sd=sd, sigma_run=s_run)
            iv = dict(iv, sigma=sigma, interval=[float(max(param.lo, best - 2 * sigma)),
                                                 float(min(param.hi, best + 2 * sigma))])
    curve_x = np.linspace(param.lo, param.hi, 161)
    grid_best, _, _ = noise_interval(history, 0)
    span = param.hi - param.lo
    return {"best": best, "interval": iv["interval"], "bounds": [param.lo, param.hi],
            "observed": list(map(float, q_obs)),
            "sigma": iv["sigma"], "bias": iv["bias"], "n_runs_interval": iv["n_runs"], "x_used": iv["x_used"],
            "distance_at_best" + ("" if scaled else "_mps"): dist, "grid_best": grid_best,
            "statistic": stat, "noise_scale": None if scale is None else scale.tolist(),
            "experiment_noise": extra, "check": check_doc,
            "tracker": None if tracker is None else dict(tracker, observed_tracked=q_obs_tracked.tolist(),
                                                         observed_corrected=list(map(float, q_obs))),
            "expected_at_best": resp.predict(best).tolist(),
            "at_bound": bool(min(best - param.lo, param.hi - best) < 1e-3 * span),
            "degree": degree, "n_runs": int(x.size),
            "leave_one_out": {"x": x.tolist(), "estimate": x_cv.tolist()},
            "curve": {"x": curve_x.tolist(),
                      ("distance" if scaled else "distance_mps"):
                          (cs.scaled_distance(resp.predict(curve_x), q_obs, scale) if scaled
                           else cs.quantile_distance(resp.predict(curve_x), q_obs)).tolist(),
                      "expected": resp.predict(curve_x).tolist()}}


def plot_distance(history, params, results, path, observable: str = "speeds") -> None:
    """Mean distance (with its se) against each parameter; best value and interval marked
    (and, for the response surface, its distance curve)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(params), 1, figsize=(6, 3.2 * len(params)), squeeze=False)
    for j, (ax, p) in enumerate(zip(axes[:, 0], params)):
        ok = sorted((h for h in history if np.isfinite(h["mean"])), key=lambda h: h["x"][j])
        x = [h["x"][j] for h in ok]
        r = results[p.name]
        curve = r.get("curve")
        ax.errorbar(x, [h["mean"] for h in ok], yerr=[h["se"] for h in ok],
                    fmt="o" if curve or len(params) > 1 else "o-",
                    ms=4, capsize=2, label="runs: mean over seeds +- se")
        if curve and observable == "wall":
            # the runs' mean |difference| and the surface's |difference| share units
            ax.plot(curve["x"], np.abs(np.asarray(curve["expected"])[:, 0] - results[p.name]["observed"][0]), "-",
                    color="C2", label="response surface")
        elif curve:
            ax.plot(curve["x"], curve["distance_mps"], "-", color="C2", label="response surface")
        ax.axvspan(*r["interval"], color="C1", alpha=0.2, label="interval")
        ax.axvline(r["best"], color="C1", label=f"best {r['best']:.3g}")
        ax.set_xlabel(p.name)
        ax.set_ylabel("|kept tangential share - tracked|" if observable == "wall"
                      else "trimmed quantile distance, m/s" if curve else "W1 of speeds, m/s")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
