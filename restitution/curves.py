"""Restitution curve files (``ballmill.curve/1``): load, validate, evaluate, save.

A curve says how a restitution coefficient (``e_n`` or ``e_t``) depends on
the normal impact speed v (m/s). It is either an analytic law of
:mod:`restitution.models` or a table evaluated by linear interpolation in v.
The file (design.md, "Curve")::

    {"schema": "ballmill.curve/1", "quantity": "e_n", "pair": "ball-plate",
     "model": "viscoelastic", "params": {"beta_v": 0.05},
     "v_range_mps": [0.2, 3.0], "extrapolation": "model",
     "table": {"v_mps": [...], "value": [...], "err": [...]}, "source": {...}}

Keys
----
``model``
    ``"table"``, ``"constant"``, ``"power"``, ``"viscoelastic"``, ``"thornton"``
    or ``"exponential"``; ``params`` holds the parameters named in
    :data:`restitution.models.PARAM_NAMES` (SI; a constant's ``value`` may
    also be spelled as the quantity, ``{"e_n": 0.9}``). A table's ``params`` is ``{}``
    or ``{"fallback": {"model": NAME, "params": {...}}}``: the analytic law used
    outside the table when ``extrapolation`` is ``"model"``.
``v_range_mps``
    ``[lo, hi]``: the speeds the curve was measured over (``hi`` may be
    ``null`` = unbounded). Optional: a table defaults to its first and last
    speed, an analytic law to ``[0, null]``.
``extrapolation``
    What a speed outside ``v_range_mps`` gives. ``"clamp"`` (**the default**):
    the value at the nearest end of the range; ``"model"``: the analytic law
    (a table's fallback law) evaluated at that speed; ``"error"``:
    :meth:`Curve.evaluate` raises ``ValueError`` and the numba kernel returns
    NaN. A reader learns whether a curve covers the speeds it needs from
    :meth:`Curve.covers` and :meth:`Curve.out_of_range`.
``table``
    Required for ``"table"`` (strictly increasing ``v_mps``, optional ``err``,
    1 sigma); for an analytic law it is informational (e.g. the binned
    measurements the law was fitted to).
``source``
    Free-form provenance (which tracks, which fit, when).

Unknown keys and bad values raise ``ValueError`` naming the key, the value
and what is allowed.

Kernels
-------
:meth:`Curve.to_kernel` flattens a curve into ``(model_id, params, table_v,
table_value)`` float64 arrays for :func:`curve_value`, an ``@njit`` function
the simulator calls per collision. ``params`` starts with a header
``[extrapolation_code, v_lo, v_hi]`` (:data:`KERNEL_HEADER` values); then the
law's parameters, or for a table ``[fallback_model_id (-1: none),
fallback params...]``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from enum import IntEnum
from typing import NamedTuple

import numpy as np
from numba import njit

from restitution.models import (
    MODEL_IDS,
    PARAM_DEFAULTS,
    PARAM_NAMES,
    ModelId,
    evaluate,
)

SCHEMA = "ballmill.curve/1"
QUANTITIES = ("e_n", "e_t")
TOP_KEYS = (
    "schema",
    "quantity",
    "pair",
    "model",
    "params",
    "v_range_mps",
    "extrapolation",
    "table",
    "source",
)


class Extrapolation(IntEnum):
    """How a curve answers outside its ``v_range_mps`` (codes used in kernels)."""

    CLAMP = 0
    MODEL = 1
    ERROR = 2


EXTRAPOLATIONS = {e.name.lower(): e for e in Extrapolation}
DEFAULT_EXTRAPOLATION = "clamp"

#: Number of header values at the start of a kernel parameter vector.
KERNEL_HEADER = 3

_TABLE = int(ModelId.TABLE)
_CLAMP = int(Extrapolation.CLAMP)
_MODEL = int(Extrapolation.MODEL)
_ERROR = int(Extrapolation.ERROR)


class KernelCurve(NamedTuple):
    """A curve flattened for numba: pass the four fields to :func:`curve_value`."""

    model_id: int
    params: np.ndarray
    table_v: np.ndarray
    table_value: np.ndarray


@njit(cache=True)
def _interp(table_v, table_value, v):
    """Linear interpolation in a strictly increasing table; ends held."""
    n = table_v.size
    if v <= table_v[0]:
        return table_value[0]
    if v >= table_v[n - 1]:
        return table_value[n - 1]
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if table_v[mid] <= v:
            lo = mid
        else:
            hi = mid
    w = (v - table_v[lo]) / (table_v[hi] - table_v[lo])
    return table_value[lo] + w * (table_value[hi] - table_value[lo])


@njit(cache=True)
def curve_value(model_id, params, table_v, table_value, v):
    """Value of a flattened curve at normal impact speed ``v`` (m/s).

    Parameters
    ----------
    model_id : int
        :class:`restitution.models.ModelId` of the curve.
    params : ndarray, float64
        ``[extrapolation_code, v_lo, v_hi, ...]`` as made by :meth:`Curve.to_kernel`.
    table_v, table_value : ndarray, shape (n,), float64
        The table (speeds in m/s) for ``TABLE`` curves; empty otherwise.
    v : float
        Normal impact speed, m/s (absolute value used).

    Returns
    -------
    float
        The coefficient; NaN outside the range of an ``"error"`` curve.
    """
    v = abs(v)
    code = int(params[0])
    lo = params[1]
    hi = params[2]
    outside = v < lo or v > hi
    if outside:
        if code == _ERROR:
            return np.nan
        if code == _CLAMP:
            v = min(max(v, lo), hi)
    if model_id == _TABLE:
        if outside and code == _MODEL:
            fallback = int(params[KERNEL_HEADER])
            if fallback >= 0:
                return evaluate(fallback, params[KERNEL_HEADER + 1 :], v)
        return _interp(table_v, table_value, v)
    return evaluate(model_id, params[KERNEL_HEADER:], v)


@njit(cache=True)
def _curve_values(model_id, params, table_v, table_value, v, out):
    for i in range(v.size):
        out[i] = curve_value(model_id, params, table_v, table_value, v[i])


# --------------------------------------------------------------------------- validation


def _where(origin):
    return f" in {origin}" if origin else ""


def _number(value, key, origin):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{key} = {value!r}{_where(origin)}: must be a number")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{key} = {value!r}{_where(origin)}: must be finite")
    return value


def _value_bounds(quantity):
    return (0.0, 1.0) if quantity == "e_n" else (-1.0, 1.0)


def _check_params(model, params, quantity, origin, key="params"):
    """Validate an analytic law's parameter dict; return the ordered vector."""
    mid = MODEL_IDS[model]
    names = PARAM_NAMES[mid]
    if not isinstance(params, dict):
        raise ValueError(f"{key} = {params!r}{_where(origin)}: must be an object with {', '.join(names)}")
    if mid == ModelId.CONSTANT and quantity in params and "value" not in params:
        # {"e_n": 0.9} (or {"e_t": ...}) is accepted as the constant's value.
        params = {("value" if k == quantity else k): v for k, v in params.items()}
    unknown = sorted(set(params) - set(names))
    if unknown:
        raise ValueError(
            f"{key}.{unknown[0]}{_where(origin)}: unknown parameter of model {model!r}; "
            f"allowed: {', '.join(names)}"
        )
    defaults = PARAM_DEFAULTS.get(mid, {})
    values = {}
    for name in names:
        if name not in params:
            if name in defaults:
                values[name] = defaults[name]
                continue
            raise ValueError(f"{key}.{name}{_where(origin)}: missing (model {model!r} needs {', '.join(names)})")
        values[name] = _number(params[name], f"{key}.{name}", origin)
    lo, hi = _value_bounds(quantity)

    def need(cond, name, allowed):
        if not cond:
            raise ValueError(f"{key}.{name} = {values[name]!r}{_where(origin)}: must be {allowed}")

    if mid == ModelId.CONSTANT:
        need(lo <= values["value"] <= hi, "value", f"within [{lo:g}, {hi:g}] for {quantity}")
    elif mid == ModelId.POWER:
        need(values["v_c_mps"] > 0, "v_c_mps", "> 0 (m/s)")
        need(values["p"] >= 0, "p", ">= 0")
    elif mid == ModelId.VISCOELASTIC:
        need(values["beta_v"] >= 0, "beta_v", ">= 0 ((s/m)^(1/5))")
    elif mid == ModelId.THORNTON:
        need(values["v_y_mps"] > 0, "v_y_mps", "> 0 (m/s)")
        need(0 < values["e_el"] <= 1, "e_el", "within (0, 1]")
    elif mid == ModelId.EXPONENTIAL:
        need(lo <= values["e0"] <= hi, "e0", f"within [{lo:g}, {hi:g}]")
        need(lo <= values["e_inf"] <= hi, "e_inf", f"within [{lo:g}, {hi:g}]")
        need(values["v_star_mps"] > 0, "v_star_mps", "> 0 (m/s)")
    return {name: values[name] for name in names}


def _array(value, key, origin):
    if not isinstance(value, (list, tuple)) or len(value) == 0:
        raise ValueError(f"{key} = {value!r}{_where(origin)}: must be a non-empty list of numbers")
    return np.array([_number(x, f"{key}[{i}]", origin) for i, x in enumerate(value)], dtype=np.float64)


def _check_table(table, quantity, origin):
    if not isinstance(table, dict):
        raise ValueError(f"table = {table!r}{_where(origin)}: must be an object with v_mps, value and optional err")
    unknown = sorted(set(table) - {"v_mps", "value", "err"})
    if unknown:
        raise ValueError(f"table.{unknown[0]}{_where(origin)}: unknown key; allowed: v_mps, value, err")
    for k in ("v_mps", "value"):
        if k not in table:
            raise ValueError(f"table.{k}{_where(origin)}: missing (a table needs v_mps and value)")
    v = _array(table["v_mps"], "table.v_mps", origin)
    value = _array(table["value"], "table.value", origin)
    if value.size != v.size:
        raise ValueError(
            f"table.value has {value.size} entries{_where(origin)}: must match table.v_mps ({v.size})"
        )
    if np.any(v < 0):
        raise ValueError(f"table.v_mps = {v.tolist()}{_where(origin)}: speeds must be >= 0 (m/s)")
    if np.any(np.diff(v) <= 0):
        raise ValueError(f"table.v_mps = {v.tolist()}{_where(origin)}: must be strictly increasing")
    lo, hi = _value_bounds(quantity)
    if np.any(value < lo) or np.any(value > hi):
        raise ValueError(f"table.value = {value.tolist()}{_where(origin)}: must be within [{lo:g}, {hi:g}] for {quantity}")
    err = None
    if "err" in table and table["err"] is not None:
        err = _array(table["err"], "table.err", origin)
        if err.size != v.size:
            raise ValueError(f"table.err has {err.size} entries{_where(origin)}: must match table.v_mps ({v.size})")
        if np.any(err < 0):
            raise ValueError(f"table.err = {err.tolist()}{_where(origin)}: must be >= 0")
    return v, value, err


# --------------------------------------------------------------------------- the curve


@dataclass(frozen=True)
class Curve:
    """A validated restitution curve (build with :func:`curve_from_dict`, :func:`load_curve`
    or :func:`make_curve`).

    Attributes
    ----------
    quantity : str
        ``"e_n"`` or ``"e_t"``.
    pair : str
        What collides, e.g. ``"ball-plate"``.
    model : str
        Curve-file model name.
    params : dict
        Parameters of an analytic law (SI, names of ``models.PARAM_NAMES``);
        for a table ``{}`` or ``{"fallback": {"model": ..., "params": {...}}}``.
    v_range_mps : tuple of float
        ``(lo, hi)`` covered speeds, m/s; ``hi`` may be ``inf``.
    extrapolation : str
        ``"clamp"``, ``"model"`` or ``"error"``.
    table_v_mps, table_value, table_err : ndarray or None
        The table, shape (n,); ``table_err`` 1 sigma, may be None.
    source : dict
        Provenance.
    """

    quantity: str
    pair: str
    model: str
    params: dict
    v_range_mps: tuple
    extrapolation: str = DEFAULT_EXTRAPOLATION
    table_v_mps: np.ndarray | None = None
    table_value: np.ndarray | None = None
    table_err: np.ndarray | None = None
    source: dict = field(default_factory=dict)

    # ---- queries
    def covers(self, v_lo, v_hi):
        """True if every speed in ``[v_lo, v_hi]`` (m/s) lies inside ``v_range_mps``."""
        lo, hi = self.v_range_mps
        return bool(lo <= v_lo and v_hi <= hi)

    def out_of_range(self, v_mps):
        """Boolean mask, same shape as ``v_mps``: speeds (abs, m/s) outside ``v_range_mps``."""
        v = np.abs(np.asarray(v_mps, dtype=np.float64))
        lo, hi = self.v_range_mps
        return (v < lo) | (v > hi)

    def evaluate(self, v_mps, extrapolation=None):
        """The coefficient at normal impact speeds ``v_mps``.

        Parameters
        ----------
        v_mps : float or array_like
            Normal impact speeds, m/s (absolute values used).
        extrapolation : str, optional
            Override the curve's own ``extrapolation`` for this call.

        Returns
        -------
        float or ndarray
            Same shape as ``v_mps``.

        Raises
        ------
        ValueError
            With ``"error"`` extrapolation, if a speed is outside ``v_range_mps``.
        """
        curve = self
        if extrapolation is not None and extrapolation != self.extrapolation:
            curve = make_curve(
                self.model, self.params, quantity=self.quantity, pair=self.pair,
                v_range_mps=self.v_range_mps, extrapolation=extrapolation,
                table=self._table_dict(), source=self.source,
            )
        v = np.asarray(v_mps, dtype=np.float64)
        if curve.extrapolation == "error":
            bad = curve.out_of_range(v)
            if np.any(bad):
                first = float(np.abs(v[bad]).flat[0]) if v.ndim else float(abs(v))
                lo, hi = curve.v_range_mps
                raise ValueError(
                    f"v = {first:g} m/s: outside the {curve.quantity} curve's v_range_mps "
                    f"[{lo:g}, {hi:g}] and its extrapolation is 'error' "
                    "(use extrapolation 'clamp' or 'model' to allow it)"
                )
        k = curve.to_kernel()
        flat = np.ascontiguousarray(v).ravel()
        out = np.empty(flat.size, dtype=np.float64)
        _curve_values(k.model_id, k.params, k.table_v, k.table_value, flat, out)
        if v.ndim == 0:
            return float(out[0])
        return out.reshape(v.shape)

    def to_kernel(self):
        """Flatten for numba: a :class:`KernelCurve` for :func:`curve_value`."""
        lo, hi = self.v_range_mps
        header = [float(EXTRAPOLATIONS[self.extrapolation]), float(lo), float(hi)]
        mid = MODEL_IDS[self.model]
        empty = np.zeros(0, dtype=np.float64)
        if mid == ModelId.TABLE:
            fb = self.params.get("fallback")
            if fb:
                fid = MODEL_IDS[fb["model"]]
                tail = [float(fid)] + [float(fb["params"][n]) for n in PARAM_NAMES[fid]]
            else:
                tail = [-1.0]
            return KernelCurve(
                int(mid),
                np.array(header + tail, dtype=np.float64),
                np.ascontiguousarray(self.table_v_mps, dtype=np.float64),
                np.ascontiguousarray(self.table_value, dtype=np.float64),
            )
        tail = [float(self.params[n]) for n in PARAM_NAMES[mid]]
        return KernelCurve(int(mid), np.array(header + tail, dtype=np.float64), empty, empty.copy())

    # ---- serialisation
    def _table_dict(self):
        if self.table_v_mps is None:
            return None
        t = {"v_mps": self.table_v_mps.tolist(), "value": self.table_value.tolist()}
        if self.table_err is not None:
            t["err"] = self.table_err.tolist()
        return t

    def to_dict(self):
        """The curve-file object (JSON-ready)."""
        lo, hi = self.v_range_mps
        d = {
            "schema": SCHEMA,
            "quantity": self.quantity,
            "pair": self.pair,
            "model": self.model,
            "params": json.loads(json.dumps(self.params)),
            "v_range_mps": [float(lo), None if math.isinf(hi) else float(hi)],
            "extrapolation": self.extrapolation,
        }
        t = self._table_dict()
        if t is not None:
            d["table"] = t
        d["source"] = dict(self.source)
        return d


def curve_from_dict(d, origin=""):
    """Validate a curve-file object and return a :class:`Curve`.

    Parameters
    ----------
    d : dict
        The parsed JSON.
    origin : str
        Where it came from (a path), used in error messages.

    Raises
    ------
    ValueError
        Naming the key, the value and what is allowed.
    """
    if not isinstance(d, dict):
        raise ValueError(f"curve{_where(origin)}: must be a JSON object, got {type(d).__name__}")
    unknown = sorted(set(d) - set(TOP_KEYS))
    if unknown:
        raise ValueError(f"{unknown[0]}{_where(origin)}: unknown key; allowed: {', '.join(TOP_KEYS)}")
    if d.get("schema") != SCHEMA:
        raise ValueError(f"schema = {d.get('schema')!r}{_where(origin)}: must be {SCHEMA!r}")
    quantity = d.get("quantity")
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity = {quantity!r}{_where(origin)}: must be one of {', '.join(QUANTITIES)}")
    pair = d.get("pair", "ball-plate")
    if not isinstance(pair, str) or not pair:
        raise ValueError(f"pair = {pair!r}{_where(origin)}: must be a non-empty string such as 'ball-plate'")
    model = d.get("model")
    if model not in MODEL_IDS:
        raise ValueError(f"model = {model!r}{_where(origin)}: must be one of {', '.join(MODEL_IDS)}")
    extrapolation = d.get("extrapolation", DEFAULT_EXTRAPOLATION)
    if extrapolation not in EXTRAPOLATIONS:
        raise ValueError(
            f"extrapolation = {extrapolation!r}{_where(origin)}: must be one of {', '.join(EXTRAPOLATIONS)}"
        )
    table = None
    if d.get("table") is not None:
        table = _check_table(d["table"], quantity, origin)
    raw_params = d.get("params", {})
    if model == "table":
        if table is None:
            raise ValueError(f"table{_where(origin)}: missing (model 'table' needs table.v_mps and table.value)")
        if not isinstance(raw_params, dict):
            raise ValueError(f"params = {raw_params!r}{_where(origin)}: must be an object")
        unknown = sorted(set(raw_params) - {"fallback"})
        if unknown:
            raise ValueError(f"params.{unknown[0]}{_where(origin)}: unknown key of a table; allowed: fallback")
        params = {}
        fb = raw_params.get("fallback")
        if fb is not None:
            if not isinstance(fb, dict) or set(fb) - {"model", "params"}:
                raise ValueError(
                    f"params.fallback = {fb!r}{_where(origin)}: must be {{'model': NAME, 'params': {{...}}}}"
                )
            fb_model = fb.get("model")
            if fb_model not in MODEL_IDS or fb_model == "table":
                allowed = ", ".join(m for m in MODEL_IDS if m != "table")
                raise ValueError(f"params.fallback.model = {fb_model!r}{_where(origin)}: must be one of {allowed}")
            fb_params = _check_params(fb_model, fb.get("params", {}), quantity, origin, "params.fallback.params")
            params = {"fallback": {"model": fb_model, "params": fb_params}}
        elif extrapolation == "model":
            raise ValueError(
                f"extrapolation = 'model'{_where(origin)}: a table needs params.fallback "
                "(the law to use outside the table); or use 'clamp' or 'error'"
            )
    else:
        params = _check_params(model, raw_params, quantity, origin)
    if "v_range_mps" in d and d["v_range_mps"] is not None:
        vr = d["v_range_mps"]
        if not isinstance(vr, (list, tuple)) or len(vr) != 2:
            raise ValueError(f"v_range_mps = {vr!r}{_where(origin)}: must be [lo, hi] in m/s (hi may be null)")
        lo = _number(vr[0], "v_range_mps[0]", origin)
        hi = math.inf if vr[1] is None else _number(vr[1], "v_range_mps[1]", origin)
        if not (0 <= lo <= hi):
            raise ValueError(f"v_range_mps = {vr!r}{_where(origin)}: must satisfy 0 <= lo <= hi (m/s)")
    elif table is not None and model == "table":
        lo, hi = float(table[0][0]), float(table[0][-1])
    else:
        lo, hi = 0.0, math.inf
    source = d.get("source", {})
    if source is None:
        source = {}
    if not isinstance(source, dict):
        raise ValueError(f"source = {source!r}{_where(origin)}: must be an object")
    tv, tval, terr = table if table is not None else (None, None, None)
    return Curve(
        quantity=quantity, pair=pair, model=model, params=params, v_range_mps=(lo, hi),
        extrapolation=extrapolation, table_v_mps=tv, table_value=tval, table_err=terr,
        source=source,
    )


def make_curve(model, params=None, *, quantity="e_n", pair="ball-plate", v_range_mps=None,
               extrapolation=DEFAULT_EXTRAPOLATION, table=None, source=None):
    """Build and validate a :class:`Curve` from Python values.

    Parameters
    ----------
    model : str
        Curve-file model name (``"constant"``, ``"power"``, ``"viscoelastic"``,
        ``"thornton"``, ``"exponential"``, ``"table"``).
    params : dict, optional
        Law parameters (SI); see :data:`restitution.models.PARAM_NAMES`.
    quantity, pair, extrapolation : str
        As in the file.
    v_range_mps : (float, float), optional
        Covered speeds, m/s; ``hi`` may be ``None`` or ``inf``.
    table : dict, optional
        ``{"v_mps": ..., "value": ..., "err": ...}`` (arrays allowed).
    source : dict, optional
        Provenance.
    """
    d = {"schema": SCHEMA, "quantity": quantity, "pair": pair, "model": model,
         "params": {} if params is None else _plain(params), "extrapolation": extrapolation}
    if v_range_mps is not None:
        lo, hi = v_range_mps
        d["v_range_mps"] = [float(lo), None if hi is None or math.isinf(hi) else float(hi)]
    if table is not None:
        d["table"] = {k: (None if v is None else np.asarray(v, dtype=float).tolist()) for k, v in table.items()}
    if source is not None:
        d["source"] = source
    return curve_from_dict(d)


def constant_curve(value, quantity="e_n", pair="ball-plate"):
    """A constant curve, so that callers can treat a plain number like a curve file."""
    return make_curve("constant", {"value": float(value)}, quantity=quantity, pair=pair)


def _plain(obj):
    """numpy scalars -> Python floats, recursively (for JSON)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def load_curve(path):
    """Read and validate a curve file.

    Parameters
    ----------
    path : str or os.PathLike
        A ``ballmill.curve/1`` JSON file.

    Returns
    -------
    Curve

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If it is not JSON or not a valid curve (the message names the key).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"curve file {path!r}: not found")
    with open(path, encoding="utf-8") as fh:
        try:
            d = json.load(fh)
        except json.JSONDecodeError as exc:
            raise ValueError(f"curve file {path!r}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    return curve_from_dict(d, origin=path)


def save_curve(path, curve):
    """Write ``curve`` to ``path`` as JSON, atomically (temporary file, then rename).

    Parameters
    ----------
    path : str or os.PathLike
        Destination; its folder must exist. An existing file is replaced.
    curve : Curve or dict
        A curve, or a curve-file object (validated first).

    Returns
    -------
    Curve
        The curve written.
    """
    if not isinstance(curve, Curve):
        curve = curve_from_dict(_plain(curve))
    from restitution.tables import atomic_write

    text = json.dumps(_plain(curve.to_dict()), indent=2) + "\n"

    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    atomic_write(path, write, ".json")
    return curve
