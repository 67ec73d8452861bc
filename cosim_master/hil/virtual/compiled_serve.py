"""The virtual-DAQ process's loop in compiled code: :class:`NativeServe` over ``ck_vdaq_serve``.

This module's one job is to hand the process's
:class:`~cosim_master.hil.virtual.signal_path.VirtualDaq` (its DAC and ADC converters,
latency pipeline, noise and plant FMUs) to the kernel, which
then waits for each command, steps and publishes the sample with no Python per step, and
to take its state back whenever the kernel returns: for a control message (safe state,
close), when the noise block is used up (the next block comes from the same NumPy
generator, so the noise is the Python loop's), when the master is gone, or when the plant
failed. The arithmetic is the Python loop's, operation for operation (round half to even,
the same noise rows in the same order), so the two are bit-identical.
"""

from __future__ import annotations

import ctypes
import math
from collections import deque
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from cosim_master.kernel import binding as b
from cosim_master.kernel.compiled_loop import fmu_entry

from .shared_memory import PONG, REQUEST, Exchange

__all__ = ["NativeServe"]

_SERVE_REQUEST, _SERVE_PARENT_GONE, _SERVE_NOISE, _SERVE_PLANT = 1, 2, 3, 4
_NOISE_BLOCK = 4096


class NativeServe:
    """The kernel's ``ck_serve`` for one virtual DAQ (see the module docstring)."""

    @staticmethod
    def supports(daq: Any) -> bool:
        """Whether the kernel can run this DAQ's plant (FMUs on a bus, not plant_models)."""
        plant = getattr(daq, "plant", None)
        comps = [getattr(plant, "_plant", None), getattr(plant, "_z", None)]
        return comps[0] is not None and hasattr(plant, "in_slots") and all(
            c is None or (hasattr(c, "fmi_functions") and c.ports is not None) for c in comps)

    def __init__(self, lib: ctypes.CDLL, ex: Exchange, daq: Any, *, parent: int, spin: float,
                 watchdog: float, futex_timeout: float, parent_check: float,
                 preempted: float, backoff_steps: int) -> None:
        self.lib = b.declare(lib)
        self.ex, self.daq = ex, daq
        keep = self.keep = b.Keep()
        i32, i64, f64 = ctypes.c_int32, ctypes.c_int64, ctypes.c_double
        plant = daq.plant
        comps = [plant._plant] + ([plant._z] if plant._z is not None else [])
        entries = keep.hold((b.CkComponent * len(comps))())
        for i, comp in enumerate(comps):
            entries[i].index = i
            fmu_entry(entries[i], comp, keep)
        self._plant_components = comps
        pr = self.plant_run = b.CkRun()
        pr.n_components, pr.components = len(comps), entries
        pr.bus, pr.n_bus = keep.pointer(plant._bus, f64), len(plant._bus)
        pr.progress_slot = pr.size_slot = pr.k_until = -1
        s = self.serve = b.CkServe()
        s.header, s.word = keep.pointer(ex.header, i64), keep.pointer(ex.word, i32)
        s.values, s.command = keep.pointer(ex.values, f64), keep.pointer(ex.command, f64)
        s.sample = keep.pointer(ex.sample, f64)
        s.n_in, s.n_out = len(ex.sample), len(ex.command)
        self._dac_conv = keep.hold((b.CkConverter * max(len(daq._dac), 1))())
        self._adc_conv = keep.hold((b.CkConverter * max(len(daq._adc), 1))())
        for arr, convs in ((self._dac_conv, daq._dac), (self._adc_conv, daq._adc)):
            for c_conv, conv in zip(arr, convs, strict=False):
                c_conv.low, c_conv.high, c_conv.scale = conv.low, conv.high, conv.scale
                c_conv.offset, c_conv.lsb, c_conv.top = conv.offset, conv.lsb, conv.top
                c_conv.saturated = conv.saturated
        s.n_dac, s.dac_conv, s.adc_conv = len(daq._dac), self._dac_conv, self._adc_conv
        self._dac = keep.array(daq.dac, np.float64)
        s.dac = keep.pointer(self._dac, f64)
        s.written_index = keep.ptr(daq._written_index, np.int32, i32)
        s.applied = keep.ptr(np.zeros(len(daq._dac)), np.float64, f64)
        s.latency = daq.latency
        self._pipeline = keep.array(np.zeros((max(daq.latency, 1), len(daq._dac))), np.float64)
        s.pipeline = keep.pointer(self._pipeline, f64)
        s.plant = ctypes.pointer(pr)
        s.n_plant_in = len(daq._plant_from_dac)
        s.plant_from_dac = keep.ptr(daq._plant_from_dac, np.int32, i32)
        s.plant_in_slot = keep.ptr(plant.in_slots, np.int64, i64)
        s.has_z = 1 if len(comps) > 1 else 0
        s.t0, s.h, s.plant_k = plant._t0, plant._h, plant._k
        s.adc_slot = keep.ptr(plant.out_slots[daq._plant_index], np.int64, i64)
        if daq._sigma is not None:
            s.sigma = keep.ptr(daq._sigma, np.float64, f64)
        s.spin, s.futex_timeout, s.parent_check = spin, futex_timeout, parent_check
        s.preempted, s.watchdog, s.backoff_steps = preempted, watchdog, backoff_steps
        s.parent = parent
        s.spin_now = spin
        s.pong = int(ex.header[PONG])
        safe = [c.safe if c.safe is not None else math.nan for c in daq.map.outputs]
        s.safe_value = keep.ptr(safe, np.float64, f64)
        self._normals = np.zeros((0, len(daq._adc)))
        self._from_python()

    # -- state, both ways ------------------------------------------------------------------
    def _from_python(self) -> None:
        """The VirtualDaq's registers, counts, pipeline and noise into the kernel's struct."""
        daq, s = self.daq, self.serve
        self._dac[:] = daq.dac
        for c_conv, conv in zip(self._dac_conv, daq._dac, strict=False):
            c_conv.saturated = conv.saturated
        for c_conv, conv in zip(self._adc_conv, daq._adc, strict=False):
            c_conv.saturated = conv.saturated
        if daq.latency:
            self._pipeline[:] = np.array(list(daq._pipeline), dtype=np.float64)
            s.pipe_head = 0
        s.late_steps, s.steps = daq.late_steps, daq.steps
        if daq._sigma is not None:
            # The rows still to come, in the order the Python loop pops them (last first).
            # Held here only (not in keep): one block at a time, however long the run.
            self._normals = np.ascontiguousarray(
                np.array(daq._normals, dtype=np.float64).reshape(-1, len(daq._adc)))
            s.normals = self._normals.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
            s.normal_rows = len(daq._normals)

    def _to_python(self) -> None:
        """The kernel's registers, counts, pipeline and noise back into the VirtualDaq."""
        daq, s = self.daq, self.serve
        daq.dac[:] = self._dac.tolist()
        for c_conv, conv in zip(self._dac_conv, daq._dac, strict=False):
            conv.saturated = int(c_conv.saturated)
        for c_conv, conv in zip(self._adc_conv, daq._adc, strict=False):
            conv.saturated = int(c_conv.saturated)
        if daq.latency:
            rows = np.roll(self._pipeline, -s.pipe_head, axis=0).tolist()
            daq._pipeline = deque(rows, maxlen=daq.latency + 1)
        daq.late_steps, daq.steps = int(s.late_steps), int(s.steps)
        if daq._sigma is not None:
            daq._normals = self._normals[:s.normal_rows].tolist()
        daq.plant._k = int(s.plant_k)

    # -- the loop ---------------------------------------------------------------------------
    def run(self, conn: Connection, control: Callable[[Connection, Any], str]) -> None:
        """Serve until the master closes (or is gone, or the plant fails)."""
        serve = self.lib.ck_vdaq_serve
        pointer = ctypes.byref(self.serve)
        s, daq = self.serve, self.daq
        while True:
            event = serve(pointer)
            self._to_python()
            if event == _SERVE_REQUEST:
                self.ex.header[REQUEST] = 0
                kind = control(conn, daq)
                if kind in ("closed", "gone"):
                    return
                if kind == "safe":
                    s.safe = 1
            elif event == _SERVE_NOISE:
                daq._normals = daq._rng.standard_normal((_NOISE_BLOCK, len(daq._adc))).tolist()
            elif event == _SERVE_PARENT_GONE:
                daq.safe_state()  # the master died: make safe, leave
                return
            elif event == _SERVE_PLANT:
                conn.send(("error", f"the plant failed at step {s.k}: {self._plant_error()}"))
                return
            else:
                conn.send(("error", f"the virtual DAQ's compiled loop returned {event}"))
                return
            self._from_python()

    def _plant_error(self) -> str:
        pr = self.plant_run
        comp = self._plant_components[pr.where_component]
        err = comp.failed(b.CALLS[pr.where_call], pr.status)
        return f"{type(err).__name__}: {err}"
