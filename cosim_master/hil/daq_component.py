"""A DAQ driver as a master component: it takes the plant FMU's place on the bus.

This module's one job is :class:`DaqComponent`, which implements
:class:`cosim_master.component.Component` over a :class:`~cosim_master.hil.driver.DaqDriver`,
so that ``build_run(..., factories={"plant": ...})`` puts real (or virtual) I/O where
the plant FMU was. Its variables are exactly the channel map's:

- each ``[[input]]`` signal is an **output** of the component (``p_x``, ``e_z``, ...),
  a function of the sample only (no direct feedthrough, like the plant FMU's);
- each written ``[[output]]`` signal is an **input** (``u_x``, ...);
- the simulation-only truths of the plant FMU (``height``, ``grad_x``, ``grad_y``) are
  *not* variables unless a channel maps them: a DAQ cannot measure them, and a NaN would
  stop the master. The HIL runner refuses a scenario that connects one (the Ren adapter's
  ``grad_x``) unless the map provides it or the user asks for zeros (``zero_outputs``:
  then the component reports exactly 0.0 for it, and says so in the summary);
- two timing outputs, ``lateness`` (s: how late this step started on the DAQ's clock) and
  ``deadline_misses`` (count so far), to record with ``--record plant.lateness``.

Per step: ``read_outputs`` reads the DAQ (the sample at this step's instant),
``write_inputs`` writes the commands at once (the sooner, the more slack), ``do_step``
only checks the step size: the DAQ's clock advances by itself. ``end`` drives the DAQ to
its safe state first, whatever ended the run, with Ctrl-C held off meanwhile.
"""

from __future__ import annotations

import math
import signal
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cosim_master.component import VariableInfo
from cosim_master.errors import ComponentError, ScenarioError

from .driver import DaqDriver, DaqError

__all__ = ["TIMING_OUTPUTS", "DaqComponent", "DeadlinePolicy"]

# Outputs every DaqComponent has besides its channels.
TIMING_OUTPUTS = ("lateness", "deadline_misses")


@dataclass(frozen=True)
class DeadlinePolicy:
    """What to do when the DAQ reports commands that missed their sample instant.

    Parameters
    ----------
    stop_after : int, optional
        Stop the run (safe state, results kept) after this many misses in a row; None
        continues and counts.
    warmup : int
        Steps at the start whose misses do not count towards ``stop_after`` (the first
        calls of every component are slow); the paper's dSPACE loop has no such grace,
        NI-DAQmx calls it warm-up iterations.
    """

    stop_after: int | None = None
    warmup: int = 10

    def __post_init__(self) -> None:
        if self.stop_after is not None and self.stop_after < 1:
            raise ValueError(f"deadline policy: stop after must be >= 1 miss, "
                             f"not {self.stop_after}")
        if self.warmup < 0:
            raise ValueError(f"deadline policy: warm-up must be >= 0 steps, not {self.warmup}")

    def describe(self) -> str:
        """One phrase for messages and the summary."""
        if self.stop_after is None:
            return "continue and count"
        return f"stop after {self.stop_after} in a row (after {self.warmup} warm-up steps)"


class DaqComponent:
    """The plant's place on the master's bus, served by a DAQ driver.

    Parameters
    ----------
    name : str
        Component name (the SSP's plant component, ``"plant"``).
    driver : DaqDriver
        Not yet opened; the component opens, starts, makes safe and closes it.
    step_size : float
        The communication step the DAQ's clock runs at, s.
    policy : DeadlinePolicy, optional
    zero_outputs : sequence of str
        Plant outputs the DAQ cannot read, reported as 0.0 (see the module docstring).
    units : Mapping, optional
        Units of the replaced plant FMU's variables: a channel map whose unit differs is
        refused.

    Attributes
    ----------
    safe_state : dict or None
        What :meth:`end` did to the outputs (``{"reached": ..., "outputs" or "reason"}``).
    parameters : dict
        The scenario's parameter values for the plant (the sim backend's plant FMU uses
        them; real hardware does not).
    """

    can_handle_variable_step = False

    def __init__(self, name: str, driver: DaqDriver, step_size: float, *,
                 policy: DeadlinePolicy | None = None, zero_outputs: Sequence[str] = (),
                 units: Mapping[str, str | None] | None = None) -> None:
        self.name = name
        self.driver = driver
        self.step_size = float(step_size)
        self.policy = policy or DeadlinePolicy()
        self.zero_outputs = tuple(zero_outputs)
        cmap = driver.channel_map
        if units:
            for c in (*cmap.inputs, *cmap.outputs):
                want = units.get(c.signal)
                if want is not None and c.constant is None and want != c.unit:
                    raise ScenarioError(
                        f"{cmap.source}: [[{c.direction}]] signal {c.signal!r} has unit "
                        f"{c.unit!r}, but the plant it replaces declares {want!r}")
        variables: dict[str, VariableInfo] = {}
        vr = 0

        def add(n: str, causality: str, unit: str, description: str) -> None:
            nonlocal vr
            if n in variables:
                raise ScenarioError(f"component {name!r}: {n!r} is both a channel and a "
                                    f"{'timing output' if n in TIMING_OUTPUTS else 'zero output'}")
            variables[n] = VariableInfo(n, vr, "Real", causality, "continuous", unit,
                                        description=description)
            vr += 1

        for c in cmap.inputs:
            add(c.signal, "output", c.unit, f"read on {c.channel}")
        for s in driver.written:
            c = cmap[s]
            add(s, "input", c.unit, f"written on {c.channel}")
        for s in self.zero_outputs:
            add(s, "output", (units or {}).get(s) or "", "not measured by the DAQ: reported "
                "as 0")
        add("lateness", "output", "s", "how late this step started on the DAQ's clock")
        add("deadline_misses", "output", "1", "commands that missed their sample instant")
        self.variables = variables
        self.parameters: dict[str, Any] = {}
        self.safe_state: dict[str, Any] | None = None
        self._sample = np.zeros(len(cmap.inputs))
        self._command = np.zeros(len(driver.written))
        self._opened = False
        self._ended = False
        self._steps = 0
        self._warmup_misses = 0  # deadline misses reported by the end of the warm-up
        self._bus: np.ndarray | None = None

    # -- description -------------------------------------------------------------------
    def output_dependencies(self) -> dict[str, tuple[str, ...] | None]:
        """Every output is a sample (or a constant): none depends on this step's inputs."""
        return {n: () for n, v in self.variables.items() if v.causality == "output"}

    # -- life cycle ----------------------------------------------------------------------
    def setup(self, t0: float, t_stop: float | None) -> None:
        """Open the DAQ: configure its channels and timing (a virtual DAQ starts its process)."""
        self._opened = True  # end() closes even a half-opened DAQ
        self._call(self.driver.open)

    def set_start_values(self, values: Mapping[str, float | int | bool | str]) -> None:
        """Keep the scenario's plant parameters; the sim backend gives them to its plant."""
        self.parameters = dict(values)
        give = getattr(self.driver, "set_plant_parameters", None)
        if give is not None:
            give(values)

    def bind(self, outputs: Sequence[str], out_slots: np.ndarray, inputs: Sequence[str],
             in_slots: np.ndarray, bus: np.ndarray) -> None:
        """Route the sample to the bound output slots and the bound input slots to the DAQ."""
        self._bus = bus
        signals = self.driver.channel_map.input_signals
        ai, ai_slots, zeros = [], [], []
        self._lateness_slot = self._misses_slot = None
        for n, s in zip(outputs, out_slots, strict=True):
            if n == "lateness":
                self._lateness_slot = int(s)
            elif n == "deadline_misses":
                self._misses_slot = int(s)
            elif n in self.zero_outputs:
                zeros.append(int(s))
            else:
                ai.append(signals.index(n))
                ai_slots.append(int(s))
        self._ai_index = np.array(ai, dtype=np.intp)
        self._ai_slots = np.array(ai_slots, dtype=np.intp)
        self._zero_slots = np.array(zeros, dtype=np.intp)
        written = self.driver.written
        unbound = [w for w in written if w not in inputs]
        if unbound:
            raise ScenarioError(f"component {self.name!r}: the DAQ writes {unbound}, but "
                                "nothing in the scenario drives them; connect them, give "
                                "them a 'constant' in the channel map, or remove them")
        self._cmd_index = np.array([written.index(n) for n in inputs], dtype=np.intp)
        self._in_slots = np.asarray(in_slots, dtype=np.intp)
        self._inbound = np.zeros(len(inputs))

    def start(self) -> None:
        """Start the DAQ's clock; the first sample (at ``t0``) becomes readable."""
        self._call(self.driver.start)
        bus = self._bus
        if bus is not None and len(self._zero_slots):
            bus[self._zero_slots] = 0.0

    # -- hot path ------------------------------------------------------------------------
    def read_outputs(self) -> None:
        """The DAQ's sample of this step into the bus; apply the deadline policy."""
        driver = self.driver
        try:
            driver.read(self._sample)
        except DaqError as exc:
            raise ComponentError(self.name, str(exc)) from None
        bus = self._bus
        bus[self._ai_slots] = self._sample[self._ai_index]
        if self._lateness_slot is not None:
            bus[self._lateness_slot] = driver.pacer.last_lateness
        if self._misses_slot is not None:
            bus[self._misses_slot] = driver.deadline_misses
        stop = self.policy.stop_after
        if stop is not None:
            if self._steps < self.policy.warmup:
                self._warmup_misses = driver.deadline_misses
            else:
                # Only the part of the run after the warm-up counts: the run of misses
                # can reach back into the warm-up, the misses since cannot.
                run = min(driver.consecutive_misses,
                          driver.deadline_misses - self._warmup_misses)
                if run >= stop:
                    raise ComponentError(
                        self.name, f"{run} deadline misses in a row (policy: "
                        f"{self.policy.describe()}); the DAQ is put in its safe state")
        self._steps += 1

    def write_inputs(self) -> None:
        """Write this step's commands to the DAQ now."""
        np.take(self._bus, self._in_slots, out=self._inbound)
        self._command[self._cmd_index] = self._inbound
        try:
            self.driver.write(self._command)
        except DaqError as exc:
            raise ComponentError(self.name, str(exc)) from None

    def do_step(self, t: float, h: float) -> None:
        """Nothing to compute: the DAQ's clock advances by itself. Checks the step size."""
        if h != self.step_size and not math.isclose(h, self.step_size, rel_tol=1e-12):
            raise ComponentError(self.name, f"the DAQ's clock runs at a step of "
                                 f"{self.step_size:g} s; the master asked for {h:g} s")

    # -- the compiled kernel's side ----------------------------------------------------------
    def kernel_entry(self, entry: Any, keep: Any) -> None:
        """This component's kernel table entry: the virtual DAQ natively, else called back.

        With the ``sim`` backend the kernel reads the sample from and writes the command
        to the shared block itself, applies the deadline policy and reports lateness and
        misses, as :meth:`read_outputs` and :meth:`write_inputs` do; other backends (an NI
        device through nidaqmx) are called back in Python once per step.
        """
        from cosim_master.kernel import binding as b

        native = getattr(self.driver, "native_exchange", None)
        shared = native() if native is not None else None
        if shared is None:
            entry.kind = b.CK_CALLBACK
            return
        ex = shared["exchange"]
        i32, i64, f64 = b.c_int32, b.c_int64, b.c_double
        d = self._native = b.CkVdaq()
        d.header = keep.pointer(ex.header, i64)
        d.word = keep.pointer(ex.word, i32)
        d.values, d.command = keep.pointer(ex.values, f64), keep.pointer(ex.command, f64)
        d.sample = keep.pointer(ex.sample, f64)
        d.n_in, d.n_out, d.k = len(ex.sample), len(ex.command), shared["k"]
        d.n_ai = len(self._ai_index)
        d.ai_index = keep.ptr(self._ai_index, np.int32, i32)
        d.ai_slot = keep.ptr(self._ai_slots, np.int64, i64)
        d.n_zero, d.zero_slot = len(self._zero_slots), keep.ptr(self._zero_slots, np.int64, i64)
        d.lateness_slot = -1 if self._lateness_slot is None else self._lateness_slot
        d.misses_slot = -1 if self._misses_slot is None else self._misses_slot
        d.n_cmd = len(self._cmd_index)
        d.cmd_index = keep.ptr(self._cmd_index, np.int32, i32)
        d.in_slot = keep.ptr(self._in_slots, np.int64, i64)
        d.sample_copy = keep.pointer(self._sample, f64)
        d.command_copy = keep.pointer(self._command, f64)
        d.stop_after = -1 if self.policy.stop_after is None else self.policy.stop_after
        d.warmup, d.steps, d.warmup_misses = (self.policy.warmup, self._steps,
                                              self._warmup_misses)
        d.conn_fd, d.answer_timeout = shared["conn_fd"], shared["answer_timeout"]
        d.step_size = self.step_size
        keep.hold(d)
        entry.kind = b.CK_VDAQ
        entry.instance = b.ctypes.addressof(d)

    def kernel_collect(self) -> None:
        """Take back what the kernel did (after each of its returns)."""
        d = getattr(self, "_native", None)
        if d is not None:
            self.driver.native_sync(d.k)
            self._steps, self._warmup_misses = d.steps, d.warmup_misses

    def kernel_failure(self) -> ComponentError:
        """The error for a failure the kernel reported for this component."""
        d = self._native
        why = d.failure
        if why == 1:  # the deadline policy
            return ComponentError(self.name, f"{d.failure_run} deadline misses in a row "
                                  f"(policy: {self.policy.describe()}); the DAQ is put in "
                                  "its safe state")
        if why == 4:
            return ComponentError(self.name, f"the DAQ's clock runs at a step of "
                                  f"{self.step_size:g} s; the master asked for another")
        what = {2: "gone", 3: "timeout", 5: "watchdog"}.get(why, "gone")
        return ComponentError(self.name, self.driver.failure(what))

    # -- outside the hot path ----------------------------------------------------------------
    def get_values(self, names: Sequence[str]) -> list[float | int | bool | str]:
        """Latest values of outputs (inputs: last command), or the kept parameters."""
        out: list[float | int | bool | str] = []
        signals = self.driver.channel_map.input_signals
        for n in names:
            if n in signals:
                out.append(float(self._sample[signals.index(n)]))
            elif n in self.driver.written:
                out.append(float(self._command[self.driver.written.index(n)]))
            elif n in self.zero_outputs:
                out.append(0.0)
            elif n == "lateness":
                out.append(float(self.driver.pacer.last_lateness))
            elif n == "deadline_misses":
                out.append(self.driver.deadline_misses)
            elif n in self.parameters:
                out.append(self.parameters[n])
            else:
                raise ScenarioError(f"component {self.name!r} has no variable {n!r}")
        return out

    def end(self) -> None:
        """Safe state first, then close the DAQ; idempotent, also after any failure."""
        if self._ended:
            return
        self._ended = True
        if not self._opened:
            return
        with _sigint_held():
            try:
                self.safe_state = self.driver.safe_state()
            except Exception as exc:  # record it, still close: end() must not raise
                self.safe_state = {"reached": False, "reason": f"{type(exc).__name__}: {exc}"}
            try:
                self.driver.close()
            except Exception as exc:
                self.safe_state = {**(self.safe_state or {}), "close_error": str(exc)}

    # -- helpers -------------------------------------------------------------------------------
    def _call(self, what: Any) -> None:
        try:
            what()
        except DaqError as exc:
            raise ComponentError(self.name, str(exc)) from None
        except (OSError, ValueError) as exc:
            raise ComponentError(self.name, f"{type(exc).__name__}: {exc}") from exc


class _sigint_held:
    """Ignore Ctrl-C while the safe state is commanded (a second Ctrl-C must not cut it off)."""

    def __enter__(self) -> None:
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, lambda signum, frame: None)

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
