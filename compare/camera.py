"""The chamber camera: simulator coordinates (m) to image pixels and back, and its fit from a frame.

The chamber is filmed along the drum axis through the transparent end wall. Sim frame
(physics.md section 0): drum axis x, gravity -z, transparent wall at ``x = wall_x_m`` (+L/2); the
camera looks along -x, image right is +y and image up is +z. With scale ``S`` (px/m at the wall
plane), image centre ``(cx, cy)`` (where the drum axis appears) and roll ``r`` (the angle, counter-
clockwise as seen in the image with y up, by which the sim +y axis appears turned from image right):

    right = y cos r - z sin r,   up = y sin r + z cos r
    orthographic:  x_px = cx + S * right,  y_px = cy - S * up
    perspective (pinhole on the drum axis, ``distance_m`` in front of the wall):
                   S(x) = S * distance_m / (wall_x_m + distance_m - x)

Pixels follow design.md: x right, y down, integer values at pixel centres, origin at the centre of
the top-left pixel. At the wall plane both models agree, so a rim circle fitted in an image gives
``S = rim radius in px / drum radius in m`` either way.

:func:`fit_camera_from_image` finds the drum rim (the edge between the lit chamber and the dark
outside) with sub-pixel edge positions along rays and a robust circle fit, and the rotor hub
(the dark disk at the centre) the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

__all__ = ["CameraFit", "ChamberCamera", "fit_camera_from_image"]


@dataclass(frozen=True)
class ChamberCamera:
    """Axial camera model of the mill chamber.

    Attributes
    ----------
    px_per_m : float
        Scale ``S`` at the transparent wall plane, px/m.
    cx_px, cy_px : float
        Image position of the drum axis, px.
    wall_x_m : float
        x of the transparent end wall in the sim frame, m (``+drum_length / 2``).
    roll_rad : float
        Camera roll, rad (see the module docstring).
    distance_m : float or None
        Distance of a pinhole camera in front of the wall, m; None for orthographic.
    width_px, height_px : int or None
        Image size, px, if known (used by :meth:`in_image`).
    """

    px_per_m: float
    cx_px: float
    cy_px: float
    wall_x_m: float = 0.0
    roll_rad: float = 0.0
    distance_m: float | None = None
    width_px: int | None = None
    height_px: int | None = None

    def __post_init__(self):
        if not np.isfinite(self.px_per_m) or self.px_per_m <= 0:
            raise ValueError(f"px_per_m = {self.px_per_m!r}: must be a positive scale in px/m")
        if self.distance_m is not None and not self.distance_m > 0:
            raise ValueError(f"distance_m = {self.distance_m!r}: must be > 0 m, or None for orthographic")

    def to_dict(self) -> dict:
        """JSON-ready description, with the keys the renderer's ``truth.json`` camera uses."""
        d = {
            "model": "orthographic" if self.distance_m is None else "perspective",
            "px_per_m": float(self.px_per_m),
            "centre_px": [float(self.cx_px), float(self.cy_px)],
            "wall_x_m": float(self.wall_x_m),
            "distance_m": None if self.distance_m is None else float(self.distance_m),
            "roll_rad": float(self.roll_rad),
        }
        if self.width_px is not None and self.height_px is not None:
            d["width_px"], d["height_px"] = int(self.width_px), int(self.height_px)
        return d

    @classmethod
    def from_dict(cls, d: dict, width_px: int | None = None, height_px: int | None = None) -> "ChamberCamera":
        """Camera from :meth:`to_dict` output or a renderer ``truth.json`` ``camera`` object."""
        try:
            cx, cy = d["centre_px"]
            return cls(
                px_per_m=float(d["px_per_m"]),
                cx_px=float(cx),
                cy_px=float(cy),
                wall_x_m=float(d.get("wall_x_m", 0.0)),
                roll_rad=float(d.get("roll_rad", 0.0)),
                distance_m=None if d.get("distance_m") is None else float(d["distance_m"]),
                width_px=d.get("width_px", width_px),
                height_px=d.get("height_px", height_px),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"camera: need px_per_m and centre_px [cx, cy] (and optionally wall_x_m, "
                             f"distance_m, roll_rad); got {d!r} ({exc})") from None

    def scale_at(self, x_m) -> np.ndarray:
        """Scale in px/m at axial position ``x_m`` (m); constant for orthographic."""
        x = np.asarray(x_m, dtype=np.float64)
        if self.distance_m is None:
            return np.full(x.shape, float(self.px_per_m))
        depth = self.wall_x_m + self.distance_m - x
        if np.any(depth <= 0):
            raise ValueError(f"points at x >= {self.wall_x_m + self.distance_m} m are at or behind the camera")
        return self.px_per_m * self.distance_m / depth

    def project(self, points_m) -> np.ndarray:
        """Image position of points in the sim frame.

        Parameters
        ----------
        points_m : array_like, shape (N, 3) or (3,)
            Positions ``(x, y, z)``, m.

        Returns
        -------
        ndarray, shape (N, 2) or (2,)
            ``(x_px, y_px)``.
        """
        p = np.asarray(points_m, dtype=np.float64)
        if p.shape[-1] != 3:
            raise ValueError(f"points_m: last axis must hold (x, y, z) in m, got shape {p.shape}")
        c, s = np.cos(self.roll_rad), np.sin(self.roll_rad)
        right = p[..., 1] * c - p[..., 2] * s
        up = p[..., 1] * s + p[..., 2] * c
        k = self.scale_at(p[..., 0])
        return np.stack([self.cx_px + k * right, self.cy_px - k * up], axis=-1)

    def project_radius(self, radius_m, x_m) -> np.ndarray:
        """Apparent radius in px of a sphere of ``radius_m`` centred at axial position ``x_m``."""
        return np.asarray(radius_m, dtype=np.float64) * self.scale_at(x_m)

    def unproject(self, px, depth_m=0.0) -> np.ndarray:
        """Sim-frame point that appears at ``px`` at a given depth behind the transparent wall.

        Parameters
        ----------
        px : array_like, shape (N, 2) or (2,)
            ``(x_px, y_px)``.
        depth_m : float or array_like, shape (N,)
            Distance behind the wall, m (``x = wall_x_m - depth_m``); e.g. one ball radius for
            balls touching the wall.

        Returns
        -------
        ndarray, shape (N, 3) or (3,)
            ``(x, y, z)``, m; ``project(unproject(px, d)) == px``.
        """
        q = np.asarray(px, dtype=np.float64)
        if q.shape[-1] != 2:
            raise ValueError(f"px: last axis must hold (x_px, y_px), got shape {q.shape}")
        x = self.wall_x_m - np.asarray(depth_m, dtype=np.float64) * np.ones(q.shape[:-1])
        k = self.scale_at(x)
        right = (q[..., 0] - self.cx_px) / k
        up = (self.cy_px - q[..., 1]) / k
        c, s = np.cos(self.roll_rad), np.sin(self.roll_rad)
        y = right * c + up * s
        z = -right * s + up * c
        return np.stack([x, y, z], axis=-1)

    def in_image(self, px) -> np.ndarray:
        """True where a pixel position lies inside the image (needs ``width_px``, ``height_px``)."""
        if self.width_px is None or self.height_px is None:
            raise ValueError("in_image: the camera has no width_px/height_px; set them with dataclasses.replace")
        q = np.asarray(px, dtype=np.float64)
        return (
            (q[..., 0] >= -0.5)
            & (q[..., 0] <= self.width_px - 0.5)
            & (q[..., 1] >= -0.5)
            & (q[..., 1] <= self.height_px - 0.5)
        )


# --------------------------------------------------------------------------- fitting from an image


@dataclass(frozen=True)
class CameraFit:
    """Result of :func:`fit_camera_from_image`.

    Attributes
    ----------
    camera : ChamberCamera
        The fitted model (centre and scale from the rim).
    rim_radius_px : float
        Fitted rim radius, px.
    rim_rms_px : float
        RMS distance of the inlier edge points from the rim circle, px.
    rim_inliers : int
        Number of edge points used (of the rays cast).
    rotor_centre_px : tuple of float or None
        Centre of the rotor hub circle, px, if it was found.
    hub_radius_px : float or None
        Radius of the hub circle, px, if found.
    """

    camera: ChamberCamera
    rim_radius_px: float
    rim_rms_px: float
    rim_inliers: int
    rotor_centre_px: tuple[float, float] | None = None
    hub_radius_px: float | None = None

    @property
    def rotor_offset_px(self) -> float:
        """Distance between hub centre and rim centre, px (NaN without a hub): a check of axis alignment."""
        if self.rotor_centre_px is None:
            return float("nan")
        return float(np.hypot(self.rotor_centre_px[0] - self.camera.cx_px, self.rotor_centre_px[1] - self.camera.cy_px))


def _to_float_gray(frame) -> np.ndarray:
    img = np.asarray(frame)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = img[..., :3].mean(axis=2)
    if img.ndim != 2:
        raise ValueError(f"gray_frame: need a 2-D image (H, W) or (H, W, 3), got shape {img.shape}")
    if min(img.shape) < 16:
        raise ValueError(f"gray_frame: image {img.shape} is too small to find a drum rim")
    return img.astype(np.float64)


def _initial_disk(img: np.ndarray):
    """Rough centre, radius and contrast of the bright drum disk.

    Otsu threshold, largest blob; its outline, without the parts that run along the image border
    (a drum larger than the frame is cut there), gives the circle. Returns (cx, cy, r, contrast),
    contrast = mean inside the blob - mean outside, in image units.
    """
    import cv2

    lo, hi = float(img.min()), float(img.max())
    if hi <= lo:
        raise ValueError("gray_frame: image is uniform; no drum rim to find")
    u8 = np.round(255 * (img - lo) / (hi - lo)).astype(np.uint8)
    u8 = cv2.GaussianBlur(u8, (5, 5), 1.5)
    _, mask = cv2.threshold(u8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise ValueError("gray_frame: no bright region found; the drum interior must be brighter than outside")
    big = max(contours, key=cv2.contourArea)
    if cv2.contourArea(big) < 50:
        raise ValueError("gray_frame: the bright region is too small to be the drum")
    filled = np.zeros_like(mask)
    cv2.drawContours(filled, [big], -1, 255, thickness=-1)
    inside = filled > 0
    if inside.all():
        raise ValueError("gray_frame: the bright region fills the frame; the drum rim must be visible")
    contrast = float(img[inside].mean() - img[~inside].mean())
    pts = big[:, 0, :].astype(np.float64)
    h, w = img.shape
    free = (pts[:, 0] > 1) & (pts[:, 0] < w - 2) & (pts[:, 1] > 1) & (pts[:, 1] < h - 2)
    if free.sum() < 12:
        raise ValueError("gray_frame: too little of the drum rim lies inside the frame")
    cx, cy, r = _fit_circle(pts[free, 0], pts[free, 1])
    return cx, cy, r, contrast


def _ray_edges(img, cx, cy, r_lo, r_hi, n_rays, sign, min_step, step=0.25, smooth_px=1.0):
    """Sub-pixel radius of the strongest edge of the given sign along each of ``n_rays`` rays.

    ``sign = -1`` finds bright-to-dark going outward (the rim), ``+1`` dark-to-bright (hub edge).
    A ray counts only if all its samples lie inside the image and the mean of its outer fifth
    differs from that of its inner fifth by at least ``min_step`` in the expected direction (a
    ray with no edge in its window, e.g. where the frame cuts the drum, has no such step).
    Returns (angles, radii, strengths) of the rays that count.
    """
    from scipy.ndimage import gaussian_filter1d, map_coordinates

    h, w = img.shape
    ang = np.linspace(0, 2 * np.pi, n_rays, endpoint=False)
    r = np.arange(max(r_lo, 0.0), r_hi, step)
    xs = cx + np.cos(ang)[:, None] * r[None, :]
    ys = cy + np.sin(ang)[:, None] * r[None, :]
    inside = np.all((xs >= 0) & (xs <= w - 1) & (ys >= 0) & (ys <= h - 1), axis=1)
    prof = map_coordinates(img, [ys.ravel(), xs.ravel()], order=1, mode="nearest").reshape(xs.shape)
    prof = gaussian_filter1d(prof, smooth_px / step, axis=1)
    grad = sign * np.gradient(prof, step, axis=1)
    k = np.argmax(grad[:, 1:-1], axis=1) + 1
    rows = np.arange(n_rays)
    g0, g1, g2 = grad[rows, k - 1], grad[rows, k], grad[rows, k + 1]
    den = g0 - 2 * g1 + g2
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(den < 0, 0.5 * (g0 - g2) / den, 0.0)
    radius = r[k] + np.clip(off, -1, 1) * step
    strength = g1
    fifth = max(1, r.size // 5)
    stepped = sign * (prof[:, -fifth:].mean(axis=1) - prof[:, :fifth].mean(axis=1)) >= min_step
    ok = inside & (strength > 0) & stepped
    return ang[ok], radius[ok], strength[ok]


def _fit_circle(x, y):
    """Algebraic (Kasa) least-squares circle: centre and radius."""
    a = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = sol[0] / 2, sol[1] / 2
    return cx, cy, float(np.sqrt(sol[2] + cx * cx + cy * cy))


def _robust_circle(x, y, cx, cy, r, n_iter=6, min_points=12):
    """Circle fit that drops edge points far from the current circle (balls on the rim, blades)."""
    keep = np.ones(x.size, dtype=bool)
    for _ in range(n_iter):
        res = np.hypot(x - cx, y - cy) - r
        mid = np.median(res[keep])  # the current circle may be off by a constant: centre on the bulk
        mad = np.median(np.abs(res[keep] - mid))
        tol = max(4.0 * 1.4826 * mad, 0.3)
        new = np.abs(res - mid) < tol
        if new.sum() < min_points:
            break
        keep = new
        cx, cy, r = _fit_circle(x[keep], y[keep])
    res = np.hypot(x[keep] - cx, y[keep] - cy) - r
    return cx, cy, r, float(np.sqrt(np.mean(res**2))), int(keep.sum())


def fit_camera_from_image(
    gray_frame,
    drum_radius_m: float,
    *,
    wall_x_m: float = 0.0,
    roll_rad: float = 0.0,
    distance_m: float | None = None,
    hub_radius_m: float | None = None,
    n_rays: int = 720,
) -> CameraFit:
    """Fit the chamber camera from one frame: drum rim circle, and rotor hub centre.

    Parameters
    ----------
    gray_frame : ndarray, shape (H, W) or (H, W, 3)
        A frame in which the drum interior is brighter than the outside (any dtype).
    drum_radius_m : float
        Inner drum radius, m; sets the scale ``S = rim radius px / drum_radius_m``.
    wall_x_m, roll_rad, distance_m :
        Passed to :class:`ChamberCamera` (a circle cannot tell the roll or the distance).
    hub_radius_m : float, optional
        Rotor hub radius, m; when given, the hub (a dark disk at the centre) is searched within
        +-35 % of its expected radius and its centre is reported.
    n_rays : int
        Rays cast from the centre for edge points.

    Returns
    -------
    CameraFit
        The model and fit diagnostics.

    Notes
    -----
    Edge points are the sub-pixel maxima of the smoothed radial intensity gradient; a symmetric
    edge blur does not shift them. Rays cast from the rough centre are re-cast from the fitted one.
    """
    if not np.isfinite(drum_radius_m) or drum_radius_m <= 0:
        raise ValueError(f"drum_radius_m = {drum_radius_m!r}: must be a positive radius in m")
    img = _to_float_gray(gray_frame)
    h, w = img.shape
    cx, cy, r, contrast = _initial_disk(img)
    rms, n_in = np.nan, 0
    for half_window in (0.15 * r + 4, 6.0):
        ang, rad, _ = _ray_edges(img, cx, cy, r - half_window, r + half_window, n_rays, sign=-1,
                                 min_step=0.5 * contrast)
        if ang.size < 12:
            raise ValueError(
                f"gray_frame: found the rim on only {ang.size} of {n_rays} rays; the drum must be mostly inside the image"
            )
        px, py = cx + rad * np.cos(ang), cy + rad * np.sin(ang)
        cx, cy, r, rms, n_in = _robust_circle(px, py, cx, cy, r)
    camera = ChamberCamera(
        px_per_m=r / drum_radius_m,
        cx_px=float(cx),
        cy_px=float(cy),
        wall_x_m=wall_x_m,
        roll_rad=roll_rad,
        distance_m=distance_m,
        width_px=w,
        height_px=h,
    )
    rotor, hub_r = None, None
    if hub_radius_m is not None:
        hub_guess = hub_radius_m / drum_radius_m * r
        ang, rad, _ = _ray_edges(img, cx, cy, 0.65 * hub_guess, 1.35 * hub_guess, n_rays, sign=+1,
                                 min_step=0.3 * contrast)
        if ang.size >= 12:
            hx, hy = cx + rad * np.cos(ang), cy + rad * np.sin(ang)
            hcx, hcy, hr, _, n_hub = _robust_circle(hx, hy, cx, cy, float(np.median(rad)))
            if n_hub >= 12 and abs(hr - hub_guess) < 0.35 * hub_guess:
                rotor, hub_r = (float(hcx), float(hcy)), float(hr)
    return CameraFit(camera, float(r), float(rms), n_in, rotor, hub_r)


def with_image_size(camera: ChamberCamera, width_px: int, height_px: int) -> ChamberCamera:
    """Copy of ``camera`` that knows the image size."""
    return replace(camera, width_px=int(width_px), height_px=int(height_px))
