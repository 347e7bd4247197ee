"""A Markdown report with PNG plots of one comparison, readable without ballmill.

:func:`write_report` turns the dict of :func:`compare.motion.compare_motion` (and optionally a
:class:`compare.replay.DropReplay`) into a folder::

    report.md            what was compared, the distances with intervals and a verdict per line
    speed_cdf.png        empirical CDFs of the in-plane speeds, simulated and tracked
    occupancy.png        both occupancy maps of the drum cross-section, same colour scale
    median_speed.png     median speed over time with each source's steady-state time
    drop_replay.png      (with a replay) tracked and replayed height, and the residuals

The folder is written under a temporary name and renamed at the end.
"""

from __future__ import annotations

import os
import shutil
import uuid
from pathlib import Path

import numpy as np

__all__ = ["write_report"]

SIM_COLOR = "#2aa9ff"
EXP_COLOR = "#ff8c00"


def _fmt(x, unit=""):
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "n/a"
    return f"{x:.4g}{(' ' + unit) if unit else ''}"


def _plot_speed(ax, speed):
    q = speed["quantiles"]
    ax.plot(q["simulated_mps"], q["p"], color=SIM_COLOR, label=f"simulated (n = {speed['n_simulated']})")
    ax.plot(q["tracked_mps"], q["p"], color=EXP_COLOR, label=f"tracked (n = {speed['n_tracked']})")
    ax.set_xlabel("in-plane speed (m/s)")
    ax.set_ylabel("cumulative fraction")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)


def _plot_occupancy(fig, occ):
    e = np.asarray(occ["edges_m"]) * 1e3
    maps = [np.asarray(occ["map_simulated"]), np.asarray(occ["map_tracked"])]
    vmax = max(float(m.max()) for m in maps) or 1.0
    axes = fig.subplots(1, 2)
    for ax, m, title in zip(axes, maps, ("simulated", "tracked")):
        im = ax.pcolormesh(e, e, m.T, vmin=0, vmax=vmax, cmap="magma")  # map is [y][z]: z up
        ax.set_aspect("equal")
        ax.set_title(title)
        ax.set_xlabel("y (mm)")
        ax.set_ylabel("z (mm)")
    fig.colorbar(im, ax=axes, shrink=0.8, label="fraction of ball positions per cell")


def _plot_median(ax, med):
    for name, color in (("simulated", SIM_COLOR), ("tracked", EXP_COLOR)):
        m = med[name]
        ax.plot(m["t_s"], m["median_speed_mps"], color=color, label=name)
        if m["steady_time_s"] is not None:
            ax.axvline(m["steady_time_s"], color=color, ls="--", lw=1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("median in-plane speed (m/s)")
    ax.legend()
    ax.grid(alpha=0.3)


def _plot_replay(fig, replay):
    tab = replay.table
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(tab["t_s"], tab["z_tracked_m"] * 1e3, ".", ms=2, color=EXP_COLOR, label="tracked")
    ax1.plot(tab["t_s"], tab["z_replay_m"] * 1e3, "-", lw=1, color=SIM_COLOR, label="replayed with the curve")
    ax1.set_ylabel("centre height (mm)")
    ax1.legend()
    ax2.plot(tab["t_s"], tab["residual_m"] * 1e6, ".", ms=2, color="k")
    for t in replay.t_contact_s:
        ax2.axvline(t, color="0.7", lw=0.5)
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("tracked - replay (um)")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)


def _distance_rows(block: dict) -> list:
    """Markdown table rows, one per distance present in ``block``."""
    names = {"wasserstein": "Wasserstein W1 (m/s)", "ks": "Kolmogorov-Smirnov", "js": "Jensen-Shannon"}
    rows = []
    for key, label in names.items():
        if key in block:
            r = block[key]
            verdict = "**different**" if r["significant"] else "not distinguishable"
            rows.append(f"| {label} | {_fmt(r['value'])} | {_fmt(r['ci_low'])} - {_fmt(r['ci_high'])} | "
                        f"{_fmt(r['null_high'])} | {_fmt(r['p_value'])} | {verdict} |")
    return rows


def _occupancy_verdict(occ: dict) -> str:
    null = occ.get("null")
    if not null:
        return ""
    js, tv = null["js"], null["tv"]
    verdict = "**different**" if js["significant"] or tv["significant"] else "not distinguishable from chance"
    return (f" Null levels (pooled tracks): {_fmt(js['null_high'])} and {_fmt(tv['null_high'])}; "
            f"the maps are {verdict}.")


def _markdown(result, replay, title, plots) -> str:
    sp = result["speed"]
    lines = [f"# {title}", ""]
    lines += [
        "Simulated balls (as the camera would see them) against tracked balls, both mapped to the drum's",
        "cross-section by the same camera model and differentiated along their tracks in the same way.",
        "",
        f"- camera: {result['camera']['model']}, {result['camera']['px_per_m']:.1f} px/m at the transparent wall,",
        f"  drum axis at ({result['camera']['centre_px'][0]:.2f}, {result['camera']['centre_px'][1]:.2f}) px",
        f"- speeds: {sp['n_simulated']} simulated, {sp['n_tracked']} tracked; median "
        f"{_fmt(sp['median_simulated_mps'], 'm/s')} vs {_fmt(sp['median_tracked_mps'], 'm/s')}",
        "",
        "## Are the speed distributions different?",
        "",
        "Each distance comes with a bootstrap interval (both samples resampled) and a *null level*: the",
        "distance two samples of these sizes from one population reach in 97.5 % of resamplings. A distance",
        "above its null level is a real difference, not resampling noise.",
        "",
        "| distance | value | 95 % interval | null level | p | verdict |",
        "|---|---|---|---|---|---|",
    ]
    lines += _distance_rows(sp)
    lines += ["", f"![speed CDFs]({plots['speed']})", ""]
    imp = result.get("impacts")
    if imp is not None:
        lines += ["## Impacts seen in the tracks", "",
                  f"Velocity changes above {_fmt(imp['min_jump_mps'], 'm/s')} at kinks of the tracks (the camera's view of "
                  f"impact velocities): {imp['n_simulated']} simulated, {imp['n_tracked']} tracked.", ""]
        if "wasserstein" in imp:
            lines += [f"Median {_fmt(imp['median_simulated_mps'], 'm/s')} vs {_fmt(imp['median_tracked_mps'], 'm/s')}.", "",
                      "| distance | value | 95 % interval | null level | p | verdict |", "|---|---|---|---|---|---|"]
            lines += _distance_rows(imp)
        else:
            lines.append(imp.get("note", ""))
        lines.append("")
    occ = result["occupancy"]
    lines += ["## Where are the balls?", "",
              f"Occupancy maps on a {occ['bins']} x {occ['bins']} grid over the drum: Jensen-Shannon distance "
              f"{_fmt(occ['js'])}, total variation {_fmt(occ['tv'])} (the fraction of positions that would have "
              "to move to make the maps equal)." + _occupancy_verdict(occ), "",
              f"![occupancy]({plots['occupancy']})", "",
              "## Median speed over time", ""]
    for name in ("simulated", "tracked"):
        m = result["median_speed"][name]
        if m["steady_time_s"] is not None:
            lines.append(f"- {name}: steady from {_fmt(m['steady_time_s'], 's')} on")
        else:
            lines.append(f"- {name}: no steady state found ({m['steady_reason']})")
    lines += ["", f"![median speed]({plots['median']})", ""]
    if replay is not None:
        lines += ["## Drop-test replay", "",
                  f"The tracked drop re-played with the restitution curve: RMS residual {_fmt(replay.rms_m * 1e6, 'um')} "
                  f"over {len(replay.table)} frames and {len(replay.t_contact_s)} contacts.", "",
                  "| flight | RMS residual (um) |", "|---|---|"]
        lines += [f"| {k} | {_fmt(r * 1e6)} |" for k, r in enumerate(replay.rms_by_bounce_m)]
        lines += ["", f"![drop replay]({plots['replay']})", ""]
    return "\n".join(lines)


def write_report(result: dict, out_dir, *, replay=None, title: str = "ballmill comparison", force: bool = False) -> Path:
    """Write ``report.md`` and its PNG plots into the folder ``out_dir``.

    Parameters
    ----------
    result : dict
        Output of :func:`compare.motion.compare_motion`.
    out_dir : str or Path
        Report folder; must not exist unless ``force`` (then it is replaced).
    replay : DropReplay, optional
        A drop-test replay to include.
    title : str
        Heading of the report.

    Returns
    -------
    Path
        Path of ``report.md``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for key in ("speed", "occupancy", "median_speed", "camera"):
        if key not in result:
            raise ValueError(f"result: missing {key!r}; pass the dict returned by compare_motion")
    out_dir = Path(out_dir)
    if out_dir.exists() and not force:
        raise FileExistsError(f"out_dir = {str(out_dir)!r} exists; choose another folder or pass force=True")
    tmp = out_dir.with_name(f".{out_dir.name}.{uuid.uuid4().hex[:8]}.partial")
    tmp.mkdir(parents=True)
    try:
        plots = {"speed": "speed_cdf.png", "occupancy": "occupancy.png", "median": "median_speed.png"}
        fig, ax = plt.subplots(figsize=(6, 4))
        _plot_speed(ax, result["speed"])
        fig.tight_layout()
        fig.savefig(tmp / plots["speed"], dpi=110)
        plt.close(fig)
        fig = plt.figure(figsize=(9, 4), layout="constrained")
        _plot_occupancy(fig, result["occupancy"])
        fig.savefig(tmp / plots["occupancy"], dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(7, 3.5))
        _plot_median(ax, result["median_speed"])
        fig.tight_layout()
        fig.savefig(tmp / plots["median"], dpi=110)
        plt.close(fig)
        if replay is not None:
            plots["replay"] = "drop_replay.png"
            fig = plt.figure(figsize=(7, 5))
            _plot_replay(fig, replay)
            fig.tight_layout()
            fig.savefig(tmp / plots["replay"], dpi=110)
            plt.close(fig)
        (tmp / "report.md").write_text(_markdown(result, replay, title, plots))
        if out_dir.exists():
            shutil.rmtree(out_dir)
        os.replace(tmp, out_dir)
    except BaseException:
        plt.close("all")
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir / "report.md"
