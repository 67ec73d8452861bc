"""Hardware in the loop: the plant replaced by a DAQ, the master paced to the wall clock.

This package's one job is the HIL master, which is the ordinary master (one
``Execution``) with a :class:`DaqComponent` where the plant FMU was and a pacer in
``RunOptions``. Its modules, one concept each:

- :mod:`.channels`: the channel map file (TOML) and its checked form;
- :mod:`.driver`: the DAQ driver interface every backend implements;
- :mod:`.daq_component`: a driver as a master :class:`~cosim_master.component.Component`;
- :mod:`.pacing`: wall-clock and hardware-clock pacers, timing statistics;
- :mod:`.deadlines`: the rate check before the first step and the verdict after the last;
- :mod:`.backends`: the names ``--daq`` takes and the driver each makes;
- :mod:`.virtual`: the virtual DAQ (``sim``: the plant in its own process;
  ``sim-inprocess``: the same signal path in the master's process);
- :mod:`.nidaq`: the ``nidaqmx`` backend (NI devices; ``nidaqmx`` imported on use);
- :mod:`.loops`: fitting a scenario to the hardware (which loops it closes);
- :mod:`.recorder`: the HIL recorder: result writing deferred until after the paced
  loop, and the timing report;
- :mod:`.session`: one ``cosim hil`` run, composed (:func:`run_hil`);
- :mod:`.command`: the ``cosim hil`` command line;
- :mod:`.bench`: the round trips and rates this machine holds (``python -m
  cosim_master.hil.bench``).

Nothing here imports ``nidaqmx`` until that backend opens.
"""

from importlib import import_module
from typing import Any

# Public names and the module each lives in. Imported on first use (PEP 562): the
# virtual-DAQ process imports this package and must not pull in the whole master.
_WHERE = {
    "ChannelMap": "channels", "ChannelMapError": "channels", "ChannelSpec": "channels",
    "default_channel_map": "channels", "load_channel_map": "channels",
    "DaqComponent": "daq_component", "DeadlinePolicy": "daq_component",
    "DaqDriver": "driver", "DaqError": "driver",
    "HilLoops": "loops", "HilPlan": "loops", "plan_hil": "loops",
    "ExternalClockPacer": "pacing", "TimingStats": "pacing", "WallClockPacer": "pacing",
    "HilOptions": "session", "HilResult": "session", "run_hil": "session",
    "SimOptions": "virtual.options", "SimDaq": "virtual.process_driver",
    "InProcessDaq": "virtual.inprocess_driver",
    "FmuPlantSource": "virtual.plants", "ModelPlantSource": "virtual.plants",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
