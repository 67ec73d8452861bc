"""FMU script: FaultRaiserFmu, a pythonfmu FMU whose ``do_step`` raises at step ``fault_step``.

Its variables are FaultInjector's (``fault_injector.c``): ``tau = t``, ``steps`` (steps
completed), ``y = u + steps``; with ``fault != 0`` the ``do_step`` that starts after
``fault_step`` steps raises a ``RuntimeError`` (pythonfmu turns it into fmi2Error).
Build with :func:`tests.fault_fmus.build_fault_raiser`.
"""

from __future__ import annotations

from typing import Any

from es_controller_fmu.fmi_base import UnitSlave

__all__ = ["FaultRaiserFmu"]


class FaultRaiserFmu(UnitSlave):
    """Raises inside ``do_step`` on purpose (a test fixture)."""

    author = "afm-es-cosim tests"
    description = "Test fixture: raises a Python exception in do_step at step fault_step"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.tau = 0.0
        self.steps = 0.0
        self.fault = 0
        self.fault_step = 0
        self.fault_count = 1
        self.hang_seconds = 0.0
        self.add_real("u", "input", unit="1", description="input, fed through to y")
        self.add_real("y", "output", unit="1", description="u + steps",
                      depends_on=("u",), getter=lambda: self.u + self.steps)
        self.add_real("tau", "output", unit="s", description="the time t")
        self.add_real("steps", "output", unit="1", description="steps completed")
        self.add_integer("fault", "parameter", description="0: none; otherwise raise")
        self.add_integer("fault_step", "parameter", description="steps before the fault")
        self.add_integer("fault_count", "parameter", description="unused (FaultInjector's)")
        self.add_real("hang_seconds", "parameter", unit="s",
                      description="unused (FaultInjector's)")

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.fault and self.steps == self.fault_step:
            raise RuntimeError(f"injected exception at step {int(self.steps)} "
                               f"(t = {current_time:.6g} s)")
        self.steps += 1
        self.tau = current_time + step_size
        return True
