"""The stepping algorithm: the exchange plan, the bus, and the size of each step.

A :class:`StepAlgorithm` owns what libcosim's ``fixed_step_algorithm`` owns: the order of
the exchange at every communication point (a :class:`~cosim_master.step_plan.StepPlan`),
the *bus* through which values move (one float64 slot per exchanged or exposed output),
and the step sizing: :class:`FixedStep` (``h`` constant, ``t = t0 + k h``) or
:class:`VariableStep` (``h = numerator / v`` for a variable ``v`` read at the start of the
step: with ``v = eps`` and ``numerator = dtau`` the scan progress ``tau`` advances
uniformly). It knows nothing of AFMs: which variable sizes the step is the caller's choice.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .component import Component
from .errors import ScenarioError
from .scenario import ConnectionSpec, SignalRef
from .step_plan import StepPlan, plan_steps

__all__ = ["FixedStep", "StepAlgorithm", "VariableStep"]


@dataclass(frozen=True)
class FixedStep:
    """A constant communication step ``h`` in s."""

    h: float

    def __post_init__(self) -> None:
        if not (self.h > 0 and self.h < float("inf")):
            raise ScenarioError(f"the communication step must be a finite time > 0 s, "
                                f"not {self.h}")


@dataclass(frozen=True)
class VariableStep:
    """``h = numerator / value(ref)``, from the value at the start of each step.

    ``requirement`` is what an error says when the value is not > 0.
    """

    ref: SignalRef
    numerator: float
    requirement: str = "variable step sizing needs it > 0"

    def __post_init__(self) -> None:
        if not (self.numerator > 0 and self.numerator < float("inf")):
            raise ScenarioError(f"the variable step's numerator must be finite and > 0, "
                                f"not {self.numerator}")


class StepAlgorithm:
    """Plan, bus and step sizing of a co-simulation (see the module docstring).

    Parameters
    ----------
    sizing : FixedStep or VariableStep
    mode : {"gauss-seidel", "jacobi"}
        Exchange order at each communication point (see :mod:`cosim_master.step_plan`).
    """

    def __init__(self, sizing: FixedStep | VariableStep, mode: str = "gauss-seidel") -> None:
        if mode not in ("gauss-seidel", "jacobi"):
            raise ScenarioError(f"the algorithm must be gauss-seidel or jacobi, not {mode!r}")
        self.sizing = sizing
        self.mode = mode
        self.plan: StepPlan | None = None
        self.bus = np.zeros(1)
        self.slot: dict[tuple[str, str], int] = {}
        self.slot_names: dict[int, str] = {}

    def plan_for(self, components: Mapping[str, Component],
                 connections: Sequence[ConnectionSpec]) -> StepPlan:
        """The exchange order of these components (also before :meth:`initialize`)."""
        deps = {name: c.output_dependencies() for name, c in components.items()}
        return plan_steps(list(components), deps, connections, self.mode)

    def layout(self, components: Mapping[str, Component],
               connections: Sequence[ConnectionSpec], exposed: Sequence[SignalRef]) -> None:
        """Plan the order, lay out the bus and bind every component to its slots.

        ``exposed`` outputs get a slot too (recorded, watched by a stop condition, sizing
        the step), after the connected ones.
        """
        if isinstance(self.sizing, VariableStep):
            for name, c in components.items():
                if not c.can_handle_variable_step:
                    raise ScenarioError(f"variable step sizing: component {name!r} cannot "
                                        "handle a variable communication step size")
        self.plan = self.plan_for(components, connections)
        wanted: dict[str, list[str]] = {name: [] for name in components}

        def want(component: str, variable: str) -> None:
            if variable not in wanted[component]:
                wanted[component].append(variable)

        for con in connections:
            want(con.start_component, con.start_variable)
        for ref in exposed:
            comp = components.get(ref.component)
            if comp is None or ref.variable not in comp.variables or \
                    comp.variables[ref.variable].causality != "output":
                raise ScenarioError(f"{ref} is not an output of the scenario's components")
            want(ref.component, ref.variable)
        self.slot = {}
        for comp_name, names in wanted.items():
            for name in names:
                self.slot[(comp_name, name)] = len(self.slot)
        self.bus = np.zeros(max(len(self.slot), 1))
        inputs: dict[str, list[tuple[str, int]]] = {name: [] for name in components}
        for con in connections:
            inputs[con.end_component].append(
                (con.end_variable, self.slot[(con.start_component, con.start_variable)]))
        for name, comp in components.items():
            outs = wanted[name]
            comp_inputs = inputs[name]
            comp.bind(outs, np.array([self.slot[(name, o)] for o in outs], dtype=np.intp),
                      [i for i, _ in comp_inputs],
                      np.array([s for _, s in comp_inputs], dtype=np.intp), self.bus)
        self.slot_names = {s: f"{c}.{v}" for (c, v), s in self.slot.items()}

    def slot_of(self, ref: SignalRef) -> int:
        """The bus slot of an exposed or connected output."""
        try:
            return self.slot[(ref.component, ref.variable)]
        except KeyError:
            raise ScenarioError(f"{ref} is not on the bus (neither connected nor "
                                "exposed)") from None

    def describe(self) -> str:
        """The plan and the sizing, for logs."""
        plan = self.plan.describe() if self.plan is not None else f"{self.mode} stepping"
        if isinstance(self.sizing, FixedStep):
            return f"{plan}; fixed step {self.sizing.h:g} s"
        return f"{plan}; step {self.sizing.numerator:g} / {self.sizing.ref}"
