"""``ballmill simulate``: run a scene file and write a run folder (light at import)."""

from __future__ import annotations

import os


def register(subparsers):
    """Add the ``simulate`` subcommand."""
    p = subparsers.add_parser(
        "simulate",
        help="run an event-driven hard-sphere simulation of a scene (box, drop test, mill)",
        description=(
            "Run an event-driven simulation of SCENE (a TOML file: [scene] type = box | drop | mill) "
            "and write the run folder: summary.json (collisions, events, energy ledger, overlap, "
            "pressure), timeseries.csv, histograms.parquet, optional trajectories.parquet and events.parquet; "
            "with --povray also RUN/povray/ (one POV-Ray scene file per chosen frame, mill scenes only)."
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
    p.add_argument("--povray", action="store_true",
                   help="also write POV-Ray scene files (drum, rotor at its angle, balls coloured by speed) "
                        "to RUN/povray/, one per frame of --povray-times; `povray RUN/povray/animation.ini` "
                        "renders them all")
    p.add_argument("--povray-times", default=None, metavar="T1,T2,...",
                   help="simulated times in s of the exported frames (recorded in addition to the scene's "
                        "[output] frames); default: the scene's recorded frames, or the end of the run if it "
                        "records none")
    p.add_argument("--povray-camera", default="end", choices=("end", "oblique"),
                   help="'end': on the drum axis looking through the transparent end wall; 'oblique': the "
                        "whole drum from above the window side")
    p.add_argument("--povray-size", default="640x480", metavar="WxH",
                   help="image size of the POV-Ray frames in px (default 640x480)")
    p.set_defaults(func=_handler)


def parse_times(text, duration_s, option="--povray-times"):
    """``"0.1,0.2"`` -> ``[0.1, 0.2]`` (s), each within [0, ``duration_s``]; errors name ``option``."""
    import math

    times = []
    for part in str(text).split(","):
        part = part.strip()
        try:
            t = float(part)
        except ValueError:
            raise ValueError(f"{option} = {text!r}: {part!r} is not a number; give times in s, "
                             "comma-separated, e.g. 0.1,0.2") from None
        if not math.isfinite(t) or t < 0.0 or t > duration_s * (1 + 1e-12):
            raise ValueError(f"{option} = {text!r}: {part} s is outside the run, [0, {duration_s:g}] s")
        times.append(t)
    if not times:
        raise ValueError(f"{option} = {text!r}: give at least one time in s")
    return times


def parse_size(text, option="--povray-size"):
    """``"640x480"`` -> ``(640, 480)`` px."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise ValueError(f"{option} = {text!r}: must be WIDTHxHEIGHT in px, e.g. 640x480") from None
    if not (1 <= w <= 20000 and 1 <= h <= 20000):
        raise ValueError(f"{option} = {text!r}: width and height must be within [1, 20000] px")
    return w, h


def simulate_with_povray(scene, out_dir, *, times_s=None, camera="end", size_px=(640, 480),
                         duration_s=None, overrides=None, progress=None, force=False):
    """Run a mill scene and export POV-Ray scene files of chosen frames to ``out_dir/povray``.

    Parameters
    ----------
    scene : str or dict
        Scene file or its content (must be a mill scene).
    out_dir : str or os.PathLike
        Run folder to write.
    times_s : str or sequence of float, optional
        Simulated times (s) of the exported frames; they are recorded in addition to the scene's
        ``[output]`` frames. Default: every recorded frame, or the end of the run if none is recorded.
    camera : {"end", "oblique"}
        Camera of :func:`simulator.povray.export_povray`.
    size_px : (int, int)
        Image width and height, px.
    duration_s, overrides, progress, force
        As :func:`simulator.driver.simulate`.

    Returns
    -------
    (simulator.driver.RunResult, list of str)
        The run and the paths of the POV-Ray files (frames, then ``animation.pov`` and ``.ini``).
    """
    import numpy as np
    import pandas as pd

    from simulator.driver import simulate
    from simulator.povray import export_run
    from simulator.scene import load_scene

    sc = load_scene(scene, overrides)
    if sc.type != "mill":
        raise ValueError(f"--povray: scene type {sc.type!r}; POV-Ray export needs a mill scene")
    if duration_s is not None:
        from simulator.scene import _number

        sc.config["scene"]["duration_s"] = _number("", "--duration", duration_s, 0.0, lo_open=True, unit="s")
    dur = sc.duration_s
    o = sc.config["output"]
    if isinstance(times_s, str):
        times_s = parse_times(times_s, dur)
    elif times_s is not None:
        times_s = parse_times(",".join(repr(float(t)) for t in times_s), dur)
    elif not o["frame_times_s"] and not o["frame_interval_s"]:
        times_s = [float(dur)]
    if times_s is not None:
        o["frame_times_s"] = sorted(set(list(o["frame_times_s"]) + list(times_s)))
    res = simulate(sc, out_dir, progress=progress, force=force)
    traj = pd.read_parquet(os.path.join(res.out_dir, "trajectories.parquet"), columns=["frame", "t_s"])
    ft = traj.drop_duplicates("frame")
    if times_s is None:
        frames = [int(f) for f in ft["frame"]]
    else:
        frames = []
        for t in times_s:
            k = int(np.argmin(np.abs(ft["t_s"].to_numpy() - t)))
            frames.append(int(ft["frame"].iloc[k]))
    paths = export_run(res.out_dir, os.path.join(res.out_dir, "povray"), frames=frames, camera=camera,
                       width_px=size_px[0], height_px=size_px[1])
    return res, paths


def _handler(args) -> int:
    from simulator.driver import simulate

    progress = False if args.no_progress else None
    pov = None
    if args.povray:
        size = parse_size(args.povray_size)
        res, pov = simulate_with_povray(args.scene, args.out, times_s=args.povray_times,
                                        camera=args.povray_camera, size_px=size, duration_s=args.duration,
                                        overrides=args.overrides, progress=progress, force=args.force)
    else:
        if args.povray_times is not None:
            raise ValueError(f"--povray-times = {args.povray_times!r}: only with --povray")
        res = simulate(args.scene, args.out, duration_s=args.duration, overrides=args.overrides,
                       progress=progress, force=args.force)
    s = res.summary
    coll = sum(s["collisions"].values())
    print(f"simulated {s['sim_time_s']:g} s: {coll} collisions, {s['events_processed']} events in "
          f"{s['wall_time_s']:.2f} s wall (+{s['compile_time_s']:.2f} s compile); "
          f"energy residual {s['energy']['balance_residual_rel']:.2e} of the start")
    print(f"run folder: {res.out_dir}")
    if pov is not None:
        print(f"POV-Ray: {len(pov) - 2} frame file(s) in {os.path.join(res.out_dir, 'povray')} "
              f"(render with: povray animation.ini, from that folder)")
    return 0
