"""Regenerate the shipped samples: ``python -m data_samples.samples.make [--out DIR]``.

The parameters below are the whole recipe; renders are deterministic, so the
same parameters and seed give the same files.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from . import HERE

_DROP = dict(radius_m=0.0025, px_per_m=3000.0, fps=1000.0, width_px=96, height_px=360,
             drop_height_m=0.08, duration_s=0.3, e_n=0.85, seed=1)

#: name -> (kind, keyword arguments of the render function)
SPECS = {
    "drop_backlit": ("drop", dict(_DROP, look="backlit", noise_sigma=0.0, video_format="png")),
    "drop_frontlit": ("drop", dict(_DROP, look="frontlit", vx_mps=0.03, omega0_radps=-20.0,
                                   e_t=0.5, reflection=True, noise_sigma=0.001,
                                   video_format="mkv")),
    "chamber": ("chamber", dict(n_balls=100, n_frames=20, fps=5000.0, width_px=400,
                                height_px=400, noise_sigma=0.002, video_format="png", seed=1)),
}


def make(name: str, out_root: Path = HERE):
    """Render the sample ``name`` into ``out_root / name`` (replacing it)."""
    from ..render import render_chamber, render_drop

    kind, kw = SPECS[name]
    out = Path(out_root) / name
    if kind == "drop":
        return render_drop(out, force=True, progress=False, **kw)
    from ..synthetic import chamber_tracks

    kw = dict(kw)
    tracks = chamber_tracks(kw.pop("n_balls"), kw.pop("n_frames"), kw["fps"], seed=kw["seed"])
    return render_chamber(out, tracks, force=True, progress=False, **kw)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m data_samples.samples.make",
                                description="Regenerate the shipped renderer samples.")
    p.add_argument("--out", default=str(HERE), help="folder to write the samples into "
                   "(default: the package's samples folder)")
    p.add_argument("names", nargs="*", default=list(SPECS), help="samples to make (default: all)")
    args = p.parse_args(argv)
    for name in args.names:
        if name not in SPECS:
            p.error(f"sample {name!r}: allowed are {', '.join(SPECS)}")
        res = make(name, Path(args.out))
        print(f"{name}: {res.truth['frame_count']} frames -> {res.video_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
