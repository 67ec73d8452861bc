"""The stepping loop in Python: the fallback without a compiler, and the compiled loop's truth.

This module's one job is :func:`run_python`, the loop the master had before the compiled
kernel, unchanged in what it computes: per step, (pace), read the state-only outputs, write
then read each feedthrough component in order, write the remaining inputs, check the bus,
the stop conditions and the stop time, record, then size the step and step every
component. The compiled kernel (``c/ck_run.c``) does exactly this; the tests hold the two
to equal arrays on every scenario we ship.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .spec import LoopSpec, LoopState, Outcome

__all__ = ["run_python"]


def run_python(spec: LoopSpec, state: LoopState, on_block: Callable[[np.ndarray], None],
               stop_requested: Callable[[], bool], k_until: int | None = None) -> Outcome:
    """Step from ``state`` until a stop condition, the stop time, a stop request or ``k_until``.

    ``on_block`` receives each full block; the partial last block stays in ``spec.block``
    (``state.row`` rows) for the caller. Component failures propagate as raised.
    """
    comps = spec.components
    reads = tuple(comps[i].read_outputs for i in spec.read)
    through = tuple((comps[i].write_inputs, comps[i].read_outputs) for i in spec.through)
    writes = tuple(comps[i].write_inputs for i in spec.write)
    steps = tuple(comps[i].do_step for i in spec.step)
    bus = spec.bus
    bus_sum = bus.sum
    isfinite = math.isfinite
    conditions = spec.conditions
    progress_slot = spec.progress_slot
    h_fixed = spec.h_fixed
    n_stop = spec.n_stop if spec.n_stop is not None else math.inf
    t_stop = spec.t_stop
    variable = h_fixed is None
    size_slot, numerator = spec.size_slot, spec.size_numerator
    t0 = spec.t0
    rec_every = spec.record_every
    rec_slots = spec.rec_slots
    block = spec.block
    rows = len(block)
    pace = spec.pacer
    k, t, progress, row = state.k, state.t, state.progress, state.row
    resume = state.resume
    until = k_until if k_until is not None else math.inf
    last = False
    try:
        while True:
            if not resume:
                if k >= until:
                    return Outcome("until")
                if pace is not None:
                    pace(k)
                if stop_requested():
                    return Outcome("stop")
                for read in reads:
                    read()
                for write, read in through:
                    write()
                    read()
                for write in writes:
                    write()
                if progress_slot is not None:
                    progress = bus[progress_slot]  # first: a failure below reports it
                # A sum is cheap; only when it is not finite is the bus searched.
                if not isfinite(bus_sum()):
                    bad = np.flatnonzero(~np.isfinite(bus))
                    if len(bad):
                        return Outcome("non-finite", slot=int(bad[0]),
                                       value=float(bus[bad[0]]))
                reason = 0
                for index, (slot, threshold, strict) in enumerate(conditions):
                    value = bus[slot]
                    if value > threshold if strict else value >= threshold:
                        reason = index + 1
                        break
                if not reason and (t >= t_stop if variable else k >= n_stop):
                    reason = -1
                # The last row is always recorded, whatever record_every says.
                if k % rec_every == 0 or reason:
                    block[row, 0] = t
                    np.take(bus, rec_slots, out=block[row, 1:])
                    row += 1
                if reason:
                    return Outcome("done", reason=reason - 1 if reason > 0 else -1)
                if row == rows:
                    state.row = row = 0
                    on_block(block)
            resume = False
            if not variable:
                h = h_fixed
            else:
                v = bus[size_slot]
                if not v > 0:
                    return Outcome("bad-step", slot=size_slot, value=float(v))
                h = numerator / v
                last = t + h >= t_stop
                if last:
                    h = t_stop - t  # the last step ends on the stop time
            # Kept current for a watchdog thread (--step-timeout) that may have to finish
            # the run while this thread hangs in a component.
            state.k, state.t, state.progress, state.row = k, t, progress, row
            for do_step in steps:
                do_step(t, h)
            k += 1
            # Integer step count: t = t0 + k h, no accumulated rounding.
            if not variable:
                t = t0 + k * h_fixed
            else:
                t = t_stop if last else t + h
    finally:
        state.k, state.t, state.progress, state.row, state.resume = k, t, progress, row, False
