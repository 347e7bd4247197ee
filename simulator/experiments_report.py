"""The report of the paper's experiments: measures from run folders, PNG plots, Markdown.

Contract: :func:`analyse_run` reads one mill run folder (``summary.json``, ``scene.json``,
``timeseries.csv``, ``histograms.parquet``, ``trajectories.parquet``) and returns a plain dict of
measures (:mod:`simulator.experiments_measures`); :func:`verdicts` compares those with what the paper
reports and returns (claim, agrees, evidence) rows; :func:`write_report` draws the plots and writes
``report.md`` (plots first, the Markdown last under a temporary name, so a failed report never looks
complete). Every sentence about agreement is built from the measured numbers and the thresholds below.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from simulator import experiments_measures as em

#: A median-speed series counts as periodic when its first autocorrelation peak reaches this.
PERIODIC_PEAK = 0.5
#: Balls "crowd at the drum" when the share within one diameter of it is this many times a uniform spread's.
CROWDING_RATIO = 2.0
#: The filtered median has settled once it stays within this fraction of its later mean to the end.
SETTLED_BAND = 0.05
#: The paper: stationary beyond about 0.5 s.
PAPER_STEADY_S = 0.5
#: The paper's histogram interval, s.
PAPER_INTERVAL_S = 0.03


def analysis_start(duration_s):
    """Start of the window the measures use, s: after the start-up, at most 0.5 s, at least 60 % of the run left."""
    return min(PAPER_STEADY_S, 0.4 * duration_s)


def analyse_run(run_dir):
    """Measures of one mill run folder.

    Returns
    -------
    dict
        ``t_fine, median_fine`` (s, m/s: every histogram tick); ``t, median, median_filtered`` (the paper's
        0.03 s series); ``t_skip_s`` (start of the analysis window); ``periodicity, period_s``;
        ``acf_blade`` (autocorrelation at the blade-passing period ``blade_period_s``, NaN if it is not
        resolved); ``speed_q`` (quartiles, m/s) and ``speed_width`` (IQR / median) of the speeds in the
        window; ``wall_fraction``, ``uniform_wall_fraction``, ``crowding`` (their ratio); ``profile_r_m``,
        ``profile``; ``steady_s`` (or None); ``impact`` ({contact: (bin_lo, bin_hi, counts)} in the window);
        ``t_power, power_W`` (motor power over 0.03 s intervals); ``mean_power_W`` (in the window);
        ``speed_hist`` (bin_lo, bin_hi, counts); ``summary``, ``scene``.
    """
    import pandas as pd

    with open(os.path.join(run_dir, "summary.json"), encoding="utf-8") as fh:
        summary = json.load(fh)
    with open(os.path.join(run_dir, "scene.json"), encoding="utf-8") as fh:
        scene = json.load(fh)
    ts = pd.read_csv(os.path.join(run_dir, "timeseries.csv"))
    hist = pd.read_parquet(os.path.join(run_dir, "histograms.parquet"))
    dur = float(summary["sim_time_s"])
    t_skip = analysis_start(dur)
    out = {"summary": summary, "scene": scene, "t_skip_s": t_skip}
    tf = ts["t_s"].to_numpy()
    mf = ts["median_speed_mps"].to_numpy()
    out["t_fine"], out["median_fine"] = tf, mf
    t, m, mfilt = em.resample_median(tf, mf, PAPER_INTERVAL_S)
    out["t"], out["median"], out["median_filtered"] = t, m, mfilt
    win = tf > t_skip - 1e-12
    out["periodicity"], out["period_s"] = em.periodicity(tf[win], mf[win])
    rot = scene.get("rotor") or {}
    rpm = float(rot.get("rpm", 0.0))
    nb = int(rot.get("blades", 0))
    out["blade_period_s"] = 60.0 / (abs(rpm) * nb) if rpm and nb else float("nan")
    dt = float(np.median(np.diff(tf))) if tf.size > 1 else float("nan")
    if math.isfinite(out["blade_period_s"]) and dt < out["blade_period_s"] / 2:
        out["acf_blade"] = em.autocorrelation_at(tf[win], mf[win], out["blade_period_s"])
    else:
        out["acf_blade"] = float("nan")  # the ticks are too coarse to resolve the blade passing
    window = steady_window(scene, dur)
    out["steady_window_s"] = window
    out["steady_s"] = em.settled_time(t, mfilt, window, SETTLED_BAND)
    sp = hist[(hist["quantity"] == "speed") & (hist["t_s"] > t_skip + 1e-12)]
    g = sp.groupby(["bin_lo", "bin_hi"], sort=True)["count"].sum().reset_index()
    out["speed_hist"] = (g["bin_lo"].to_numpy(), g["bin_hi"].to_numpy(), g["count"].to_numpy())
    out["speed_q"] = em.histogram_quantiles(*out["speed_hist"])
    out["speed_width"] = em.relative_width(*out["speed_hist"])
    # the paper's histograms are per interval: the width of each tick's speed histogram, median over the window
    iqr, rel = [], []
    for _, part in sp.groupby("t_s", sort=True):
        q1, q2, q3 = em.histogram_quantiles(part["bin_lo"], part["bin_hi"], part["count"])
        if q2 > 0:
            iqr.append(q3 - q1)
            rel.append((q3 - q1) / q2)
    out["tick_iqr_mps"] = float(np.median(iqr)) if iqr else float("nan")
    out["tick_width"] = float(np.median(rel)) if rel else float("nan")
    imp = hist[(hist["quantity"] == "impact_gn") & (hist["t_s"] > t_skip + 1e-12)]
    out["impact"] = {}
    for c, part in imp.groupby("contact", sort=True):
        gi = part.groupby(["bin_lo", "bin_hi"], sort=True)["count"].sum().reset_index()
        out["impact"][str(c)] = (gi["bin_lo"].to_numpy(), gi["bin_hi"].to_numpy(), gi["count"].to_numpy())
    rd = float(scene["drum"]["radius_m"])
    r = float(scene["balls"]["radius_m"])
    hub = float(rot.get("hub_radius_m", 0.0))
    traj_path = os.path.join(run_dir, "trajectories.parquet")
    if os.path.exists(traj_path):
        tr = pd.read_parquet(traj_path, columns=["t_s", "y_m", "z_m"])
        tr = tr[tr["t_s"] > t_skip + 1e-12]
        rr = np.hypot(tr["y_m"].to_numpy(), tr["z_m"].to_numpy())
    else:
        rr = np.zeros(0)
    out["wall_fraction"] = em.wall_fraction(rr, rd, r)
    out["uniform_wall_fraction"] = em.uniform_wall_fraction(rd, r, hub)
    out["crowding"] = out["wall_fraction"] / out["uniform_wall_fraction"]
    out["profile_r_m"], out["profile"] = em.radial_profile(rr, hub + r, rd - r)
    out["n_positions"] = int(rr.size)
    if "wall_work_J" in ts:
        tw, w = tf, ts["wall_work_J"].to_numpy()
        k = np.round(tw / PAPER_INTERVAL_S)
        on = (k >= 1) & (np.abs(tw - k * PAPER_INTERVAL_S) < 1e-6 * PAPER_INTERVAL_S + 1e-12)
        tc = np.concatenate([[0.0], tw[on]])
        wc = np.concatenate([[0.0], w[on]])
        out["t_power"] = tc[1:]
        out["power_W"] = np.diff(wc) / np.diff(tc) if tc.size > 1 else np.zeros(0)
        sel = tw > t_skip + 1e-12
        w_start = np.interp(t_skip, np.concatenate([[0.0], tw]), np.concatenate([[0.0], w]))
        out["mean_power_W"] = float((w[sel][-1] - w_start) / (tw[sel][-1] - t_skip)) if sel.any() else float("nan")
    else:
        out["t_power"], out["power_W"], out["mean_power_W"] = np.zeros(0), np.zeros(0), float("nan")
    return out


def steady_window(scene, duration_s):
    """Drift window of the steady-state test, s: the scene's, shortened to a third of the run if needed."""
    w = float(scene.get("output", {}).get("steady_window_s", 1.0))
    return min(w, duration_s / 3.0)


def _fmt(x, nd=3):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{nd}g}"


def verdicts(measures):
    """Compare the measures with the paper: a list of ``(experiment, claim, agrees, evidence)``.

    ``measures`` maps experiment number -> :func:`analyse_run` result (any subset of 1, 2, 3).
    ``agrees`` is True, False, or None when the claim cannot be tested with the runs given.
    """
    rows = []
    m1, m2, m3 = (measures.get(k) for k in (1, 2, 3))
    if m1 is not None:
        p = m1["periodicity"]
        rows.append((1, "periodic (saw-tooth) median speed", p >= PERIODIC_PEAK,
                     f"first autocorrelation peak {_fmt(p, 2)} at lag {_fmt(m1['period_s'])} s "
                     f"(periodic means >= {PERIODIC_PEAK}); at the blade-passing period "
                     f"{_fmt(m1['blade_period_s'])} s: {_fmt(m1['acf_blade'], 2)}"))
        rows.append((1, "balls crowd at the drum", m1["crowding"] >= CROWDING_RATIO,
                     f"{_fmt(100 * m1['wall_fraction'], 3)} % of the balls within one diameter of the drum, "
                     f"{_fmt(m1['crowding'], 2)} x a uniform spread ({_fmt(100 * m1['uniform_wall_fraction'], 3)} %); "
                     f"crowding means >= {CROWDING_RATIO} x"))
    if m2 is not None:
        if m1 is not None:
            rows.append((2, "narrower speed distribution than with constant e_n (interquartile range)",
                         m2["tick_iqr_mps"] < m1["tick_iqr_mps"],
                         f"interquartile range of each interval's speed histogram, median over the window: "
                         f"{_fmt(m2['tick_iqr_mps'])} m/s against {_fmt(m1['tick_iqr_mps'])} m/s in experiment 1 "
                         f"(pooled over the window: {_fmt(m2['speed_q'][2] - m2['speed_q'][0])} against "
                         f"{_fmt(m1['speed_q'][2] - m1['speed_q'][0])} m/s)"))
            rows.append((2, "narrower speed distribution than with constant e_n (relative to the median)",
                         m2["tick_width"] < m1["tick_width"],
                         f"interquartile range / median per interval {_fmt(m2['tick_width'])} against "
                         f"{_fmt(m1['tick_width'])} (pooled: {_fmt(m2['speed_width'])} against "
                         f"{_fmt(m1['speed_width'])})"))
        else:
            rows += [(2, f"narrower speed distribution than with constant e_n ({w})", None,
                      "needs experiment 1 in the same report") for w in ("interquartile range", "relative to the median")]
        rows.append((2, "balls still at the drum", m2["crowding"] >= CROWDING_RATIO,
                     f"{_fmt(100 * m2['wall_fraction'], 3)} % within one diameter of the drum, "
                     f"{_fmt(m2['crowding'], 2)} x a uniform spread"))
    if m3 is not None:
        st = m3["steady_s"]
        ok = st is not None and st <= PAPER_STEADY_S + 1e-9
        rows.append((3, f"median settles (stationary beyond about {PAPER_STEADY_S} s)", ok,
                     f"the filtered 0.03 s median stays within {100 * SETTLED_BAND:g} % of its later mean from "
                     f"t = {_fmt(st)} s to the end" if st is not None else
                     f"the filtered 0.03 s median does not stay within {100 * SETTLED_BAND:g} % of its later mean "
                     f"for the last {_fmt(m3['steady_window_s'], 2)} s or more of the "
                     f"{_fmt(m3['summary']['sim_time_s'])} s run"))
        if m1 is not None:
            p1, p3 = m1["periodicity"], m3["periodicity"]
            rows.append((3, "less periodic than with constant e_n", (p3 < p1) if (p1 > 0 or p3 > 0) else None,
                         f"autocorrelation peak {_fmt(p3, 2)} against {_fmt(p1, 2)}"
                         + ("" if (p1 > 0 or p3 > 0) else " (neither run shows a periodic lobe: not decided)")))
        rows.append((3, "balls no longer confined to the drum (the paper: realistic motion)",
                     m3["crowding"] < CROWDING_RATIO,
                     f"{_fmt(100 * m3['wall_fraction'], 3)} % within one diameter of the drum, "
                     f"{_fmt(m3['crowding'], 2)} x a uniform spread (confined means >= {CROWDING_RATIO} x)"))
        ref = m2 if m2 is not None else m1
        if ref is not None:
            rows.append((3, "fewer balls at the drum than without spin", m3["crowding"] < ref["crowding"],
                         f"{_fmt(m3['crowding'], 2)} x a uniform spread against {_fmt(ref['crowding'], 2)} x "
                         f"in experiment {2 if m2 is not None else 1}"))
    return [(k, claim, None if ok is None else bool(ok), ev) for k, claim, ok, ev in rows]


def _finish(ax, xlabel, ylabel, title, fontsize=8):
    ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=fontsize + 2)
    ax.legend(fontsize=fontsize)
    ax.grid(alpha=0.3)


def _plots(out_dir, chosen, measures):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = {}
    colours = {1: "tab:red", 2: "tab:blue", 3: "tab:green"}
    lab = {k: f"{k}: {chosen[k][0].title}" for k in measures}

    fig, ax = plt.subplots(figsize=(7, 4))
    for k, m in measures.items():
        ax.plot(m["t_fine"], m["median_fine"], color=colours[k], lw=0.6, alpha=0.35)
        ax.plot(m["t"], m["median_filtered"], color=colours[k], lw=1.8, marker="o", ms=2.5, label=lab[k])
    _finish(ax, "t (s)", "median speed (m/s)", "Median ball speed: 0.03 s intervals, 3-point median filter "
            "(thin: every tick)")
    files["median"] = _save(fig, out_dir, "median_speed.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    for k, m in measures.items():
        ax.plot(1000 * m["profile_r_m"], m["profile"], color=colours[k], lw=1.6, label=lab[k])
    any_m = next(iter(measures.values()))
    sc = any_m["scene"]
    rd = 1000 * float(sc["drum"]["radius_m"])
    r = 1000 * float(sc["balls"]["radius_m"])
    ax.axvline(rd - 3 * r, color="k", ls=":", lw=1, label="one diameter from the drum")
    if sc.get("rotor"):
        ax.axvline(1000 * float(sc["rotor"]["tip_radius_m"]), color="0.5", ls="--", lw=1, label="blade tips")
    _finish(ax, "distance of the ball centre from the drum axis (mm)", "number density / uniform",
            f"Radial occupancy (frames after t = {_fmt(any_m['t_skip_s'])} s)")
    files["profile"] = _save(fig, out_dir, "radial_profile.png")

    fig, axes = plt.subplots(1, len(measures), figsize=(4.2 * len(measures), 3.6), squeeze=False, sharey=True)
    for ax, (k, m) in zip(axes[0], measures.items()):
        for c, (lo, hi, cnt) in m["impact"].items():
            if cnt.sum() > 0:
                x = np.sqrt(lo * hi)
                ax.step(x, cnt / cnt.sum() / np.log10(hi / lo), where="mid", lw=1.2, label=f"{c} ({int(cnt.sum())})")
        ax.set_xscale("log")
        _finish(ax, "normal impact speed |g_n| (m/s)", None, lab[k], fontsize=7)
    axes[0][0].set_ylabel("probability per decade")
    fig.suptitle("Impact velocities per collision type (after the start-up)", fontsize=10)
    files["impact"] = _save(fig, out_dir, "impact_velocity.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    for k, m in measures.items():
        lo, hi, cnt = m["speed_hist"]
        if cnt.sum() > 0:
            ax.step(0.5 * (lo + hi), cnt / cnt.sum() / (hi - lo), where="mid", color=colours[k], label=lab[k])
    _finish(ax, "ball speed (m/s)", "probability density (s/m)", "Speed distribution after the start-up")
    files["speed"] = _save(fig, out_dir, "speed_distribution.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    for k, m in measures.items():
        if m["power_W"].size:
            ax.plot(m["t_power"], m["power_W"], color=colours[k], lw=1.4, label=lab[k])
    _finish(ax, "t (s)", "motor power (W)", "Motor power (rotor work per 0.03 s interval)")
    files["power"] = _save(fig, out_dir, "motor_power.png")
    return files


def _save(fig, out_dir, name):
    import matplotlib.pyplot as plt

    tmp = os.path.join(out_dir, ".tmp-" + name)
    fig.tight_layout()
    fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
    os.replace(tmp, os.path.join(out_dir, name))
    return name


def _law(entry):
    if isinstance(entry, dict):
        if "model" in entry:
            return entry["model"] + "(" + ", ".join(f"{k}={v:g}" for k, v in entry.items() if k != "model"
                                                      and isinstance(v, (int, float))) + ")"
        return json.dumps(entry)
    return f"{entry:g}"


def write_report(out_dir, chosen):
    """Write ``out_dir/report.md`` and its PNG plots.

    Parameters
    ----------
    out_dir : str
        Existing folder.
    chosen : dict
        Experiment number -> ``(simulator.experiments.Experiment, run folder)``.

    Returns
    -------
    str
        Path of ``report.md``.
    """
    measures = {k: analyse_run(d) for k, (e, d) in sorted(chosen.items())}
    files = _plots(out_dir, chosen, measures)
    rows = verdicts(measures)
    L = ["# The founding paper's mill experiments, reproduced", ""]
    L += ["Reichardt, Adam & Wiechert (event-driven simulation of a high-energy ball mill) ran three experiments "
          "on a lab mill. Each section below is one run of a shipped scene (`scenes/paper_*.toml`); every "
          "agreement statement is computed from the runs with the thresholds stated, none is written by hand.", ""]
    L += ["## Configuration", "",
          "| experiment | scene | balls | simulated s | rpm | e_n | e_t | tangential rule |",
          "|---|---|---|---|---|---|---|---|"]
    for k, m in measures.items():
        e = chosen[k][0]
        sc = m["scene"]
        bb = sc["contact"]["ball_ball"]
        L.append(f"| {k}: {e.title} | `{e.scene}` | {sc['balls']['count']} | {m['summary']['sim_time_s']:g} | "
                 f"{sc['rotor']['rpm']:g} | {_law(bb['e_n'])} | {bb.get('e_t', 1.0):g} | "
                 f"{bb.get('tangential', 'consistent')} |")
    L += ["", "Taken from the paper: the start (all balls at 1 m/s in uniformly random directions, no overlaps), "
          "the 0.03 s histogram interval with a 3-point median filter, constant e_n within 0.75 ... 0.95, "
          "rotor tips three ball diameters from the drum, about 4000 balls (when the run uses them). "
          "Our choices (the paper does not give them): drum 0.13 m x 0.15 m, 5 mm balls, a 4-blade rotor at "
          "1300 rpm (physics.md section 6), e_n = 0.85 in experiment 1, the exponential e_n(v) law in place of "
          "the paper's measured curve (its Fig. 3 gives no numbers), e_t = 0.5 with the impulse rule that "
          "conserves angular momentum, the same law for every contact pair.", ""]
    L += [f"The measures use the part of each run after t = {_fmt(next(iter(measures.values()))['t_skip_s'])} s "
          "(the start-up; at most the paper's 0.5 s, at least 60 % of the run left).", ""]
    L += ["## Where the reproduction agrees with the paper, and where not", "",
          "| exp. | the paper reports | here | evidence |", "|---|---|---|---|"]
    for k, claim, ok, ev in rows:
        word = "agrees" if ok else ("not tested" if ok is None else "**does not agree**")
        L.append(f"| {k} | {claim} | {word} | {ev} |")
    L += ["", *_why(rows, measures), ""]
    L += ["## Measures", "",
          "| exp. | periodicity (period s) | speed quartiles, pooled (m/s) | IQR/median pooled, per interval | "
          "within 1 d of the drum | settled from (s) | mean motor power (W) |", "|---|---|---|---|---|---|---|"]
    for k, m in measures.items():
        q = m["speed_q"]
        L.append(f"| {k} | {_fmt(m['periodicity'], 2)} ({_fmt(m['period_s'])}) | {_fmt(q[0])} / {_fmt(q[1])} / "
                 f"{_fmt(q[2])} | {_fmt(m['speed_width'])}, {_fmt(m['tick_width'])} | {_fmt(100 * m['wall_fraction'], 3)} % "
                 f"({_fmt(m['crowding'], 2)} x uniform) | {_fmt(m['steady_s'])} | {_fmt(m['mean_power_W'], 4)} |")
    L += ["", "## Plots", ""]
    for key, cap in (("median", "Median speed over time"), ("profile", "Radial occupancy profile"),
                     ("speed", "Speed distributions"), ("impact", "Impact-velocity histograms per collision type"),
                     ("power", "Motor power")):
        L += [f"![{cap}]({files[key]})", ""]
    L += ["## Runs", "", "| exp. | collisions | ball_rotor | events/s | wall s | energy residual (of start) | "
          "largest overlap (m) |", "|---|---|---|---|---|---|---|"]
    for k, m in measures.items():
        s = m["summary"]
        L.append(f"| {k} | {sum(s['collisions'].values())} | {s['collisions'].get('ball_rotor', 0)} | "
                 f"{_fmt(s.get('events_per_wall_s'))} | {_fmt(s['wall_time_s'])} | "
                 f"{_fmt(s['energy']['balance_residual_rel'], 2)} | {_fmt(s['max_overlap_m'], 2)} |")
    L += ["", f"Reproduce: `{_command(chosen, measures)}` (about the wall times above on this machine; "
          "`--report-only` rewrites the report from existing runs)."]
    path = os.path.join(out_dir, "report.md")
    tmp = os.path.join(out_dir, ".tmp-report.md")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write("\n".join(L) + "\n")
    os.replace(tmp, path)
    return path


def _command(chosen, measures):
    """The ``ballmill experiments`` command line that makes these runs from the shipped scenes."""
    from simulator.scene import load_scene

    opts = ["ballmill experiments --out DIR"]
    first = {}
    for k, m in measures.items():
        shipped = load_scene(chosen[k][0].scene_path).config
        for key, run_v, ship_v in (("--balls", m["scene"]["balls"]["count"], shipped["balls"]["count"]),
                                   ("--duration", m["summary"]["sim_time_s"], shipped["scene"]["duration_s"]),
                                   ("--rpm", m["scene"]["rotor"]["rpm"], shipped["rotor"]["rpm"])):
            if run_v != ship_v:
                first.setdefault(key, run_v)
    opts += [f"{k} {v:g}" for k, v in first.items()]
    if len(measures) < 3:
        opts.append("--only " + ",".join(str(k) for k in measures))
    return " ".join(opts)


def _why(rows, measures):
    """Reasons for each disagreement, from the runs' own figures (what differs from the paper's runs)."""
    out = []
    bad = [r for r in rows if r[2] is False]
    if not bad:
        return ["Every claim tested here agrees with the paper."]
    out.append("Why the reproduction differs where it does (facts of these runs, not of the paper's):")
    for k, claim, _, _ in bad:
        m = measures[k]
        s = m["summary"]
        n_after = int(np.sum(m["t_fine"] > m["t_skip_s"]))
        base = (f"- exp. {k}, {claim}: {s['n_balls']} balls over {s['sim_time_s']:g} s "
                f"({n_after} ticks after the start-up) against the paper's ~4000 balls over 30 s")
        if "periodic" in claim:
            out.append(base + "; a saw-tooth needs several of its periods inside the window "
                       f"(the longest lag searched is {_fmt(0.5 * (s['sim_time_s'] - m['t_skip_s']))} s), and our "
                       "e_n and rpm are choices, not the paper's values.")
        elif "confined" in claim:
            rot = m["scene"]["rotor"]
            om = 2 * math.pi * float(rot["rpm"]) / 60.0
            fr = om * om * float(rot["tip_radius_m"]) / float(m["scene"]["gravity"]["g_mps2"])
            out.append(base + f"; at {float(rot['rpm']):g} rpm the blade tips fling balls at Froude number "
                       f"{_fmt(fr)} (centrifugal over gravity), and e_t = {m['scene']['contact']['ball_ball'].get('e_t', 1):g} "
                       "is our choice, so how far spin frees the balls from the wall is not pinned down here.")
        elif "drum" in claim:
            out.append(base + f"; with {_fmt(100 * m['wall_fraction'], 3)} % near the wall the balls have not (or "
                       "not yet) been driven into a layer there; the paper's geometry and rpm are not known exactly.")
        elif "settles" in claim:
            out.append(base + "; settling is only called with at least "
                       f"{_fmt(m['steady_window_s'], 2)} s of the run after it.")
        else:
            mf = m["median_filtered"][m["t"] > m["t_skip_s"]]
            drift = (f"; the median had not settled (filtered median {_fmt(mf[0])} -> {_fmt(mf[-1])} m/s over the "
                     "window), so the window mixes speed levels") if m["steady_s"] is None and mf.size else ""
            out.append(base + drift + "; the e_n(v) law here is an assumed exponential, not the paper's measured "
                       "curve.")
    return out
