"""e_n(v) laws against their direct formulas and their known limits."""

import math

import numpy as np
import pytest
from numba import njit

from restitution import models as m
from restitution.models import ModelId, evaluate_array


def naive_thornton(v, v_y, e_el=1.0):
    if v <= v_y:
        return e_el
    r = v_y / v
    a = math.sqrt(6 * math.sqrt(3) / 5)
    b = math.sqrt(1 - r * r / 6)
    c = (r / (r + 2 * math.sqrt(6 / 5 - r * r / 5))) ** 0.25
    return e_el * a * b * c


def naive_viscoelastic(v, beta):
    x = math.sqrt(beta) * v ** 0.1
    num = 1 + 0.501086 * x
    return num / (num + 1.15345 * x**2 + 0.577977 * x**3 + 0.532178 * x**4)


SPEEDS = np.array([0.0, 1e-4, 0.03, 0.2, 0.5, 1.0, 2.5, 7.0, 30.0])


def test_constant_and_exponential_direct():
    assert np.all(evaluate_array(ModelId.CONSTANT, [0.87], SPEEDS) == 0.87)
    e0, einf, vs = 0.97, 0.6, 1.3
    want = [einf + (e0 - einf) * math.exp(-v / vs) for v in SPEEDS]
    np.testing.assert_allclose(evaluate_array(ModelId.EXPONENTIAL, [e0, einf, vs], SPEEDS), want, rtol=1e-14)


def test_power_law_direct_and_capped():
    v_c, p = 0.4, 0.25
    got = evaluate_array(ModelId.POWER, [v_c, p], SPEEDS)
    want = [min(1.0, (v / v_c) ** -p) if v > 0 else 1.0 for v in SPEEDS]
    np.testing.assert_allclose(got, want, rtol=1e-14)
    assert np.all(got <= 1.0)
    assert got[SPEEDS <= v_c].tolist() == [1.0] * int(np.sum(SPEEDS <= v_c))


def test_viscoelastic_direct_and_limits():
    beta = 0.08
    got = evaluate_array(ModelId.VISCOELASTIC, [beta], SPEEDS)
    want = [naive_viscoelastic(v, beta) if v > 0 else 1.0 for v in SPEEDS]
    np.testing.assert_allclose(got, want, rtol=1e-13)
    assert got[0] == 1.0  # e -> 1 as v -> 0
    assert np.all(np.diff(got) < 0)  # monotone falling with speed
    assert evaluate_array(ModelId.VISCOELASTIC, [0.0], 3.0) == 1.0


@pytest.mark.parametrize("v", [0.1, 1.0, 5.0])
def test_viscoelastic_matches_leading_order_series(v):
    # e = 1 - C1 b v^(1/5) + C2 b^2 v^(2/5) + O(x^5), x = sqrt(b) v^(1/10): the
    # difference must shrink faster than the second-order term as b -> 0.
    ratios = []
    for beta in (1e-2, 1e-3, 1e-4):
        series = 1 - m.VISCOELASTIC_C1 * beta * v**0.2 + m.VISCOELASTIC_C2 * (beta * v**0.2) ** 2
        x = math.sqrt(beta) * v**0.1
        diff = abs(float(evaluate_array(ModelId.VISCOELASTIC, [beta], v)) - series)
        assert diff <= 0.5 * x**5
        ratios.append(diff / (m.VISCOELASTIC_C2 * x**4))
    assert ratios[0] > ratios[1] > ratios[2]
    assert ratios[2] < 0.01


def test_series_constants():
    c1 = math.sqrt(math.pi) * math.gamma(0.6) / (2**0.2 * 5**0.4 * math.gamma(2.1))
    assert m.VISCOELASTIC_C1 == pytest.approx(c1, rel=1e-5)
    assert m.VISCOELASTIC_C2 == pytest.approx(0.79827, rel=1e-5)


def test_thornton_direct_continuity_and_asymptote():
    v_y = 0.5
    got = evaluate_array(ModelId.THORNTON, [v_y, 1.0], SPEEDS)
    np.testing.assert_allclose(got, [naive_thornton(v, v_y) for v in SPEEDS], rtol=1e-13)
    # continuous at v_y from above
    assert float(evaluate_array(ModelId.THORNTON, [v_y, 1.0], v_y * (1 + 1e-10))) == pytest.approx(1.0, abs=1e-9)
    # asymptote 1.185 (v_y/v)^(1/4)
    for v in (1e4, 1e6):
        ratio = float(evaluate_array(ModelId.THORNTON, [v_y, 1.0], v)) / (1.185 * (v_y / v) ** 0.25)
        assert ratio == pytest.approx(1.0, abs=2e-3)
    # physics.md example for v_y = 0.5 m/s
    np.testing.assert_allclose(evaluate_array(ModelId.THORNTON, [0.5, 1.0], [1, 2, 5, 10]),
                               [0.93, 0.81, 0.66, 0.56], atol=6e-3)
    # e_el scales the whole law
    np.testing.assert_allclose(evaluate_array(ModelId.THORNTON, [v_y, 0.9], SPEEDS), 0.9 * got, rtol=1e-14)


def test_evaluate_callable_from_other_kernels():
    @njit
    def mean_e(model_id, params, v):
        s = 0.0
        for x in v:
            s += m.evaluate(model_id, params, x)
        return s / v.size

    p = np.array([0.5, 1.0])
    assert mean_e(int(ModelId.THORNTON), p, SPEEDS) == pytest.approx(np.mean(evaluate_array(ModelId.THORNTON, p, SPEEDS)))
    # negative speeds are taken as speeds; unknown model gives NaN, not a number
    assert m.evaluate(int(ModelId.THORNTON), p, -2.0) == m.evaluate(int(ModelId.THORNTON), p, 2.0)
    assert math.isnan(m.evaluate(99, p, 1.0))


def test_evaluate_array_shape_and_errors():
    v = np.linspace(0, 3, 12).reshape(3, 4)
    assert evaluate_array(ModelId.POWER, [0.3, 0.1], v).shape == (3, 4)
    with pytest.raises(ValueError, match="params has 1 values"):
        evaluate_array(ModelId.POWER, [0.3], v)
    with pytest.raises(ValueError, match="model_id = 5"):
        evaluate_array(ModelId.TABLE, [0.3], v)
