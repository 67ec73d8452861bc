"""The step planner: the order in which the master exchanges values at each communication point.

A step of the fixed-step algorithm is a sampled-data step, like the dSPACE loop of
the paper's experiment: every input at ``t_k`` sees outputs *at* ``t_k``, then all
components advance to ``t_{k+1}``. Outputs that depend only on a component's state
(declared ``dependencies=""``) are read first; components with direct feedthrough
(the scan generator: ``tau -> r``) are visited in topological order of their
connections (Gauss-Seidel within the communication point), so ``eps``, ``tau``,
``r(tau)`` and the controllers see consistent values. A cycle that passes through
an input without direct feedthrough is no algebraic loop: it is ordered so that every
output is right, and a component whose input was written before its source was read
writes its inputs again after all outputs are read (``rewrite``). A cycle of direct
feedthrough (an algebraic loop) cannot be ordered: it is broken at one connection
inside the cycle (one per cycle), which then carries the value of the previous
communication point (a Jacobi break), and the plan says where.

``jacobi`` mode reads every output before any input is written, as libcosim's fixed
step algorithm does; it delays every feedthrough path by one step and exists to
compare with third-party engines.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .scenario import ConnectionSpec

__all__ = ["StepPlan", "plan_steps"]


@dataclass(frozen=True)
class StepPlan:
    """Which components to read first, which to visit in order, and the loop breaks."""

    state_only: tuple[str, ...]  # outputs depend on the state only: read before any write
    feedthrough: tuple[str, ...]  # in order: write inputs, then read outputs
    jacobi_breaks: tuple[ConnectionSpec, ...]  # use the previous point's value
    mode: str
    # Feedthrough components that write their inputs again after every output is read: an
    # input without feedthrough comes from a component visited later (or from itself). All
    # its inputs are re-sent, so a loop break into it also steps with the current value.
    rewrite: tuple[str, ...] = ()

    def describe(self) -> str:
        """One paragraph for ``cosim info`` and the run log."""
        text = (f"{self.mode} stepping: outputs read first from "
                f"{', '.join(self.state_only) or 'none'}; feedthrough order "
                f"{' -> '.join(self.feedthrough) or 'none'}")
        if self.rewrite:
            text += "; inputs written again at the end for " + ", ".join(self.rewrite)
        if self.jacobi_breaks:
            text += "; algebraic loop broken (previous-step value) at " + ", ".join(
                str(c) for c in self.jacobi_breaks)
        return text


def plan_steps(components: Sequence[str],
               dependencies: Mapping[str, Mapping[str, tuple[str, ...] | None]],
               connections: Sequence[ConnectionSpec], mode: str = "gauss-seidel") -> StepPlan:
    """Derive the exchange order from the connection graph.

    Parameters
    ----------
    components : sequence of str
        Component names, in file order (the tie-break of the topological sort).
    dependencies : mapping
        Per component, output name -> inputs it depends on directly (``None``: unknown,
        taken as all inputs).
    connections : sequence of ConnectionSpec
    mode : {"gauss-seidel", "jacobi"}
    """
    if mode not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"mode must be 'gauss-seidel' or 'jacobi', not {mode!r}")
    connected_inputs: dict[str, set[str]] = {c: set() for c in components}
    for con in connections:
        connected_inputs[con.end_component].add(con.end_variable)

    def feeds_through(comp: str, inputs: set[str]) -> bool:
        for deps in dependencies[comp].values():
            if deps is None and inputs:
                return True
            if deps and inputs.intersection(deps):
                return True
        return False

    if mode == "jacobi":
        return StepPlan(tuple(components), (), (), mode)

    through = [c for c in components if feeds_through(c, connected_inputs[c])]
    state_only = tuple(c for c in components if c not in through)
    # Every connection between feedthrough components orders them (so inputs are fresh when
    # written); only those into an input that feeds through (hard) make an algebraic loop.
    edges = [con for con in connections
             if con.start_component in through and con.end_component in through]
    hard = [e for e in edges if feeds_through(e.end_component, {e.end_variable})]
    order: list[str] = []
    breaks: list[ConnectionSpec] = []
    remaining = list(through)

    def blocked(c: str, among: list[ConnectionSpec]) -> bool:
        return any(e.end_component == c and e.start_component in remaining for e in among)

    while remaining:
        ready = ([c for c in remaining if not blocked(c, edges)]
                 or [c for c in remaining if not blocked(c, hard)])
        if not ready:
            # Algebraic loop: break one hard edge that lies on a cycle (inside a strongly
            # connected component), into its first component in file order.
            victim = _edge_on_cycle(remaining, hard)
            breaks.append(victim)
            hard.remove(victim)
            edges.remove(victim)
            continue
        order.append(ready[0])
        remaining.remove(ready[0])
    position = {c: i for i, c in enumerate(order)}
    # Non-feedthrough inputs whose source is read later: write again once all are read.
    late = {e.end_component for e in edges
            if position[e.start_component] >= position[e.end_component]}
    rewrite = tuple(c for c in order if c in late)
    return StepPlan(state_only, tuple(order), tuple(breaks), mode, rewrite)


def _edge_on_cycle(nodes: list[str], edges: list[ConnectionSpec]) -> ConnectionSpec:
    """An edge of a cycle among ``nodes``: both ends in one strongly connected component."""
    succ: dict[str, set[str]] = {n: set() for n in nodes}
    for e in edges:
        if e.start_component in succ and e.end_component in succ:
            succ[e.start_component].add(e.end_component)

    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for m in succ[todo.pop()]:
                if m not in seen:
                    seen.add(m)
                    todo.append(m)
        return seen

    reachable = {n: reach(n) for n in nodes}  # a handful of components: no Tarjan needed
    for n in nodes:  # file order
        # n is on a cycle iff it reaches itself; an edge m -> n lies on a cycle iff n
        # reaches m (m and n in one strongly connected component).
        if n in reachable[n]:
            return next(e for e in edges
                        if e.end_component == n and e.start_component in reachable[n])
    raise AssertionError("no ready component but no cycle")  # cannot happen
