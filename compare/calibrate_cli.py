"""``ballmill calibrate``: argparse wiring for :func:`compare.calibrate.calibrate`."""

from __future__ import annotations


def register(subparsers) -> None:
    """Add the ``calibrate`` subcommand."""
    p = subparsers.add_parser(
        "calibrate",
        help="find scene parameters whose runs best match a tracked chamber video",
        description="Find scene parameters (e.g. contact.ball_ball.e_t) whose runs, seen through the camera "
                    "model, look like the tracked balls: by the share of tangential velocity kept at drum-wall "
                    "impacts (default) or by in-plane speeds. One parameter: a grid of runs with replicate "
                    "seeds, a response surface of the statistic, check runs at the estimate and an interval "
                    "from their errors; several: Nelder-Mead on the mean distance. Runs go to Dask. Writes "
                    "OUT/calibration.json and OUT/distance.png.",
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
    p.add_argument("--observable", choices=("speeds", "wall"), default="wall",
                   help="compare runs and video by the share of tangential velocity kept at drum-wall impacts "
                        "(default: set by e_t directly) or by their in-plane speeds (set by e_t only weakly: on a "
                        "2 s rotor-mill video about +-0.1)")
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
    p.add_argument("--tracker-clips", type=int, default=0,
                   help="--observable wall: render this many check runs with the built-in chamber renderer at the "
                        "video's frame size and rate, track them like the video and correct the estimate by the "
                        "tracker's measured error on the share, widening the interval by its noise (default 0: "
                        "off; >= 2; the renderer stands in for the camera)")
    p.add_argument("--clip-s", type=float, default=1.0,
                   help="length of every tracker-check clip after --t-min-s, s (default 1)")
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
    tracker_check = _clip_pipeline(args) if args.tracker_clips else None
    doc = calibrate(args.scene, args.tracks, args.out, params=args.param, video=args.video, camera=args.camera,
                    replicates=args.replicates, first_seed=args.first_seed, t_min_s=args.t_min_s,
                    t_max_s=args.t_max_s, method=args.method, degree=args.degree, check_runs=args.check_runs,
                    n_grid=args.grid,
                    roi_radius_m=args.roi_radius_m, min_visible=args.min_visible, run_timeout_s=args.run_timeout_s,
                    observable=args.observable, wall_min_gap_r=args.wall_min_gap_r,
                    tracker_check=tracker_check, tracker_clips=args.tracker_clips, tracker_clip_s=args.clip_s,
                    maxiter=args.maxiter, scheduler=args.scheduler, n_workers=args.workers, force=args.force, progress=False if args.no_progress else None)
    for name, r in doc["parameters"].items():
        lo, hi = r["interval"]
        extra = f", sigma {r['sigma']:.3g}" if "sigma" in r else ""
        print(f"{name} = {r['best']:.4g}  (interval {lo:.4g} .. {hi:.4g}{extra})")
    print(f"wrote {doc['out_dir']}/calibration.json and distance.png")
    return 0


def _clip_pipeline(args):
    """The tracker check's clip pipeline at the video's frame size and the tracks' frame rate."""
    import functools

    import numpy as np

    from compare.calibrate_synthetic import render_and_track_clip
    from compare.frames import read_frame
    from compare.pipeline import TRACK_COLUMNS, _read_table

    if args.video is None:
        raise ValueError("--tracker-clips: needs --video (the clips are rendered at its frame size)")
    h, w = read_frame(args.video, 0).shape[:2]
    trk = _read_table(args.tracks, "TRACKS", TRACK_COLUMNS)
    f = trk["frame"].to_numpy(float)
    sel = f > 0
    if not sel.any():
        raise ValueError("TRACKS: need detections after frame 0 to know the frame rate of the clips")
    dt = float(np.median(trk["t_s"].to_numpy(float)[sel] / f[sel]))
    return functools.partial(render_and_track_clip, fps=1.0 / dt, width_px=int(w), height_px=int(h))
