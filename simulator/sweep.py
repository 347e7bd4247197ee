"""Parameter studies: many independent runs of one base scene, on Dask.

Contract
--------
A sweep file (TOML) names a base scene and the overrides to vary::

    [sweep]
    base = "box.toml"          # relative to the sweep file
    seeds = [1, 2]             # replicates; optional (default: the base scene's seed)
    duration_s = 0.2           # optional: overrides scene.duration_s for every run

    [sweep.grid]               # every combination of these values ...
    "contact.ball_ball.e_n" = [0.8, 0.9]

    [[sweep.runs]]             # ... and/or an explicit list of override sets
    "balls.count" = 500

A run is a pure function of (resolved scene, seed, code version). Its key is
the SHA-256 of those three (the contents of curve files included), and its run
folder is ``DIR/runs/<key>/``, written under a temporary name and renamed only
when complete. A repeated or interrupted sweep therefore computes only the
runs whose folder is missing. A failed run leaves ``DIR/runs/<key>.failed.json``
with its error and does not stop the others; it is retried next time.

Every combination is validated (scene keys, values) before any run starts.
Runs go to ``dask.distributed``: a local cluster of one single-threaded worker
process per core by default, or the scheduler at ``scheduler`` when given; the
code path is the same. The results table ``DIR/results.parquet`` has one row
per run: the overrides, the seed, the key, the status, the error (if any) and
the run's headline quantities (:func:`headline`).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import shutil
import tomllib
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

#: Source folders whose code defines what a run computes (part of the run key).
_CODE_PACKAGES = ("simulator", "restitution")


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: the overrides (over the base scene) and the seed."""

    overrides: dict
    seed: int
    key: str = ""
    #: every override of this run, seed and duration included (dotted keys)
    scene: dict = field(default_factory=dict, compare=False, repr=False)


@dataclass
class Sweep:
    """A parsed and validated sweep: the base scene path and its runs."""

    base: Path
    runs: list[RunSpec]
    swept_keys: list[str]


def _err(key: str, value, allowed: str) -> ValueError:
    return ValueError(f"{key} = {value!r} in the sweep file: {allowed}")


def code_version() -> str:
    """Hash of the simulator's and restitution's source files.

    Returns
    -------
    str
        Hex digest; changes whenever code that can change a run's result changes.
    """
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent.parent
    for pkg in _CODE_PACKAGES:
        for path in sorted((root / pkg).glob("*.py")):
            if path.name in ("sweep.py", "sweep_cli.py", "cli.py"):
                continue
            h.update(path.name.encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _canonical(obj, base_dir: Path):
    """Scene data in a canonical, hashable form; curve files by their contents."""
    if isinstance(obj, dict):
        out = {}
        for k in sorted(obj):
            v = obj[k]
            if k == "curve" and isinstance(v, str):
                path = Path(v) if os.path.isabs(v) else base_dir / v
                digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else v
                out[k] = {"curve_sha256": digest}
            else:
                out[k] = _canonical(v, base_dir)
        return out
    if isinstance(obj, (list, tuple)):
        return [_canonical(v, base_dir) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj


def run_key(scene: dict, seed: int, base_dir: Path, version: str) -> str:
    """SHA-256 key of (resolved scene, seed, code version), 24 hex digits."""
    payload = json.dumps(
        {"scene": _canonical(scene, base_dir), "seed": int(seed), "code": version},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:24]


def _set_dotted(tree: dict, dotted: str, value) -> None:
    parts = dotted.split(".")
    node = tree
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise _err(dotted, value, f"'{p}' is not a table in the base scene")
    node[parts[-1]] = value


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read and validate a sweep file; every run's scene is checked before any run.

    Parameters
    ----------
    path : path-like
        The sweep TOML file.

    Returns
    -------
    Sweep

    Raises
    ------
    ValueError
        An unknown key, an empty grid or list, a bad seed, or an override that the
        scene validation refuses (the key is named).
    FileNotFoundError
        The sweep file or its base scene does not exist.
    """
    from simulator.scene import load_scene

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"sweep file {str(path)!r} does not exist")
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    unknown = set(doc) - {"sweep"}
    if unknown:
        raise _err(sorted(unknown)[0], "...", "a sweep file has only the [sweep] table")
    sw = doc.get("sweep")
    if not isinstance(sw, dict):
        raise ValueError(f"{path}: no [sweep] table; it needs at least sweep.base")
    allowed = {"base", "seeds", "grid", "runs", "duration_s"}
    for k in sw:
        if k not in allowed:
            raise _err(f"sweep.{k}", sw[k], f"unknown key; allowed: {', '.join(sorted(allowed))}")
    if "base" not in sw or not isinstance(sw["base"], str):
        raise _err("sweep.base", sw.get("base"), "must be the path of the base scene file")
    base = Path(sw["base"])
    if not base.is_absolute():
        base = path.parent / base
    if not base.is_file():
        raise FileNotFoundError(f"sweep.base = {sw['base']!r}: no such scene file ({base})")
    base_doc = tomllib.loads(base.read_text())

    grid = sw.get("grid", {})
    if not isinstance(grid, dict):
        raise _err("sweep.grid", grid, "must be a table of KEY = [values]")
    for k, vals in grid.items():
        if not isinstance(vals, list) or len(vals) == 0:
            raise _err(f"sweep.grid.{k}", vals, "must be a non-empty list of values")
    runs_list = sw.get("runs", [])
    if not isinstance(runs_list, list) or not all(isinstance(r, dict) for r in runs_list):
        raise _err("sweep.runs", runs_list, "must be an array of tables ([[sweep.runs]])")
    if "grid" in sw and not grid:
        raise _err("sweep.grid", grid, "is empty; give at least one KEY = [values]")
    if "runs" in sw and not runs_list:
        raise _err("sweep.runs", runs_list, "is empty; give at least one [[sweep.runs]] table")

    default_seed = base_doc.get("scene", {}).get("seed", 0)
    seeds = sw.get("seeds", [default_seed])
    if not isinstance(seeds, list) or not seeds or not all(
        isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds
    ):
        raise _err("sweep.seeds", seeds, "must be a non-empty list of integers >= 0")
    if "duration_s" in sw and not (
        isinstance(sw["duration_s"], (int, float)) and sw["duration_s"] > 0
    ):
        raise _err("sweep.duration_s", sw["duration_s"], "must be a number of seconds > 0")

    keys = list(grid)
    combos = [dict(zip(keys, vals)) for vals in itertools.product(*grid.values())] if keys else []
    combos += [dict(r) for r in runs_list]
    if not combos:
        combos = [{}]
    swept = keys + [k for r in runs_list for k in r if k not in keys]
    swept = list(dict.fromkeys(swept))

    version = code_version()
    specs = []
    for combo in combos:
        for seed in seeds:
            ov = dict(combo)
            ov["scene.seed"] = seed
            if "duration_s" in sw:
                ov["scene.duration_s"] = float(sw["duration_s"])
            doc_i = json.loads(json.dumps(base_doc))
            for k, v in ov.items():
                _set_dotted(doc_i, k, v)
            try:
                load_scene(str(base), overrides=ov)
            except ValueError as exc:
                where = ", ".join(f"{k} = {v!r}" for k, v in combo.items()) or "the base scene"
                raise ValueError(f"sweep run with {where}: {exc}") from None
            key = run_key(doc_i, seed, base.parent, version)
            specs.append(RunSpec(overrides=combo, seed=int(seed), key=key, scene=ov))
    return Sweep(base=base, runs=specs, swept_keys=swept)


def headline(run_dir: str | os.PathLike) -> dict:
    """The headline quantities of one finished run folder.

    Returns
    -------
    dict
        ``sim_time_s``, ``wall_time_s``, ``events_processed``, collisions per
        second of simulated time by type (``rate_<type>_per_s``), the
        steady-state median speed and its time when the run reached one
        (``median_speed_steady_mps``: mean of the filtered median after
        ``steady_time_s``; NaN without a steady state) and the filtered median at
        the end (``median_speed_end_mps``), dissipated energy and
        mean dissipated power (``dissipated_J``, ``power_dissipated_W``), wall
        work and mean input power (``wall_work_J``, ``power_in_W``), and
        impact-velocity quantiles per collision type (``v_impact_<type>_q50_mps``
        and ``_q90_mps``) when the run recorded impact histograms.
    """
    run_dir = Path(run_dir)
    s = json.loads((run_dir / "summary.json").read_text())
    out = {
        "sim_time_s": s.get("sim_time_s"),
        "wall_time_s": s.get("wall_time_s"),
        "events_processed": s.get("events_processed"),
    }
    t = s.get("sim_time_s") or 0.0
    for kind, n in (s.get("collisions") or {}).items():
        out[f"collisions_{kind}"] = n
        out[f"rate_{kind}_per_s"] = n / t if t > 0 else np.nan
    energy = s.get("energy") or {}
    for k in ("dissipated_J", "wall_work_J"):
        if k in energy:
            out[k] = energy[k]
    if t > 0:
        if "dissipated_J" in energy:
            out["power_dissipated_W"] = energy["dissipated_J"] / t
        if "wall_work_J" in energy:
            out["power_in_W"] = energy["wall_work_J"] / t
    ts_path = run_dir / "timeseries.csv"
    steady_t = s.get("steady_state_time_s")
    out["steady_time_s"] = steady_t
    if ts_path.is_file():
        ts = pd.read_csv(ts_path)
        col = "median_speed_filtered_mps" if "median_speed_filtered_mps" in ts else "median_speed_mps"
        if col in ts and len(ts):
            after = ts[ts["t_s"] >= steady_t] if steady_t is not None else ts.iloc[0:0]
            out["median_speed_steady_mps"] = float(after[col].mean()) if len(after) else np.nan
            out["median_speed_end_mps"] = float(ts[col].iloc[-1])
    hist_path = run_dir / "histograms.parquet"
    if hist_path.is_file():
        out.update(_impact_quantiles(pd.read_parquet(hist_path)))
    return out


def _impact_quantiles(h: pd.DataFrame) -> dict:
    """Quantiles of the impact-velocity histograms, summed over all intervals, per contact type.

    The histograms hold the normal relative speed ``|g_n|`` of every collision
    (``quantity == "impact_gn"``); a quantile is read at the geometric middle of
    the bin where the cumulative count crosses it.
    """
    need = {"quantity", "contact", "bin_lo", "bin_hi", "count"}
    if not need <= set(h.columns):
        return {}
    out = {}
    imp = h[h["quantity"] == "impact_gn"]
    for kind, g in imp.groupby("contact"):
        tot = g.groupby(["bin_lo", "bin_hi"], as_index=False)["count"].sum().sort_values("bin_lo")
        c = tot["count"].to_numpy(float)
        if c.sum() <= 0:
            continue
        cdf = np.cumsum(c) / c.sum()
        lo, hi = tot["bin_lo"].to_numpy(float), tot["bin_hi"].to_numpy(float)
        for q in (0.5, 0.9):
            i = min(int(np.searchsorted(cdf, q)), len(c) - 1)
            mid = np.sqrt(lo[i] * hi[i]) if lo[i] > 0 else hi[i]
            out[f"v_impact_{kind}_q{int(q * 100)}_mps"] = float(mid)
    return out


def execute_run(base: str, overrides: dict, runs_dir: str, key: str) -> dict:
    """Run one sweep member into ``runs_dir/key`` (atomically) and return its record.

    This is what a Dask worker executes. It never raises: an error is returned
    in the record (and written beside the run folders) so the other runs go on.
    """
    import traceback

    from simulator import simulate

    final = Path(runs_dir) / key
    if (final / "summary.json").is_file():
        return {"key": key, "status": "cached", **headline(final)}
    tmp = Path(runs_dir) / f".{key}.{uuid.uuid4().hex[:8]}.tmp"
    failed = Path(runs_dir) / f"{key}.failed.json"
    try:
        simulate(base, tmp, overrides=overrides, progress=False)
        os.replace(tmp, final)
        failed.unlink(missing_ok=True)
        return {"key": key, "status": "ok", **headline(final)}
    except Exception as exc:  # recorded, never fatal to the sweep
        shutil.rmtree(tmp, ignore_errors=True)
        msg = f"{type(exc).__name__}: {exc}"
        failed.write_text(json.dumps({"error": msg, "traceback": traceback.format_exc()}))
        return {"key": key, "status": "failed", "error": msg}


def sweep(
    sweep_file: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    scheduler: str | None = None,
    n_workers: int | None = None,
    progress: bool | None = None,
    plot: bool = True,
) -> pd.DataFrame:
    """Run every member of a sweep on Dask and write ``out_dir/results.parquet``.

    Parameters
    ----------
    sweep_file : path-like
        The sweep TOML file (see the module docstring).
    out_dir : path-like
        Results folder; run folders go to ``out_dir/runs/<key>/``. Reusing a
        folder computes only the runs that are missing there.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``). Default: a
        local cluster started for this sweep.
    n_workers : int, optional
        Worker processes of the local cluster (default: the number of cores).
    progress : bool, optional
        Show a progress bar over runs (default: when stderr is a terminal).
    plot : bool
        Also write ``out_dir/sweep.png`` with the headline quantities against
        the swept keys.

    Returns
    -------
    pandas.DataFrame
        The results table, one row per run.
    """
    import sys

    from distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    sw = load_sweep(sweep_file)  # validates everything before any run starts
    out_dir = Path(out_dir)
    runs_dir = out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    if progress is None:
        progress = sys.stderr.isatty()

    records: dict[str, dict] = {}
    todo = []
    for spec in sw.runs:
        final = runs_dir / spec.key
        if (final / "summary.json").is_file():
            records[spec.key] = {"key": spec.key, "status": "cached", **headline(final)}
        elif spec.key not in {s.key for s in todo}:
            todo.append(spec)

    if todo:
        cluster = None
        if scheduler:
            client = Client(scheduler)
        else:
            cluster = LocalCluster(
                n_workers=n_workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
            client = Client(cluster)
        try:
            futures = [
                client.submit(
                    execute_run, str(sw.base), s.scene, str(runs_dir), s.key,
                    key=f"ballmill-run-{s.key}", pure=False,
                )
                for s in todo
            ]
            bar = tqdm(total=len(futures), desc="sweep runs", unit="run", disable=not progress)
            for fut in as_completed(futures):
                rec = fut.result()
                records[rec["key"]] = rec
                bar.update(1)
            bar.close()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    rows = []
    for spec in sw.runs:
        row = {k: spec.overrides.get(k) for k in sw.swept_keys}
        row["seed"] = spec.seed
        rec = dict(records[spec.key])
        row.update(rec)
        row.setdefault("error", None)
        rows.append(row)
    table = pd.DataFrame(rows)
    tmp = out_dir / ".results.parquet.tmp"
    table.to_parquet(tmp, index=False)
    os.replace(tmp, out_dir / "results.parquet")
    if plot and sw.swept_keys:
        plot_sweep(table, sw.swept_keys, out_dir / "sweep.png")
    return table


def plot_sweep(table: pd.DataFrame, swept_keys: list[str], path: str | os.PathLike) -> None:
    """Headline quantities against the first swept key, one panel each, replicates as points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_key = swept_keys[0]
    ok = table[table["status"].isin(["ok", "cached"])]
    quantities = [
        c
        for c in ("median_speed_steady_mps", "power_dissipated_W", "power_in_W",
                  "rate_ball_ball_per_s", "wall_time_s")
        if c in ok.columns and ok[c].notna().any()
    ]
    if not quantities or ok.empty:
        return
    fig, axes = plt.subplots(len(quantities), 1, figsize=(6, 2.4 * len(quantities)), squeeze=False)
    numeric = pd.to_numeric(ok[x_key], errors="coerce")
    xs = numeric if numeric.notna().all() else ok[x_key].astype(str)
    for ax, q in zip(axes[:, 0], quantities):
        ax.plot(xs, ok[q], "o", alpha=0.7)
        ax.set_ylabel(q)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel(x_key)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
