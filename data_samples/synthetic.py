"""Plausible ball motion inside the drum, for chamber renders without the simulator.

Balls move on circular lanes about the drum axis, as the charge of a fast rotor mill does
near the drum wall: a lane is an axial position ``x`` and a radius ``rho``; lanes are at
least one ball diameter apart in ``(x, rho)``, balls in one lane are equally spaced in angle
and share the lane's angular speed, so no two balls ever overlap. Lanes are filled from the
transparent wall inwards and from the drum wall towards the axis (outside the blade tips),
so the front layer is crowded and deeper balls peek through its gaps.
"""

from __future__ import annotations

import math

import numpy as np

from . import checks


def chamber_tracks(n_balls: int, n_frames: int, fps: float, seed: int = 0, *,
                   radius_m: float = 0.0025, drum_radius_m: float = 0.065,
                   drum_length_m: float = 0.15, tip_radius_m: float = 0.05,
                   speed_mps: tuple[float, float] = (0.5, 4.0), fill: float = 0.6,
                   gap_m: float = 0.0002):
    """Make a tracks table of ``n_balls`` balls moving without overlap inside the drum.

    Parameters
    ----------
    n_balls : int
        Number of balls (>= 1).
    n_frames : int
        Frames (>= 1); frame ``k`` is at ``t_s = k / fps``.
    fps : float
        Frame rate (Hz).
    seed : int
        Seed of phases and speeds.
    radius_m : float
        Ball radius (m).
    drum_radius_m, drum_length_m, tip_radius_m : float
        Drum and rotor geometry (m); lanes lie between the tip radius and the drum wall.
    speed_mps : (float, float)
        Range of lane speeds (m/s), drawn uniformly; the sign follows the rotor (+x).
    fill : float
        Fraction of a lane's circumference occupied by balls, (0, 0.95].
    gap_m : float
        Clearance between neighbouring lanes and the walls (m).

    Returns
    -------
    DataFrame
        Columns ``frame, t_s, particle, x_m, y_m, z_m`` (sim frame, m), one row per ball and frame.
    """
    import pandas as pd

    n_balls = checks.integer("n_balls", n_balls, lo=1, hi=100000)
    n_frames = checks.integer("n_frames", n_frames, lo=1, hi=200000)
    fps = checks.positive("fps", fps, "Hz")
    R = checks.positive("radius_m", radius_m, "m")
    fill = checks.number("fill", fill, lo=0.0, lo_open=True, hi=0.95)
    lo_v, hi_v = (checks.positive("speed_mps", s, "m/s") for s in speed_mps)
    rng = np.random.default_rng(checks.integer("seed", seed, lo=0))
    pitch = 2 * R + gap_m
    lanes = []  # (x, rho, capacity)
    x = drum_length_m / 2 - R - gap_m
    while x > -drum_length_m / 2 + R and sum(c for *_, c in lanes) < n_balls:
        rho = drum_radius_m - R - gap_m
        while rho > tip_radius_m + R + gap_m:
            # chord spacing 2 rho sin(dphi / 2) >= pitch for balls in one lane
            dphi_min = 2 * math.asin(min(1.0, pitch / (2 * rho)))
            cap = int(math.floor(fill * 2 * math.pi / dphi_min))
            if cap > 0:
                lanes.append((x, rho, cap))
            rho -= pitch
        x -= pitch
    capacity = sum(c for *_, c in lanes)
    if capacity < n_balls:
        raise ValueError(f"n_balls = {n_balls}: at most {capacity} fit on non-overlapping lanes "
                         f"with fill = {fill:g}; raise fill (at most 0.95) or make fewer balls")
    # fill lanes in order, splitting the balls in proportion to capacity in the last lanes used
    counts, left = [], n_balls
    for *_, cap in lanes:
        take = min(cap, left)
        counts.append(take)
        left -= take
        if left == 0:
            break
    t = np.arange(n_frames) / fps
    out_x, out_y, out_z, pid = [], [], [], []
    p = 0
    for (xl, rho, _), n in zip(lanes, counts):
        omega = rng.uniform(lo_v, hi_v) / rho
        phase0 = rng.uniform(0, 2 * math.pi)
        # the lane's balls form a stream over a fraction `fill` of the circle; spacing
        # 2 pi fill / n >= 2 pi fill / capacity >= the minimum angle for no contact
        phases = phase0 + (2 * math.pi * fill / n) * np.arange(n)
        ang = phases[:, None] + omega * t[None, :]
        out_x.append(np.full(ang.shape, xl))
        out_y.append(rho * np.cos(ang))
        out_z.append(rho * np.sin(ang))
        pid.append(np.repeat(np.arange(p, p + n)[:, None], n_frames, axis=1))
        p += n
    X, Y, Z, P = (np.concatenate(a).T.ravel() for a in (out_x, out_y, out_z, pid))
    frame = np.repeat(np.arange(n_frames), n_balls)
    return pd.DataFrame({"frame": frame, "t_s": frame / fps, "particle": P,
                         "x_m": X, "y_m": Y, "z_m": Z})
