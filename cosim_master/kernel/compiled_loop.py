"""The stepping loop in compiled code: :class:`CompiledLoop` over ``ck_run_steps``.

This module's one job is to hand a :class:`~cosim_master.kernel.spec.LoopSpec` to the
kernel and turn what it reports back into what the Python loop does: full blocks to
``on_block``, the same :class:`~cosim_master.kernel.spec.Outcome`, and the same exceptions
for failing components. Components enter the table in one of three ways:

- an FMU (anything with ``fmi_functions()`` and ``ports``): the kernel calls its FMI
  functions itself, no Python per step;
- anything with ``kernel_entry(entry, keep)``: fills its own table entry (the virtual DAQ);
- any other component: called back into Python per step (correct, not fast).

A Python pacer is called back per step as well, before any output is read; a pacer with
``native_pacer(keep)`` (the wall-clock pacer) is run by the kernel itself.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import Any

import numpy as np

from cosim_master.errors import ComponentError

from . import binding as b
from .spec import LoopSpec, LoopState, Outcome

__all__ = ["CompiledLoop", "fmu_entry"]

_CALL_NAMES = {"fmi2GetReal": "get_real", "fmi2SetReal": "set_real",
               "fmi2GetInteger": "get_integer", "fmi2SetInteger": "set_integer",
               "fmi2GetBoolean": "get_boolean", "fmi2SetBoolean": "set_boolean",
               "fmi2DoStep": "do_step"}


class CompiledLoop:
    """The kernel's run struct for one :class:`LoopSpec` (built once, called many times)."""

    def __init__(self, lib: ctypes.CDLL, spec: LoopSpec) -> None:
        self.lib = b.declare(lib)
        self.spec = spec
        keep = self.keep = b.Keep()
        table = list(spec.components)
        self._python: list[Any] = list(table)  # what a callback index calls
        self._pending: BaseException | None = None
        native = spec.pacer is not None and hasattr(spec.pacer, "native_pacer") and \
            getattr(spec.pacer, "native_ready", True)
        n = len(table) + (1 if spec.pacer is not None and not native else 0)
        entries = (b.CkComponent * max(n, 1))()
        keep.hold(entries)
        self.entries = entries
        for i, comp in enumerate(table):
            self._fill(entries[i], i, comp)
        read = list(spec.read)
        run = self.run = b.CkRun()
        self.native_pacer: Any = None
        if spec.pacer is not None:
            if native:
                self.native_pacer = spec.pacer.native_pacer(keep)
                run.pacer = ctypes.pointer(self.native_pacer)
            else:
                # A Python pacer: a callback entry read before every other output.
                index = len(table)
                self._python.append(_PacerCall(spec.pacer, run))
                entries[index].kind = b.CK_CALLBACK
                entries[index].index = index
                read.insert(0, index)
        run.n_components = n
        run.components = entries
        i32, i64, f64 = ctypes.c_int32, ctypes.c_int64, ctypes.c_double
        run.n_read, run.read = len(read), keep.ptr(read, np.int32, i32)
        run.n_through, run.through = len(spec.through), keep.ptr(spec.through, np.int32, i32)
        run.n_write, run.write = len(spec.write), keep.ptr(spec.write, np.int32, i32)
        run.n_step, run.step = len(spec.step), keep.ptr(spec.step, np.int32, i32)
        run.bus, run.n_bus = keep.pointer(spec.bus, f64), len(spec.bus)
        run.n_cond = len(spec.conditions)
        run.cond_slot = keep.ptr([c[0] for c in spec.conditions], np.int64, i64)
        run.cond_threshold = keep.ptr([c[1] for c in spec.conditions], np.float64, f64)
        run.cond_kind = keep.ptr([1 if c[2] else 0 for c in spec.conditions], np.int32, i32)
        run.progress_slot = -1 if spec.progress_slot is None else spec.progress_slot
        run.t0 = spec.t0
        run.variable_step = 1 if spec.h_fixed is None else 0
        run.h_fixed = spec.h_fixed if spec.h_fixed is not None else 0.0
        run.n_stop = -1 if spec.n_stop is None else spec.n_stop
        run.t_stop = spec.t_stop
        run.size_slot = -1 if spec.size_slot is None else spec.size_slot
        run.size_numerator = spec.size_numerator
        run.record_every = spec.record_every
        run.n_rec = len(spec.rec_slots)
        run.rec_slot = keep.ptr(spec.rec_slots, np.int64, i64)
        if not (spec.block.flags.c_contiguous and spec.block.dtype == np.float64):
            raise ValueError("the record block must be a C-contiguous float64 array")
        run.block, run.block_rows = keep.pointer(spec.block, f64), len(spec.block)
        self._callback = b.CallbackType(self._call)
        run.callback = self._callback
        run.k_until = -1

    # -- the table ---------------------------------------------------------------------------
    def _fill(self, entry: b.CkComponent, index: int, comp: Any) -> None:
        entry.index = index
        own = getattr(comp, "kernel_entry", None)
        if own is not None:
            own(entry, self.keep)
            return
        functions = getattr(comp, "fmi_functions", None)
        ports = getattr(comp, "ports", None)
        if functions is None or ports is None:
            entry.kind = b.CK_CALLBACK
            return
        fmu_entry(entry, comp, self.keep)

    def _call(self, index: int, what: int, t: float, h: float) -> int:
        # Called by the kernel with the GIL taken; an exception must not cross into C.
        try:
            comp = self._python[index]
            if what == 0:
                comp.read_outputs()
            elif what == 1:
                comp.write_inputs()
            else:
                comp.do_step(t, h)
            return 0
        except BaseException as exc:
            self._pending = exc
            return 1

    # -- running ---------------------------------------------------------------------------
    def run_until(self, state: LoopState, on_block: Callable[[np.ndarray], None],
                  stop_requested: Callable[[], bool], k_until: int | None = None) -> Outcome:
        """As :func:`~cosim_master.kernel.python_loop.run_python`, in the kernel."""
        run = self.run
        run.k, run.t, run.progress, run.row = state.k, state.t, state.progress, state.row
        run.resume = 1 if state.resume else 0
        run.k_until = -1 if k_until is None else k_until
        step = self.lib.ck_run_steps
        pointer = ctypes.byref(run)
        self._pending = None
        try:
            while True:
                if stop_requested():
                    run.stop_request = 1
                event = step(pointer)
                if event == b.EV_BLOCK:
                    run.row = 0
                    self._sync(state)
                    self.collect()  # counts, the DAQ's step, the pacer: current per block
                    on_block(self.spec.block)
                    continue
                if event == b.EV_STATS:
                    self.spec.pacer.drain_native()  # type: ignore[union-attr]
                    continue
                break
        finally:
            self._sync(state)
            self.collect()
        if event == b.EV_DONE:
            return Outcome("done", reason=run.reason)
        if event == b.EV_UNTIL:
            return Outcome("until")
        if event == b.EV_STOP:
            signum, run.stop_request = run.stop_request, 0
            return Outcome("stop", extra=signum)
        if event == b.EV_NON_FINITE:
            return Outcome("non-finite", slot=run.bad_slot, value=run.bad_value)
        if event == b.EV_BAD_STEP:
            return Outcome("bad-step", slot=run.bad_slot, value=run.bad_value)
        if event == b.EV_STATUS:
            raise self._failure()
        raise RuntimeError(f"the kernel returned an unknown event {event}")

    def sync(self, state: LoopState) -> None:
        """Where the kernel stands now (also while it runs: the hang watchdog)."""
        self._sync(state)

    def _sync(self, state: LoopState) -> None:
        run = self.run
        state.k, state.t, state.progress, state.row = run.k, run.t, run.progress, run.row
        state.resume = bool(run.resume)

    def collect(self) -> None:
        """Give back what the kernel counted: warnings, the pacer's clock and statistics."""
        for i, comp in enumerate(self.spec.components):
            entry = self.entries[i]
            if entry.kind == b.CK_FMU and entry.warnings and hasattr(comp, "note_warnings"):
                comp.note_warnings(int(entry.warnings), b.CALLS[entry.first_warning_call],
                                   entry.first_warning_t)
            elif self.entries[i].kind == b.CK_VDAQ:
                comp.kernel_collect()
        if self.native_pacer is not None:
            self.spec.pacer.absorb_native(self.native_pacer)  # type: ignore[union-attr]

    def _failure(self) -> BaseException:
        run = self.run
        index, call, status = run.where_component, run.where_call, run.status
        if b.CALLS[call] == "callback":
            pending, self._pending = self._pending, None
            if pending is not None:
                return pending
            comp = self._python[index]
            if self.entries[index].kind == b.CK_VDAQ:
                return comp.kernel_failure()
            explain = getattr(comp, "kernel_failure", None)
            if explain is not None:
                return explain()
            return ComponentError(getattr(comp, "name", str(index)),
                                  f"the compiled loop's call failed with status {status}")
        comp = self.spec.components[index]
        failed = getattr(comp, "failed", None)
        if failed is not None:
            return failed(b.CALLS[call], status)
        return ComponentError(comp.name, f"{b.CALLS[call]} returned status {status}")

    def request_stop(self) -> None:
        """Stop at the next step boundary (safe from any thread: one aligned store)."""
        self.run.stop_request = 1

    def catch_signals(self) -> Callable[[], None]:
        """SIGINT, SIGTERM and SIGHUP stop the kernel at the next step; returns the undo.

        The kernel's handler sets the stop request and chains to the handlers already
        installed (Python's), so Python's own handlers still run once the kernel returns.
        """
        flag = ctypes.cast(ctypes.addressof(self.run) + b.CkRun.stop_request.offset,
                           ctypes.POINTER(ctypes.c_int32))
        if self.lib.ck_signals_install(flag) != 0:
            return lambda: None
        return self.lib.ck_signals_restore


def fmu_entry(entry: b.CkComponent, comp: Any, keep: b.Keep) -> None:
    """Fill ``entry`` for an FMU: its instance, FMI functions and bound ports."""
    entry.kind = b.CK_FMU
    addresses = comp.fmi_functions()
    entry.instance = addresses["instance"]
    for fmi_name, field in _CALL_NAMES.items():
        setattr(entry, field, addresses[fmi_name])
    u32, i64 = ctypes.c_uint32, ctypes.c_int64
    longest_real = longest_int = 1
    ports = comp.ports
    for name in ("real_out", "int_out", "bool_out", "real_in", "int_in", "bool_in"):
        vrs, slots = getattr(ports, name)
        setattr(entry, f"n_{name}", len(vrs))
        setattr(entry, f"{name}_vr", keep.ptr(vrs, np.uint32, u32))
        setattr(entry, f"{name}_slot", keep.ptr(slots, np.int64, i64))
        if name.startswith("real"):
            longest_real = max(longest_real, len(vrs))
        else:
            longest_int = max(longest_int, len(vrs))
    entry.real_buf = keep.ptr(np.zeros(longest_real), np.float64, ctypes.c_double)
    entry.int_buf = keep.ptr(np.zeros(longest_int, dtype=np.int32), np.int32, ctypes.c_int32)


class _PacerCall:
    """A Python pacer called from the kernel as the first read of every step."""

    def __init__(self, pacer: Callable[[int], None], run: b.CkRun) -> None:
        self.pacer = pacer
        self.run = run

    def read_outputs(self) -> None:
        self.pacer(self.run.k)
