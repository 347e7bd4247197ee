"""``ballmill compare``: the command-line layer over :func:`compare.pipeline.compare` (kept light)."""

from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "compare",
        help="compare a simulation run with a tracked chamber video: metrics, report, rerun recording",
        description=(
            "Hold a simulation run against a tracked video of the transparent-wall chamber. The simulated "
            "balls the camera would see (near the wall, not hidden by blades or nearer balls) are projected "
            "with the camera model and treated exactly like the tracked ones. Writes OUT/metrics.json "
            "(speed distances with bootstrap intervals, occupancy maps, median speed and steady state), "
            "OUT/report/report.md with plots, and OUT/recording.rrd (open it with `rerun OUT/recording.rrd`)."
        ),
    )
    p.add_argument("run", metavar="RUN", help="simulator run folder (with trajectories.parquet)")
    p.add_argument("tracks", metavar="TRACKS", help="tracks of the chamber video (.csv or .parquet, pixels)")
    p.add_argument("--out", required=True, metavar="OUT", help="output folder (must not exist unless --force)")
    p.add_argument("--video", metavar="VIDEO", help="the tracked video (file or frame folder): camera fit and recording")
    p.add_argument("--camera", metavar="JSON",
                   help="camera model JSON (px_per_m, centre_px, wall_x_m, distance_m; a render's truth.json works); "
                        "default: fitted on the drum rim in --video")
    p.add_argument("--geometry", metavar="JSON",
                   help="mill geometry JSON (drum, hub, blades, rpm; a render's truth.json works); "
                        "default: the drum of RUN/scene.json, else the assumed 0.13 m x 0.15 m chamber "
                        "with 4 blades at 1300 rpm")
    p.add_argument("--fit-frame", type=int, default=0, metavar="N", help="frame of --video to fit the camera on (default 0)")
    p.add_argument("--ball-radius-m", type=float, metavar="M", help="ball radius in m (default from the run, else 0.0025)")
    p.add_argument("--depth-m", type=float, default=None, metavar="M",
                   help="simulated balls count as seen only within this depth behind the transparent wall, m "
                        "(default: no limit; blades and nearer balls hide the rest, as in a rendered clip)")
    p.add_argument("--n-boot", type=int, default=500, help="bootstrap resamples per distance (default 500)")
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default 0)")
    p.add_argument("--frame-stride", type=int, default=1, metavar="K",
                   help="use speeds of every K-th frame in the distances, to thin correlated samples (default 1)")
    p.add_argument("--bootstrap-by", choices=("track", "speed"), default="track",
                   help="resample whole tracks (default; speeds along a track are correlated) or single speeds")
    p.add_argument("--no-recording", action="store_true", help="do not write recording.rrd")
    p.add_argument("--max-recording-frames", type=int, default=2000, metavar="N",
                   help="log at most N evenly spaced frames into the recording (default 2000)")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=_handler)


def _handler(args) -> int:
    from compare.pipeline import compare

    out = compare(
        args.run, args.tracks, args.out, video=args.video, camera=args.camera, geometry=args.geometry,
        fit_frame=args.fit_frame, ball_radius_m=args.ball_radius_m, depth_m=args.depth_m, n_boot=args.n_boot,
        seed=args.seed, frame_stride=args.frame_stride, bootstrap_by=args.bootstrap_by, recording=not args.no_recording,
        max_recording_frames=args.max_recording_frames, force=args.force,
        progress=False if args.no_progress else None,
    )
    sp = out["result"]["speed"]
    verdict = ", ".join(f"{k} {sp[k]['value']:.3g} ({'different' if sp[k]['significant'] else 'within noise'})"
                        for k in ("wasserstein", "ks", "js"))
    print(f"speed distances: {verdict}")
    print(f"metrics:   {out['metrics']}")
    print(f"report:    {out['report']}")
    if out["recording"]:
        print(f"recording: {out['recording']}  (open with: rerun {out['recording']})")
    return 0
