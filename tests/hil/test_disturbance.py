"""Disturbances: data forms and the whitelisted expression parser (never eval)."""

import numpy as np
import pytest

from hil.models.disturbances import Constant, Expression, Sine, Sum, from_spec


def test_expression_matches_the_paper_disturbance() -> None:
    t = np.linspace(0, 10, 101)
    np.testing.assert_allclose(Expression("2*(1 + sin(2*t))")(t), 2 * (1 + np.sin(2 * t)))
    np.testing.assert_allclose(Sine(amplitude=2, omega=2, offset=2)(t), 2 * (1 + np.sin(2 * t)))


@pytest.mark.parametrize(
    "text",
    ["__import__('os').system('true')", "t.real", "open('x')", "[1, 2]", "lambda: 1", "sin(t, 2)", "x + 1"],
)
def test_expression_refuses_anything_outside_the_whitelist(text: str) -> None:
    with pytest.raises(ValueError):
        Expression(text)


def test_from_spec_forms() -> None:
    assert from_spec(None) is None
    assert isinstance(from_spec(1.5), Constant)
    s = from_spec([{"kind": "sine", "amplitude": 1.0, "omega": 3.0}, {"kind": "constant", "value": 0.5}])
    assert isinstance(s, Sum)
    assert s(0.0) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="omega"):
        from_spec({"kind": "sine", "amplitude": 1.0, "frequency": 3.0})
    with pytest.raises(ValueError, match="kind"):
        from_spec({"kind": "square"})
