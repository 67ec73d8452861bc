"""What a run samples for the live view with each block: the clock, in HIL the counters.

This module's one job is to find, once before the loop, what a run can tell about its
timing, and to hand the observer a function that copies those few numbers into the ring
(a handful of attribute reads per block, no call into a DAQ). A run whose execution has a
pacer and a :class:`~cosim_master.hil.daq_component.DaqComponent` is a real-time run: its
steps paced, late steps, skipped periods, deadline misses and misses in a row are sampled,
and its static description (target rate, deadline, policy, DAQ backend) and final state
(safe state) go with the start and end messages.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Probe", "make_probe"]

_HIL_PROBES = ("wall", "paced_steps", "late_steps", "skipped_periods", "deadline_misses",
               "consecutive_misses")


@dataclass
class Probe:
    """The values sampled with each block, and the run's static and final descriptions.

    Attributes
    ----------
    names : tuple of str
        What :attr:`fill` writes, in order.
    fill : callable
        ``fill(out)`` writes the current values into ``out[:len(names)]``.
    describe : callable
        The static description sent at the start (None: not a real-time run).
    final : callable
        What is known once the run has ended (the DAQ's safe state).
    """

    names: tuple[str, ...]
    fill: Callable[[np.ndarray], None]
    describe: Callable[[], dict[str, Any] | None] = lambda: None
    final: Callable[[], dict[str, Any] | None] = lambda: None


def make_probe(execution: Any) -> Probe:
    """The :class:`Probe` of ``execution`` (an :class:`~cosim_master.execution.Execution`)."""
    monotonic = time.monotonic
    pacer = execution.options.pacer
    daq = _daq_component(execution) if pacer is not None else None
    if daq is None:
        def fill_wall(out: np.ndarray) -> None:
            out[0] = monotonic()

        return Probe(("wall",), fill_wall)
    driver = daq.driver
    late = "late_steps" if hasattr(pacer, "late_steps") else "misses"
    has_skips = hasattr(pacer, "skipped_periods")

    def fill(out: np.ndarray) -> None:
        out[0] = monotonic()
        out[1] = pacer.steps
        out[2] = getattr(pacer, late)
        out[3] = pacer.skipped_periods if has_skips else 0
        out[4] = driver.deadline_misses
        out[5] = driver.consecutive_misses

    def describe() -> dict[str, Any]:
        deadline = getattr(driver, "deadline", getattr(pacer, "deadline", None))
        return {"target_rate_hz": 1.0 / pacer.period, "period_s": pacer.period,
                "deadline_s": deadline if deadline is not None and math.isfinite(deadline)
                else None,
                "policy": daq.policy.describe(),
                "lateness_column": f"{daq.name}.lateness",
                "daq": _daq_description(driver)}

    def final() -> dict[str, Any]:
        return {"safe_state": daq.safe_state, "deadline_misses": driver.deadline_misses}

    return Probe(_HIL_PROBES, fill, describe, final)


def _daq_component(execution: Any) -> Any:
    from cosim_master.hil.daq_component import DaqComponent

    return next((c for c in execution.components.values() if isinstance(c, DaqComponent)),
                None)


def _daq_description(driver: Any) -> dict[str, Any]:
    """The static part of the driver's report (settings, not counters)."""
    try:
        report = driver.report()
    except Exception as exc:  # a description is not worth failing a run for
        return {"backend": getattr(driver, "backend", "?"), "report_error": str(exc)}
    return {k: v for k, v in report.items()
            if k not in ("deadline_misses", "safe_state", "process")
            and isinstance(v, str | int | float | bool | type(None))}
