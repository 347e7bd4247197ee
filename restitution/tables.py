"""Reading tracks tables and writing result tables (atomically).

Tracks files (design.md): CSV or Parquet with ``frame``, ``t_s``,
``particle``, ``x_px``, ``y_px``, ``r_px`` and optionally ``x_m``, ``y_m``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pandas as pd

TRACK_COLUMNS = ("frame", "particle")
TRACK_SUFFIXES = (".csv", ".parquet", ".pq")


def read_tracks(path):
    """Read one tracks file (``.csv`` or ``.parquet``) into a DataFrame.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the suffix is not one of ``.csv``, ``.parquet``, ``.pq``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"tracks file {str(path)!r}: not found")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return pd.read_csv(path)
    if suffix in (".parquet", ".pq"):
        return pd.read_parquet(path)
    raise ValueError(f"tracks file {str(path)!r}: suffix {suffix!r} not allowed; use .csv or .parquet")


def expand_track_paths(paths):
    """Files and folders -> list of tracks files.

    A folder gives every ``*track*.csv`` / ``*track*.parquet`` below it, sorted,
    except ``truth*`` files (the exact tracks a renderer writes beside a video).
    """
    out = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            # ground-truth tables written beside rendered samples are not measurements
            found = sorted(q for q in p.rglob("*") if q.suffix.lower() in TRACK_SUFFIXES
                           and "track" in q.name.lower() and not q.name.lower().startswith("truth"))
            if not found:
                raise FileNotFoundError(
                    f"TRACKS folder {str(p)!r}: holds no tracks files (*track*.csv or *track*.parquet)"
                )
            out.extend(found)
        else:
            out.append(p)
    return out


def atomic_write(path, write, suffix=""):
    """Call ``write(tmp_path)`` on a temporary file beside ``path``, then rename it to ``path``.

    An error (or an interrupt) leaves no partial file and an existing ``path`` untouched.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"output {path!r}: folder {folder!r} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix or os.path.splitext(path)[1], dir=folder)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def write_csv_atomic(df, path):
    """Write ``df`` to ``path`` as CSV, atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda tmp: df.to_csv(tmp, index=False), ".csv")
