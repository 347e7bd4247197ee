"""Small shipped samples with exact ground truth, and where to find them.

Each sample is a render folder (video or frame folder, ``truth.json``,
``truth_tracks.csv``, ``video.json``) made by :mod:`data_samples.samples.make`
from the parameters in :data:`data_samples.samples.make.SPECS`; regenerate them
with ``python -m data_samples.samples.make``.

========================  ===========================================================
name                      what
========================  ===========================================================
``drop_backlit``          5 mm ball dropped 8 cm, backlit, 1000 fps, 0.3 s, PNG frames
``drop_frontlit``         the same drop, oblique and spinning, front-lit with the plate
                          reflection, FFV1 lossless ``video.mkv`` with mild noise
``chamber``               100 balls, 20 frames at 5000 fps through the end wall, PNG
========================  ===========================================================
"""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent
NAMES = ("drop_backlit", "drop_frontlit", "chamber")


def sample_path(name: str) -> Path:
    """Return the folder of the shipped sample ``name`` (one of :data:`NAMES`).

    Raises
    ------
    ValueError
        For an unknown name.
    FileNotFoundError
        If the sample has not been generated (run ``python -m data_samples.samples.make``).
    """
    if name not in NAMES:
        raise ValueError(f"sample {name!r}: allowed are {', '.join(NAMES)}")
    path = HERE / name
    if not (path / "truth.json").is_file():
        raise FileNotFoundError(f"sample {name!r} is missing at {path}; regenerate the samples "
                                f"with: python -m data_samples.samples.make")
    return path


def sample_video(name: str) -> Path:
    """Return the video file or frame folder of the shipped sample ``name``."""
    import json

    folder = sample_path(name)
    return folder / json.loads((folder / "truth.json").read_text())["video"]
