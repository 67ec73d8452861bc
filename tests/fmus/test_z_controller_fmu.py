"""The Z controller FMU, driven through fmpy, against plant_models."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from plant_models.closed_loop import SimulationResult
from plant_models.controllers import IntegralController
from plant_models.scenes import Scene
from tests.fmus.support import (
    FmuInstance,
    initialisation_error,
    max_relative_error,
    scenario_params,
)

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def zc(fmu_paths: dict[str, Path]) -> Path:
    return fmu_paths["ZControllerFmu"]


def test_replays_the_reference_controller(zc: Path,
                                          recorded: tuple[Scene, SimulationResult]
                                          ) -> None:
    ps, run = recorded
    fmu = FmuInstance(zc, scenario_params(ps)["z_controller"])
    try:
        got = fmu.replay({"e_z": run.column("e_z")}, ("u_z",), ps.h)
    finally:
        fmu.close()
    assert max_relative_error(got[:, 0], run.column("u_z")) <= 1e-9


def test_variable_steps_and_gain(zc: Path) -> None:
    rng = np.random.default_rng(7)
    e_z = 4.0 * rng.standard_normal(2000)
    steps = np.tile([1e-4, 3e-4, 5e-5], 667)[:2000]
    fmu = FmuInstance(zc, {"z_gain": 5e3})
    try:
        got = fmu.replay({"e_z": e_z}, ("u_z",), steps)
    finally:
        fmu.close()
    truth = IntegralController(5e3, 1e-4)
    want = np.empty(len(e_z))
    for k, (e, h) in enumerate(zip(e_z, steps, strict=True)):
        want[k] = truth.output()
        truth.set_step(h)
        truth.step(e)
    assert max_relative_error(got[:, 0], want) <= 1e-9


def test_state_restore_replays_the_same_future(zc: Path) -> None:
    e_z = np.sin(np.arange(2000) * 1e-2)
    fmu = FmuInstance(zc)
    try:
        fmu.replay({"e_z": e_z[:1000]}, ("u_z",), 1e-4)
        state = fmu.slave.getFMUstate()
        a = fmu.replay({"e_z": e_z[1000:]}, ("u_z",), 1e-4)
        fmu.slave.setFMUstate(state)
        b = fmu.replay({"e_z": e_z[1000:]}, ("u_z",), 1e-4)
        fmu.slave.freeFMUstate(state)
    finally:
        fmu.close()
    assert np.array_equal(a, b) and np.ptp(a) > 0.0


def test_bad_gain_fails_initialisation_naming_it(zc: Path) -> None:
    log = initialisation_error(zc, {"z_gain": -1.0})
    assert "ZControllerFmu: parameter 'z_gain' must be > 0" in log, log
