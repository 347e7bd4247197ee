"""``ballmill sweep``: a parameter study over one base scene, on Dask."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="run a parameter study (grid or list of scene overrides x seeds) on Dask",
        description=(
            "Run every combination of a sweep file's overrides and seeds as an independent "
            "simulation on a Dask cluster (a local one sized to this machine by default). "
            "Runs are cached under the hash of (scene, seed, code version): a repeated or "
            "interrupted sweep computes only what is missing. Writes OUT/results.parquet "
            "(one row per run) and OUT/sweep.png."
        ),
    )
    p.add_argument("sweep_file", metavar="SWEEP.toml", help="sweep file ([sweep] base, seeds, grid/runs)")
    p.add_argument("--out", required=True, metavar="DIR", help="results folder (reused between sweeps)")
    p.add_argument(
        "--scheduler", metavar="ADDRESS", default=None,
        help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786 (default: a local cluster)",
    )
    p.add_argument(
        "--workers", type=int, default=None, metavar="N",
        help="worker processes of the local cluster (default: one per core)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from simulator.sweep import sweep

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers = {args.workers}: must be >= 1")
    table = sweep(
        args.sweep_file, args.out, scheduler=args.scheduler, n_workers=args.workers,
        progress=False if args.no_progress else None,
    )
    n_fail = int((table["status"] == "failed").sum())
    n_cached = int((table["status"] == "cached").sum())
    print(f"{len(table)} runs ({n_cached} from cache, {n_fail} failed) -> {args.out}/results.parquet")
    return 1 if n_fail else 0
