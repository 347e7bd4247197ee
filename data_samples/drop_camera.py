"""The side camera of a drop test: physical frame -> image metres -> pixels, plate line, mirror.

Physical frame: ``X`` along the plate, ``Y`` up, plate surface ``Y = 0`` (see
:mod:`data_samples.drop_physics`). Image metric frame (ground rules):
``x_m = x_px / S``, ``y_m = (H - 1 - y_px) / S``. The camera is rolled: the physical frame
appears turned by ``roll`` counter-clockwise in the image metric frame (x right, y up), about
the physical origin, which sits at pixel ``origin_px``::

    (x_m, y_m) = origin_m + Rot(roll) @ (X, Y)

so a ball falling straight down moves along ``(sin roll, -cos roll)`` in metres and
``(sin roll, cos roll)`` in pixels (y down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DropCamera:
    """Mapping of a drop test's physical frame into the image.

    Attributes
    ----------
    px_per_m : float
        Scale S (px/m).
    height_px : int
        Image height H (px).
    origin_px : (float, float)
        Pixel where the physical origin (plate surface below the release column) appears.
    roll_deg : float
        Camera roll (deg), counter-clockwise as seen in the image with y up.
    """

    px_per_m: float
    height_px: int
    origin_px: tuple
    roll_deg: float

    @property
    def roll_rad(self) -> float:
        """Camera roll (rad)."""
        return math.radians(self.roll_deg)

    @property
    def origin_m(self) -> np.ndarray:
        """The physical origin in image metres, shape (2,)."""
        S, H = self.px_per_m, self.height_px
        return np.array([self.origin_px[0] / S, (H - 1 - self.origin_px[1]) / S])

    def to_image(self, X, Y):
        """Map physical positions (m, any shape) to ``(x_px, y_px, x_m, y_m)``."""
        c, s = math.cos(self.roll_rad), math.sin(self.roll_rad)
        o = self.origin_m
        xm = o[0] + c * np.asarray(X) - s * np.asarray(Y)
        ym = o[1] + s * np.asarray(X) + c * np.asarray(Y)
        return xm * self.px_per_m, (self.height_px - 1) - ym * self.px_per_m, xm, ym

    @property
    def plate_dir_px(self) -> np.ndarray:
        """Unit direction of the plate line in pixels (towards +X), shape (2,)."""
        return np.array([math.cos(self.roll_rad), -math.sin(self.roll_rad)])

    @property
    def plate_normal_px(self) -> np.ndarray:
        """Unit normal of the plate line in pixels, pointing into the plate, shape (2,)."""
        d = self.plate_dir_px
        return np.array([-d[1], d[0]])

    def mirror(self) -> tuple[np.ndarray, np.ndarray]:
        """Affine map ``p -> A p + b`` (px) of the reflection about the plate line."""
        n = self.plate_normal_px
        a = np.eye(2) - 2.0 * np.outer(n, n)
        b = 2.0 * float(np.asarray(self.origin_px) @ n) * n
        return a, b

    def truth(self) -> dict:
        """The ``frame_mapping`` and ``plate`` entries of truth.json."""
        o_px = [float(v) for v in self.origin_px]
        d = self.plate_dir_px
        roll = self.roll_rad
        mapping = {
            "physical_frame": "X along the plate, Y up (against gravity), plate surface Y=0, "
                              "ball centre at Y=radius_m in contact",
            "image_metric_frame": "x_m = x_px / px_per_m, y_m = (height_px - 1 - y_px) / px_per_m",
            "formula": "(x_m, y_m) = origin_m + Rot(roll_deg) (X, Y), Rot counter-clockwise",
            "origin_px": o_px, "origin_m": self.origin_m.tolist(),
            "roll_deg": self.roll_deg,
        }
        plate = {
            "surface": "the ball's lowest point touches this line; the plate lies below it",
            "point_px": o_px, "direction_px": d.tolist(),
            "y_px_at_x0": float(o_px[1] - o_px[0] * d[1] / d[0]),
            "slope_px": float(d[1] / d[0]),
            "point_m": self.origin_m.tolist(),
            "direction_m": [math.cos(roll), math.sin(roll)],
            "normal_m": [-math.sin(roll), math.cos(roll)],
        }
        return {"frame_mapping": mapping, "plate": plate}
