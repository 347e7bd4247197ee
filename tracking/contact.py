"""A shaded ball's radius from its bounces: at the impact the ball touches the plate.

Under an oblique light the side of a shiny ball turned away from the light can
be as dark as the wall behind it; that side is left out of the fit
(:mod:`tracking.rim`) and the radius held for the fit has to come from the
rest of the rim, where the shading model and the fading contrast trade the
radius against the centre.  The ball's radius is off by some hundredths of a
pixel then, and with it the centre, towards or away from the light, by about
as much (the fit keeps the lit edge where it is): on ray-traced footage with
the key light at 20 / 80 degrees the held radius is 10.06 / 9.93 px for a
10.00 px ball and the centres 0.06 px off.

The bounces measure what the image cannot: at the impact the ball's centre is
one radius from the plate.  The free flights before and after a bounce are
parabolas under the known acceleration; where they meet is the contact, and
its distance ``h`` from the plate line is the radius, seen through the same
biased centres.  With ``s = dc/dR`` the shift of the fitted centre per pixel of
held radius (measured on the track's own frames, :func:`radius_sensitivity`),
holding ``R + D`` instead of ``R`` moves the contact's distance by ``-D s.nu``
(``nu`` the unit normal of the plate line, pointing down into the plate), so the
held radius that agrees with the bounce is ``R + D`` with

    h - D s.nu = R + D,   D = (h - R) / (1 + s.nu),

and every centre fitted with the held radius moves by ``D s``
(:func:`correct_by_contact`).  This needs a plate line that is the contact line:
a level camera (a camera tilted down sees the plate's front edge below it, the
contact height then comes out far from the radius and the bounce is not used).
"""

from __future__ import annotations

import math

import numpy as np

#: Flight points used on either side of a bounce: at most this many frames from it ...
_SIDE_FRAMES = 25
#: ... only while the ball's rim is at least this fraction of its radius above the plate
#: (closer, the rim sectors near the plate are not fitted as in flight), ...
_CLEAR_FRAC = 0.5
#: ... and at least this many of them on each side.
_MIN_SIDE = 6
#: A bounce whose contact height differs from the held radius by more than this fraction of
#: it (+ _H_TOL_PX) is not a contact with the plate line (a tilted camera, a missed bounce).
_H_TOL_FRAC = 0.02
_H_TOL_PX = 0.1
#: 1 + s.nu must be at least this: a light from below would leave the contact unable to
#: tell the radius from the centre.
_MIN_GAIN = 0.5


def _normal(plate):
    """Unit normal of the plate line ``y = y0 + m x``, pointing down (+y) into the plate."""
    m = plate[1]
    n = math.hypot(1.0, m)
    return -m / n, 1.0 / n


def contact_heights(frames, x, y, plate, accel, r_px):
    """Distance of the centre from the plate line at each bounce's contact [px].

    Parameters
    ----------
    frames : array of int, shape (n,)
        Frame of each detection (increasing).
    x, y : arrays, shape (n,)
        Fitted centres [px].
    plate : (y0_px, slope)
        The plate line ``y = y0 + slope x``.
    accel : (ax, ay)
        Acceleration in the image [px/frame^2].
    r_px : float
        The ball's (held) radius [px]: which points are clear of the plate.

    Returns
    -------
    list of float
        One contact height per bounce with enough flight either side: the
        distance from the plate line where the free-flight parabolas of the
        flight before and after it meet.
    """
    f = np.asarray(frames, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    nx, ny = _normal(plate)
    # distance above the plate line (positive above it) and its acceleration
    h = -((x * nx + y * ny) - plate[0] * ny)
    a_h = -(accel[0] * nx + accel[1] * ny)
    out = []
    n = len(f)
    consecutive = np.diff(f) == 1
    clear = h - r_px > _CLEAR_FRAC * r_px
    # bounces: the frame nearest the plate, approaching before it and leaving after it
    bounces = [k for k in range(1, n - 1)
               if consecutive[k - 1] and consecutive[k] and not clear[k] and h[k] < h[k - 1] and h[k] < h[k + 1]]
    for q, k in enumerate(bounces):
        t_b = f[k]
        lo = max(_run_start(f, k), bounces[q - 1] + 1 if q > 0 else 0)
        hi = min(_run_end(f, k), bounces[q + 1] - 1 if q + 1 < len(bounces) else n - 1)
        idx = np.arange(lo, hi + 1)
        idx = idx[clear[idx] & (np.abs(f[idx] - t_b) < _SIDE_FRAMES)]
        # frame k itself may be on either side of the contact: on neither (it is not clear anyway)
        pre, post = idx[idx < k], idx[idx > k]
        if len(pre) < _MIN_SIDE or len(post) < _MIN_SIDE:
            continue
        fits = []
        for idx in (pre, post):
            t = f[idx] - t_b
            z = h[idx] - 0.5 * a_h * t * t
            fits.append(np.polyfit(t, z, 1))  # slope, intercept
        (b1, c1), (b2, c2) = fits
        if not (b1 < 0 < b2):
            continue
        t_c = (c2 - c1) / (b1 - b2)
        if not (-1.5 <= t_c <= 1.5):
            continue  # the flights do not meet at this bounce
        out.append(float(c1 + b1 * t_c + 0.5 * a_h * t_c * t_c))
    return out


def _run_start(f, k):
    j = k
    while j > 0 and f[j] - f[j - 1] == 1:
        j -= 1
    return j


def _run_end(f, k):
    j = k
    while j < len(f) - 1 and f[j + 1] - f[j] == 1:
        j += 1
    return j


def radius_correction(heights, r_held, sens, plate):
    """Change ``D`` of the held radius that makes it agree with the bounces [px], or None.

    Parameters
    ----------
    heights : list of float
        Contact heights (:func:`contact_heights`) [px].
    r_held : float
        The radius the centres were fitted with [px].
    sens : (sx, sy)
        Shift of the fitted centre per pixel of held radius (:func:`radius_sensitivity`).
    plate : (y0_px, slope)

    Returns
    -------
    float or None
        ``D = (h - R) / (1 + s.nu)`` averaged over the plausible bounces (contact height
        within ``2 % R + 0.1 px`` of the held radius); None if there is none, or if
        ``1 + s.nu`` is below 0.5.
    """
    nx, ny = _normal(plate)
    gain = 1.0 + sens[0] * nx + sens[1] * ny
    if not gain >= _MIN_GAIN:
        return None
    ok = [hh for hh in heights if abs(hh - r_held) <= _H_TOL_FRAC * r_held + _H_TOL_PX]
    if not ok:
        return None
    return float((np.mean(ok) - r_held) / gain)


__all__ = ["contact_heights", "radius_correction"]
