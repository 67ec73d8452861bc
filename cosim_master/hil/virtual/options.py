"""What the virtual DAQ emulates, shared by its two drivers (own process and in-process).

This module's one job is :class:`SimOptions` (the settings and their checks) and what the
two drivers derive from them alike: the channel map with the per-signal noise applied, the
deadline, the watchdog and the configuration the signal path is built from
(:func:`cosim_master.hil.virtual.signal_path.build_virtual_daq`), so that ``--daq sim``
and ``--daq sim-inprocess`` run the very same DAC, latency, plant, noise and ADC.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from ..channels import ChannelMap
from .plants import FmuPlantSource, ModelPlantSource

__all__ = ["SimOptions", "noisy_channel_map", "signal_path_config"]


@dataclass(frozen=True)
class SimOptions:
    """What the virtual DAQ emulates.

    Parameters
    ----------
    plant : FmuPlantSource or ModelPlantSource, optional
        The plant; ``None`` until the HIL runner fills in the scenario's plant FMU.
    bits : int, optional
        ADC and DAC resolution of every channel; 0: ideal; None: each channel's ``bits``
        from the map (ideal where it has none).
    noise_volts : float
        RMS noise at every ADC terminal, V.
    noise : Mapping
        RMS noise per signal in its unit, replacing the map's ``noise``.
    latency : int
        Whole samples by which the plant sees the commands late.
    deadline : float, optional
        How long after its sample instant a command may arrive, s; None: one period;
        ``math.inf``: never late (misses are then impossible: for exact comparisons).
    seed : int, optional
        Noise seed (None: fresh entropy).
    real_time_factor : float
        Simulated seconds per wall-clock second (1: real time; 0.5: half speed).
    start_timeout : float
        Seconds to wait for the process to start and initialise its plant.
    answer_timeout : float, optional
        Seconds to wait for one sample before declaring the process hung; None: 2 s or
        1000 periods, whichever is longer.
    catch_up : bool
        After a stall, run the missed steps back to back (absolute schedule) instead of
        moving on to the next clock edge as a DAQ's sample clock does (default).
    kernel : {"compiled", "python"}
        The process's loop: compiled (no Python per step; for a plant of FMUs) or Python.
    watchdog : float, optional
        Seconds without a command after which the virtual DAQ drives its outputs to the
        safe state by itself, as a hardware watchdog does (the run then fails, naming it);
        0 turns it off. None: 10 ms (a master that hangs, an FMU stuck in ``doStep``,
        leaves the AFM retracted within that time), off with ``deadline = inf`` (the mode
        for exact comparisons, where a stall of the machine must change nothing).
    spin : float, optional
        Seconds the virtual DAQ spins waiting for a command before it sleeps in a futex;
        None: two periods, so that it spins through a normal step and sleeps only when
        the master stalls or is idle. Waking a futex sleeper costs about 40 us on the
        development VM (an idle vCPU), spinning 2 us; 0 sleeps at once, which frees a
        core for other work on a busy machine at the price of those 40 us per step.
    """

    plant: FmuPlantSource | ModelPlantSource | None = None
    bits: int | None = None
    noise_volts: float = 0.0
    noise: Mapping[str, float] = field(default_factory=dict)
    latency: int = 0
    deadline: float | None = None
    seed: int | None = 0
    real_time_factor: float = 1.0
    start_timeout: float = 60.0
    answer_timeout: float | None = None
    spin: float | None = None
    catch_up: bool = False
    watchdog: float | None = None
    kernel: str = "compiled"

    def __post_init__(self) -> None:
        problems = []
        if self.bits is not None and not 0 <= self.bits <= 32:
            problems.append(f"quantisation bits must be 0 (ideal) to 32, not {self.bits}")
        if not (math.isfinite(self.noise_volts) and self.noise_volts >= 0):
            problems.append(f"noise must be a finite RMS >= 0 V, not {self.noise_volts}")
        for name, value in self.noise.items():
            if not (math.isfinite(value) and value >= 0):
                problems.append(f"noise of {name} must be a finite RMS >= 0, not {value}")
        if self.latency < 0:
            problems.append(f"latency must be >= 0 samples, not {self.latency}")
        if self.deadline is not None and not self.deadline > 0:
            problems.append(f"deadline must be > 0 s, not {self.deadline}")
        if not (math.isfinite(self.real_time_factor) and self.real_time_factor > 0):
            problems.append(f"real-time factor must be > 0, not {self.real_time_factor}")
        if self.spin is not None and not self.spin >= 0:
            problems.append(f"spin must be >= 0 s, not {self.spin}")
        if self.watchdog is not None and not (math.isfinite(self.watchdog) and
                                              self.watchdog >= 0):
            problems.append(f"watchdog must be a time >= 0 s (0: off), not {self.watchdog}")
        if problems:
            raise ValueError("; ".join(problems))

    def deadline_after(self, period: float) -> float:
        """How long after its sample instant a command may arrive, s (None: one period)."""
        return period if self.deadline is None else self.deadline

    def watchdog_for(self, deadline: float) -> float:
        """The watchdog time in s (0: off): default 10 ms, off with ``deadline = inf``."""
        if self.watchdog is not None:
            return self.watchdog
        return 0.0 if math.isinf(deadline) else 0.01


def noisy_channel_map(channel_map: ChannelMap, options: SimOptions) -> ChannelMap:
    """``channel_map`` with ``options.noise`` replacing each named input's ``noise``.

    Raises
    ------
    ValueError
        If noise is given for a signal the map does not read (the message lists those it
        reads).
    """
    unknown = [s for s in options.noise if s not in channel_map.input_signals]
    if unknown:
        raise ValueError(f"noise given for {unknown}, which the channel map "
                         f"({channel_map.source}) does not read; it reads "
                         f"{list(channel_map.input_signals)}")
    if not options.noise:
        return channel_map
    return replace(channel_map, inputs=tuple(
        replace(c, noise=options.noise.get(c.signal, c.noise)) for c in channel_map.inputs))


def signal_path_config(channel_map: ChannelMap, plant: FmuPlantSource | ModelPlantSource,
                       h: float, t0: float, options: SimOptions) -> dict[str, Any]:
    """What :func:`~cosim_master.hil.virtual.signal_path.build_virtual_daq` builds from.

    Picklable: the ``sim`` driver sends it to its process, the in-process driver builds
    from it directly.
    """
    return {"channel_map": channel_map, "plant": plant, "h": h, "t0": t0,
            "bits": options.bits, "noise_volts": options.noise_volts,
            "latency": options.latency, "seed": options.seed}

