"""Static parts of a drop-test frame: backlight, plate band, vignetting, sensor noise.

Every image here is float64 in [0, 1] of full scale, shape (H, W), pixel
centres at integer coordinates (x right, y down). The plate is the half plane
below a straight line given by a point and a unit direction in pixels; its
edge is anti-aliased with a one-pixel linear ramp in the signed distance.
"""

from __future__ import annotations

import numpy as np

#: Light and shading of a polished steel ball lit from the upper left front:
#: direction (x right, y up, z towards the camera), ambient, diffuse, specular
#: gain and exponent (see raster.sphere_window).
FRONT_LIGHT = np.array([-0.45, 0.55, 0.70, 0.10, 0.38, 0.95, 40.0])
#: Fraction of the backlight that passes the (opaque, slightly scattering) ball.
BALL_TRANSMISSION = 0.06
#: Fraction of the backlight seen through the (opaque) plate band.
PLATE_TRANSMISSION = 0.14


def plate_distance_px(width_px: int, height_px: int, point_px, dir_px) -> np.ndarray:
    """Signed distance (px) of every pixel centre to the plate line, positive inside the plate.

    Parameters
    ----------
    point_px : (2,) float
        A point of the plate surface line (px).
    dir_px : (2,) float
        Unit direction of the line (px, pointing to +x for a level plate).

    Returns
    -------
    ndarray, shape (H, W)
    """
    yy, xx = np.mgrid[0:height_px, 0:width_px].astype(float)
    # normal pointing into the plate (downwards in the image for a level plate)
    nx, ny = -dir_px[1], dir_px[0]
    return (xx - point_px[0]) * nx + (yy - point_px[1]) * ny


def _smooth_field(width_px: int, height_px: int, rng: np.random.Generator, n_modes: int = 6):
    """A smooth random field in [-1, 1] made of a few long-wavelength cosines."""
    yy, xx = np.mgrid[0:height_px, 0:width_px].astype(float)
    size = float(max(width_px, height_px))
    f = np.zeros((height_px, width_px))
    for _ in range(n_modes):
        k = rng.uniform(0.3, 2.0) * 2 * np.pi / size
        ang = rng.uniform(0, 2 * np.pi)
        f += rng.uniform(0.5, 1.0) * np.cos(k * (xx * np.cos(ang) + yy * np.sin(ang))
                                            + rng.uniform(0, 2 * np.pi))
    m = np.abs(f).max()
    return f / m if m > 0 else f


def vignette_gain(width_px: int, height_px: int, strength: float) -> np.ndarray:
    """Multiplicative fall-off ``1 - strength * (r / r_corner)**2`` from the image centre."""
    yy, xx = np.mgrid[0:height_px, 0:width_px].astype(float)
    cx, cy = (width_px - 1) / 2, (height_px - 1) / 2
    r2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / (cx * cx + cy * cy)
    return 1.0 - strength * r2


def drop_background(look: str, width_px: int, height_px: int, point_px, dir_px, *,
                    unevenness: float, vignette: float, rng: np.random.Generator):
    """Return the static frame and the plate coverage of a drop test.

    Returns
    -------
    background : ndarray, shape (H, W)
        Frame without the ball (including vignetting), in [0, 1].
    light : ndarray, shape (H, W)
        What lies behind/around the ball before the plate is drawn: the
        backlight (backlit) or the surroundings (front-lit), vignetted.
    plate : ndarray, shape (H, W)
        Fraction of each pixel covered by the plate band.
    """
    d = plate_distance_px(width_px, height_px, point_px, dir_px)
    plate = np.clip(d + 0.5, 0.0, 1.0)
    gain = vignette_gain(width_px, height_px, vignette)
    field = _smooth_field(width_px, height_px, rng) if unevenness > 0 else 0.0
    if look == "backlit":
        light = 0.82 * (1.0 + unevenness * field) * gain
        bg = light * (1.0 - (1.0 - PLATE_TRANSMISSION) * plate)
    else:
        yy = np.mgrid[0:height_px, 0:width_px][0].astype(float)
        light = (0.16 + 0.06 * yy / max(height_px - 1, 1)) * (1.0 + unevenness * field) * gain
        # polished plate: mid grey with faint grinding streaks along the plate
        along = np.mgrid[0:height_px, 0:width_px].astype(float)
        s = along[1] * dir_px[0] + along[0] * dir_px[1]
        streaks = 0.015 * np.sin(s * 0.37 + 1.3) * np.sin(d * 1.9)
        plate_lum = (0.40 + streaks) * gain
        bg = light * (1.0 - plate) + plate_lum * plate
    return np.clip(bg, 0.0, 1.0), light, plate


def add_noise(frame: np.ndarray, rng: np.random.Generator, sigma: float,
              full_well_e: float | None) -> np.ndarray:
    """Add shot noise (Poisson in electrons, if ``full_well_e``) and Gaussian read noise.

    Parameters
    ----------
    frame : ndarray, float in [0, 1]
    sigma : float
        Standard deviation of the Gaussian noise, as a fraction of full scale.
    full_well_e : float or None
        Electrons at full scale; None disables shot noise.
    """
    out = frame
    if full_well_e:
        out = rng.poisson(np.clip(out, 0, None) * full_well_e) / float(full_well_e)
    if sigma > 0:
        out = out + rng.normal(0.0, sigma, size=out.shape)
    return out
