"""``ballmill restitution``: impacts, e_n(v) table and curve from tracked drop tests (light at import)."""

from __future__ import annotations


def register(subparsers) -> None:
    """Add the ``restitution`` subcommand."""
    p = subparsers.add_parser(
        "restitution",
        help="restitution coefficients from tracked drop tests: impacts table, e_n(v) curve, plot",
        description=(
            "Split each track into free flights between impacts, fit them with parabolas under "
            "gravity (direction fitted, magnitude checked against --g), find each impact where "
            "consecutive flights cross the contact line, and write one row per impact: particle, "
            "t_impact_s, v_in_mps, v_out_mps, e_n, e_n_err (1 sigma), vt_in_mps, vt_out_mps, then "
            "e_t (assuming no spin in a track's first flight), errors and diagnostics. Optionally "
            "fit e_n(v) laws (constant, power, viscoelastic, Thornton), choose one by BIC/AIC and "
            "write it as a curve file that 'ballmill simulate' accepts for e_n."
        ),
    )
    p.add_argument("tracks", nargs="+", metavar="TRACKS",
                   help="tracks files (.csv or .parquet, one per video) or folders of *track* files")
    p.add_argument("--fps", type=float, required=True, help="frame rate of the videos, frames/s")
    p.add_argument("--px-per-m", type=float, required=True, help="image scale, px/m")
    p.add_argument("--out", required=True, help="impacts table to write (.csv)")
    p.add_argument("--curve", default=None, help="also write the chosen e_n(v) law as a curve file (.json)")
    p.add_argument("--table", default=None, help="also write the e_n(v) table binned by impact speed (.csv)")
    p.add_argument("--plot", default=None, help="also write a figure of e_n against v with fits and residuals (.png)")
    p.add_argument("--models", default="constant,power,viscoelastic,thornton,thornton+e_el",
                   help="comma-separated laws to fit (also: exponential); default: %(default)s")
    p.add_argument("--criterion", choices=("bic", "aic"), default="bic",
                   help="information criterion that chooses the law (default bic)")
    p.add_argument("--g", type=float, default=9.81, dest="g_mps2", help="gravity, m/s^2 (default 9.81)")
    p.add_argument("--gravity", choices=("fixed", "fitted"), default="fixed",
                   help="fit flights with --g (default) or with the gravity fitted to the flights")
    p.add_argument("--g-tolerance", type=float, default=0.03,
                   help="largest relative difference of fitted and given gravity before fps or px/m "
                        "is declared wrong (default 0.03)")
    p.add_argument("--guard-intervals", type=float, default=1.0,
                   help="frames closer to an impact than this many frame intervals are not used (default 1)")
    p.add_argument("--exposure-s", type=float, default=None,
                   help="exposure time, s: frames whose exposure straddles an impact are not used")
    p.add_argument("--min-points", type=int, default=5, help="fewest frames a flight needs (default 5)")
    p.add_argument("--centre-sys-px", type=float, default=0.0,
                   help="systematic centre error of the tracker that does not average out, px "
                        "(added to e_n_err; default 0)")
    p.add_argument("--centre-bias-gradient", type=float, default=None,
                   help="change of the tracker's centre bias per unit of travel in the image, px per px "
                        "(tilts each flight by this fraction of its mean velocity; added to e_n_err; "
                        "default: measured per flight from its curvature, plus a floor of 1e-4; "
                        "0 leaves it out)")
    p.add_argument("--force", action="store_true", help="replace outputs that exist")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=_handler)


def _handler(args) -> int:
    from restitution.run import restitution_files

    models = tuple(m.strip() for m in args.models.split(",") if m.strip())
    if not models:
        raise ValueError(f"--models {args.models!r}: give at least one law, e.g. constant,viscoelastic")
    res = restitution_files(
        args.tracks, args.fps, args.px_per_m, args.out, curve=args.curve, plot=args.plot,
        table=args.table, models=models, criterion=args.criterion, force=args.force,
        g_mps2=args.g_mps2, gravity=args.gravity, g_tolerance=args.g_tolerance,
        guard_intervals=args.guard_intervals, exposure_s=args.exposure_s,
        min_points=args.min_points, centre_sys_px=args.centre_sys_px,
        centre_bias_gradient=args.centre_bias_gradient,
        progress=False if args.no_progress else None,
    )
    imp = res["impacts"]
    print(f"ballmill restitution: {len(imp)} impacts from {imp['source'].nunique()} tracks file(s) -> {res['out']}")
    fit = res["fit"]
    if fit is not None:
        f = next(x for x in fit.fits if x.label == fit.chosen)
        pars = ", ".join(f"{k} = {v:.5g} +- {f.param_err.get(k, float('nan')):.2g}" for k, v in f.params.items())
        print(f"  chosen law ({fit.criterion.upper()}): {fit.chosen}: {pars}")
    for key in ("curve", "table", "plot"):
        if key in res:
            print(f"  {key:<6s} {res[key]}")
    return 0
