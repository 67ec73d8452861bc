"""The plant behind the virtual DAQ: the scenario's plant FMU, or ``plant_models`` directly.

This module's one job is to give the virtual-DAQ process one plant interface over two
sources, described by picklable specifications (the process is spawned, not forked):

:class:`FmuPlantSource`
    The plant FMU of the scenario (by default the very FMU the SSP names, with the SSP's
    parameter values), plus, when the AFM's own controller closes Z, the scenario's
    ``z_controller`` FMU, connected inside the process (``e_z -> z_controller -> u_z``).
    Same FMUs, same parameters, same sampled-data order as ``cosim run``: with an ideal
    DAQ the loop reproduces it.
:class:`ModelPlantSource`
    The ``plant_models`` actuators and sample of a named scenario (``scenario_one``, ...),
    stepped with their exact ZOH discretisation, for development without FMUs.

A plant has named inputs (``u_x``, ...) and outputs (``p_x``, ``e_z``, ...); per step the
process reads :meth:`SimPlant.outputs`, then calls :meth:`SimPlant.step` with the inputs
held over the step.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

__all__ = ["MODEL_SCENARIOS", "FmuPlantSource", "ModelPlantSource", "SimPlant", "make_plant"]

# The plant_models scenarios a ModelPlantSource can name.
MODEL_SCENARIOS = ("scenario_one", "scenario_two", "raster_comparison")


@dataclass(frozen=True)
class FmuPlantSource:
    """A plant FMU (and optionally the Z controller FMU closing Z inside the process).

    Parameters
    ----------
    fmu : Path
        The plant FMU.
    parameters : Mapping
        Start values (the SSP's parameter values of the plant component).
    z_controller : Path, optional
        The Z controller FMU, when the hardware closes the Z loop.
    z_parameters : Mapping
        Its start values.
    """

    fmu: Path
    parameters: Mapping[str, Any] = field(default_factory=dict)
    z_controller: Path | None = None
    z_parameters: Mapping[str, Any] = field(default_factory=dict)

    def describe(self) -> str:
        """One line for the summary."""
        text = f"plant FMU {Path(self.fmu).name}"
        if self.z_controller is not None:
            text += f" with Z closed inside by {Path(self.z_controller).name}"
        return text


@dataclass(frozen=True)
class ModelPlantSource:
    """The ``plant_models`` plant of a named scenario.

    Parameters
    ----------
    scenario : {"scenario_one", "scenario_two", "raster_comparison"}
        Which :mod:`plant_models.scenes` factory gives the actuators and the sample.
    closes_z : bool
        Close the Z loop inside the process with the scenario's integral controller.
    """

    scenario: str = "scenario_one"
    closes_z: bool = False

    def describe(self) -> str:
        """One line for the summary."""
        return (f"plant_models.{self.scenario}" +
                (" with Z closed inside (integral controller)" if self.closes_z else ""))


class SimPlant(Protocol):
    """What the virtual DAQ steps."""

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def start(self) -> None:
        """Initialise; afterwards :meth:`read` gives the outputs at ``t0``."""

    def read(self) -> Sequence[float]:
        """Outputs at the current time, in the order of :attr:`outputs`."""

    def step(self, u: Sequence[float], h: float) -> None:
        """Advance by ``h`` with the inputs (order of :attr:`inputs`) held."""

    def end(self) -> None:
        """Release everything (idempotent)."""


def make_plant(source: FmuPlantSource | ModelPlantSource, outputs: Sequence[str],
               inputs: Sequence[str], h: float, t0: float = 0.0) -> SimPlant:
    """Build the plant that provides ``outputs`` and takes ``inputs``.

    Raises
    ------
    ValueError
        If the plant has no such output or input (the message lists what it has).
    """
    if isinstance(source, FmuPlantSource):
        return _FmuPlant(source, tuple(outputs), tuple(inputs), h, t0)
    if isinstance(source, ModelPlantSource):
        return _ModelPlant(source, tuple(outputs), tuple(inputs), h)
    raise TypeError(f"unknown plant source {source!r}")


class _FmuPlant:
    """The plant FMU (and Z controller FMU) on a private bus, stepped like the master does."""

    def __init__(self, source: FmuPlantSource, outputs: tuple[str, ...],
                 inputs: tuple[str, ...], h: float, t0: float) -> None:
        from cosim_master.fmu_component import FmuComponent

        self.outputs, self.inputs = outputs, inputs
        self._h, self._t0, self._k = h, t0, 0
        self._plant = FmuComponent("plant", Path(source.fmu))
        self._z = (FmuComponent("z_controller", Path(source.z_controller))
                   if source.z_controller is not None else None)
        self._source = source
        variables = self._plant.variables
        _check_names("plant FMU " + Path(source.fmu).name, variables, outputs, "output")
        _check_names("plant FMU " + Path(source.fmu).name, variables, inputs, "input")
        if self._z is not None:
            if "u_z" in inputs:
                raise ValueError("u_z is written by the DAQ, but the Z controller closes Z "
                                 "inside the virtual DAQ: leave u_z out of the channel map")
            _check_names("Z controller FMU", self._z.variables, ("u_z",), "output")
            _check_names("Z controller FMU", self._z.variables, ("e_z",), "input")

    def start(self) -> None:
        plant, z = self._plant, self._z
        # Bus: plant outputs | e_z for the Z controller | u_z | plant inputs.
        n_out = len(self.outputs)
        plant_outs = list(self.outputs)
        if z is not None and "e_z" not in plant_outs:
            plant_outs.append("e_z")
        plant_ins = list(self.inputs) + (["u_z"] if z is not None else [])
        n = len(plant_outs) + 1 + len(plant_ins)
        self._bus = np.zeros(n)
        out_slots = np.arange(len(plant_outs), dtype=np.intp)
        uz_slot = len(plant_outs)
        in_slots = np.arange(uz_slot + 1, uz_slot + 1 + len(self.inputs), dtype=np.intp)
        if z is not None:
            in_slots = np.append(in_slots, uz_slot).astype(np.intp)
        self._in_view = self._bus[uz_slot + 1:uz_slot + 1 + len(self.inputs)]
        # Bus slots of the inputs and outputs, for a compiled loop in the process.
        self.in_slots = np.arange(uz_slot + 1, uz_slot + 1 + len(self.inputs), dtype=np.int64)
        self.out_slots = np.arange(n_out, dtype=np.int64)
        self._out_view = self._bus[:n_out]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the G_zo repair warning; the master shows it
            plant.setup(self._t0, None)
            plant.set_start_values(dict(self._source.parameters))
            plant.bind(plant_outs, out_slots, plant_ins, in_slots, self._bus)
            if z is not None:
                z.setup(self._t0, None)
                z.set_start_values(dict(self._source.z_parameters))
                z.bind(["u_z"], np.array([uz_slot], dtype=np.intp), ["e_z"],
                       np.array([plant_outs.index("e_z")], dtype=np.intp), self._bus)
            plant.start()
            if z is not None:
                z.start()
        self._plant_read = plant.read_outputs
        self._plant_write = plant.write_inputs
        self._plant_step = plant.do_step
        self._z_calls = ((z.read_outputs, z.write_inputs, z.do_step) if z is not None
                         else None)
        self._refresh()

    def _refresh(self) -> None:
        self._plant_read()
        if self._z_calls is not None:
            self._z_calls[0]()

    def read(self) -> np.ndarray:
        return self._out_view

    def step(self, u: Sequence[float], h: float) -> None:
        self._in_view[:] = u
        self._plant_write()
        t = self._t0 + self._k * self._h
        if self._z_calls is not None:
            self._z_calls[1]()
            self._plant_step(t, h)
            self._z_calls[2](t, h)
        else:
            self._plant_step(t, h)
        self._k += 1
        self._refresh()

    def end(self) -> None:
        for comp in (self._plant, self._z):
            if comp is not None:
                comp.end()


class _ModelPlant:
    """``plant_models`` actuators and sample: ``e_z = p_z + f_s(p_x, p_y)``."""

    _OUTPUTS = ("p_x", "p_y", "p_z", "e_z", "height", "grad_x", "grad_y")

    def __init__(self, source: ModelPlantSource, outputs: tuple[str, ...],
                 inputs: tuple[str, ...], h: float) -> None:
        import plant_models.scenes as scenes
        from plant_models.lti import DiscreteStateSpace

        factory = getattr(scenes, source.scenario, None)
        if source.scenario not in MODEL_SCENARIOS or factory is None:
            raise ValueError(f"plant_models scenario must be scenario_one, scenario_two or "
                             f"raster_comparison, not {source.scenario!r}")
        unknown = [o for o in outputs if o not in self._OUTPUTS]
        if unknown:
            raise ValueError(f"plant_models plant has no output(s) {unknown}; it has "
                             f"{list(self._OUTPUTS)}")
        allowed = ("u_x", "u_y") if source.closes_z else ("u_x", "u_y", "u_z")
        bad = [i for i in inputs if i not in allowed]
        if bad:
            raise ValueError(f"plant_models plant has no input(s) {bad}; it takes "
                             f"{list(allowed)}" + (" (Z is closed inside)" if source.closes_z
                                                   else ""))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = factory()
            self._gx = DiscreteStateSpace(sc.x_actuator(), h)
            self._gy = DiscreteStateSpace(sc.y_actuator(), h)
            self._gz = DiscreteStateSpace(sc.z_actuator(), h)
        self._cz = sc.z_controller() if source.closes_z else None
        if self._cz is not None:
            self._cz.set_step(h)
        self._surface = sc.sample.height_and_gradient
        self.outputs, self.inputs = outputs, inputs
        self._h = h
        self._index = tuple(self._OUTPUTS.index(o) for o in outputs)
        self._in_index = tuple(("u_x", "u_y", "u_z").index(i) for i in inputs)
        self._u = [0.0, 0.0, 0.0]
        self._values = [0.0] * len(self._OUTPUTS)
        self._y = np.zeros(len(outputs))

    def start(self) -> None:
        self._evaluate()

    def _evaluate(self) -> None:
        p_x, p_y, p_z = self._gx.output(), self._gy.output(), self._gz.output()
        f, gx, gy = self._surface(p_x, p_y)
        self._values = [p_x, p_y, p_z, p_z + f, f, gx, gy]
        for j, i in enumerate(self._index):
            self._y[j] = self._values[i]

    def read(self) -> np.ndarray:
        return self._y

    def step(self, u: Sequence[float], h: float) -> None:
        if h != self._h:
            raise ValueError(f"plant_models plant was built for h = {self._h}, not {h}")
        for value, i in zip(u, self._in_index, strict=True):
            self._u[i] = value
        if self._cz is not None:
            self._u[2] = self._cz.output()
            self._cz.step(self._values[3])
        self._gx.step(self._u[0])
        self._gy.step(self._u[1])
        self._gz.step(self._u[2])
        self._evaluate()

    def end(self) -> None:
        pass


def _check_names(what: str, variables: Mapping[str, Any], names: Sequence[str],
                 causality: str) -> None:
    have = sorted(n for n, v in variables.items() if v.causality == causality)
    missing = [n for n in names if n not in variables or variables[n].causality != causality]
    if missing:
        raise ValueError(f"{what} has no {causality}(s) {missing}; its {causality}s are {have}")
