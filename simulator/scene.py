"""Scene files: read a TOML scene (or a dict), apply overrides, validate, fill defaults.

Contract: :func:`load_scene` returns a :class:`Scene` whose ``config`` is the
complete, validated nested dict (every default filled in, SI units) and whose
other fields are what the driver needs. Anything that is not allowed raises
``ValueError`` naming the key, the value and what is allowed; a missing file
raises ``FileNotFoundError``. The smallest scene of design.md is accepted as
written; every key added since has a default.

Keys (tables and their keys; units are in the names)::

    [scene]    type = "box" | "drop" | "mill", duration_s, seed
    [balls]    count, radius_m, density_kg_m3, speed_mps,
               positions_m = [[x, y, z], ...], velocities_mps = [[vx, vy, vz], ...]
    [box]      size_m = [lx, ly, lz] | packing_fraction, periodic = bool | [bool, bool, bool]
    [drop]     height_m (gap below the ball), vx_mps, spacing_m (between balls, along y)
    [plate]    z_m (height of the plate surface)
    [drum]     radius_m, length_m (axis = x, end walls at x = -+ length/2)
    [rotor]    mill only: hub_radius_m, blades, thickness_m, tip_radius_m, axial_width_m, rpm,
               optional axial_centers_m, angles_deg, and a start-up ramp ramp_s (s, default 0:
               constant speed), rpm_start (default 0) (see simulator.rotor_geometry.rotor_from_dict)
    [gravity]  g_mps2 (along -z)
    [contact.PAIR] for PAIR in ball_ball, ball_wall, ball_plate, ball_drum, ball_rotor:
               e_n = number | {curve = "file.json", extrapolation = ...} | {model = NAME, ...params}
               e_t = number in [-1, 1] (1 = smooth: no spin kept), or mu + beta0 (friction form),
               tangential = "consistent" | "paper"
    [collapse] tc_s, v_rest_mps, v_wake_mps, support_angle_deg
    [output]   histogram_interval_s, speed_bins, speed_max_mps, impact_log10_mps = [lo, hi, bins],
               frame_times_s = [...] | frame_interval_s, events, steady_window_s
"""

from __future__ import annotations

import copy
import json
import math
import os
import tomllib
from dataclasses import dataclass, field

import numpy as np

from simulator.kinds import CONTACT_NAMES, Contact, Tangential

SCENE_TYPES = ("box", "drop", "mill")
PAIRS = CONTACT_NAMES

_NUM = "number"


def _fmt(v):
    return json.dumps(v) if isinstance(v, str) else repr(v)


def _err(table, key, value, allowed):
    where = f" in [{table}]" if table else ""
    return ValueError(f"{key} = {_fmt(value)}{where}: {allowed}")


def _number(table, key, value, lo=None, hi=None, lo_open=False, hi_open=False, unit=""):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _err(table, key, value, f"must be a number{unit and ' (' + unit + ')'}")
    value = float(value)
    if not math.isfinite(value):
        raise _err(table, key, value, "must be finite")
    lo_ok = lo is None or (value > lo if lo_open else value >= lo)
    hi_ok = hi is None or (value < hi if hi_open else value <= hi)
    if not (lo_ok and hi_ok):
        lb = "-inf" if lo is None else f"{lo:g}"
        hb = "inf" if hi is None else f"{hi:g}"
        rng = f"{'(' if lo_open or lo is None else '['}{lb}, {hb}{')' if hi_open or hi is None else ']'}"
        raise _err(table, key, value, f"must be within {rng}{unit and ' ' + unit}")
    return value


def _int(table, key, value, lo=None, hi=None):
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise _err(table, key, value, "must be an integer")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise _err(table, key, value, f"must be an integer within [{lo}, {hi if hi is not None else 'inf'}]")
    return int(value)


def _bool(table, key, value):
    if not isinstance(value, bool):
        raise _err(table, key, value, "must be true or false")
    return value


def _vec3(table, key, value, positive=False):
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise _err(table, key, value, "must be a list of 3 numbers (m)")
    return [_number(table, f"{key}[{k}]", v, lo=0.0 if positive else None, lo_open=positive) for k, v in enumerate(value)]


def _rows3(table, key, value):
    if not isinstance(value, (list, tuple)) or not value:
        raise _err(table, key, value, "must be a non-empty list of [x, y, z] rows")
    return [_vec3(table, f"{key}[{k}]", row) for k, row in enumerate(value)]


# allowed keys per table (defaults filled later, per scene type)
_KEYS = {
    "scene": ("type", "duration_s", "seed"),
    "balls": ("count", "radius_m", "density_kg_m3", "speed_mps", "positions_m", "velocities_mps"),
    "box": ("size_m", "packing_fraction", "periodic"),
    "drop": ("height_m", "vx_mps", "spacing_m"),
    "plate": ("z_m",),
    "drum": ("radius_m", "length_m"),
    "gravity": ("g_mps2",),
    "collapse": ("tc_s", "v_rest_mps", "v_wake_mps", "support_angle_deg"),
    "output": (
        "histogram_interval_s",
        "speed_bins",
        "speed_max_mps",
        "impact_log10_mps",
        "frame_times_s",
        "frame_interval_s",
        "events",
        "steady_window_s",
    ),
}
_CONTACT_KEYS = ("e_n", "e_t", "mu", "beta0", "tangential")
_TOP = tuple(_KEYS) + ("contact", "rotor")


def _unknown(table, key, allowed):
    stem = key.rsplit("_", 1)[0]
    hint = ""
    for a in allowed:
        if a != key and a.rsplit("_", 1)[0] == stem:
            hint = f" (did you mean {a}? units are SI and part of the name)"
            break
    where = f"[{table}]" if table else "the scene"
    return ValueError(f"unknown key {key!r} in {where}{hint}; allowed: {', '.join(allowed)}")


def _check_keys(table, d, allowed):
    if not isinstance(d, dict):
        raise ValueError(f"[{table}] must be a table, got {_fmt(d)}")
    for k in d:
        if k not in allowed:
            raise _unknown(table, k, allowed)


@dataclass
class Scene:
    """A validated scene.

    Attributes
    ----------
    config : dict
        The complete scene (defaults filled), as written to the run folder.
    base_dir : str
        Folder that relative paths (curve files) are resolved against.
    curves : dict
        ``(pair, quantity) -> restitution.curves.Curve`` for every curve-valued entry.
    """

    config: dict
    base_dir: str = "."
    curves: dict = field(default_factory=dict)

    @property
    def type(self):
        return self.config["scene"]["type"]

    @property
    def duration_s(self):
        return self.config["scene"]["duration_s"]

    @property
    def seed(self):
        return self.config["scene"]["seed"]

    @property
    def radius_m(self):
        return self.config["balls"]["radius_m"]

    @property
    def mass_kg(self):
        b = self.config["balls"]
        return b["density_kg_m3"] * 4.0 / 3.0 * math.pi * b["radius_m"] ** 3

    @property
    def g_mps2(self):
        return self.config["gravity"]["g_mps2"]


def parse_override(text):
    """``"KEY=VALUE"`` -> (key path list, value); VALUE is read as a TOML value (else a string)."""
    if "=" not in text:
        raise ValueError(f"--set {text!r}: must be KEY=VALUE, e.g. balls.count=5000")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ValueError(f"--set {text!r}: KEY must be a dotted path such as balls.count")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.split("."), value


def apply_overrides(config, overrides):
    """Return a copy of ``config`` with each override applied.

    Parameters
    ----------
    config : dict
        Scene dict.
    overrides : iterable of str or dict, optional
        ``"KEY=VALUE"`` strings or a ``{dotted_key: value}`` dict.
    """
    out = copy.deepcopy(config)
    if not overrides:
        return out
    items = overrides.items() if isinstance(overrides, dict) else (parse_override(o) for o in overrides)
    for key, value in items:
        path = key.split(".") if isinstance(key, str) else list(key)
        d = out
        for part in path[:-1]:
            nxt = d.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ValueError(f"--set {'.'.join(path)}: {part!r} is a value, not a table")
            d = nxt
        d[path[-1]] = value
    return out


def _read(path_or_dict):
    if isinstance(path_or_dict, dict):
        return copy.deepcopy(path_or_dict), "."
    path = os.fspath(path_or_dict)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"scene file {path!r}: not found")
    with open(path, "rb") as fh:
        try:
            d = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"scene file {path!r}: not valid TOML ({exc})") from None
    return d, os.path.dirname(os.path.abspath(path))


def _expected_speed_max(cfg):
    """A generous upper bound of the normal impact speeds this scene will produce, m/s."""
    b = cfg["balls"]
    g = cfg["gravity"]["g_mps2"]
    v = b["speed_mps"]
    if b.get("velocities_mps"):
        v = max(v, max(math.sqrt(sum(c * c for c in row)) for row in b["velocities_mps"]))
    t = cfg["scene"]["type"]
    if t == "box":
        return 4.0 * v + math.sqrt(2.0 * g * cfg["box"]["size_m"][2])
    if t == "drop":
        zs = [p[2] for p in b["positions_m"]]
        h = max(zs) - cfg["plate"]["z_m"]
        return math.sqrt(v * v + 2.0 * g * max(h, 0.0)) * 1.05
    return 2.0 * v + math.sqrt(4.0 * g * cfg["drum"]["radius_m"])


def _restitution_entry(pair, key, value, base_dir, cfg):
    """Validate an e_n entry: number, curve file or named model. Returns (normalised, curve or None)."""
    from restitution.curves import curve_from_dict, load_curve, make_curve

    table = f"contact.{pair}"
    if not isinstance(value, dict):
        _number(table, key, value, 0.0, 1.0)
        return float(value), None
    if "curve" in value:
        allowed = ("curve", "extrapolation")
        _check_keys(table + "." + key, value, allowed)
        path = value["curve"]
        if not isinstance(path, str):
            raise _err(table, f"{key}.curve", path, "must be a file path (string)")
        full = path if os.path.isabs(path) else os.path.join(base_dir, path)
        curve = load_curve(full)
        with open(full, encoding="utf-8") as fh:
            stated = "extrapolation" in json.load(fh)
        if "extrapolation" in value:
            ex = value["extrapolation"]
            if ex not in ("clamp", "model", "error"):
                raise _err(table, f"{key}.extrapolation", ex, 'must be "clamp", "model" or "error"')
            d = curve.to_dict()
            d["extrapolation"] = ex
            curve = curve_from_dict(d, origin=full)
            stated = True
        if curve.quantity != "e_n":
            raise _err(table, f"{key}.curve", path, f"is a {curve.quantity} curve; e_n needs an e_n curve")
    elif "model" in value:
        params = {k: v for k, v in value.items() if k not in ("model", "extrapolation", "v_range_mps")}
        model = value["model"]
        ex = value.get("extrapolation", "model")
        try:
            curve = make_curve(model, params, quantity="e_n", pair=pair.replace("_", "-"),
                               v_range_mps=value.get("v_range_mps"), extrapolation=ex)
        except ValueError as exc:
            raise ValueError(f"{key} in [{table}]: {exc}") from None
        stated = True
    else:
        raise _err(table, key, value, 'must be a number in [0, 1], {curve = "file.json"} or {model = "viscoelastic", ...}')
    lo, hi = curve.v_range_mps
    v_hi = _expected_speed_max(cfg)
    v_lo = min(cfg["collapse"]["v_rest_mps"], 1e-3) if cfg["gravity"]["g_mps2"] > 0 else 1e-3
    covered = curve.covers(v_lo, v_hi)
    if not covered and (not stated or curve.extrapolation == "error"):
        how = "its extrapolation is 'error'" if stated else "it does not say how it extrapolates"
        raise ValueError(
            f"{key} in [{table}]: the curve covers {lo:g} to {hi:g} m/s but this scene asks for "
            f"about {v_lo:g} to {v_hi:.3g} m/s and {how}; add extrapolation = \"clamp\" or \"model\" "
            f"(in the curve file or as {{curve = ..., extrapolation = ...}})"
        )
    return dict(value), curve


def _contact(pair, d, base_dir, cfg):
    table = f"contact.{pair}"
    _check_keys(table, d, _CONTACT_KEYS)
    out = dict(d)
    curves = {}
    out["e_n"], curve = _restitution_entry(pair, "e_n", out["e_n"], base_dir, cfg)
    if curve is not None:
        curves[(pair, "e_n")] = curve
    tang = out.get("tangential", "consistent")
    if tang not in ("consistent", "paper"):
        raise _err(table, "tangential", tang, 'must be "consistent" or "paper"')
    out["tangential"] = tang
    if "mu" in out or "beta0" in out:
        if tang == "paper":
            raise _err(table, "tangential", tang, "the paper's rule has no friction form; use e_t, or tangential = \"consistent\" with mu and beta0")
        if "mu" not in out or "beta0" not in out:
            raise ValueError(f"[{table}]: the friction form needs both mu and beta0")
        out["mu"] = _number(table, "mu", out["mu"], 0.0)
        out["beta0"] = _number(table, "beta0", out["beta0"], -1.0, 1.0)
        out.pop("e_t", None)
    else:
        et = out.get("e_t", 1.0)
        if isinstance(et, dict):
            raise _err(table, "e_t", et, "must be a number in [-1, 1] (curves for e_t are not supported yet)")
        out["e_t"] = _number(table, "e_t", et, -1.0, 1.0)
    return out, curves


def _defaults(t):
    return {
        "scene": {"type": t, "duration_s": 1.0, "seed": 0},
        "balls": {"count": 1 if t == "drop" else 2000, "radius_m": 0.0025, "density_kg_m3": 7800.0,
                  "speed_mps": 0.0 if t == "drop" else 1.0},
        "gravity": {"g_mps2": 0.0 if t == "box" else 9.81},
        "collapse": {"tc_s": 1.5e-5, "v_rest_mps": 5e-3, "v_wake_mps": None, "support_angle_deg": 90.0},
        "output": {"histogram_interval_s": 0.03, "speed_bins": 100, "speed_max_mps": None,
                   "impact_log10_mps": [-4.0, 2.0, 60], "frame_times_s": [], "frame_interval_s": None,
                   "events": False, "steady_window_s": 1.0},
    }


def load_scene(path_or_dict, overrides=None):
    """Read, override and validate a scene.

    Parameters
    ----------
    path_or_dict : str, os.PathLike or dict
        A TOML scene file, or the same content as a dict.
    overrides : list of str or dict, optional
        ``["balls.count=5000", ...]`` (values read as TOML) or ``{"balls.count": 5000}``.

    Returns
    -------
    Scene

    Raises
    ------
    ValueError
        Unknown key, wrong type or unit, impossible value (message names key, value and what is allowed).
    FileNotFoundError
        Scene or curve file missing.
    """
    raw, base_dir = _read(path_or_dict)
    raw = apply_overrides(raw, overrides)
    for k in raw:
        if k not in _TOP:
            raise _unknown("", k, _TOP)
    sc = raw.get("scene", {})
    _check_keys("scene", sc, _KEYS["scene"])
    t = sc.get("type")
    if t not in SCENE_TYPES:
        raise _err("scene", "type", t, f"must be one of {', '.join(map(json.dumps, SCENE_TYPES))}")
    if "rotor" in raw and t != "mill":
        raise ValueError(f"[rotor] does not belong in a {t!r} scene (only mill scenes have a rotor)")
    cfg = _defaults(t)
    for table in ("scene", "balls", "gravity", "collapse", "output"):
        d = raw.get(table, {})
        _check_keys(table, d, _KEYS[table])
        cfg[table].update(d)
    geo = {"box": "box", "drop": "plate", "mill": "drum"}[t]
    for table in ("box", "drop", "plate", "drum"):
        if table in raw:
            _check_keys(table, raw[table], _KEYS[table])
            if table not in ({"box"} if t == "box" else {"drop", "plate"} if t == "drop" else {"drum"}):
                raise ValueError(f"[{table}] does not belong in a {t!r} scene (its geometry table is [{geo}])")
    s = cfg["scene"]
    s["duration_s"] = _number("scene", "duration_s", s["duration_s"], 0.0, lo_open=True, unit="s")
    s["seed"] = _int("scene", "seed", s["seed"], 0)
    b = cfg["balls"]
    b["radius_m"] = _number("balls", "radius_m", b["radius_m"], 0.0, 1e3, lo_open=True, unit="m")  # above 1 km the volume overflows
    b["density_kg_m3"] = _number("balls", "density_kg_m3", b["density_kg_m3"], 0.0, lo_open=True, unit="kg/m^3")
    b["speed_mps"] = _number("balls", "speed_mps", b["speed_mps"], 0.0, unit="m/s")
    if "positions_m" in b:
        b["positions_m"] = _rows3("balls", "positions_m", b["positions_m"])
        if "count" in raw.get("balls", {}) and raw["balls"]["count"] != len(b["positions_m"]):
            raise _err("balls", "count", raw["balls"]["count"], f"must match the {len(b['positions_m'])} rows of positions_m")
        b["count"] = len(b["positions_m"])
    b["count"] = _int("balls", "count", b["count"], 1, 10_000_000)
    if "velocities_mps" in b:
        b["velocities_mps"] = _rows3("balls", "velocities_mps", b["velocities_mps"])
        if len(b["velocities_mps"]) != b["count"]:
            raise _err("balls", "velocities_mps", f"{len(b['velocities_mps'])} rows", f"must have one row per ball ({b['count']})")
    cfg["gravity"]["g_mps2"] = _number("gravity", "g_mps2", cfg["gravity"]["g_mps2"], 0.0, 1000.0, unit="m/s^2")
    c = cfg["collapse"]
    c["tc_s"] = _number("collapse", "tc_s", c["tc_s"], 0.0, 1.0, unit="s")
    c["v_rest_mps"] = _number("collapse", "v_rest_mps", c["v_rest_mps"], 0.0, unit="m/s")
    if c["v_wake_mps"] is None:
        c["v_wake_mps"] = c["v_rest_mps"]
    c["v_wake_mps"] = _number("collapse", "v_wake_mps", c["v_wake_mps"], 0.0, unit="m/s")
    c["support_angle_deg"] = _number("collapse", "support_angle_deg", c["support_angle_deg"], 0.0, 90.0, lo_open=True, unit="deg")
    _geometry(cfg, raw, t)
    if "rotor" in raw:
        cfg["rotor"] = _rotor(raw["rotor"], cfg)
    _output(cfg)
    # contacts: ball_wall inherits ball_ball; plate and drum inherit ball_wall
    craw = raw.get("contact", {})
    if not isinstance(craw, dict):
        raise ValueError("[contact] must hold tables such as [contact.ball_ball]")
    for k in craw:
        if k not in PAIRS:
            raise _unknown("contact", k, PAIRS)
    cfg["contact"] = {}
    curves = {}
    for pair in PAIRS:
        entry, cv = _contact(pair, raw_contact(craw, pair), base_dir, cfg)
        cfg["contact"][pair] = entry
        curves.update(cv)
    return Scene(config=cfg, base_dir=base_dir, curves=curves)


def _rotor(table, cfg):
    """Validate ``[rotor]`` (keys as :func:`simulator.rotor_geometry.rotor_from_dict` takes them) against the drum."""
    from simulator.rotor_geometry import rotor_from_dict

    rot = rotor_from_dict(table)
    r = cfg["balls"]["radius_m"]
    rd = cfg["drum"]["radius_m"]
    half = 0.5 * cfg["drum"]["length_m"]
    if rot.reach_radius_m > rd - 2.0 * r:
        raise ValueError(f"[rotor] tip_radius_m = {float(rot.tip_radius_m[0])!r}: the blade corners reach "
                         f"{rot.reach_radius_m:.6g} m, must stay below drum radius - 2 ball radii ({rd - 2 * r:.6g} m)")
    if rot.x_lo_m.min() < -half or rot.x_hi_m.max() > half:
        raise ValueError(f"[rotor] axial_centers_m / axial_width_m: blades span x = {rot.x_lo_m.min():.6g} .. "
                         f"{rot.x_hi_m.max():.6g} m, must stay inside the drum (-{half:.6g} .. {half:.6g} m)")
    return dict(table)


#: Where a contact pair takes its values from when the scene does not give them.
PARENTS = {"ball_ball": None, "ball_wall": "ball_ball", "ball_plate": "ball_wall",
           "ball_drum": "ball_wall", "ball_rotor": "ball_wall"}


def raw_contact(craw, pair):
    """The raw entry of ``pair`` after inheritance (ball_wall <- ball_ball, plate/drum/rotor <- ball_wall)."""
    chain = []
    p = pair
    while p is not None:
        chain.append(p)
        p = PARENTS[p]
    out = {"e_n": 1.0, "e_t": 1.0, "tangential": "consistent"}
    for p in reversed(chain):
        d = craw.get(p, {})
        if not isinstance(d, dict):
            raise ValueError(f"[contact.{p}] must be a table")
        if "mu" in d or "beta0" in d or "e_t" in d:
            out.pop("mu", None)
            out.pop("beta0", None)
            out.pop("e_t", None)
        out.update(d)
    return out


def _geometry(cfg, raw, t):
    b = cfg["balls"]
    r = b["radius_m"]
    vol_ball = 4.0 / 3.0 * math.pi * r**3
    if t == "box":
        box = dict(raw.get("box", {}))
        if "size_m" in box and "packing_fraction" in box:
            raise ValueError("[box]: give size_m or packing_fraction, not both")
        if "packing_fraction" in box:
            phi = _number("box", "packing_fraction", box["packing_fraction"], 0.0, 0.6, lo_open=True)
            edge = (b["count"] * vol_ball / phi) ** (1.0 / 3.0)
            box["size_m"] = [edge, edge, edge]
            box["packing_fraction"] = phi
        elif "size_m" in box:
            box["size_m"] = _vec3("box", "size_m", box["size_m"], positive=True)
        else:
            raise ValueError("[box]: needs size_m = [lx, ly, lz] (m) or packing_fraction")
        per = box.get("periodic", True)
        if isinstance(per, bool):
            per = [per, per, per]
        elif not (isinstance(per, list) and len(per) == 3 and all(isinstance(p, bool) for p in per)):
            raise _err("box", "periodic", per, "must be true, false or a list of 3 booleans (x, y, z)")
        box["periodic"] = per
        if cfg["gravity"]["g_mps2"] > 0 and per[2]:
            raise _err("box", "periodic", per, "must not be periodic along z when g_mps2 > 0 (balls would fall forever); use [true, true, false]")
        lx, ly, lz = box["size_m"]
        phi = b["count"] * vol_ball / (lx * ly * lz)
        for ax, (edge, p) in enumerate(zip(box["size_m"], per)):
            need = 3 * 2 * r if p else 2 * r
            if edge < need:
                raise _err("box", f"size_m[{ax}]", edge, f"must be at least {need:g} m ({'3 ball diameters along a periodic axis' if p else 'one ball diameter'})")
        if phi > 0.6:
            raise ValueError(f"[balls] count = {b['count']} with radius_m = {r:g} in a box of {lx:g} x {ly:g} x {lz:g} m: "
                             f"packing fraction {phi:.3f} is above 0.6; the balls cannot be placed (use fewer or smaller balls, or a bigger box)")
        box["packing_fraction"] = phi
        cfg["box"] = box
    elif t == "drop":
        plate = dict(raw.get("plate", {}))
        plate["z_m"] = _number("plate", "z_m", plate.get("z_m", 0.0), unit="m")
        cfg["plate"] = plate
        drop = dict(raw.get("drop", {}))
        if "positions_m" in b:
            if drop:
                raise ValueError("[drop] and [balls] positions_m both place the balls; give one of them")
            for k, p in enumerate(b["positions_m"]):
                if p[2] - r < plate["z_m"]:
                    raise _err("balls", f"positions_m[{k}][2]", p[2], f"must be at least plate z_m + radius_m = {plate['z_m'] + r:g} m (the ball would be inside the plate)")
        else:
            h = _number("drop", "height_m", drop.get("height_m", 0.1), 0.0, unit="m")
            vx = _number("drop", "vx_mps", drop.get("vx_mps", 0.0), unit="m/s")
            sp = _number("drop", "spacing_m", drop.get("spacing_m", 6.0 * r), 2.0 * r, unit="m")
            drop.update(height_m=h, vx_mps=vx, spacing_m=sp)
            cfg["drop"] = drop
            n = b["count"]
            b["positions_m"] = [[0.0, (k - 0.5 * (n - 1)) * sp, plate["z_m"] + r + h] for k in range(n)]
            if "velocities_mps" not in b:
                b["velocities_mps"] = [[vx, 0.0, 0.0] for _ in range(n)]
        if "velocities_mps" not in b:
            b["velocities_mps"] = [[0.0, 0.0, -b["speed_mps"]] for _ in range(b["count"])]
        pos = np.array(b["positions_m"])
        if len(pos) > 1:
            d = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1))
            np.fill_diagonal(d, np.inf)
            if d.min() < 2 * r:
                k, m = np.unravel_index(np.argmin(d), d.shape)
                raise _err("balls", "positions_m", f"rows {k} and {m}", f"overlap ({d.min():g} m apart, need {2 * r:g} m)")
    else:
        drum = dict(raw.get("drum", {}))
        for k in ("radius_m", "length_m"):
            if k not in drum:
                raise ValueError(f"[drum]: needs {k} (m)")
        drum["radius_m"] = _number("drum", "radius_m", drum["radius_m"], 2 * r, lo_open=True, unit="m")
        drum["length_m"] = _number("drum", "length_m", drum["length_m"], 2 * r, unit="m")
        vol = math.pi * (drum["radius_m"] - r) ** 2 * (drum["length_m"] - 2 * r)
        phi = b["count"] * vol_ball / vol
        if phi > 0.45:
            raise ValueError(f"[balls] count = {b['count']}: {phi:.2f} of the free drum volume would be filled; at most 0.45 "
                             "can be placed without overlap (use fewer balls or a bigger drum)")
        cfg["drum"] = drum


def _output(cfg):
    o = cfg["output"]
    o["histogram_interval_s"] = _number("output", "histogram_interval_s", o["histogram_interval_s"], 0.0, lo_open=True, unit="s")
    o["speed_bins"] = _int("output", "speed_bins", o["speed_bins"], 1, 100000)
    if o["speed_max_mps"] is not None:
        o["speed_max_mps"] = _number("output", "speed_max_mps", o["speed_max_mps"], 0.0, lo_open=True, unit="m/s")
    il = o["impact_log10_mps"]
    if not (isinstance(il, list) and len(il) == 3):
        raise _err("output", "impact_log10_mps", il, "must be [lo, hi, bins] (log10 of m/s)")
    lo = _number("output", "impact_log10_mps[0]", il[0])
    hi = _number("output", "impact_log10_mps[1]", il[1])
    nb = _int("output", "impact_log10_mps[2]", il[2], 1, 10000)
    if hi <= lo:
        raise _err("output", "impact_log10_mps", il, "needs hi > lo")
    o["impact_log10_mps"] = [lo, hi, nb]
    ft = o["frame_times_s"]
    if not isinstance(ft, list):
        raise _err("output", "frame_times_s", ft, "must be a list of times (s)")
    o["frame_times_s"] = [_number("output", f"frame_times_s[{k}]", v, 0.0, unit="s") for k, v in enumerate(ft)]
    if o["frame_interval_s"] is not None:
        o["frame_interval_s"] = _number("output", "frame_interval_s", o["frame_interval_s"], 0.0, lo_open=True, unit="s")
    o["events"] = _bool("output", "events", o["events"])
    o["steady_window_s"] = _number("output", "steady_window_s", o["steady_window_s"], 0.0, lo_open=True, unit="s")


def contact_laws(scene):
    """One ``system.ContactLaw`` per ``kinds.Contact`` from a validated scene."""
    from simulator.system import ContactLaw

    laws = []
    for pair in PAIRS:
        c = scene.config["contact"][pair]
        curve = scene.curves.get((pair, "e_n"))
        if c.get("tangential") == "paper":
            tang, tp = Tangential.PAPER, (c["e_t"],)
        elif "mu" in c:
            tang, tp = Tangential.FRICTION, (c["mu"], c["beta0"])
        elif c["e_t"] == 1.0:
            tang, tp = Tangential.SMOOTH, ()
        else:
            tang, tp = Tangential.CONSTANT, (-c["e_t"],)
        if curve is None:
            laws.append(ContactLaw.constant(c["e_n"], tang, tp))
        else:
            k = curve.to_kernel()
            laws.append(ContactLaw(int(k.model_id), np.asarray(k.params, dtype=np.float64), np.asarray(k.table_v),
                                   np.asarray(k.table_value), tang, tp))
    assert len(laws) == len(Contact)
    return laws
