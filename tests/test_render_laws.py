"""Restitution laws of the drop renderer against the formulas of physics.md, and curve files."""

import json
import math

import pytest

from data_samples.laws import make_law


def viscoelastic(v, b):
    x = math.sqrt(b) * v**0.1
    return (1 + 0.501086 * x) / (1 + 0.501086 * x + 1.15345 * x**2 + 0.577977 * x**3
                                 + 0.532178 * x**4)


def thornton(v, vy, e_el):
    if v <= vy:
        return e_el
    r = vy / v
    return e_el * (6 * 3**0.5 / 5) ** 0.5 * (1 - r * r / 6) ** 0.5 * (
        r / (r + 2 * (6 / 5 - r * r / 5) ** 0.5)) ** 0.25


@pytest.mark.parametrize("spec, ref", [
    ({"model": "constant", "value": 0.7}, lambda v: 0.7),
    ({"model": "viscoelastic", "beta_v": 0.05}, lambda v: viscoelastic(v, 0.05)),
    ({"model": "power", "v_c_mps": 0.4, "p": 0.25}, lambda v: min(1.0, (v / 0.4) ** -0.25)),
    ({"model": "thornton", "v_y_mps": 0.5, "e_el": 0.97}, lambda v: thornton(v, 0.5, 0.97)),
    ({"model": "exponential", "e0": 0.95, "e_inf": 0.6, "v_star_mps": 2.0},
     lambda v: 0.6 + 0.35 * math.exp(-v / 2.0)),
    ({"model": "table", "v_mps": [0.5, 1.0, 3.0], "value": [0.95, 0.9, 0.8]},
     lambda v: 0.95 if v <= 0.5 else (0.8 if v >= 3 else
                                      (0.95 - 0.1 * (v - 0.5) if v <= 1 else 0.9 - 0.05 * (v - 1)))),
])
def test_laws_match_reference_inline_and_from_curve_file(tmp_path, spec, ref):
    inline = make_law(spec)
    params = {k: v for k, v in spec.items() if k != "model"}
    curve = {"schema": "ballmill.curve/1", "quantity": "e_n", "pair": "ball-plate",
             "model": spec["model"], "params": {} if spec["model"] == "table" else params,
             "v_range_mps": [0.1, 5.0], "extrapolation": "hold",
             "source": {"note": "test"}}
    if spec["model"] == "table":
        curve["table"] = dict(params, err=[0.01, 0.01, 0.01])
    path = tmp_path / "curve.json"
    path.write_text(json.dumps(curve))
    from_file = make_law(str(path))
    as_json = make_law(json.dumps(spec))
    for v in (0.05, 0.3, 0.5, 0.77, 1.0, 2.2, 3.0, 7.5):
        assert inline(v) == pytest.approx(ref(v), rel=1e-12)
        assert from_file(v) == inline(v) == as_json(v)


def test_thornton_is_continuous_at_yield():
    law = make_law({"model": "thornton", "v_y_mps": 0.5})
    assert law(0.5 * (1 + 1e-9)) == pytest.approx(1.0, abs=1e-6)
    assert law(10.0) == pytest.approx(1.185 * (0.5 / 10) ** 0.25, rel=0.01)  # plastic limit


@pytest.mark.parametrize("law, needle", [
    ("viscoelastic", "give its parameters"),
    ({"model": "nope"}, "allowed are"),
    ({"model": "power", "v_c_mps": -1, "p": 0.2}, "v_c_mps"),
    ({"model": "constant", "value": 1.5}, "within [0, 1]"),
    ({"model": "table", "v_mps": [1, 0.5], "value": [0.9, 0.8]}, "increase"),
    ("{not json", "not valid JSON"),
])
def test_bad_laws_name_what_is_wrong(law, needle):
    with pytest.raises(ValueError, match="law") as ex:
        make_law(law)
    assert needle in str(ex.value) and "\n" not in str(ex.value)


@pytest.mark.parametrize("model, params", [("viscoelastic", {"beta_v": 0.07}),
                                           ("power", {"v_c_mps": 0.3, "p": 0.2}),
                                           ("constant", {"value": 0.8})])
def test_curve_files_written_by_restitution_agree(tmp_path, model, params):
    curves = pytest.importorskip("restitution.curves")
    path = tmp_path / "c.json"
    curve = curves.make_curve(model, params, v_range_mps=(0.05, 5.0))
    curves.save_curve(path, curve)
    law = make_law(str(path))
    for v in (0.1, 0.9, 2.5):
        assert law(v) == pytest.approx(float(curve.evaluate(v)), rel=1e-9)
