"""``ballmill experiments``: run the founding paper's three mill experiments and write their report (light at import)."""

from __future__ import annotations


def register(subparsers):
    """Add the ``experiments`` subcommand."""
    p = subparsers.add_parser(
        "experiments",
        help="run the founding paper's three mill experiments and write a Markdown report with PNG plots",
        description=(
            "Run the shipped scenes scenes/paper_constant_en.toml (1: constant e_n, no rotation), "
            "paper_velocity_en.toml (2: e_n(v)) and paper_spin.toml (3: e_n(v) and e_t, spin) and write "
            "OUT/report.md: median speed over time (0.03 s, 3-point median filter), radial occupancy, "
            "impact-velocity histograms per collision type, motor power, and where the runs agree with the "
            "paper and where not (computed from the runs)."
        ),
    )
    p.add_argument("--out", required=True, help="report folder (report.md and PNGs; created if missing)")
    p.add_argument("--runs", default=None, help="folder for the run folders (default: OUT/runs)")
    p.add_argument("--balls", type=int, default=None, help="ball count of every run (default: 4000, the paper's)")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time of every run in s (default: the scenes' 1.0 s)")
    p.add_argument("--only", default=None, metavar="1,2,3", help="experiments to run, comma-separated (default: all)")
    p.add_argument("--rpm", type=float, default=None, help="rotor speed of every run in rev/min (default: 1300)")
    p.add_argument("--report-only", action="store_true",
                   help="do not simulate: write the report from the run folders already in --runs")
    p.add_argument("--force", action="store_true", help="replace existing run folders")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (default: shown on a terminal)")
    p.set_defaults(func=_handler)


def _handler(args) -> int:
    from simulator.experiments import run_experiments

    path = run_experiments(args.out, runs_dir=args.runs, balls=args.balls, duration_s=args.duration,
                           only=args.only, rpm=args.rpm, report_only=args.report_only, force=args.force,
                           progress=False if args.no_progress else None)
    print(f"report: {path}")
    return 0
