"""An annotated preview video for a person to check the tracking by eye.

Each frame is drawn in colour with a circle at every tracked ball of that
frame (its fitted radius) and its particle id.  The file is written under a
temporary name and renamed when complete; ``abort`` removes it.  The preview
plays at 30 frames/s (high-speed footage at its real rate would be a blur).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

_COLOURS = [(0, 200, 255), (0, 255, 0), (255, 80, 80), (255, 0, 255), (255, 255, 0), (80, 80, 255)]


class PreviewWriter:
    """Write annotated frames to ``path`` (``.mp4`` or ``.avi``).

    Parameters
    ----------
    path : str or Path
    info : tracking.video.VideoInfo
        Size and bit depth of the frames.
    play_fps : float
        Playback rate of the preview [frames/s].
    """

    def __init__(self, path, info, play_fps: float = 30.0):
        import cv2

        self._cv2 = cv2
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in (".mp4", ".avi"):
            raise ValueError(f"--preview {self.path}: suffix must be .mp4 or .avi")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.stem}.part{suffix}")
        fourcc = cv2.VideoWriter_fourcc(*("mp4v" if suffix == ".mp4" else "MJPG"))
        self._w = cv2.VideoWriter(str(self._tmp), fourcc, play_fps, (info.width_px, info.height_px), True)
        if not self._w.isOpened():
            raise ValueError(f"--preview {self.path}: cannot open a video writer for it")
        self._shift = max(info.bit_depth - 8, 0)

    def write(self, frame: np.ndarray, index: int, tracks) -> None:
        """Draw the balls of ``tracks`` detected in frame ``index`` on ``frame`` and append it."""
        cv2 = self._cv2
        img = frame if frame.dtype == np.uint8 else np.minimum(frame >> self._shift, 255).astype(np.uint8)
        bgr = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        for t in tracks:
            if not t.frames or t.frames[-1] != index:
                continue
            c = _COLOURS[t.pid % len(_COLOURS)]
            x, y, r = t.x[-1], t.y[-1], t.r[-1]
            # shift=4: sub-pixel drawing with 1/16 px resolution
            cv2.circle(bgr, (int(round(x * 16)), int(round(y * 16))), int(round(r * 16)), c, 1,
                       cv2.LINE_AA, 4)
            cv2.putText(bgr, str(t.pid), (int(x + r + 2), int(y - r)), cv2.FONT_HERSHEY_SIMPLEX, 0.4, c,
                        1, cv2.LINE_AA)
        cv2.putText(bgr, f"frame {index}", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1,
                    cv2.LINE_AA)
        self._w.write(bgr)

    def close(self) -> None:
        """Finish the file and give it its final name."""
        self._w.release()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        """Stop and remove the partial file."""
        self._w.release()
        if self._tmp.exists():
            self._tmp.unlink()


__all__ = ["PreviewWriter"]
