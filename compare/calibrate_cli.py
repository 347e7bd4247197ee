"""``ballmill calibrate``: argparse wiring for :func:`compare.calibrate.calibrate`."""

from __future__ import annotations


def register(subparsers) -> None:
    """Add the ``calibrate`` subcommand."""
    p = subparsers.add_parser(
        "calibrate",
        help="find scene parameters whose runs best match a tracked chamber video",
        description="Find scene parameters (e.g. contact.ball_ball.e_t) whose runs, seen through the camera "
                    "model, have in-plane speeds like the tracked balls. One parameter: a grid of runs with "
                    "replicate seeds, a response surface of the slow half of the speed quantiles, and an "
                    "interval from leave-one-out errors; several: Nelder-Mead on the mean W1. Runs go to "
                    "Dask. Writes OUT/calibration.json and OUT/distance.png.",
    )
    p.add_argument("scene", metavar="SCENE.toml", help="base scene (a mill drum, with or without rotor; [output] "
                   "frame_interval_s = the video's frame interval)")
    p.add_argument("tracks", metavar="TRACKS", help="tracks of the chamber video (.csv or .parquet, pixels)")
    p.add_argument("--video", help="the tracked video (file or frame folder); the camera is fitted on frame 0")
    p.add_argument("--camera", help="camera JSON instead of the fit (a renderer truth.json works)")
    p.add_argument("--param", action="append", required=True, metavar="KEY=LO:HI",
                   help="parameter and its bounds, in the key's scene units (repeat for several; "
                        "KEY1,KEY2=LO:HI sets several keys to one value)")
    p.add_argument("--out", required=True, help="output folder (must not exist unless --force)")
    p.add_argument("--replicates", type=int, default=4, help="seeds per parameter point (default 4)")
    p.add_argument("--first-seed", type=int, default=1, help="first replicate seed (default 1)")
    p.add_argument("--t-min-s", type=float, default=0.0,
                   help="ignore speeds before this time, s, e.g. the rotor's start-up (default 0)")
    p.add_argument("--t-max-s", type=float, help="ignore speeds after this time, s (default: the last tracked)")
    p.add_argument("--observable", choices=("speeds", "wall"), default="speeds",
                   help="compare runs and video by their in-plane speeds (default) or by the share of tangential "
                        "velocity kept at drum-wall impacts (set by e_t directly, nearly free of tracker noise)")
    p.add_argument("--wall-min-gap-r", type=float, default=1.5,
                   help="--observable wall: simulated impacts count only when no other ball image is nearer than "
                        "this many image radii (crowded balls are the ones a tracker misses; default 1.5)")
    p.add_argument("--method", choices=("auto", "surface", "search"), default="auto",
                   help="surface (one parameter, the default then) or search (several parameters)")
    p.add_argument("--grid", type=int, default=9, help="grid points of the one parameter (default 9)")
    p.add_argument("--degree", type=int, default=3, help="polynomial degree of the response surface (default 3)")
    p.add_argument("--check-runs", type=int, default=8,
                   help="surface: runs at the first estimate with new seeds, whose mean error corrects it and whose "
                        "spread sets the interval (default 8; 0: leave-one-out interval only)")
    p.add_argument("--roi-radius-m", type=float,
                   help="compare only balls within this distance of the drum axis, m (default: all)")
    p.add_argument("--min-visible", type=float, default=0.0,
                   help="simulated balls count as seen when this share of their disk is unhidden (default 0)")
    p.add_argument("--run-timeout-s", type=float,
                   help="abandon a simulation after this wall time, s; it counts as failed (default: no limit)")
    p.add_argument("--maxiter", type=int, default=8, help="refinement / Nelder-Mead iterations (default 8)")
    p.add_argument("--scheduler", help="address of a running Dask scheduler (default: a local cluster)")
    p.add_argument("--workers", type=int, help="local cluster worker processes (default: the cores)")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_handler)


def _handler(args) -> int:
    from compare.calibrate import calibrate

    if args.video is None and args.camera is None:
        raise ValueError("--video: give the tracked video (or --camera JSON) for the camera model")
    doc = calibrate(args.scene, args.tracks, args.out, params=args.param, video=args.video, camera=args.camera,
                    replicates=args.replicates, first_seed=args.first_seed, t_min_s=args.t_min_s,
                    t_max_s=args.t_max_s, method=args.method, degree=args.degree, check_runs=args.check_runs,
                    n_grid=args.grid,
                    roi_radius_m=args.roi_radius_m, min_visible=args.min_visible, run_timeout_s=args.run_timeout_s,
                    observable=args.observable, wall_min_gap_r=args.wall_min_gap_r,
                    maxiter=args.maxiter, scheduler=args.scheduler, n_workers=args.workers, force=args.force, progress=False if args.no_progress else None)
    for name, r in doc["parameters"].items():
        lo, hi = r["interval"]
        extra = f", sigma {r['sigma']:.3g}" if "sigma" in r else ""
        print(f"{name} = {r['best']:.4g}  (interval {lo:.4g} .. {hi:.4g}{extra})")
    print(f"wrote {doc['out_dir']}/calibration.json and distance.png")
    return 0
