"""One declarative description per parameter, read by every part that needs it.

This module's one job is what a parameter *is*, as data: its name, type, unit,
description, default, range (bounds that may be made of other parameters, as a
:class:`Linear` expression, never prose), allowed values of a String, and how an FMU
holds a value FMI cannot (infinity, None, a tuple of pairs). Every reader takes it
from here:

- the cores' frozen parameter dataclasses check themselves with
  :func:`check_parameters` in their ``__post_init__`` (fields declared with
  :func:`param`), in :func:`check_order`: field order, a field whose bound refers to
  others after them;
- the pythonfmu adapter wrapper registers the fields and converts FMU values with
  :func:`fmu_start_values` and :func:`from_fmu_values`;
- the scenario and SSV writer converts a dataclass with :func:`fmu_values`;
- the C code generator (``fmus.native.codegen``) reads the same rows, bounds and
  encodings and writes the same checks in C;
- the plant-side wrappers (``fmus.component_base``) declare their FMU parameters as
  :class:`Parameter` rows too, checked by :meth:`Parameter.check`.

A bound made of other parameters is a sum of ``coefficient * parameter`` terms::

    param(0.2, unit="1", description="...", low=ref("eps_min") + 2 * ref("a"),
          low_open=True)

It is evaluated left to right (the C code generator writes the same expression) and
quoted in the message as ``eps_min + 2 a``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from es_controller_fmu.adapter import ParameterError
from es_controller_fmu.performance import (
    format_performance_params,
    normalise_performance_params,
)

__all__ = [
    "FMU_ENCODINGS",
    "FmuEncoding",
    "FmuParameterError",
    "Linear",
    "Parameter",
    "check_order",
    "check_parameters",
    "fmu_start_values",
    "fmu_values",
    "from_fmu_values",
    "param",
    "parameters",
    "ref",
]

FmuEncoding = Literal["plain", "zero_is_inf", "negative_is_none", "pairs"]
FMU_ENCODINGS: tuple[str, ...] = ("plain", "zero_is_inf", "negative_is_none", "pairs")
"""How an FMU holds a value: as it is; 0 for infinity (FMI XML cannot hold infinity as a
start value); a negative value for None; a ``"name=value, ..."`` String for a tuple of
``(name, value)`` pairs."""


class FmuParameterError(ValueError):
    """An FMU parameter is out of range or malformed; the message names the parameter."""


@dataclass(frozen=True)
class Linear:
    """A bound made of other parameters: ``sum(coefficient * parameter) + constant``.

    Build it with :func:`ref` and ``+``, ``-`` and ``*`` by a number.

    Attributes
    ----------
    terms : tuple of (float, str)
        ``(coefficient, parameter name)`` in the order they are added.
    constant : float
        Added last (0: none).
    """

    terms: tuple[tuple[float, str], ...]
    constant: float = 0.0

    def __add__(self, other: Linear | float) -> Linear:
        if isinstance(other, Linear):
            return Linear(self.terms + other.terms, self.constant + other.constant)
        return Linear(self.terms, self.constant + float(other))

    def __sub__(self, other: Linear | float) -> Linear:
        return self + (-1.0) * other if isinstance(other, Linear) else self + (-float(other))

    def __rmul__(self, factor: float) -> Linear:
        return Linear(tuple((float(factor) * c, n) for c, n in self.terms),
                      float(factor) * self.constant)

    __mul__ = __rmul__

    @property
    def names(self) -> tuple[str, ...]:
        """The parameters the bound refers to."""
        return tuple(n for _, n in self.terms)

    def evaluate(self, values: Mapping[str, float]) -> float:
        """The bound's value, added left to right as the generated C adds it."""
        total: float | None = None
        for coefficient, name in self.terms:
            term = float(values[name]) if abs(coefficient) == 1.0 else (
                abs(coefficient) * float(values[name]))
            if total is None:
                total = term if coefficient > 0 else -term
            else:
                total = total + term if coefficient > 0 else total - term
        total = 0.0 if total is None else total
        return total + self.constant if self.constant else total

    def text(self) -> str:
        """How a message quotes the bound, e.g. ``"eps_min + 2 a"``."""
        parts: list[str] = []
        for coefficient, name in self.terms:
            magnitude = abs(coefficient)
            term = name if magnitude == 1.0 else f"{magnitude:g} {name}"
            if parts:
                parts.append(("+ " if coefficient > 0 else "- ") + term)
            else:
                parts.append(term if coefficient > 0 else "-" + term)
        if self.constant:
            parts.append(f"{'+' if self.constant > 0 else '-'} {abs(self.constant):g}")
        return " ".join(parts)


def ref(name: str) -> Linear:
    """The bound that is parameter ``name``'s value."""
    return Linear(((1.0, name),))


Bound = float | Linear | None


@dataclass(frozen=True)
class Parameter:
    """One parameter, as data; its FMI type follows from its unit and default.

    Parameters
    ----------
    name : str
        Field and FMI variable name (filled in from the field by :func:`parameters`).
    default : object
        Start value (``dataclasses.MISSING``: the field is required). A ``bool`` is an
        FMI Boolean, an ``int`` an Integer; otherwise a parameter with a unit is a Real
        and one without a String.
    description : str
        One line, published as the FMU variable's description.
    unit : str, optional
        Unit of a Real (a key of ``es_controller_fmu.fmi_base.UNIT_DEFINITIONS``).
    low, high : float or Linear, optional
        Bounds, inclusive unless ``low_open``/``high_open``; a :class:`Linear` bound is
        made of other parameters.
    low_open, high_open : bool
        The bound is exclusive.
    choices : tuple of str, optional
        Allowed values of a String.
    allow_inf : bool
        A Real may be ``+inf`` (for example ``p = inf``).
    fmu : {"plain", "zero_is_inf", "negative_is_none", "pairs"}
        How the FMU holds the value (:data:`FMU_ENCODINGS`); ``negative_is_none`` also
        means that None is a valid value (not checked).
    fmu_start : object, optional
        The FMU's start value where the field has no default (None: the default).
    performance : bool
        This String names the performance function: checking it normalises
        ``performance_params`` and resolves the function (so that a bad user function
        fails at configuration).
    """

    name: str
    default: Any
    description: str
    unit: str | None = None
    low: Bound = None
    high: Bound = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] | None = None
    allow_inf: bool = False
    fmu: FmuEncoding = "plain"
    fmu_start: Any = None
    performance: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.default, float) and self.unit is None:
            raise ValueError(f"Real parameter {self.name!r} needs a unit")
        if self.choices is not None and self.fmi_type != "String":
            raise ValueError(f"{self.name!r}: only a String parameter has choices")
        if self.fmu not in FMU_ENCODINGS:
            raise ValueError(f"{self.name!r}: FMU encoding {self.fmu!r} is not one of "
                             f"{list(FMU_ENCODINGS)}")

    # -- what it is ---------------------------------------------------------------------
    @property
    def fmi_type(self) -> str:
        """``"Real"``, ``"Integer"``, ``"Boolean"`` or ``"String"``."""
        if isinstance(self.default, bool):
            return "Boolean"
        if isinstance(self.default, int):
            return "Integer"
        return "Real" if self.unit else "String"

    @property
    def depends_on(self) -> tuple[str, ...]:
        """The parameters its bounds refer to."""
        return tuple(n for b in (self.low, self.high) if isinstance(b, Linear)
                     for n in b.names)

    @property
    def accepts_none(self) -> bool:
        """None is a valid value (and not checked)."""
        return self.fmu == "negative_is_none"

    # -- FMU values ---------------------------------------------------------------------
    def to_fmu(self, value: Any) -> Any:
        """``value`` as the FMU holds it."""
        if self.fmu == "zero_is_inf":
            return 0.0 if math.isinf(value) else value
        if self.fmu == "negative_is_none":
            return -1.0 if value is None else value
        if self.fmu == "pairs":
            return format_performance_params(value)
        return value

    def from_fmu(self, value: Any) -> Any:
        """The value the dataclass gets from the FMU's ``value``."""
        if self.fmu == "zero_is_inf":
            return math.inf if value == 0.0 else value
        if self.fmu == "negative_is_none":
            return None if value < 0.0 else value
        if self.fmu == "pairs":
            return normalise_performance_params(value)
        return value

    @property
    def fmu_start_value(self) -> Any:
        """The FMU's start value of this parameter."""
        start = self.default if self.fmu_start is None else self.fmu_start
        return self.to_fmu(start)

    # -- the core's check (dataclass fields) ---------------------------------------------
    def check_field(self, owner: Any) -> None:
        """Check ``owner``'s field (a frozen dataclass), storing a Real as ``float``.

        Raises
        ------
        ParameterError
            Naming ``Class.name``, what was expected and the value given.
        """
        value = getattr(owner, self.name)
        where = f"{type(owner).__name__}.{self.name}"
        if self.performance:
            object.__setattr__(owner, "performance_params",
                               normalise_performance_params(owner.performance_params))
            owner.performance_function()  # imports a user function now
        elif self.choices is not None:
            if not (isinstance(value, str) and value in self.choices):
                raise ParameterError(f"{where} must be one of {list(self.choices)}, "
                                     f"got {value!r}")
        elif self.fmi_type == "Real" and not (value is None and self.accepts_none):
            object.__setattr__(owner, self.name, self._checked_real(where, value, owner))

    @staticmethod
    def _bound_value(bound: Bound, owner: Any) -> float | None:
        # For owner, whose fields the bound refers to are checked already (check_order).
        if isinstance(bound, Linear):
            return bound.evaluate({n: getattr(owner, n) for n in bound.names})
        return bound

    def _checked_real(self, where: str, value: Any, owner: Any) -> float:
        low, high = self._bound_value(self.low, owner), self._bound_value(self.high, owner)
        lo = "" if low is None else (f"> {low:g}" if self.low_open else f">= {low:g}")
        hi = "" if high is None else (f"< {high:g}" if self.high_open else f"<= {high:g}")
        lo += f" ({self.low.text()})" if isinstance(self.low, Linear) else ""
        hi += f" ({self.high.text()})" if isinstance(self.high, Linear) else ""
        expected = " and ".join(s for s in (lo, hi) if s) or "any value"
        finite = "a real number" if self.allow_inf else "a finite real number"
        unit_txt = f" ({self.unit})" if self.unit and self.unit != "1" else ""
        message = f"{where} must be {finite} {expected}{unit_txt}, got {value!r}"
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ParameterError(message)
        number = float(value)
        if math.isnan(number) or (math.isinf(number) and not (self.allow_inf and number > 0)):
            raise ParameterError(message)
        if low is not None and (number < low or (self.low_open and number == low)):
            raise ParameterError(message)
        if high is not None and (number > high or (self.high_open and number == high)):
            raise ParameterError(message)
        return number

    # -- the plant wrappers' check (values set on an FMU) --------------------------------
    def check(self, owner: str, value: Any) -> float | int | bool | str:
        """``value`` as set on an FMU, converted to the parameter's type and checked.

        Bounds are numbers here (the plant wrappers' parameters refer to no others).

        Raises
        ------
        FmuParameterError
            Naming ``owner`` and the parameter.
        """
        where = f"{owner}: parameter {self.name!r}"
        kind = self.fmi_type
        if kind == "Boolean":
            return bool(value)
        if kind == "String":
            text = str(value).strip()
            if self.choices is not None and text not in self.choices:
                raise FmuParameterError(f"{where} must be one of {list(self.choices)}, "
                                        f"got {value!r}")
            return text
        try:
            number: float | int = int(value) if kind == "Integer" else float(value)
        except (TypeError, ValueError, OverflowError):
            article = "an Integer" if kind == "Integer" else "a Real"
            raise FmuParameterError(f"{where} must be {article} number, "
                                    f"got {value!r}") from None
        if kind == "Integer" and number != value:
            raise FmuParameterError(f"{where} must be an integer, got {value!r}")
        unit = f" {self.unit}" if self.unit not in (None, "1") else ""
        if not math.isfinite(number):
            raise FmuParameterError(f"{where} must be finite, got {value!r}")
        low, high = self.low, self.high
        if isinstance(low, Linear) or isinstance(high, Linear):
            raise TypeError(f"{self.name!r}: an FMU-side check takes number bounds only")
        if low is not None and (number < low or (self.low_open and number == low)):
            relation = ">" if self.low_open else ">="
            raise FmuParameterError(f"{where} must be {relation} {low:g}{unit}, "
                                    f"got {value!r}")
        if high is not None and (number > high or (self.high_open and number == high)):
            relation = "<" if self.high_open else "<="
            raise FmuParameterError(f"{where} must be {relation} {high:g}{unit}, "
                                    f"got {value!r}")
        return number


def param(default: Any = dataclasses.MISSING, *, unit: str, description: str,
          **description_fields: Any) -> Any:
    """A dataclass field that carries its :class:`Parameter` description.

    Parameters
    ----------
    default : object, optional
        Default value; none makes the field required.
    unit : str
        Unit of a Real, or ``""`` for a String.
    description : str
        One line, published as the FMU variable's description.
    **description_fields
        The other :class:`Parameter` fields: ``low``, ``high``, ``low_open``,
        ``high_open``, ``choices``, ``allow_inf``, ``fmu``, ``fmu_start``,
        ``performance``.

    Returns
    -------
    dataclasses.Field
    """
    row = Parameter("", default, description, unit=unit or None, **description_fields)
    return dataclasses.field(default=default, metadata={"parameter": row})


@functools.cache
def parameters(params_type: type) -> tuple[Parameter, ...]:
    """The :class:`Parameter` rows of a parameter dataclass, in field order."""
    return tuple(dataclasses.replace(f.metadata["parameter"], name=f.name)
                 for f in dataclasses.fields(params_type))


@functools.cache
def check_order(params_type: type) -> tuple[Parameter, ...]:
    """The rows in the order they are checked: field order, but a row whose bounds refer
    to other parameters only after those (the lowest field ready first)."""
    rows = list(parameters(params_type))
    names = {p.name for p in rows}
    for p in rows:
        unknown = set(p.depends_on) - names
        if unknown:
            raise ValueError(f"{params_type.__name__}.{p.name}: its bound refers to "
                             f"{sorted(unknown)}, not parameters")
    done: set[str] = set()
    order: list[Parameter] = []
    while rows:
        ready = next((p for p in rows if set(p.depends_on) <= done), None)
        if ready is None:
            raise ValueError(f"{params_type.__name__}: the bounds of "
                             f"{[p.name for p in rows]} refer to each other")
        rows.remove(ready)
        order.append(ready)
        done.add(ready.name)
    return tuple(order)


def check_parameters(owner: Any) -> None:
    """Check every field of a parameter dataclass (call it from ``__post_init__``).

    Raises
    ------
    ParameterError
        For the first field, in :func:`check_order`, that is not as described.
    """
    for p in check_order(type(owner)):
        p.check_field(owner)


def fmu_values(params: Any) -> dict[str, Any]:
    """The FMU parameter values of a parameter dataclass instance."""
    return {p.name: p.to_fmu(getattr(params, p.name)) for p in parameters(type(params))}


def fmu_start_values(params_type: type) -> dict[str, Any]:
    """The FMU start values of a parameter dataclass's fields."""
    return {p.name: p.fmu_start_value for p in parameters(params_type)}


def from_fmu_values(params_type: type, values: Mapping[str, Any]) -> Any:
    """The parameter dataclass built (and so checked) from FMU values by name."""
    return params_type(**{p.name: p.from_fmu(values[p.name])
                          for p in parameters(params_type)})
