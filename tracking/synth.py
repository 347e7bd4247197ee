"""Small synthetic ball images with exact truth, for tests and benchmarks.

Independent of the project's renderer on purpose: the tracker is checked on
footage made in a different way too (other edge profiles, shading, highlights,
noise), so it is not tuned to one image generator.

Each ball is drawn by supersampling (``ss`` x ``ss`` samples per pixel, pixel
centres at integer coordinates, see design.md), so the intensity a pixel gets
is the area-weighted mean over the pixel.
"""

from __future__ import annotations

import numpy as np


def ball_layer(shape, balls, *, ss: int = 8, highlight: float = 0.0, highlight_offset=(-0.35, -0.35),
               highlight_size: float = 0.18, rim_dark: float = 0.0, blur_px: float = 0.0,
               motion_px=(0.0, 0.0), n_motion: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Coverage and shading of balls on an image.

    Parameters
    ----------
    shape : (H, W)
        Image size [px].
    balls : array, shape (n, 3)
        ``x_px, y_px, r_px`` of each ball (later balls are in front).
    ss : int
        Supersampling factor per axis.
    highlight : float
        Peak brightness of a Gaussian specular highlight (0 = none) at
        ``highlight_offset`` (fractions of r) with width ``highlight_size * r``.
    rim_dark : float
        Shading: brightness falls by this fraction from centre to rim (limb
        darkening of a shiny sphere, ``1 - rim_dark * (d / r)^2``).
    blur_px : float
        Extra Gaussian blur of the result [px] (defocus).
    motion_px : (dx, dy)
        Displacement during the exposure [px]; the ball position is the
        middle of the exposure.
    n_motion : int
        Samples along the exposure.

    Returns
    -------
    cover : ndarray (H, W) float64 in [0, 1]
        Fraction of each pixel covered by a ball.
    shade : ndarray (H, W) float64
        Coverage-weighted ball brightness factor (1 = flat) plus highlight.
    """
    h, w = shape
    cover = np.zeros((h, w))
    shade = np.zeros((h, w))
    off = (np.arange(ss) + 0.5) / ss - 0.5
    balls = np.atleast_2d(np.asarray(balls, dtype=float))
    steps = np.linspace(-0.5, 0.5, n_motion) if n_motion > 1 else np.zeros(1)
    for bx, by, br in balls:
        for st in steps:
            cx = bx + st * motion_px[0]
            cy = by + st * motion_px[1]
            x0 = max(0, int(np.floor(cx - br - 2)))
            x1 = min(w, int(np.ceil(cx + br + 3)))
            y0 = max(0, int(np.floor(cy - br - 2)))
            y1 = min(h, int(np.ceil(cy + br + 3)))
            if x1 <= x0 or y1 <= y0:
                continue
            xs = (np.arange(x0, x1)[:, None] + off[None, :]).ravel()
            ys = (np.arange(y0, y1)[:, None] + off[None, :]).ravel()
            X, Y = np.meshgrid(xs, ys)
            d2 = ((X - cx) ** 2 + (Y - cy) ** 2) / br**2
            inside = d2 <= 1.0
            sh = 1.0 - rim_dark * d2
            if highlight:
                hx = cx + highlight_offset[0] * br
                hy = cy + highlight_offset[1] * br
                sh = sh + highlight * np.exp(-((X - hx) ** 2 + (Y - hy) ** 2) / (2 * (highlight_size * br) ** 2))
            c = inside.reshape(y1 - y0, ss, x1 - x0, ss).mean(axis=(1, 3)) / len(steps)
            s = (inside * sh).reshape(y1 - y0, ss, x1 - x0, ss).mean(axis=(1, 3)) / len(steps)
            # later balls occlude earlier ones
            cover[y0:y1, x0:x1] = cover[y0:y1, x0:x1] * (1 - c) + c
            shade[y0:y1, x0:x1] = shade[y0:y1, x0:x1] * (1 - c) + s
    if blur_px > 0:
        import cv2

        cover = cv2.GaussianBlur(cover, (0, 0), blur_px)
        shade = cv2.GaussianBlur(shade, (0, 0), blur_px)
    return cover, shade


def ball_image(shape, balls, *, background=0.8, ball_level=0.15, gradient=(0.0, 0.0), noise_sigma=0.0,
               rng=None, bits: int = 8, **layer_kw) -> np.ndarray:
    """An image of balls on a (possibly uneven) background, quantised to ``bits``.

    ``background`` and ``ball_level`` are fractions of full scale; ``gradient``
    adds a linear light ramp [full scale per px] in x and y; ``noise_sigma``
    is Gaussian noise [full scale].  Returns uint8 (bits 8) or uint16.
    """
    h, w = shape
    cover, shade = ball_layer(shape, balls, **layer_kw)
    yy, xx = np.mgrid[0:h, 0:w]
    bg = background + gradient[0] * (xx - w / 2) + gradient[1] * (yy - h / 2)
    img = bg * (1 - cover) + ball_level * shade
    if noise_sigma:
        rng = rng if rng is not None else np.random.default_rng(0)
        img = img + rng.normal(0.0, noise_sigma, img.shape)
    full = 2**bits - 1
    q = np.clip(np.round(img * full), 0, full)
    return q.astype(np.uint8 if bits == 8 else np.uint16)


__all__ = ["ball_layer", "ball_image"]
