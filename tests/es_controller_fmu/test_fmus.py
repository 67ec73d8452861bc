"""The three adapter FMUs, driven through fmpy, against their cores."""

from __future__ import annotations

import math
import random
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)

from es_controller_fmu.extremum_seeking import ExtremumSeekingAdapter, ExtremumSeekingParams  # noqa: E402
from es_controller_fmu.fixed_rate import FixedRateAdapter, FixedRateParams  # noqa: E402
from es_controller_fmu.ren import RenAdapter, RenParams  # noqa: E402
from fmus.fmu_builder import build_fmu  # noqa: E402

pytestmark = pytest.mark.fmu

_PACKAGE = Path(__file__).resolve().parents[2] / "es_controller_fmu"
SCRIPTS = {"es": "es_adapter_fmu.py", "fixed": "fixed_rate_adapter_fmu.py",
           "ren": "ren_adapter_fmu.py"}
REALS = ("eps", "eps_hat", "tau", "q", "L_e", "eta")
BOOLS = ("limit_active", "optimiser_on")


@pytest.fixture(scope="session")
def fmu_paths(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("adapter_fmus")
    return {kind: build_fmu(_PACKAGE / script, out, handle_state=True)
            for kind, script in SCRIPTS.items()}


class _Fmu:
    """An instantiated, initialised adapter FMU with its log messages captured."""

    def __init__(self, path: Path, instance: str, params: dict[str, Any]) -> None:
        self.md = fmpy.read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log: list[str] = []
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = callbacks  # keep the ctypes callbacks alive
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=fmpy.extract(str(path)),
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName=instance)
        self.slave.instantiate(callbacks=callbacks, loggingOn=True)
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        for name, value in params.items():
            vr = [self.vars[name].valueReference]
            if isinstance(value, str):
                self.slave.setString(vr, [value])
            else:
                self.slave.setReal(vr, [float(value)])
        self._reals = [self.vars[n].valueReference for n in REALS]
        self._bools = [self.vars[n].valueReference for n in BOOLS]
        self._inputs = [self.vars["e_z"].valueReference, self.vars["grad_x"].valueReference]
        self.t = 0.0

    def _log(self, env: Any, instance: bytes, status: int, category: bytes,
             message: bytes) -> None:
        self.log.append(message.decode(errors="replace"))

    def start(self) -> _Fmu:
        self.slave.exitInitializationMode()
        return self

    def outputs(self) -> tuple:
        return tuple(self.slave.getReal(self._reals)) + tuple(
            bool(b) for b in self.slave.getBoolean(self._bools))

    def step(self, h: float, e_z: float, grad_x: float) -> None:
        self.slave.setReal(self._inputs, [e_z, grad_x])
        self.slave.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()


def _core_outputs(core: Any) -> tuple:
    return tuple(getattr(core, n) for n in REALS) + tuple(getattr(core, n) for n in BOOLS)


def _inputs(n: int, seed: int) -> Iterator[tuple[float, float]]:
    rng = random.Random(seed)
    for i in range(n):
        yield 4.0 + 3.0 * math.sin(0.003 * i) + rng.uniform(-1, 1), rng.uniform(-150, 150)


CASES = {
    "es-default": ("es", {}, lambda: ExtremumSeekingAdapter(ExtremumSeekingParams())),
    "es-tuned": ("es", {"eps_hat0": 0.03, "p": 2.0, "delta": 1.0, "eps_max": 0.1,
                        "optimiser_start": 0.02, "rate_max": 0.05,
                        "performance": "setpoint_speed", "performance_params": "w=5"},
                 lambda: ExtremumSeekingAdapter(ExtremumSeekingParams(
                     eps_hat0=0.03, p=2.0, delta=1.0, eps_max=0.1, optimiser_start=0.02,
                     rate_max=0.05, performance="setpoint_speed",
                     performance_params={"w": 5.0}))),
    "es-user-performance": (
        "es", {"performance": "tests.es_controller_fmu.user_performance:setpoint_with_bonus",
               "performance_params": "bonus=10"},
        lambda: ExtremumSeekingAdapter(ExtremumSeekingParams(
            performance="tests.es_controller_fmu.user_performance:setpoint_with_bonus",
            performance_params={"bonus": 10.0}))),
    "fixed": ("fixed", {"eps_fixed": 0.021, "p": 1.0},
              lambda: FixedRateAdapter(FixedRateParams(eps_fixed=0.021, p=1.0))),
    "ren": ("ren", {"kappa": 2.0, "xdot_star": 12.0},
            lambda: RenAdapter(RenParams(kappa=2.0, xdot_star=12.0))),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_fmu_equals_core_sample_for_sample(fmu_paths: dict[str, Path], case: str) -> None:
    kind, params, make_core = CASES[case]
    fmu = _Fmu(fmu_paths[kind], f"{case}-equal", params).start()
    core = make_core()
    try:
        for e_z, grad_x in _inputs(6000, seed=11):
            assert fmu.outputs() == _core_outputs(core)
            fmu.step(1e-4, e_z, grad_x)
            core.step(1e-4, e_z, grad_x)
        assert fmu.outputs() == _core_outputs(core)
    finally:
        fmu.close()


@pytest.mark.parametrize("kind", sorted(SCRIPTS))
def test_fmu_state_restore(fmu_paths: dict[str, Path], kind: str) -> None:
    fmu = _Fmu(fmu_paths[kind], f"{kind}-state", {}).start()
    try:
        for e_z, grad_x in _inputs(6000, seed=1):   # past the optimiser start
            fmu.step(1e-4, e_z, grad_x)
        state = fmu.slave.getFMUstate()
        future = list(_inputs(3000, seed=2))

        def run() -> list[tuple]:
            out = []
            for e_z, grad_x in future:
                fmu.step(1e-4, e_z, grad_x)
                out.append(fmu.outputs())
            return out

        first = run()
        for _ in range(2):
            fmu.slave.setFMUstate(state)
            assert run() == first
        fmu.slave.freeFMUstate(state)
    finally:
        fmu.close()


def test_the_three_fmus_are_drop_in_replacements(fmu_paths: dict[str, Path]) -> None:
    interfaces = []
    for path in fmu_paths.values():
        md = fmpy.read_model_description(str(path))
        assert md.coSimulation.canGetAndSetFMUstate
        interfaces.append({(v.name, v.causality, v.type, v.unit) for v in md.modelVariables
                           if v.causality in ("input", "output")})
        for unknown in md.outputs:   # outputs depend on the state only
            assert unknown.dependencies == [], unknown.variable.name
    assert interfaces[0] == interfaces[1] == interfaces[2]
    assert interfaces[0] == {
        ("e_z", "input", "Real", "nm"), ("grad_x", "input", "Real", "nm/um"),
        ("eps", "output", "Real", "1"), ("eps_hat", "output", "Real", "1"),
        ("tau", "output", "Real", "s"), ("q", "output", "Real", "nm2"),
        ("L_e", "output", "Real", "nm"), ("eta", "output", "Real", "nm2"),
        ("limit_active", "output", "Boolean", None), ("optimiser_on", "output", "Boolean", None),
    }


@pytest.mark.parametrize(("kind", "params", "expected"), [
    ("es", {"eps_hat0": 0.03}, {"eps": 0.03, "eps_hat": 0.03}),
    ("es", {"eps_hat0": 0.03, "eps_max": 0.031}, {"eps_hat": 0.03, "limit_active": True}),
    ("fixed", {"eps_fixed": 0.021}, {"eps": 0.021, "eps_hat": 0.021}),
], ids=["es", "es-limit", "fixed"])
def test_outputs_in_initialisation_mode_follow_the_parameters(
        fmu_paths: dict[str, Path], kind: str, params: dict[str, Any],
        expected: dict[str, Any]) -> None:
    """``initial="calculated"`` outputs read before exit reflect the parameters set so far."""
    fmu = _Fmu(fmu_paths[kind], f"{kind}-init", params)  # still in initialisation mode
    try:
        names = REALS + BOOLS
        before = dict(zip(names, fmu.outputs(), strict=True))
        for name, value in expected.items():
            assert before[name] == pytest.approx(value), (name, before)
        fmu.start()
        after = dict(zip(names, fmu.outputs(), strict=True))
        assert after == before
    finally:
        fmu.close()


def test_every_parameter_has_a_unit_and_a_description(fmu_paths: dict[str, Path]) -> None:
    for path in fmu_paths.values():
        md = fmpy.read_model_description(str(path))
        for v in md.modelVariables:
            assert v.description, v.name
            if v.causality == "parameter" and v.type == "Real":
                assert v.unit, v.name


@pytest.mark.parametrize(("kind", "params", "match"), [
    ("es", {"a": -0.001}, "ExtremumSeekingParams.a must be a finite real number > 0"),
    ("es", {"performance": "nope"}, "unknown performance function 'nope'"),
    ("ren", {"d_star": 0.0}, "RenParams.d_star must be a finite real number > 0"),
    ("fixed", {"eps_fixed": -1.0}, "FixedRateParams.eps_fixed must be"),
], ids=["es-a", "es-performance", "ren-d", "fixed-eps"])
def test_bad_parameter_fails_initialisation_with_its_name(
        fmu_paths: dict[str, Path], kind: str, params: dict[str, Any], match: str) -> None:
    # pythonfmu reports any Python exception as fmi2Fatal. FMI 2.0 allows no further call
    # on a fatal instance, and pythonfmu 0.7 would release its objects a second time in
    # fmi2FreeInstance (a crash at interpreter exit), so the instance is left alone.
    fmu = _Fmu(fmu_paths[kind], f"{kind}-bad", params)
    with pytest.raises(FMICallException) as failure:
        fmu.start()
    assert failure.value.status == 4   # fmi2Fatal
    assert any(match in message for message in fmu.log), fmu.log


def test_the_guid_fingerprints_the_whole_description() -> None:
    """Same description, same GUID (reproducible builds); a changed start value, a new one."""
    from es_controller_fmu.es_adapter_fmu import ExtremumSeekingAdapterFmu

    def guid(**starts: float) -> str:
        slave = ExtremumSeekingAdapterFmu(instance_name="guid", resources="/tmp")
        for name, value in starts.items():
            setattr(slave, name, value)
        return slave.to_xml().get("guid")

    assert guid() == guid()
    assert guid(eps_hat0=0.03) != guid()
    assert guid(eps_hat0=0.03) == guid(eps_hat0=0.03)
