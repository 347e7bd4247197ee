"""``ballmill simulate``: run a scene file and write a run folder (light at import)."""

from __future__ import annotations


def register(subparsers):
    """Add the ``simulate`` subcommand."""
    p = subparsers.add_parser(
        "simulate",
        help="run an event-driven hard-sphere simulation of a scene (box, drop test, mill)",
        description=(
            "Run an event-driven simulation of SCENE (a TOML file: [scene] type = box | drop | mill) "
            "and write the run folder: summary.json (collisions, events, energy ledger, overlap, "
            "pressure), timeseries.csv, histograms.parquet, optional trajectories.parquet and events.parquet."
        ),
    )
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--out", required=True, help="run folder to write (must not exist or be empty, unless --force)")
    p.add_argument("--duration", type=float, default=None, help="simulated time in s (overrides [scene] duration_s)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, VALUE read as TOML, e.g. --set balls.count=5000 "
                        "--set contact.ball_ball.e_n=0.9 (repeatable)")
    p.add_argument("--force", action="store_true", help="replace the run folder if it exists")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (default: shown on a terminal)")
    p.set_defaults(func=_handler)


def _handler(args) -> int:
    from simulator.driver import simulate

    res = simulate(args.scene, args.out, duration_s=args.duration, overrides=args.overrides,
                   progress=False if args.no_progress else None, force=args.force)
    s = res.summary
    coll = sum(s["collisions"].values())
    print(f"simulated {s['sim_time_s']:g} s: {coll} collisions, {s['events_processed']} events in "
          f"{s['wall_time_s']:.2f} s wall (+{s['compile_time_s']:.2f} s compile); "
          f"energy residual {s['energy']['balance_residual_rel']:.2e} of the start")
    print(f"run folder: {res.out_dir}")
    return 0
