"""Normal-restitution laws used by the drop-test renderer.

A law is a small frozen description ``Law(model, params)`` that maps an impact
speed ``v`` (normal approach speed, m/s, positive) to a coefficient of normal
restitution ``e_n`` in [0, 1]. The renderer needs only a few formulas, so they
are written here (physics.md section 2) rather than imported from
``restitution``, which the renderer must not wait for:

* ``constant``: ``e_n`` for every impact;
* ``viscoelastic``: the rational form of physics.md 2.2 with ``x = sqrt(beta_v) v**0.1``;
* ``power``: ``e_n = min(1, (v / v_c_mps) ** -p)`` (physics.md 2.4 d);
* ``thornton``: elastic-perfectly plastic, yield speed ``v_y_mps``, times ``e_el`` (physics.md 2.3);
* ``exponential``: ``e_inf + (e0 - e_inf) exp(-v / v_star_mps)`` (physics.md 2.4 e);
* ``table``: linear interpolation in a table of ``v_mps`` -> ``value``, held
  constant outside the table's range.

A curve file (design.md, schema ``ballmill.curve/1``) names one of these models.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MODELS = ("constant", "viscoelastic", "power", "thornton", "exponential", "table")


@dataclass(frozen=True)
class Law:
    """A normal-restitution law ``e_n(v)``.

    Attributes
    ----------
    model : str
        One of ``MODELS``.
    params : dict
        Model parameters (SI): ``e_n`` (constant), ``beta_v`` in (s/m)**0.2
        (viscoelastic), ``v_c_mps`` and ``p`` (power), ``v_mps`` and ``value``
        lists (table).
    source : str or None
        The curve file the law came from, if any.
    """

    model: str
    params: dict = field(default_factory=dict)
    source: str | None = None

    def __call__(self, v_mps: float) -> float:
        """Return ``e_n`` at normal impact speed ``v_mps`` (m/s, >= 0), clamped to [0, 1]."""
        v = abs(float(v_mps))
        p = self.params
        if self.model == "constant":
            e = p["e_n"]
        elif self.model == "viscoelastic":
            x = math.sqrt(p["beta_v"]) * v**0.1
            num = 1.0 + 0.501086 * x
            e = num / (num + 1.15345 * x**2 + 0.577977 * x**3 + 0.532178 * x**4)
        elif self.model == "power":
            e = 1.0 if v <= 0.0 else min(1.0, (v / p["v_c_mps"]) ** (-p["p"]))
        elif self.model == "thornton":
            e = p["e_el"]
            if v > p["v_y_mps"]:
                r = p["v_y_mps"] / v
                e *= (math.sqrt(6.0 * math.sqrt(3.0) / 5.0) * math.sqrt(1.0 - r * r / 6.0)
                      * (r / (r + 2.0 * math.sqrt(6.0 / 5.0 - r * r / 5.0))) ** 0.25)
        elif self.model == "exponential":
            e = p["e_inf"] + (p["e0"] - p["e_inf"]) * math.exp(-v / p["v_star_mps"])
        else:  # table
            e = float(np.interp(v, p["v_mps"], p["value"]))
        return min(1.0, max(0.0, float(e)))

    def to_json(self) -> dict:
        """Return the law as a JSON-ready dict (for truth.json)."""
        out = {"model": self.model, "params": dict(self.params)}
        if self.source is not None:
            out["source"] = self.source
        return out


def _number(name: str, value, lo: float, hi: float, lo_open: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: must be a number") from None
    if not math.isfinite(x) or x > hi or x < lo or (lo_open and x == lo):
        bracket = "(" if lo_open else "["
        raise ValueError(f"{name} = {value!r}: must be within {bracket}{lo:g}, {hi:g}]")
    return x


def _from_mapping(spec: dict, e_n: float, where: str, source: str | None = None,
                  inline: bool = True) -> Law:
    model = spec.get("model")
    if model not in MODELS:
        raise ValueError(f"{where} model = {model!r}: allowed are {', '.join(MODELS)}")
    params = dict(spec.get("params") or {})
    if inline:  # a dict given inline may carry its parameters at the top level
        params.update({k: v for k, v in spec.items() if k not in ("model", "params", "table")})
    if model == "constant":
        e = params.get("e_n", params.get("value", e_n))
        return Law("constant", {"e_n": _number(f"{where} e_n", e, 0.0, 1.0)}, source)
    if model == "viscoelastic":
        if "beta_v" not in params:
            raise ValueError(f"{where} viscoelastic law needs beta_v in (s/m)^0.2 (>= 0)")
        b = _number(f"{where} beta_v", params["beta_v"], 0.0, 10.0)
        return Law("viscoelastic", {"beta_v": b}, source)
    if model == "power":
        for key in ("v_c_mps", "p"):
            if key not in params:
                raise ValueError(f"{where} power law needs v_c_mps (m/s, > 0) and p (>= 0)")
        vc = _number(f"{where} v_c_mps", params["v_c_mps"], 0.0, 1e6, lo_open=True)
        pp = _number(f"{where} p", params["p"], 0.0, 10.0)
        return Law("power", {"v_c_mps": vc, "p": pp}, source)
    if model == "thornton":
        if "v_y_mps" not in params:
            raise ValueError(f"{where} thornton law needs v_y_mps (m/s, > 0) and optionally e_el")
        vy = _number(f"{where} v_y_mps", params["v_y_mps"], 0.0, 1e6, lo_open=True)
        eel = _number(f"{where} e_el", params.get("e_el", 1.0), 0.0, 1.0)
        return Law("thornton", {"v_y_mps": vy, "e_el": eel}, source)
    if model == "exponential":
        for key in ("e0", "e_inf", "v_star_mps"):
            if key not in params:
                raise ValueError(f"{where} exponential law needs e0, e_inf (0..1) and "
                                 f"v_star_mps (m/s, > 0)")
        return Law("exponential", {
            "e0": _number(f"{where} e0", params["e0"], 0.0, 1.0),
            "e_inf": _number(f"{where} e_inf", params["e_inf"], 0.0, 1.0),
            "v_star_mps": _number(f"{where} v_star_mps", params["v_star_mps"], 0.0, 1e6,
                                  lo_open=True)}, source)
    table = spec.get("table") or params
    try:
        v = np.asarray(table["v_mps"], dtype=float)
        val = np.asarray(table["value"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{where} table law needs lists v_mps and value of equal length") from None
    if v.ndim != 1 or v.shape != val.shape or v.size < 1 or np.any(np.diff(v) <= 0):
        raise ValueError(f"{where} table: v_mps must increase strictly and match value in length")
    if np.any(val < 0) or np.any(val > 1) or not np.all(np.isfinite(val)):
        raise ValueError(f"{where} table: every value must be within [0, 1]")
    return Law("table", {"v_mps": v.tolist(), "value": val.tolist()}, source)


def make_law(law, e_n: float = 0.9) -> Law:
    """Build a :class:`Law` from the renderer's ``law`` option.

    Parameters
    ----------
    law : str, dict or path
        ``"constant"`` (uses ``e_n``), ``"viscoelastic"``/``"power"`` are not
        enough on their own (they need parameters: pass a dict such as
        ``{"model": "viscoelastic", "beta_v": 0.05}``), or the path of a curve
        file (JSON, schema ``ballmill.curve/1``).
    e_n : float
        Constant normal restitution in [0, 1] for ``law="constant"``.

    Raises
    ------
    ValueError, FileNotFoundError
        With a one-line message naming the option and what is allowed.
    """
    e_n = _number("e_n", e_n, 0.0, 1.0)
    if isinstance(law, Law):
        return law
    if isinstance(law, dict):
        return _from_mapping(law, e_n, "law")
    if isinstance(law, (str, Path)):
        s = str(law)
        if s.lstrip().startswith("{"):
            try:
                spec = json.loads(s)
            except json.JSONDecodeError as exc:
                raise ValueError(f"law = {s!r}: not valid JSON ({exc.msg})") from None
            if not isinstance(spec, dict):
                raise ValueError(f"law = {s!r}: give a JSON object with 'model'")
            return _from_mapping(spec, e_n, "law")
        if s == "constant":
            return Law("constant", {"e_n": e_n})
        if s in MODELS:
            raise ValueError(f"law = {s!r}: give its parameters as a dict, "
                             f"e.g. {{'model': 'viscoelastic', 'beta_v': 0.05}}, or a curve file")
        path = Path(s)
        if path.suffix.lower() != ".json":
            raise ValueError(f"law = {s!r}: allowed are 'constant', a dict with 'model', "
                             f"or a curve file *.json")
        if not path.is_file():
            raise FileNotFoundError(f"law = {s!r}: curve file not found")
        try:
            spec = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"law = {s!r}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
        if not isinstance(spec, dict):
            raise ValueError(f"law = {s!r}: a curve file holds a JSON object")
        if spec.get("quantity", "e_n") != "e_n":
            raise ValueError(f"law = {s!r}: quantity = {spec.get('quantity')!r}, must be 'e_n'")
        return _from_mapping(spec, e_n, f"law file {path.name}:", source=str(path), inline=False)
    raise ValueError(f"law = {law!r}: allowed are 'constant', a dict with 'model', or a curve file")
