"""``ballmill track``: the command line over :func:`tracking.track.track` (light at import)."""

from __future__ import annotations


def register(subparsers) -> None:
    """Add the ``track`` subcommand."""
    p = subparsers.add_parser(
        "track",
        help="track balls in a high-speed video (drop test or transparent chamber)",
        description=(
            "Find balls in every frame of a video with sub-pixel centres and radii and join them "
            "into tracks. Writes one row per detection: frame, t_s, particle, x_px, y_px, r_px "
            "(and x_m, y_m with --px-per-m). Pixel coordinates: x right, y down, integers at "
            "pixel centres; metres: y up from the centre of the bottom-left pixel."
        ),
    )
    p.add_argument("video", help="video file (.mp4, .avi, .mkv) or folder of numbered PNG/TIFF frames")
    p.add_argument("--out", required=True, help="tracks file to write (.csv or .parquet)")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate in frames/s (needed for a frame folder without video.json; "
                        "overrides the container's rate)")
    p.add_argument("--px-per-m", type=float, default=None,
                   help="image scale in px/m: adds x_m, y_m and fixes gravity in the motion model")
    p.add_argument("--mode", choices=("drop", "chamber"), default="drop",
                   help="drop: a few balls followed in windows (default); chamber: many balls per frame")
    p.add_argument("--r-min-px", type=float, default=3.0, help="smallest ball radius to look for, px (default 3)")
    p.add_argument("--r-max-px", type=float, default=80.0, help="largest ball radius to look for, px (default 80)")
    p.add_argument("--drum", default="auto",
                   help="chamber mode: drum interior circle as X,Y,R in px, 'auto' (default: found "
                        "from the rim) or 'none' (no mask)")
    p.add_argument("--ball-radius-px", type=float, default=None,
                   help="chamber mode: ball radius in px if known (default: estimated from the first frame)")
    p.add_argument("--dim-highlights", action="store_true",
                   help="chamber mode, front-lit: also take balls shown only by a dimmed highlight (in "
                        "shadow): recall up about half a point, centre RMS up 0.02-0.035 px")
    p.add_argument("--no-refine", action="store_true",
                   help="skip the sub-pixel disk fit (faster, centres good to about half a pixel)")
    p.add_argument("--downscale", type=int, default=2,
                   help="reduction factor of full-frame detection (default 2)")
    p.add_argument("--preview", default=None, help="also write an annotated preview video (.mp4 or .avi)")
    p.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    p.add_argument("--force", action="store_true", help="replace --out (and --preview) if it exists")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=_handler)


def _handler(args) -> int:
    import os
    from pathlib import Path

    from .track import track, write_tracks

    out = Path(args.out)
    if out.suffix.lower() not in (".csv", ".parquet"):
        raise ValueError(f"--out {out}: suffix must be .csv or .parquet")
    if out.exists() and not args.force:
        raise FileExistsError(f"--out {out}: exists; pass --force to replace it")
    if args.preview and os.path.exists(args.preview) and not args.force:
        raise FileExistsError(f"--preview {args.preview}: exists; pass --force to replace it")
    drum = args.drum
    if drum.lower() == "none":
        drum = None
    elif drum.lower() != "auto":
        try:
            drum = tuple(float(v) for v in drum.split(","))
        except ValueError:
            raise ValueError(f"--drum {args.drum}: give X,Y,R in px, 'auto' or 'none'") from None
    df = track(args.video, fps=args.fps, px_per_m=args.px_per_m, mode=args.mode, drum=drum,
               ball_radius_px=args.ball_radius_px, dim_highlights=args.dim_highlights,
               r_min_px=args.r_min_px, r_max_px=args.r_max_px, refine=not args.no_refine,
               downscale=args.downscale, preview=args.preview, max_frames=args.max_frames,
               progress=False if args.no_progress else None)
    write_tracks(df, out, force=args.force)
    n_p = df["particle"].nunique() if len(df) else 0
    print(f"ballmill track: {len(df)} detections, {n_p} tracks, "
          f"{df.attrs.get('fps')} fps ({df.attrs.get('fps_source')}) -> {out}")
    return 0
