"""Performance functions: built-in formulas, user functions, parameters and errors."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from es_controller_fmu.adapter import ParameterError
from es_controller_fmu.performance import (
    BUILTIN_PERFORMANCE,
    format_performance_params,
    normalise_performance_params,
    parse_performance_params,
    resolve_performance,
)

USER = "tests.es_controller_fmu.user_performance"


@pytest.mark.parametrize(("name", "params", "L_e", "L_s", "expected"), [
    ("setpoint", {}, 6.0, 0.02, -4.0),                       # -(6 - 4)^2
    ("setpoint", {}, 4.0, 0.5, 0.0),
    ("setpoint_speed", {"w": 100.0}, 5.0, 0.02, -1.0 + 2.0),  # -(1)^2 + 100 * 0.02
    ("setpoint_speed", {}, 4.0, 0.03, 0.3),                   # default w = 10
    ("asymmetric_setpoint", {}, 5.0, 0.0, -4.0),              # over: w_over = 4
    ("asymmetric_setpoint", {}, 3.0, 0.0, -1.0),              # under: w_under = 1
    ("asymmetric_setpoint", {"w_over": 9.0, "w_under": 0.5}, 2.0, 0.0, -2.0),
    ("speed_accuracy", {"w": 50.0}, 3.0, 0.1, 5.0 - 9.0),
], ids=["setpoint", "setpoint-at-target", "speed-reward", "speed-default-w", "asym-over",
        "asym-under", "asym-custom", "speed-accuracy"])
def test_builtin_values(name: str, params: dict[str, float], L_e: float, L_s: float,
                        expected: float) -> None:
    q = resolve_performance(name, 4.0, params)
    assert q(L_e, L_s) == pytest.approx(expected)


def test_asymmetric_penalises_overshoot_more() -> None:
    q = resolve_performance("asymmetric_setpoint", 4.0)
    assert q(4.5, 0.0) < q(3.5, 0.0) < 0.0


def test_every_builtin_documents_and_applies_its_defaults() -> None:
    """Each parameter is in the formula; no params means the documented defaults."""
    points = [(3.0, 0.01), (4.5, 0.02), (6.0, 0.05)]
    for name, b in BUILTIN_PERFORMANCE.items():
        for param in b.defaults:
            assert param in b.formula, (name, param)
        implicit = resolve_performance(name, 4.0)
        documented = resolve_performance(name, 4.0, dict(b.defaults))
        assert [implicit(*x) for x in points] == [documented(*x) for x in points]
        if b.defaults:  # and the parameters matter
            doubled = resolve_performance(name, 4.0, {k: 2 * v for k, v in b.defaults.items()})
            assert [doubled(*x) for x in points] != [documented(*x) for x in points], name


def test_user_function_by_module_and_name() -> None:
    q = resolve_performance(f"{USER}:setpoint_with_bonus", 4.0, {"bonus": 10.0})
    assert q(5.0, 0.1) == pytest.approx(-1.0 + 1.0)


@pytest.mark.parametrize(("spec", "match"), [
    ("nope", r"unknown performance function 'nope'; expected one of \['asymmetric_setpoint'"),
    ("no_such_module_xyz:f", "cannot import module 'no_such_module_xyz'"),
    (f"{USER}:missing", "has no attribute 'missing'"),
    (f"{USER}:NOT_CALLABLE", "is not callable"),
    (f"{USER}:wrong_signature", r"must accept \(L_e, L_s, e_z_star, params\)"),
    (f"{USER}:returns_nan", "must return a finite real number, returned nan"),
    (f"{USER}:returns_text", "must return a finite real number, returned 'high'"),
    (f"{USER}:raises", "raised RuntimeError: boom"),
    (":f", "expected 'module:function'"),
], ids=["unknown", "no-module", "no-attr", "not-callable", "signature", "nan", "text",
        "raises", "empty-module"])
def test_bad_performance_is_a_clear_error(spec: str, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        resolve_performance(spec, 4.0)


@pytest.mark.parametrize(("name", "params", "match"), [
    ("setpoint", {"w": 1.0}, r"\['w'\] not understood by performance 'setpoint' \(its "
                             r"parameters: none\)"),
    ("setpoint_speed", {"weight": 1.0}, r"its parameters: w\)"),
    ("setpoint_speed", {"w": math.inf}, "'w' must be a finite real number"),
    ("setpoint_speed", "w=abc", "'w' must be a finite real number"),
    ("setpoint_speed", "w", "expected 'name=value' items"),
    ("setpoint_speed", "w=1, w=2", "'w' is given twice"),
], ids=["none-expected", "misspelt", "inf", "not-a-number", "no-equals", "twice"])
def test_bad_performance_params(name: str, params: object, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        resolve_performance(name, 4.0, params)  # type: ignore[arg-type]


def test_params_string_forms_are_equivalent() -> None:
    a = normalise_performance_params("w_under=0.5; w_over = 3")
    b = normalise_performance_params({"w_over": 3.0, "w_under": 0.5})
    c = normalise_performance_params([("w_over", 3), ("w_under", 0.5)])
    assert a == b == c == (("w_over", 3.0), ("w_under", 0.5))
    assert normalise_performance_params("") == normalise_performance_params(None) == ()


_names = st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True)
_floats = st.floats(allow_nan=False, allow_infinity=False)


@given(st.dictionaries(_names, _floats, max_size=6))
def test_params_format_parse_round_trip(params: dict[str, float]) -> None:
    pairs = normalise_performance_params(params)
    assert parse_performance_params(format_performance_params(pairs)) == dict(pairs)
