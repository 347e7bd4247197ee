"""What a render returns, and the progress bar every render shows."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class RenderResult:
    """Where a render went.

    Attributes
    ----------
    out_dir : Path
        The render folder.
    video_path : Path
        Video file, or the folder of numbered frames.
    truth_path : Path
        ``truth.json``.
    truth_tracks_path : Path
        ``truth_tracks.csv``.
    truth : dict
        Content of ``truth.json``.
    """

    out_dir: Path
    video_path: Path
    truth_path: Path
    truth_tracks_path: Path
    truth: dict


def progress_bar(total: int, progress, desc: str):
    """A tqdm bar on stderr; ``progress`` None means: only when stderr is a terminal."""
    from tqdm import tqdm

    enabled = sys.stderr.isatty() if progress is None else bool(progress)
    return tqdm(total=total, desc=desc, unit="frame", file=sys.stderr, disable=not enabled,
                leave=False)
