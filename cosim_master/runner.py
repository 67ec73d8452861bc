"""``simulate``-style convenience over the step API: load, override, build, observe, run.

One function, configuration in, status out; the pieces it composes stay usable on
their own (``ssp_loader.load``, ``overrides.apply_overrides``, ``build_execution``,
the observers).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .execution import Execution, RunOptions, build_execution
from .observers import default_observers
from .observers.base import Observer, RunStatus
from .overrides import apply_overrides
from .ssp_loader import load

__all__ = ["run_scenario"]


def run_scenario(ssp: Path, *, overrides: Sequence[str] = (), output_dir: Path | None = None,
                 step_size: float | None = None, stop_time: float | None = None,
                 scans: int = 1, tau_step: float | None = None, record_every: int = 1,
                 record: Sequence[str] = (), mode: str = "gauss-seidel", images: bool = True,
                 quiet: bool = False, observers: Sequence[Observer] | None = None,
                 extra: Mapping[str, Any] | None = None,
                 factories: Mapping[str, Any] | None = None,
                 attach: Callable[[Execution], Sequence[Observer]] | None = None
                 ) -> tuple[RunStatus, Path]:
    """Run one scenario and write its results; returns the status and the results folder.

    ``observers`` replaces the standard set (CSV, images, plot, summary, progress).
    ``attach(execution)``, called once the execution is built, returns more observers,
    notified first (the live view: it may also ``execution.request_stop(reason)``).
    """
    scenario = apply_overrides(load(ssp), overrides)
    out = Path(output_dir) if output_dir is not None else Path("results") / scenario.name
    meta = {"ssp": str(ssp), "overrides": list(overrides), "algorithm": mode,
            **(extra or {})}
    options = RunOptions(step_size=step_size, stop_time=stop_time, scans=scans,
                         record_every=record_every, record=tuple(record), tau_step=tau_step,
                         mode=mode, extra=meta)
    execution = build_execution(scenario, options, out, factories=factories)
    if observers is None:
        observers = default_observers(out, images=images, plot=images, quiet=quiet)
    if attach is not None:
        observers = [*attach(execution), *observers]
    # The folder is made once the run is accepted (also by the checks after initialisation),
    # so a refused run leaves none; failing to make it refuses the run.
    status = execution.run(observers, on_start=lambda info: info.output_dir.mkdir(
        parents=True, exist_ok=True))
    return status, out
