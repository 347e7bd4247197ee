"""The ``ballmill`` command line: one subcommand per capability.

Each package that offers a subcommand has a light ``<package>/cli.py`` (listed in
``CLI_MODULES``) with a
``register(subparsers)`` function that adds its parser and sets
``func=handler`` (``handler(args) -> int``). Handlers are thin: they call the
package's public Python function, which a notebook user can call directly.
Heavy imports (numba, OpenCV, rerun) happen inside the handlers, so that
``ballmill --help`` stays fast.

Errors a user can act on (a bad option value, a missing file, an output that
already exists) are raised as ``ValueError`` or ``OSError`` by the public
functions; the command line prints them as one line and exits with status 2.
Set ``BALLMILL_DEBUG=1`` to see the full traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

__version__ = "0.1.0"

#: Modules that contribute subcommands, in help order.
CLI_MODULES = (
    "data_samples.cli",
    "tracking.cli",
    "restitution.cli",
    "simulator.cli",
    "simulator.sweep_cli",
    "simulator.experiments_cli",
    "compare.cli",
    "compare.calibrate_cli",
)


def _load_cli_modules():
    modules = []
    for name in CLI_MODULES:
        try:
            modules.append(importlib.import_module(name))
        except ModuleNotFoundError as exc:  # a package without subcommands yet
            if exc.name in (name, name.rsplit(".", 1)[0]):
                continue
            raise
    return modules


def build_parser() -> argparse.ArgumentParser:
    """Return the ``ballmill`` argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="ballmill",
        description=(
            "Measure and simulate the motion of grinding balls in high-energy ball mills: "
            "track balls in high-speed video, turn drop tests into restitution curves, "
            "run event-driven mill simulations and compare them with experiment. "
            "All quantities are SI (m, s, kg, rad) unless an option says px."
        ),
    )
    parser.add_argument("--version", action="version", version=f"ballmill {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _load_cli_modules():
        module.register(sub)
    demo_p = sub.add_parser(
        "demo",
        help="run the whole chain on the toolkit's own samples and say where the results went",
        description=(
            "Run the toolkit end to end on samples it makes itself and print where every "
            "output went: drop-test videos -> tracks -> restitution curve -> rotor-mill simulations "
            "with that curve -> one run rendered as a chamber video and tracked as the "
            "'experiment' -> comparison report and rerun recording."
        ),
    )
    demo_p.add_argument(
        "--out", default="demo_output", help="output folder (default: ./demo_output)"
    )
    demo_p.add_argument(
        "--force", action="store_true", help="replace the output folder if it exists"
    )
    demo_p.add_argument(
        "--balls", type=int, default=300, help="balls in the simulated mill (default 300)"
    )
    demo_p.add_argument(
        "--duration-s", type=float, default=0.25, help="simulated time of each mill run, s (default 0.25)"
    )
    demo_p.add_argument("--quiet", action="store_true", help="no progress bars")
    demo_p.set_defaults(func=_demo_cli)
    return parser


def demo(out_dir: str = "demo_output", force: bool = False, **options) -> dict:
    """Run the whole chain on the toolkit's own samples; see :func:`compare.demo.demo`."""
    from compare.demo import demo as _demo

    return _demo(out_dir, force=force, **options)


def _demo_cli(args) -> int:
    if args.balls < 1:
        raise ValueError(f"--balls = {args.balls}: must be >= 1")
    if not args.duration_s > 0:
        raise ValueError(f"--duration-s = {args.duration_s}: must be > 0 s")
    products = demo(args.out, force=args.force, n_balls=args.balls, duration_s=args.duration_s,
                    progress=False if args.quiet else None)
    print("ballmill demo wrote:")
    for name, path in products.items():
        print(f"  {name:<17s} {path}")
    print("Open the report in a Markdown viewer and the recording with: rerun "
          f"{products['recording']}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ballmill`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as exc:
        if os.environ.get("BALLMILL_DEBUG"):
            raise
        print(f"ballmill {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ballmill {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
