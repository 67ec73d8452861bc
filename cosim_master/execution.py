"""The execution: owns the components, steps them, and feeds the observers.

``build_execution(scenario, options)`` instantiates the components of a parsed
scenario, applies parameter values, lays out the bus (one float64 slot per
exchanged or recorded output) and derives the step plan. ``Execution.run`` then
steps in ``t`` until the scan ends (``tau`` reaches the end of the requested
scans), the stop time is reached, or a component fails; observers receive the
recorded rows in blocks. Whatever happens, components are ended and observers
finished, so what was recorded stays on disk.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .algorithm import StepPlan, plan_steps
from .component import Component
from .errors import ComponentError, ScenarioError
from .fmu_component import FmuComponent
from .observers.base import Observer, RunInfo, RunStatus
from .scenario import Scenario, SignalRef

__all__ = ["RECORDED_ROLES", "Execution", "RunOptions", "build_execution"]

# Columns of every run's time series, after "time", when the scenario has them.
RECORDED_ROLES = ("tau", "eps", "eps_hat", "e_z", "L_e", "p_x", "p_y", "p_z")
_SCAN_ROLES = ("tau_end", "line_period", "n_lines", "scan_size", "e_z_star", "pattern",
               "eps_max", "eps_bar")


@dataclass(frozen=True)
class RunOptions:
    """How to run a scenario (everything the command line can change but parameters)."""

    step_size: float | None = None  # overrides the file's step
    # Stop at this t even if the scan is not done. Without it a run ends when tau reaches
    # the end of the scans; the file's stop time (a bound for tools that do not know tau)
    # is used only when the scenario has no scan length.
    stop_time: float | None = None
    scans: int = 1  # consecutive scans (forward, back, ...); 0 = run to stop time only
    record_every: int = 1
    record: tuple[str, ...] = ()  # extra "component.variable" columns
    tau_step: float | None = None  # tau-uniform mode: advance tau by this much per step
    mode: str = "gauss-seidel"
    block_rows: int = 4096
    extra: Mapping[str, Any] = field(default_factory=dict)  # metadata for the summary
    # Real-time pacing (hardware in the loop): pacer(k) returns when step k may start; it
    # is called once per step, before any output is read. None: run as fast as possible.
    pacer: Callable[[int], None] | None = None


class Execution:
    """A ready-to-run set of components with their bus and step plan."""

    def __init__(self, scenario: Scenario, components: Mapping[str, Component],
                 options: RunOptions, output_dir: Path) -> None:
        self.scenario = scenario
        self.components = dict(components)
        self.options = options
        self.output_dir = Path(output_dir)
        exp = scenario.experiment
        self.t0 = exp.start_time
        self.step_size = options.step_size if options.step_size is not None else exp.step_size
        self.stop_time = options.stop_time
        self.file_stop_time = exp.stop_time
        if options.step_size is not None and not options.step_size > 0:
            raise ScenarioError(f"--step-size must be > 0, not {options.step_size}")
        if options.tau_step is None and self.step_size is None:
            raise ScenarioError(f"{scenario.path.name}: no communication step size: the SSD "
                                "has none (osp:FixedStepAlgorithm baseStepSize) and none was "
                                "given (--step-size)")
        if options.record_every < 1:
            raise ScenarioError(f"--record-every must be >= 1, not {options.record_every}")
        if options.scans < 0:
            raise ScenarioError(f"--scans must be >= 0, not {options.scans}")
        if options.scans == 0 and self.stop_time is None:
            raise ScenarioError("--scans 0 runs until the stop time: give --stop-time")
        if self.stop_time is None and self.file_stop_time is None and \
                "tau_end" not in scenario.signals:
            raise ScenarioError(f"{scenario.name}: cannot tell when the run ends: no scan "
                                "length (tau_end signal) and no stop time")
        deps = {name: c.output_dependencies() for name, c in self.components.items()}
        self.plan: StepPlan = plan_steps(list(self.components), deps, scenario.connections,
                                         options.mode)
        self._layout_bus()
        # Refused here, not in the loop: the observers have not started yet.
        if options.tau_step is not None:
            self._check_tau_step()
        self._progress: tuple[int, float, float] = (0, self.t0, math.nan)
        self._initialized = False
        self._ended = False

    def _check_tau_step(self) -> None:
        tau_step = self.options.tau_step
        if not tau_step > 0:
            raise ScenarioError(f"--tau-step must be positive, not {tau_step}")
        if self._role_slot("eps") is None:
            raise ScenarioError("tau-uniform stepping needs an eps signal")
        for name, c in self.components.items():
            if not c.can_handle_variable_step:
                raise ScenarioError(f"tau-uniform stepping: component {name!r} cannot "
                                    "handle a variable communication step size")

    # -- layout ------------------------------------------------------------------------------
    def _layout_bus(self) -> None:
        sc = self.scenario
        wanted: dict[str, list[str]] = {name: [] for name in self.components}

        def want(ref: SignalRef) -> None:
            if ref.variable not in wanted[ref.component]:
                wanted[ref.component].append(ref.variable)

        for con in sc.connections:
            want(SignalRef(con.start_component, con.start_variable))
        self.record_refs: list[tuple[str, SignalRef]] = []
        tau = sc.signals.get("tau")
        if tau is None or not self._is_output(tau):
            raise ScenarioError(f"{sc.path.name}: no scan progress signal: no component has "
                                "an output 'tau' and no annotation names one")
        for role in RECORDED_ROLES:
            ref = sc.signals.get(role)
            if ref is not None and self._is_output(ref):
                self.record_refs.append((role, ref))
        for text in dict.fromkeys(self.options.record):  # a repeated --record: one column
            comp, _, var = text.partition(".")
            ref = SignalRef(comp, var)
            if comp not in self.components or var not in self.components[comp].variables:
                raise ScenarioError(f"--record {text}: no such component variable")
            if not self._is_output(ref):
                raise ScenarioError(f"--record {text}: only outputs can be recorded")
            self.record_refs.append((text, ref))
        for _, ref in self.record_refs:
            want(ref)
        for role in ("tau", "eps", "scan_done"):
            ref = sc.signals.get(role)
            if ref is not None and self._is_output(ref):
                want(ref)
        self.slot: dict[tuple[str, str], int] = {}
        for comp, names in wanted.items():
            for name in names:
                self.slot[(comp, name)] = len(self.slot)
        self.bus = np.zeros(max(len(self.slot), 1))
        inputs: dict[str, list[tuple[str, int]]] = {name: [] for name in self.components}
        for con in sc.connections:
            inputs[con.end_component].append(
                (con.end_variable, self.slot[(con.start_component, con.start_variable)]))
        for name, comp in self.components.items():
            outs = wanted[name]
            comp_inputs = inputs[name]
            comp.bind(outs, np.array([self.slot[(name, o)] for o in outs], dtype=np.intp),
                      [i for i, _ in comp_inputs],
                      np.array([s for _, s in comp_inputs], dtype=np.intp), self.bus)
        self.slot_names = {s: f"{c}.{v}" for (c, v), s in self.slot.items()}

    def _is_output(self, ref: SignalRef) -> bool:
        comp = self.components.get(ref.component)
        return comp is not None and ref.variable in comp.variables and \
            comp.variables[ref.variable].causality == "output"

    def _role_slot(self, role: str) -> int | None:
        ref = self.scenario.signals.get(role)
        if ref is None:
            return None
        return self.slot.get((ref.component, ref.variable))

    # -- life cycle --------------------------------------------------------------------------
    def setup(self, start_values: Mapping[str, Mapping[str, Any]] | None = None) -> None:
        """Instantiate every component and apply the scenario's parameter values."""
        for name, comp in self.components.items():
            comp.setup(self.t0, self.stop_time)
            values = {k: v.value for k, v in self.scenario.component(name).parameters.items()}
            if start_values and name in start_values:
                values.update(start_values[name])
            comp.set_start_values(values)

    def initialize(self) -> None:
        """Finish initialisation of every component."""
        for comp in self.components.values():
            comp.start()
        self._initialized = True

    def scan_info(self) -> dict[str, Any]:
        """Scan metadata read from the components after initialisation."""
        info: dict[str, Any] = {}
        for role in _SCAN_ROLES:
            ref = self.scenario.signals.get(role)
            if ref is not None:
                value = self.components[ref.component].get_values([ref.variable])[0]
                info[role] = value.decode() if isinstance(value, bytes) else value
        return info

    def _check_rate_limit(self, scan: Mapping[str, Any]) -> None:
        """Refuse, before the first step, a rate range that reaches the XY stability limit."""
        if "eps_max" not in scan or "eps_bar" not in scan:
            return
        eps_max, eps_bar = float(scan["eps_max"]), float(scan["eps_bar"])
        if not eps_max < eps_bar:  # NaN is refused too
            sig = self.scenario.signals
            raise ScenarioError(
                f"{self.scenario.name}: {sig['eps_max']} = {eps_max:.6g} is not below the "
                f"stability limit {sig['eps_bar']} = {eps_bar:.6g} of these settings: the "
                f"loop would diverge; set -p {sig['eps_max']}=<value below {eps_bar:.4g}>")

    def run_info(self, scan: Mapping[str, Any]) -> RunInfo:
        """The description handed to observers."""
        names = ["time"] + [name for name, _ in self.record_refs]
        units = ["s"] + [self.components[r.component].variables[r.variable].unit or ""
                         for _, r in self.record_refs]
        scans = self.options.scans
        # --scans 0 runs to the stop time: the scan length does not say where the run ends.
        tau_end = float(scan.get("tau_end", math.nan)) * scans if scans else math.nan
        return RunInfo(
            scenario=self.scenario.name, output_dir=self.output_dir, names=tuple(names),
            units=tuple(units),
            step_size=0.0 if self.options.tau_step is not None else float(self.step_size),
            record_every=self.options.record_every, tau_end=tau_end,
            line_period=float(scan.get("line_period", math.nan)),
            n_lines=int(scan.get("n_lines", 0)), scans=max(scans, 1),
            scan_size=float(scan.get("scan_size", math.nan)),
            pattern=str(scan.get("pattern", "")),
            e_z_star=float(scan["e_z_star"]) if "e_z_star" in scan else None,
            extra={**{f"{c.name}.{k}": v.value for c in self.scenario.components
                      for k, v in c.parameters.items()}, **self.options.extra})

    def run(self, observers: Sequence[Observer] = (),
            on_start: Callable[[RunInfo], None] | None = None) -> RunStatus:
        """Set up, initialise and step until the scan ends; always ends the components.

        A component failure while setting up, or any failure while stepping, gives a
        failed status (never an exception); every observer is finished either way, so
        what was recorded stays on disk and ``summary.json`` says how the run ended. A
        refusal before the observers start (a scenario error, such as ``eps_max`` not
        below ``eps_bar``, or ``on_start`` raising) is raised and writes nothing.
        """
        wall0 = time.perf_counter()
        notifier = _Notifier(observers)
        info: RunInfo | None = None
        started = False
        restore = self._catch_interrupts()
        try:
            try:
                if not self._initialized:
                    self.setup()
                    self.initialize()
                scan = self.scan_info()
                self._check_rate_limit(scan)
                info = self.run_info(scan)
            except ComponentError:
                info = self.run_info({})  # tell observers what we know, then fail
                raise
            finally:
                if info is not None:
                    if on_start is not None:
                        on_start(info)
                    notifier.call("simulation_initialized", info)
                    started = True
            k, t, tau, reason = self._loop(notifier, info)
            status = RunStatus(ok=True, reason=reason, steps=k, t_end=t, tau_end=tau,
                               wall_time_s=time.perf_counter() - wall0, error=None)
        except ComponentError as exc:
            k, t, tau = self._progress
            err = exc.located(t, None if math.isnan(tau) else tau)
            status = RunStatus(ok=False, reason=str(err), steps=k, t_end=t, tau_end=tau,
                               wall_time_s=time.perf_counter() - wall0, error=err.as_dict())
        except KeyboardInterrupt:
            k, t, tau = self._progress
            reason = self._stop_reason or "interrupted"
            status = RunStatus(ok=False, reason=reason, steps=k, t_end=t, tau_end=tau,
                               wall_time_s=time.perf_counter() - wall0,
                               error={"component": None, "variable": None, "t": t,
                                      "tau": tau, "message": self._stop_reason or
                                      "interrupted by the user"})
        except Exception as exc:
            if not started:
                raise  # refused before the observers started: nothing to finish
            # Observers are running: whatever failed, they finish and the summary says so.
            k, t, tau = self._progress
            message = str(exc) if isinstance(exc, ScenarioError) else \
                f"{type(exc).__name__}: {exc}"
            status = RunStatus(ok=False, reason=message, steps=k, t_end=t, tau_end=tau,
                               wall_time_s=time.perf_counter() - wall0,
                               error={"component": None, "variable": None, "t": t,
                                      "tau": None if math.isnan(tau) else tau,
                                      "message": message})
        finally:
            restore()
            self.end()
        if started:
            notifier.call("finished", status)
        return status

    _stop_requested = False
    _stop_reason: str | None = None

    def request_stop(self, reason: str) -> None:
        """Stop at the next step boundary, as Ctrl-C does; ``reason`` goes into the status.

        Safe to call from any thread (a live view's server) and from a signal handler.
        The first request's reason is kept.
        """
        if not self._stop_requested:
            self._stop_reason = reason
            self._stop_requested = True

    def _catch_interrupts(self) -> Callable[[], None]:
        """Turn Ctrl-C into a stop at the next step boundary; returns the undo.

        Raised by the default handler, the ``KeyboardInterrupt`` could land inside an
        FMU's Python code and come back as ``fmi2Fatal``. A second Ctrl-C interrupts at
        once. A pacer (hardware in the loop) brings its own handling.
        """
        if self.options.pacer is not None or threading.current_thread() is not \
                threading.main_thread():
            return lambda: None

        def request_stop(signum: int, frame: Any) -> None:
            if self._stop_requested:
                raise KeyboardInterrupt
            self._stop_requested = True

        previous = signal.signal(signal.SIGINT, request_stop)
        return lambda: signal.signal(signal.SIGINT, previous)

    def _loop(self, notifier: _Notifier, info: RunInfo) -> tuple[int, float, float, str]:
        """The hot path. Returns (steps, t, tau, reason)."""
        comps = self.components
        plan = self.plan
        reads = tuple(comps[c].read_outputs for c in plan.state_only)
        through = tuple((comps[c].write_inputs, comps[c].read_outputs) for c in plan.feedthrough)
        writes = tuple(comps[c].write_inputs for c in (*plan.state_only, *plan.rewrite))
        steps = tuple(c.do_step for c in comps.values())
        bus = self.bus
        bus_sum = bus.sum
        isfinite = math.isfinite
        tau_slot = self._role_slot("tau")
        eps_slot = self._role_slot("eps")
        done_slot = self._role_slot("scan_done") if self.options.scans == 1 else None
        tau_stop = info.tau_end if self.options.scans > 0 else math.inf
        if math.isnan(tau_stop):
            tau_stop = math.inf
        t_stop = self.stop_time if self.stop_time is not None else math.inf
        if math.isinf(tau_stop) and math.isinf(t_stop):
            if self.file_stop_time is None:  # checked in __init__ unless tau_end is NaN
                raise ScenarioError(f"{self.scenario.name}: cannot tell when the run ends: no "
                                    "scan length (tau_end signal) and no stop time")
            t_stop = self.file_stop_time
        h_fixed = self.step_size
        tau_step = self.options.tau_step
        n_stop = (round((t_stop - self.t0) / h_fixed)
                  if tau_step is None and not math.isinf(t_stop) else math.inf)
        rec_every = self.options.record_every
        rec_slots = np.array([self.slot[(r.component, r.variable)] for _, r in self.record_refs],
                             dtype=np.intp)
        rows = self.options.block_rows
        block = np.empty((rows, 1 + len(rec_slots)))
        row = 0
        pace = self.options.pacer
        k, t, tau = 0, self.t0, math.nan
        reason = ""
        try:
            while True:
                self._progress = (k, t, tau)
                if pace is not None:
                    pace(k)
                if self._stop_requested:
                    raise KeyboardInterrupt
                for read in reads:
                    read()
                for write, read in through:
                    write()
                    read()
                for write in writes:
                    write()
                tau = bus[tau_slot]  # first, so that a failure below reports this tau
                if not isfinite(bus_sum()):
                    self._raise_non_finite(t)
                if tau >= tau_stop or (done_slot is not None and bus[done_slot] > 0.5):
                    reason = "scan complete"
                elif k >= n_stop or (tau_step is not None and t >= t_stop):
                    reason = "stop time reached"
                # The last row is always recorded, whatever record_every says.
                if k % rec_every == 0 or reason:
                    block[row, 0] = t
                    np.take(bus, rec_slots, out=block[row, 1:])
                    row += 1
                    if row == rows:
                        notifier.call("block_complete", block)
                        row = 0
                if reason:
                    break
                if tau_step is None:
                    h = h_fixed
                else:
                    eps = bus[eps_slot]
                    if not eps > 0:
                        self._raise_bad_eps(eps)
                    h = tau_step / eps
                    last = t + h >= t_stop
                    if last:
                        h = t_stop - t  # the last step ends on the stop time
                for do_step in steps:
                    do_step(t, h)
                k += 1
                # Integer step count: t = t0 + k h, no accumulated rounding.
                if tau_step is None:
                    t = self.t0 + k * h_fixed
                else:
                    t = t_stop if last else t + h
        finally:
            self._progress = (k, t, tau)
            if row:
                notifier.call("block_complete", block[:row])
        return k, t, tau, reason

    def _raise_non_finite(self, t: float) -> None:
        # Blame the first non-finite output in the order of reading (a NaN spreads
        # downstream within the communication point), not in bus order.
        plan = self.plan
        for comp in (*plan.state_only, *plan.feedthrough):
            for (c, var), slot in self.slot.items():
                if c == comp and not math.isfinite(self.bus[slot]):
                    raise ComponentError(comp, f"output is {self.bus[slot]} (not finite)",
                                         variable=var, t=t)
        raise AssertionError("no non-finite output")  # the bus sum was not finite

    def _raise_bad_eps(self, eps: float) -> None:
        ref = self.scenario.signals["eps"]
        raise ComponentError(ref.component, f"output is {eps}: tau-uniform stepping "
                             "(--tau-step) needs eps > 0", variable=ref.variable)

    def end(self) -> None:
        """End every component (idempotent)."""
        if self._ended:
            return
        self._ended = True
        for comp in self.components.values():
            comp.end()


class _Notifier:
    """Calls observer hooks; an observer that raises is reported and dropped, not fatal."""

    def __init__(self, observers: Sequence[Observer]) -> None:
        self.observers = list(observers)

    def call(self, hook: str, *args: Any) -> None:
        for obs in list(self.observers):
            try:
                getattr(obs, hook)(*args)
            except Exception as exc:
                print(f"cosim: observer {type(obs).__name__} failed in {hook} and is "
                      f"detached: {exc}", file=sys.stderr)
                self.observers.remove(obs)


def build_execution(scenario: Scenario, options: RunOptions | None = None,
                    output_dir: Path | None = None,
                    factories: Mapping[str, Callable[[str, Path], Component]] | None = None
                    ) -> Execution:
    """Instantiate the components of ``scenario``.

    ``factories`` maps component names to constructors that replace the FMU (the
    hardware-in-the-loop master puts a DAQ driver where the plant was).
    """
    options = options or RunOptions()
    factories = factories or {}
    components: dict[str, Component] = {}
    for spec in scenario.components:
        make = factories.get(spec.name, FmuComponent)
        components[spec.name] = make(spec.name, spec.source)
    out = output_dir if output_dir is not None else Path("results") / scenario.name
    return Execution(scenario, components, options, out)
