"""Parameter declarations shared by the scan-rate adapters.

This module's one job is how adapter parameters are declared and checked: the
:func:`param` field helper (each field carries its unit and description, which the FMU
wrappers publish unchanged), the validation helpers that raise
:class:`~es_controller_fmu.adapter.ParameterError` naming the parameter and what was
expected, and :class:`LineMetricParams`, the parameters of the line metric that all
three adapters compute so that their runs compare.

All parameter dataclasses are frozen and keyword-only.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from es_controller_fmu.adapter import ParameterError
from es_controller_fmu.performance import (
    format_performance_params,
    normalise_performance_params,
    resolve_performance,
)

__all__ = ["LineMetricParams", "check_choice", "check_real", "param"]


def param(default: Any = dataclasses.MISSING, *, unit: str, description: str,
          fmu: tuple[Callable[[Any], Any], Callable[[Any], Any]] | None = None) -> Any:
    """A dataclass field with its unit and description.

    Parameters
    ----------
    default : object, optional
        Default value; none makes the field required.
    unit : str
        Unit (a key of :data:`es_controller_fmu.fmi_base.UNIT_DEFINITIONS`), or ``""``
        for a string parameter.
    description : str
        One line, published as the FMU variable's description.
    fmu : (callable, callable), optional
        ``(to_fmu, from_fmu)`` converters for a value FMI cannot hold as such (None,
        infinity, a tuple of pairs).

    Returns
    -------
    dataclasses.Field
    """
    metadata = {"unit": unit, "description": description, "fmu": fmu}
    return dataclasses.field(default=default, metadata=metadata)


def check_real(owner: object, name: str, *, low: float | None = None,
               high: float | None = None, low_open: bool = False, high_open: bool = False,
               allow_inf: bool = False, low_is: str = "", high_is: str = "") -> float:
    """Check that ``owner.name`` is a real number in a range and store it as ``float``.

    Parameters
    ----------
    owner : dataclass instance
        The (frozen) parameter object; the checked value is written back as a float.
    name : str
        Field name.
    low, high : float, optional
        Bounds (inclusive unless ``low_open``/``high_open``).
    allow_inf : bool
        Accept ``+inf`` (for example ``p = inf``).
    low_is, high_is : str
        What a bound is when it comes from other parameters (for example
        ``"eps_min + 2 a"``), quoted in the message.

    Returns
    -------
    float
        The checked value.

    Raises
    ------
    ParameterError
        Naming ``Class.name``, the expected range and the value given.
    """
    value = getattr(owner, name)
    lo = "" if low is None else (f"> {low:g}" if low_open else f">= {low:g}")
    hi = "" if high is None else (f"< {high:g}" if high_open else f"<= {high:g}")
    lo += f" ({low_is})" if low_is and lo else ""
    hi += f" ({high_is})" if high_is and hi else ""
    expected = " and ".join(s for s in (lo, hi) if s) or "any value"
    finite = "a real number" if allow_inf else "a finite real number"
    where = f"{type(owner).__name__}.{name}"
    unit = next(f.metadata.get("unit", "") for f in dataclasses.fields(owner)
                if f.name == name)
    unit_txt = f" ({unit})" if unit and unit != "1" else ""
    message = f"{where} must be {finite} {expected}{unit_txt}, got {value!r}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(message)
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not (allow_inf and value > 0)):
        raise ParameterError(message)
    if low is not None and (value < low or (low_open and value == low)):
        raise ParameterError(message)
    if high is not None and (value > high or (high_open and value == high)):
        raise ParameterError(message)
    object.__setattr__(owner, name, value)
    return value


def check_choice(owner: object, name: str, choices: tuple[str, ...]) -> str:
    """Check that ``owner.name`` is one of ``choices`` (exactly, case included).

    Parameters
    ----------
    owner : dataclass instance
        The parameter object.
    name : str
        Field name.
    choices : tuple of str
        The allowed values.

    Returns
    -------
    str
        The checked value.

    Raises
    ------
    ParameterError
        Naming ``Class.name``, the allowed values and the value given.
    """
    value = getattr(owner, name)
    if not (isinstance(value, str) and value in choices):
        raise ParameterError(f"{type(owner).__name__}.{name} must be one of {list(choices)}, "
                             f"got {value!r}")
    return value


def _p_to_fmu(p: float) -> float:
    return 0.0 if math.isinf(p) else p


def _p_from_fmu(p: float) -> float:
    # FMI XML cannot hold infinity as a start value: 0 selects p = inf.
    return math.inf if p == 0.0 else p


@dataclass(frozen=True, kw_only=True)
class LineMetricParams:
    """Parameters of the line metric ``L_e``, the delayed rate ``L_s`` and ``q``.

    Attributes
    ----------
    line_period : float
        Nominal line period ``T_l`` (s): the ``L_e`` window length in ``tau``.
    p : float
        Order of the moving L_p norm, in ``[1, inf]``; ``inf`` is the moving maximum
        of ``|e_z|`` (the paper's choice). In the FMUs ``p = 0`` stands for ``inf``.
    e_z_star : float
        Error set point ``e_z*`` (nm) passed to the performance function.
    tau_phi : float
        Phase delay ``tau_phi`` (s), in ``[0, T_l]``: ``L_s = eps(tau - tau_phi)``.
    performance : str
        A built-in performance function or ``"module:function"``; see
        :mod:`es_controller_fmu.performance`.
    performance_params : tuple of (str, float)
        Its parameters. A mapping or a ``"name=value, ..."`` string is accepted and
        normalised to sorted pairs.
    """

    line_period: float = param(0.01, unit="s", description=(
        "nominal line period T_l: the L_e window length in tau"))
    p: float = param(math.inf, unit="1", description=(
        "order of the moving L_p norm of e_z over the last line, in [1, inf]; "
        "0 stands for inf (moving max of |e_z|, the paper's choice)"),
        fmu=(_p_to_fmu, _p_from_fmu))
    e_z_star: float = param(4.0, unit="nm", description=(
        "error set point e_z* of the performance function"))
    tau_phi: float = param(6e-3, unit="s", description=(
        "phase delay tau_phi in [0, T_l]: L_s = eps(tau - tau_phi), MOPP phase"))
    performance: str = param("setpoint", unit="", description=(
        "performance function: setpoint | setpoint_speed | asymmetric_setpoint | "
        "speed_accuracy | module:function with f(L_e, L_s, e_z_star, params)"))
    performance_params: tuple[tuple[str, float], ...] = param((), unit="", description=(
        "parameters of the performance function as 'name=value, name=value'"),
        fmu=(format_performance_params, normalise_performance_params))

    def __post_init__(self) -> None:
        line_period = check_real(self, "line_period", low=0.0, low_open=True)
        check_real(self, "p", low=1.0, allow_inf=True)
        check_real(self, "e_z_star", low=0.0)
        check_real(self, "tau_phi", low=0.0, high=line_period, high_is="line_period")
        object.__setattr__(self, "performance_params",
                           normalise_performance_params(self.performance_params))
        # Resolving imports a user function now, so a bad one fails at configuration.
        self.performance_function()

    def performance_function(self) -> Callable[[float, float], float]:
        """The bound performance function ``q(L_e, L_s)``."""
        return resolve_performance(self.performance, self.e_z_star, self.performance_params)
