"""The parameters of the line metric, shared by the three scan-rate adapters.

This module's one job is :class:`LineMetricParams`, the parameters of the line metric
that all three adapters compute so that their runs compare. Each field is declared with
:func:`~es_controller_fmu.param_spec.param` (unit, description, range, FMU encoding) and
checked from that description (:func:`~es_controller_fmu.param_spec.check_parameters`);
the adapters' dataclasses derive from it and add their own fields the same way.

All parameter dataclasses are frozen and keyword-only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from es_controller_fmu.param_spec import check_parameters, param, ref
from es_controller_fmu.performance import resolve_performance

__all__ = ["LineMetricParams"]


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
        "nominal line period T_l: the L_e window length in tau"), low=0.0, low_open=True)
    p: float = param(math.inf, unit="1", description=(
        "order of the moving L_p norm of e_z over the last line, in [1, inf]; "
        "0 stands for inf (moving max of |e_z|, the paper's choice)"),
        low=1.0, allow_inf=True, fmu="zero_is_inf")
    e_z_star: float = param(4.0, unit="nm", description=(
        "error set point e_z* of the performance function"), low=0.0)
    tau_phi: float = param(6e-3, unit="s", description=(
        "phase delay tau_phi in [0, T_l]: L_s = eps(tau - tau_phi), MOPP phase"),
        low=0.0, high=ref("line_period"))
    performance: str = param("setpoint", unit="", description=(
        "performance function: setpoint | setpoint_speed | asymmetric_setpoint | "
        "speed_accuracy | module:function with f(L_e, L_s, e_z_star, params)"),
        performance=True)
    performance_params: tuple[tuple[str, float], ...] = param((), unit="", description=(
        "parameters of the performance function as 'name=value, name=value'"),
        fmu="pairs")

    def __post_init__(self) -> None:
        # Resolving the performance function imports a user function now, so a bad one
        # fails at configuration.
        check_parameters(self)

    def performance_function(self) -> Callable[[float, float], float]:
        """The bound performance function ``q(L_e, L_s)``."""
        return resolve_performance(self.performance, self.e_z_star, self.performance_params)
