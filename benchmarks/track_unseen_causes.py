"""Diagnosis: what makes the drop tracker miss on the held-out 135 degree POV-Ray clip.

The clip ``frontlit-light135-s12`` of ``benchmarks/track_unseen.py`` (key light from the
upper right, seed 12, sideways launch) is rendered again with one thing changed at a time
(:func:`data_samples.povray_drop.render_povray_drop` options), the motion, noise and truth
being the same, and tracked as in that benchmark:

* ``fill-left``: the weak fill light on the left, opposite the key (as it is for every key
  light below 90 degrees);
* ``plate-unreflected``: the plate taken out of the ball's reflections (the fill where it was).

Per clip it prints the centre rms and bias and the bias by the gap between the ball and the
plate line (px): a bias that grows with the height above the plate cannot be caused by the
held radius and is not seen by the bounce check (:mod:`tracking.contact`), which works on the
frames near a bounce.  Renders go under ``--cache`` (default /tmp/ballmill_unseen) and are reused.
Usage::

    .venv/bin/python benchmarks/track_unseen_causes.py [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd
from track_unseen import CLIPS, SCENE, evaluate

BASE = "frontlit-light135-s12"
VARIANTS = {"": {}, "-fill-left": {"fill_side": "left"}, "-plate-unreflected": {"plate_reflected": False}}
GAPS_PX = (0.0, 40.0, 80.0, 1e9)


def render(cache: Path, suffix: str):
    from data_samples.povray_drop import render_povray_drop

    opts = {**SCENE, **CLIPS[BASE], **VARIANTS[suffix]}
    duration_s = (opts.pop("frames") - 1) / SCENE["fps"]
    out = cache / (BASE + suffix)
    if (out / "truth.json").exists():
        t = json.loads((out / "truth.json").read_text())
        if abs(t["duration_s"] - duration_s) < 1e-9:
            return out, t
    res = render_povray_drop(out, duration_s=duration_s, force=True, **opts)
    return out, res.truth


def bias_by_gap(folder: Path, truth: dict) -> list[tuple[int, float, float]]:
    """(detections, mean x error, mean y error) [px] per band of GAPS_PX between the ball's rim
    and the plate line."""
    from tracking.track import track

    df = track(folder / truth["video"], mode="drop", px_per_m=truth["px_per_m"], progress=False)
    m = df.merge(pd.read_csv(folder / "truth_tracks.csv"), on="frame", suffixes=("", "_t"))
    gap = truth["plate_y_px"] - m.y_px_t - m.r_px_t
    out = []
    for lo, hi in zip(GAPS_PX[:-1], GAPS_PX[1:]):
        k = (gap >= lo) & (gap < hi)
        out.append((int(k.sum()), float((m.x_px - m.x_px_t)[k].mean()), float((m.y_px - m.y_px_t)[k].mean())))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", type=Path, default=Path("/tmp/ballmill_unseen"), help="render folder")
    args = ap.parse_args(argv)
    bands = "  ".join(f"gap {lo:.0f}-{hi:.0f} px" if hi < 1e9 else f"gap > {lo:.0f} px"
                      for lo, hi in zip(GAPS_PX[:-1], GAPS_PX[1:])) + " (each: n, bias x, bias y)"
    print(f"{'clip':<40} {'rms px':>7} {'bias x':>7} {'bias y':>7}   {bands}")
    for suffix in VARIANTS:
        folder, truth = render(args.cache, suffix)
        r = evaluate(folder, truth)
        per = "   ".join(f"{n:3d} {bx:+.3f} {by:+.3f}" for n, bx, by in bias_by_gap(folder, truth))
        print(f"{BASE + suffix:<40} {r['rms_px']:7.4f} {r['bias_x_px']:+7.4f} {r['bias_y_px']:+7.4f}   {per}",
              flush=True)


if __name__ == "__main__":
    main()
