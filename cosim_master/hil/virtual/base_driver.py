"""What the two virtual-DAQ drivers share: their settings, plant, clock and report.

This module's one job is :class:`VirtualDriverBase`, the part of
:class:`~cosim_master.hil.virtual.process_driver.SimDaq` (``--daq sim``) and
:class:`~cosim_master.hil.virtual.inprocess_driver.InProcessDaq` (``--daq sim-inprocess``)
that does not depend on where the signal path runs: the channel map with the noise
applied, the step, period and deadline, the sample clock's pacer, the plant source with
the scenario's parameters, and the head of the report.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from ..channels import ChannelMap
from ..pacing import WallClockPacer
from .options import SimOptions, noisy_channel_map
from .plants import FmuPlantSource, ModelPlantSource

__all__ = ["VirtualDriverBase"]


class VirtualDriverBase:
    """The settings both virtual-DAQ drivers derive from :class:`SimOptions`.

    Parameters
    ----------
    channel_map : ChannelMap
        Active channels; ``truth`` inputs are allowed (the plant is simulated).
    h : float
        Communication step in s (the plant's step).
    options : SimOptions, optional
    t0 : float
        Start time of the plant.

    Attributes
    ----------
    period : float
        Wall-clock seconds per step (``h`` over the real-time factor).
    deadline : float
        How long after its sample instant a command may arrive, s.
    pacer : WallClockPacer
        The sample clock; its origin goes to :meth:`_on_origin`.
    """

    backend = "sim"

    def __init__(self, channel_map: ChannelMap, h: float, options: SimOptions | None = None,
                 *, t0: float = 0.0) -> None:
        options = options or SimOptions()
        self.channel_map = noisy_channel_map(channel_map, options)
        self.options = options
        self.h = float(h)
        self.t0 = t0
        self.period = self.h / options.real_time_factor
        self.deadline = options.deadline_after(self.period)
        self.written = tuple(c.signal for c in self.channel_map.outputs if c.constant is None)
        self.pacer = WallClockPacer(self.period, on_start=self._on_origin,
                                    catch_up=options.catch_up)
        self._plant = options.plant

    def _on_origin(self, origin: float) -> None:
        """The sample clock's origin (perf_counter s), at step 0 and after a skip."""
        raise NotImplementedError

    def set_plant_parameters(self, values: Mapping[str, Any]) -> None:
        """Give the plant FMU the scenario's parameter values (before ``start``)."""
        if isinstance(self._plant, FmuPlantSource):
            self._plant = replace(self._plant, parameters=dict(values))

    @property
    def plant(self) -> FmuPlantSource | ModelPlantSource | None:
        """The plant source the signal path runs."""
        return self._plant

    def _report_head(self) -> dict[str, Any]:
        """The report's backend, plant and emulated settings (``summary.json``'s ``daq``)."""
        o = self.options
        return {
            "backend": self.backend,
            "plant": self._plant.describe() if self._plant is not None else None,
            "channels": self.channel_map.source,
            "quantisation_bits": o.bits,
            "noise_volts": o.noise_volts,
            "noise": {c.signal: c.noise for c in self.channel_map.inputs if c.noise},
            "latency_samples": o.latency,
            "deadline_s": self.deadline if math.isfinite(self.deadline) else None,
            "real_time_factor": o.real_time_factor,
        }
