"""The virtual DAQ: a simulated plant behind what real I/O does to the signals.

This package's one job is the virtual DAQ backends of ``cosim hil``, one concept a module:

- :mod:`.options`: :class:`SimOptions`, what the virtual DAQ emulates (both backends);
- :mod:`.plants`: the plant behind it, the scenario's FMU or ``plant_models`` directly;
- :mod:`.signal_path`: DAC, deadline, latency, plant, noise and ADC, one step at a time;
- :mod:`.base_driver`: what the two drivers share (settings, plant, clock, report);
- :mod:`.process_driver`: ``--daq sim``, the master's side of the plant's own process;
- :mod:`.process`: that process's loop (``python -m cosim_master.hil.virtual.process``);
- :mod:`.shared_memory`: the block and futex the two processes exchange through;
- :mod:`.compiled_serve`: the process's loop in the compiled kernel;
- :mod:`.inprocess_driver`: ``--daq sim-inprocess``, the same signal path stepped in the
  master's process.

The C of the kernel's side stays with the kernel (``cosim_master/kernel/c/ck_vdaq.c``).
The public names are exported by :mod:`cosim_master.hil` (imported on first use); this
package imports nothing itself, since the process imports it and must stay light.
"""

__all__: list[str] = []
