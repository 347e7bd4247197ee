"""The mill as the compare package needs it: drum, rotor hub and blades, and the rotor angle.

Sim frame (physics.md section 0): drum axis along x through the origin, gravity -z, the drum
spans ``-L/2 <= x <= +L/2``, the transparent end wall is at ``x = +L/2``. Blade k is the box
``hub_radius_m <= s <= tip_radius_m``, ``|w| <= blade_half_thickness_m``,
``blade_x_lo_m[k] <= x <= blade_x_hi_m[k]`` in the rotor frame, where at time t, with
``theta_k(t) = blade_angle0_rad[k] + Theta(t)`` (``Theta = omega_rad_s * t``, or the simulator's start-up
ramp: constant angular acceleration up to ``ramp_s``, then ``omega_rad_s``), ``s = y cos(theta) + z sin(theta)``
(radial, along the blade) and ``w = -y sin(theta) + z cos(theta)`` (blade normal), as in
physics.md section 3.5.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["MillGeometry"]


@dataclass(frozen=True)
class MillGeometry:
    """Drum and rotor dimensions, m, and the rotor's angular velocity, rad/s.

    Attributes
    ----------
    drum_radius_m, drum_length_m : float
        Inner radius and length of the drum, m.
    hub_radius_m : float
        Radius of the rotor shaft (hub), m; blades start there.
    tip_radius_m : float or ndarray, shape (K,)
        Radius of the blade tips, m (stored per blade).
    blade_half_thickness_m : float or ndarray, shape (K,)
        Half the blade thickness (``h_b``), m (stored per blade).
    blade_angle0_rad : ndarray, shape (K,)
        Angle of every blade at t = 0, rad, counterclockwise from +y towards +z.
    blade_x_lo_m, blade_x_hi_m : ndarray, shape (K,)
        Axial extent of every blade, m.
    omega_rad_s : float
        Rotor angular velocity about +x, rad/s (``2 pi rpm / 60``); the final speed when ramped.
    alpha_rad_s2 : float
        Angular acceleration on the start-up ramp, rad/s^2 (0: constant speed).
    ramp_s : float
        End of the start-up ramp, s (the rotor turns at ``omega_rad_s - alpha_rad_s2 * (ramp_s - t)``
        before it), as the simulator's ``[rotor] ramp_s``.
    """

    drum_radius_m: float
    drum_length_m: float
    hub_radius_m: float = 0.0
    tip_radius_m: float | np.ndarray = 0.0
    blade_half_thickness_m: float | np.ndarray = 0.0
    blade_angle0_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    blade_x_lo_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    blade_x_hi_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    omega_rad_s: float = 0.0
    alpha_rad_s2: float = 0.0
    ramp_s: float = 0.0

    def __post_init__(self):
        for name in ("blade_angle0_rad", "blade_x_lo_m", "blade_x_hi_m"):
            object.__setattr__(self, name, np.atleast_1d(np.asarray(getattr(self, name), dtype=np.float64)))
        k = self.blade_angle0_rad.size
        for name in ("tip_radius_m", "blade_half_thickness_m"):
            v = np.asarray(getattr(self, name), dtype=np.float64)
            if v.ndim == 0:
                v = np.full(k, float(v))
            if v.shape != (k,):
                raise ValueError(f"{name}: need a number or one value per blade ({k}), got shape {v.shape}")
            object.__setattr__(self, name, v)
        if self.blade_x_lo_m.size != k or self.blade_x_hi_m.size != k:
            raise ValueError(
                f"blades: blade_angle0_rad has {k} values but blade_x_lo_m {self.blade_x_lo_m.size} "
                f"and blade_x_hi_m {self.blade_x_hi_m.size}; give one per blade"
            )
        if not self.drum_radius_m > 0 or not self.drum_length_m > 0:
            raise ValueError(
                f"drum_radius_m = {self.drum_radius_m!r}, drum_length_m = {self.drum_length_m!r}: must be > 0 m"
            )
        if k and not np.all((0 <= self.hub_radius_m) & (self.hub_radius_m < self.tip_radius_m)
                            & (self.tip_radius_m <= self.drum_radius_m)):
            raise ValueError(
                f"hub_radius_m = {self.hub_radius_m!r}, tip_radius_m = {self.tip_radius_m!r}: need "
                f"0 <= hub < tip <= drum_radius_m = {self.drum_radius_m!r}"
            )
        if np.any(self.blade_x_hi_m < self.blade_x_lo_m):
            raise ValueError("blade_x_hi_m: every blade needs blade_x_lo_m <= blade_x_hi_m")

    @property
    def wall_x_m(self) -> float:
        """x of the transparent end wall, m (``+L/2``)."""
        return 0.5 * self.drum_length_m

    @property
    def n_blades(self) -> int:
        return int(self.blade_angle0_rad.size)

    def blade_angles(self, t_s) -> np.ndarray:
        """Blade angles at the given times, rad, shape ``t_s.shape + (K,)``."""
        return self.blade_angle0_rad + self.rotor_angle(t_s)[..., None]

    def rotor_angle(self, t_s) -> np.ndarray:
        """Angle the rotor has turned through since t = 0, rad, shape of ``t_s``
        (:func:`simulator.rotor_geometry.rotor_angle` at every time)."""
        from simulator.rotor_geometry import rotor_angle

        t = np.asarray(t_s, dtype=np.float64)
        out = np.empty(t.shape)
        for k, tk in np.ndenumerate(t):
            out[k] = rotor_angle(self.omega_rad_s, self.alpha_rad_s2, self.ramp_s, float(tk))
        return out

    def to_dict(self) -> dict:
        """JSON-ready description (the keys of the renderer's ``truth.json`` geometry)."""
        return {
            "drum_radius_m": float(self.drum_radius_m),
            "drum_length_m": float(self.drum_length_m),
            "hub_radius_m": float(self.hub_radius_m),
            "n_blades": self.n_blades,
            "tip_radius_m": self.tip_radius_m.tolist(),
            "blade_thickness_m": (2 * self.blade_half_thickness_m).tolist(),
            "blade_angle0_rad": self.blade_angle0_rad.tolist(),
            "blade_x_lo_m": self.blade_x_lo_m.tolist(),
            "blade_x_hi_m": self.blade_x_hi_m.tolist(),
            "rpm": float(self.omega_rad_s * 60.0 / (2 * np.pi)),
            "ramp_s": float(self.ramp_s),
            "rpm_start": float((self.omega_rad_s - self.alpha_rad_s2 * self.ramp_s) * 60.0 / (2 * np.pi)),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "MillGeometry":
        """From :meth:`to_dict` output or a chamber renderer ``truth.json`` ``geometry`` object."""
        try:
            k = len(d.get("blade_angle0_rad", []))
            thick = np.asarray(d.get("blade_thickness_m", 0.0), dtype=np.float64)
            return cls(
                drum_radius_m=float(d["drum_radius_m"]),
                drum_length_m=float(d["drum_length_m"]),
                hub_radius_m=float(d.get("hub_radius_m", 0.0)),
                tip_radius_m=np.asarray(d.get("tip_radius_m", 0.0), dtype=np.float64) if k else 0.0,
                blade_half_thickness_m=0.5 * thick if k else 0.0,
                blade_angle0_rad=d.get("blade_angle0_rad", []),
                blade_x_lo_m=d.get("blade_x_lo_m", []),
                blade_x_hi_m=d.get("blade_x_hi_m", []),
                omega_rad_s=2 * np.pi * float(d.get("rpm", 0.0)) / 60.0,
                **_ramp(d),
            )
        except (KeyError, TypeError) as exc:
            raise ValueError(f"geometry: need drum_radius_m and drum_length_m (and the blade lists); "
                             f"missing or bad {exc}") from None

    @classmethod
    def from_rotor(cls, rotor, drum_radius_m: float, drum_length_m: float) -> "MillGeometry":
        """From the simulator's rotor description (any object with its ``Rotor`` attributes:
        ``omega_radps, hub_radius_m, theta0_rad, half_thickness_m, tip_radius_m, x_lo_m, x_hi_m``)."""
        return cls(
            drum_radius_m=float(drum_radius_m),
            drum_length_m=float(drum_length_m),
            hub_radius_m=float(rotor.hub_radius_m),
            tip_radius_m=np.asarray(rotor.tip_radius_m, dtype=np.float64),
            blade_half_thickness_m=np.asarray(rotor.half_thickness_m, dtype=np.float64),
            blade_angle0_rad=np.asarray(rotor.theta0_rad, dtype=np.float64),
            blade_x_lo_m=np.asarray(rotor.x_lo_m, dtype=np.float64),
            blade_x_hi_m=np.asarray(rotor.x_hi_m, dtype=np.float64),
            omega_rad_s=float(rotor.omega_radps),
            alpha_rad_s2=float(getattr(rotor, "alpha_radps2", 0.0)),
            ramp_s=float(getattr(rotor, "ramp_s", 0.0)),
        )

    @classmethod
    def simple_rotor(
        cls,
        drum_radius_m: float = 0.065,
        drum_length_m: float = 0.15,
        hub_radius_m: float = 0.015,
        tip_radius_m: float = 0.050,
        blade_thickness_m: float = 0.005,
        blade_width_m: float = 0.025,
        n_blades: int = 4,
        rpm: float = 1300.0,
    ) -> "MillGeometry":
        """Blades along the shaft at a pitch of 1.5 blade widths around x = 0, each turned 360/n
        degrees from the previous one (the layout the chamber renderer draws by default).

        Defaults are physics.md section 6's assumed chamber (0.13 m x 0.15 m, four 5 mm x 25 mm
        paddles staggered 90 degrees along the shaft).
        """
        k = np.arange(n_blades)
        centres = (k - 0.5 * (n_blades - 1)) * 1.5 * blade_width_m
        return cls(
            drum_radius_m=drum_radius_m,
            drum_length_m=drum_length_m,
            hub_radius_m=hub_radius_m,
            tip_radius_m=tip_radius_m,
            blade_half_thickness_m=0.5 * blade_thickness_m,
            blade_angle0_rad=2 * np.pi * k / n_blades,
            blade_x_lo_m=centres - 0.5 * blade_width_m,
            blade_x_hi_m=centres + 0.5 * blade_width_m,
            omega_rad_s=2 * np.pi * rpm / 60.0,
        )


def _ramp(d: dict) -> dict:
    """``alpha_rad_s2`` and ``ramp_s`` from a geometry dict's ``rpm``, ``rpm_start`` and ``ramp_s``."""
    ramp = float(d.get("ramp_s", 0.0))
    if ramp <= 0.0:
        return {"alpha_rad_s2": 0.0, "ramp_s": 0.0}
    rpm, rpm0 = float(d.get("rpm", 0.0)), float(d.get("rpm_start", 0.0))
    return {"alpha_rad_s2": 2 * np.pi * (rpm - rpm0) / 60.0 / ramp, "ramp_s": ramp}
