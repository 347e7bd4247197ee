"""Running POV-Ray on a scene file and streaming its frames into a video sink.

Shared by the ray-traced drop (:mod:`data_samples.povray_drop`) and chamber
(:mod:`data_samples.povray_chamber`) renderers: both write one animated scene file,
let ``povray`` trace every frame into a temporary folder, then add read noise and
quantise each frame on its way to the :class:`data_samples.output.FrameSink`.
"""
from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .looks import add_noise
from .output import quantize


def povray_frames_to_sink(text: str, width_px: int, height_px: int, n_frames: int, options: list[str],
                          sink, rng: np.random.Generator, noise_sigma: float, bar) -> None:
    """Trace an animated POV-Ray scene and write its frames, with read noise, to ``sink``.

    Parameters
    ----------
    text : str
        The scene file; its animation clock runs over frames 0 .. ``n_frames - 1``.
    width_px, height_px : int
        Frame size (px).
    n_frames : int
        Frames to trace (>= 1; a single frame is traced without the animation options).
    options : list of str
        Extra ``povray`` options (anti-aliasing, threads).
    sink : FrameSink
        Receives each frame, quantised to 8 bits.
    rng : numpy.random.Generator
        Source of the Gaussian read noise.
    noise_sigma : float
        Read noise, fraction of full scale (>= 0).
    bar : progress bar
        Advanced by one per frame written.

    Raises
    ------
    OSError
        When ``povray`` fails or leaves a frame missing or of the wrong size.
    """
    import cv2

    W, H = width_px, height_px
    with tempfile.TemporaryDirectory(prefix="pov_") as work:
        work = Path(work)
        (work / "scene.pov").write_text(text)
        cmd = ["povray", "+Iscene.pov", "+Oimg.png", f"+W{W}", f"+H{H}", "-D", "+FN", "Display=off",
               *options, "-GA", "+GF", "Verbose=off", "File_Gamma=1.0"]
        if n_frames > 1:
            cmd += ["+KFI0", f"+KFF{n_frames - 1}"]
        proc = subprocess.Popen(cmd, cwd=work, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        _, err = proc.communicate()
        if proc.returncode != 0:
            raise OSError(f"povray failed (exit {proc.returncode}): {err.strip()[-600:]}")
        digits = len(str(n_frames - 1))
        for k in range(n_frames):
            name = "img.png" if n_frames == 1 else f"img{k:0{digits}d}.png"
            img = cv2.imread(str(work / name), cv2.IMREAD_GRAYSCALE)
            if img is None or img.shape != (H, W):
                raise OSError(f"povray wrote no readable frame {k}")
            sink.write(quantize(add_noise(img.astype(np.float64) / 255.0, rng, noise_sigma, None), 8))
            bar.update(1)
