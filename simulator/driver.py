"""The run driver: scene -> system -> chunks of events -> observers -> run folder.

Contract: :func:`simulate` is the public entry point (also behind ``ballmill
simulate``). It validates the scene, warms up the kernels (compile time
reported apart), runs the engine in chunks that end at every histogram tick
and frame time, evaluates the observers there from snapshots, and writes the
run folder atomically (a temporary folder renamed at the end, so a failed run
never leaves a folder that looks complete).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

from simulator.kinds import (
    CONTACT_NAMES,
    L_MAX_OVERLAP,
    L_NEG_D,
    L_REST,
    L_VIRIAL,
    L_WALL_WORK,
    N_CONTACT,
    N_CROSS,
    N_EVENTS,
    N_NEG_D,
    N_RESTS,
    N_STALE,
    N_TC,
    N_WAKES,
    Contact,
    WallKind,
)


@dataclass
class RunResult:
    """What a run produced.

    Attributes
    ----------
    summary : dict
        The content of ``summary.json``.
    out_dir : str
        The run folder.
    paths : dict
        Name -> path of every file written.
    system : simulator.system.System
        The final state (for notebooks and tests).
    """

    summary: dict
    out_dir: str
    paths: dict = field(default_factory=dict)
    system: object = None


_WARM = {"done": False, "seconds": 0.0}


def warm_up():
    """Compile (or load from cache) every kernel on a tiny system; returns the seconds it took."""
    if _WARM["done"]:
        return 0.0
    from simulator.system import ContactLaw, System

    t0 = time.perf_counter()
    laws = [ContactLaw.constant(0.9) for _ in range(N_CONTACT)]
    pos = np.array([[0.01, 0.01, 0.01], [0.02, 0.012, 0.011]])
    vel = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    walls = [(WallKind.PLANE, Contact.BALL_PLATE, (0.0, 0.0, 1.0, 0.0)),
             (WallKind.DRUM, Contact.BALL_DRUM, (0.05,))]
    s = System(pos, vel, 0.0025, 5e-4, [-0.05, -0.05, 0.0], [0.05, 0.05, 0.05], [False] * 3, walls, laws,
               g=9.81, tc_s=1e-5, v_rest_mps=1e-2, v_wake_mps=1e-2, hist_edges_log10=(-4, 2, 10),
               log_capacity=4)
    s.run_to(0.05)
    s.snapshot()
    _WARM["done"] = True
    _WARM["seconds"] = time.perf_counter() - t0
    return _WARM["seconds"]


def build_system(scene, cell_width_factor=None):
    """A ready-to-run :class:`simulator.system.System` for a validated scene.

    ``cell_width_factor``: smallest cell width in ball diameters (``System``); None = the default
    ``simulator.cells.DEFAULT_WIDTH_FACTOR``.
    """
    from simulator import cells, initial
    from simulator.scene import contact_laws
    from simulator.system import System

    cfg = scene.config
    b = cfg["balls"]
    r = b["radius_m"]
    rng = np.random.default_rng(scene.seed)
    n = b["count"]
    t = scene.type
    g = scene.g_mps2
    walls = []
    rotor = None
    if t == "box":
        size = np.array(cfg["box"]["size_m"])
        per = cfg["box"]["periodic"]
        pos = np.array(b["positions_m"]) if "positions_m" in b else initial.box_positions(size, per, n, r, rng)
        lo, hi = np.zeros(3), size
        for ax in range(3):
            if not per[ax]:
                nrm = [0.0, 0.0, 0.0]
                nrm[ax] = 1.0
                walls.append((WallKind.PLANE, Contact.BALL_WALL, tuple(nrm) + (0.0,)))
                nrm[ax] = -1.0
                walls.append((WallKind.PLANE, Contact.BALL_WALL, tuple(nrm) + (-size[ax],)))
    elif t == "drop":
        pos = np.array(b["positions_m"], dtype=np.float64)
        zp = cfg["plate"]["z_m"]
        walls.append((WallKind.PLANE, Contact.BALL_PLATE, (0.0, 0.0, 1.0, zp)))
        per = [False, False, False]
        lo = pos.min(axis=0) - 2 * r
        hi = pos.max(axis=0) + 2 * r
        lo[2] = zp
    else:
        rd = cfg["drum"]["radius_m"]
        half = 0.5 * cfg["drum"]["length_m"]
        rotor = None
        if "rotor" in cfg:
            from simulator.rotor_geometry import rotor_from_dict

            rotor = rotor_from_dict(cfg["rotor"])
        if "positions_m" in b:
            pos = np.array(b["positions_m"], dtype=np.float64)
            _check_mill_positions(pos, r, rd, half, rotor)
        elif rotor is not None:
            pos = _clear_of_rotor(initial, rotor, rd, 2 * half, n, r, rng)
        else:
            pos = initial.drum_positions(rd, 2 * half, n, r, rng)
        walls.append((WallKind.DRUM, Contact.BALL_DRUM, (rd,)))
        walls.append((WallKind.PLANE, Contact.BALL_WALL, (1.0, 0.0, 0.0, -half)))
        walls.append((WallKind.PLANE, Contact.BALL_WALL, (-1.0, 0.0, 0.0, -half)))
        per = [False, False, False]
        lo = np.array([-half, -rd, -rd])
        hi = np.array([half, rd, rd])
    if cell_width_factor is None:
        cell_width_factor = cells.DEFAULT_WIDTH_FACTOR
    if t != "drop" and "positions_m" not in b:
        # label generated balls in cell order: neighbours get nearby indices, so the
        # arrays a prediction reads stay in cache (ids of generated balls are arbitrary)
        cell = np.floor((pos - lo) / (cell_width_factor * 2.0 * r)).astype(np.int64)
        pos = pos[np.lexsort((cell[:, 2], cell[:, 1], cell[:, 0]))]
    if "velocities_mps" in b:
        vel = np.array(b["velocities_mps"], dtype=np.float64)
    else:
        vel = initial.random_directions(n, b["speed_mps"], rng)
    if t == "drop":
        # the cell grid must hold the whole flight: up to the highest apex, as wide as the drift
        vz = vel[:, 2]
        apex = pos[:, 2] + np.where(vz > 0, vz * vz / (2 * max(g, 1e-12)), 0.0)
        hi[2] = max(hi[2], apex.max() + 2 * r)
    o = cfg["output"]
    c = cfg["collapse"]
    il = o["impact_log10_mps"]
    n_frames = len(o["frame_times_s"])
    return System(
        pos, vel, r, scene.mass_kg, lo, hi, per, walls, contact_laws(scene), g=g,
        tc_s=c["tc_s"], v_rest_mps=c["v_rest_mps"], v_wake_mps=c["v_wake_mps"],
        cos_support=0.0 if c["support_angle_deg"] == 90.0 else math.cos(math.radians(c["support_angle_deg"])),
        hist_edges_log10=(il[0], il[1], il[2]), log_capacity=100_000 if o["events"] else 0,
        rotor=rotor if t == "mill" else None, cell_width_factor=cell_width_factor,
    ), n_frames


def _rotor_clearance(rotor, pos):
    """Smallest signed distance (m) of each point of ``pos`` (M, 3) from the rotor at t = 0."""
    from simulator.rotor_geometry import blade_signed_distance

    d = np.hypot(pos[:, 1], pos[:, 2]) - rotor.hub_radius_m
    for k in range(rotor.n_blades):
        dk = np.array([blade_signed_distance(p[0], p[1], p[2], rotor.theta0_rad[k], rotor.half_thickness_m[k],
                                             rotor.root_radius_m[k], rotor.tip_radius_m[k], rotor.x_lo_m[k],
                                             rotor.x_hi_m[k])[0] for p in pos])
        d = np.minimum(d, dk)
    return d


def _check_mill_positions(pos, r, drum_radius, half_length, rotor):
    """Refuse given mill positions (m) that overlap the drum, an end wall, the rotor at t = 0 or each other.

    Touching (a gap of zero within 1e-9 of a radius) is allowed: a ball may start in contact.
    """
    from scipy.spatial import cKDTree

    tol = 1e-9 * r
    bad = np.flatnonzero((np.hypot(pos[:, 1], pos[:, 2]) > drum_radius - r + tol) | (np.abs(pos[:, 0]) > half_length - r + tol))
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"positions_m[{k}] = {pos[k].tolist()} in [balls]: the ball must lie inside the drum "
                         f"(radius {drum_radius:g} m, length {2 * half_length:g} m) by at least its radius {r:g} m")
    if rotor is not None and len(pos):
        gap = _rotor_clearance(rotor, pos)
        k = int(np.argmin(gap))
        if gap[k] < r - tol:
            raise ValueError(f"positions_m[{k}] = {pos[k].tolist()} in [balls]: the ball overlaps the rotor at t = 0 "
                             f"(centre {gap[k]:.6g} m from its surface, needs at least the radius {r:g} m)")
    if len(pos) > 1:
        d, j = cKDTree(pos).query(pos, k=2)
        k = int(np.argmin(d[:, 1]))
        if d[k, 1] < 2 * r - tol:
            raise ValueError(f"positions_m[{k}] and positions_m[{int(j[k, 1])}] in [balls]: the balls overlap "
                             f"(centres {d[k, 1]:.6g} m apart, need at least {2 * r:g} m)")


def _clear_of_rotor(initial, rotor, drum_radius, length, n, r, rng):
    """``n`` drum positions that keep a gap from the rotor at t = 0 (draws more sites, drops the blocked)."""
    want = n
    for _ in range(6):
        try:
            pos = initial.drum_positions(drum_radius, length, want, r, rng)
        except ValueError:
            break
        ok = _rotor_clearance(rotor, pos) > r * (1.0 + 1e-6)
        if ok.sum() >= n:
            keep = rng.choice(np.flatnonzero(ok), size=n, replace=False)
            return pos[np.sort(keep)]
        want = int(want * 1.25 * n / max(ok.sum(), 1)) + 1
    raise ValueError(f"[balls] count = {n}: that many balls do not fit around the rotor without overlap "
                     "(use fewer balls, a bigger drum or a smaller rotor)")


def _stops(duration, interval, frames):
    ticks = list(np.arange(1, int(math.floor(duration / interval + 1e-9)) + 1) * interval)
    if not ticks or ticks[-1] < duration - 1e-12:
        ticks.append(duration)
    stops = sorted(set([float(x) for x in ticks] + [float(f) for f in frames if f <= duration]))
    return stops, set(float(x) for x in ticks), set(float(f) for f in frames if f <= duration)


def _progress(total, enabled):
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="sim s", file=sys.stderr, bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s [{elapsed}<{remaining}{postfix}]")


def simulate(scene, out_dir, *, duration_s=None, overrides=None, progress=None, force=False):
    """Run a scene and write its run folder.

    Parameters
    ----------
    scene : str, os.PathLike, dict or simulator.scene.Scene
        A TOML scene file, its content as a dict, or a loaded scene.
    out_dir : str or os.PathLike
        Run folder to write (design.md "Run folder").
    duration_s : float, optional
        Simulated time, s; overrides ``[scene] duration_s``.
    overrides : list of str or dict, optional
        Scene overrides, ``["balls.count=5000"]`` or ``{"balls.count": 5000}``.
    progress : bool, optional
        Progress bar on stderr (default: only on a terminal).
    force : bool
        Replace ``out_dir`` if it exists and is not empty.

    Returns
    -------
    RunResult

    Raises
    ------
    ValueError, FileNotFoundError
        Bad scene (message names key, value and what is allowed).
    FileExistsError
        ``out_dir`` exists, is not empty and ``force`` is False.
    RuntimeError
        The engine failed (NaN, event in the past, stall).
    """
    from simulator.scene import Scene, load_scene

    if isinstance(scene, Scene):
        if overrides:
            raise ValueError("overrides: pass a scene file or dict, not a loaded Scene, with overrides")
        sc = scene
    else:
        sc = load_scene(scene, overrides)
    if duration_s is not None:
        from simulator.scene import _number

        sc.config["scene"]["duration_s"] = _number("", "--duration", duration_s, 0.0, lo_open=True, unit="s")
    out_dir = os.fspath(out_dir)
    if os.path.exists(out_dir) and (not os.path.isdir(out_dir) or os.listdir(out_dir)) and not force:
        raise FileExistsError(f"--out {out_dir!r}: exists and is not empty (use --force to replace it)")
    compile_s = warm_up()
    wall0 = time.perf_counter()
    system, _ = build_system(sc)
    result = _run(sc, system, progress)
    wall = time.perf_counter() - wall0
    result["summary"]["wall_time_s"] = wall
    result["summary"]["compile_time_s"] = compile_s
    ev = result["summary"]["events_processed"]
    result["summary"]["events_per_wall_s"] = ev / wall if wall > 0 else None
    paths = _write(out_dir, sc, system, result, force)
    return RunResult(summary=result["summary"], out_dir=out_dir, paths=paths, system=system)


def _run(sc, system, progress):
    cfg = sc.config
    o = cfg["output"]
    dur = sc.duration_s
    interval = o["histogram_interval_s"]
    frames = list(o["frame_times_s"])
    if o["frame_interval_s"]:
        frames += list(np.arange(0.0, dur + 1e-12, o["frame_interval_s"]))
    stops, ticks, frame_set = _stops(dur, interval, frames)
    e0 = system.energies(0.0)
    mass = system.mass
    _, vel0 = system.snapshot(0.0)
    speed0 = float(np.sqrt((vel0 * vel0).sum(1)).max()) if system.n else 0.0
    vmax = o["speed_max_mps"] or max(3.0 * max(speed0, cfg["balls"]["speed_mps"]) +
                                     math.sqrt(2 * sc.g_mps2 * _height(cfg)), 1e-3)
    edges = np.linspace(0.0, vmax, o["speed_bins"] + 1)
    il = o["impact_log10_mps"]
    iedges = np.logspace(il[0], il[1], il[2] + 1)
    rows = []
    hist_rows = []
    traj = []
    t_prev = 0.0
    rec = system.rec
    bar = _progress(dur, progress)
    ke_sum = 0.0
    prev_tick = (0.0, 0.0)  # (t_s, rotor work J) at the previous tick: motor power over each interval
    ke_n = 0
    if 0.0 in frame_set:
        traj.append((0.0,) + system.snapshot(0.0))
    try:
        for stop in stops:
            system.run_to(stop)
            if bar is not None:
                bar.update(stop - t_prev)
                bar.set_postfix_str(f"{rec.cnt[N_EVENTS] / max(bar.format_dict['elapsed'], 1e-9):.3g} events/s")
            t_prev = stop
            pos, vel = system.snapshot(stop)
            if stop in frame_set and stop > 0.0:
                traj.append((stop, pos, vel))
            if stop in ticks:
                sp = np.sqrt((vel * vel).sum(1))
                kin, rot, pot = system.energies(stop)
                vmean = vel.mean(axis=0)
                ke_pec = 0.5 * mass * float(((vel - vmean) ** 2).sum())
                ke_sum += ke_pec
                ke_n += 1
                rows.append({
                    "t_s": stop,
                    "median_speed_mps": float(np.median(sp)),
                    "mean_speed_mps": float(sp.mean()),
                    "kinetic_J": kin,
                    "rotational_J": rot,
                    "potential_J": pot,
                    "dissipated_J": float(rec.led[:N_CONTACT].sum() + rec.led[L_REST]),
                    "collisions": int(rec.cnt[:N_CONTACT].sum()),
                    "events": int(rec.cnt[N_EVENTS]),
                    "resting": int(system.balls.resting.sum()),
                    "wall_work_J": float(rec.led[L_WALL_WORK]),
                })
                if system.rotor is not None:
                    # driven rotor: the work it did over the interval gives the mean motor power, and
                    # the work per angle turned the mean torque (the speed changes on a start-up ramp)
                    rot = system.rotor
                    w_now = float(rec.led[L_WALL_WORK])
                    dt = stop - prev_tick[0]
                    dw = w_now - prev_tick[1]
                    dth = rot.angle(stop) - rot.angle(prev_tick[0])
                    rows[-1]["motor_power_W"] = dw / dt if dt > 0 else 0.0
                    rows[-1]["motor_torque_Nm"] = dw / dth if dth != 0.0 else 0.0
                    rows[-1]["rotor_rpm"] = rot.speed(stop) * 60.0 / (2.0 * math.pi)
                    prev_tick = (stop, w_now)
                from simulator.observers import speed_histogram

                counts = speed_histogram(vel, edges)
                for k in range(len(counts)):
                    hist_rows.append((stop, "speed", "all", edges[k], edges[k + 1], float(counts[k])))
                for c in range(N_CONTACT):
                    h = rec.hist[c]
                    if h.sum() > 0:
                        for k in range(h.size):
                            hist_rows.append((stop, "impact_gn", CONTACT_NAMES[c], iedges[k], iedges[k + 1], float(h[k])))
                rec.hist[:] = 0.0
    finally:
        if bar is not None:
            bar.close()
    from simulator.observers import median_filter3, steady_state_time

    med = np.array([r["median_speed_mps"] for r in rows])
    filt = median_filter3(med)
    for r, f in zip(rows, filt):
        r["median_speed_filtered_mps"] = float(f)
    t_ticks = np.array([r["t_s"] for r in rows])
    power = {}
    if system.rotor is not None and rows:
        # a driven mill is steady only once the motor's input balances the dissipation (physics.md 7)
        diss = np.array([r["dissipated_J"] for r in rows])
        dt = np.diff(np.concatenate([[0.0], t_ticks]))
        power = {"power_in_W": np.array([r["motor_power_W"] for r in rows]),
                 "power_diss_W": np.diff(np.concatenate([[0.0], diss])) / np.where(dt > 0, dt, np.inf)}
    steady = steady_state_time(t_ticks, filt, o["steady_window_s"], **power) if len(rows) >= 3 else None
    e1 = system.energies(dur)
    led = rec.led
    diss_by = {CONTACT_NAMES[c]: float(led[c]) for c in range(N_CONTACT)}
    dissipated = float(led[:N_CONTACT].sum() + led[L_REST])
    work = float(led[L_WALL_WORK])
    start = e0[0] + e0[1] + e0[2]
    end = e1[0] + e1[1] + e1[2]
    residual = end + dissipated - start - work
    summary = {
        "schema": "ballmill.run/1",
        "scene_type": sc.type,
        "seed": sc.seed,
        "n_balls": system.n,
        "collisions": {CONTACT_NAMES[c]: int(rec.cnt[c]) for c in range(N_CONTACT)},
        "events_processed": int(rec.cnt[N_EVENTS]),
        "events": {
            "cell_crossings": int(rec.cnt[N_CROSS]),
            "stale": int(rec.cnt[N_STALE]),
            "rests": int(rec.cnt[N_RESTS]),
            "wakes": int(rec.cnt[N_WAKES]),
            "tc_elastic": int(rec.cnt[N_TC]),
            "negative_dissipation": int(rec.cnt[N_NEG_D]),
        },
        "sim_time_s": dur,
        "wall_time_s": None,
        "compile_time_s": None,
        "energy": {
            "kinetic_start_J": e0[0],
            "kinetic_end_J": e1[0],
            "rotational_start_J": e0[1],
            "rotational_end_J": e1[1],
            "potential_start_J": e0[2],
            "potential_end_J": e1[2],
            "dissipated_J": dissipated,
            "dissipated_by_type_J": diss_by,
            "rest_J": float(led[L_REST]),
            "created_by_negative_D_J": float(led[L_NEG_D]),
            "wall_work_J": work,
            "balance_residual_J": residual,
            "balance_residual_rel": residual / start if start else 0.0,
        },
        "max_overlap_m": max(float(led[L_MAX_OVERLAP]), 0.0),
        "resting_at_end": int(system.balls.resting.sum()),
        "steady_state_time_s": steady,
        "collapse": dict(cfg["collapse"]),
    }
    if sc.type == "box":
        vol = float(np.prod(cfg["box"]["size_m"]))
        ke_mean = ke_sum / max(ke_n, 1)
        kt = 2.0 * ke_mean / (3.0 * system.n)
        p = (system.n * kt + led[L_VIRIAL] / (3.0 * dur)) / vol
        summary["pressure_Pa"] = float(p)
        summary["kT_J"] = kt
        summary["compressibility_Z"] = float(p * vol / (system.n * kt)) if kt > 0 else None
        summary["packing_fraction"] = cfg["box"]["packing_fraction"]
    return {"summary": summary, "rows": rows, "hist": hist_rows, "traj": traj}


def _height(cfg):
    t = cfg["scene"]["type"]
    if t == "box":
        return cfg["box"]["size_m"][2]
    if t == "mill":
        return 2 * cfg["drum"]["radius_m"]
    zs = [p[2] for p in cfg["balls"]["positions_m"]]
    return max(zs) - cfg["plate"]["z_m"]


def _write(out_dir, sc, system, result, force):
    import pandas as pd

    parent = os.path.dirname(os.path.abspath(out_dir)) or "."
    os.makedirs(parent, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix=".tmp-run-", dir=parent)
    try:
        paths = {}
        p = os.path.join(tmp, "timeseries.csv")
        pd.DataFrame(result["rows"]).to_csv(p, index=False)
        paths["timeseries"] = "timeseries.csv"
        p = os.path.join(tmp, "histograms.parquet")
        pd.DataFrame(result["hist"], columns=["t_s", "quantity", "contact", "bin_lo", "bin_hi", "count"]).to_parquet(p, index=False)
        paths["histograms"] = "histograms.parquet"
        if result["traj"]:
            parts = []
            for k, (t, pos, vel) in enumerate(result["traj"]):
                n = pos.shape[0]
                parts.append(pd.DataFrame({
                    "frame": np.full(n, k, dtype=np.int64), "t_s": np.full(n, t), "particle": np.arange(n, dtype=np.int64),
                    "x_m": pos[:, 0], "y_m": pos[:, 1], "z_m": pos[:, 2],
                    "vx_mps": vel[:, 0], "vy_mps": vel[:, 1], "vz_mps": vel[:, 2],
                }))
            pd.concat(parts, ignore_index=True).to_parquet(os.path.join(tmp, "trajectories.parquet"), index=False)
            paths["trajectories"] = "trajectories.parquet"
        if sc.config["output"]["events"]:
            log = system.event_log()
            df = pd.DataFrame(log)
            df.insert(1, "type", [CONTACT_NAMES[c] for c in log["contact"]])
            df.to_parquet(os.path.join(tmp, "events.parquet"), index=False)
            paths["events"] = "events.parquet"
        with open(os.path.join(tmp, "scene.json"), "w", encoding="utf-8") as fh:
            json.dump(sc.config, fh, indent=2, default=_json_default)
        paths["scene"] = "scene.json"
        summary = result["summary"]
        summary["files"] = dict(paths)
        with open(os.path.join(tmp, "summary.json"), "w", encoding="utf-8") as fh:
            json.dump(summary, fh, indent=2, default=_json_default)
        paths["summary"] = "summary.json"
        if os.path.exists(out_dir):
            if not force and os.path.isdir(out_dir) and os.listdir(out_dir):
                raise FileExistsError(f"--out {out_dir!r}: exists and is not empty (use --force to replace it)")
            old = out_dir.rstrip("/") + ".old-" + os.path.basename(tmp)
            os.rename(out_dir, old)
            os.rename(tmp, out_dir)
            shutil.rmtree(old, ignore_errors=True) if os.path.isdir(old) else os.remove(old)
        else:
            os.rename(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {k: os.path.join(out_dir, v) for k, v in paths.items()}


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(f"not JSON serialisable: {type(o)}")
