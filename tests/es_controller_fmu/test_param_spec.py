"""The one parameter description (no FMI): bounds as data, the check order, FMU
encodings, the cores' checks, and the plant-side wrappers' checks of FMU values."""

from __future__ import annotations

import dataclasses
import math

import pytest

from es_controller_fmu.adapter import ParameterError
from es_controller_fmu.extremum_seeking import ExtremumSeekingParams
from es_controller_fmu.fixed_rate import FixedRateParams
from es_controller_fmu.param_spec import (
    FmuParameterError,
    Linear,
    Parameter,
    check_order,
    fmu_start_values,
    fmu_values,
    from_fmu_values,
    param,
    parameters,
    ref,
)
from es_controller_fmu.ren import RenParams

ADAPTER_PARAMS = (ExtremumSeekingParams, FixedRateParams, RenParams)


# -- bounds made of other parameters -----------------------------------------------------
@pytest.mark.parametrize(("bound", "text", "value"), [
    (ref("eps_min"), "eps_min", 0.001),
    (ref("eps_min") + 2 * ref("a"), "eps_min + 2 a", 0.001 + 2.0 * 0.5),
    (ref("eps_max") - ref("a"), "eps_max - a", 0.2 - 0.5),
    (ref("a") * 3 - ref("eps_max"), "3 a - eps_max", 3.0 * 0.5 - 0.2),
    (ref("a") + 1.5, "a + 1.5", 0.5 + 1.5),
], ids=["ref", "sum", "difference", "product-first", "constant"])
def test_a_bound_is_data_with_its_text_and_value(bound: Linear, text: str,
                                                 value: float) -> None:
    values = {"eps_min": 0.001, "a": 0.5, "eps_max": 0.2}
    assert bound.text() == text
    assert bound.evaluate(values) == value  # bit for bit, left to right


def test_the_check_order_is_field_order_with_bounds_after_what_they_refer_to() -> None:
    order = [p.name for p in check_order(ExtremumSeekingParams)]
    fields = [f.name for f in dataclasses.fields(ExtremumSeekingParams)]
    assert sorted(order) == sorted(fields)
    for p in check_order(ExtremumSeekingParams):
        assert all(order.index(n) < order.index(p.name) for n in p.depends_on)
    # eps_hat0 waits for eps_min and eps_max, then comes first among the rest.
    assert order[order.index("eps_max") + 1] == "eps_hat0"


def test_a_bound_on_an_unknown_parameter_is_refused() -> None:
    @dataclasses.dataclass(frozen=True, kw_only=True)
    class Bad:
        x: float = param(1.0, unit="1", description="x", low=ref("y"))

    with pytest.raises(ValueError, match=r"Bad.x: its bound refers to \['y'\]"):
        check_order(Bad)


def test_only_a_string_has_choices() -> None:
    with pytest.raises(ValueError, match="'x': only a String parameter has choices"):
        Parameter("x", 1.0, "x", unit="1", choices=("1", "2"))


def test_an_unknown_fmu_encoding_is_refused() -> None:
    with pytest.raises(ValueError, match="FMU encoding 'base64' is not one of"):
        Parameter("x", 1.0, "x", unit="1", fmu="base64")


# -- the adapters' dataclasses -------------------------------------------------------------
@pytest.mark.parametrize("params_type", ADAPTER_PARAMS, ids=lambda t: t.__name__)
def test_every_adapter_field_is_described(params_type: type) -> None:
    for p in parameters(params_type):
        assert p.description and p.fmi_type in ("Real", "String")
        assert (p.unit is not None) == (p.fmi_type == "Real")


@pytest.mark.parametrize("params_type", ADAPTER_PARAMS, ids=lambda t: t.__name__)
def test_fmu_values_come_back_as_the_dataclass(params_type: type) -> None:
    params = from_fmu_values(params_type, fmu_start_values(params_type))
    assert from_fmu_values(params_type, fmu_values(params)) == params


def test_the_fmu_encodings() -> None:
    params = ExtremumSeekingParams(p=math.inf, rate_max=math.inf, optimiser_start=None,
                                   performance="setpoint_speed",
                                   performance_params="w=0.5")
    values = fmu_values(params)
    assert (values["p"], values["rate_max"], values["optimiser_start"]) == (0.0, 0.0, -1.0)
    assert values["performance_params"] == "w=0.5"
    assert fmu_start_values(FixedRateParams)["eps_fixed"] == 0.016  # no default: fmu_start


def test_a_bound_made_of_others_is_quoted_in_the_message() -> None:
    with pytest.raises(ParameterError, match=r"RenParams.eps_max must be a finite real "
                                             r"number > 0.01 \(eps_min\), got 0.01"):
        RenParams(eps_min=0.01, eps_max=0.01)


# -- the plant-side wrappers' checks of FMU values -----------------------------------------


@pytest.mark.parametrize(("parameter", "value", "expected"), [
    (Parameter("gain", 1.0, "g", unit="V", low=0.0, low_open=True), 2, 2.0),
    (Parameter("n", 100, "n", low=2), 2.0, 2),
    (Parameter("flag", False, "f"), 1, True),
    (Parameter("kind", "a", "k", choices=("a", "b")), " b ", "b"),
], ids=["real", "integer", "boolean", "string"])
def test_values_are_converted_to_the_declared_type(parameter: Parameter, value: object,
                                                   expected: object) -> None:
    got = parameter.check("Owner", value)
    assert got == expected and type(got) is type(expected)


@pytest.mark.parametrize(("parameter", "value", "match"), [
    (Parameter("gain", 1.0, "g", unit="V", low=0.0, low_open=True), 0.0,
     "Owner: parameter 'gain' must be > 0 V, got 0.0"),
    (Parameter("gain", 1.0, "g", unit="1", low=0.0), -1.0,
     "Owner: parameter 'gain' must be >= 0, got -1.0"),
    (Parameter("duty", 0.5, "d", unit="1", high=1.0), 1.5,
     "Owner: parameter 'duty' must be <= 1, got 1.5"),
    (Parameter("duty", 0.5, "d", unit="1", high=1.0, high_open=True), 1.0,
     "Owner: parameter 'duty' must be < 1, got 1.0"),
    (Parameter("x", 1.0, "x", unit="um"), math.inf, "parameter 'x' must be finite"),
    (Parameter("x", 1.0, "x", unit="um"), "abc", "parameter 'x' must be a Real number"),
    (Parameter("n", 100, "n", low=2), 2.5, "parameter 'n' must be an integer, got 2.5"),
    (Parameter("kind", "a", "k", choices=("a", "b")), "c",
     r"parameter 'kind' must be one of \['a', 'b'\], got 'c'"),
], ids=["open-low", "low", "high", "open-high", "inf", "not-a-number", "fraction", "choice"])
def test_bad_values_are_refused_naming_the_parameter(parameter: Parameter, value: object,
                                                     match: str) -> None:
    with pytest.raises(FmuParameterError, match=match):
        parameter.check("Owner", value)


def test_a_real_parameter_needs_a_unit() -> None:
    with pytest.raises(ValueError, match="Real parameter 'x' needs a unit"):
        Parameter("x", 1.0, "x")
