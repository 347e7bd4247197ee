"""Normal-restitution laws e_n(v) as numba-callable scalar functions.

Contract: every law is a pure function of the normal impact speed ``v``
(m/s, >= 0) and a flat float64 parameter vector whose layout is fixed per
law (:data:`PARAM_NAMES`). :func:`evaluate` dispatches on a :class:`ModelId`
and can be called from other ``@njit`` kernels (the simulator's collision
response); :func:`evaluate_array` is the vectorised numpy-facing wrapper.

Laws (formulas and references in docs/physics.md, section 2):

========================  ==========================================  =======================
model                      e_n(v)                                      params (SI)
========================  ==========================================  =======================
``CONSTANT``               value                                       [value]
``POWER``                  min(1, (v / v_c)^-p)                        [v_c_mps, p]
``VISCOELASTIC``           rational form in x = sqrt(beta_v) v^(1/10)  [beta_v]  ((s/m)^(1/5))
``THORNTON``               e_el * Thornton (1997) for v > v_y, e_el    [v_y_mps, e_el]
                           below
``EXPONENTIAL``            e_inf + (e0 - e_inf) exp(-v / v_star)       [e0, e_inf, v_star_mps]
========================  ==========================================  =======================

No law clips its result; the validation of parameters (``curves``) keeps
them within [0, 1] for the physical ranges of the parameters.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from numba import njit


class ModelId(IntEnum):
    """Identifier of an e_n(v) law, as passed to :func:`evaluate`.

    ``TABLE`` is not an analytic law: it marks a tabulated curve that
    ``restitution.curves`` evaluates by linear interpolation.
    """

    CONSTANT = 0
    POWER = 1
    VISCOELASTIC = 2
    THORNTON = 3
    EXPONENTIAL = 4
    TABLE = 5


#: Parameter-vector layout of each analytic law (names as in curve files).
PARAM_NAMES = {
    ModelId.CONSTANT: ("value",),
    ModelId.POWER: ("v_c_mps", "p"),
    ModelId.VISCOELASTIC: ("beta_v",),
    ModelId.THORNTON: ("v_y_mps", "e_el"),
    ModelId.EXPONENTIAL: ("e0", "e_inf", "v_star_mps"),
}

#: Defaults for optional parameters (a missing key takes this value).
PARAM_DEFAULTS = {ModelId.THORNTON: {"e_el": 1.0}}

#: Curve-file name of each model id.
MODEL_NAMES = {
    ModelId.CONSTANT: "constant",
    ModelId.POWER: "power",
    ModelId.VISCOELASTIC: "viscoelastic",
    ModelId.THORNTON: "thornton",
    ModelId.EXPONENTIAL: "exponential",
    ModelId.TABLE: "table",
}
MODEL_IDS = {name: mid for mid, name in MODEL_NAMES.items()}

# Plain ints for the kernels (numba folds module globals into constants).
_CONSTANT = int(ModelId.CONSTANT)
_POWER = int(ModelId.POWER)
_VISCOELASTIC = int(ModelId.VISCOELASTIC)
_THORNTON = int(ModelId.THORNTON)
_EXPONENTIAL = int(ModelId.EXPONENTIAL)

# Viscoelastic rational approximation (physics.md 2.2); x = sqrt(beta_v) v^(1/10).
_VE_A1 = 0.501086
_VE_B2 = 1.15345
_VE_B3 = 0.577977
_VE_B4 = 0.532178

#: Leading-order series coefficients of the viscoelastic law (Ramirez et al. 1999).
VISCOELASTIC_C1 = 1.15345
VISCOELASTIC_C2 = 0.6 * VISCOELASTIC_C1**2

_SQRT_6SQRT3_OVER_5 = np.sqrt(6.0 * np.sqrt(3.0) / 5.0)


@njit(cache=True)
def constant(v, value):
    """The same coefficient ``value`` at every speed ``v`` (m/s)."""
    return value


@njit(cache=True)
def power(v, v_c, p):
    """Bridges-type power law ``min(1, (v / v_c)^-p)``; 1 at ``v <= v_c``.

    Parameters
    ----------
    v : float
        Normal impact speed, m/s.
    v_c : float
        Speed below which the impact is elastic, m/s (> 0).
    p : float
        Exponent (>= 0); 1/4 is the fully plastic limit.
    """
    if v <= v_c:
        return 1.0
    return (v / v_c) ** (-p)


@njit(cache=True)
def viscoelastic(v, beta_v):
    """Viscoelastic spheres (Brilliantov et al. 1996), rational form of physics.md 2.2.

    Parameters
    ----------
    v : float
        Normal impact speed, m/s.
    beta_v : float
        Dissipation parameter, (s/m)^(1/5); 0 gives e_n = 1.

    Notes
    -----
    With ``x = sqrt(beta_v) v^(1/10)``:
    ``e = (1 + a1 x) / (1 + a1 x + b2 x^2 + b3 x^3 + b4 x^4)``, which tends to
    1 as ``v -> 0`` and agrees with the series ``1 - C1 beta_v v^(1/5) + ...``
    to leading order.
    """
    if v <= 0.0 or beta_v <= 0.0:
        return 1.0
    x = np.sqrt(beta_v) * v**0.1
    num = 1.0 + _VE_A1 * x
    x2 = x * x
    return num / (num + _VE_B2 * x2 + _VE_B3 * x2 * x + _VE_B4 * x2 * x2)


@njit(cache=True)
def thornton(v, v_y, e_el):
    """Elastic-perfectly plastic impact (Thornton 1997), physics.md 2.3.

    Parameters
    ----------
    v : float
        Normal impact speed, m/s.
    v_y : float
        Yield speed, m/s (> 0): below it the impact is elastic.
    e_el : float
        Constant factor in (0, 1] for losses the law does not contain
        (1 = pure Thornton).

    Notes
    -----
    For ``v > v_y`` with ``r = v_y / v``:
    ``e = sqrt(6 sqrt3 / 5) sqrt(1 - r^2/6) (r / (r + 2 sqrt(6/5 - r^2/5)))^(1/4)``,
    continuous at ``v_y`` (e = 1) and ``-> 1.185 (v_y / v)^(1/4)`` for ``v >> v_y``.
    """
    if v <= v_y:
        return e_el
    r = v_y / v
    r2 = r * r
    core = _SQRT_6SQRT3_OVER_5 * np.sqrt(1.0 - r2 / 6.0)
    core *= (r / (r + 2.0 * np.sqrt(1.2 - 0.2 * r2))) ** 0.25
    return e_el * core


@njit(cache=True)
def exponential(v, e0, e_inf, v_star):
    """``e_inf + (e0 - e_inf) exp(-v / v_star)`` (physics.md 2.4 e); speeds in m/s."""
    return e_inf + (e0 - e_inf) * np.exp(-v / v_star)


@njit(cache=True)
def evaluate(model_id, params, v):
    """e_n of law ``model_id`` at normal impact speed ``v``.

    Parameters
    ----------
    model_id : int
        A :class:`ModelId` other than ``TABLE``.
    params : ndarray, shape (n_params,), float64
        Parameters in the layout of :data:`PARAM_NAMES`, SI units.
    v : float
        Normal impact speed, m/s (the absolute value is used).

    Returns
    -------
    float
        e_n; NaN for an unknown ``model_id`` (kernels cannot raise usefully).
    """
    v = abs(v)
    if model_id == _CONSTANT:
        return constant(v, params[0])
    if model_id == _POWER:
        return power(v, params[0], params[1])
    if model_id == _VISCOELASTIC:
        return viscoelastic(v, params[0])
    if model_id == _THORNTON:
        return thornton(v, params[0], params[1])
    if model_id == _EXPONENTIAL:
        return exponential(v, params[0], params[1], params[2])
    return np.nan


@njit(cache=True)
def _evaluate_many(model_id, params, v, out):
    for i in range(v.size):
        out[i] = evaluate(model_id, params, v[i])


def evaluate_array(model_id, params, v):
    """Vectorised :func:`evaluate`.

    Parameters
    ----------
    model_id : int or ModelId
        Analytic law (not ``TABLE``).
    params : array_like, shape (n_params,)
        Parameters, SI units, layout of :data:`PARAM_NAMES`.
    v : array_like, any shape
        Normal impact speeds, m/s.

    Returns
    -------
    ndarray, same shape as ``v``, float64
        e_n at each speed.
    """
    model_id = int(model_id)
    if model_id not in PARAM_NAMES:
        raise ValueError(
            f"model_id = {model_id}: must be one of "
            + ", ".join(f"{int(m)} ({MODEL_NAMES[m]})" for m in PARAM_NAMES)
        )
    p = np.ascontiguousarray(params, dtype=np.float64).ravel()
    need = len(PARAM_NAMES[ModelId(model_id)])
    if p.size != need:
        raise ValueError(
            f"params has {p.size} values for model {MODEL_NAMES[ModelId(model_id)]}: "
            f"need {need} ({', '.join(PARAM_NAMES[ModelId(model_id)])})"
        )
    v_arr = np.asarray(v, dtype=np.float64)
    flat = np.ascontiguousarray(v_arr).ravel()
    out = np.empty(flat.size, dtype=np.float64)
    _evaluate_many(model_id, p, flat, out)
    return out.reshape(v_arr.shape)
