"""Validation of renderer options: one-line errors that name the option, the value and what is allowed.

Every public render function validates all its options with these helpers
before it creates any file.
"""

from __future__ import annotations

import math


def number(name: str, value, *, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False, unit: str = "") -> float:
    """Return ``value`` as a finite float within the given bounds, or raise ValueError."""
    if isinstance(value, bool):
        raise ValueError(f"{name} = {value!r}: must be a number")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: must be a number") from None
    u = f" {unit}" if unit else ""
    if not math.isfinite(x):
        raise ValueError(f"{name} = {value!r}: must be a finite number")
    below = lo is not None and (x < lo or (lo_open and x == lo))
    above = hi is not None and (x > hi or (hi_open and x == hi))
    if below or above:
        if lo is not None and hi is not None:
            allowed = f"within {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}{u}"
        elif lo is not None:
            allowed = f"{'>' if lo_open else '>='} {lo:g}{u}"
        else:
            allowed = f"{'<' if hi_open else '<='} {hi:g}{u}"
        raise ValueError(f"{name} = {value!r}: must be {allowed}")
    return x


def positive(name: str, value, unit: str = "") -> float:
    """A finite number > 0."""
    return number(name, value, lo=0.0, lo_open=True, unit=unit)


def integer(name: str, value, *, lo: int | None = None, hi: int | None = None) -> int:
    """Return ``value`` as an int within [lo, hi], or raise ValueError."""
    if isinstance(value, bool) or not _is_num(value) or not float(value).is_integer():
        raise ValueError(f"{name} = {value!r}: must be an integer")
    n = int(value)
    if (lo is not None and n < lo) or (hi is not None and n > hi):
        rng = f"within [{lo}, {hi}]" if hi is not None else f">= {lo}"
        raise ValueError(f"{name} = {value!r}: must be an integer {rng}")
    return n


def _is_num(value) -> bool:
    try:
        float(value)
        return True
    except (TypeError, ValueError):
        return False


def choice(name: str, value, allowed) -> str:
    """``value`` must be one of ``allowed``."""
    if value not in allowed:
        raise ValueError(f"{name} = {value!r}: allowed are {', '.join(map(repr, allowed))}")
    return value


def drop_basics(*, radius_m, px_per_m, fps, width_px, height_px, drop_height_m, vx_mps, e_n, g_mps2,
                max_px: int = 8192) -> tuple:
    """Validate the options every drop render shares.

    Returns
    -------
    tuple
        ``(R, S, fps, W, H, h0, vx, e_n, g)``: radius (m), scale (px/m), frame
        rate (Hz), frame size (px), drop height (m), launch speed (m/s), normal
        restitution and gravity (m/s^2), as checked floats and ints.
    """
    return (positive("radius_m", radius_m, "m"),
            positive("px_per_m", px_per_m, "px/m"),
            positive("fps", fps, "Hz"),
            integer("width_px", width_px, lo=16, hi=max_px),
            integer("height_px", height_px, lo=16, hi=max_px),
            number("drop_height_m", drop_height_m, lo=0.0, unit="m"),
            number("vx_mps", vx_mps, lo=-100.0, hi=100.0, unit="m/s"),
            number("e_n", e_n, lo=0.0, hi=1.0),
            positive("g_mps2", g_mps2, "m/s^2"))
