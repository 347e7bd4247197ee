"""The public tracking function and the tracks file.

``track(video, ...)`` streams a video through the detector, the sub-pixel
fit and the linker of the chosen mode and returns the tracks table of
design.md: one row per detection (chamber mode adds the frames of bridged gaps
where the motion agrees, told apart by a last column ``filled``) with ``frame`` (int, 0-based), ``t_s``
(``frame / fps``, the middle of the exposure), ``particle`` (int, stable
along a track), ``x_px``, ``y_px``, ``r_px`` and, given ``px_per_m``, ``x_m``,
``y_m`` (``x_m = x_px / S``, ``y_m = (H - 1 - y_px) / S``: y up, origin at the
centre of the bottom-left pixel).  What was learnt on the way (plate line,
camera roll, gravity in the image, frame rate and where it came from) is in
``DataFrame.attrs``.

``write_tracks`` writes CSV or Parquet through a temporary name, so a file
that exists under the final name is complete.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

COLUMNS = ["frame", "t_s", "particle", "x_px", "y_px", "r_px"]
METRIC_COLUMNS = ["x_m", "y_m"]
MODES = ("drop", "chamber")
G_MPS2 = 9.81


def _progress(total, enabled, desc):
    from tqdm import tqdm

    if enabled is None:
        enabled = sys.stderr.isatty()
    return tqdm(total=total, desc=desc, unit="frame", disable=not enabled, file=sys.stderr,
                mininterval=0.5)


def _stream(reader, tracker, active, writer, total, progress, desc, max_frames):
    """Feed every frame to ``tracker.step`` (and the preview), with a progress bar."""
    with _progress(total, progress, desc) as bar:
        for i, frame in reader:
            if max_frames is not None and i >= max_frames:
                break
            tracker.step(frame, i)
            if writer is not None:
                writer.write(frame, i, active())
            bar.update(1)
            if max_frames is not None and i + 1 >= max_frames:
                break  # the reader is not asked for (and does not decode) one frame more


def tracks_table(tracks, fps: float, height_px: int, px_per_m: float | None = None,
                 filled_column: bool = False) -> pd.DataFrame:
    """Build the tracks table from linked tracks (renumbered 0.. in order of first appearance).

    With ``filled_column``, a last column ``filled`` (bool) tells the rows a track
    was given in a gap the linker bridged (:mod:`tracking.chamber_gaps`) from the
    detections (False).
    """
    rows_f, rows_p, rows_x, rows_y, rows_r, rows_filled = [], [], [], [], [], []
    order = sorted(tracks, key=lambda t: (t.frames[0], t.pid))
    for pid, t in enumerate(order):
        rows_f.extend(t.frames)
        rows_p.extend([pid] * len(t.frames))
        rows_x.extend(t.x)
        rows_y.extend(t.y)
        rows_r.extend(t.r)
        if filled_column:
            rows_filled.extend(t.filled_flags())
    df = pd.DataFrame({
        "frame": np.asarray(rows_f, dtype=np.int64),
        "t_s": np.asarray(rows_f, dtype=np.float64) / fps,
        "particle": np.asarray(rows_p, dtype=np.int64),
        "x_px": np.asarray(rows_x, dtype=np.float64),
        "y_px": np.asarray(rows_y, dtype=np.float64),
        "r_px": np.asarray(rows_r, dtype=np.float64),
    })
    if px_per_m:
        df["x_m"] = df["x_px"] / px_per_m
        df["y_m"] = (height_px - 1 - df["y_px"]) / px_per_m
    if filled_column:
        df["filled"] = np.asarray(rows_filled, dtype=bool)
    return df.sort_values(["frame", "particle"], kind="stable").reset_index(drop=True)


def track(video, *, fps: float | None = None, px_per_m: float | None = None, mode: str = "drop",
          r_min_px: float = 3.0, r_max_px: float = 80.0, max_balls: int | None = None,
          refine: bool = True, downscale: int = 2, inner_frac: float | None = None,
          plate_line="auto", drum="auto", ball_radius_px: float | None = None,
          window_scale: float = 2.5, min_length: int = 5, max_frames: int | None = None,
          dim_highlights: bool = False, preview: str | os.PathLike | None = None, progress: bool | None = None) -> pd.DataFrame:
    """Track balls in a video and return the tracks table.

    Parameters
    ----------
    video : str or Path
        ``.mp4``, ``.avi``, ``.mkv`` file or a folder of numbered PNG/TIFF frames.
    fps : float, optional
        Frame rate [1/s]; needed for frame folders without a ``video.json``
        sidecar; overrides sidecar and container.
    px_per_m : float, optional
        Image scale S [px/m]; adds ``x_m``, ``y_m`` and fixes gravity in the
        image for the motion model (``9.81 * S / fps**2`` px per frame squared).
    mode : {"drop", "chamber"}
        A few balls followed in windows around their predicted positions, or
        many balls detected in every frame and linked.
    r_min_px, r_max_px : float
        Range of ball radii to look for [px].
    max_balls : int, optional
        Drop mode: at most this many balls at once (default 4).
    refine : bool
        Sub-pixel fit of the disk model (off: the detector's coarse centres).
    downscale : int
        Reduction factor of full-frame detection.
    inner_frac : float, optional
        Inner edge of the fitted edge band as a fraction of the radius
        (default 0.5 for silhouettes, 0.6 for shaded balls).
    plate_line : "auto", None or (y0_px, slope)
        Drop mode: the plate's top edge ``y = y0 + slope * x``; "auto" finds it.
    ball_radius_px : float, optional
        Chamber mode: the balls' radius in the image [px] if known (else
        estimated from the first frame).
    window_scale : float
        Drop mode: half-size of the search window around a prediction, in
        ball radii (plus twice the ball's displacement per frame).
    drum : "auto", None or (x_px, y_px, r_px)
        Chamber mode: the drum's interior circle; "auto" (default) finds the rim.
    dim_highlights : bool
        Chamber mode, front-lit: also take the balls shown only by a dimmed
        highlight (balls in another's shadow, against the rim or in a heap).
        Recall rises by about half a point and the centre RMS by 0.02-0.035 px
        (those centres are about a pixel off); off by default.
    min_length : int
        Tracks with fewer detections are dropped as spurious.
    max_frames : int, optional
        Stop after this many frames.
    preview : path, optional
        Also write an annotated preview video (``.mp4`` or ``.avi``).
    progress : bool, optional
        Progress bar on stderr (default: only if stderr is a terminal).

    Returns
    -------
    pandas.DataFrame
        Columns ``frame, t_s, particle, x_px, y_px, r_px`` (and ``x_m, y_m``); in
        chamber mode a last column ``filled``: True on the rows of a track in the
        frames of a gap the linker bridged, where the motion on both sides of it
        agrees on the path (the ball passing in front of or behind another, in a
        heap), False on the detections;
        ``attrs`` has ``fps``, ``fps_source``, ``width_px``, ``height_px``,
        ``bit_depth``, ``mode`` and, in drop mode, ``plate_line_px`` and
        ``roll`` (or None), in chamber mode ``drum_px``.
    """
    from .video import open_video

    if mode not in MODES:
        raise ValueError(f"--mode {mode!r}: must be one of {', '.join(MODES)}")
    if px_per_m is not None and not (np.isfinite(px_per_m) and px_per_m > 0):
        raise ValueError(f"--px-per-m {px_per_m}: must be a positive scale in px/m")
    if not (0 < r_min_px < r_max_px):
        raise ValueError(f"radius range {r_min_px}..{r_max_px} px: need 0 < r_min_px < r_max_px")
    if drum not in ("auto", None):
        drum = tuple(float(v) for v in drum)
        if len(drum) != 3 or drum[2] <= 0:
            raise ValueError(f"--drum {drum}: give the interior circle as X,Y,R in px (R > 0)")
    if ball_radius_px is not None and not ball_radius_px > 0:
        raise ValueError(f"--ball-radius-px {ball_radius_px}: must be a positive radius in px")
    if downscale < 1:
        raise ValueError(f"downscale {downscale}: must be an integer >= 1")
    with open_video(video, fps=fps) as rd:
        info = rd.info
        accel = None
        if px_per_m:
            accel = (0.0, G_MPS2 * px_per_m / info.fps**2)
        total = info.n_frames if max_frames is None else min(max_frames, info.n_frames or max_frames)
        attrs = {"fps": info.fps, "fps_source": info.fps_source, "width_px": info.width_px,
                 "height_px": info.height_px, "bit_depth": info.bit_depth, "mode": mode,
                 "video": str(info.path)}
        writer = None
        if preview is not None:
            from .preview import PreviewWriter

            writer = PreviewWriter(preview, info)
        try:
            if mode == "drop":
                from .drop import DropTracker, estimate_roll

                tr = DropTracker(bit_depth=info.bit_depth, accel=accel, r_min_px=r_min_px,
                                 r_max_px=r_max_px, max_balls=max_balls or 4, refine=refine,
                                 downscale=downscale, plate_line=plate_line, window_scale=window_scale,
                                 inner_frac=inner_frac)
                rd.reuse_buffer = True  # the drop tracker copies the frames it keeps
                _stream(rd, tr, lambda: tr.active, writer, total, progress, "track drop", max_frames)
                tracks = tr.tracks(min_length=min_length)
                attrs["plate_line_px"] = None if tr.plate is None else list(tr.plate)
                attrs["roll"] = estimate_roll(tracks, info.fps)
            else:
                from .chamber import ChamberTracker

                tr = ChamberTracker(bit_depth=info.bit_depth, r_min_px=r_min_px, r_max_px=r_max_px,
                                    refine=refine, downscale=downscale, drum=drum, r_px=ball_radius_px,
                                    inner_frac=0.6 if inner_frac is None else inner_frac,
                                    dim_highlights=bool(dim_highlights))
                _stream(rd, tr, lambda: tr.linker.active, writer, total, progress, "track chamber",
                        max_frames)
                tracks = tr.tracks(min_length=min_length)
                attrs["drum_px"] = None if tr.drum is None else list(tr.drum)
        except BaseException:
            if writer is not None:
                writer.abort()
            raise
        if writer is not None:
            writer.close()
    df = tracks_table(tracks, info.fps, info.height_px, px_per_m, filled_column=(mode == "chamber"))
    if px_per_m:
        attrs["px_per_m"] = float(px_per_m)
    df.attrs.update(attrs)
    return df


def write_tracks(df: pd.DataFrame, path, *, force: bool = False) -> Path:
    """Write the tracks table to ``.csv`` or ``.parquet``, atomically.

    Raises ``FileExistsError`` if ``path`` exists and not ``force``;
    ``ValueError`` for another suffix.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise ValueError(f"--out {path}: suffix must be .csv or .parquet")
    if path.exists() and not force:
        raise FileExistsError(f"--out {path}: exists; pass --force to replace it")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    try:
        if suffix == ".csv":
            df.to_csv(tmp, index=False)
        else:
            df.to_parquet(tmp, index=False)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


__all__ = ["track", "write_tracks", "tracks_table", "COLUMNS", "METRIC_COLUMNS"]
