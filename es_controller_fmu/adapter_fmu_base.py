"""The shared pythonfmu wrapper of the scan-rate adapters.

This module's one job is to publish a scan-rate adapter core as an FMI 2.0
co-simulation slave: variables with units, parameters from the adapter's parameter
dataclass (names, units and descriptions taken from its fields), a ``do_step`` that
calls the core, and FMU state save/restore that snapshots the core (window buffers
included). The FMU scripts (``es_adapter_fmu.py``, ``fixed_rate_adapter_fmu.py``,
``ren_adapter_fmu.py``) only name the core and its parameters.

Variables, identical in all three adapters so that they are drop-in replacements:

- inputs ``e_z`` (nm) and ``grad_x`` (nm/um); only Ren uses ``grad_x``, the others
  accept and ignore it, so an SSP that connects it works with any adapter;
- outputs ``eps``, ``eps_hat`` (1), ``tau`` (s), ``q``, ``eta`` (nm2), ``L_e`` (nm),
  ``limit_active`` and ``optimiser_on`` (Boolean). They depend on the state only
  (no direct feedthrough), so a master reads them before setting this step's inputs;
- parameters: the fields of the adapter's parameter dataclass, as their
  :class:`~es_controller_fmu.param_spec.Parameter` descriptions say (type, unit,
  description, start value, FMU encoding). FMI cannot hold some values as such:
  ``p = 0`` stands for ``p = inf``, a negative ``optimiser_start`` for the default
  ``T_l + 2 pi/omega``, ``rate_max = 0`` and ``robust_rate_max = 0`` for no limit, and
  ``performance_params`` is a ``"name=value, ..."`` string. String fields
  (``performance``, ``law``, ...) are FMI String parameters.

Parameters are read when initialisation mode is left; a bad value makes
``fmi2ExitInitializationMode`` fail with a message naming the parameter. Until then,
an output read in initialisation mode follows the parameters set so far (FMI's
``initial="calculated"``): the getters rebuild the core when a parameter changed, and
are swapped back for the plain ones when initialisation ends.
"""

from __future__ import annotations

from typing import Any, ClassVar

from es_controller_fmu.fmi_base import UnitSlave
from es_controller_fmu.param_spec import fmu_start_values, from_fmu_values, parameters

__all__ = ["AdapterFmuBase"]

_OUTPUTS_REAL = (
    ("eps", "1", "scan-rate multiplier used over the next communication step"),
    ("eps_hat", "1", "estimate of the optimal scan rate (eps for fixed and Ren)"),
    ("tau", "s", "scan progress tau = integral of eps dt"),
    ("q", "nm2", "performance value of the latest input sample"),
    ("L_e", "nm", "moving L_p norm of e_z over the last line in tau"),
    ("eta", "nm2", "MOPP gradient estimate dq/deps (0 for fixed and Ren)"),
)
_OUTPUTS_BOOL = (
    ("limit_active", "eps_min/eps_max holds the scan rate"),
    ("optimiser_on", "the optimiser integrates eps_hat (false for fixed and Ren)"),
)


class AdapterFmuBase(UnitSlave):
    """pythonfmu slave around a scan-rate adapter core.

    Subclasses set :attr:`adapter_type` and :attr:`params_type`.
    """

    adapter_type: ClassVar[type]
    params_type: ClassVar[type]
    author = "afm-es-cosim developers"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.e_z = 0.0
        self.grad_x = 0.0
        self._parameters = parameters(self.params_type)
        for name, start in fmu_start_values(self.params_type).items():
            setattr(self, name, start)
        self._adapter = self.adapter_type(self._params())

        self.add_real("e_z", "input", unit="nm", description="Z regulation error")
        self.add_real("grad_x", "input", unit="nm/um", description=(
            "sample gradient along x at the tip (used by Ren only)"))
        for name, unit, description in _OUTPUTS_REAL:
            self.add_real(name, "output", unit=unit, description=description, depends_on=(),
                          getter=self._getter(name))
        for name, description in _OUTPUTS_BOOL:
            self.add_boolean(name, "output", description=description, variability="discrete",
                             depends_on=(), getter=self._getter(name))
        for p in self._parameters:
            if p.fmi_type == "String":
                self.add_string(p.name, "parameter", description=p.description)
            else:
                self.add_real(p.name, "parameter", unit=str(p.unit), description=p.description)
        self.track_parameters(p.name for p in self._parameters)

    def _getter(self, name: str) -> Any:
        return lambda: getattr(self._adapter, name)

    def refresh_quietly(self) -> None:
        try:
            self._adapter = self.adapter_type(self._params())
        except Exception:  # reported by exit_initialization_mode
            pass

    def _params(self) -> Any:
        return from_fmu_values(self.params_type,
                               {p.name: getattr(self, p.name) for p in self._parameters})

    def exit_initialization_mode(self) -> None:
        # Parameters are final now; a ParameterError here fails the FMI call.
        self.end_refreshing()
        self._adapter = self.adapter_type(self._params())

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._adapter.step(step_size, self.e_z, self.grad_x)
        return True

    def _get_fmu_state(self) -> Any:
        # The core's snapshot is immutable and complete (window buffers included).
        return (self._adapter.get_state(), self.e_z, self.grad_x)

    def _set_fmu_state(self, state: Any) -> None:
        core, self.e_z, self.grad_x = state
        self._adapter.set_state(core)
