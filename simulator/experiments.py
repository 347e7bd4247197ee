"""The founding paper's three mill experiments: shipped scenes, one function that runs them and writes a report.

Contract
--------
:data:`EXPERIMENTS` names the three experiments of Reichardt, Adam & Wiechert (their section "Results"), each
with its shipped scene (``scenes/paper_*.toml``) and what the paper reports about it. :func:`run_experiments`
runs the chosen ones through :func:`simulator.driver.simulate` (one run folder each, under ``runs_dir``) and
then :func:`simulator.experiments_report.write_report` writes ``out_dir/report.md`` with its PNG plots.
Everything the report says about agreement with the paper is computed from the runs
(:mod:`simulator.experiments_measures`).

1. constant ``e_n`` (0.85, within the paper's 0.75 ... 0.95), no rotation (``e_t = 1``);
2. velocity-dependent ``e_n(v)``, no rotation;
3. ``e_n(v)`` and a constant ``e_t`` (0.5), so the balls spin.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["EXPERIMENTS", "Experiment", "SCENES_DIR", "parse_only", "run_experiments"]

#: The shipped scenes folder (flat layout: next to the ``simulator`` package).
SCENES_DIR = Path(__file__).resolve().parents[1] / "scenes"


@dataclass(frozen=True)
class Experiment:
    """One of the paper's experiments.

    Attributes
    ----------
    number : int
        1, 2 or 3, as in the paper's order.
    name : str
        Run-folder name.
    scene : str
        Scene file name in :data:`SCENES_DIR`.
    title : str
    paper : str
        What the paper reports for it (its words, shortened).
    """

    number: int
    name: str
    scene: str
    title: str
    paper: str

    @property
    def scene_path(self) -> Path:
        return SCENES_DIR / self.scene


EXPERIMENTS = (
    Experiment(1, "1_constant_en", "paper_constant_en.toml", "constant e_n, no rotation",
               "a synchronised, periodic (saw-tooth) median speed; the balls crowd at the drum and roll along it"),
    Experiment(2, "2_velocity_en", "paper_velocity_en.toml", "velocity-dependent e_n(v), no rotation",
               "a narrower speed distribution; the balls are still located at the outer regions (the drum)"),
    Experiment(3, "3_spin", "paper_spin.toml", "e_n(v) with a constant e_t (spin)",
               "the median speed settles asymptotically (stationary beyond about 0.5 s); realistic ball motion"),
)


def parse_only(text):
    """``"1,3"`` -> ``[1, 3]``; every number must name an experiment."""
    if text is None:
        return [e.number for e in EXPERIMENTS]
    if isinstance(text, (list, tuple)):
        parts = [str(p) for p in text]
    else:
        parts = [p.strip() for p in str(text).split(",") if p.strip()]
    allowed = [e.number for e in EXPERIMENTS]
    out = []
    for p in parts:
        try:
            k = int(p)
        except ValueError:
            k = None
        if k not in allowed:
            raise ValueError(f"--only = {text!r}: {p!r} is not an experiment; allowed are "
                             f"{', '.join(map(str, allowed))} (comma-separated)")
        if k not in out:
            out.append(k)
    if not out:
        raise ValueError(f"--only = {text!r}: name at least one experiment of {', '.join(map(str, allowed))}")
    return sorted(out)


def _overrides(balls, rpm):
    ov = []
    if balls is not None:
        if isinstance(balls, bool) or not isinstance(balls, int) or balls < 1:
            raise ValueError(f"--balls = {balls!r}: must be a positive integer (ball count)")
        ov.append(f"balls.count={balls}")
    if rpm is not None:
        ov.append(f"rotor.rpm={float(rpm)!r}")
    return ov


def run_experiments(out_dir, *, runs_dir=None, balls=None, duration_s=None, only=None, rpm=None,
                    report_only=False, force=False, progress=None):
    """Run the paper's experiments and write ``out_dir/report.md`` with PNG plots.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Report folder (created if missing).
    runs_dir : str or os.PathLike, optional
        Where the run folders go (default ``out_dir/runs``); one folder per experiment,
        named as :attr:`Experiment.name`.
    balls : int, optional
        Ball count for every experiment (default: the scenes' 4000, the paper's count).
    duration_s : float, optional
        Simulated time per experiment, s (default: the scenes' 1.0 s).
    only : str or sequence of int, optional
        Experiments to run, e.g. ``"1,3"`` (default: all three).
    rpm : float, optional
        Rotor speed for every experiment, rev/min (default: the scenes' 1300).
    report_only : bool
        Do not simulate; write the report from run folders already in ``runs_dir``.
    force : bool
        Replace existing run folders.
    progress : bool, optional
        Progress bars (default: on a terminal).

    Returns
    -------
    str
        Path of ``report.md``.

    Raises
    ------
    ValueError
        A bad option (named in the message).
    FileExistsError
        A run folder exists and neither ``force`` nor ``report_only`` is given.
    FileNotFoundError
        ``report_only`` and a run folder is missing.
    """
    from simulator.experiments_report import write_report

    chosen = [e for e in EXPERIMENTS if e.number in parse_only(only)]
    out_dir = os.fspath(out_dir)
    runs_dir = os.fspath(runs_dir) if runs_dir is not None else os.path.join(out_dir, "runs")
    ov = _overrides(balls, rpm)
    if duration_s is not None:
        if isinstance(duration_s, bool) or not isinstance(duration_s, (int, float)) or not duration_s > 0:
            raise ValueError(f"--duration = {duration_s!r}: must be a positive simulated time in s")
    runs = {}
    for e in chosen:
        d = os.path.join(runs_dir, e.name)
        runs[e.number] = d
        if report_only:
            if not os.path.exists(os.path.join(d, "summary.json")):
                raise FileNotFoundError(f"--report-only: no run of experiment {e.number} in {d!r} "
                                        "(run without --report-only first, or give --runs)")
            if balls is not None or duration_s is not None or rpm is not None:
                raise ValueError("--report-only: --balls, --duration and --rpm do not apply (the runs exist)")
        elif os.path.exists(d) and os.listdir(d) and not force:
            raise FileExistsError(f"--out {out_dir!r}: run folder {d!r} exists (use --force to rerun, "
                                  "or --report-only to write the report from it)")
    if not report_only:
        from simulator.driver import simulate

        os.makedirs(runs_dir, exist_ok=True)
        for e in chosen:
            simulate(e.scene_path, runs[e.number], duration_s=duration_s, overrides=ov, progress=progress,
                     force=force)
    os.makedirs(out_dir, exist_ok=True)
    return write_report(out_dir, {e.number: (e, runs[e.number]) for e in chosen})
