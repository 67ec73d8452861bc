"""The XY controller FMU, driven through fmpy, against plant_models."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from plant_models.closed_loop import SimulationResult
from plant_models.controllers import xy_controllers
from plant_models.scan_patterns import SinusoidalRaster, Spiral
from plant_models.scenes import Scene
from tests.fmus.support import (
    FmuInstance,
    initialisation_error,
    max_relative_error,
    scenario_params,
)

pytestmark = pytest.mark.fmu

INPUTS = ("r_x", "r_y", "p_x", "p_y", "eps")


@pytest.fixture(scope="module")
def xy(fmu_paths: dict[str, Path]) -> Path:
    return fmu_paths["XyControllerFmu"]


def _signals(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    return {"r_x": 2.0 * np.sin(1e-3 * k), "r_y": 2.0 * np.cos(3e-4 * k),
            "p_x": 0.1 * rng.standard_normal(n), "p_y": 0.1 * rng.standard_normal(n),
            "eps": 0.02 + 0.005 * np.sin(2e-3 * k)}


def _truth(pattern: object, signals: dict[str, np.ndarray], steps: np.ndarray,
           gain: float = 667.0) -> np.ndarray:
    cx, cy = xy_controllers(pattern, 1e-4, gain, eps=0.02)
    out = np.empty((len(steps), 2))
    for k, h in enumerate(steps):
        out[k] = cx.output(), cy.output()
        cx.set_step(h)
        cy.set_step(h)
        cx.set_eps(signals["eps"][k])
        cy.set_eps(signals["eps"][k])
        cx.step(signals["r_x"][k] - signals["p_x"][k])
        cy.step(signals["r_y"][k] - signals["p_y"][k])
    return out


def test_replays_the_reference_controllers(xy: Path,
                                           recorded: tuple[Scene, SimulationResult]
                                           ) -> None:
    ps, run = recorded
    fmu = FmuInstance(xy, scenario_params(ps)["xy_controller"])
    try:
        got = fmu.replay({i: run.column(i) for i in INPUTS}, ("u_x", "u_y"), ps.h)
    finally:
        fmu.close()
    want = np.column_stack([run.column("u_x"), run.column("u_y")])
    assert max_relative_error(got, want) <= 1e-9


@pytest.mark.parametrize(("params", "pattern"), [
    ({"n_lines": 50}, SinusoidalRaster(n_lines=50)),
    ({"pattern": "spiral", "scan_size": 2.0, "line_period": 0.02},
     Spiral(size=2.0, line_period=0.02)),
], ids=["raster-50-lines", "spiral"])
def test_scan_parameters_set_the_internal_models(xy: Path, params: dict,
                                                 pattern: object) -> None:
    signals = _signals(3000, seed=1)
    steps = np.full(3000, 1e-4)
    fmu = FmuInstance(xy, params)
    try:
        got = fmu.replay(signals, ("u_x", "u_y"), steps)
    finally:
        fmu.close()
    assert max_relative_error(got, _truth(pattern, signals, steps)) <= 1e-9


def test_variable_steps_and_gain(xy: Path) -> None:
    signals = _signals(2000, seed=2)
    steps = np.tile([1e-4, 2e-4, 5e-5, 1.7e-4], 500)
    fmu = FmuInstance(xy, {"xy_gain": 400.0})
    try:
        got = fmu.replay(signals, ("u_x", "u_y"), steps)
    finally:
        fmu.close()
    want = _truth(SinusoidalRaster(), signals, steps, gain=400.0)
    assert max_relative_error(got, want) <= 1e-9


def test_state_restore_replays_the_same_future(xy: Path) -> None:
    signals = _signals(2000, seed=3)
    first = {k: v[:1000] for k, v in signals.items()}
    rest = {k: v[1000:] for k, v in signals.items()}
    fmu = FmuInstance(xy)
    try:
        fmu.replay(first, ("u_x", "u_y"), 1e-4)
        state = fmu.slave.getFMUstate()
        a = fmu.replay(rest, ("u_x", "u_y"), 1e-4)
        fmu.slave.setFMUstate(state)
        b = fmu.replay(rest, ("u_x", "u_y"), 1e-4)
        fmu.slave.freeFMUstate(state)
    finally:
        fmu.close()
    assert np.array_equal(a, b) and np.ptp(a[:, 0]) > 0.0


def test_negative_eps_fails_the_step(xy: Path) -> None:
    fmu = FmuInstance(xy, instance="negative-eps")
    fmu.set(eps=-0.01)
    with pytest.raises(FMICallException):
        fmu.step(1e-4)
    assert any("eps must be a finite scan-rate multiplier >= 0" in m for m in fmu.log), fmu.log


@pytest.mark.parametrize(("params", "match"), [
    ({"pattern": "zigzag"}, "parameter 'pattern' must be one of"),
    ({"n_lines": 1}, "parameter 'n_lines' must be >= 2"),
    ({"xy_gain": 0.0}, "parameter 'xy_gain' must be > 0"),
    ({"line_period": -0.01}, "parameter 'line_period' must be > 0"),
], ids=["pattern", "n_lines", "gain", "line_period"])
def test_bad_parameter_fails_initialisation_naming_it(xy: Path, params: dict,
                                                     match: str) -> None:
    log = initialisation_error(xy, params)
    assert "XyControllerFmu" in log and match in log, log
