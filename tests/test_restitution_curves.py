"""Curve files: validation messages, evaluation, extrapolation, kernels, atomic save."""

import json
import math
import os

import numpy as np
import pytest
from numba import njit

from restitution import curves as c
from restitution.models import ModelId, evaluate_array

TABLE = {"v_mps": [0.3, 0.8, 1.5, 3.0], "value": [0.95, 0.9, 0.86, 0.8], "err": [0.01, 0.01, 0.005, 0.004]}


def base(**kw):
    d = {"schema": "ballmill.curve/1", "quantity": "e_n", "pair": "ball-plate",
         "model": "power", "params": {"v_c_mps": 0.2, "p": 0.1}, "v_range_mps": [0.3, 3.0]}
    d.update(kw)
    return d


@pytest.mark.parametrize("model, params", [
    ("constant", {"value": 0.9}),
    ("power", {"v_c_mps": 0.2, "p": 0.1}),
    ("viscoelastic", {"beta_v": 0.05}),
    ("thornton", {"v_y_mps": 0.4, "e_el": 0.97}),
    ("exponential", {"e0": 0.97, "e_inf": 0.7, "v_star_mps": 1.2}),
])
def test_round_trip_and_model_evaluation(tmp_path, model, params):
    cur = c.make_curve(model, params, v_range_mps=(0.1, 5.0), extrapolation="model", table=TABLE,
                       source={"test": 1})
    path = tmp_path / "k.json"
    c.save_curve(path, cur)
    assert os.listdir(tmp_path) == ["k.json"]  # no temporary left behind
    back = c.load_curve(path)
    assert back.to_dict() == cur.to_dict()
    v = np.linspace(0.0, 8.0, 33)
    mid = c.MODEL_IDS[model]
    want = evaluate_array(mid, [back.params[n] for n in c.PARAM_NAMES[mid]], v)
    np.testing.assert_allclose(back.evaluate(v), want, rtol=1e-14)


def test_thornton_e_el_defaults_to_one():
    cur = c.curve_from_dict(base(model="thornton", params={"v_y_mps": 0.4}))
    assert cur.params == {"v_y_mps": 0.4, "e_el": 1.0}


def test_table_interpolates_linearly_and_clamps_by_default():
    cur = c.curve_from_dict(base(model="table", params={}, table=TABLE, v_range_mps=None))
    assert cur.extrapolation == "clamp"
    assert cur.v_range_mps == (0.3, 3.0)
    v = np.array([0.0, 0.3, 0.5, 1.0, 2.9, 3.0, 10.0])
    np.testing.assert_allclose(cur.evaluate(v), np.interp(v, TABLE["v_mps"], TABLE["value"]), rtol=1e-14)
    assert cur.covers(0.3, 3.0) and not cur.covers(0.2, 1.0) and not cur.covers(1.0, 3.1)
    assert cur.out_of_range([0.1, 1.0, 4.0]).tolist() == [True, False, True]


def test_table_model_extrapolation_uses_fallback():
    fb = {"model": "viscoelastic", "params": {"beta_v": 0.05}}
    cur = c.curve_from_dict(base(model="table", params={"fallback": fb}, table=TABLE,
                                 v_range_mps=None, extrapolation="model"))
    v = np.array([0.05, 5.0])
    np.testing.assert_allclose(cur.evaluate(v), evaluate_array(ModelId.VISCOELASTIC, [0.05], v))
    assert cur.evaluate(1.0) == pytest.approx(np.interp(1.0, TABLE["v_mps"], TABLE["value"]))


def test_analytic_clamp_and_error_extrapolation():
    cur = c.curve_from_dict(base())
    e = lambda v: float(evaluate_array(ModelId.POWER, [0.2, 0.1], v))  # noqa: E731
    assert cur.evaluate(10.0) == pytest.approx(e(3.0))
    assert cur.evaluate(0.01) == pytest.approx(e(0.3))
    assert cur.evaluate(10.0, extrapolation="model") == pytest.approx(e(10.0))
    strict = c.curve_from_dict(base(extrapolation="error"))
    assert strict.evaluate(1.0) == pytest.approx(e(1.0))
    with pytest.raises(ValueError, match=r"v = 4 m/s: outside .*\[0.3, 3\].*'error'"):
        strict.evaluate([1.0, 4.0])
    k = strict.to_kernel()
    assert math.isnan(c.curve_value(k.model_id, k.params, k.table_v, k.table_value, 4.0))


def test_kernel_matches_evaluate_inside_njit():
    @njit
    def run(model_id, params, tv, tval, v, out):
        for i in range(v.size):
            out[i] = c.curve_value(model_id, params, tv, tval, v[i])

    v = np.linspace(0, 6, 41)
    for d in (base(), base(model="table", params={}, table=TABLE, v_range_mps=None),
              base(model="viscoelastic", params={"beta_v": 0.1}, extrapolation="model")):
        cur = c.curve_from_dict(d)
        k = cur.to_kernel()
        model_id, params, tv, tval = k  # unpacks as four values
        out = np.empty_like(v)
        run(model_id, params, tv, tval, v, out)
        np.testing.assert_allclose(out, cur.evaluate(v), rtol=1e-15)


def test_constant_accepts_quantity_name_as_value():
    assert c.curve_from_dict(base(model="constant", params={"e_n": 0.8})).params == {"value": 0.8}
    et = c.curve_from_dict(base(quantity="e_t", model="constant", params={"e_t": -0.2}))
    assert et.evaluate(2.0) == -0.2


def test_constant_curve_helper():
    cur = c.constant_curve(0.5, quantity="e_t")
    assert cur.evaluate(7.0) == 0.5 and cur.covers(0, 1e9)
    assert c.constant_curve(-0.3, quantity="e_t").evaluate(1.0) == -0.3


@pytest.mark.parametrize("change, pattern", [
    ({"schema": "ballmill.curve/0"}, r"schema = 'ballmill.curve/0'.*must be 'ballmill.curve/1'"),
    ({"quantity": "e"}, r"quantity = 'e'.*e_n, e_t"),
    ({"model": "hertz"}, r"model = 'hertz'.*must be one of constant, power.*table"),
    ({"extrapolation": "linear"}, r"extrapolation = 'linear'.*clamp, model, error"),
    ({"params": {"v_c_mps": -1, "p": 0.1}}, r"params.v_c_mps = -1.0.*> 0"),
    ({"params": {"v_c_mps": 1}}, r"params.p.*missing"),
    ({"params": {"v_c_mps": 1, "p": 0.1, "q": 2}}, r"params.q.*unknown.*v_c_mps, p"),
    ({"params": {"v_c_mps": "fast", "p": 0.1}}, r"params.v_c_mps = 'fast'.*number"),
    ({"v_range_mps": [2, 1]}, r"v_range_mps = \[2, 1\].*lo <= hi"),
    ({"colour": "red"}, r"colour.*unknown key"),
    ({"model": "constant", "params": {"value": 1.2}}, r"params.value = 1.2.*\[0, 1\]"),
    ({"model": "constant", "params": {"e": 0.9}}, r"params.e.*unknown.*allowed: value"),
    ({"model": "table", "params": {}}, r"table.*missing"),
    ({"model": "table", "params": {}, "table": {"v_mps": [1, 0.5], "value": [0.9, 0.9]}}, r"strictly increasing"),
    ({"model": "table", "params": {}, "table": {"v_mps": [1, 2], "value": [0.9]}}, r"table.value has 1"),
    ({"model": "table", "params": {}, "table": TABLE, "extrapolation": "model"}, r"params.fallback"),
    ({"model": "table", "params": {"fallback": {"model": "table"}}, "table": TABLE}, r"fallback.model"),
])
def test_validation_names_key_value_and_allowed(change, pattern):
    with pytest.raises(ValueError, match=pattern):
        c.curve_from_dict(base(**change), origin="k.json")


def test_load_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        c.load_curve(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        c.load_curve(bad)
    bad.write_text(json.dumps(base(quantity="x")))
    with pytest.raises(ValueError, match=r"quantity = 'x' in .*bad.json"):
        c.load_curve(bad)


def test_save_refuses_invalid_and_keeps_old_file(tmp_path):
    path = tmp_path / "k.json"
    c.save_curve(path, base())
    before = path.read_text()
    with pytest.raises(ValueError):
        c.save_curve(path, base(quantity="bad"))
    assert path.read_text() == before
    assert json.loads(before)["v_range_mps"] == [0.3, 3.0]
    c.save_curve(path, base(v_range_mps=[0.0, None]))
    assert json.loads(path.read_text())["v_range_mps"] == [0.0, None]
    assert c.load_curve(path).v_range_mps == (0.0, math.inf)
