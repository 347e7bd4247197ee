"""ballmill: tracking — balls in drop-test and transparent-chamber videos, with sub-pixel centres.

Stages, one module each: :mod:`tracking.video` (readers), :mod:`tracking.detect`
(cheap candidates, plate line), :mod:`tracking.refine` (edge-blurred disk fit),
:mod:`tracking.link` (motion model and assignment), :mod:`tracking.drop` and
:mod:`tracking.chamber` (the two modes), :mod:`tracking.track` (the public
function and the tracks file), :mod:`tracking.preview` (annotated video).

>>> from tracking import track, write_tracks
>>> df = track("drop/frames", fps=2000, px_per_m=5000)     # doctest: +SKIP

The names below are imported on first use, so ``import tracking`` (and the
command line's help) stays fast.
"""

_EXPORTS = {
    "track": "tracking.track",
    "write_tracks": "tracking.track",
    "tracks_table": "tracking.track",
    "open_video": "tracking.video",
    "read_frames": "tracking.video",
    "fit_disks": "tracking.refine",
    "find_candidates": "tracking.detect",
    "find_plate_line": "tracking.detect",
    "estimate_roll": "tracking.drop",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'tracking' has no attribute {name!r}")
